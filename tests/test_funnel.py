"""The performance function rho(t) of eq. (8)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ppc_controller_pkg.core.errors import ParameterError
from ppc_controller_pkg.core.law.funnel import PerformanceFunnel

pytestmark = pytest.mark.core

FUNNELS = [PerformanceFunnel(0.2, 1e-4, 2.0), PerformanceFunnel(0.2, 0.01, 2.0),
           PerformanceFunnel(1.5, 0.3, 0.25)]
IDS = ["paper", "paper_1khz", "slow"]


@pytest.mark.parametrize("f", FUNNELS, ids=IDS)
def test_starts_at_rho_0_and_tends_to_rho_inf(f: PerformanceFunnel) -> None:
    assert f.rho(0.0) == f.rho_0
    assert f.rho(-3.0) == f.rho_0  # before the goal the funnel has not started
    late = 30.0 / f.decay_rate  # exp(-30) = 9e-14 of the span is left
    assert f.rho(late) - f.rho_inf == pytest.approx((f.rho_0 - f.rho_inf) * math.exp(-30.0),
                                                    rel=1e-3)
    assert f.rho(1e6) == f.rho_inf  # the limit, to the last bit
    t = np.linspace(0.0, late, 2001)
    rho = np.array([f.rho(float(ti)) for ti in t])
    assert np.all(np.diff(rho) < 0.0)  # strictly decreasing
    assert np.all(rho > f.rho_inf)


@pytest.mark.parametrize("f", FUNNELS, ids=IDS)
def test_rho_dot_is_the_derivative(f: PerformanceFunnel) -> None:
    h = 1e-6
    for t in np.linspace(1e-3, 5.0 / f.decay_rate, 200):
        fd = (f.rho(t + h) - f.rho(t - h)) / (2.0 * h)
        # Central differences: truncation l^3 span h^2/6 and rounding 1e-16 rho_0 / h.
        assert f.rho_dot(t) == pytest.approx(fd, rel=1e-6, abs=1e-9)
    assert f.rho_dot(-1.0) == 0.0
    assert f.rho_dot(0.0) == -f.decay_rate * (f.rho_0 - f.rho_inf)


@pytest.mark.parametrize("f", FUNNELS, ids=IDS)
def test_rho_and_rate_equals_the_two_calls_bit_for_bit(f: PerformanceFunnel) -> None:
    for t in (-1.0, 0.0, 1e-9, 0.3, 2.0, 17.0):
        assert f.rho_and_rate(t) == (f.rho(t), f.rho_dot(t))


@pytest.mark.parametrize("f", FUNNELS, ids=IDS)
def test_time_to_reach_inverts_rho(f: PerformanceFunnel) -> None:
    for t in np.linspace(0.0, 8.0 / f.decay_rate, 50):
        rho = f.rho(float(t))
        assert f.time_to_reach(rho) == pytest.approx(t, rel=1e-9, abs=1e-9)
    assert f.time_to_reach(f.rho_0) == 0.0
    assert f.time_to_reach(2.0 * f.rho_0) == 0.0
    assert f.time_to_reach(f.rho_inf) == math.inf
    assert f.time_to_reach(0.5 * f.rho_inf) == math.inf


def test_time_to_reach_refuses_nan() -> None:
    with pytest.raises(ParameterError, match="rho=nan"):
        FUNNELS[0].time_to_reach(math.nan)


@pytest.mark.parametrize(
    ("args", "pattern"),
    [
        ((0.2, 0.3, 2.0), r"rho_inf=0\.3 must be < rho_0=0\.2 \(eq\. 8\)"),
        ((0.2, 0.2, 2.0), r"rho_inf=0\.2 must be < rho_0=0\.2"),
        ((0.2, 0.0, 2.0), r"rho_inf=0\.0 must be > 0"),
        ((0.2, -1e-3, 2.0), r"rho_inf=-0\.001 must be > 0"),
        ((0.2, 0.01, 0.0), r"l=0\.0 must be > 0"),
        ((0.2, 0.01, -2.0), r"l=-2\.0 must be > 0"),
        ((math.nan, 0.01, 2.0), r"rho_0=nan must be finite"),
        ((0.2, math.nan, 2.0), r"rho_inf=nan must be finite"),
        ((0.2, 0.01, math.nan), r"l=nan must be finite"),
        ((math.inf, 0.01, 2.0), r"rho_0=inf must be finite"),
    ],
)
def test_invalid_parameters_name_the_value_and_the_rule(args: tuple[float, float, float],
                                                        pattern: str) -> None:
    with pytest.raises(ParameterError, match=pattern):
        PerformanceFunnel(*args)
