"""The certified safety layer (docs/theory.md §8): each inequality of the proof on random inputs, then closed loops."""

from __future__ import annotations

import functools
import itertools
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from conftest import Reckless
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import pinbarrier as pb
from pinbarrier.errors import NotCertifiedError, PinbarrierError, UncertaintyError
from pinbarrier.safety import PlantSet, SafetyFilter, Uncertainty, certify, holding_bound, moving_mass
from pinbarrier.safety.design import BRAKE
from pinbarrier.safety.filter import delay_offsets
from pinbarrier.safety.loop import run_loop
from pinbarrier.safety.plant_set import drift_bound, payload_monomials
from pinbarrier.safety.viability import (
    acceleration_box,
    envelope_max,
    position_limit,
    viability_limit,
    viable,
)

SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
T = 1e-3
seeds = st.integers(0, 2**32 - 1)


@functools.cache
def robot(name: str) -> pb.Robot:
    return pb.Robot.from_urdf(pb.bundled_urdf("two_link")) if name == "two_link" else pb.Robot.from_example(name)


def slow_bounds(r: pb.Robot, velocity: float) -> pb.JointBounds:
    b = pb.JointBounds.from_robot(r, margin=0.05)
    return pb.JointBounds(b.q_lower, b.q_upper, velocity * b.dq_lower, velocity * b.dq_upper, b.joint_names)


def exact_piecewise(q: float, v: float, accs: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Exact motion under a piecewise-constant acceleration: (max q, min q, final q, final v) including the
    extremum inside each piece."""
    h = T / len(accs)
    qmax = qmin = q
    for a in accs:
        qmax = max(qmax, float(envelope_max(q, v, a, h)))
        qmin = min(qmin, float(-envelope_max(-q, -v, -a, h)))
        q, v = q + v * h + 0.5 * a * h * h, v + a * h
    return np.array(qmax), np.array(qmin), q, v


# ---------------------------------------------------------------------------------------------- uncertainty
def test_uncertainty_validates_and_reads_toml_dict() -> None:
    r = robot("two_link")
    u = Uncertainty.from_dict(r, {"scale": [0.9, 1.1], "payload_fraction": 0.1, "push": [1.0, 0.5], "pickup": True})
    assert u.payload_mass == pytest.approx(0.1 * moving_mass(r))
    assert u.payload_joint == r.joint_names[-1] and u.pickup and u.push.tolist() == [1.0, 0.5]
    with pytest.raises(UncertaintyError, match="0 < s_lo"):
        Uncertainty.for_robot(r, scale=(0.0, 1.2))
    with pytest.raises(UncertaintyError, match="joint1"):
        Uncertainty.for_robot(r, push=[-1.0, 0.0])
    with pytest.raises(UncertaintyError, match="not a joint"):
        Uncertainty.for_robot(r, payload_joint="nope")
    with pytest.raises(UncertaintyError, match="unknown"):
        Uncertainty.for_robot(r, payload=1.0)
    with pytest.raises(PinbarrierError, match="along y"):
        Uncertainty.for_robot(r, com_lower=(0, 1, 0), com_upper=(0, 0, 0))
    timed = Uncertainty.from_dict(r, {"late": 5e-4, "delay": 2e-4})
    assert timed.horizon(1e-3) == pytest.approx(1.7e-3) and timed.variable_timing
    assert timed.as_dict()["late"] == 5e-4 and not Uncertainty.for_robot(r).variable_timing
    for key, bad in (("late", -1e-3), ("delay", float("nan"))):
        with pytest.raises(UncertaintyError, match=key):
            Uncertainty.for_robot(r, **{key: bad})


def test_check_cli_takes_the_timing(capsys: pytest.CaptureFixture[str]) -> None:
    """``pinbarrier check --late --delay``: the declared timing reaches the certificate; a bad one is an input
    error (exit 2) that names it."""
    from pinbarrier.cli import main

    args = ["check", "two_link", "--velocity-scale", "0.5", "--fraction", "0.5", "--duration", "0.2"]
    assert main([*args, "--late", "5e-4", "--delay", "2e-4"]) == 0
    out = capsys.readouterr().out
    assert "'late': 0.0005" in out and "'delay': 0.0002" in out and "CERTIFIED" in out
    assert main([*args, "--late", "1e-3", "--delay", "-1"]) == 2
    assert "delay" in capsys.readouterr().err


@given(seeds)
@SETTINGS
def test_payload_monomials_contain_the_point_mass_parameters(seed: int) -> None:
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-0.2, 0.1, 3)
    hi = lo + rng.uniform(0, 0.2, 3)
    c = rng.uniform(lo, hi)
    phi = pin.Inertia(1.0, c, np.zeros((3, 3))).toDynamicParameters()
    p_lo, p_hi = payload_monomials(lo, hi)
    assert (phi >= p_lo - 1e-12).all() and (phi <= p_hi + 1e-12).all()


# ---------------------------------------------------------------------------------------------- Lemma 4 (per joint)
@given(st.floats(0, 2), st.floats(-5, 5), st.floats(1e-4, 1e-2))
@SETTINGS
def test_position_limit_is_exact_including_the_interior_extremum(d: float, v: float, h: float) -> None:
    a = float(position_limit(d, v, h))
    if np.isfinite(a):
        assert envelope_max(0.0, v, a, h) <= d + 1e-9 * (1 + d)
        # tight: a little more acceleration crosses (at the end or at the interior maximum)
        assert envelope_max(0.0, v, a + 1e-6 * (1 + abs(a)), h) > d - 1e-12
    else:
        assert v > 0 and 2 * d < v * h  # only when the interior maximum is unavoidable (d = 0, or v^2/2d overflows)


@given(st.floats(0, 2), st.floats(-5, 5), st.floats(1e-4, 1e-2), st.floats(0.1, 100), seeds)
@SETTINGS
def test_viability_limit_holds_for_any_acceleration_signal_below_it(
    d: float, v: float, h: float, b: float, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    a_bar = float(viability_limit(d, v, h, b))
    accs = a_bar - rng.uniform(0, 50, rng.integers(1, 6))  # any signal a(t) <= a_bar
    accs[0] = a_bar
    _, _, qT, vT = exact_piecewise(0.0, v, accs, h)
    # v(T) <= w = 0 holds to rounding where w_max's root is imaginary (hypothesis found d = 0, v = 1.65:
    # v(T) = 2.2e-16 after stopping exactly at T)
    assert vT <= 1e-12 * (1 + abs(v)) or vT**2 <= 2 * b * (d - qT) + 1e-9 * (1 + vT**2)


@given(seeds)
@SETTINGS
def test_theorem1_one_period_every_instant_and_next_state_viable(seed: int) -> None:
    """Theorem 1: measured state, true start within the sensor box, acceleration signal within eps of a* in the box."""
    rng = np.random.default_rng(seed)
    n = 3
    q_lo, q_hi = -rng.uniform(0.05, 2, n), rng.uniform(0.05, 2, n)
    dq_lo, dq_hi = -rng.uniform(0.5, 5, n), rng.uniform(0.5, 5, n)
    b = rng.uniform(1, 50, n)
    h = float(rng.uniform(2e-4, 5e-3))
    eps_a, eps_q, eps_v = rng.uniform(0, 20, n), rng.uniform(0, 1e-3, n), rng.uniform(0, 1e-2, n)
    # a true state in the viable set, near its edges half of the time
    q = rng.uniform(q_lo, q_hi)
    vmax = np.minimum(dq_hi, np.sqrt(2 * b * (q_hi - q)))
    vmin = np.maximum(dq_lo, -np.sqrt(2 * b * (q - q_lo)))
    dq = np.where(rng.random(n) < 0.5, rng.uniform(vmin, vmax), np.where(rng.random(n) < 0.5, vmin, vmax))
    q_m = q + eps_q * rng.uniform(-1, 1, n)
    dq_m = dq + eps_v * rng.uniform(-1, 1, n)
    box = acceleration_box(q_m, dq_m, q_lo, q_hi, dq_lo, dq_hi, h, b, eps_a, eps_q, eps_v, rng.uniform(50, 500, n))
    for j in range(n):
        if box.empty[j]:
            continue
        a_star = rng.uniform(box.lower[j], box.upper[j])
        accs = a_star + eps_a[j] * rng.choice([-1.0, 1.0, 0.3], rng.integers(1, 8))
        qmax, qmin, qT, vT = exact_piecewise(q[j], dq[j], accs, h)
        tol = 1e-9
        assert q_lo[j] - tol <= qmin and qmax <= q_hi[j] + tol
        vs = dq[j] + np.cumsum(accs) * h / len(accs)
        assert (vs >= dq_lo[j] - tol).all() and (vs <= dq_hi[j] + tol).all()
        assert viable(qT, vT + 0 * tol, q_lo[j], q_hi[j] + tol, dq_lo[j] - tol, dq_hi[j] + tol, b[j] * (1 + 1e-9))


# ---------------------------------------------------------------------------------------------- Lemmas 1-3 (plant set)
def _random_state(r: pb.Robot, bounds: pb.JointBounds, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    lo = np.where(np.isfinite(bounds.q_lower), bounds.q_lower, -np.pi)
    hi = np.where(np.isfinite(bounds.q_upper), bounds.q_upper, np.pi)
    return rng.uniform(lo, hi), rng.uniform(bounds.dq_lower, bounds.dq_upper)


@pytest.mark.parametrize("name", ["two_link", "ur5", "panda"])
@given(seed=seeds)
@SETTINGS
def test_lemma1_mass_matrix_sandwich(name: str, seed: int) -> None:
    r = robot(name)
    rng = np.random.default_rng(seed)
    u = Uncertainty.for_robot(r, payload_mass=0.05 * moving_mass(r))
    ps = PlantSet(r, u)
    q, dq = _random_state(r, pb.JointBounds.from_robot(r, 0.05), rng)
    p = r.with_parameters(u.sample_plant(r, rng, corner=bool(rng.random() < 0.5)))
    Mp, M = p.mass_matrix(q), r.mass_matrix(q)
    assert np.linalg.eigvalsh(Mp - u.sigma * M).min() >= -1e-9 * np.abs(M).max()
    terms = ps.terms(q, dq)
    # payload alone: M_pay <= kappa M
    m = u.payload_mass * rng.random()
    c = rng.uniform(u.com_lower, u.com_upper)
    with_pay = r.with_payload(m, c, u.payload_joint)
    Mpay = with_pay.mass_matrix(q) - M
    assert np.linalg.eigvalsh(terms.kappa * M - Mpay).min() >= -1e-9 * np.abs(M).max()


def _error_test_set(r: pb.Robot, payload_fraction: float) -> Uncertainty:
    """The declared set of the error-bound tests: links ±10 %, a payload in a ±2 cm box, pushes of 1 % effort."""
    return Uncertainty.for_robot(
        r,
        scale=(0.9, 1.1),
        payload_mass=payload_fraction * moving_mass(r),
        com_lower=(-0.02,) * 3,
        com_upper=(0.02,) * 3,
        push=0.01 * r.effort_limit,
    )


@pytest.mark.parametrize("name", ["two_link", "ur5", "panda"])
@given(seed=seeds)
@SETTINGS
def test_lemma2_3_acceleration_error_at_the_sample(name: str, seed: int) -> None:
    """|M_p^{-1}(tau + tau_ext - h_p) - a*| <= eps^m for a plant of the set, any model, |a*| <= the box, any push."""
    r = robot(name)
    rng = np.random.default_rng(seed)
    u = _error_test_set(r, 0.03)
    ps = PlantSet(r, u)
    bounds = slow_bounds(r, 0.5)
    q, dq = _random_state(r, bounds, rng)
    terms = ps.terms(q, dq)
    theta_model = ps.theta_center if rng.random() < 0.5 else u.sample_plant(r, rng)
    A = rng.uniform(0, 30, r.nv)
    eb = ps.model_error(terms, theta_model, A)
    p = r.with_parameters(u.sample_plant(r, rng, corner=bool(rng.random() < 0.5)))
    a_star = eb.a_box * rng.choice([-1.0, 1.0, rng.uniform(-1, 1)], r.nv)
    tau = eb.M_hat @ a_star + eb.h_hat
    assert np.allclose(tau, r.with_parameters(theta_model).inverse_dynamics(q, dq, a_star), atol=1e-8)
    assert (np.abs(tau) <= r.effort_limit * (1 + 1e-9)).all()  # the effort scale c (Proposition 5)
    ext = u.push * rng.choice([-1.0, 1.0], r.nv)
    a = p.forward_dynamics(q, dq, tau + ext)
    assert (np.abs(a - a_star) <= eb.eps_model * (1 + 1e-9) + 1e-9).all()


@pytest.mark.parametrize("name", ["two_link", "ur5", "panda", "xarm7"])
@given(seed=seeds)
@SETTINGS
def test_lemma6_payload_force_error_at_the_sample(name: str, seed: int) -> None:
    """Lemma 6 with a payload of 20 % of the moving mass in a ±2 cm box, picked up or not, links ±10 %, pushes:
    |a^(m) - a*| <= the bound for |a*| <= m, and for the one command a* (exact u), on plants of the set (corners
    included) under the centre's torque."""
    r = robot(name)
    rng = np.random.default_rng(seed)
    u = _error_test_set(r, 0.2)
    ps = PlantSet(r, u)
    q, dq = _random_state(r, slow_bounds(r, 1.0), rng)
    ms = ps.at(ps.terms(q, dq), ps.theta_center)
    assert ms.pf is not None
    m = rng.uniform(0, 30, r.nv) * 10.0 ** rng.uniform(-2, 1)
    a_star = m * rng.choice([-1.0, 1.0, rng.uniform(-1, 1)], r.nv)
    p = r.with_parameters(u.sample_plant(r, rng, corner=bool(rng.random() < 0.5)))
    ext = u.push * rng.choice([-1.0, 1.0], r.nv)
    a = p.forward_dynamics(q, dq, ms.M_hat @ a_star + ms.h_hat + ext)
    err = np.abs(a - a_star)
    assert (err <= ms.pf.error(m) * (1 + 1e-9) + 1e-9).all()
    assert (err <= ms.pf.error(m, a_star) * (1 + 1e-9) + 1e-9).all()
    assert (ms.pf.error(m, a_star) <= ms.pf.error(np.abs(a_star)) * (1 + 1e-12) + 1e-12).all()  # exact u is tighter


@pytest.mark.parametrize("name", ["two_link", "ur5", "panda", "xarm7"])
@given(seed=seeds)
@SETTINGS
def test_lemma6_decomposition_is_exact(name: str, seed: int) -> None:
    """The identity of Lemma 6's proof, M_p e = r_s - (m/2) E^T u + J_c^T [(m/2 - m_p) u - m_p du], against
    Pinocchio's forward dynamics of a plant of the set (kinematics of the point c from a one-point box)."""
    r = robot(name)
    rng = np.random.default_rng(seed)
    u = _error_test_set(r, 0.2)
    ps = PlantSet(r, u)
    q, dq = _random_state(r, slow_bounds(r, 1.0), rng)
    terms = ps.terms(q, dq)
    ms = ps.at(terms, ps.theta_center)
    nb = r.n_parameters // 10
    s = rng.uniform(*u.scale, nb)
    m_p = u.payload_mass * float(rng.choice([0.0, 1.0, rng.random()]))
    c = rng.uniform(u.com_lower, u.com_upper)
    p = r.with_parameters(u.plant_theta(r, s, m_p, c))
    a_star = rng.uniform(-20, 20, r.nv)
    ext = u.push * rng.uniform(-1, 1, r.nv)
    e = p.forward_dynamics(q, dq, ms.M_hat @ a_star + ms.h_hat + ext) - a_star
    k0 = terms.kin
    at_c = PlantSet(r, Uncertainty.for_robot(r, payload_mass=1.0, com_lower=tuple(c), com_upper=tuple(c)))
    kc = at_c.terms(q, dq).kin
    assert k0 is not None and kc is not None
    s_c = 0.5 * sum(u.scale)
    M_link, h_link = terms.M_link, terms.h_link
    r_s = (M_link @ (s_c - s)) @ a_star + h_link @ (s_c - s) + ext
    uu = k0.J0 @ a_star + k0.alpha0 - k0.gravity
    E = kc.J0 - k0.J0
    du = E @ a_star + kc.alpha0 - k0.alpha0
    h = 0.5 * u.payload_mass
    rhs = r_s - h * E.T @ uu + kc.J0.T @ ((h - m_p) * uu - m_p * du)
    assert np.allclose(p.mass_matrix(q) @ e, rhs, rtol=1e-8, atol=1e-8 * (1 + np.abs(rhs).max()))


@pytest.mark.parametrize("name", ["two_link", "ur5", "panda"])
@given(seed=seeds)
@SETTINGS
def test_lemma5_row_bound_at_the_sample(name: str, seed: int) -> None:
    """Lemma 5 for |a*| <= m, plants of the set (corners included), any model and push: (i) |a^(m)| <= the
    magnitude bound; (ii) a command inside the row interval for limits [L, U] gives L <= a^(m) <= U; (iii) the
    braking capacity: a*_j = -m_j gives a_j <= -D_j and a*_j = +m_j gives a_j >= D_j."""
    r = robot(name)
    rng = np.random.default_rng(seed)
    u = _error_test_set(r, 0.05)
    ps = PlantSet(r, u)
    q, dq = _random_state(r, slow_bounds(r, 0.5), rng)
    ms = ps.at(ps.terms(q, dq), ps.theta_center if rng.random() < 0.5 else u.sample_plant(r, rng))
    m = rng.uniform(0, 30, r.nv)
    eps = ms.error(m)
    a_mag = ms.magnitude(m, eps)
    p = r.with_parameters(u.sample_plant(r, rng, corner=bool(rng.random() < 0.5)))

    def true_acceleration(a_star: np.ndarray) -> np.ndarray:
        ext = u.push * rng.choice([-1.0, 1.0], r.nv)
        return p.forward_dynamics(q, dq, ms.M_hat @ a_star + ms.h_hat + ext)

    def tol(x: np.ndarray) -> np.ndarray:
        return 1e-9 * (1 + np.abs(x))

    U = rng.uniform(-30, 30, r.nv)
    L = U - rng.uniform(0, 60, r.nv)
    lo, hi = ms.pc.command_limits(m, a_mag, L, U)
    lo, hi = np.maximum(lo, -m), np.minimum(hi, m)
    ok = lo <= hi
    a_star = m * rng.uniform(-1, 1, r.nv)
    pick = rng.choice(3, r.nv)
    a_star[ok] = np.choose(pick[ok], [lo[ok], hi[ok], rng.uniform(lo[ok], hi[ok])])
    a = true_acceleration(a_star)
    assert (np.abs(a) <= a_mag + tol(a_mag)).all()
    assert (a[ok] <= U[ok] + tol(U[ok])).all() and (a[ok] >= L[ok] - tol(L[ok])).all()
    cap = ms.pc.braking_capacity(m, a_mag)
    j, sign = int(rng.integers(r.nv)), float(rng.choice([-1.0, 1.0]))
    a_star = m * rng.uniform(-1, 1, r.nv)
    a_star[j] = sign * m[j]
    a = true_acceleration(a_star)
    assert sign * a[j] >= cap[j] - tol(cap[j])


@given(
    st.floats(0.05, 1.0), st.floats(1.0, 5.0), st.floats(-5, 5), st.floats(0, 5), st.floats(-50, 50), st.floats(0, 50)
)
@SETTINGS
def test_lemma5_row_interval_is_exact_for_one_joint(p_lo: float, p_hi: float, beta_c: float, beta_w: float,
                                                    U: float, width: float) -> None:  # fmt: skip
    """One joint, no coupling: a = (a* + beta)/p over p in [p_lo, p_hi], beta in [beta_lo, beta_hi]. The row
    interval keeps L <= a <= U at every corner and is tight: a little beyond either end, a corner leaves."""
    from pinbarrier.safety.plant_set import Preconditioned

    one = np.ones((1, 1))
    pc = Preconditioned(one, p_lo * one, p_hi * one, 0 * one, one, 0 * one, np.zeros(1),
                        np.array([beta_c - beta_w]), np.array([beta_c + beta_w]))  # fmt: skip
    L = U - width
    lo, hi = pc.command_limits(np.zeros(1), np.zeros(1), np.array([L]), np.array([U]))
    corners = [(p, b) for p in (p_lo, p_hi) for b in (beta_c - beta_w, beta_c + beta_w)]

    def a_range(a_star: float) -> tuple[float, float]:
        a = [(a_star + b) / p for p, b in corners]
        return min(a), max(a)

    tol = 1e-9 * (1 + abs(U) + abs(L) + beta_w + abs(beta_c))
    assert a_range(float(hi[0]))[1] <= U + tol and a_range(float(lo[0]))[0] >= L - tol
    d = 1e-6 * (1 + abs(float(hi[0])) + abs(float(lo[0])))
    assert a_range(float(hi[0]) + d)[1] > U and a_range(float(lo[0]) - d)[0] < L


@pytest.mark.parametrize("name", ["two_link", "ur5", "panda"])
@given(seed=seeds)
@SETTINGS
def test_proposition5_effort_scaled_box_passes_the_effort_check(name: str, seed: int) -> None:
    """c·A passes fits_effort whatever the state (a z1 campaign trial found c·A failing it by an ulp at the
    tight row, which left effort-limited states uncertified), and every command in it keeps |tau| <= tau_max."""
    r = robot(name)
    rng = np.random.default_rng(seed)
    u = Uncertainty.for_robot(r, scale=(0.95, 1.05), payload_mass=0.02 * moving_mass(r))
    ps = PlantSet(r, u)
    q, dq = _random_state(r, slow_bounds(r, 0.9), rng)
    ms = ps.at(ps.terms(q, dq), ps.theta_center)
    A = np.exp(rng.uniform(0, 8, r.nv))  # boxes from 1 to 3000 rad/s², so that c < 1 often
    m = ms.effort_scale(A) * A
    assert ms.fits_effort(m)
    a_star = m * rng.choice([-1.0, 1.0], r.nv)
    assert (np.abs(ms.M_hat @ a_star + ms.h_hat) <= r.effort_limit * (1 + 1e-12)).all()


@functools.cache
def _drift_filter(name: str) -> SafetyFilter:
    r = robot(name)
    u = Uncertainty.for_robot(r, scale=(0.9, 1.1), q_error=1e-4, dq_error=1e-3)
    return SafetyFilter(r, slow_bounds(r, 0.5), u, T)


@pytest.mark.parametrize("name", ["two_link", "ur5", "panda"])
@given(seed=seeds)
@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_least_braking_box_lets_every_joint_brake_both_ways(name: str, seed: int) -> None:
    """Where ``least_braking_box`` returns a box, every joint is guaranteed to brake both ways by more than the
    drift there (the additive bound or Lemma 5's row bound), and the box fits the effort limits."""
    from pinbarrier.safety.design import least_braking_box

    rng = np.random.default_rng(seed)
    f = _braking_filter(name, float(rng.choice([0.0, 0.01, 0.05])))
    r, u, bounds = f.robot, f.uncertainty, f.bounds
    q, dq = _random_state(r, bounds, rng)
    ms = f.plant_set.at(f.plant_set.terms(q, dq), f.plant_set.theta_center)
    d = f.design
    m = least_braking_box(ms, d.G_q, d.G_v, dq, u.q_error, u.dq_error, T)
    if m is None:
        return
    eps, a_mag, eta, ok = ms.over_period(m, d.G_q, d.G_v, dq, u.q_error, u.dq_error, T)
    cap = np.maximum(m - eps, ms.pc.braking_capacity(m, a_mag))
    assert ok.all() and ms.fits_effort(m)
    assert (cap >= eta * (1 - 1e-6)).all()


def test_least_braking_box_is_found_on_some_states() -> None:
    """The property test above is not vacuous: on the 2-link arm without payload the box exists at most states."""
    from pinbarrier.safety.design import least_braking_box

    f = _braking_filter("two_link", 0.0)
    rng = np.random.default_rng(0)
    found = 0
    for _ in range(20):
        q, dq = _random_state(f.robot, f.bounds, rng)
        ms = f.plant_set.at(f.plant_set.terms(q, dq), f.plant_set.theta_center)
        d, u = f.design, f.uncertainty
        found += least_braking_box(ms, d.G_q, d.G_v, dq, u.q_error, u.dq_error, T) is not None
    assert found >= 10


@functools.cache
def _braking_filter(name: str, payload_fraction: float) -> SafetyFilter:
    r = robot(name)
    return SafetyFilter(r, slow_bounds(r, 0.5), _error_test_set(r, payload_fraction), T)


@pytest.mark.parametrize("name", ["two_link", "ur5", "panda"])
@given(seed=seeds)
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_assumption_a2_drift_within_a_period(name: str, seed: int) -> None:
    """Assumption A2 (sampled constant): over the period the acceleration moves from its value at the measured
    state by at most eta. A check of the assumption on random samples, not a proof."""
    r = robot(name)
    rng = np.random.default_rng(seed)
    f = _drift_filter(name)
    u, bounds = f.uncertainty, f.bounds
    q, dq = _random_state(r, bounds, rng)
    q_m, dq_m = q + u.q_error * rng.uniform(-1, 1, r.nv), dq + u.dq_error * rng.uniform(-1, 1, r.nv)
    terms = f.plant_set.terms(q_m, dq_m)
    eb = f.plant_set.model_error(terms, f.theta_center, f.design.accel_limit)
    eta, _ = drift_bound(f.design.G_q, f.design.G_v, dq_m, eb.a_box, eb.eps_model, u.q_error, u.dq_error, T)
    a_star = eb.a_box * rng.uniform(-1, 1, r.nv)
    tau = eb.M_hat @ a_star + eb.h_hat
    p = r.with_parameters(u.sample_plant(r, rng, corner=True))
    a_m = p.forward_dynamics(q_m, dq_m, tau)
    x, v = q.copy(), dq.copy()
    for _ in range(20):  # sub-sample instants of the period
        a = p.forward_dynamics(x, v, tau)
        assert (np.abs(a - a_m) <= eta + 1e-9).all()
        x, v = x + v * T / 20 + 0.5 * a * (T / 20) ** 2, v + a * T / 20


@pytest.mark.parametrize("name", ["two_link", "ur5", "panda"])
@given(seed=seeds)
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_a2_torque_free_form_holds_for_any_torque(name: str, seed: int) -> None:
    """Assumption A2's torque-free form (docs/theory.md §8.3, ``design.structured_constants``): at a random state of
    the bounds, a random plant of the set (a payload of 5 % included) and a random torque within the effort limits
    plus a push, |da/dq| <= G0 + sum_i H_i |a_i| for the acceleration a that torque causes, and lipschitz_q is that
    or the cap, whichever is smaller. A check of the sampled constants at states they were not sampled at, not a
    proof."""
    import pinocchio as pin

    from pinbarrier.safety.plant_set import lipschitz_q

    r = robot(name)
    rng = np.random.default_rng(seed)
    f = SafetyFilter(
        robot(name), slow_bounds(robot(name), 0.5), _error_test_set(robot(name), 0.05), T, drift="torque-free"
    )
    u, G = f.uncertainty, f.design.G_q
    assert np.isfinite(G[:, :, 0]).all()  # the torque-free part is there (the default design has none)
    n = r.nv
    q, dq = _random_state(r, f.bounds, rng)
    p = r.with_parameters(u.sample_plant(r, rng, corner=bool(rng.integers(2))))
    tau = r.effort_limit * rng.uniform(-1, 1, n) + u.push * rng.uniform(-1, 1, n)
    pin.computeABADerivatives(p.model, p.data, p.configuration(q), dq, tau)
    a = np.abs(np.array(p.data.ddq))
    free = G[:, :, 0] + G[:, :, 1 : n + 1] @ a
    assert (np.abs(p.data.ddq_dq) <= free * (1 + 1e-9) + 1e-9).all()
    assert np.allclose(lipschitz_q(G, a), np.minimum(free, G[:, :, n + 1]))
    d0 = _braking_filter(name, 0.05).design  # the default: A2 is the constant alone
    assert np.array_equal(lipschitz_q(d0.G_q, a), d0.G_q[:, :, n + 1])


@pytest.mark.parametrize("name", ["two_link", "ur5", "panda"])
@given(seed=seeds)
@SETTINGS
def test_holding_bound_is_above_gravity_of_every_plant(name: str, seed: int) -> None:
    r = robot(name)
    rng = np.random.default_rng(seed)
    u = Uncertainty.for_robot(r, payload_mass=0.1 * moving_mass(r))
    p = r.with_parameters(u.sample_plant(r, rng, corner=True))
    q = rng.uniform(np.maximum(r.lower, -np.pi), np.minimum(r.upper, np.pi))
    assert (np.abs(p.gravity(q)) <= holding_bound(r, u) + 1e-9).all()


# ---------------------------------------------------------------------------------------------- closed loops
CASES = {
    # arm: (scale half-width, payload fraction of the moving mass, velocity fraction of the bounds, push fraction)
    "two_link": (0.2, 0.004, 0.5, 0.002),
    "panda": (0.02, 0.0, 0.5, 0.001),
}


def _case(r: pb.Robot, name: str, pickup: bool = False) -> tuple[pb.JointBounds, Uncertainty]:
    """The slowed bounds and the declared set of ``CASES[name]``."""
    w, frac, vel, push_frac = CASES[name]
    u = Uncertainty.for_robot(
        r,
        scale=(1 - w, 1 + w),
        payload_mass=frac * moving_mass(r),
        com_lower=(-0.02,) * 3,
        com_upper=(0.02,) * 3,
        push=push_frac * r.effort_limit,
        pickup=pickup,
    )
    return slow_bounds(r, vel), u


@pytest.mark.parametrize("name", sorted(CASES))
def test_certified_loop_never_crosses_on_corner_plants_with_pushes(name: str) -> None:
    r = robot(name)
    bounds, u = _case(r, name, pickup=True)
    push = u.push
    des = pb.SumOfSines.within(bounds, 0.95, 0.4, period=1.0)
    q0, dq0, _ = des(0.0)
    cert = certify(r, bounds, u, des, q0, dq0, T, duration=0.4)
    assert cert.ok, cert.format()
    rng = np.random.default_rng(7)
    for trial in range(2):
        light = r.with_parameters(u.sample_plant(r, rng, corner=True))
        heavy = r.with_parameters(
            u.plant_theta(r, np.full(r.n_parameters // 10, u.scale[1]), u.payload_mass, u.com_upper)
        )
        law = pb.make_controller("barrier", r, bounds)
        res = run_loop(
            law,
            cert.safety_filter,
            lambda t, h=heavy, li=light, k=trial: h if (t > 0.15) ^ (k == 1) else li,  # pick-up (0) or drop (1)
            bounds,
            des,
            q0,
            dq0,
            0.4,
            T,
            push=lambda t: push * np.sign(np.sin(40 * t + np.arange(r.nv))),
        )
        assert res.finite and res.uncertified == 0, res
        assert res.crossings == 0, res.worst_margin


def test_uncertified_start_is_refused() -> None:
    r = robot("two_link")
    bounds = slow_bounds(r, 0.5)
    u = Uncertainty.for_robot(r)
    des = pb.SumOfSines.within(bounds, 0.5, 0.3)
    q0 = bounds.q_upper - 1e-3
    dq0 = 0.9 * bounds.dq_upper  # at the upper bound, moving toward it: cannot stop
    cert = certify(r, bounds, u, des, q0, dq0, T, duration=0.2)
    assert not cert.ok
    start = [f for f in cert.findings if f.check == "start" and f.joint == r.joint_names[0]]
    assert start
    # the message states b's share of the margin as the filter has it (it once said "half" after the default became
    # 0.8)
    sf = SafetyFilter(r, bounds, u, T)
    assert f"b is {sf.b[0] / sf.design.margin[0]:.0%} of the braking margin" in start[0].message
    assert f"{BRAKE:.0%}" in start[0].message


def test_wider_than_urdf_bounds_need_opt_in() -> None:
    r = robot("two_link")
    b = pb.JointBounds.from_robot(r)
    wide = pb.JointBounds(b.q_lower - 1.0, b.q_upper, b.dq_lower, b.dq_upper, b.joint_names)
    des = pb.SumOfSines.within(b, 0.5, 0.3)
    q0, dq0, _ = des(0.0)
    cert = certify(r, wide, Uncertainty.for_robot(r), des, q0, dq0, T, duration=0.1, remedies=False)
    assert any(f.check == "bounds" for f in cert.findings)


def test_holding_failure_names_the_payload_that_would_pass() -> None:
    r = robot("ur5")
    u = Uncertainty.for_robot(r, payload_mass=50.0)
    bounds = slow_bounds(r, 0.5)
    des = pb.SumOfSines.within(bounds, 0.5, 0.3)
    q0, dq0, _ = des(0.0)
    cert = certify(r, bounds, u, des, q0, dq0, T, duration=0.1, remedies=False)
    hold = [f for f in cert.findings if f.check == "holding"]
    assert hold and "at most" in hold[0].remedy
    m_ok = float(hold[0].remedy.split("at most ")[1].split(" kg")[0])
    assert (holding_bound(r, Uncertainty.for_robot(r, payload_mass=m_ok)) <= 0.9 * r.effort_limit + 1e-6).all()


@pytest.mark.parametrize("name", sorted(CASES))
def test_filter_stops_a_reckless_command_that_crosses_without_it(name: str) -> None:
    r = robot(name)
    bounds, u = _case(r, name)
    push = u.push
    des = pb.SumOfSines.within(bounds, 0.5, 0.3)
    q0, dq0 = des.center.copy(), np.zeros(r.nv)  # the middle of every range, at rest
    cert = certify(r, bounds, u, des, q0, dq0, T, duration=0.2)
    assert cert.ok, cert.format()
    heavy = r.with_parameters(u.plant_theta(r, np.full(r.n_parameters // 10, u.scale[1]), u.payload_mass, u.com_upper))
    light = r.with_parameters(u.plant_theta(r, np.full(r.n_parameters // 10, u.scale[0])))
    ext = lambda t: push * np.sign(np.sin(25 * t + np.arange(r.nv)))  # noqa: E731
    for plant in (heavy, light):
        bare = run_loop(Reckless(r), None, lambda t, p=plant: p, bounds, des, q0, dq0, 0.6, T, push=ext)
        assert bare.crossings > 0  # the scenario is a real test: without the layer the arm leaves its bounds
        safe = run_loop(Reckless(r), cert.safety_filter, lambda t, p=plant: p, bounds, des, q0, dq0, 0.6, T, push=ext)
        assert safe.finite and safe.uncertified == 0, safe.uncertified
        assert safe.crossings == 0, safe.worst_margin
        assert safe.clipped > 0


def test_check_cli_exit_status(capsys: pytest.CaptureFixture[str]) -> None:
    from pinbarrier.cli import main

    ok = main(["check", "two_link", "--velocity-scale", "0.5", "--fraction", "0.5", "--duration", "0.2"])
    out = capsys.readouterr().out
    assert ok == 0 and "CERTIFIED" in out and "holding bound" in out
    bad = main(["check", "two_link", "--payload", "500", "--duration", "0.2"])
    out = capsys.readouterr().out
    assert bad == 4 and "NOT CERTIFIED" in out and "[holding]" in out
    assert main(["check", "two_link", "--scale", "1.2", "0.8"]) == 2  # bad input


def test_check_cli_json_is_the_certificate(capsys: pytest.CaptureFixture[str]) -> None:
    """``--json``: one JSON document on stdout with the same verdict and exit status as the text, every finding
    with its joint and numbers (an infinite bound as a string, JSON having none), and the per-joint arrays named."""
    import json

    from pinbarrier.cli import main

    ok = main(["check", "two_link", "--velocity-scale", "0.5", "--fraction", "0.5", "--duration", "0.2", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert ok == 0 and doc["certified"] is True and doc["findings"] == []
    assert set(doc["holding_bound"]) == {"joint1", "joint2"} and all(
        b > 0 for b in doc["braking_deceleration"].values()
    )
    bad = main(["check", "two_link", "--payload", "500", "--duration", "0.2", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert bad == 4 and doc["certified"] is False
    holding = [f for f in doc["findings"] if f["check"] == "holding"]
    assert holding and all(f["joint"] in ("joint1", "joint2") and f["value"] > f["bound"] for f in holding)
    assert any("no bound can pass the holding check" in n for n in doc["notes"])
    assert json.loads(json.dumps(doc, allow_nan=False)) == doc  # strict JSON: no NaN or inf left


def test_check_cli_takes_the_rotor_inertia(capsys: pytest.CaptureFixture[str]) -> None:
    """``--armature``: one number for every joint or one per joint, printed, and in the certificate's model (the
    design's braking deceleration changes); a negative or miscounted one is refused naming the joint."""
    from pinbarrier.cli import main

    base = ["check", "two_link", "--velocity-scale", "0.5", "--fraction", "0.5", "--duration", "0.2"]
    assert main(base) == 0
    plain = capsys.readouterr().out
    assert main([*base, "--armature", "0.05"]) == 0
    rotor = capsys.readouterr().out
    assert "rotor inertia (kg m², known): joint1 0.05, joint2 0.05" in rotor and "rotor inertia" not in plain

    def brake(out: str) -> str:
        return next(line for line in out.splitlines() if line.startswith("braking deceleration"))

    assert brake(rotor) != brake(plain)
    assert main([*base, "--armature", "0.05", "0.02"]) == 0
    assert "joint1 0.05, joint2 0.02" in capsys.readouterr().out
    assert main([*base, "--armature", "-0.1"]) == 2
    assert "joint1" in capsys.readouterr().err
    assert main([*base, "--armature", "0.1", "0.1", "0.1"]) == 2


def test_require_certificate_refuses_unless_opted_out() -> None:
    from pinbarrier.errors import NotCertifiedError
    from pinbarrier.safety import require_certificate

    r = robot("two_link")
    bounds = slow_bounds(r, 0.5)
    u = Uncertainty.for_robot(r, payload_mass=500.0)
    des = pb.SumOfSines.within(bounds, 0.5, 0.3)
    q0, dq0, _ = des(0.0)
    with pytest.raises(NotCertifiedError, match="holding"):
        require_certificate(r, bounds, u, des, q0, dq0, T, duration=0.1, remedies=False)
    cert = require_certificate(r, bounds, u, des, q0, dq0, T, duration=0.1, remedies=False, allow_uncertified=True)
    assert not cert.ok


def test_a_state_whose_holding_torque_exceeds_the_effort_is_certified_only_by_a_torque_within_it() -> None:
    """Gravity alone exceeds the effort limits here: the box (Proposition 5: the model's torque must fit) refuses the
    state. The second route may still certify it, since one period's fall from rest mid-range stays inside Theorem
    1's limits; then its torque is within the limits, and the exact plant's acceleration under it, for every corner
    of the push, is inside those limits (the guarantee itself, checked on the one plant of the set)."""
    import itertools

    from pinbarrier.safety.filter import true_range

    r = robot("ur5")
    bounds = slow_bounds(r, 0.5)
    f = SafetyFilter(r, bounds, Uncertainty.for_robot(r, scale=(0.9, 1.1)), T)
    weak = pb.Robot.from_example("ur5")
    weak.effort_limit = 0.01 * r.effort_limit  # gravity alone exceeds it at a stretched configuration
    # an exact model and a tiny push: the interval {0} is not empty, only the effort check can refuse the state
    g = SafetyFilter(weak, bounds, Uncertainty.for_robot(weak, scale=(1.0, 1.0), push=1e-3), T, design=f.design)
    q = np.where(np.isfinite(bounds.q_lower), 0.5 * (bounds.q_lower + bounds.q_upper), 0.0)
    q[1] = -np.pi / 2 + 1.5  # shoulder lift near horizontal
    assert (np.abs(weak.inverse_dynamics(q, np.zeros(r.nv), np.zeros(r.nv))) > weak.effort_limit).any()
    st = g.step(q, np.zeros(r.nv), np.zeros(r.nv))
    assert (np.abs(st.tau) <= weak.effort_limit + 1e-12).all()
    assert st.certified and st.model == "one torque"  # not the box
    L, U = true_range(st.box)
    for signs in itertools.product((-1.0, 1.0), repeat=r.nv):
        a = weak.forward_dynamics(q, np.zeros(r.nv), st.tau + 1e-3 * np.array(signs))
        assert (a >= L + st.drift).all() and (a <= U - st.drift).all()


# ---------------------------------------------------------------- wired into track() and the CLI
def test_track_certifies_before_the_run_and_records_it() -> None:
    """A set that certifies on the 2-link arm (the campaign's: ±20 %, velocity bounds at half the URDF's)."""
    robot = pb.Robot.load("two_link")
    b0 = pb.JointBounds.from_robot(robot, margin=0.05)
    bounds = pb.JointBounds(b0.q_lower, b0.q_upper, 0.5 * b0.dq_lower, 0.5 * b0.dq_upper, robot.joint_names)
    u = pb.Uncertainty.for_robot(
        robot, scale=(0.8, 1.2), payload_mass=0.03, push=0.002 * robot.effort_limit, q_error=1e-4, dq_error=1e-3
    )
    desired = pb.SumOfSines.within(bounds, 0.6, 0.3, period=2.0)
    res = pb.track(robot, desired, duration=0.5, bounds=bounds, uncertainty=u, plant=robot.with_payload(0.03))
    assert res.controller == "certified" and res.meta["certified"] is True
    assert res.meta["uncertified_samples"] == 0 and res.summary()["inside"] and res.completed
    plain = pb.track(robot, desired, duration=0.5, bounds=bounds)
    assert plain.meta["certified"] is False  # no certificate asked for: recorded as not certified


def test_track_refuses_what_it_cannot_certify_unless_told() -> None:
    robot = pb.Robot.load("panda")
    u = pb.Uncertainty.for_robot(robot, scale=(0.5, 1.5), payload_mass=3.0)
    with pytest.raises(NotCertifiedError, match="cannot be certified"):
        pb.track(robot, duration=0.05, uncertainty=u)
    res = pb.track(robot, duration=0.05, uncertainty=u, allow_uncertified=True)
    assert res.meta["certified"] is False and "uncertified_samples" in res.meta
    with pytest.raises(pb.ConfigError, match="covers the 'certified' law"):
        pb.track(robot, duration=0.05, uncertainty=u, controller="slotine_li")


def test_bounds_wider_than_the_urdf_need_an_explicit_opt_in() -> None:
    robot = pb.Robot.load("two_link")
    b = pb.JointBounds.from_robot(robot)
    wide = pb.JointBounds(b.q_lower, b.q_upper + np.array([4.5, 0.0]), b.dq_lower, b.dq_upper, robot.joint_names)
    with pytest.raises(
        pb.BoundsError, match=r"joint 'joint1': upper position bound 8.6 is wider than the URDF limit 4.1"
    ):
        pb.track(robot, duration=0.05, bounds=wide)
    assert pb.track(robot, duration=0.05, bounds=wide, allow_wider_bounds=True).completed


def test_cli_track_exit_status_says_a_bound_was_crossed(tmp_path: Path) -> None:
    from pinbarrier.cli import EXIT_CROSSED, main

    cfg = tmp_path / "run.toml"
    # Slotine-Li (no barrier) on sinusoids at 99 % of the range, 20 % heavier plant: it crosses
    cfg.write_text('controller = "slotine_li"\nfraction = 0.99\npayload = 30.0\nduration = 2.0\n')
    assert main(["track", "two_link", "--config", str(cfg), "--quiet"]) == EXIT_CROSSED


def test_cli_track_reads_the_uncertainty_table_and_certifies(tmp_path: Path) -> None:
    """The TOML [uncertainty] table: the run is certified first (exit 4 when it cannot be), or run
    uncertified on request."""
    from pinbarrier.cli import EXIT_NOT_CERTIFIED, EXIT_OK, main

    ok = tmp_path / "ok.toml"
    ok.write_text(
        "duration = 0.5\nmargin = 0.05\nfraction = 0.3\npayload = 0.03\n"
        "[joints.joint1]\nvelocity = 2.0\n[joints.joint2]\nvelocity = 2.0\n"
        "[uncertainty]\nscale = [0.8, 1.2]\npayload_mass = 0.03\npush = 0.4\nq_error = 1e-4\ndq_error = 1e-3\n"
    )
    assert main(["track", "two_link", "--config", str(ok), "--quiet"]) == EXIT_OK
    bad = tmp_path / "bad.toml"
    bad.write_text("duration = 0.2\n[uncertainty]\nscale = [0.5, 1.5]\npayload_mass = 5.0\n")
    assert main(["track", "panda", "--config", str(bad), "--quiet"]) == EXIT_NOT_CERTIFIED
    bad.write_text("duration = 0.2\nallow_uncertified = true\n[uncertainty]\nscale = [0.5, 1.5]\npayload_mass = 5.0\n")
    assert main(["track", "panda", "--config", str(bad), "--quiet"]) != EXIT_NOT_CERTIFIED


def test_cli_takes_the_quick_path_from_the_flag_or_the_config(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The quick path is on unless ``--no-quick-path`` (check and track) or the config's ``quick_path = false`` turns
    it off; ``check`` says which the filter does, the run's meta records it (the search's shortcut on only without
    the quick path); a non-boolean value is refused naming the key."""
    import pinbarrier.safety.certificate as certificate
    from pinbarrier.cli import EXIT_INPUT, EXIT_OK, main

    asked: list[Any] = []
    real = certificate.certify

    def spy(*a: Any, **kw: Any) -> Any:
        asked.append(kw.get("quick_path"))
        return real(*a, **kw)

    monkeypatch.setattr(certificate, "certify", spy)
    base = ["check", "two_link", "--velocity-scale", "0.5", "--fraction", "0.5", "--duration", "0.2"]
    assert main(base) == 0 and "the filter's quick path on (floor 0.25)" in capsys.readouterr().out
    assert main([*base, "--no-quick-path"]) == 0 and "search alone (no quick path)" in capsys.readouterr().out
    cfg = tmp_path / "quick.toml"
    cfg.write_text("quick_path = false\n")
    assert main([*base, "--config", str(cfg)]) == 0 and "search alone" in capsys.readouterr().out
    assert main([*base, "--config", str(cfg), "--quick-path"]) == 0  # the command line wins
    assert asked == [None, False, False, True]
    toml = (
        "duration = 0.2\nmargin = 0.05\nfraction = 0.3\n[joints.joint1]\nvelocity = 2.0\n[joints.joint2]\nvelocity = 2.0\n"
        "[uncertainty]\nscale = [0.98, 1.02]\npayload_mass = 0.03\n"
    )
    plain, off = tmp_path / "plain.toml", tmp_path / "off_track.toml"
    plain.write_text(toml)
    off.write_text("quick_path = false\n" + toml)
    metas = []
    for argv in (["--config", str(plain)], ["--config", str(plain), "--no-quick-path"], ["--config", str(off)]):
        out = tmp_path / f"run{len(metas)}.npz"
        assert main(["track", "two_link", *argv, "--quiet", "--out", str(out)]) == EXIT_OK
        meta = pb.TrackingResult.load(out).meta
        metas.append((meta["quick_path"], meta["shortcut"], meta.get("quick_floor")))
    assert metas == [(True, False, 0.25), (False, True, None), (False, True, None)]
    cfg.write_text('quick_path = "yes"\n')
    assert main([*base, "--config", str(cfg)]) == EXIT_INPUT
    assert "quick_path must be true or false" in capsys.readouterr().err


def test_cli_and_config_take_the_quick_floor(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """``--quick-floor`` (check and track) and the config's ``quick_floor`` reach the filter with the quick path and
    the run's meta; a floor outside [0, 1], or one without the quick path, is refused before anything runs."""
    import pinbarrier.safety.certificate as certificate
    from pinbarrier.cli import EXIT_INPUT, EXIT_OK, main

    asked: list[tuple[Any, Any]] = []
    real = certificate.certify

    def spy(*a: Any, **kw: Any) -> Any:
        asked.append((kw.get("quick_path"), kw.get("quick_floor")))
        return real(*a, **kw)

    monkeypatch.setattr(certificate, "certify", spy)
    base = ["check", "two_link", "--velocity-scale", "0.5", "--fraction", "0.5", "--duration", "0.2"]
    assert main([*base, "--quick-floor", "0.1"]) == 0
    assert "quick path on (floor 0.1)" in capsys.readouterr().out
    cfg = tmp_path / "floor.toml"
    cfg.write_text("quick_path = true\nquick_floor = 0.5\n")
    assert main([*base, "--config", str(cfg)]) == 0
    assert "quick path on (floor 0.5)" in capsys.readouterr().out
    assert asked == [(None, 0.1), (True, 0.5)]
    for bad, message in (
        (["--no-quick-path", "--quick-floor", "0.25"], "quick_floor = 0.25 is the quick path's box floor, and "
         "quick_path is false"),
        (["--quick-floor", "1.5"], "quick_floor must be in [0, 1]"),
    ):  # fmt: skip
        assert main([*base, *bad]) == EXIT_INPUT
        assert message in capsys.readouterr().err
    toml = (
        "duration = 0.2\nmargin = 0.05\nfraction = 0.3\nquick_path = true\nquick_floor = 0.25\n[joints.joint1]\n"
        "velocity = 2.0\n[joints.joint2]\nvelocity = 2.0\n[uncertainty]\nscale = [0.98, 1.02]\npayload_mass = 0.03\n"
    )
    cfg.write_text(toml)
    out = tmp_path / "run.npz"
    assert main(["track", "two_link", "--config", str(cfg), "--quiet", "--out", str(out)]) == EXIT_OK
    meta = pb.TrackingResult.load(out).meta
    assert (meta["quick_path"], meta["quick_floor"]) == (True, 0.25)
    assert main(["track", "two_link", "--config", str(cfg), "--quick-floor", "0.75", "--quiet", "--out", str(out)]) == 0
    assert pb.TrackingResult.load(out).meta["quick_floor"] == 0.75
    law = pb.make_controller("certified", pb.Robot.load("two_link"), quick_path=True, quick_floor=0.5)
    assert (law.safety.quick, law.safety.quick_floor) == (True, 0.5)


def test_track_with_uncertainty_and_a_ready_controller_is_refused_clearly() -> None:
    robot = pb.Robot.load("two_link")
    with pytest.raises(pb.ConfigError, match="not with a Controller you built"):
        pb.track(
            robot,
            duration=0.05,
            controller=pb.make_controller("barrier", robot),
            uncertainty=pb.Uncertainty.for_robot(robot),
        )


@functools.cache
def _campaign_module():  # type: ignore[no-untyped-def]
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "certified_campaign.py"
    spec = importlib.util.spec_from_file_location("certified_campaign", path)
    assert spec is not None and spec.loader is not None
    cc = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cc)
    return cc


@pytest.mark.parametrize("index", [3, 9, 16])
def test_campaign_kinova_trials_stay_certified(index: int) -> None:
    """Regression, from the certified campaign at af533f2 (kinova, links ±2 %, payload 2 %): these trials had
    35–975 uncertified samples and crossed. Three causes, each fixed: the filter's box search stopped at the design
    box c·A although the design's braking check may use a larger box (now: up to the effort box); the drift's
    consistency needed more than 3 raises; and a velocity ending right at its bound left the next sample's worst
    sensor corner outside (now the end velocity is kept 2 ε_v inside)."""
    row = _campaign_module().run_trial(("kinova", 0.02, 0.02, 0.0, index, 0, 1.0))
    assert row["accepted"]
    assert row["certified"]["uncertified"] == 0
    assert not row["certified"]["crossed"]


@given(
    st.floats(1e-6, 2.0),  # distance to the upper bound
    st.floats(0.0, 1.0),  # fraction of the viable speed
    st.floats(0.01, 50.0),  # b
    st.floats(0.0, 1e-2),  # velocity pad e
)
@SETTINGS
def test_lemma7_a_viable_start_never_needs_more_than_b(d: float, frac: float, b: float, e: float) -> None:
    """Lemma 7: from a state inside and viable for b with the velocity padded by e (v + e <= sqrt(2 b d)), the
    position and viability limits are >= -b and the velocity limit with the end margin e is >= 0 (for
    v <= dq_hi - e): braking at b, or holding the velocity, is always admissible."""
    vmax = float(np.sqrt(2.0 * b * d))
    v = frac * vmax - e
    assert float(position_limit(d, v, T)) >= -b * (1 + 1e-9) - 1e-9
    assert float(viability_limit(d, v + e, T, b)) >= -b * (1 + 1e-9) - 1e-9
    dq_hi = v + e + frac  # any velocity bound with v <= dq_hi - e
    assert float(acceleration_box(0.0, v, -10.0, d, -10.0, dq_hi, T, b, 0.0, end_margin_v=e).velocity_upper) >= -1e-6


@given(seeds, st.integers(1, 7), st.floats(0.05, 2.0), st.floats(0.0, 0.7))
@SETTINGS
def test_neumann_inverse_decides_the_spectral_radius_as_the_eigenvalues_do(
    seed: int, n: int, size: float, sparsity: float
) -> None:
    """The M-matrix test (positive pivots of I - K) decides rho(K) < 1 like the eigenvalues, and then returns
    (I - K)^{-1} >= 0; a random nonnegative K, dense or sparse, well inside or beyond radius 1."""
    from pinbarrier.safety.plant_set import neumann_inverse

    rng = np.random.default_rng(seed)
    K = rng.random((n, n)) * size / n * (rng.random((n, n)) >= sparsity)
    rho = float(np.max(np.abs(np.linalg.eigvals(K))))
    if abs(rho - 1.0) < 1e-6:  # round-off decides there, either answer is fine
        return
    IK, ok = neumann_inverse(K)
    assert ok == (rho < 1.0), (rho, K)
    if ok:
        np.testing.assert_allclose(IK, np.linalg.inv(np.eye(n) - K), rtol=1e-9, atol=1e-12)
        assert (IK >= -1e-12).all()


@given(seeds, st.floats(-6, 3))
@SETTINGS
def test_largest_eigenvalue_3_matches_lapack(seed: int, log_scale: float) -> None:
    """Lemma 1's kappa uses a closed-form largest eigenvalue of a 3x3 PSD matrix: LAPACK's to round-off."""
    from pinbarrier.safety.plant_set import largest_eigenvalue_3

    rng = np.random.default_rng(seed)
    A = rng.standard_normal((3, 3)) * 10**log_scale
    for S in (A @ A.T, np.diag(np.abs(np.diag(A))), np.eye(3) * abs(A[0, 0]) + 1e-9 * A @ A.T):
        lam = float(np.linalg.eigvalsh(S)[-1])
        assert abs(largest_eigenvalue_3(S) - lam) <= 1e-12 * abs(lam) + 1e-300


def test_certificate_format_groups_repeated_findings() -> None:
    """A failed braking check fails the later checks on many joints: the text shows two findings of each check in
    full and names the joints of the rest; ``findings`` keeps every one."""
    from pinbarrier.safety import Certificate, Finding

    fs = tuple(Finding("start", f"j{k}", 0.0, 1.0, 0.5, f"message {k}", "remedy") for k in range(5))
    fs += (Finding("braking", "j0", None, -1.0, 0.0, "no braking left", "see the notes"),)
    cert = Certificate(False, fs, ("a payload of at most 1 kg would pass",), np.zeros(5), None, None, 0.1)
    text = cert.format()
    assert "message 0" in text and "message 1" in text and "message 2" not in text
    assert "[start] and 3 more like these, on 'j2', 'j3', 'j4'" in text
    assert "no braking left" in text and "note: a payload of at most 1 kg would pass" in text
    assert len(cert.findings) == 6 and "message 4" in cert.format(per_check=10)


def test_certified_example_runs(tmp_path: Path) -> None:
    """examples/certified.py: a refused set (with the payload that would pass), then a certified run inside."""
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    out = subprocess.run(
        [sys.executable, str(root / "examples" / "certified.py"), "--duration", "1", "--no-plots", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=300, check=True,
    ).stdout  # fmt: skip
    assert "NOT CERTIFIED" in out and "would pass the braking check" in out
    assert "certified: True; uncertified samples: 0" in out and "inside: True" in out
    assert (tmp_path / "certified.npz").is_file()


# ---------------------------------------------------------------------------------------------- late samples, delays
@settings(max_examples=300, deadline=None)
@given(seed=seeds)
def test_lemma4c_every_instant_of_the_horizon_is_padded_viable(seed: int) -> None:
    """Lemma 4c: from a true start that is inside and viable with its velocity padded by e, any acceleration signal
    below the limits read at the (worse) corner with the padded velocity keeps the padded state viable and inside at
    *every* instant of [0, H], not only at its end: a sample that comes early or late finds it so."""
    rng = np.random.default_rng(seed)
    b = 10 ** rng.uniform(-1, 2)
    e = rng.choice([0.0, 10 ** rng.uniform(-4, -2)])
    d = 10 ** rng.uniform(-5, 0)
    w_max = np.sqrt(2 * b * d)  # padded velocity at most this toward the bound (viable)
    v0 = rng.uniform(-2 * w_max, w_max) - e
    H = 10 ** rng.uniform(-3.3, -2)
    dq_hi = max(v0 + e, 0.0) + 10 ** rng.uniform(-3, 0)
    # the corner the filter reads is further out and faster than the true start
    dd, dv = rng.uniform(0, 0.5) * d * rng.random(), rng.uniform(0, 1e-2) * rng.random()
    box = acceleration_box(-dd, v0 + dv, -10.0, d - dd, -10.0, dq_hi, H, b, 0.0, end_margin_v=e, every_instant=True)
    a_bar = float(box.upper)
    if not np.isfinite(a_bar):
        return
    # piecewise-constant signal below a_bar, exact extremum inside every piece
    cuts = np.sort(rng.uniform(0, H, 6))
    edges = np.concatenate([[0.0], cuts, [H]])
    q, v = 0.0, v0
    for t0, t1 in itertools.pairwise(edges):
        a = a_bar - rng.exponential(1.0) * rng.choice([0.0, 1.0, 10.0])
        for t in np.linspace(0.0, t1 - t0, 25):
            qt, vt = q + v * t + 0.5 * a * t * t, v + a * t
            assert qt <= d + 1e-12 * (1 + d)
            assert vt <= dq_hi - e + 1e-9
            w = vt + e
            assert w <= 0 or w * w <= 2 * b * (d - qt) * (1 + 1e-9) + 1e-15, (qt, vt, a, a_bar)
        if a < 0 < v < -a * (t1 - t0):  # interior extremum of the position
            assert q + v * v / (-2 * a) <= d + 1e-12 * (1 + d)
        q, v = q + v * (t1 - t0) + 0.5 * a * (t1 - t0) ** 2, v + a * (t1 - t0)


def test_delay_offsets_bound_the_motion_under_the_previous_torque() -> None:
    """:func:`delay_offsets`: any acceleration signal in [a_lo, a_hi] over any delay up to the bound moves the state
    no further than the offsets (exact extremum of each constant piece)."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        n = 3
        dq, ev = rng.uniform(-1, 1, n), rng.uniform(0, 1e-2, n)
        a_lo = -rng.uniform(0, 50, n)
        a_hi = a_lo + rng.uniform(0, 100, n)
        dmax = 10 ** rng.uniform(-4, -2.5)
        off = delay_offsets(dq, ev, a_lo, a_hi, dmax)
        v_true = dq + ev * rng.uniform(-1, 1, n)
        q, v = np.zeros(n), v_true.copy()
        t_end = dmax * rng.random()
        h = t_end / 39
        for _ in range(39):
            a = rng.uniform(a_lo, a_hi)
            q, v = q + v * h + 0.5 * a * h * h, v + a * h
            assert (q <= off[0] + 1e-12).all() and (-q <= off[1] + 1e-12).all()
            assert (v <= dq + ev + off[2] + 1e-12).all() and (v >= dq - ev - off[3] - 1e-12).all()


TIMING = {"two_link": (0.5 * T, 0.4 * T), "panda": (0.3 * T, 0.2 * T)}
"""(late, delay): on the Panda at these velocity bounds the design has no braking margin left from H ≈ 1.9 ms on
(Lemma 4's drift then grows as fast as the acceleration it bounds), so its horizon here is 1.5 ms."""


@pytest.mark.parametrize("name", sorted(CASES))
def test_certified_loop_with_late_samples_and_delayed_torques(name: str) -> None:
    """Theorem 3: samples up to ``late`` after one period (and early ones), each torque reaching the motors up to
    ``delay`` after its sample with the previous torque acting meanwhile. A reckless command at full effort
    toward the bounds, on the heaviest and the lightest plant, with pushes: the layer that assumes an exact period
    lets the arm cross (the scenario is a real test); declared, every substep stays inside and every sample is
    certified."""
    r = robot(name)
    bounds, u0 = _case(r, name)
    late, delay = TIMING[name]
    kept = {"scale": tuple(u0.scale), "com_lower": tuple(u0.com_lower), "com_upper": tuple(u0.com_upper)}
    u = Uncertainty.for_robot(r, **{**u0.as_dict(), **kept, "late": late, "delay": delay})
    des = pb.SumOfSines.within(bounds, 0.5, 0.3)
    q0, dq0 = des.center.copy(), np.zeros(r.nv)
    heavy = r.with_parameters(u.plant_theta(r, np.full(r.n_parameters // 10, u.scale[1]), u.payload_mass, u.com_upper))
    light = r.with_parameters(u.plant_theta(r, np.full(r.n_parameters // 10, u.scale[0])))
    ext = lambda t: u.push * np.sign(np.sin(25 * t + np.arange(r.nv)))  # noqa: E731
    exact, declared = (certify(r, bounds, x, des, q0, dq0, T, duration=0.2) for x in (u0, u))
    assert exact.ok and declared.ok, declared.format()
    assert declared.safety_filter.H == pytest.approx(T + late + delay)
    for plant in (heavy, light):
        runs = []
        for cert in (exact, declared):
            rng = np.random.default_rng(5)
            timing = lambda k, g=rng: (T * g.uniform(0.5, 1.0) if g.random() < 0.3 else T + late * g.random(),  # noqa: E731
                                       delay * g.random())  # fmt: skip
            runs.append(
                run_loop(
                    Reckless(r),
                    cert.safety_filter,
                    lambda t, p=plant: p,
                    bounds,
                    des,
                    q0,
                    dq0,
                    0.6,
                    T,
                    push=ext,
                    timing=timing,
                )
            )
        assert runs[0].crossings > 0, "an exact-period layer must cross here, else the test shows nothing"
        assert runs[1].finite and runs[1].uncertified == 0, runs[1]
        assert runs[1].crossings == 0, runs[1].worst_margin
        assert np.ptp(np.diff(runs[1].t)) > 0.5 * T  # the sample times did vary


def test_a_timing_the_arm_cannot_brake_over_is_refused_with_the_timing_that_passes() -> None:
    """Panda at the test's bounds: a horizon of 1.9 ms (late 0.5 ms, delay 0.4 ms at 1 kHz) leaves a braking margin of
    about 1e-5 rad/s² (Lemma 4's drift grows as fast as the acceleration), so no start can be certified; the
    certificate refuses and names the fraction of that timing with which it passes."""
    r = robot("panda")
    bounds, u0 = _case(r, "panda")
    kept = {"scale": tuple(u0.scale), "com_lower": tuple(u0.com_lower), "com_upper": tuple(u0.com_upper)}
    u = Uncertainty.for_robot(r, **{**u0.as_dict(), **kept, "late": 5e-4, "delay": 4e-4})
    des = pb.SumOfSines.within(bounds, 0.5, 0.3)
    cert = certify(r, bounds, u, des, des.center.copy(), np.zeros(r.nv), T, duration=0.1)
    assert not cert.ok and {f.check for f in cert.findings} <= {"braking", "start", "path"}
    assert any("samples at most" in n and "would pass this certificate" in n for n in cert.notes), cert.notes


@settings(max_examples=30, deadline=None)
@given(seed=seeds)
def test_holding_bound_holds_across_prismatic_joints(seed: int) -> None:
    """Proposition 6 on generated arms with prismatic joints mid-chain: a prismatic joint moves everything after it
    by up to its travel, which is part of every lever arm across it (without it the bound was exceeded, by up to
    1.23x on 6 of 7600 states of 4-joint arms)."""
    import tempfile

    from pinbarrier.campaign.arms import random_arm_urdf

    rng = np.random.default_rng(seed)
    with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as f:
        f.write(random_arm_urdf(rng, 4, kinds=("revolute", "prismatic")))
    r = pb.Robot.from_urdf(f.name)
    u = Uncertainty.for_robot(r, payload_mass=0.1 * moving_mass(r))
    bound = holding_bound(r, u)
    for _ in range(50):
        p = r.with_parameters(u.sample_plant(r, rng, corner=True))
        assert (np.abs(p.gravity(rng.uniform(r.lower, r.upper))) <= bound + 1e-9).all()


_SCARA = """<robot name="scara_like">
  <link name="base"/>
  {links}
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.2" rpy="{tilt} 0 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="50" velocity="2"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.3 0 0.1"/><axis xyz="0 0 1"/><limit lower="-2.5" upper="2.5" effort="50" velocity="2"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.25 0 0"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="50" velocity="2"/></joint>
  <joint name="j4" type="prismatic"><parent link="l3"/><child link="l4"/>
    <origin xyz="0.1 0 0"/><axis xyz="0 0 1"/><limit lower="-0.1" upper="0.1" effort="50" velocity="0.5"/></joint>
</robot>"""


@settings(max_examples=30, deadline=None)
@given(seed=seeds, tilted=st.booleans())
def test_holding_bound_uses_each_axis_angle_to_gravity(seed: int, tilted: bool) -> None:
    """Proposition 6's factor |ĝ × z_i|: exact where no revolute joint can change axis i's angle to gravity (the
    base's joint, and a joint below vertical joints only), else 1. On a SCARA-like arm upright, the two vertical
    joints carry no gravity torque (bound 0); tilted on its base, every bound must still hold, on corner plants at
    random configurations."""
    import tempfile

    from pinbarrier.safety.levers import gravity_factors

    rng = np.random.default_rng(seed)
    links = "".join(
        f'<link name="l{i}"><inertial><origin xyz="{x} {y} {z}"/><mass value="{m}"/>'
        f'<inertia ixx="{a}" iyy="{a}" izz="{a}" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        for i, (x, y, z, m, a) in enumerate(
            zip(*rng.uniform(-0.1, 0.1, (3, 4)), rng.uniform(0.5, 3, 4), rng.uniform(0.005, 0.02, 4), strict=True), 1
        )
    )
    tilt = float(rng.uniform(0.2, 1.3)) if tilted else 0.0
    with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as f:
        f.write(_SCARA.format(links=links, tilt=tilt))
    r = pb.Robot.from_urdf(f.name)
    s = gravity_factors(r)
    if tilted:  # the base joint keeps its angle to gravity; j2 turns with a tilted j1, so it gets the default 1
        np.testing.assert_allclose(s, [np.sin(tilt), 1.0, 1.0, 1.0], atol=1e-12)
    else:  # j1 and j2 stay vertical; j3 turns about j1 and j2 only, so its horizontal axis stays horizontal (1);
        # the prismatic j4 below j3 gets the default 1
        np.testing.assert_allclose(s, [0.0, 0.0, 1.0, 1.0], atol=1e-12)
    u = Uncertainty.for_robot(r, payload_mass=0.2 * moving_mass(r))
    bound = holding_bound(r, u)
    for _ in range(40):
        p = r.with_parameters(u.sample_plant(r, rng, corner=True))
        g = np.abs(p.gravity(rng.uniform(r.lower, r.upper)))
        assert (g <= bound + 1e-9).all(), (g, bound)


@settings(max_examples=25, deadline=None)
@given(seed=seeds)
def test_mass_regressor_from_jacobians_is_pinocchios(seed: int) -> None:
    """The filter builds each body's share of the mass matrix's regressor from its Jacobian (body_regressor; one
    Pinocchio pass instead of n regressor calls): stacked over the bodies it must equal the regressor with unit
    accelerations, no velocity and no gravity, on example arms (kinova's continuous joints too) and on generated arms
    with revolute, prismatic and continuous joints."""
    import tempfile

    from pinbarrier.campaign.arms import random_arm_urdf
    from pinbarrier.safety.plant_set import body_regressor, model_terms

    rng = np.random.default_rng(seed)
    with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as f:
        f.write(random_arm_urdf(rng, int(rng.integers(1, 7))))
    arms = [pb.Robot.from_urdf(f.name), robot(("two_link", "ur5", "panda", "kinova")[seed % 4])]
    for r in arms:
        ps = PlantSet(r, Uncertainty.for_robot(r, payload_mass=0.0))
        q = rng.uniform(np.maximum(r.lower, -np.pi), np.minimum(r.upper, np.pi))
        Js = ps.raw_terms(q, rng.standard_normal(r.nv))[1]
        YM = np.concatenate([body_regressor(J) for J in Js], axis=2)  # (n_k, n_i, 10 nb)
        qc, eye = r.configuration(q), np.eye(r.nv)
        for k in range(r.nv):
            Y = pin.computeJointTorqueRegressor(r._model_nog, r._data_nog, qc, np.zeros(r.nv), eye[k])
            np.testing.assert_allclose(YM[k], np.reshape(Y, YM[k].shape), rtol=0, atol=1e-12 * (1 + np.abs(Y).max()))
        # and the model it gives is Pinocchio's mass matrix
        np.testing.assert_allclose(
            np.einsum("kip,p->ik", YM, r.theta) + np.diag(r.model.armature), r.mass_matrix(q), atol=1e-10
        )
        # body_mass (what model_terms and link_terms sum) is the same contraction in another order, for any
        # parameters (it is linear in them), and for a plant's gives Pinocchio's mass matrix of that plant
        theta = rng.standard_normal(r.n_parameters)
        M, _ = model_terms(Js, np.zeros((r.nv, r.n_parameters)), theta, np.asarray(r.model.armature, dtype=float))
        ref = np.einsum("kip,p->ik", YM, theta) + np.diag(r.model.armature)
        np.testing.assert_allclose(M, ref, rtol=0, atol=1e-12 * (1 + np.abs(ref).max()))
        assert np.array_equal(M, M.T)  # symmetric to the bit: the filter inverts it as it is
        plant = r.with_parameters(Uncertainty.for_robot(r, scale=(0.8, 1.2)).sample_plant(r, rng))
        M_p, _ = model_terms(Js, np.zeros((r.nv, r.n_parameters)), plant.theta, np.asarray(r.model.armature, float))
        np.testing.assert_allclose(M_p, plant.mass_matrix(q), atol=1e-10 * (1 + np.abs(M_p).max()))


@pytest.mark.parametrize("name", ["two_link", "ur5"])
@pytest.mark.parametrize("mode", ["search", "shortcut", "quick", "quick_floor"])
def test_filter_step_is_its_pieces(name: str, mode: str) -> None:
    """SafetyFilter.step runs one compiled kernel per sample; it must decide as its documented pieces do
    (PlantSet.terms/at, true_limits, the quick path or the search's shortcut if on, search, then the clip and the
    torque of the centre model)."""
    r = robot(name)
    bounds = slow_bounds(r, 0.5)
    u = Uncertainty.for_robot(r, scale=(0.98, 1.02), payload_mass=0.02 * moving_mass(r))
    quick_mode = mode.startswith("quick")
    sf = SafetyFilter(r, bounds, u, T, quick=quick_mode, shortcut=mode == "shortcut", shortcut_backoff=0,
                      quick_floor=0.5 if mode == "quick_floor" else 0.0)  # fmt: skip
    assert (sf.quick, sf.shortcut) == (quick_mode, mode == "shortcut")
    rng = np.random.default_rng(3)
    certified = 0
    for _ in range(30):
        q = rng.uniform(0.5 * bounds.q_lower, 0.5 * bounds.q_upper)
        dq = rng.uniform(0.2 * bounds.dq_lower, 0.2 * bounds.dq_upper)
        a = rng.normal(0.0, 2.0, r.nv)
        st = sf.step(q, dq, a)
        ms = sf.plant_set.at(sf.plant_set.terms(q, dq), sf.theta_center)
        quick = sf.quick_path(ms, dq, sf.true_limits(q, dq), a) if mode != "search" else None
        assert (st.quick, st.shortcut) == (
            quick_mode and quick is not None,
            mode == "shortcut" and quick is not None,
        )
        iv = quick if quick is not None else sf.search(ms, dq, sf.true_limits(q, dq), a)
        assert st.certified == (iv.ok and bool((np.abs(ms.M_hat @ st.a_cmd + ms.h_hat) <= r.effort_limit).all()))
        np.testing.assert_array_equal(st.box.lower, iv.lower)
        np.testing.assert_array_equal(st.box.upper, iv.upper)
        np.testing.assert_array_equal(st.eps_model, iv.eps)
        if st.certified:
            certified += 1
            np.testing.assert_array_equal(st.a_cmd, np.minimum(np.maximum(a, iv.lower), iv.upper))
            np.testing.assert_allclose(st.tau, ms.M_hat @ st.a_cmd + ms.h_hat, rtol=1e-13, atol=1e-12)
    assert certified >= 10  # the comparison covered certified samples, not only refusals


class _TwinFilter(SafetyFilter):
    """A filter stepping a twin at every sample it steps: the twin runs the search alone (no quick path, no
    shortcut)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.twin = SafetyFilter(*args, **{**kwargs, "design": self.design, "quick": False, "shortcut": False})
        self.pairs: list[tuple[Any, Any, np.ndarray, np.ndarray]] = []

    def step(self, q: Any, dq: Any, a_star: Any = None, theta_hat: Any = None, **kw: Any) -> Any:  # type: ignore[override]
        out = super().step(q, dq, a_star, theta_hat, **kw)
        self.pairs.append((out, self.twin.step(q, dq, a_star, theta_hat, **kw), np.array(q), np.array(dq)))
        return out


def _twin_loop(name: str, w: float, frac: float, push: float, quick: bool) -> tuple[pb.Robot, Uncertainty, _TwinFilter]:
    """A certified 0.3 s loop of the barrier law on ``name`` (``"random"``: a generated 5-joint arm) with the set
    (links ±w, payload frac of the moving mass, push), through a :class:`_TwinFilter` with the certificate's
    design: the default filter, or the quick path with ``quick``."""
    if name == "random":
        import tempfile

        from pinbarrier.campaign.arms import random_arm_urdf

        with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as f:
            f.write(random_arm_urdf(np.random.default_rng(11), 5, kinds=("revolute",)))
        r = pb.Robot.from_urdf(f.name)
    else:
        r = robot(name)
    bounds = slow_bounds(r, 0.5)
    u = Uncertainty.for_robot(r, scale=(1 - w, 1 + w), payload_mass=frac * moving_mass(r), push=push * r.effort_limit,
                              com_lower=(-0.02,) * 3, com_upper=(0.02,) * 3, q_error=1e-4, dq_error=1e-3)  # fmt: skip
    des = pb.SumOfSines.within(bounds, 0.6, 0.4, period=2.0)
    q0, dq0, _ = des(0.0)
    cert = certify(r, bounds, u, des, q0, dq0, T, duration=0.3, remedies=False)
    assert cert.ok, cert.format()
    assert cert.safety_filter.quick and not cert.safety_filter.shortcut  # the default
    layer = _TwinFilter(r, bounds, u, T, design=cert.safety_filter.design, quick=quick)
    plant = r.with_parameters(u.sample_plant(r, np.random.default_rng(1), corner=True))
    res = run_loop(pb.make_controller("barrier", r, bounds), layer, lambda t: plant, bounds, des, q0, dq0, 0.3, T)
    assert res.crossings == 0 and res.uncertified == 0
    return r, u, layer


@pytest.mark.parametrize(
    ("name", "w", "frac", "push"),
    [
        ("two_link", 0.05, 0.1, 0.002),
        ("ur5", 0.05, 0.1, 0.002),
        ("panda", 0.02, 0.01, 0.0),
        ("random", 0.02, 0.05, 0.0),
    ],
)
def test_quick_path_keeps_the_torque_and_every_plant_inside(name: str, w: float, frac: float, push: float) -> None:
    """The quick path (Lemma 2 alone on the nominal command's own box, §8.5), along a certified loop: where it
    decides, the command is the nominal one, and the torque is the full search's bit for bit wherever that search
    keeps the command too; elsewhere the two filters agree. Under the quick path's torque every sampled plant of the
    set (corners, payload anywhere in its box, pushes at the bound) accelerates within Lemma 2's bound of the
    command, so within Theorem 1's limits less the drift."""
    r, u, layer = _twin_loop(name, w, frac, push, quick=True)
    rng = np.random.default_rng(7)
    decided = 0
    for k, (st_q, st_f, q, dq) in enumerate(layer.pairs):
        assert not st_f.quick
        if not st_q.quick:
            np.testing.assert_array_equal(st_q.tau, st_f.tau)  # the same search as without the quick path
            continue
        decided += 1
        assert st_q.certified and not st_q.clipped
        np.testing.assert_array_equal(st_q.a_cmd, st_q.a_nominal)
        if st_f.certified and not st_f.clipped:
            np.testing.assert_array_equal(st_q.tau, st_f.tau)
        if k % 20:
            continue
        b = st_q.box  # Theorem 1's limits on the true acceleration
        lo = np.maximum.reduce([b.position_lower, b.velocity_lower, b.viability_lower])
        hi = np.minimum.reduce([b.position_upper, b.velocity_upper, b.viability_upper])
        for i in range(6):
            p = r.with_parameters(u.sample_plant(r, rng, corner=i % 2 == 0))
            acc = p.forward_dynamics(q, dq, st_q.tau + u.push * rng.choice([-1.0, 1.0], r.nv))
            tol = 1e-9 * (1 + np.abs(acc))
            assert (np.abs(acc - st_q.a_cmd) <= st_q.eps_model + tol).all()
            assert (acc <= hi - st_q.drift + tol).all() and (acc >= lo + st_q.drift - tol).all()
    assert decided >= 0.5 * len(layer.pairs), (decided, len(layer.pairs))  # the quick path was exercised


@pytest.mark.parametrize(
    ("name", "w", "frac", "push", "decides"),
    [
        ("two_link", 0.05, 0.2, 0.002, True),
        ("ur5", 0.05, 0.2, 0.002, True),
        ("panda", 0.02, 0.02, 0.0, True),
        ("ur10", 0.02, 0.015, 0.0, False),  # the search clips here: the shortcut must stay out of its way
        ("random", 0.02, 0.05, 0.0, True),
    ],
)
def test_shortcut_gives_the_search_torque_along_a_loop(
    name: str, w: float, frac: float, push: float, decides: bool
) -> None:
    """The search's shortcut (the default, §8.5: Lemma 2 alone on max(cA, |a*|)) along a certified loop on the
    campaign's sets: at every sample the torque is bit for bit that of a twin filter running the search alone, so
    the loop is the search's loop; where the shortcut decides, the sample is certified and the command kept."""
    _, _, layer = _twin_loop(name, w, frac, push, quick=False)
    decided = 0
    for st_s, st_f, _q, _dq in layer.pairs:
        assert not st_f.shortcut and not st_f.quick and not st_s.quick
        np.testing.assert_array_equal(st_s.tau, st_f.tau)
        assert st_s.certified == st_f.certified
        if st_s.shortcut:
            decided += 1
            assert st_s.certified and not st_s.clipped
    if decides:
        assert decided > 0, "the shortcut never decided: the comparison did not cover it"


def test_quick_floor_is_validated_and_widens_the_box() -> None:
    """The quick path's floor kappa: in [0, 1], else a ConfigError that says what it is; the box it tests is
    max(|a*|, kappa cA), so it grows with kappa from the command's own box (0) to the shortcut's (1)."""
    r = robot("two_link")
    bounds = slow_bounds(r, 0.5)
    u = Uncertainty.for_robot(r, scale=(0.98, 1.02), payload_mass=0.02 * moving_mass(r))
    for bad in (-0.1, 1.5, float("nan"), "half"):
        with pytest.raises(pb.ConfigError, match="quick_floor"):
            SafetyFilter(r, bounds, u, T, quick=True, quick_floor=bad)  # type: ignore[arg-type]
    from pinbarrier.safety.filter import lemma2_box

    sf = SafetyFilter(r, bounds, u, T, quick=True)
    q, dq, a = np.zeros(r.nv), np.zeros(r.nv), np.array([0.1, -0.2])
    ms2 = sf.plant_set.at(sf.plant_set.terms(q, dq), sf.theta_center)
    A = sf._design_args[0]
    boxes = [lemma2_box(ms2, a, A, k) for k in (0.0, 0.5, 1.0)]
    np.testing.assert_array_equal(boxes[0], np.abs(a))
    assert (boxes[0] <= boxes[1]).all() and (boxes[1] <= boxes[2]).all() and (boxes[2] >= np.abs(a)).all()
    assert (boxes[2] > boxes[0]).any()  # the search's box cA reaches past this small command


def test_quick_path_is_the_default_through_certify_and_track() -> None:
    """The quick path with the floor 0.25 is on unless turned off (quick=False, quick_path=False: the search with its
    shortcut), and off where it does not apply (a declared delay; check_drift unless asked for); certify,
    make_controller and track pass the choice to the filter they build."""
    from pinbarrier.safety.filter import QUICK_FLOOR

    r = robot("two_link")
    bounds = slow_bounds(r, 0.5)
    u = Uncertainty.for_robot(r, scale=(0.98, 1.02), payload_mass=0.02 * moving_mass(r))
    des = pb.SumOfSines.within(bounds, 0.6, 0.4, period=2.0)
    q0, dq0, _ = des(0.0)
    sf = SafetyFilter(r, bounds, u, T)
    assert (sf.quick, sf.quick_floor, sf.shortcut, QUICK_FLOOR) == (True, 0.25, False, 0.25)
    off = SafetyFilter(r, bounds, u, T, design=sf.design, quick=False)
    assert not off.quick and off.shortcut
    assert not SafetyFilter(r, bounds, u, T, design=sf.design, check_drift=True).quick
    assert SafetyFilter(r, bounds, u, T, design=sf.design, check_drift=True, quick=True).quick  # asked for
    assert not SafetyFilter(r, bounds, replace(u, delay=0.5 * T), T).quick  # never with a delay
    assert not SafetyFilter(r, bounds, replace(u, delay=0.5 * T), T, quick=True).quick
    cert = certify(r, bounds, u, des, q0, dq0, T, duration=0.3, remedies=False)
    assert cert.ok and cert.safety_filter.quick and cert.safety_filter.quick_floor == QUICK_FLOOR
    assert not certify(
        r, bounds, u, des, q0, dq0, T, duration=0.3, remedies=False, quick_path=False
    ).safety_filter.quick
    assert pb.make_controller("certified", r, bounds, uncertainty=u, control_period=T).safety.quick
    law = pb.make_controller("certified", r, bounds, uncertainty=u, quick_path=False)
    assert not law.safety.quick and law.safety.shortcut
    seen: list[bool] = []
    step = SafetyFilter.step

    def spy(self: SafetyFilter, *a: Any, **kw: Any) -> Any:
        out = step(self, *a, **kw)
        seen.append(out.quick)
        return out

    SafetyFilter.step = spy  # type: ignore[method-assign]
    try:
        res = pb.track(r, des, duration=0.2, controller="certified", bounds=bounds, uncertainty=u)
    finally:
        SafetyFilter.step = step  # type: ignore[method-assign]
    assert res.meta["certified"] and res.meta["quick_path"] and sum(seen) > 0.5 * len(seen)


def test_brake_fraction_is_validated() -> None:
    r = robot("two_link")
    bounds, u = slow_bounds(r, 0.5), Uncertainty.for_robot(r)
    for bad in (0.0, -0.1, 1.5, float("nan")):
        with pytest.raises(PinbarrierError, match="brake must be in"):
            SafetyFilter(r, bounds, u, T, brake=bad)


def test_designs_kept_in_memory_are_copies_of_the_same_design() -> None:
    """choose_design keeps the last designs: asked again for the same arm, set and bounds it returns a copy equal to
    the one it computed (mutating it changes nothing kept), and another set, bound or armature is another design."""
    from pinbarrier.safety.design import _DESIGNS, choose_design, clear_design_cache

    r = robot("two_link")
    b = pb.JointBounds.from_robot(r, margin=0.05)
    u = Uncertainty.for_robot(r, payload_mass=0.05 * moving_mass(r))
    clear_design_cache()
    first = choose_design(PlantSet(r, u), b, 1e-3)
    assert len(_DESIGNS) == 1
    first.accel_limit[:] = -1.0  # the caller's copy only
    again = choose_design(PlantSet(r, u), b, 1e-3)
    assert len(_DESIGNS) == 1 and (again.accel_limit > 0).all()
    clear_design_cache()
    fresh = choose_design(PlantSet(r, u), b, 1e-3)
    for name in fresh._fields:
        assert np.array_equal(getattr(fresh, name), getattr(again, name)), name
    narrow = pb.JointBounds(b.q_lower, b.q_upper, 0.5 * b.dq_lower, 0.5 * b.dq_upper, b.joint_names)
    others = [
        (PlantSet(r, Uncertainty.for_robot(r, payload_mass=0.02 * moving_mass(r))), b),
        (PlantSet(r, u), narrow),
        (PlantSet(r.with_armature(0.01), u), b),
    ]
    for ps, bounds in others:
        choose_design(ps, bounds, 1e-3)
    assert len(_DESIGNS) == 4
    clear_design_cache()


@pytest.mark.parametrize("name", ["panda", "ur5", "kinova", "two_link"])
def test_payload_motion_is_pinocchios(name: str) -> None:
    """The payload body's world-aligned Jacobian, classical acceleration at zero joint acceleration and angular
    velocity are taken from the regressor's own pass (no forwardKinematics): they must be Pinocchio's, on random
    states (kinova: continuous joints)."""
    from pinbarrier.safety.plant_set import payload_motion

    r = robot(name)
    u = Uncertainty.for_robot(r, payload_mass=0.05 * moving_mass(r))
    ps = PlantSet(r, u)
    rng = np.random.default_rng(7)
    jid, frame = ps.L + 1, pin.LOCAL_WORLD_ALIGNED
    for _ in range(10):
        q = rng.uniform(np.maximum(r.lower, -np.pi), np.minimum(r.upper, np.pi))
        dq = rng.uniform(-2.0, 2.0, r.nv)
        _, Js, R, a_gf, v = ps.raw_terms(q, dq)
        J, acc_lin, acc_ang, w = payload_motion(Js[ps.L], R, a_gf, v, ps._gravity)
        m, d = r.model, r.model.createData()
        pin.forwardKinematics(m, d, r.configuration(q), dq, np.zeros(r.nv))
        pin.computeJointJacobians(m, d, r.configuration(q))
        acc = pin.getClassicalAcceleration(m, d, jid, frame)
        np.testing.assert_allclose(R, d.oMi[jid].rotation, atol=1e-12)
        np.testing.assert_allclose(J, pin.getJointJacobian(m, d, jid, frame).reshape(6, r.nv), atol=1e-12)
        np.testing.assert_allclose(acc_lin, acc.linear, atol=1e-10)
        np.testing.assert_allclose(acc_ang, acc.angular, atol=1e-10)
        np.testing.assert_allclose(w, pin.getVelocity(m, d, jid, frame).angular, atol=1e-12)


@pytest.mark.parametrize(
    ("name", "frac", "scale"),
    [("two_link", 0.1, 0.1), ("ur5", 0.05, 0.05), ("double_pendulum", 0.2, 0.02), ("panda", 0.02, 0.02)],
)
def test_a_passed_braking_check_has_a_sampled_braking_box(name: str, frac: float, scale: float) -> None:
    """Where the design's braking check passes, some box within the effort limits meets the bounds' braking need,
    and a sound bound's need is at least the sampled plants' exact one: so the least braking box with sampled errors
    (sampled_braking) must settle inside the effort limits at every design state. A bound below a sampled plant's
    error would show here."""
    from pinbarrier.safety.sampled import sampled_braking

    r = robot(name)
    b = pb.JointBounds.from_robot(r, margin=0.05)
    bounds = pb.JointBounds(b.q_lower, b.q_upper, 0.5 * b.dq_lower, 0.5 * b.dq_upper, b.joint_names)
    bounds = pb.JointBounds(
        np.where(np.isfinite(bounds.q_lower), bounds.q_lower, -np.pi),
        np.where(np.isfinite(bounds.q_upper), bounds.q_upper, np.pi),
        np.where(np.isfinite(bounds.dq_lower), bounds.dq_lower, -1.0),
        np.where(np.isfinite(bounds.dq_upper), bounds.dq_upper, 1.0),
        b.joint_names,
    )
    u = Uncertainty.for_robot(
        r, scale=(1 - scale, 1 + scale), payload_mass=frac * moving_mass(r), com_lower=(-0.02,) * 3,
        com_upper=(0.02,) * 3, pickup=True,
    )  # fmt: skip
    sf = SafetyFilter(r, bounds, u, 1e-3)
    assert (sf.design.margin > 0).all(), sf.design.margin  # the sets of the campaign's table: the check passes
    (x,) = sampled_braking(sf.plant_set, bounds, plants=100)
    assert x.leaves == 0 and x.fits == x.states, x


def test_certificate_tells_the_braking_checks_causes_apart() -> None:
    """A failed braking check comes with its cause. At 10 % payload on UR10 the sampled plants' exact errors leave no
    braking box (no bound can pass), yet one torque per design state brakes every joint (the check's box is the
    limit, not the arm); on xArm7 not even one torque does at some design states (no layer that stops every joint at
    once can pass). On the Panda at 5 % they leave a braking box within the effort limits (the bounds' conservatism
    fails it; UR5 at 15 %, which this case used, now passes: the design's finer payload cells). The payload remedy is found by bisection (measured: 0.46
    kg of the 0.841 declared), and a design with it passes the braking check."""
    verdicts = {
        "ur10": ("no bound can pass the braking check", "the limit is the check's box"),
        "xarm7": ("nor does any torque within the effort limits",),
        "panda": ("the bounds' conservatism",),
    }
    codes = {"ur10": "braking: box", "xarm7": "braking: arm", "panda": "braking: bounds"}  # Certificate.causes
    for name, expected in verdicts.items():
        r = robot(name)
        b = pb.JointBounds.from_robot(r, margin=0.05)
        b = pb.JointBounds(b.q_lower, b.q_upper, 0.5 * b.dq_lower, 0.5 * b.dq_upper, b.joint_names)
        u = Uncertainty.for_robot(
            r, scale=(0.98, 1.02), payload_mass=(0.05 if name == "panda" else 0.1) * moving_mass(r),
            com_lower=(-0.02,) * 3, com_upper=(0.02,) * 3, pickup=True, q_error=1e-4, dq_error=1e-3,
        )  # fmt: skip
        desired = pb.SumOfSines.within(b, 0.3, 0.3)
        q0, dq0, _ = desired(0.0)
        cert = certify(r, b, u, desired, q0, dq0, 1e-3)
        assert not cert.ok and any(f.check == "braking" for f in cert.findings)
        for verdict in expected:
            assert any(verdict in note for note in cert.notes), (name, cert.notes)
        assert codes[name] in cert.causes, (name, cert.causes)
        if name == "panda":
            (note,) = [n for n in cert.notes if n.startswith("a payload of ")]
            m = float(note.split()[3])
            assert 0 < m < u.payload_mass
            assert (SafetyFilter(r, b, replace(u, payload_mass=m), 1e-3).design.margin > 0).all()


def test_a_one_joint_arm_needs_no_kernels_of_its_own() -> None:
    """A one-joint arm passes the compiled filter the same argument types as any other (every per-joint array a
    writeable copy): no new compilation, which took 15 s on the first one-joint arm a user certified."""
    import tempfile

    from pinbarrier.campaign.arms import random_arm_urdf
    from pinbarrier.safety.filter import filter_kernel

    def step(r: pb.Robot) -> None:
        b = pb.JointBounds.from_robot(r, margin=0.05)
        sf = SafetyFilter(r, b, Uncertainty.for_robot(r, scale=(0.95, 1.05)), 1e-3)
        q = 0.5 * (b.q_lower + b.q_upper)
        sf.step(q, np.zeros(r.nv), np.zeros(r.nv), None)

    step(pb.Robot.load("two_link"))
    before = set(filter_kernel.signatures)
    with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as f:
        f.write(random_arm_urdf(np.random.default_rng(3), 1, kinds=("revolute",)))
    step(pb.Robot.from_urdf(f.name))
    assert set(filter_kernel.signatures) == before


_NO_EFFORT = """<robot name="no_effort"><link name="base"/>
  <link name="l1"><inertial><origin xyz="0.2 0 0"/><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.2 0 0"/><mass value="0.5"/><inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.005"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="0" velocity="2"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.4 0 0"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="0" velocity="2"/></joint>
</robot>"""


def test_certificate_says_when_a_joint_has_no_effort_limit(tmp_path: Path) -> None:
    """A URDF whose effort limits are 0 (read as none): the certificate says that the design's acceleration scale there is a choice and
    that no torque is bounded, and a braking finding on such a joint does not speak of an effort."""
    import warnings

    urdf = tmp_path / "no_effort.urdf"
    urdf.write_text(_NO_EFFORT)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", pb.PinbarrierWarning)  # "effort 0 read as no limit"
        r = pb.Robot.from_urdf(urdf)
    assert not np.isfinite(r.effort_limit).any()
    b = pb.JointBounds.from_robot(r, margin=0.05)
    q0 = 0.5 * (b.q_lower + b.q_upper)
    for payload, braking in ((0.0, False), (5.0, True)):
        u = Uncertainty.for_robot(r, scale=(0.5, 1.5), payload_mass=payload)
        cert = certify(r, b, u, lambda t: (q0, 0 * q0, 0 * q0), q0, 0 * q0, 1e-3, duration=0.1)
        assert any("no effort limit" in n and "'j1', 'j2'" in n for n in cert.notes), cert.notes
        findings = [f for f in cert.findings if f.check == "braking"]
        assert bool(findings) is braking
        assert all("no effort limit" in f.message and "effort-feasible" not in f.message for f in findings)


def test_one_torque_braking_solves_its_linear_program() -> None:
    """:func:`one_torque_braking`'s common deceleration is the best a single torque of the effort box does on the
    sampled plants: on the 2-link arm, against a 201 × 201 grid of torques evaluated exactly on the same plants at
    the same design states, it is at least the grid's best at the worst state (a linear program's optimum), close
    to it (the grid is fine), and reported at that state."""
    from pinbarrier.safety.sampled import _sampled_states, one_torque_braking

    r = robot("two_link")
    b = pb.JointBounds.from_robot(r, margin=0.05)
    u = Uncertainty.for_robot(r, scale=(0.9, 1.1), payload_mass=0.3 * moving_mass(r), pickup=True)
    ps = PlantSet(r, u)
    one = one_torque_braking(ps, b, plants=30, samples=6)
    assert one.states == 6 and 0 <= one.braked <= 6 and np.isfinite(one.deceleration)
    grid = np.stack(np.meshgrid(*[np.linspace(-e, e, 201) for e in r.effort_limit]), -1).reshape(-1, r.nv)
    best = []
    for _, v, _, _, models in _sampled_states(ps, b, 30, 6, 0):
        sign = np.where(v >= 0, 1.0, -1.0)
        worst = np.full(len(grid), np.inf)
        for M_p, h_p in models:  # each grid torque's common deceleration on these plants
            a = np.linalg.solve(M_p, (grid - h_p).T).T
            worst = np.minimum(worst, (-sign * a).min(axis=1))
        best.append(worst.max())
    assert one.deceleration >= min(best) - 1e-9
    assert one.deceleration <= min(best) + 0.05 * abs(min(best)) + 1.0
    assert one.state == int(np.argmin(best))
    assert one.braked == sum(x > 0 for x in best) or abs(min(best)) < 1.0


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), dof=st.integers(2, 5), fraction=st.sampled_from((0.0, 0.05, 0.2)))
def test_a_sampled_braking_box_means_one_torque_brakes(seed: int, dof: int, fraction: float, tmp_path_factory) -> None:  # type: ignore[no-untyped-def]
    """Wherever :func:`sampled_braking`'s least box settles inside the effort limits, its braking vector
    :math:`a^* = -\\mathrm{sign}(\\dot q)\\,m` is a torque within them under which no sampled plant accelerates a joint
    toward its velocity, so :func:`one_torque_braking`'s optimum cannot be below 0 there (generated arms, payloads
    0-20 %)."""
    from pinbarrier.campaign.arms import random_arm_urdf
    from pinbarrier.safety.sampled import one_torque_braking, sampled_braking

    rng = np.random.default_rng(seed)
    path = tmp_path_factory.mktemp("arm") / "arm.urdf"
    path.write_text(random_arm_urdf(rng, dof, kinds=("revolute", "prismatic", "continuous")))
    r = pb.Robot.from_urdf(path)
    b = pb.JointBounds.from_robot(r, margin=0.05)
    b = pb.JointBounds(
        np.where(np.isfinite(b.q_lower), b.q_lower, -np.pi), np.where(np.isfinite(b.q_upper), b.q_upper, np.pi),
        np.where(np.isfinite(b.dq_lower), 0.5 * b.dq_lower, -1.0), np.where(np.isfinite(b.dq_upper), 0.5 * b.dq_upper, 1.0),
        b.joint_names,
    )  # fmt: skip
    u = Uncertainty.for_robot(r, scale=(0.95, 1.05), payload_mass=fraction * moving_mass(r), pickup=True)
    ps = PlantSet(r, u)
    (box,) = sampled_braking(ps, b, plants=20, samples=6)
    one = one_torque_braking(ps, b, plants=20, samples=6)
    assert one.states == box.states == 6
    if box.fits == box.states:
        assert one.deceleration >= -1e-6, (box, one)  # rad/s²: the least box brakes by 0 on its worst plant


def test_largest_certified_payload_certifies_what_it_returns(capsys: pytest.CaptureFixture[str]) -> None:
    """:func:`largest_certified_payload` on the 2-link arm: a declared 20 kg payload fails; the payload it returns is
    below it, its certificate (recomputed here) passes, and twice it does not (so the search moved off 0). The CLI's
    ``--largest-payload`` prints what it found, in text and in JSON, with the declared set's exit status, and the
    payload it found certifies the same run when declared."""
    import json

    from pinbarrier.cli import main
    from pinbarrier.safety import largest_certified_payload

    r = robot("two_link")
    b = pb.JointBounds.from_robot(r, margin=0.05)
    b = pb.JointBounds(b.q_lower, b.q_upper, 0.5 * b.dq_lower, 0.5 * b.dq_upper, b.joint_names)
    u = Uncertainty.for_robot(r, payload_mass=20.0, pickup=True)
    desired = pb.SumOfSines.within(b, 0.5, 0.5)
    q0, dq0, _ = desired(0.0)
    assert not certify(r, b, u, desired, q0, dq0, 1e-3, duration=0.5, remedies=False).ok
    found = largest_certified_payload(r, b, u, desired, q0, dq0, 1e-3, duration=0.5)
    assert found.upto == 20.0 and 0 < found.payload_mass < 20.0 and found.certificate.ok
    assert found.fraction == pytest.approx(found.payload_mass / moving_mass(r))
    again = certify(r, b, replace(u, payload_mass=found.payload_mass), desired, q0, dq0, 1e-3, duration=0.5)
    assert again.ok
    assert not certify(r, b, replace(u, payload_mass=2 * found.payload_mass), desired, q0, dq0, 1e-3, duration=0.5).ok
    args = ["check", "two_link", "--velocity-scale", "0.5", "--fraction", "0.5", "--duration", "0.5", "--payload", "20",
            "--pickup"]  # fmt: skip
    assert main([*args, "--largest-payload"]) == 4
    assert "largest payload found that certifies this run" in capsys.readouterr().out
    assert main([*args, "--largest-payload", "--json"]) == 4
    doc = json.loads(capsys.readouterr().out)
    mass = doc["largest_payload"]["mass"]
    assert doc["largest_payload"]["certified"] is True and 0 < mass < 20.0
    assert main([*args[:-2], f"{mass!r}", "--pickup"]) == 0  # the printed payload certifies the same run
