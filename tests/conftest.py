"""What every test run shares: tiers declared, ROS tiers skipped without rclpy, no empty green.

* Each ``test_*.py`` module declares its tier at module level (see ``tests/tiers.py``); a
  module without one is a collection error, whatever ``-m`` selects, so a new file cannot
  be deselected silently by ``-m core``.
* When ``rclpy`` cannot be imported, the modules of the ROS tiers (``node``,
  ``integration``) are skipped before they import it, with the import error as the reason
  (``-ra`` lists it); a test of another module that carries a ROS-tier marker itself is
  skipped the same way.
* A run that tests nothing fails: pytest exits 5 (``NO_TESTS_COLLECTED``) when nothing is
  selected (a ``-m`` or ``-k`` that matches no test), and this file gives a run whose every
  selected test was skipped the same exit status, with a line saying why. ``--collect-only``
  is left alone.
* A realtime test excused by a host freeze (``realtime_excuse``: only its timing claims
  failed, each with a freeze witnessed just before it, on its last attempt) is reported as
  skipped with the reason and does not count as a test that ran. Every run ends with one
  line ``excused: N (test ids)``; more than ``realtime_excuse.MAX_EXCUSED`` excused tests
  fail the run (exit status 1), with a line saying why.
* Tests that took more than 30 s without ``pytest.mark.slow`` are listed at the end (a note
  for whoever tiers them, not a failure).
"""

from __future__ import annotations

import functools
import importlib
from pathlib import Path

import pytest
from realtime_excuse import EXCUSE_PROPERTY, MAX_EXCUSED
from tiers import ROS_TIERS, TierError, module_tier

SLOW_S = 30.0  # a test over this [s, wall] should carry pytest.mark.slow (reported, not asserted)


@functools.cache
def rclpy_unavailable() -> str | None:
    """Why ``import rclpy`` fails in this interpreter, or None when it imports."""
    try:
        importlib.import_module("rclpy")
    except ImportError as exc:
        return f"rclpy cannot be imported ({type(exc).__name__}: {exc})"
    return None


class UntieredModule(pytest.Module):
    """A test module without a readable tier: collecting it is an error naming the fix."""

    tier_error = ""

    def collect(self) -> list[pytest.Item | pytest.Collector]:
        """Refuse the module.

        Raises:
            pytest.Collector.CollectError: Always, with the message of :class:`TierError`.
        """
        raise self.CollectError(self.tier_error)


class RosUnavailableModule(pytest.Module):
    """A ROS-tier module collected where rclpy cannot be imported: skipped, never imported."""

    reason = ""

    def collect(self) -> list[pytest.Item | pytest.Collector]:
        """Skip the whole module before its imports run.

        Raises:
            pytest.skip.Exception: Always, with the reason rclpy cannot be imported.
        """
        pytest.skip(self.reason, allow_module_level=True)


def pytest_pycollect_makemodule(module_path: Path, parent: pytest.Collector) -> pytest.Module | None:
    """Check the module's tier; stand in for a ROS-tier module when rclpy is missing."""
    try:
        tier = module_tier(module_path)
    except TierError as exc:
        untiered = UntieredModule.from_parent(parent, path=module_path)
        untiered.tier_error = str(exc)
        return untiered
    except SyntaxError:
        return None  # pytest's own import reports it, with the line
    if tier in ROS_TIERS and (reason := rclpy_unavailable()) is not None:
        skipped = RosUnavailableModule.from_parent(parent, path=module_path)
        skipped.reason = f"{module_path.name} ({tier} tier): {reason}"
        return skipped
    return None


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Skip a test marked with a ROS tier itself (in a core module) when rclpy is missing."""
    for item in items:
        tiers = ROS_TIERS.intersection(mark.name for mark in item.iter_markers())
        if tiers and (reason := rclpy_unavailable()) is not None:
            item.add_marker(pytest.mark.skip(reason=f"{item.name} ({sorted(tiers)[0]} tier): "
                                                    f"{reason}"))


class RunRecord:
    """What the session ran: the tests that reached their call phase, the excused, the long ones."""

    def __init__(self) -> None:
        """Start with nothing run."""
        self.called = 0
        self.excused: list[str] = []  # node ids of the tests excused by a host freeze
        self.unmarked_slow: list[tuple[str, float]] = []
        self.none_ran = False


RUN = RunRecord()


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    """Count the tests that ran (a call phase) and the excused; note long ones without ``slow``."""
    outcome: str = report.outcome  # pytest-rerunfailures adds "rerun": an attempt, not the result
    if report.when != "call" or outcome == "rerun":
        return
    if any(name == EXCUSE_PROPERTY for name, _ in report.user_properties):
        RUN.excused.append(report.nodeid)
        return
    RUN.called += 1
    if report.duration > SLOW_S and "slow" not in report.keywords:
        RUN.unmarked_slow.append((report.nodeid, report.duration))


def pytest_sessionfinish(session: pytest.Session, exitstatus: int | pytest.ExitCode) -> None:
    """Fail a run with too many excused tests; give one in which no test ran exit status 5."""
    if len(RUN.excused) > MAX_EXCUSED and exitstatus in (pytest.ExitCode.OK,
                                                      pytest.ExitCode.NO_TESTS_COLLECTED):
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
        return
    empty = (pytest.ExitCode.OK, pytest.ExitCode.NO_TESTS_COLLECTED)
    if exitstatus in empty and RUN.called == 0 and not session.config.option.collectonly:
        RUN.none_ran = True
        session.exitstatus = pytest.ExitCode.NO_TESTS_COLLECTED


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    """Say how many tests were excused, why a run failed for want of tests, the long ones."""
    n = len(RUN.excused)
    terminalreporter.write_line(f"excused: {n}" + (f" ({', '.join(RUN.excused)})" if n else ""),
                                red=n > MAX_EXCUSED, yellow=0 < n <= MAX_EXCUSED)
    if n > MAX_EXCUSED:
        terminalreporter.write_line(
            f"more than {MAX_EXCUSED} tests excused by host freezes: their realtime claims were "
            f"not verified on this machine: exit status 1", red=True)
    if RUN.none_ran:
        terminalreporter.write_line(
            "no test ran (none selected, or every selected test skipped: the reasons are "
            "above): exit status 5", red=True)
    for nodeid, duration in RUN.unmarked_slow:
        terminalreporter.write_line(
            f"note: {nodeid} took {duration:.1f} s without pytest.mark.slow (over {SLOW_S:.0f} s)",
            yellow=True)
