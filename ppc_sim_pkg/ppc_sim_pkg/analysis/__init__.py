"""Offline analysis of recorded PPC runs: read a bag, compute the metrics, draw the figures.

The same code reads a bag of the live system (``ppc-record``) and of the offline runner
(``ppc-simulate``)::

    from ppc_sim_pkg.analysis import analyze_run, load_run

    metrics = analyze_run(load_run("runs/demo/bag"))
    print(metrics.funnel_held, metrics.min_margin)

The metrics are those of one goal segment of the bag (:mod:`.segments`, a run of samples of
one funnel start ``t_goal``): by default the last one that started under the law,
``analyze_run(run, goal=N)`` another; :func:`goal_segments` lists them.

``ppc-analyze`` (:mod:`ppc_sim_pkg.analyze`) is the command line around it; the raw bag
access underneath is :mod:`ppc_sim_pkg.bags`.
"""

from ..bags.errors import BagError
from .metrics import AxisMetrics, JointMetrics, RunMetrics, analyze_run
from .run_data import FunnelSeries, RunData, TorqueSeries, load_run
from .segments import GoalSegment, goal_segments, select_segment

__all__ = [
    "AxisMetrics", "BagError", "FunnelSeries", "GoalSegment", "JointMetrics", "RunData",
    "RunMetrics", "TorqueSeries", "analyze_run", "goal_segments", "load_run", "select_segment",
]
