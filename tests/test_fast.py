"""The fast per-sample path (pinbarrier.fast) gives the reference Controller.step's torque and estimate."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import load_robot
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import pinbarrier as pb
from pinbarrier import fast as fast_module
from pinbarrier.controllers import SlotineLi, make_controller
from pinbarrier.fast import FastController, fast_controller
from pinbarrier.simulation import RigidBodyPlant

ROBOTS = ("two_link", "ur5", "panda")
LAWS = ("barrier", "paper", "slotine_li")
RTOL = 1e-12


def _bounds(robot: pb.Robot) -> pb.JointBounds:
    return pb.JointBounds.from_robot(robot, margin=0.05)


def _state(bounds: pb.JointBounds, rng: np.random.Generator, reach: float = 0.98) -> tuple[np.ndarray, ...]:
    """Random (q, dq, q_d, dq_d, ddq_d) strictly inside the bounds; ``reach`` of each range is used."""
    lo = np.where(np.isfinite(bounds.q_lower), bounds.q_lower, -np.pi)
    up = np.where(np.isfinite(bounds.q_upper), bounds.q_upper, np.pi)
    mid, half = 0.5 * (lo + up), 0.5 * reach * (up - lo)
    vmid, vhalf = 0.5 * (bounds.dq_lower + bounds.dq_upper), 0.5 * reach * (bounds.dq_upper - bounds.dq_lower)
    n = bounds.nv
    q, q_d = (mid + half * rng.uniform(-1, 1, n) for _ in range(2))
    dq, dq_d = (vmid + vhalf * rng.uniform(-1, 1, n) for _ in range(2))
    return q, dq, q_d, dq_d, 5.0 * rng.standard_normal(n)


def _near_state(bounds: pb.JointBounds, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """A state close to a slow desired one: a tracking regime, where the barrier law's torque fits
    the effort limits and its estimates adapt (far-off states mostly exercise the torque scaling)."""
    q, dq, q_d, dq_d, ddq_d = _state(bounds, rng, reach=0.9)
    dq_d = 0.2 * dq_d
    q = np.clip(q_d + 0.01 * rng.standard_normal(bounds.nv), bounds.q_lower + 1e-3, bounds.q_upper - 1e-3)
    dq = dq_d + 0.02 * rng.standard_normal(bounds.nv)
    return q, dq, q_d, dq_d, 0.2 * ddq_d


def _pair(law: str, robot: pb.Robot, **gains: object) -> tuple[pb.Controller, FastController]:
    """A reference controller and the fast path of an identical, independent one."""
    bounds = _bounds(robot)
    ref = make_controller(law, robot, bounds, **gains)
    fast = fast_controller(make_controller(law, robot, bounds, **gains))
    assert fast is not None, f"no fast path for {law!r}"
    return ref, fast


def _close(a: np.ndarray, b: np.ndarray) -> float:
    """Largest error relative to the largest entry of ``a``."""
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(a)), 1e-300))


@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("law", LAWS)
def test_same_torque_and_estimate_over_many_steps(law: str, name: str) -> None:
    robot = load_robot(name)
    ref, fast = _pair(law, robot, gamma=5.0)  # a large gain, so the estimate moves visibly
    rng = np.random.default_rng(7)
    theta0 = ref.theta_hat.copy()
    scales = set()
    for i in range(60):
        x = _state(ref.bounds, rng) if i % 3 == 0 else _near_state(ref.bounds, rng)
        tau_ref = ref.step(*x, 1e-3)
        tau_fast = fast.step(*x, 1e-3)
        assert _close(tau_ref, tau_fast) < RTOL
        assert _close(ref.theta_hat, fast.theta_hat) < RTOL
        for attr in ("d_hat", "scale"):  # the barrier law's extra state
            if hasattr(ref, attr):
                assert _close(np.atleast_1d(getattr(ref, attr)), np.atleast_1d(getattr(fast.controller, attr))) < RTOL
        scales.add(getattr(ref, "scale", 1.0) < 1.0)
    assert not np.allclose(ref.theta_hat, theta0), "the estimate must have moved for the comparison to mean much"
    if law == "barrier":
        assert scales == {True, False}, "both the scaled and the unscaled branch must be exercised"


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**32 - 1), law=st.sampled_from(LAWS), name=st.sampled_from(ROBOTS))
def test_one_step_equivalence_property(seed: int, law: str, name: str) -> None:
    """Any state inside the bounds (up to 99.9 % of each range), any robot, any law."""
    robot = load_robot(name)
    ref, fast = _pair(law, robot, gamma=2.0)
    x = _state(ref.bounds, np.random.default_rng(seed), reach=0.999)
    dt = 10 ** np.random.default_rng(seed + 1).uniform(-4, -2)
    assert _close(ref.step(*x, dt), fast.step(*x, dt)) < RTOL
    assert _close(ref.theta_hat, fast.theta_hat) < RTOL


@pytest.mark.parametrize("law", LAWS)
def test_continuous_joints_use_the_configuration(law: str) -> None:
    """nq != nv: the fast path converts joint coordinates to Pinocchio's (cos, sin) as the reference does."""
    robot = load_robot("double_pendulum_continuous")
    assert robot.nq != robot.nv
    bounds = pb.JointBounds(
        np.full(robot.nv, -np.inf), np.full(robot.nv, np.inf), -np.ones(robot.nv), np.ones(robot.nv)
    )
    ref = make_controller(law, robot, bounds)
    fast = fast_controller(make_controller(law, robot, bounds))
    assert fast is not None
    rng = np.random.default_rng(3)
    for _ in range(10):
        x = (
            rng.uniform(-6, 6, robot.nv),
            rng.uniform(-0.9, 0.9, robot.nv),
            rng.uniform(-6, 6, robot.nv),
            rng.uniform(-0.9, 0.9, robot.nv),
            rng.standard_normal(robot.nv),
        )
        assert _close(ref.step(*x, 1e-3), fast.step(*x, 1e-3)) < RTOL
        assert _close(ref.theta_hat, fast.theta_hat) < RTOL


@pytest.mark.parametrize("law", LAWS)
def test_frozen_estimate_and_changing_period(law: str, panda: pb.Robot) -> None:
    ref, fast = _pair(law, panda, adapt=False)
    rng = np.random.default_rng(11)
    for dt in (1e-3, 2e-3, 1e-3, 5e-4):
        x = _state(ref.bounds, rng)
        assert _close(ref.step(*x, dt), fast.step(*x, dt)) < RTOL
    np.testing.assert_array_equal(fast.theta_hat, fast.controller.theta0)
    ref, fast = _pair(law, panda, gamma=3.0)
    for dt in (1e-3, 2e-3, 1e-3, 5e-4):  # the cached T·Γ must follow dt
        x = _state(ref.bounds, rng)
        ref.step(*x, dt)
        fast.step(*x, dt)
        assert _close(ref.theta_hat, fast.theta_hat) < RTOL


def test_estimate_is_shared_with_the_wrapped_controller(panda: pb.Robot) -> None:
    ctrl = make_controller("slotine_li", panda, _bounds(panda), gamma=3.0)
    fast = fast_controller(ctrl)
    assert fast is not None
    x = _state(ctrl.bounds, np.random.default_rng(0))
    fast.step(*x, 1e-3)
    assert fast.theta_hat is ctrl.theta_hat
    assert not np.array_equal(ctrl.theta_hat, ctrl.theta0)
    fast.reset()
    np.testing.assert_array_equal(ctrl.theta_hat, ctrl.theta0)
    assert fast.theta_hat is ctrl.theta_hat


@pytest.mark.parametrize("law", LAWS)
def test_bad_inputs_raise_the_reference_errors(law: str, two_link: pb.Robot) -> None:
    ref, fast = _pair(law, two_link)
    x = list(_state(ref.bounds, np.random.default_rng(5)))
    theta = fast.theta_hat.copy()
    nan = list(x)
    nan[1] = np.array([0.1, np.nan])
    with pytest.raises(pb.NonFiniteError, match="dq"):
        fast.step(*nan, 1e-3)
    wrong = list(x)
    wrong[0] = np.zeros(1)  # would broadcast silently in numpy
    with pytest.raises(pb.ShapeError):
        fast.step(*wrong, 1e-3)
    np.testing.assert_array_equal(fast.theta_hat, theta)  # untouched by a failed step
    # A list is fine (the reference path takes any array-like)
    assert _close(ref.step(*x, 1e-3), fast.step(*[v.tolist() for v in x], 1e-3)) < RTOL


def test_paper_outside_its_interval_raises_like_the_reference(two_link: pb.Robot) -> None:
    ref, fast = _pair("paper", two_link)
    q, dq, q_d, dq_d, ddq_d = _state(ref.bounds, np.random.default_rng(5))
    q = q.copy()
    q[1] = ref.bounds.q_upper[1] + 0.01
    with pytest.raises(pb.NonFiniteError, match="outside") as fast_err:
        fast.step(q, dq, q_d, dq_d, ddq_d, 1e-3)
    with pytest.raises(pb.NonFiniteError) as ref_err:
        ref.step(q, dq, q_d, dq_d, ddq_d, 1e-3)
    assert str(fast_err.value) == str(ref_err.value)


def test_unknown_subclass_has_no_fast_path(two_link: pb.Robot) -> None:
    class Custom(SlotineLi):
        def reference(self, q, dq, q_d, dq_d, ddq_d):  # type: ignore[no-untyped-def]
            return dq_d, ddq_d

    assert fast_controller(Custom(two_link)) is None
    assert isinstance(fast_controller(SlotineLi(two_link)), FastController)


def _textbook_rk4(robot: pb.Robot, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, h: float) -> tuple:
    fd = robot.forward_dynamics
    a1 = fd(q, dq, tau)
    q2, v2 = q + 0.5 * h * dq, dq + 0.5 * h * a1
    a2 = fd(q2, v2, tau)
    q3, v3 = q + 0.5 * h * v2, dq + 0.5 * h * a2
    a3 = fd(q3, v3, tau)
    q4, v4 = q + h * v3, dq + h * a3
    a4 = fd(q4, v4, tau)
    return q + h / 6 * (dq + 2 * v2 + 2 * v3 + v4), dq + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)


@pytest.mark.parametrize("name", [*ROBOTS, "double_pendulum_continuous"])
def test_buffered_rk4_plant_is_the_textbook_formula_to_the_bit(name: str) -> None:
    robot = load_robot(name)
    plant = RigidBodyPlant(robot.copy())
    rng = np.random.default_rng(2)
    for _ in range(5):
        q, dq, tau = rng.uniform(-1, 1, robot.nv), rng.uniform(-1, 1, robot.nv), rng.uniform(-5, 5, robot.nv)
        q_next, dq_next = plant.step(q, dq, tau, 5e-4)
        q_ref, dq_ref = _textbook_rk4(robot, q, dq, tau, 5e-4)
        np.testing.assert_array_equal(q_next, q_ref)
        np.testing.assert_array_equal(dq_next, dq_ref)
        again = plant.step(q, dq, tau, 5e-4)  # buffers reused: earlier results must not change
        np.testing.assert_array_equal(q_next, again[0])
        np.testing.assert_array_equal(dq_next, again[1])


@pytest.mark.parametrize("law", LAWS)
def test_simulate_with_and_without_the_fast_path(law: str, two_link: pb.Robot) -> None:
    """The same run (to rounding; here bit for bit) whether the loop uses the fast path or Controller.step."""
    bounds = _bounds(two_link)
    desired = pb.SumOfSines.within(bounds, 0.7)
    plant = two_link.with_payload(0.5)
    runs = [
        pb.simulate(make_controller(law, two_link, bounds, gamma=2.0), plant, desired, duration=0.3, fast=f)
        for f in (True, False)
    ]
    for key in ("q", "dq", "tau", "tau_cmd", "theta_hat", "fine_margins"):
        np.testing.assert_allclose(getattr(runs[0], key), getattr(runs[1], key), rtol=1e-10, atol=1e-12)
    assert runs[0].message == runs[1].message


def test_fine_margins_are_the_worst_over_every_substep(two_link: pb.Robot) -> None:
    """The loop keeps extremes of q and dq instead of margins; the result is the margins' minimum."""
    bounds = _bounds(two_link)
    run = pb.simulate(
        SlotineLi(two_link, bounds), two_link, pb.SumOfSines.within(bounds, 0.7), duration=0.2, substeps=1
    )
    sampled = np.array(bounds.margins(run.q, run.dq)).min(axis=1)
    assert (run.fine_margins <= sampled + 1e-15).all()
    assert np.all(sampled - run.fine_margins < 0.05)  # substeps add one sample each: close to the samples


def test_controller_fast_method(two_link: pb.Robot) -> None:
    ctrl = make_controller("slotine_li", two_link)
    fast = ctrl.fast()
    assert isinstance(fast, FastController) and fast.controller is ctrl

    class Custom(SlotineLi):
        pass

    custom = Custom(two_link)
    assert custom.fast() is custom  # no fast path: the law itself, same step signature


@pytest.mark.skipif(not fast_module.COMPILED, reason="numba not installed: the kernels already run as plain Python")
@pytest.mark.parametrize("law", LAWS)
def test_plain_python_kernels_give_the_same_step(law: str, monkeypatch: pytest.MonkeyPatch, panda: pb.Robot) -> None:
    """The kernels' uncompiled form (what runs without numba) is the same law: same torque as the reference."""
    for name in (
        "_paper_terms",
        "_barrier_terms",
        "_scaled_torque",
        "_clip_step",
        "_torque",
        "_adapt",
        "_slotine_li_terms",
    ):
        monkeypatch.setattr(fast_module, name, getattr(fast_module, name).py_func)
    ref, fast = _pair(law, panda, gamma=2.0)
    rng = np.random.default_rng(21)
    for i in range(20):
        x = _state(ref.bounds, rng) if i % 2 else _near_state(ref.bounds, rng)
        assert _close(ref.step(*x, 1e-3), fast.step(*x, 1e-3)) < RTOL
        assert _close(ref.theta_hat, fast.theta_hat) < RTOL


def test_int_and_strided_inputs(panda: pb.Robot) -> None:
    """The kernels are compiled for float64 arrays: an int array goes to the reference path (no compile
    of an int version mid-loop); a strided float view is computed by the kernels. Same numbers either way."""
    ref, fast = _pair("barrier", panda)
    q, dq, q_d, dq_d, ddq_d = _state(ref.bounds, np.random.default_rng(4))
    q_int = np.zeros(panda.nv, dtype=int)  # inside every Panda range except joint 4's
    q_int[3] = -1
    assert not fast._plain(q_int, dq, q_d, dq_d, ddq_d)
    wide = np.repeat(dq, 2)[::2]  # a strided view
    assert fast._plain(q, wide, q_d, dq_d, ddq_d)
    for x in ((q_int, dq, q_d, dq_d, ddq_d), (q, wide, q_d, dq_d, ddq_d)):
        assert _close(ref.step(*x, 1e-3), fast.step(*x, 1e-3)) < RTOL


def test_record_state_keeps_extremes_and_refuses_non_finite() -> None:
    rng = np.random.default_rng(8)
    states = [(rng.standard_normal(4), rng.standard_normal(4)) for _ in range(20)]
    ext = np.array([np.full(4, np.inf), np.full(4, -np.inf)] * 2)
    for q, dq in states:
        assert fast_module.record_state(q, dq, ext)
    qs, dqs = np.array([s[0] for s in states]), np.array([s[1] for s in states])
    np.testing.assert_array_equal(ext, [qs.min(0), qs.max(0), dqs.min(0), dqs.max(0)])
    before = ext.copy()
    for bad in (np.nan, np.inf, -np.inf):
        q = np.full(4, 100.0)
        q[2] = bad
        assert not fast_module.record_state(q, np.zeros(4), ext)
        assert not fast_module.record_state(np.zeros(4), q, ext)
    np.testing.assert_array_equal(ext, before)  # nothing recorded from a non-finite state


@pytest.mark.parametrize(
    "gains",
    [
        {"observer": 0.0},
        {"nu": 0.5, "kappa": 1.5, "brake": 1.0, "velocity_margin": 0.2, "position_margin": 0.05},
        {"min_scale": 0.9, "disturbance_box": 0.01, "control_period": 2e-3},
    ],
)
def test_barrier_options(gains: dict, ur5: pb.Robot) -> None:
    """The barrier law's own options reach the fast path (observer off, knee, cap, margins, scale floor)."""
    ref, fast = _pair("barrier", ur5, gamma=3.0, **gains)
    rng = np.random.default_rng(13)
    for i in range(30):
        x = _state(ref.bounds, rng) if i % 3 == 0 else _near_state(ref.bounds, rng)
        assert _close(ref.step(*x, 1e-3), fast.step(*x, 1e-3)) < RTOL
        assert _close(ref.theta_hat, fast.theta_hat) < RTOL
        assert _close(np.atleast_1d(ref.d_hat), np.atleast_1d(fast.controller.d_hat)) < RTOL
        assert ref.scale == pytest.approx(fast.controller.scale, rel=RTOL)
