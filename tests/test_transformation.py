"""The error transformations T1 (eq. 9) and T2 (eq. 10): the properties eq. (7), (12), (31) need."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ppc_controller_pkg.core.errors import ParameterError
from ppc_controller_pkg.core.law.transformation import (
    T1,
    T2,
    ErrorTransformation,
    branch_from_initial_error,
    interval,
    make_transformation,
)

pytestmark = pytest.mark.core

T1_M = (0.0, 0.1, 0.5, 1.0)
T2_M = (0.1, 0.5, 1.0)
CASES = [(T1(), m) for m in T1_M] + [(T2(), m) for m in T2_M]
IDS = [f"{tr.name}-M{m}-" for tr, m in CASES]
BRANCHES = (1.0, -1.0)


def _bounds(branch: float, m: float) -> tuple[float, float]:
    lo, hi = interval(np.array([branch]), np.array([m]))
    return float(lo[0]), float(hi[0])


def _grid(branch: float, m: float, n: int, *, inset: float) -> np.ndarray:
    """``n`` sorted points of the open interval, ``inset`` of its width away from each end."""
    lo, hi = _bounds(branch, m)
    return lo + (hi - lo) * np.linspace(inset, 1.0 - inset, n)


def _eval(tr: ErrorTransformation, x: np.ndarray, branch: float, m: float,
          derivative: bool = False) -> np.ndarray:
    b, mm = np.full(x.shape, branch), np.full(x.shape, m)
    return tr.derivative(x, b, mm) if derivative else tr.value(x, b, mm)


def test_interval_and_branch_follow_eq_7() -> None:
    branch = branch_from_initial_error(np.array([0.0, -1e-300, 0.1, -0.1]))
    np.testing.assert_array_equal(branch, [1.0, -1.0, 1.0, -1.0])
    lo, hi = interval(np.array([1.0, -1.0]), np.array([0.3, 0.3]))
    np.testing.assert_array_equal(lo, [-0.3, -1.0])
    np.testing.assert_array_equal(hi, [1.0, 0.3])


@pytest.mark.parametrize("branch", BRANCHES)
@pytest.mark.parametrize(("tr", "m"), CASES, ids=IDS)
def test_inverse_round_trip_on_random_points(tr: ErrorTransformation, m: float, branch: float) -> None:
    rng = np.random.default_rng(20240 + int(10 * m) + (0 if branch > 0 else 7))
    lo, hi = _bounds(branch, m)
    x = lo + (hi - lo) * rng.uniform(1e-6, 1.0 - 1e-6, size=2000)
    b, mm = np.full(x.shape, branch), np.full(x.shape, m)
    back = tr.inverse(tr.value(x, b, mm), b, mm)
    # |x| <= 1: an absolute tolerance of 1e-12 is about 5,000 ulp of the largest point.
    np.testing.assert_allclose(back, x, rtol=0.0, atol=1e-12)
    assert np.all((back > lo) & (back < hi))


@pytest.mark.parametrize("branch", BRANCHES)
@pytest.mark.parametrize(("tr", "m"), CASES, ids=IDS)
def test_strictly_increasing(tr: ErrorTransformation, m: float, branch: float) -> None:
    x = _grid(branch, m, 4001, inset=1e-9)
    values = _eval(tr, x, branch, m)
    assert np.all(np.isfinite(values))
    assert np.all(np.diff(values) > 0.0)
    assert np.all(_eval(tr, x, branch, m, derivative=True) > 0.0)


@pytest.mark.parametrize("branch", BRANCHES)
@pytest.mark.parametrize(("tr", "m"), CASES, ids=IDS)
def test_derivative_matches_central_differences(tr: ErrorTransformation, m: float,
                                                branch: float) -> None:
    x = _grid(branch, m, 301, inset=0.01)
    h = 1e-6
    fd = (_eval(tr, x + h, branch, m) - _eval(tr, x - h, branch, m)) / (2.0 * h)
    # Truncation h^2 T'''/6 <= 1e-12 * 2/0.01^3 and rounding 1e-16 |T| / h stay below 1e-6 of T'.
    np.testing.assert_allclose(_eval(tr, x, branch, m, derivative=True), fd, rtol=1e-6, atol=0.0)


@pytest.mark.parametrize("branch", BRANCHES)
@pytest.mark.parametrize(("tr", "m"), CASES, ids=IDS)
def test_unbounded_toward_both_ends(tr: ErrorTransformation, m: float, branch: float) -> None:
    lo, hi = _bounds(branch, m)
    width = hi - lo
    d = width * 10.0 ** -np.arange(1, 13)  # 0.1 ... 1e-12 of the width from the end
    top = _eval(tr, hi - d, branch, m)
    bottom = _eval(tr, lo + d, branch, m)
    # Each decade closer to an end adds at least ln(10) - 0.1 to |T|: no finite bound exists.
    assert np.all(np.diff(top) >= math.log(10.0) - 0.1)
    assert np.all(np.diff(bottom) <= -(math.log(10.0) - 0.1))
    assert top[-1] > 25.0 and bottom[-1] < -25.0


@pytest.mark.parametrize("branch", BRANCHES)
@pytest.mark.parametrize("m", T2_M)
def test_t2_sector_inequality_31(m: float, branch: float) -> None:
    tr = T2()
    x = np.concatenate([_grid(branch, m, 5001, inset=1e-6), [0.0, branch * (1.0 - m) / 2.0]])
    bound = 4.0 / (m + 1.0)
    value, slope = _eval(tr, x, branch, m), _eval(tr, x, branch, m, derivative=True)
    # Equality is reached at u = (1 - M)/2 for the slope and at x = 0 for the value. The
    # tolerance is rounding: 1e-12 relative, plus 1e-15 absolute for T near 0, where ln of a
    # ratio close to 1 carries an absolute error of about 1e-16.
    assert np.all(np.abs(value) >= bound * np.abs(x) * (1.0 - 1e-12) - 1e-15)
    assert np.all(slope >= bound * (1.0 - 1e-12))
    assert float(np.min(slope)) == pytest.approx(bound, rel=1e-12)


def test_t1_is_not_in_the_sector() -> None:
    """The sector check above can fail: T1 with M = 0 vanishes at x = 1/2 (it is shifted)."""
    x = np.array([0.5])
    assert abs(_eval(T1(), x, 1.0, 0.0)[0]) < 4.0 * 0.5 / 1.0
    np.testing.assert_allclose(T1().zero(np.array([1.0, -1.0]), np.array([0.0, 0.0])), [0.5, -0.5])
    np.testing.assert_array_equal(T2().zero(np.array([1.0, -1.0]), np.array([0.1, 0.1])), [0.0, 0.0])


@pytest.mark.parametrize(("tr", "m"), CASES, ids=IDS)
def test_zero_is_a_root(tr: ErrorTransformation, m: float) -> None:
    for branch in BRANCHES:
        z = tr.zero(np.array([branch]), np.array([m]))
        assert abs(_eval(tr, z, branch, m)[0]) <= 1e-15


@pytest.mark.parametrize(("tr", "m"), CASES, ids=IDS)
def test_scalar_and_array_forms_agree(tr: ErrorTransformation, m: float) -> None:
    rng = np.random.default_rng(7)
    for branch in BRANCHES:
        lo, hi = _bounds(branch, m)
        x = lo + (hi - lo) * rng.uniform(1e-6, 1.0 - 1e-6, size=200)
        b, mm = np.full(x.shape, branch), np.full(x.shape, m)
        value, slope = tr.value_and_derivative(x, b, mm)
        np.testing.assert_array_equal(value, tr.value(x, b, mm))
        np.testing.assert_array_equal(slope, tr.derivative(x, b, mm))
        pairs = np.array([tr.value_and_derivative_scalar(float(xi), branch, m) for xi in x])
        # math.log and numpy's log may differ by an ulp: 1e-14 relative (plus 1e-15 near T = 0).
        np.testing.assert_allclose(pairs[:, 0], value, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(pairs[:, 1], slope, rtol=1e-14, atol=0.0)


@pytest.mark.parametrize(("tr", "m"), CASES, ids=IDS)
def test_inverse_of_absurd_values_is_clamped_to_the_closed_interval(tr: ErrorTransformation,
                                                                    m: float) -> None:
    eps = np.array([-1e9, -1e300, -np.inf, 1e9, 1e300, np.inf])
    for branch in BRANCHES:
        lo, hi = _bounds(branch, m)
        x = tr.inverse(eps, np.full(eps.shape, branch), np.full(eps.shape, m))
        assert np.all(np.isfinite(x))
        np.testing.assert_array_equal(x, [lo, lo, lo, hi, hi, hi])
    assert np.isnan(tr.inverse(np.array([np.nan]), np.array([1.0]), np.array([m]))[0])


def test_t2_refuses_m_zero() -> None:
    with pytest.raises(ParameterError, match=r"M=0\.0 must be > 0 with T2"):
        T2().check_m(0.0)
    T1().check_m(0.0)  # T1 admits zero overshoot


@pytest.mark.parametrize("m", [-0.1, 1.5, math.nan, math.inf])
@pytest.mark.parametrize("tr", [T1(), T2()], ids=["T1", "T2"])
def test_m_outside_0_1_is_refused(tr: ErrorTransformation, m: float) -> None:
    with pytest.raises(ParameterError, match=rf"M={m} must be in \[0, 1\]"):
        tr.check_m(m)


@pytest.mark.parametrize("name", ["T3", "t1", "", None, ["T1"]])
def test_make_transformation_refuses_unknown_names(name: object) -> None:
    with pytest.raises(ParameterError, match=r"transformation=.* must be one of \['T1', 'T2'\]"):
        make_transformation(name)  # type: ignore[arg-type]  # wrong types on purpose


def test_make_transformation_knows_t1_and_t2() -> None:
    assert isinstance(make_transformation("T1"), T1)
    assert isinstance(make_transformation("T2"), T2)
