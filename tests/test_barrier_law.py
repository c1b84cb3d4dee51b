"""The recommended "barrier" law (pinbarrier/controllers/barrier.py): its pieces, checked against their math."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import load_robot
from hypothesis import given, settings
from hypothesis import strategies as st

import pinbarrier as pb
from pinbarrier import seed
from pinbarrier.controllers.barrier import BarrierLaw, soft_cap, torque_scale


@given(
    u=st.floats(-50, 50),
    h=st.floats(1e-3, 20),
    nu=st.floats(0.5, 0.95),
)
@settings(max_examples=200, deadline=None)
def test_soft_cap_inside_monotone_and_derivatives(u: float, h: float, nu: float) -> None:
    sig, d_u, d_h = soft_cap(u, h, nu)
    assert sig < h + 1e-12
    assert (sig == u) if u <= nu * h else (nu * h <= sig <= h)
    assert 0.0 <= d_u <= 1.0
    eps = 1e-4 * (1 - nu) * h  # well below the width (1 - ν)h of the curved part
    fd_u = soft_cap(u + eps, h, nu)[0] - soft_cap(u - eps, h, nu)[0]
    fd_h = soft_cap(u, h + eps, nu)[0] - soft_cap(u, h - eps, nu)[0]
    if abs(u - nu * h) > 10 * eps and abs(u - nu * (h + eps)) > 10 * eps:  # away from the knee's kink in h
        assert fd_u / (2 * eps) == pytest.approx(d_u, abs=1e-5, rel=1e-4)
        assert fd_h / (2 * eps) == pytest.approx(d_h, abs=1e-5, rel=1e-4)


def test_soft_cap_is_c1_at_the_knee() -> None:
    h, nu = 2.0, 0.9
    below = soft_cap(1.8 - 1e-9, h, nu)
    above = soft_cap(1.8 + 1e-9, h, nu)
    assert above[0] - below[0] == pytest.approx(2e-9, abs=1e-12)
    assert above[1] == pytest.approx(1.0, abs=1e-6) and below[1] == 1.0


def test_soft_cap_vanishes_with_the_band() -> None:
    assert soft_cap(5.0, 0.0, 0.9)[0] == pytest.approx(0.0, abs=1e-9)
    assert soft_cap(-1.0, 0.0, 0.9)[0] == -1.0  # moving away is never capped by h


@pytest.fixture(scope="module")
def law() -> BarrierLaw:
    robot = load_robot("two_link")
    return BarrierLaw(robot, seed.bounds(robot.joint_names))


def _random_state(law: BarrierLaw, rng: np.random.Generator, near: float = 0.0) -> tuple[np.ndarray, ...]:
    b = law.bounds
    R = b.q_upper - b.q_lower
    q = b.q_lower + R * rng.uniform(0.01 + near, 0.99 - near, b.nv)
    dq = rng.uniform(0.8 * b.dq_lower, 0.8 * b.dq_upper)
    q_d = b.q_lower + R * rng.uniform(0.05, 0.95, b.nv)
    dq_d = rng.uniform(0.5 * b.dq_lower, 0.5 * b.dq_upper)
    return q, dq, q_d, dq_d, rng.normal(size=b.nv)


@given(seed_=st.integers(0, 10_000))
@settings(max_examples=60, deadline=None)
def test_reference_inside_the_viable_band(law: BarrierLaw, seed_: int) -> None:
    """ℓ(q) < q̇_r < h(q): inside the velocity margin and below the stopping velocity toward each bound."""
    q, dq, q_d, dq_d, ddq_d = _random_state(law, np.random.default_rng(seed_))
    dq_r, ddq_r = law.reference(q, dq, q_d, dq_d, ddq_d)
    b = law.bounds
    assert np.all(dq_r < (1 - law.velocity_margin) * b.dq_upper + 1e-12)
    assert np.all(dq_r > (1 - law.velocity_margin) * b.dq_lower - 1e-12)
    stop_up = np.sqrt(2 * law.a_brake * np.maximum(law.q_hi - q, 0))
    stop_lo = np.sqrt(2 * law.a_brake * np.maximum(q - law.q_lo, 0))
    assert np.all(dq_r <= stop_up + 1e-12) and np.all(-dq_r <= stop_lo + 1e-12)
    assert np.all(np.abs(ddq_r) <= law.a_max + 1e-12)


@given(seed_=st.integers(0, 10_000))
@settings(max_examples=60, deadline=None)
def test_reference_acceleration_is_the_time_derivative(law: BarrierLaw, seed_: int) -> None:
    """q̈_r = d/dt q̇_r along (q + t q̇, desired + t·derivatives) wherever no clip is active."""
    rng = np.random.default_rng(seed_)
    q, dq, q_d, dq_d, ddq_d = _random_state(law, rng, near=0.02)
    dq = 0.3 * dq  # slow enough that |q̇| <= h (where the band's derivative is exact)
    _, ddq_r = law.reference(q, dq, q_d, dq_d, ddq_d)
    eps = 1e-6

    def at(t: float) -> np.ndarray:
        return law.reference(q + t * dq, dq, q_d + t * dq_d + 0.5 * t * t * ddq_d, dq_d + t * ddq_d, ddq_d)[0]

    fd = (at(eps) - at(-eps)) / (2 * eps)
    hi = np.minimum(
        (1 - law.velocity_margin) * law.bounds.dq_upper, np.sqrt(2 * law.a_brake * np.maximum(law.q_hi - q, 0))
    )
    lo = np.maximum(
        (1 - law.velocity_margin) * law.bounds.dq_lower, -np.sqrt(2 * law.a_brake * np.maximum(q - law.q_lo, 0))
    )
    exact = (np.abs(dq) <= np.minimum(hi, -lo)) & (np.abs(ddq_r) < law.a_max)
    np.testing.assert_allclose(ddq_r[exact], fd[exact], rtol=1e-4, atol=1e-4)


def test_reference_is_the_barrier_reference_in_the_middle(law: BarrierLaw) -> None:
    """Away from every band edge q̇_r = J(φ̇_d − Λ(φ − φ_d)), the position barrier reference."""
    b, pos = law.bounds, law.bounds.position
    q_d = 0.5 * (b.q_lower + b.q_upper) + 0.1
    q = q_d + 0.05
    dq_d = np.array([0.3, -0.2])
    dq_r, _ = law.reference(q, dq_d, q_d, dq_d, np.zeros(2))
    J, J_d = pos.dinverse_at(q), pos.dinverse_at(q_d)
    expect = J * (dq_d / J_d - law.lam * (pos.forward(q) - pos.forward(q_d)))
    np.testing.assert_allclose(dq_r, expect, rtol=1e-12)


def test_stopping_curve_reaches_zero_at_the_internal_margin(law: BarrierLaw) -> None:
    q = law.q_hi.copy()
    q_d = 0.5 * (law.bounds.q_lower + law.bounds.q_upper)
    dq_r, _ = law.reference(q, np.zeros(2), q, np.ones(2), np.zeros(2))  # the desired pushes toward the bound
    assert np.all(dq_r <= 1e-9)
    dq_r2, _ = law.reference(q, np.zeros(2), q_d, np.zeros(2), np.zeros(2))  # and it may always move away
    assert np.all(dq_r2 < 0)


def test_damping_is_capped_and_grows_near_a_bound(law: BarrierLaw) -> None:
    b = law.bounds
    mid = 0.5 * (b.q_lower + b.q_upper)
    k_mid = law.damping_rate(mid, np.zeros(2))
    near = b.q_upper - 1e-4 * (b.q_upper - b.q_lower)
    k_near = law.damping_rate(near, np.zeros(2))
    assert k_mid < k_near <= law.kappa / law.control_period
    assert k_near == pytest.approx(law.kappa / law.control_period)


@given(
    ff=st.lists(st.floats(-300, 300), min_size=3, max_size=3),
    fb=st.lists(st.floats(-1e4, 1e4), min_size=3, max_size=3),
)
@settings(max_examples=200, deadline=None)
def test_torque_scale_keeps_the_command_within_limits(ff: list[float], fb: list[float]) -> None:
    lim = np.array([200.0, 100.0, 50.0])
    tau_ff, tau_fb = np.array(ff), np.array(fb)
    c = torque_scale(tau_ff, tau_fb, lim, 0.0)
    assert 0.0 <= c <= 1.0
    fits = np.abs(tau_ff) < lim
    assert np.all(np.abs(tau_ff + c * tau_fb)[fits] <= lim[fits] * (1 + 1e-12))
    if np.all(np.abs(tau_ff + tau_fb) <= lim):
        assert c == 1.0


def test_step_equals_compute_and_updates_both_estimates() -> None:
    robot = load_robot("panda")
    law = BarrierLaw(robot)
    rng = np.random.default_rng(3)
    q = 0.5 * (robot.lower + robot.upper) + 0.2 * rng.uniform(-1, 1, robot.nv)
    args = (q, 0.01 * rng.normal(size=robot.nv), q + 0.001, np.zeros(robot.nv), np.zeros(robot.nv))
    tau_c, rate = law.compute(*args)
    tau_s = law.step(*args, 1e-3)
    np.testing.assert_array_equal(tau_c, tau_s)
    assert law.scale == 1.0
    assert np.any(law.d_hat != 0) and np.any(rate != 0)
    law.reset()
    assert np.all(law.d_hat == 0)


def test_disturbance_estimate_removes_a_constant_model_error() -> None:
    """Holding still with a 2 kg payload the controller does not know: d̂ absorbs it, s → 0."""
    robot = load_robot("two_link")
    plant = robot.with_payload(2.0)
    b = seed.bounds(robot.joint_names)
    q0 = np.array([0.5, -1.0])
    hold = pb.SumOfSines(q0, np.zeros((1, 2)), np.ones((1, 2)))
    law = BarrierLaw(robot, b, adapt=True, gamma=1e-9)  # θ̂ frozen in effect: only d̂ can learn
    res = pb.simulate(law, plant, hold, duration=1.0, q0=q0, dq0=np.zeros(2))
    assert res.summary()["inside"]
    g_err = plant.gravity(q0) - robot.gravity(q0)
    np.testing.assert_allclose(law.d_hat, g_err, rtol=0.05, atol=0.05)
    err = np.abs(res.q - q0).max(axis=1)
    assert err[-1] < 5e-3 and err[-1] < 0.5 * err[len(err) // 2]  # the position error decays (rate Λ)


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"nu": 1.0}, "nu"),
        ({"velocity_margin": 0.0}, "velocity_margin"),
        ({"brake": 0.0}, "brake"),
        ({"kappa": 2.5}, "kappa"),
        ({"observer": -1.0}, "observer"),
        ({"control_period": 0.0}, "control_period"),
    ],
)
def test_bad_options_raise(kw: dict[str, float], match: str) -> None:
    with pytest.raises(pb.ConfigError, match=match):
        BarrierLaw(load_robot("two_link"), **kw)


def test_sampled_run_near_the_bounds_stays_inside_with_model_error() -> None:
    """A 2-link run aimed at 97 % of each range at 90 % of the velocity bound, 30 % heavier links, 3 kg payload."""
    robot = load_robot("two_link")
    b = seed.bounds(robot.joint_names)
    plant = robot.with_parameters(1.3 * robot.theta).with_payload(3.0)
    desired = pb.SumOfSines.within(b, fraction=0.97, velocity_fraction=0.9, period=3.0)
    res = pb.track(robot, desired, duration=3.0, bounds=b, plant=plant, controller="barrier")
    s = res.summary()
    assert s["finite"] and s["inside"], s["message"]
