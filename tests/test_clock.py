"""Simulated time: the stamp of a state and its seconds, the same on every side of the loop."""

from __future__ import annotations

import numpy as np
import pytest
from ppc_controller_pkg.core.clock import NS_PER_S, ns_to_seconds, ns_to_stamp, stamp_to_seconds

pytestmark = pytest.mark.core


def test_ns_to_seconds_is_the_stamps_seconds_bit_for_bit() -> None:
    """The controller's per-state conversion gives the sim's and the runners' seconds exactly."""
    rng = np.random.default_rng(7)
    edges = [0, 1, 999_999_999, NS_PER_S, NS_PER_S + 1, 1_000_000 * 9_999, 3_600 * NS_PER_S]
    for ns in edges + [int(v) for v in rng.integers(0, 10**13, 2000)]:
        assert ns_to_seconds(ns) == stamp_to_seconds(*ns_to_stamp(ns)), ns


def test_a_stamp_splits_into_seconds_and_nanoseconds() -> None:
    assert ns_to_stamp(2_500_000_001) == (2, 500_000_001)
    assert stamp_to_seconds(2, 500_000_000) == 2.5
