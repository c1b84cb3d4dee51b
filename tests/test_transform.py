r"""Barrier transform (pinbarrier/transform.py): properties, and the seed's printed eqs. (12)-(14).

Tolerances follow floating-point conditioning, not convenience: a value ``z`` inside ``(a, A)``
is stored to about ``eps·(|a| + |A|)``, and ``B`` amplifies that by ``dB/dz = 1/K``.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import pinbarrier as pb
from pinbarrier import BarrierTransform, seed

EPS = np.finfo(float).eps


@st.composite
def intervals(draw: st.DrawFn, contain_zero: bool | None = None) -> tuple[float, float]:
    """``(a, A)`` with a < A, width in [1e-2, 50]; ``contain_zero`` forces 0 inside (True) or outside (False)."""
    if contain_zero:
        return -draw(st.floats(0.01, 30.0)), draw(st.floats(0.01, 30.0))
    w = draw(st.floats(0.01, 50.0))
    if contain_zero is False:
        if draw(st.booleans()):
            a = draw(st.floats(0.001, 50.0))
        else:
            a = -draw(st.floats(0.001, 50.0)) - w
        return a, a + w
    a = draw(st.floats(-60.0, 50.0))
    if a < 0 < a + w:  # centre 0: keep it off the ends (see well_centered)
        assume(min(-a, a + w) >= 1e-9 * w)
    return a, a + w


def well_centered(tr: BarrierTransform) -> bool:
    """The centre c (0 or the midpoint) not absurdly near an end (hypothesis finds a = -1e-308 < 0 < A):
    there the offset κ = ln((c - a)/(A - c)) is ~ -700 and B^{-1}(0) = c underflows onto the end."""
    c, a, A = tr.center[0], tr.lower[0], tr.upper[0]
    return min(c - a, A - c) >= 1e-9 * (A - a)


def scale(a: float, A: float) -> float:
    return abs(a) + abs(A) + 1.0


# ---------------------------------------------------------------- seed eqs. (12)-(14), printed
def seed_eq12(z: np.ndarray, a: float, A: float) -> np.ndarray:
    """Eq. (12) with the erratum x -> z: B(z; a, A) = ln( (A/a) (a - z)/(A - z) )."""
    return np.log((A / a) * (a - z) / (A - z))


def seed_eq13(y: np.ndarray, a: float, A: float) -> np.ndarray:
    """Eq. (13): B^{-1}(y) = aA (e^{-y/2} - e^{y/2}) / (A e^{-y/2} - a e^{y/2})."""
    return a * A * (np.exp(-y / 2) - np.exp(y / 2)) / (A * np.exp(-y / 2) - a * np.exp(y / 2))


def seed_eq14(y: np.ndarray, a: float, A: float) -> np.ndarray:
    """Eq. (14): dB^{-1}/dy = (A a^2 - a A^2) / (a^2 e^y - 2aA + A^2 e^{-y})."""
    return (A * a**2 - a * A**2) / (a**2 * np.exp(y) - 2 * a * A + A**2 * np.exp(-y))


@settings(max_examples=200, deadline=None)
@given(iv=intervals(contain_zero=True), u=st.floats(0.001, 0.999), y=st.floats(-30.0, 30.0))
def test_seed_equations_12_13_14_reproduced_for_center_zero(iv: tuple[float, float], u: float, y: float) -> None:
    a, A = iv
    tr = BarrierTransform([a], [A])
    assert tr.center[0] == 0.0  # the seed's form: B(0) = 0
    z = np.array([a + u * (A - a)])
    assert tr.forward(z)[0] == pytest.approx(seed_eq12(z, a, A)[0], rel=1e-9, abs=1e-9)
    yy = np.array([y])
    assert tr.inverse(yy)[0] == pytest.approx(seed_eq13(yy, a, A)[0], rel=1e-9, abs=1e-12 * scale(a, A))
    K_seed = seed_eq14(yy, a, A)[0]
    assert tr.dinverse(yy)[0] == pytest.approx(K_seed, rel=1e-8, abs=1e-300)
    # B(0) = ln(-a) - ln(A) - μ: each log is rounded, so the zero holds to a few eps times their sizes
    # ((a, A) = (-29.875, 0.01) gives -1.8e-15, 8 eps, with logs of 3.4, 4.6 and 8.0)
    logs = abs(np.log(-a)) + abs(np.log(A)) + abs(tr.mu[0])
    assert tr.forward(np.zeros(1))[0] == pytest.approx(0.0, abs=4 * EPS * (1.0 + logs))


def test_seed_bounds_eq49_center_zero_and_known_values() -> None:
    """Eq. (49) intervals: B(0) = 0, and one value of each printed formula by hand."""
    b = seed.bounds()
    np.testing.assert_array_equal(b.position.center, [0.0, 0.0])
    a, A = -4.4, 4.1
    # z = 1: ln((4.1/-4.4) * (-5.4)/(3.1)) = ln(1.6231...)
    assert b.position.forward([1.0, 0.0])[0] == pytest.approx(np.log(4.1 / 4.4 * 5.4 / 3.1), rel=1e-14)
    assert b.position.inverse([0.7, 0.0])[0] == pytest.approx(seed_eq13(np.array(0.7), a, A), rel=1e-13)


# ---------------------------------------------------------------- round trips
@settings(max_examples=300, deadline=None)
@given(iv=intervals(), u=st.floats(1e-6, 1 - 1e-6))
def test_inverse_of_forward_is_identity_inside(iv: tuple[float, float], u: float) -> None:
    a, A = iv
    tr = BarrierTransform([a], [A])
    z = np.array([a + u * (A - a)])
    if not a < z[0] < A:
        return
    y = tr.forward(z)
    assert np.isfinite(y).all()
    # y carries the rounding of the offset κ = B_0(c) too (large when c is a hair from an end)
    kappa = abs(np.log((tr.center[0] - a) / (A - tr.center[0])))
    tol = 16 * EPS * (scale(a, A) + (abs(y[0]) + kappa) * tr.dinverse(y)[0])
    assert tr.inverse(y)[0] == pytest.approx(z[0], abs=tol)


@settings(max_examples=300, deadline=None)
@given(iv=intervals(), y=st.floats(-25.0, 25.0))
def test_forward_of_inverse_is_identity_for_moderate_y(iv: tuple[float, float], y: float) -> None:
    a, A = iv
    tr = BarrierTransform([a], [A])
    assert well_centered(tr)
    z = tr.inverse(np.array([y]))
    assert tr.contains(z).all()
    # error in z (a few ulps of the interval's scale) amplified by dB/dz
    tol = 16 * EPS * scale(a, A) * tr.dforward(z)[0] + 1e-12
    assert tr.forward(z)[0] == pytest.approx(y, abs=tol)


# ---------------------------------------------------------------- monotone, derivatives
@settings(max_examples=200, deadline=None)
@given(iv=intervals(), y1=st.floats(-40.0, 40.0), y2=st.floats(-40.0, 40.0))
def test_monotone(iv: tuple[float, float], y1: float, y2: float) -> None:
    a, A = iv
    tr = BarrierTransform([a], [A])
    lo, hi = sorted((y1, y2))
    z_lo, z_hi = tr.inverse([lo])[0], tr.inverse([hi])[0]
    assert z_lo <= z_hi
    if hi - lo > 1e-6 and abs(lo) < 20 and abs(hi) < 20:
        assert z_lo < z_hi
        assert tr.forward([z_lo])[0] < tr.forward([z_hi])[0]
    assert (tr.dinverse(np.array([lo, hi])) >= 0).all()


@settings(max_examples=200, deadline=None)
@given(iv=intervals(), y=st.floats(-15.0, 15.0))
def test_dinverse_matches_finite_differences(iv: tuple[float, float], y: float) -> None:
    a, A = iv
    tr = BarrierTransform([a], [A])
    h = 1e-5
    fd = (tr.inverse([y + h])[0] - tr.inverse([y - h])[0]) / (2 * h)
    K = tr.dinverse([y])[0]
    # truncation h^2 K'''/6 <= h^2 (A - a), rounding eps·scale/h
    assert K == pytest.approx(fd, abs=(A - a) * h**2 + 4 * EPS * scale(a, A) / h)


@settings(max_examples=200, deadline=None)
@given(iv=intervals(), y=st.floats(-40.0, 40.0))
def test_dinverse_at_equals_dinverse_of_forward(iv: tuple[float, float], y: float) -> None:
    a, A = iv
    tr = BarrierTransform([a], [A])
    z = tr.inverse([y])
    if not tr.contains(z).all():  # rounded onto an end: K = 0 there, dinverse_at gives 0 too
        assert tr.dinverse_at(z)[0] == 0.0
        return
    K_z, K_y = tr.dinverse_at(z)[0], tr.dinverse(tr.forward(z))[0]
    # both are (z - a)(A - z)/(A - a); z is known to eps·scale, so (z-a) and (A-z) relatively to eps·scale/(z-a)
    rel = 8 * EPS * scale(a, A) / min(z[0] - a, A - z[0])
    assert K_z == pytest.approx(K_y, rel=rel, abs=1e-300)
    assert tr.dforward(z)[0] == pytest.approx(1.0 / K_z, rel=1e-12)


@settings(max_examples=200, deadline=None)
@given(iv=intervals(), y=st.floats(-15.0, 15.0))
def test_curvature_is_dlogK_dy(iv: tuple[float, float], y: float) -> None:
    a, A = iv
    tr = BarrierTransform([a], [A])
    h = 1e-5
    fd = (np.log(tr.dinverse([y + h])[0]) - np.log(tr.dinverse([y - h])[0])) / (2 * h)
    rho = tr.curvature([y])[0]
    assert -1.0 <= rho <= 1.0
    assert rho == pytest.approx(fd, abs=1e-7)
    z = tr.inverse([y])
    assert tr.curvature_at(z)[0] == pytest.approx(rho, abs=1e-9 * scale(a, A) / (A - a))


@settings(max_examples=100, deadline=None)
@given(w=st.floats(0.01, 50.0), y=st.floats(0.0, 700.0))
def test_dinverse_symmetric_and_accurate_far_out(w: float, y: float) -> None:
    """For a symmetric interval K(y) = K(-y): both tails keep full relative precision."""
    tr = BarrierTransform([-w], [w])
    K_plus, K_minus = tr.dinverse([y])[0], tr.dinverse([-y])[0]
    exact = 2 * w * np.exp(-y) / (1 + np.exp(-y)) ** 2
    assert K_plus == pytest.approx(exact, rel=1e-12, abs=1e-320)
    assert K_minus == pytest.approx(exact, rel=1e-12, abs=1e-320)


# ---------------------------------------------------------------- ends and huge inputs
@settings(max_examples=100, deadline=None)
@given(iv=intervals())
def test_infinite_at_the_ends(iv: tuple[float, float]) -> None:
    a, A = iv
    tr = BarrierTransform([a], [A])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        y = tr.forward(np.array([a, A]).reshape(2, 1))
    assert y[0, 0] == -np.inf and y[1, 0] == np.inf
    # just inside: huge but finite, with the right sign
    inner = tr.forward(np.array([[np.nextafter(a, A)], [np.nextafter(A, a)]]))
    assert np.isfinite(inner).all() and inner[0, 0] < -10 and inner[1, 0] > 10
    assert tr.dforward(np.array([[a], [A]])).ravel().tolist() == [np.inf, np.inf]


@pytest.mark.parametrize("y", [1e300, -1e300, 1e20, -1e20, 800.0, -800.0, np.finfo(float).max])
def test_finite_without_warnings_for_huge_y(y: float) -> None:
    tr = BarrierTransform([-3.0718, -1.0, 0.5], [-0.0698, 2.0, 7.0])
    yy = np.full(3, y)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any overflow/invalid RuntimeWarning fails the test
        with np.errstate(all="raise"):
            z, K, rho = tr.inverse(yy), tr.dinverse(yy), tr.curvature(yy)
    for arr in (z, K, rho):
        assert np.isfinite(arr).all()
    end = tr.upper if y > 0 else tr.lower
    np.testing.assert_allclose(z, end, rtol=0, atol=1e-12)
    assert (z >= tr.lower).all() and (z <= tr.upper).all()
    assert (K >= 0).all() and (K < 1e-100).all()
    np.testing.assert_array_equal(rho, -np.sign(y) * np.ones(3))


def test_intervals_without_zero_are_centered_at_the_midpoint() -> None:
    """Panda joint 4 is [-3.0718, -0.0698]: 0 is outside, the midpoint maps to 0."""
    tr = BarrierTransform([-3.0718, 0.5, -1.0], [-0.0698, 7.0, 2.0])
    mid = np.array([0.5 * (-3.0718 - 0.0698), 3.75, 0.0])
    np.testing.assert_allclose(tr.center, mid)
    np.testing.assert_allclose(tr.forward(mid), 0.0, atol=1e-15)
    np.testing.assert_allclose(tr.inverse(np.zeros(3)), mid, atol=1e-15)
    # midpoint centering makes K largest, and equal to (A - a)/4, at y = 0
    np.testing.assert_allclose(tr.dinverse(np.zeros(3))[:2], [(3.0718 - 0.0698) / 4, 6.5 / 4])


def test_panda_joint4_bounds_from_urdf_use_midpoint(panda: pb.Robot) -> None:
    b = pb.JointBounds.from_robot(panda)
    j4 = panda.joint_names.index("panda_joint4")
    assert b.position.center[j4] == pytest.approx(0.5 * (-3.0718 - 0.0698))
    assert b.position.center[0] == 0.0  # joint 1 contains 0: seed form


def test_explicit_center() -> None:
    tr = BarrierTransform([-1.0], [3.0], center=[2.0])
    assert tr.forward([2.0])[0] == pytest.approx(0.0, abs=1e-15)
    with pytest.raises(pb.BoundsError, match="center 5"):
        BarrierTransform([-1.0], [3.0], center=[5.0])


def test_unbounded_components_are_identity() -> None:
    tr = BarrierTransform([-np.inf, -1.0], [np.inf, 1.0])
    z = np.array([123.4, 0.5])
    y = tr.forward(z)
    assert y[0] == 123.4
    assert tr.inverse(y)[0] == 123.4
    assert tr.dinverse(y)[0] == 1.0 and tr.dinverse_at(z)[0] == 1.0 and tr.dforward(z)[0] == 1.0
    assert tr.curvature(y)[0] == 0.0 and tr.curvature_at(z)[0] == 0.0
    assert tr.contains(np.array([1e300, 0.0])).tolist() == [True, True]
    assert not tr.contains(np.array([np.inf, 0.0]))[0]
    assert not tr.bounded[0] and tr.bounded[1]


def test_outside_the_interval_is_not_contained_and_forward_is_nan() -> None:
    tr = BarrierTransform([-1.0], [1.0])
    assert not tr.contains([1.5])[0] and not tr.contains([1.0])[0]
    assert np.isnan(tr.forward([1.5])[0])


@pytest.mark.parametrize(
    ("lower", "upper", "match"),
    [
        ([1.0], [1.0], "component 0: lower 1 must be < upper 1"),
        ([0.0, 2.0], [1.0, -2.0], "component 1: lower 2 must be < upper -2"),
        ([np.nan], [1.0], "NaN"),
        ([0.0], [np.nan], "NaN"),
        ([0.0, 1.0], [1.0], "same shape"),
        ([[0.0]], [[1.0]], "1-D"),
    ],
)
def test_bad_bounds_raise(lower: list, upper: list, match: str) -> None:
    with pytest.raises(pb.BoundsError, match=match):
        BarrierTransform(lower, upper)
    assert issubclass(pb.BoundsError, pb.PinbarrierError)


def test_vectorised_matches_scalar() -> None:
    lo, up = np.array([-2.0, 0.1, -5.0]), np.array([1.0, 0.9, -4.0])
    tr = BarrierTransform(lo, up)
    y = np.array([0.3, -2.0, 7.0])
    z = tr.inverse(y)
    for i in range(3):
        one = BarrierTransform(lo[i : i + 1], up[i : i + 1])
        assert one.inverse(y[i : i + 1])[0] == z[i]
        assert one.dinverse(y[i : i + 1])[0] == tr.dinverse(y)[i]


@settings(max_examples=100, deadline=None)
@given(iv=intervals(contain_zero=False), y=st.floats(-20.0, 20.0))
def test_intervals_without_zero_property(iv: tuple[float, float], y: float) -> None:
    """0 outside (a, A): B(midpoint) = 0, B is odd about the midpoint, K symmetric."""
    a, A = iv
    tr = BarrierTransform([a], [A])
    m = 0.5 * (a + A)
    assert tr.center[0] == pytest.approx(m)
    z_plus, z_minus = tr.inverse([y])[0], tr.inverse([-y])[0]
    assert z_plus - m == pytest.approx(m - z_minus, abs=16 * EPS * scale(a, A))
    assert tr.dinverse([y])[0] == pytest.approx(tr.dinverse([-y])[0], rel=1e-9)
