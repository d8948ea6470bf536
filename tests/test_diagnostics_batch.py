"""core.diagnostics_batch: when the controller's funnel samples go out, k to a message.

Every sample once and in order; at most ``size`` a message; at once with those before it
for the first sample, a new funnel, a change of who commands and a new violation; none
older than ``max_age_ns`` once the node's tick asks; what waits goes out before a resize.
"""

from __future__ import annotations

import pytest
from ppc_controller_pkg.core.wire import diagnostics_layout
from ppc_controller_pkg.core.wire.diagnostics_batch import DiagnosticsBatch

pytestmark = pytest.mark.core

FIELDS = diagnostics_layout.field_slices(3)
MS = 1_000_000


def sample(k: int, *, t_goal: float = 0.0, mode: int = 0, violations: int = 0) -> list[float]:
    row = [0.0] * diagnostics_layout.size(3)
    row[FIELDS["t"].start] = k * 1e-3
    row[FIELDS["t_goal"].start] = t_goal
    row[FIELDS["mode"].start] = float(mode)
    row[FIELDS["violation_count"].start] = float(violations)
    return row


def feed(batch: DiagnosticsBatch, rows: list[list[float]], start_ns: int = 0) -> list[list[int]]:
    """Add ``rows`` a period apart; the sample numbers of each message that went out."""
    out = []
    for k, row in enumerate(rows):
        sent = batch.add(row, start_ns + k * MS)
        if sent is not None:
            out.append([round(r[0] * 1e3) for r in sent])
    return out


def test_the_first_sample_at_once_then_full_batches() -> None:
    batch = DiagnosticsBatch(10, 10 * MS, 3)
    assert feed(batch, [sample(k) for k in range(25)]) == [[0], list(range(1, 11)),
                                                          list(range(11, 21))]
    assert len(batch) == 4


def test_a_new_funnel_a_change_of_mode_and_a_violation_go_out_at_once() -> None:
    batch = DiagnosticsBatch(10, 10 * MS, 3)
    rows = [sample(0), sample(1), sample(2, t_goal=0.002), sample(3, t_goal=0.002),
            sample(4, t_goal=0.002, violations=1), sample(5, t_goal=0.002, violations=1, mode=1),
            sample(6, t_goal=0.002, violations=1, mode=1)]
    assert feed(batch, rows) == [[0], [1, 2], [3, 4], [5]]
    assert batch.take() is not None and batch.take() is None


def test_the_tick_sends_what_waited_max_age_and_nothing_younger() -> None:
    batch = DiagnosticsBatch(10, 10 * MS, 3)
    feed(batch, [sample(k) for k in range(4)])  # 0 goes at once, 1-3 wait from 1 ms on
    assert batch.due(10 * MS) is None
    sent = batch.due(11 * MS)
    assert sent is not None and [round(r[0] * 1e3) for r in sent] == [1, 2, 3]
    assert batch.due(100 * MS) is None and len(batch) == 0


def test_one_sample_a_message_with_size_1_and_a_resize_sends_what_waits() -> None:
    batch = DiagnosticsBatch(1, 10 * MS, 3)
    assert feed(batch, [sample(k) for k in range(3)]) == [[0], [1], [2]]
    batch.resize(5)
    assert feed(batch, [sample(k) for k in range(3, 6)]) == []
    resized = batch.resize(2)
    assert resized is not None and [round(r[0] * 1e3) for r in resized] == [3, 4, 5]
    assert batch.size == 2


@pytest.mark.parametrize("size", [0, -1])
def test_a_size_below_1_is_refused_and_changes_nothing(size: int) -> None:
    with pytest.raises(ValueError, match=f"size={size} must be >= 1"):
        DiagnosticsBatch(size, MS, 3)
    batch = DiagnosticsBatch(4, MS, 3)
    batch.add(sample(0), 0)
    batch.add(sample(1), MS)
    with pytest.raises(ValueError, match="must be >= 1"):
        batch.resize(size)
    assert batch.size == 4 and len(batch) == 1


def test_the_newest_sample_and_when_it_came_are_kept_sent_or_waiting() -> None:
    batch = DiagnosticsBatch(10, 10 * MS, 3)
    assert batch.last is None and batch.last_ns is None
    feed(batch, [sample(k) for k in range(3)], start_ns=5 * MS)
    assert batch.last == sample(2) and batch.last_ns == 7 * MS
    batch.take()  # sent: still the newest
    assert batch.last == sample(2) and batch.last_ns == 7 * MS
