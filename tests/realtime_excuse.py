"""The excuse rule of the realtime tests: which failures a host freeze may excuse, and when.

A realtime test makes two kinds of checks:

* **functional** ones, plain ``assert`` (a parameter service's answer, bag contents, a node
  alive, a message that must come, a log line): never excused;
* **timing claims**, :func:`claim` (a funnel held through a realtime run, an answer within N
  periods, the watchdog idle, the end accuracy of a realtime run): what the nodes do when the
  machine runs them on time. A failed claim raises :class:`TimingClaimFailed` (an
  AssertionError) at the wall time of its failing sample; inside a test wrapped by
  :func:`timing_excused_if_the_host_froze` it is recorded and the test runs on, so that every
  functional check after it is still made, and fails at its end; inside :func:`premise`
  (what the rest of the test depends on) a failed claim ends the test at once.

A test wrapped by :func:`timing_excused_if_the_host_froze` is excused (reported as skipped,
the reason saying what failed, when, and what the witness saw) only when all of these hold:

1. it ran to its end (or to a failed premise), and every failure is a timing claim (any
   other exception fails it);
2. for every failed claim, the witness (:mod:`host_freezes`) saw a freeze in the window
   [t - :data:`WINDOW_BEFORE_S`, t + :data:`WINDOW_AFTER_S`] around the claim's failing
   sample at wall time t;
3. this is the test's last attempt, and not its first: an excusable failure on an earlier
   attempt fails, so that pytest-rerunfailures runs it again. A wrapped test without
   ``@pytest.mark.flaky(reruns=N)``, N >= 1, fails before it runs.

``conftest.py`` counts an excused test as not run, prints ``excused: N (ids)`` at the end of
every run, and fails the run when N > :data:`MAX_EXCUSED`: the realtime claims were then
not verified. ``tests/README.md`` states the rule for readers.
"""

from __future__ import annotations

import contextlib
import functools
import inspect
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, TypeVar

import host_freezes
import pytest

#: How long before a failing sample a witnessed freeze may have caused it [s]: a freeze of
#: the controller engages the sim's watchdog after 50 ms; 2 s leaves the arm, without torque,
#: time to leave its funnel or its hold after that, and is short enough that a freeze early
#: in a 10 s run does not excuse a failure at its end.
WINDOW_BEFORE_S = 2.0
#: How long after a failing sample's time a freeze may start and still count [s]: the
#: sample's time is a DDS source timestamp or a probe's receive time, a few ms off the
#: moment its loop ran late; the steal samples are read every 0.1 s.
WINDOW_AFTER_S = 0.1
#: More excused tests than this fail the run: the realtime claims were then not verified.
MAX_EXCUSED = 2
#: The user property (``report.user_properties``) that marks an excused test's report.
EXCUSE_PROPERTY = "realtime_excuse"
#: The first words of an excused test's skip reason.
EXCUSE_PREFIX = "excused (host freeze):"

F = TypeVar("F", bound=Callable[..., Any])


class TimingClaimFailed(AssertionError):
    """A timing claim of a realtime test failed at the wall time of its failing sample."""

    def __init__(self, message: str, at_wall_ns: int) -> None:
        """Keep ``message`` and ``at_wall_ns`` [ns, ``time.time_ns``]."""
        super().__init__(message)
        self.message = message
        self.at_wall_ns = int(at_wall_ns)

    def __str__(self) -> str:
        """The message with the failing sample's wall time."""
        return f"{self.message} (timing claim, failing sample at wall {self.at_wall_ns * 1e-9:.3f} s)"


_recording: list[list[TimingClaimFailed]] = []  # the running wrapped test's failed claims


def claim(condition: bool | Any, message: str, *, at_wall_ns: int) -> None:
    """A timing claim: ``condition`` must hold; else it failed at ``at_wall_ns``.

    Inside a wrapped test the failure is recorded and raised when the test ends; elsewhere
    it is raised at once.

    Args:
        condition: What the claim says (anything with a truth value, e.g. ``np.all(...)``).
        message: What failed, with the values, for the report.
        at_wall_ns: The wall time [ns, ``time.time_ns``] of the failing sample (see
            :func:`wall_ns_of_monotonic` for a probe's receive time).

    Raises:
        TimingClaimFailed: ``condition`` is false, outside a wrapped test.
    """
    if condition:
        return
    failure = TimingClaimFailed(message, at_wall_ns)
    if not _recording:
        raise failure
    _recording[-1].append(failure)


@contextlib.contextmanager
def premise() -> Iterator[None]:
    """Timing claims the rest of the test depends on: a failed one ends the test at once.

    Outside a wrapped test every claim fails at once anyway. The checks after a failed
    premise are not made, so the test is not verified; it is judged as its claims.

    Raises:
        TimingClaimFailed: A claim inside the block failed.
    """
    made = len(_recording[-1]) if _recording else 0
    yield
    if _recording and len(_recording[-1]) > made:
        raise _recording[-1][made]


def wall_ns_of_monotonic(monotonic_s: float) -> int:
    """The wall time [ns, ``time.time_ns``] of a ``time.monotonic()`` reading of this process."""
    return time.time_ns() - int((time.monotonic() - monotonic_s) * 1e9)


@dataclass(frozen=True)
class Verdict:
    """What becomes of a wrapped test's failed timing claims."""

    excuse: str | None  # the skip reason when excused, else None
    note: str  # why it is not excused (added to the failure), or ""


def window_of(failure: TimingClaimFailed) -> tuple[int, int]:
    """The wall-time window [ns] in which a witnessed freeze excuses ``failure``."""
    return (failure.at_wall_ns - int(WINDOW_BEFORE_S * 1e9),
            failure.at_wall_ns + int(WINDOW_AFTER_S * 1e9))


def judge(failures: list[TimingClaimFailed], seen: host_freezes.Witnessed, *, attempt: int,
          reruns: int) -> Verdict:
    """Whether a wrapped test whose only failures are ``failures`` is excused (see module).

    Args:
        failures: The failed timing claims of the attempt, at least one.
        seen: What the witness saw during the attempt.
        attempt: This attempt, 1 the first (pytest-rerunfailures' ``execution_count``).
        reruns: How many reruns the test has (its last attempt is ``reruns + 1``).
    """
    unwitnessed = [f for f in failures if not seen.freezes_between(*window_of(f))]
    window = f"[-{WINDOW_BEFORE_S:g} s, +{WINDOW_AFTER_S:g} s]"
    if unwitnessed:
        return Verdict(None, (
            f"not excusable: no host freeze witnessed in the window {window} of "
            f"{len(unwitnessed)} of {len(failures)} failed timing claim(s); "
            f"{witness_summary(seen)}"))
    if attempt <= reruns:
        return Verdict(None, (
            f"excusable (a host freeze in the window of each failed claim) but attempt "
            f"{attempt} of {reruns + 1}: failed so that it is rerun before it is excused"))
    if attempt < 2:
        return Verdict(None, "excusable, but the test was never rerun: not excused "
                             "(a timing failure is rerun before it is excused)")
    what = "; ".join(f"{f} <- {', '.join(seen.freezes_between(*window_of(f))[:3])}"
                     for f in failures)
    return Verdict(f"{EXCUSE_PREFIX} attempt {attempt} of {reruns + 1}, every failure a timing "
                   f"claim with a host freeze witnessed within {window} of its failing sample "
                   f"({seen.scheduling}): {what}"[:2000], "")


def witness_summary(seen: host_freezes.Witnessed) -> str:
    """What the witness saw over a whole attempt, for a failure's notes."""
    freezes = seen.freezes_between(0, 2**63 - 1)
    return (f"the witness ({seen.scheduling or 'unknown scheduling'}) saw {len(freezes)} host "
            f"freeze(s) in the attempt" + (f": {', '.join(freezes[:5])}" if freezes else "")
            + f" ({seen.worst()})")


def start_witness() -> host_freezes.Watch:
    """The witness of one wrapped test (replaced by the tests of this rule)."""
    return host_freezes.MachineWatch()


def rerun_budget(item: pytest.Item) -> int:
    """How many reruns ``item`` has; fail it when it is not marked to be rerun.

    Raises:
        pytest.fail.Exception: No ``flaky`` marker with reruns >= 1, or pytest-rerunfailures
            is not active.
    """
    marker = item.get_closest_marker("flaky")
    marked = marker.kwargs.get("reruns", marker.args[0] if marker.args else 1) if marker else 0
    if marked < 1 or not hasattr(item, "execution_count"):
        pytest.fail(f"{item.nodeid}: a test wrapped by timing_excused_if_the_host_froze needs "
                    f"@pytest.mark.flaky(reruns=N) with N >= 1 and pytest-rerunfailures active "
                    f"(got reruns={marked}): a timing failure is rerun before it is excused",
                    pytrace=False)
    import pytest_rerunfailures  # type: ignore[import-untyped]  # the effective count (--reruns)

    return int(pytest_rerunfailures.get_reruns_count(item) or 0)


def timing_excused_if_the_host_froze(test: F) -> F:
    """Excuse ``test``'s failed timing claims when the witness saw a host freeze (see module).

    A test with a ``machine`` parameter gets the :class:`host_freezes.Watch` of its attempt.
    """
    params = inspect.signature(test).parameters
    wants_watch, wants_request = "machine" in params, "request" in params

    @functools.wraps(test)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        request: pytest.FixtureRequest = kwargs["request"] if wants_request else kwargs.pop("request")
        item = request.node
        assert isinstance(item, pytest.Item)
        reruns = rerun_budget(item)
        watch = start_witness()
        if wants_watch:
            kwargs["machine"] = watch
        failures: list[TimingClaimFailed] = []
        _recording.append(failures)
        try:
            try:
                result = test(*args, **kwargs)
            except Exception as failure:
                if not any(failure is claimed for claimed in failures):
                    for claimed in failures:  # the timing claims that failed before it
                        failure.add_note(f"also failed: {claimed}")
                    failure.add_note(f"not excusable: not a timing claim; "
                                     f"{witness_summary(watch.stop())}")
                    raise
                result = None  # a failed premise: judged with the other claims
        finally:
            _recording.pop()
            seen = watch.stop()
        if not failures:
            return result
        verdict = judge(failures, seen, attempt=int(getattr(item, "execution_count", 1)),
                        reruns=reruns)
        if verdict.excuse is not None:
            item.user_properties.append((EXCUSE_PROPERTY, verdict.excuse))
            pytest.skip(verdict.excuse)
        first, *others = failures
        for other in others:
            first.add_note(f"also failed: {other}")
        first.add_note(verdict.note)
        raise first

    new_params = [p for p in params.values() if p.name != "machine"]
    if not wants_request:
        new_params.append(inspect.Parameter("request", inspect.Parameter.KEYWORD_ONLY))
    wrapper.__signature__ = inspect.Signature(new_params)  # type: ignore[attr-defined]
    return wrapper  # type: ignore[return-value]
