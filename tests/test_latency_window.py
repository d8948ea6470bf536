"""LatencyWindow: nearest-rank quantiles over a sliding second, against numpy's."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ppc_controller_pkg.core.supervision.latency_window import LatencyWindow

pytestmark = pytest.mark.core


def test_quantiles_match_the_nearest_rank_definition() -> None:
    rng = np.random.default_rng(7)
    values = rng.integers(100_000, 2_000_000, size=1000)
    w = LatencyWindow()
    for k, v in enumerate(values):
        w.add(k * 1_000_000, int(v))
    p50, p99, worst, n = w.stats(999_000_000)
    assert n == 1000
    ref = np.percentile(values, [50, 99], method="inverted_cdf") * 1e-9
    assert (p50, p99) == pytest.approx(tuple(ref), rel=0, abs=0)
    assert worst == pytest.approx(values.max() * 1e-9)


def test_old_samples_leave_the_window_and_the_ring_overwrites() -> None:
    w = LatencyWindow(window_ns=1_000, capacity=4)
    for k in range(10):
        w.add(k * 100, k)
    assert sorted(w.recent(900).tolist()) == [6.0, 7.0, 8.0, 9.0]  # the ring holds 4
    assert w.recent(5_000).size == 0
    assert all(math.isnan(v) for v in w.stats(5_000)[:3])
