"""Control laws (pinbarrier/controllers): per-sample interface, adaptation, projection, gains."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import load_robot
from hypothesis import given, settings
from hypothesis import strategies as st

import pinbarrier as pb
from pinbarrier import seed
from pinbarrier.controllers import BarrierLaw, PaperLaw, ParameterBox, SlotineLi

LAWS = ("barrier", "paper", "slotine_li")


def inside_state(
    bounds: pb.JointBounds, rng: np.random.Generator, frac: float = 0.6, error: float = 0.01
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(q, dq, q_d, dq_d, ddq_d): desired inside ``frac`` of each bound, actual within ``error`` of it
    (relative to each range), so no law is driven into effort saturation."""

    def pick(lo: np.ndarray, up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lo_f = np.where(np.isfinite(lo), lo, -np.pi)
        up_f = np.where(np.isfinite(up), up, np.pi)
        mid, half = 0.5 * (lo_f + up_f), 0.5 * (up_f - lo_f)
        x_d = mid + frac * half * rng.uniform(-1, 1, lo.shape)
        return x_d + error * half * rng.uniform(-1, 1, lo.shape), x_d

    q, q_d = pick(bounds.q_lower, bounds.q_upper)
    dq, dq_d = pick(bounds.dq_lower, bounds.dq_upper)
    return q, dq, q_d, dq_d, 0.1 * rng.standard_normal(bounds.nv)


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("name", ["two_link", "panda", "kinova"])
def test_step_returns_finite_torque_and_adapts(law: str, name: str) -> None:
    robot = load_robot(name)
    ctrl = pb.make_controller(law, robot)
    assert ctrl.name == law
    rng = np.random.default_rng(1)
    for _ in range(5):
        x = inside_state(ctrl.bounds, rng)
        before = ctrl.theta_hat.copy()
        tau = ctrl.step(*x, 1e-3)
        assert tau.shape == (robot.nv,) and np.isfinite(tau).all()
        assert not np.array_equal(ctrl.theta_hat, before)  # Y^T s != 0 off the desired state
        assert ctrl.box.contains(ctrl.theta_hat)


@pytest.mark.parametrize("law", LAWS)
def test_adapt_false_keeps_theta_constant(law: str, panda: pb.Robot) -> None:
    ctrl = pb.make_controller(law, panda, adapt=False, theta0=1.1 * panda.theta)
    rng = np.random.default_rng(2)
    for _ in range(5):
        ctrl.step(*inside_state(ctrl.bounds, rng), 1e-3)
    np.testing.assert_array_equal(ctrl.theta_hat, 1.1 * panda.theta)
    _, rate = ctrl.compute(*inside_state(ctrl.bounds, rng))
    np.testing.assert_array_equal(rate, 0.0)


@pytest.mark.parametrize("law", LAWS)
def test_compute_and_step_agree(law: str, ur5: pb.Robot) -> None:
    ctrl = pb.make_controller(law, ur5, box=ParameterBox.unbounded(ur5.n_parameters))
    x = inside_state(ctrl.bounds, np.random.default_rng(3))
    theta = ctrl.theta_hat.copy()
    tau_c, rate = ctrl.compute(*x)
    np.testing.assert_array_equal(ctrl.theta_hat, theta)  # compute() is pure
    tau_s = ctrl.step(*x, 1e-3)
    np.testing.assert_allclose(tau_s, tau_c, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ctrl.theta_hat, theta + 1e-3 * rate, rtol=1e-12, atol=1e-15)
    # compute() with an explicit estimate uses that estimate
    tau_other, _ = ctrl.compute(*x, theta_hat=theta * 1.5)
    assert not np.allclose(tau_other, tau_c)


@pytest.mark.parametrize("law", LAWS)
def test_projection_keeps_estimate_in_box(law: str, two_link: pb.Robot) -> None:
    theta = two_link.theta
    box = ParameterBox(theta - 0.01, theta + 0.01)
    ctrl = pb.make_controller(law, two_link, gamma=1e4, box=box)
    rng = np.random.default_rng(4)
    hit = False
    for _ in range(50):
        x = inside_state(ctrl.bounds, rng)
        ctrl.step(*x, 1e-2)
        assert (ctrl.theta_hat >= box.lower).all() and (ctrl.theta_hat <= box.upper).all()
        hit |= bool(np.isclose(ctrl.theta_hat, box.lower).any() or np.isclose(ctrl.theta_hat, box.upper).any())
        # continuous-time projection: no rate pointing out of the box from a face
        _, rate = ctrl.compute(*x)
        on_lo, on_up = ctrl.theta_hat <= box.lower, ctrl.theta_hat >= box.upper
        assert (rate[on_lo] >= 0).all() and (rate[on_up] <= 0).all()
    assert hit  # the box was actually reached, so the clip was exercised


def test_reset(two_link: pb.Robot) -> None:
    ctrl = pb.make_controller("slotine_li", two_link)
    ctrl.step(*inside_state(ctrl.bounds, np.random.default_rng(0)), 1e-3)
    ctrl.reset()
    np.testing.assert_array_equal(ctrl.theta_hat, two_link.theta)


# ---------------------------------------------------------------- the laws' formulas
def test_slotine_li_reference_and_torque(two_link: pb.Robot) -> None:
    ctrl = SlotineLi(two_link, kd=5.0, lam=3.0)
    q, dq, q_d, dq_d, ddq_d = (np.array(v) for v in ([0.1, 0.2], [0.3, -0.1], [0.0, 0.5], [0.2, 0.0], [1.0, -1.0]))
    dq_r, ddq_r = ctrl.reference(q, dq, q_d, dq_d, ddq_d)
    np.testing.assert_allclose(dq_r, dq_d - 3.0 * (q - q_d))
    np.testing.assert_allclose(ddq_r, ddq_d - 3.0 * (dq - dq_d))
    s = dq - dq_r
    M, C, g = two_link.mass_matrix(q), two_link.coriolis_matrix(q, dq), two_link.gravity(q)
    tau, _ = ctrl.compute(q, dq, q_d, dq_d, ddq_d)
    np.testing.assert_allclose(tau, M @ ddq_r + C @ dq_r + g - 5.0 * s, atol=1e-10)


def test_paper_law_as_printed(two_link: pb.Robot) -> None:
    """Eqs. (38)-(41) evaluated by hand from the transforms."""
    bounds = seed.bounds(two_link.joint_names)
    beta, lam = 14.0, 2.01
    ctrl = PaperLaw(two_link, bounds, kd=beta, lam=lam, gamma=30.0)
    q, dq, q_d, dq_d, ddq_d = (np.array(v) for v in ([0.5, -1.0], [1.0, 0.5], [0.4, -0.8], [0.8, 0.2], [0.3, 0.1]))
    P, V = bounds.position, bounds.velocity
    e1, e2 = P.forward(q) - P.forward(q_d), V.forward(dq) - V.forward(dq_d)
    K1, K2 = P.dforward(q), V.dforward(dq)
    a = V.dforward(dq_d) * ddq_d - lam * e2
    v = V.forward(dq_d) - lam * e1
    r = e2 + lam * e1
    Y = two_link.regressor(q, dq, v / K1, a / K2)
    tau, rate = ctrl.compute(q, dq, q_d, dq_d, ddq_d)
    np.testing.assert_allclose(tau, Y @ two_link.theta - beta * K2 * r, rtol=1e-12)
    np.testing.assert_allclose(rate, -30.0 * Y.T @ (K2 * r), rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize(("q", "dq"), [([4.2, 0.0], [0.0, 0.0]), ([0.0, 0.0], [0.0, 4.93]), ([0.0, -7.1], [0.0, 0.0])])
def test_paper_law_outside_bounds_raises_non_finite_error(two_link: pb.Robot, q: list, dq: list) -> None:
    ctrl = PaperLaw(two_link, seed.bounds(two_link.joint_names))
    with pytest.raises(pb.NonFiniteError, match=r"paper: joint 'joint\d' (position|velocity) .* is outside"):
        ctrl.step(np.array(q), np.array(dq), np.zeros(2), np.zeros(2), np.zeros(2), 1e-3)


def test_non_finite_measurement_raises(two_link: pb.Robot) -> None:
    for law in LAWS:
        ctrl = pb.make_controller(law, two_link)
        with pytest.raises(pb.NonFiniteError, match=r"input dq is nan at joint 'joint2'"):
            ctrl.step(np.zeros(2), np.array([0.0, np.nan]), np.zeros(2), np.zeros(2), np.zeros(2), 1e-3)
        with pytest.raises(pb.ShapeError, match=r"q must have shape \(2,\)"):
            ctrl.step(np.zeros(3), np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2), 1e-3)


@settings(max_examples=100, deadline=None)
@given(
    u=st.lists(st.floats(0.0, 1.0), min_size=4, max_size=4),
    speed=st.floats(-50.0, 50.0),
)
def test_barrier_reference_velocity_stays_inside_velocity_bounds(u: list[float], speed: float) -> None:
    """dq_r = sigma(u) never leaves (delta_2, Delta_2), whatever the state (within the position range)."""
    robot = load_robot("two_link")
    bounds = seed.bounds(robot.joint_names)
    ctrl = BarrierLaw(robot, bounds)
    lo, up = bounds.q_lower, bounds.q_upper
    q = lo + (up - lo) * np.clip(np.array(u[:2]), 1e-6, 1 - 1e-6)
    q_d = lo + (up - lo) * (0.1 + 0.8 * np.array(u[2:]))
    dq = np.array([speed, -speed])
    dq_r, ddq_r = ctrl.reference(q, dq, q_d, np.zeros(2), np.zeros(2))
    assert np.isfinite(dq_r).all() and np.isfinite(ddq_r).all()
    assert (dq_r > bounds.dq_lower).all() and (dq_r < bounds.dq_upper).all()


def test_barrier_reference_toward_a_bound_vanishes_at_it(two_link: pb.Robot) -> None:
    bounds = seed.bounds(two_link.joint_names)
    ctrl = BarrierLaw(two_link, bounds)
    q_d = np.zeros(2)
    speeds = []
    for gap in (1e-1, 1e-3, 1e-6):
        q = np.array([bounds.q_upper[0] - gap, 0.0])  # far above q_d: the reference pulls back
        dq_r, _ = ctrl.reference(q, np.zeros(2), q_d, np.zeros(2), np.zeros(2))
        speeds.append(abs(dq_r[0]))
        assert dq_r[0] < 0
    assert speeds[0] > speeds[1] > speeds[2] and speeds[2] < 1e-4


# ---------------------------------------------------------------- gains and boxes
@pytest.mark.parametrize(
    ("law", "gains", "match"),
    [
        ("slotine_li", {"kd": -1.0}, "kd must be finite and > 0"),
        ("slotine_li", {"kd": [1.0, np.inf]}, "kd must be finite and > 0"),
        ("paper", {"lam": 0.0}, "lam must be finite and > 0"),
        ("paper", {"gamma": np.ones(3)}, "gamma must be a scalar, a vector of length 20"),
        ("barrier", {"nu": 1.0}, r"nu .*must be in \(0(\.0)?, 1(\.0)?\), got 1"),
        ("barrier", {"kappa": 0.0}, r"kappa .*must be in \(0(\.0)?, 2(\.0)?\), got 0"),
        ("barrier", {"control_period": 0.0}, "control_period must be .*> 0"),
        ("barrier", {"bandwidth": -3.0}, "bandwidth must be finite and > 0"),
        ("barrier", {"speed": 3.0}, "speed"),
    ],
)
def test_bad_gains_raise_config_error(two_link: pb.Robot, law: str, gains: dict, match: str) -> None:
    with pytest.raises(pb.ConfigError, match=match):
        pb.make_controller(law, two_link, **gains)


def test_diagonal_matrix_gains_accepted(two_link: pb.Robot) -> None:
    ctrl = pb.make_controller("paper", two_link, kd=14.0, lam=np.diag([2.01, 2.01]), gamma=np.diag([30.0] * 20))
    np.testing.assert_array_equal(ctrl.lam, [2.01, 2.01])
    np.testing.assert_array_equal(ctrl.gamma, np.full(20, 30.0))
    with pytest.raises(pb.ConfigError, match="diagonal matrix"):
        pb.make_controller("paper", two_link, lam=np.array([[1.0, 0.5], [0.5, 1.0]]))


def test_default_kd_scales_with_inertia(panda: pb.Robot) -> None:
    ctrl = pb.make_controller("slotine_li", panda)
    assert (ctrl.kd > 0).all() and ctrl.kd[0] > ctrl.kd[-1]  # the base sees far more inertia than the wrist


def test_theta0_outside_box(two_link: pb.Robot) -> None:
    box = ParameterBox(two_link.theta - 0.1, two_link.theta + 0.1)
    with pytest.raises(pb.ConfigError, match="theta0 lies outside the projection box"):
        pb.make_controller("slotine_li", two_link, theta0=two_link.theta + 1.0, box=box)
    with pytest.raises(pb.ShapeError, match="parameter box must have shape"):
        pb.make_controller("slotine_li", two_link, box=ParameterBox(np.zeros(3), np.ones(3)))


def test_parameter_box() -> None:
    box = ParameterBox.around(np.array([1.0, -2.0]), relative=0.5, absolute=[0.1, 0.1])
    np.testing.assert_allclose(box.lower, [0.4, -3.1])
    np.testing.assert_allclose(box.upper, [1.6, -0.9])
    th = np.array([5.0, -5.0])
    box.clip(th)
    np.testing.assert_allclose(th, [1.6, -3.1])
    rate = box.project_rate(np.array([1.6, -3.1]), np.array([1.0, -1.0]))
    np.testing.assert_array_equal(rate, [0.0, 0.0])
    np.testing.assert_array_equal(box.project_rate(np.array([1.6, -3.1]), np.array([-1.0, 1.0])), [-1.0, 1.0])
    with pytest.raises(pb.ConfigError, match=r"lower\[0\] = 2 exceeds upper\[0\] = 1"):
        ParameterBox([2.0], [1.0])
    with pytest.raises(pb.ConfigError, match="NaN"):
        ParameterBox([np.nan], [1.0])
    with pytest.raises(pb.ConfigError, match="relative width"):
        ParameterBox.around(np.ones(2), relative=-1)


def test_controllers_registry() -> None:
    assert set(LAWS) <= set(pb.CONTROLLERS)
    assert pb.CONTROLLERS["barrier"] is BarrierLaw and pb.CONTROLLERS["paper"] is PaperLaw


def test_law_drives_any_plant_loop(two_link: pb.Robot) -> None:
    """A hand-written loop (explicit Euler on ABA) with the per-sample interface tracks a setpoint."""
    ctrl = pb.make_controller("barrier", two_link)
    q, dq = np.array([0.3, -0.2]), np.zeros(2)
    q_d = np.array([0.0, 0.4])
    for _ in range(3000):
        tau = ctrl.step(q, dq, q_d, np.zeros(2), np.zeros(2), 1e-3)
        ddq = two_link.forward_dynamics(q, dq, tau)
        q, dq = q + 1e-3 * dq, dq + 1e-3 * ddq
    assert np.abs(q - q_d).max() < 1e-2
