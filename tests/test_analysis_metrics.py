"""The metrics of known signals, and the same numbers through a bag written with rosbags.

Funnel violation time (to one sample), 2 % settling time of a first-order decay (tau ln 50,
to one sample), overshoot, steady-state error, the two deviations over the disturbance window
(how far e moves, which counts an error that shrinks with rho; how far from e kept at its
place in the funnel, which does not), peak/RMS torque, the torque rate (0: reported, not
judged), and the eq. (8) fit that gives the default band.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from ppc_sim_pkg.analysis.metrics import (
    DEFAULT_BAND_M,
    analyze_run,
    disturbance_deviation,
    fit_funnel,
    funnel_check,
    joint_limit_stats,
    overshoot,
    settling_time,
    steady_state_error,
    torque_stats,
)
from ppc_sim_pkg.analysis.run_data import TorqueSeries, VelocitySeries, load_run
from test_analysis_bag import DT, rho_of, write_run_bag

pytestmark = pytest.mark.core


def test_violation_reported_at_the_crossing_sample() -> None:
    t = np.arange(0.0, 3.0, DT)
    t_cross = 1.2345  # e = t - 0.2345 reaches the upper bound 1.0 here (between samples)
    e = t - 0.2345
    check = funnel_check(t, e, np.full(t.size, -1.0), np.ones(t.size))
    assert not check.held
    assert check.first_violation_t is not None
    assert t_cross <= check.first_violation_t <= t_cross + DT
    assert check.samples_outside == np.count_nonzero(t >= t_cross - 1e-12)
    assert check.min_margin == pytest.approx(1.0 - e[-1], abs=1e-12)


def test_touching_a_bound_is_a_violation_and_flags_are_never_dropped() -> None:
    t = np.arange(0.0, 1.0, DT)
    e = np.full(t.size, 0.5)
    e[400] = 1.0  # exactly on the bound: (4) is strict
    check = funnel_check(t, e, np.zeros(t.size), np.ones(t.size))
    assert check.first_violation_t == pytest.approx(t[400])
    flagged = np.zeros(t.size, dtype=bool)
    flagged[100] = True  # the controller saw a violation the recorded samples do not show
    check = funnel_check(t, np.full(t.size, 0.5), np.zeros(t.size), np.ones(t.size), flagged=flagged)
    assert not check.held and check.first_violation_t == pytest.approx(t[100])


def test_inside_everywhere_holds_with_the_smallest_margin() -> None:
    t = np.arange(0.0, 2.0, DT)
    rho = rho_of(t)
    e = 0.5 * rho
    check = funnel_check(t, e, np.zeros(t.size), rho)
    assert check.held and check.first_violation_t is None and check.samples_outside == 0
    assert check.min_margin == pytest.approx(0.5 * rho[-1], rel=1e-12)


@pytest.mark.parametrize("tau_s", [0.1, 0.3, 0.77])
def test_first_order_decay_settles_at_tau_ln_50(tau_s: float) -> None:
    t = np.arange(0.0, 6.0, DT)
    e0 = 0.1
    e = e0 * np.exp(-t / tau_s)
    ts = settling_time(t, e, 0.02 * e0)
    assert ts is not None
    assert abs(ts - tau_s * math.log(50.0)) <= DT
    band = 1e-3  # |e| <= 1 mm from tau ln(e0 / 1 mm) = tau ln 100 on
    tb = settling_time(t, e, band)
    assert tb is not None and abs(tb - tau_s * math.log(100.0)) <= DT
    assert settling_time(t, e, 0.5 * e[-1]) is None  # still outside at the end: not settled
    assert settling_time(t + 5.0, e, 0.02 * e0, t0=5.0) == pytest.approx(ts)


def test_settling_needs_to_stay_inside() -> None:
    t = np.arange(0.0, 4.0, DT)
    e = 0.1 * np.exp(-t / 0.2)
    e[t >= 3.0] = 0.05  # leaves the 2 % band again at 3 s and stays out
    assert settling_time(t, e, 0.002) is None
    e[t >= 3.5] = 0.0  # and comes back at 3.5 s
    assert settling_time(t, e, 0.002) == pytest.approx(3.5, abs=DT)


def test_overshoot_opposite_to_the_initial_error() -> None:
    t = np.arange(0.0, 3.0, DT)
    e = 0.1 * np.exp(-2.0 * t) * np.cos(3.0 * t)  # undershoots zero, first minimum known
    t_min = (math.pi - math.atan(2.0 / 3.0)) / 3.0  # d/dt[e^{-2t} cos 3t] = 0, first minimum
    expected = -0.1 * math.exp(-2.0 * t_min) * math.cos(3.0 * t_min)
    assert overshoot(e, float(e[0])) == pytest.approx(expected, rel=1e-5)
    assert overshoot(-e, float(-e[0])) == pytest.approx(expected, rel=1e-5)  # e(0) < 0 mirror
    assert overshoot(0.1 * np.exp(-t), 0.1) == 0.0  # monotone: no overshoot


def test_steady_state_error_is_the_mean_of_the_last_second() -> None:
    t = np.arange(0.0, 10.0, DT)
    e = 0.003 + 0.001 * np.sin(2 * math.pi * 5.0 * t) + np.where(t < 8.0, 0.05, 0.0)
    assert steady_state_error(t, e) == pytest.approx(0.003, abs=2e-6)


def test_disturbance_deviation_relative_to_the_value_at_the_window_start() -> None:
    t = np.arange(0.0, 5.0, DT)
    e = 0.01 * np.exp(-t) + 0.002 * np.exp(-(((t - 2.3) / 0.05) ** 2))
    dev, dev_t = disturbance_deviation(t, e, (2.0, 3.0))
    e2 = 0.01 * math.exp(-2.0)
    # max |e(t) - e(2)| on [2, 3]: the bump at 2.3 s on top of the decay since 2 s
    ref = np.max(np.abs(e[(t >= 2.0) & (t <= 3.0)] - e2))
    assert dev is not None and dev_t is not None
    assert dev == pytest.approx(ref, rel=1e-9)
    assert 0.002 - 0.01 * (math.exp(-2.0) - math.exp(-2.3)) - 1e-6 <= dev <= 0.002 + 1e-4
    assert dev_t == pytest.approx(2.3, abs=0.05)
    assert disturbance_deviation(t[t < 1.5], e[t < 1.5]) == (None, None)


def test_the_scaled_window_deviation_leaves_out_a_convergence_that_follows_rho() -> None:
    """An error at rho/2 (as T1's) moves with rho alone: the scaled deviation leaves that out.

    The window deviation is that shrinkage, the scaled one zero; a pulse on top of the
    shrinking error is what the scaled one measures.
    """
    t = np.arange(0.0, 5.0, DT)
    rho = rho_of(t)
    quiet = 0.5 * rho
    raw, _ = disturbance_deviation(t, quiet, (2.0, 3.0))
    shrink = 0.5 * float(rho_of(np.array([2.0]))[0] - rho_of(np.array([3.0]))[0])
    assert raw == pytest.approx(shrink, rel=1e-3), "no disturbance, and yet 1.5 mm"
    assert shrink > 1e-3
    scaled, _ = disturbance_deviation(t, quiet, (2.0, 3.0), rho=rho)
    assert scaled == pytest.approx(0.0, abs=1e-15)
    pulse = 1e-3 * np.exp(-(((t - 2.3) / 0.05) ** 2))
    dev, dev_t = disturbance_deviation(t, quiet + pulse, (2.0, 3.0), rho=rho)
    assert dev == pytest.approx(1e-3, rel=1e-6) and dev_t == pytest.approx(2.3, abs=DT)
    raw, _ = disturbance_deviation(t, quiet + pulse, (2.0, 3.0))
    assert raw is not None and raw > 1.2e-3, "the window deviation adds the shrinkage to it"
    assert disturbance_deviation(t, quiet, (2.0, 3.0), rho=np.zeros(t.size)) == (None, None)
    assert disturbance_deviation(t[t < 1.5], quiet[t < 1.5], rho=rho[t < 1.5]) == (None, None)


def test_analyze_run_reports_both_window_deviations(tmp_path: Path) -> None:
    """Per axis, per unit group and overall (the largest): the run's error sits at rho/2."""
    t = np.arange(0.0, 3.5, DT)
    rho = rho_of(t)
    e = np.stack([0.5 * rho * s for s in (1.0, 0.9, 0.8)], axis=1)
    e[:, 1] += 1e-3 * np.exp(-(((t - 2.3) / 0.05) ** 2))  # a pulse on y
    m = analyze_run(load_run(write_run_bag(tmp_path / "bag", t, e, rho)))
    x, y, _ = m.axes
    shrink = float(rho_of(np.array([2.0]))[0] - rho_of(np.array([3.0]))[0])
    assert x.disturbance_deviation == pytest.approx(0.5 * shrink, rel=1e-3)
    assert x.disturbance_deviation_scaled == pytest.approx(0.0, abs=1e-12)
    assert y.disturbance_deviation_scaled == pytest.approx(1e-3, rel=1e-6)
    assert y.disturbance_deviation_scaled_t == pytest.approx(2.3, abs=DT)
    assert m.disturbance_deviation_scaled == y.disturbance_deviation_scaled
    assert m.groups[0].disturbance_deviation_scaled == y.disturbance_deviation_scaled
    assert m.disturbance_deviation == max(a.disturbance_deviation or 0.0 for a in m.axes)
    assert m.to_dict()["axes"][1]["disturbance_deviation_scaled"] == pytest.approx(1e-3, rel=1e-6)


def test_peak_and_rms_torque_of_known_signals() -> None:
    t = np.arange(0.0, 2.0, DT)  # whole periods of 1 Hz and 5 Hz
    tau = np.stack([3.0 * np.sin(2 * math.pi * t), -4.0 * np.ones(t.size),
                    1.5 * np.cos(2 * math.pi * 5.0 * t)], axis=1)
    joints = torque_stats(TorqueSeries(t, tau, ("j1", "j2", "j3"), "test"))
    assert joints[0].peak == pytest.approx(3.0, rel=1e-5)
    assert joints[0].rms == pytest.approx(3.0 / math.sqrt(2.0), rel=1e-6)
    assert joints[1].peak == 4.0 and joints[1].rms == pytest.approx(4.0)
    assert joints[2].peak == pytest.approx(1.5) and joints[2].peak_t == 0.0
    assert joints[2].rms == pytest.approx(1.5 / math.sqrt(2.0), rel=1e-6)


@pytest.mark.parametrize("rho_inf", [1e-4, 1e-2])
def test_eq8_fit_recovers_the_funnel(rho_inf: float) -> None:
    for duration in (3.0, 10.0):
        t = np.arange(0.0, duration, DT)
        fit = fit_funnel(t, rho_of(t, rho_inf=rho_inf))
        assert fit is not None
        assert fit.rho_inf == pytest.approx(rho_inf, rel=1e-6)
        assert fit.rho_0 == pytest.approx(0.2, rel=1e-6)
        assert fit.decay_rate == pytest.approx(2.0, rel=1e-6)
    t = np.arange(0.0, 3.0, DT)
    assert fit_funnel(t, 0.2 - 0.01 * t) is None  # not of the form of eq. 8


def test_analyze_run_through_a_bag(tmp_path: Path) -> None:
    t = np.arange(0.0, 4.0, DT)
    tau_s = 0.25
    e = np.stack([0.1 * np.exp(-t / tau_s)] * 3, axis=1)
    e[:, 2] = 0.1 * np.exp(-2.0 * t) * np.cos(3.0 * t)  # overshoots: outside the M = 0 funnel
    tau = np.stack([2.0 * np.sin(2 * math.pi * t), np.ones(t.size), np.zeros(t.size)], axis=1)
    bag = write_run_bag(tmp_path / "bag", t, e, rho_of(t), tau=tau)
    m = analyze_run(load_run(bag))
    x, _, z = m.axes
    assert m.band == pytest.approx(0.01, rel=1e-6) and "rho_inf" in m.band_source
    assert x.funnel.held and x.overshoot == 0.0
    assert x.settling_2pct is not None and abs(x.settling_2pct - tau_s * math.log(50)) <= DT
    assert x.settling_band is not None and abs(x.settling_band - tau_s * math.log(10)) <= DT
    assert x.steady_state_error == pytest.approx(np.mean(e[t >= t[-1] - 1.0, 0]), rel=1e-12)
    # z crosses 0 = -M rho (M = 0) at the first zero of cos 3t: t = pi / 6
    assert not z.funnel.held and not m.funnel_held
    assert z.funnel.first_violation_t is not None
    assert math.pi / 6 <= z.funnel.first_violation_t <= math.pi / 6 + DT
    assert m.first_violation_t == z.funnel.first_violation_t
    assert m.joints[0].peak == pytest.approx(2.0, rel=1e-5)
    assert m.joints[0].rms == pytest.approx(math.sqrt(2.0), rel=1e-5)
    assert m.joints[1].rms == pytest.approx(1.0)
    assert analyze_run(load_run(bag), band=0.05).band == 0.05
    doc = m.to_dict()
    assert doc["axes"][2]["funnel"]["held"] is False


def test_default_band_without_a_recoverable_rho_inf(tmp_path: Path) -> None:
    t = np.arange(0.0, 2.0, DT)
    e = np.stack([0.1 * np.exp(-t / 0.2)] * 3, axis=1)
    bag = write_run_bag(tmp_path / "bag", t, e, np.full(t.size, 0.2))  # constant rho: no eq. 8
    m = analyze_run(load_run(bag))
    assert m.funnel_fit is None and m.band == DEFAULT_BAND_M
    with pytest.raises(ValueError, match="band"):
        analyze_run(load_run(bag), band=0.0)


def test_peak_speed_and_torque_rate_of_known_signals() -> None:
    """The step from zero counts when the record starts at the run's start, not mid-run."""
    t = np.arange(0.0, 1.0, DT)
    names = ("joint_1", "joint_2")
    v = np.stack([np.sin(2 * math.pi * t), -3.0 * t], axis=1)  # joint_2 reaches 2.997 rad/s
    tau = np.stack([np.full(t.size, 0.7), np.where(t >= 0.5, 2.0, 1.0)], axis=1)
    stats, from_zero = joint_limit_stats(
        VelocitySeries(t, v, names), TorqueSeries(t, tau, names, "test"),
        {"joint_1": 2.0, "joint_2": 2.5}, torque_rate_limit=900.0)
    j1, j2 = stats
    assert from_zero
    assert j1.peak_speed == pytest.approx(1.0, abs=1e-5) and j1.velocity_limit == 2.0
    assert not j1.speed_exceeded
    assert j2.peak_speed == pytest.approx(2.997) and j2.speed_exceeded
    assert j1.peak_torque_rate == pytest.approx(700.0) and j1.peak_torque_rate_t == 0.0
    assert not j1.torque_rate_exceeded, "0.7 N m from zero in one period: 700 N m/s"
    assert j2.peak_torque_rate == pytest.approx(1000.0) and j2.torque_rate_exceeded
    assert j2.peak_torque_rate_t == pytest.approx(0.0), "1 N m from zero, as the step at 0.5 s"
    late = t + 2.0  # a bag that starts mid-run: no step from zero
    stats, from_zero = joint_limit_stats(None, TorqueSeries(late, tau, names, "test"), None)
    assert not from_zero and math.isnan(stats[0].peak_speed)
    assert stats[0].peak_torque_rate == 0.0 and stats[1].peak_torque_rate == pytest.approx(1000.0)
    assert stats[1].peak_torque_rate_t == pytest.approx(2.5)
    assert math.isnan(stats[0].velocity_limit), "no URDF given"
    unlimited, _ = joint_limit_stats(VelocitySeries(t, v, names), None, {"joint_1": 0.0})
    assert unlimited[0].velocity_limit == math.inf and not unlimited[0].speed_exceeded
    assert math.isnan(unlimited[1].velocity_limit)
    unjudged, _ = joint_limit_stats(None, TorqueSeries(t, tau, names, "test"), None,
                                    torque_rate_limit=0.0)
    assert unjudged[1].peak_torque_rate == pytest.approx(1000.0), "reported"
    assert not any(j.torque_rate_exceeded for j in unjudged), "0: not judged"
    by_default, _ = joint_limit_stats(None, TorqueSeries(t, 1e3 * tau, names, "test"), None)
    assert not any(j.torque_rate_exceeded for j in by_default), "the library knows no robot"
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match=r"torque_rate_limit=.* must be finite and >= 0"):
            joint_limit_stats(None, None, None, torque_rate_limit=bad)
