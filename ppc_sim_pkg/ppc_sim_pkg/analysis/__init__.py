"""Offline analysis of recorded PPC runs: read a bag, compute the metrics, draw the figures.

The same code reads a bag of the live system (``ppc-record``) and of the offline runner
(``ppc-simulate``)::

    from ppc_sim_pkg.analysis import analyze_run, load_run

    metrics = analyze_run(load_run("runs/demo/bag"))
    print(metrics.funnel_held, metrics.min_margin)

``ppc-analyze`` (:mod:`ppc_sim_pkg.analyze`) is the command line around it; the raw bag
access underneath is :mod:`ppc_sim_pkg.bags`.
"""

from ..bags.errors import BagError
from .metrics import AxisMetrics, JointMetrics, RunMetrics, analyze_run
from .run_data import FunnelSeries, RunData, TorqueSeries, load_run

__all__ = [
    "AxisMetrics", "BagError", "FunnelSeries", "JointMetrics", "RunData", "RunMetrics",
    "TorqueSeries", "analyze_run", "load_run",
]
