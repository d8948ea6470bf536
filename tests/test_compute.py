"""The distributed engine (ppc_sim_pkg.compute): a local Dask cluster, results in order.

No ROS: the cluster's workers are Dask processes on this machine (127.0.0.1). The test
against a scheduler and workers started by hand is in ``test_campaign_cluster.py``.
"""

from __future__ import annotations

import math
import operator

import pytest
from ppc_sim_pkg.compute import Compute, local_cores

pytestmark = pytest.mark.core


def test_a_local_cluster_maps_in_the_order_of_the_items_and_raises_a_tasks_error() -> None:
    items = [float(k) for k in range(40, 0, -1)]
    with Compute(workers=2) as compute:
        assert compute.address.startswith("tcp://127.0.0.1:")
        assert compute.worker_threads() == 2
        assert compute.map(math.sqrt, items) == [math.sqrt(x) for x in items]
        assert compute.map(math.sqrt, []) == []
        with pytest.raises(ValueError, match="math domain error"):
            compute.map(math.sqrt, [4.0, -1.0])
        assert compute.map(operator.neg, [1, 2]) == [-1, -2], "usable after a failed task"
    with pytest.raises(RuntimeError, match="not open"):
        compute.map(math.sqrt, [1.0])


def test_the_default_is_one_worker_per_core_and_bad_options_are_refused() -> None:
    assert Compute().workers == local_cores() >= 1
    assert Compute("tcp://127.0.0.1:8786").workers is None
    with pytest.raises(ValueError, match=r"workers=0 must be an integer >= 1"):
        Compute(workers=0)
    with pytest.raises(ValueError, match=r"threads_per_worker=0 must be an integer >= 1"):
        Compute(threads_per_worker=0)
    with pytest.raises(ValueError, match=r"workers=2 is for a local cluster"):
        Compute("tcp://127.0.0.1:8786", workers=2)
