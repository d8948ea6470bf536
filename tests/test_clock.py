"""Simulated time: the stamp of a state and its seconds, the same on every side of the loop."""

from __future__ import annotations

import pytest
from ppc_controller_pkg.core.clock import ns_to_seconds, ns_to_stamp, stamp_to_seconds

pytestmark = pytest.mark.core


def test_a_stamp_splits_into_seconds_and_nanoseconds() -> None:
    assert ns_to_stamp(2_500_000_001) == (2, 500_000_001)
    assert stamp_to_seconds(2, 500_000_000) == 2.5
    assert ns_to_seconds(2_500_000_000) == 2.5
