"""The sampled-data verdict of the running set, kept current: the supervisor's check bookkeeping.

The paper's guarantee is continuous-time; whether the live loop can hold its funnel depends
on the state rate and the command delay. :class:`FeasibilityTracker` knows both and asks the
check process (``check_worker``, through ``submit``) whenever they or the set change:

* rate: from the stamps (:class:`~.stamp_rate.StampRateEstimator`); a change of more than
  ``RATE_TOLERANCE`` re-checks;
* delay: the larger of ``check_delay`` and the controller's answer time measured here (p99
  over the last second); answers that grow slower than the verdict assumed by
  ``DELAY_RECHECK_PERIODS``, or faster again by as much (a load spike over), re-check, at
  most every ``DELAY_RECHECK_MIN_NS`` (so the verdict, and a strict refusal, follow the
  delay down as well as up);
* when: start-up (the first rate), each accepted change, each goal once goals have settled
  for ``GOAL_CHECK_SETTLE_NS`` (a goal stream is checked once, not per goal), a rate or delay
  change; a verdict for a request that has since been superseded is dropped;
* ``strict_feasibility``: an infeasible verdict sets :attr:`refusing` (no command) until a
  feasible verdict or the setting is turned off; each change is told to the supervisor
  (``on_refusal``), whose mode follows it. A live change is checked before it is taken
  (:meth:`strict_verdict`).

What a check is about (goal, start joints; with a pose task the goal's orientation:
:class:`~ppc_controller_pkg.core.check.feasibility_request.CheckTarget`) comes from the
supervisor (``target``), and so does the set to check (``law_config``: the set the
supervisor holds, which during a fault is the next funnel's); times are arguments or
:attr:`now_ns`, set by the supervisor at each event.
"""

from __future__ import annotations

from collections.abc import Callable

from ..check.feasibility_request import CheckRequest, CheckTarget
from ..check.sampled_feasibility import FeasibilityReport
from ..law.controller_config import ControllerConfig
from .latency_window import LatencyWindow
from .node_config import ControllerNodeConfig
from .stamp_rate import RATE_WINDOW, StampRateEstimator

LogSink = Callable[[str, str], None]  # (level: "info" | "warning" | "error", text)
Target = Callable[[], CheckTarget | None]  # what a check is about now, None without a goal
VerdictOf = Callable[[CheckRequest], tuple[FeasibilityReport | None, str] | None]

RATE_TOLERANCE = 0.05  # re-check when the state rate moves by more than this fraction [-]
REFUSAL_LOG_NS = 5_000_000_000  # strict refusal: repeat the error this often [ns]
ANSWER_MIN_SAMPLES = 500  # the measured answer time counts once a second holds this many
DELAY_RECHECK_PERIODS = 0.25  # re-check when the measured delay outgrows the checked one
DELAY_RECHECK_MIN_NS = 5_000_000_000  # ... at most this often [ns]
DELAY_COMPARE_NS = 100_000_000  # the measured delay is compared with the checked one this often
GOAL_CHECK_SETTLE_NS = 100_000_000  # a goal's check waits until goals settled this long
MAX_CHECK_DELAY = float(ControllerNodeConfig.spec("check_delay").maximum or 10.0)  # [periods]


class FeasibilityTracker:
    """The verdict on the running set, rate and delay (see the module docstring).

    Attributes:
        rate_hz: the state rate the verdict is for [Hz]; None before it is known.
        feasible: the verdict (True, False) or None while unknown.
        last_report: the last verdict's report.
        refusing: strict_feasibility stopped the commands.
        generation: the number of the latest request; older answers are dropped.
        now_ns: the time of the supervisor's current event [ns].
    """

    def __init__(self, settings: ControllerNodeConfig, log: LogSink,
                 submit: Callable[[CheckRequest], None], target: Target,
                 law_config: Callable[[], ControllerConfig],
                 on_refusal: Callable[[bool, str], None] = lambda refusing, why: None):
        """Start with no rate and no verdict.

        Args:
            settings: the node's parameters (check_delay, strict_feasibility).
            log: where log lines go.
            submit: hands a request to the check process.
            target: what a check is about now, or None without a goal or a state.
            law_config: the set to check: the supervisor's (with a goal's widening).
            on_refusal: told (refusing, why) each time :attr:`refusing` changes.
        """
        self.settings = settings
        self._log = log
        self._submit = submit
        self._target = target
        self._law_config = law_config
        self._on_refusal = on_refusal
        self._rate_estimator = StampRateEstimator()
        self._answer_times = LatencyWindow()
        self.rate_hz: float | None = None
        self.feasible: bool | None = None
        self.last_report: FeasibilityReport | None = None
        self.refusing = False
        self.generation = 0
        self.now_ns = 0
        self._refusal_log_ns: int | None = None
        self._checked_delay: float | None = None
        self._delay_check_ns: int | None = None  # the last re-check the delay asked for
        self._delay_compare_ns: int | None = None  # the last comparison of the delays
        self._goal_check_due_ns: int | None = None
        self._strict_wait = False
        self._deferred: str | None = None

    # --- events -----------------------------------------------------------------------------
    def on_stamp(self, stamp_ns: int) -> None:
        """A state stamped ``stamp_ns`` arrived: the rate, and a check when it changed."""
        rate = self._rate_estimator.add(stamp_ns)
        if rate is not None:
            self._update_rate(rate)

    def answered(self, arrival_ns: int, published_ns: int) -> None:
        """A state that arrived at ``arrival_ns`` was answered at ``published_ns``."""
        self._answer_times.add(arrival_ns, published_ns - arrival_ns)

    def log_refusal(self) -> None:
        """While refusing, say so again every REFUSAL_LOG_NS."""
        if self._refusal_log_ns is None or self.now_ns - self._refusal_log_ns >= REFUSAL_LOG_NS:
            self._refusal_log_ns = self.now_ns
            self._log("error", "strict_feasibility: still refusing to command with this set "
                               f"(inactive_command={self.settings.inactive_command}): "
                               f"{self.last_report.message() if self.last_report else ''}")

    def goal_changed(self) -> None:
        """A goal was admitted or retargeted: the verdict is unknown until goals settle."""
        self._goal_check_due_ns = self.now_ns + GOAL_CHECK_SETTLE_NS
        self.generation += 1
        self.feasible = None

    def on_tick(self, now_ns: int, *, running: bool) -> None:
        """The 100 Hz tick: a goal's check, and a re-check when the answer time moved.

        A goal's check runs once goals have settled and ``running`` (the law commands).
        """
        self.now_ns = now_ns
        due = self._goal_check_due_ns
        if due is not None and now_ns >= due and running:
            self._goal_check_due_ns = None
            self.request("goal admitted")
        self._recheck_if_delay_moved(now_ns)

    @property
    def cycle_ns(self) -> int | None:
        """The state source's cycle: the smallest stamp difference seen [ns]; None before two."""
        return self._rate_estimator.smallest_ns

    # --- the delay --------------------------------------------------------------------------
    def measured_delay(self) -> float | None:
        """The p99 of the answer time over the last second [periods].

        None before the rate is known or with fewer than ANSWER_MIN_SAMPLES answers in that
        second (start-up and goal admission are one-offs).
        """
        if self.rate_hz is None:
            return None
        _, p99, _, count = self._answer_times.stats(self.now_ns)
        if count < ANSWER_MIN_SAMPLES:
            return None
        return min(p99 * self.rate_hz, MAX_CHECK_DELAY)

    def answer_stats(self, now_ns: int) -> tuple[float, float, float, int]:
        """The answer time's p50, p99 and largest over the second before ``now_ns`` [s], and the count.

        NaN (and 0) without answers in that second (:meth:`LatencyWindow.stats`).
        """
        return self._answer_times.stats(now_ns)

    def check_delay_periods(self, check_delay: float | None = None) -> float:
        """The delay the check assumes [periods].

        The larger of ``check_delay`` (default: the setting) and the measured answer time.
        """
        floor = self.settings.check_delay if check_delay is None else check_delay
        measured = self.measured_delay()
        return max(floor, measured if measured is not None else 0.0)

    def _update_rate(self, rate: float) -> None:
        previous = self.rate_hz
        if previous is not None and abs(rate / previous - 1.0) <= RATE_TOLERANCE:
            return
        self.rate_hz = rate
        if previous is None:
            self._log("info", f"state rate {rate:.6g} Hz (smallest stamp difference of "
                              f"{RATE_WINDOW} states): running the sampled-data check")
        else:
            self._log("warning", f"state rate changed from {previous:.6g} Hz to {rate:.6g} Hz "
                                 f"(more than {RATE_TOLERANCE:.0%}): re-running the "
                                 f"sampled-data check")
        self.request("start-up" if previous is None else "state rate changed")

    def _recheck_if_delay_moved(self, now_ns: int) -> None:
        """Compare the measured delay with the checked one every DELAY_COMPARE_NS.

        A re-check at most every DELAY_RECHECK_MIN_NS: a load spike shorter than that is
        still seen (it was compared only every 5 s, so a 2 s spike could pass unchecked).
        """
        checked = self._checked_delay
        if checked is None or (self._delay_compare_ns is not None
                               and now_ns - self._delay_compare_ns < DELAY_COMPARE_NS):
            return
        self._delay_compare_ns = now_ns
        delay = self.check_delay_periods()
        if abs(delay - checked) <= DELAY_RECHECK_PERIODS or (
                self._delay_check_ns is not None
                and now_ns - self._delay_check_ns < DELAY_RECHECK_MIN_NS):
            return
        self._delay_check_ns = now_ns
        if delay > checked:
            self._log("warning", f"the controller's answer time (p99 over 1 s) is {delay:.2f} "
                                 f"periods, more than the {checked:g} the verdict assumed: "
                                 f"re-running the sampled-data check")
            self.request("answer time grew")
        else:
            self._log("info", f"the controller's answer time (p99 over 1 s) is back to "
                              f"{delay:.2f} periods, less than the {checked:g} the verdict "
                              f"assumed: re-running the sampled-data check")
            self.request("answer time fell")

    # --- requests and verdicts --------------------------------------------------------------
    def _make_request(self, config: ControllerConfig, reason: str, *,
                      delay: float | None = None) -> CheckRequest | None:
        """The check of ``config`` toward the supervisor's target.

        None before the rate is known or without a target.
        """
        target = self._target()
        if self.rate_hz is None or target is None:
            return None
        return CheckRequest.of(target, config, rate_hz=self.rate_hz,
                               delay=self.check_delay_periods() if delay is None else delay,
                               reason=reason, generation=self.generation + 1)

    def request(self, reason: str) -> None:
        """Check the law's current set; the verdict is unknown until it answers."""
        if self._strict_wait:  # a strict check is running: ask again once it has ended
            self._deferred = reason
            return
        request = self._make_request(self._law_config(), reason)
        if request is None:
            return  # before the rate is known: the start-up check covers it
        self._goal_check_due_ns = None  # this check covers the current goal
        self.generation = request.generation
        self._checked_delay = request.delay
        self.feasible = None
        self._submit(request)

    def strict_verdict(self, config: ControllerConfig, settings: ControllerNodeConfig,
                       verdict_of: VerdictOf) -> FeasibilityReport | None:
        """The verdict on ``config`` before it is taken (strict_feasibility).

        None before the rate is known (the set is taken, and checked at start-up) or when
        the check failed (the set is taken unchecked, with a warning).
        """
        request = self._make_request(config, "parameter change (strict)",
                                     delay=self.check_delay_periods(settings.check_delay))
        if request is None:
            return None
        self.generation = request.generation
        self._strict_wait = True
        try:
            result = verdict_of(request)
        finally:
            self._strict_wait = False
        if result is None or result[0] is None:
            why = result[1] if result is not None else "no verdict (check process)"
            self._log("warning", f"sampled-data check of the new set failed: {why}; taking "
                                 f"it unchecked")
            return None
        return result[0]

    def changed(self, report: FeasibilityReport | None, *, was_strict: bool) -> None:
        """A change that affects the verdict was taken: its verdict (strict) or a check."""
        if was_strict and not self.settings.strict_feasibility and self.refusing:
            self._resume("strict_feasibility is now false: commanding with the infeasible set")
        if report is not None:
            self._checked_delay = report.delay_samples
            self.take_verdict(report, "parameter change")
        else:
            self.request("parameter change")
        if self._deferred is not None:  # asked for while the strict check ran
            reason, self._deferred = self._deferred, None
            if report is not None:  # (without a verdict the set was just re-checked above)
                self.request(reason)

    def on_verdict(self, request: CheckRequest, report: FeasibilityReport | None,
                   error: str) -> None:
        """The check process answered ``request`` (dropped when outdated)."""
        if request.generation != self.generation:
            return  # the set, goal or rate changed since: a newer check runs or is due
        if report is None:
            self._log("warning", f"sampled-data check ({request.reason}) failed: {error}; "
                                 f"feasibility unknown")
            return
        self.take_verdict(report, request.reason)

    def take_verdict(self, report: FeasibilityReport, reason: str) -> None:
        """Take ``report`` as the verdict, and refuse or resume under strict_feasibility."""
        self.feasible = report.feasible
        self.last_report = report
        if report.feasible:
            self._log("info", f"sampled-data check ({reason}): {report.message()}")
            if self.refusing:
                self._resume("feasible set: commanding again")
            return
        if self.settings.strict_feasibility:
            self._log("error", f"strict_feasibility: refusing to command with this set "
                               f"({reason}): {report.message()}. The law does not command "
                               f"(inactive_command={self.settings.inactive_command} at every "
                               f"state) until a feasible set is given (e.g. ros2 param set "
                               f"/ppc_controller rho_inf <value>) or strict_feasibility is set "
                               f"to false")
            self._refusal_log_ns = self.now_ns
            if not self.refusing:
                self.refusing = True
                self._on_refusal(True, reason)
        else:
            if self.refusing:  # strict_feasibility was turned off with this change
                self._resume("strict_feasibility is false: commanding with the infeasible set")
            self._log("warning", f"sampled-data check ({reason}): {report.message()}. Running "
                                 f"anyway (strict_feasibility=false): the funnel will not hold "
                                 f"at this rate")

    def _resume(self, why: str) -> None:
        self.refusing = False
        self._on_refusal(False, why)
        self._log("info", f"{why}; the goal is re-admitted at the next joint state")
