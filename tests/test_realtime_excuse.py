"""The excuse rule of the realtime tests, on small test files run by pytest with a replayed witness.

Each run copies this suite's ``conftest.py`` and ``pytest.ini`` next to a synthetic test
file whose witness (``realtime_excuse.start_witness``) replays a freeze at a chosen time;
the failing sample of every timing claim is at ``NOW``. Checked:

* a functional failure (an assertion, a TimeoutError, one after a failed timing claim) is a
  failure while the witness sees a freeze just before it, and so are a timing claim whose
  window holds no freeze, a late wake-up the watch saw at the default priority, and a wrapped
  test without reruns;
* the control case: a timing claim with a freeze in its window fails on its first attempt
  (so that it is rerun) and is excused on its last, reported as skipped with the reason;
  steal time alone is a witness; a failed premise ends its test (the checks after it are
  not made) and is judged as a claim;
* an excused test does not count as run (a run of excused tests only exits 5), every run
  prints ``excused: N (ids)``, ``excused: 0`` too, and three excused tests fail the run;
* :func:`realtime_excuse.judge` and the window on their own, and :func:`claim` outside a
  wrapped test.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from host_freezes import LateWakeUp, StealSample, Witnessed
from realtime_excuse import (
    EXCUSE_PREFIX,
    MAX_EXCUSED,
    WINDOW_AFTER_S,
    WINDOW_BEFORE_S,
    TimingClaimFailed,
    claim,
    judge,
)

pytestmark = pytest.mark.core
pytest_plugins = ["pytester"]

TESTS = Path(__file__).resolve().parent
S = 1_000_000_000  # [ns]
T = 1_798_091_021_000_000_000  # a wall time [ns]

HEADER = '''
import time

import host_freezes as hf
import pytest
import realtime_excuse as rx
from realtime_excuse import claim, timing_excused_if_the_host_froze as excusable

pytestmark = pytest.mark.core
NOW = time.time_ns()  # the failing sample of every claim here
S = 1_000_000_000


def replay(monkeypatch, seen):
    monkeypatch.setattr(rx, "start_witness", lambda: hf.ReplayWatch(seen))


@pytest.fixture
def freeze_in_window(monkeypatch):  # the FIFO watch woke 100 ms late, 0.5 s before NOW
    replay(monkeypatch, hf.Witnessed(late=[hf.LateWakeUp(0, NOW - S // 2, 100.0)], fifo=True,
                                     scheduling="replayed SCHED_FIFO 99"))


@pytest.fixture
def steal_in_window(monkeypatch):  # cpu 1 lost 60 ms to the host 1 s before NOW
    replay(monkeypatch, hf.Witnessed(steal=[hf.StealSample(1, NOW - S - S // 10, NOW - S, 60.0)],
                                     fifo=False, scheduling="replayed default scheduler"))


@pytest.fixture
def freeze_long_before(monkeypatch):  # 5 s before NOW
    replay(monkeypatch, hf.Witnessed(late=[hf.LateWakeUp(0, NOW - 5 * S, 100.0)], fifo=True,
                                     scheduling="replayed SCHED_FIFO 99"))


@pytest.fixture
def late_at_default_priority(monkeypatch):  # the load may make such a watch late
    replay(monkeypatch, hf.Witnessed(late=[hf.LateWakeUp(0, NOW - S // 2, 100.0)], fifo=False,
                                     scheduling="replayed default scheduler"))
'''


def excused_test(name: str, fixture: str = "freeze_in_window") -> str:
    """A wrapped test whose only failure is a timing claim, with the witness of ``fixture``."""
    return f'''

@pytest.mark.flaky(reruns=1)
@excusable
def {name}({fixture}):
    claim(False, "an answer 3 periods late", at_wall_ns=NOW)
'''


MIXED = HEADER + excused_test("test_timing_with_a_freeze_in_its_window") + '''

@pytest.mark.flaky(reruns=1)
@excusable
def test_functional_failure_with_a_freeze(freeze_in_window):
    assert False, "FUNCTIONAL: the parameter service answered successful=False"


@pytest.mark.flaky(reruns=1)
@excusable
def test_functional_failure_after_a_failed_timing_claim(freeze_in_window):
    claim(False, "the funnel was left", at_wall_ns=NOW)
    assert False, "FUNCTIONAL: the controller died"


@pytest.mark.flaky(reruns=1)
@excusable
def test_timeout_with_a_freeze(freeze_in_window):
    raise TimeoutError("FUNCTIONAL: no message within 60 s")


@pytest.mark.flaky(reruns=1)
@excusable
def test_timing_with_a_freeze_outside_its_window(freeze_long_before):
    claim(False, "an answer 3 periods late", at_wall_ns=NOW)


@pytest.mark.flaky(reruns=1)
@excusable
def test_timing_with_a_late_wake_up_at_default_priority(late_at_default_priority):
    claim(False, "an answer 3 periods late", at_wall_ns=NOW)


@pytest.mark.flaky(reruns=1)
@excusable
def test_two_claims_one_without_a_freeze_in_its_window(freeze_in_window):
    claim(False, "an answer 3 periods late", at_wall_ns=NOW)
    claim(False, "the funnel was left", at_wall_ns=NOW + 10 * S)


@pytest.mark.flaky(reruns=1)
@excusable
def test_a_premise_without_a_freeze_in_its_window(freeze_long_before):
    with rx.premise():
        claim(False, "the funnel was left before the fault", at_wall_ns=NOW)
    raise AssertionError("NEVER REACHED after a failed premise")


@excusable
def test_wrapped_without_reruns(freeze_in_window):
    pass


def test_plain_pass():
    pass
'''

NOT_EXCUSED = ["test_functional_failure_with_a_freeze",
               "test_functional_failure_after_a_failed_timing_claim",
               "test_timeout_with_a_freeze",
               "test_timing_with_a_freeze_outside_its_window",
               "test_timing_with_a_late_wake_up_at_default_priority",
               "test_two_claims_one_without_a_freeze_in_its_window",
               "test_a_premise_without_a_freeze_in_its_window"]


# A plugin of the synthetic runs: the failure of each attempt that is rerun, which pytest
# does not print, goes to reruns.txt.
RERUN_LOG = '''
def pytest_runtest_logreport(report):
    if report.outcome == "rerun":
        with open("reruns.txt", "a") as out:
            out.write(f"{report.nodeid}: {report.longreprtext}\\n")
'''


def run(pytester: pytest.Pytester, monkeypatch: pytest.MonkeyPatch, source: str,
        ) -> pytest.RunResult:
    """Run ``source`` as ``test_synthetic.py`` beside this suite's conftest and ini."""
    shutil.copy(TESTS / "conftest.py", pytester.path / "conftest.py")
    shutil.copy(TESTS.parent / "pytest.ini", pytester.path / "pytest.ini")
    pytester.makepyfile(test_synthetic=source, rerun_log=RERUN_LOG)
    monkeypatch.setenv("PYTHONPATH", str(TESTS))
    return pytester.runpytest_subprocess("-v", "-rA", "-p", "no:cacheprovider", "-p", "rerun_log",
                                         "test_synthetic.py")


def rerun_failures(pytester: pytest.Pytester) -> str:
    """What the attempts that were rerun failed with (see ``RERUN_LOG``)."""
    log = pytester.path / "reruns.txt"
    return log.read_text() if log.exists() else ""


def outcomes(result: pytest.RunResult) -> dict[str, int]:
    """The counts of pytest's last line (``rerun`` included), warnings left out."""
    return {k: v for k, v in result.parseoutcomes().items() if not k.startswith("warning")}


def excused_line(result: pytest.RunResult) -> str:
    """The one ``excused:`` line of a run's output."""
    (line,) = [ln for ln in result.outlines if ln.startswith("excused:")]
    return line


def test_only_timing_claims_with_a_witnessed_freeze_are_excused_and_only_when_rerun(
        pytester: pytest.Pytester, monkeypatch: pytest.MonkeyPatch) -> None:
    result = run(pytester, monkeypatch, MIXED)
    out = result.stdout.str()
    assert outcomes(result) == dict(passed=1, skipped=1, failed=len(NOT_EXCUSED) + 1,
                           rerun=len(NOT_EXCUSED) + 1)
    assert result.ret == pytest.ExitCode.TESTS_FAILED
    # the control case: rerun (its first attempt failed, saying why), then excused
    result.stdout.fnmatch_lines([
        "test_synthetic.py::test_timing_with_a_freeze_in_its_window RERUN*",
        "test_synthetic.py::test_timing_with_a_freeze_in_its_window SKIPPED*"])
    reruns = rerun_failures(pytester).split("test_synthetic.py::")
    (first_attempt,) = [r for r in reruns if r.startswith("test_timing_with_a_freeze_in_its_window")]
    assert "an answer 3 periods late" in first_attempt
    assert "attempt 1 of 2: failed so that it is rerun before it is excused" in first_attempt
    result.stdout.fnmatch_lines([f"SKIPPED * {EXCUSE_PREFIX} attempt 2 of 2*an answer 3 periods "
                                 f"late*cpu 0 woke 100 ms late*"])
    for name in NOT_EXCUSED:
        result.stdout.fnmatch_lines([f"test_synthetic.py::{name} RERUN*",
                                     f"test_synthetic.py::{name} FAILED*"])
    assert out.count("FUNCTIONAL:") >= 3  # each functional failure reported as itself
    assert "NEVER REACHED" not in out
    assert out.count("not excusable: not a timing claim; the witness (replayed SCHED_FIFO 99) "
                     "saw 1 host freeze(s) in the attempt: cpu 0 woke 100 ms late") >= 3
    assert "not excusable: no host freeze witnessed" in out
    result.stdout.fnmatch_lines(["*test_wrapped_without_reruns*needs @pytest.mark.flaky(reruns=N)*"])
    assert excused_line(result) == "excused: 1 (test_synthetic.py::test_timing_with_a_freeze_in_its_window)"


PREMISE = '''

@pytest.mark.flaky(reruns=1)
@excusable
def test_premise(freeze_in_window):
    with rx.premise():
        claim(False, "the funnel was left before the fault", at_wall_ns=NOW)
    raise AssertionError("NEVER REACHED after a failed premise")


def test_plain_pass():
    pass
'''


def test_steal_witnesses_a_freeze_a_failed_premise_ends_the_test_and_two_excused_are_green(
        pytester: pytest.Pytester, monkeypatch: pytest.MonkeyPatch) -> None:
    result = run(pytester, monkeypatch, HEADER + excused_test("test_excused", "steal_in_window")
                 + PREMISE)
    assert outcomes(result) == dict(passed=1, skipped=2, rerun=2)
    assert result.ret == pytest.ExitCode.OK
    out = result.stdout.str()
    assert "cpu 1 stolen 60 ms" in out and "the funnel was left before the fault" in out
    assert "NEVER REACHED" not in out
    assert excused_line(result) == ("excused: 2 (test_synthetic.py::test_excused, "
                                    "test_synthetic.py::test_premise)")


def test_an_excused_test_does_not_count_as_run(pytester: pytest.Pytester,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    result = run(pytester, monkeypatch, HEADER + excused_test("test_excused"))
    assert outcomes(result) == dict(skipped=1, rerun=1)
    assert result.ret == pytest.ExitCode.NO_TESTS_COLLECTED
    assert excused_line(result) == "excused: 1 (test_synthetic.py::test_excused)"
    result.stdout.fnmatch_lines(["no test ran *exit status 5"])


def test_more_than_two_excused_tests_fail_the_run(pytester: pytest.Pytester,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    names = [f"test_excused_{k}" for k in range(MAX_EXCUSED + 1)]
    result = run(pytester, monkeypatch, HEADER + "".join(excused_test(n) for n in names)
                 + "\n\ndef test_plain_pass():\n    pass\n")
    assert outcomes(result) == dict(passed=1, skipped=len(names), rerun=len(names))
    assert result.ret == pytest.ExitCode.TESTS_FAILED
    assert excused_line(result) == (
        f"excused: {len(names)} (" + ", ".join(f"test_synthetic.py::{n}" for n in names) + ")")
    result.stdout.fnmatch_lines([f"more than {MAX_EXCUSED} tests excused by host freezes*"
                                 "not verified*exit status 1"])


def test_a_run_without_excuses_says_excused_0(pytester: pytest.Pytester,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    result = run(pytester, monkeypatch, HEADER + '''

@pytest.mark.flaky(reruns=1)
@excusable
def test_realtime_claims_hold(freeze_in_window):
    claim(True, "an answer 3 periods late", at_wall_ns=NOW)
''')
    assert outcomes(result) == dict(passed=1)
    assert result.ret == pytest.ExitCode.OK
    assert excused_line(result) == "excused: 0"


def freeze_at(wall_ns: int) -> Witnessed:
    """A FIFO watch that woke 100 ms late at ``wall_ns``."""
    return Witnessed(late=[LateWakeUp(0, wall_ns, 100.0)], fifo=True, scheduling="SCHED_FIFO 99")


@pytest.mark.parametrize(("freeze_ns", "excusable"), [
    (T - int(WINDOW_BEFORE_S * S) + 1, True),  # its end just inside the window's start
    (T - int(WINDOW_BEFORE_S * S) - 1, False),  # over before the window
    (T, True),
    (T + int(WINDOW_AFTER_S * S) + 100_000_000, True),  # began (100 ms earlier) in the slack
    (T + int(WINDOW_AFTER_S * S) + 100_000_001, False),  # began after the window
])
def test_the_window_runs_from_before_the_failing_sample_to_a_slack_after(
        freeze_ns: int, excusable: bool) -> None:
    verdict = judge([TimingClaimFailed("late", T)], freeze_at(freeze_ns), attempt=2, reruns=1)
    assert (verdict.excuse is not None) == excusable, verdict


def test_judge_reruns_first_and_excuses_only_a_rerun_last_attempt() -> None:
    failure = [TimingClaimFailed("late", T)]
    seen = freeze_at(T)
    assert "rerun before it is excused" in judge(failure, seen, attempt=1, reruns=2).note
    assert judge(failure, seen, attempt=2, reruns=2).excuse is None
    excuse = judge(failure, seen, attempt=3, reruns=2).excuse
    assert excuse is not None and excuse.startswith(EXCUSE_PREFIX) and "attempt 3 of 3" in excuse
    never_rerun = judge(failure, seen, attempt=1, reruns=0)  # e.g. --reruns 0 forced
    assert never_rerun.excuse is None and "never rerun" in never_rerun.note


def test_judge_needs_a_freeze_in_the_window_of_every_failed_claim() -> None:
    failures = [TimingClaimFailed("late", T), TimingClaimFailed("funnel", T + 10 * S)]
    verdict = judge(failures, freeze_at(T), attempt=2, reruns=1)
    assert verdict.excuse is None and "1 of 2 failed timing claim(s)" in verdict.note
    thin_steal = Witnessed(steal=[StealSample(0, T - S, T, 20.0)], scheduling="steal only")
    assert judge(failures[:1], thin_steal, attempt=2, reruns=1).excuse is None


def test_a_claim_outside_a_wrapped_test_fails_at_once() -> None:
    claim(True, "holds", at_wall_ns=T)
    with pytest.raises(TimingClaimFailed, match=r"late \(timing claim, failing sample") as info:
        claim(False, "late", at_wall_ns=T)
    assert info.value.at_wall_ns == T and isinstance(info.value, AssertionError)
