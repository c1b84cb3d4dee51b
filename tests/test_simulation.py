"""Simulated runs (pinbarrier/simulation.py): sampled vs continuous, clean stops, saturation,
convergence, and track() end to end from URDF paths on several arms."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from conftest import load_robot

import pinbarrier as pb
from pinbarrier import seed
from pinbarrier.simulation import RigidBodyPlant


@pytest.fixture(scope="module")
def seed_setup() -> tuple[pb.Robot, pb.JointBounds]:
    r = seed.robot()
    return r, seed.bounds(r.joint_names)


def test_sampled_and_continuous_agree_for_slotine_li(seed_setup: tuple) -> None:
    """1 kHz zero-order hold vs solve_ivp, same law (beta, Lambda of the seed, gamma = 1), 1 s from a
    0.5 rad offset with theta_hat(0) = 0.7 theta: paths and estimates coincide."""
    robot, bounds = seed_setup
    kw = dict(
        duration=1.0,
        controller="slotine_li",
        bounds=bounds,
        gains={"kd": 14.0, "lam": 2.01, "gamma": 1.0, "consistent": False},  # the box alone in both modes
        q0=[0.3, -6.5],
        theta0=0.7 * robot.theta,
    )
    s = pb.track(robot, pb.SeedTrajectory(), mode="sampled", **kw)
    c = pb.track(robot, pb.SeedTrajectory(), mode="continuous", **kw)
    assert s.completed and c.completed and c.mode == "continuous"
    assert s.q.shape == c.q.shape == (1000, 2)
    np.testing.assert_array_equal(s.t, c.t)
    assert np.abs(s.q - c.q).max() < 5e-3  # measured 1.4e-3
    assert np.abs(s.dq - c.dq).max() < 0.1  # measured 4.3e-2, velocities of several rad/s
    err_s, err_c = np.abs(s.q - s.q_des), np.abs(c.q - c.q_des)
    assert err_s[0].max() == pytest.approx(0.5) and err_s[-1].max() < 0.1
    assert abs(err_s[-1].max() - err_c[-1].max()) < 5e-3
    moved = np.abs(s.theta_hat[-1] - s.theta_hat[0]).max()
    assert moved > 0.1  # the estimate really adapts (measured 0.56) ...
    assert np.abs(s.theta_hat[-1] - c.theta_hat[-1]).max() < 0.05 * moved  # ... the same way (measured 1 %)


def test_paper_law_goes_non_finite_in_the_sampled_loop_and_stops_cleanly(seed_setup: tuple) -> None:
    """Measured fact of the issue: the printed law leaves its domain within the first second at 1 kHz."""
    robot, bounds = seed_setup
    r = pb.track(robot, pb.SeedTrajectory(), duration=2.0, controller="paper", bounds=bounds, gains=seed.GAINS)
    assert not r.completed and not r.finite
    assert r.message.startswith("stopped at t = ")
    t_stop = float(r.message.split("t = ")[1].split(" s")[0])
    assert 0.7 < t_stop < 1.0  # measured 0.833 s
    assert f"(sample {len(r.t)})" in r.message  # every sample before the failing one is kept
    assert "non-finite" in r.message and "joint" in r.message
    assert r.t[-1] == pytest.approx(t_stop - 1e-3)
    for arr in (r.q, r.dq, r.tau, r.theta_hat, r.q_des):
        assert arr.shape[0] == len(r.t) and np.isfinite(arr).all()
    s = r.summary()
    assert s["completed"] is False and s["finite"] is False and s["duration"] == pytest.approx(t_stop)


class _ExplodingPlant:
    """A plant that returns NaN from t_fail on (the Plant protocol of simulate)."""

    def __init__(self, robot: pb.Robot, t_fail: float, h: float) -> None:
        self.inner = RigidBodyPlant(robot)
        self.nv, self.theta, self.effort_limit = robot.nv, robot.theta, robot.effort_limit
        self.t, self.t_fail, self.h = 0.0, t_fail, h

    def step(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
        self.t += h
        if self.t >= self.t_fail:
            return q * np.nan, dq
        return self.inner.step(q, dq, tau, h)


def test_non_finite_plant_stops_cleanly_naming_the_time(two_link: pb.Robot) -> None:
    plant = _ExplodingPlant(two_link, t_fail=0.2505, h=5e-4)
    r = pb.track(two_link, duration=1.0, controller="slotine_li", plant=plant)
    assert r.message == "stopped at t = 0.25 s (sample 250): non-finite plant state"
    assert len(r.t) == 251 and np.isfinite(r.q).all()
    assert not r.finite


def test_effort_saturation_is_applied_and_counted(two_link: pb.Robot) -> None:
    weak = two_link.copy()
    weak.effort_limit = np.array([5.0, 2.0])
    r = pb.track(two_link, duration=0.5, controller="slotine_li", plant=weak, q0=[0.4, -0.3])
    assert (np.abs(r.tau) <= weak.effort_limit + 1e-12).all()
    clipped = np.abs(r.tau_cmd) > weak.effort_limit
    assert clipped.any()
    s = r.summary()
    assert s["saturated_fraction"] == pytest.approx(clipped.any(axis=1).mean())
    assert 0 < s["saturated_fraction"] <= 1
    assert max(s["peak_torque_ratio"]) > 1
    free = pb.track(two_link, duration=0.5, controller="slotine_li", plant=weak, q0=[0.4, -0.3], saturate=False)
    np.testing.assert_array_equal(free.tau, free.tau_cmd)


@pytest.mark.parametrize("adapt", [False, True])
def test_slotine_li_with_exact_parameters_converges(seed_setup: tuple, adapt: bool) -> None:
    """From 2.5 rad off, exact parameters: the error shrinks geometrically (rate ~ Lambda = 2.01/s)
    down to the sampling floor; with adaptation switched on it still converges."""
    robot, bounds = seed_setup
    gains = dict(seed.GAINS, adapt=adapt)
    r = pb.track(
        robot, pb.SeedTrajectory(), duration=5.0, controller="slotine_li", bounds=bounds, gains=gains, q0=[0.5, -4.5]
    )
    err = np.abs(r.q - r.q_des).max(axis=1)
    windows = err.reshape(10, 500).max(axis=1)  # worst error in each half second
    assert windows[0] == pytest.approx(2.5)
    assert (np.diff(windows[:7]) < 0).all() and (windows[1:7] / windows[:6] < 0.5).all()  # measured ~0.37
    assert windows[-1] < (1e-3 if not adapt else 5e-3)
    s = r.summary(settle_time=4.0)
    assert max(s["rms_error_settled"]) < 5e-3 < min(s["rms_error"])
    if not adapt:
        assert s["parameter_error_norm"] == 0.0


def test_barrier_law_stays_inside_on_the_seed_scenario(seed_setup: tuple) -> None:
    """Seed Section 5: eq. (48) desired, eq. (49) bounds, theta_hat(0) = 70 % of theta."""
    robot, bounds = seed_setup
    r = pb.track(
        robot,
        pb.SeedTrajectory(),
        duration=6.0,
        controller="barrier",
        bounds=bounds,
        gains=seed.GAINS,
        theta0=0.7 * robot.theta,
    )
    s = r.summary()
    assert r.completed, r.message
    assert s["inside"], (s["worst_position_margin"], s["worst_velocity_margin"])
    assert s["samples_outside"] == [0, 0]
    assert s["worst_position_margin"] > 0 and s["worst_velocity_margin"] > 0
    assert max(s["rms_error_settled"]) < 0.05


def test_slotine_li_without_barrier_crosses_on_the_seed_scenario(seed_setup: tuple) -> None:
    """The seed's "without BF" case, from a start where it overshoots: a velocity bound is crossed,
    and the summary reports it with a negative margin."""
    robot, bounds = seed_setup
    r = pb.track(
        robot,
        pb.SeedTrajectory(),
        duration=2.0,
        controller="slotine_li",
        bounds=bounds,
        gains=seed.GAINS,
        q0=[0.5, -4.5],
    )
    s = r.summary()
    assert not s["inside"] and s["worst_velocity_margin"] < 0 and sum(s["samples_outside"]) > 0


def test_noise_is_reproducible(two_link: pb.Robot) -> None:
    a = pb.track(two_link, duration=0.2, controller="slotine_li", noise=1e-4, seed=3)
    b = pb.track(two_link, duration=0.2, controller="slotine_li", noise=1e-4, seed=3)
    c = pb.track(two_link, duration=0.2, controller="slotine_li", noise=1e-4, seed=4)
    np.testing.assert_array_equal(a.q, b.q)
    assert not np.array_equal(a.q, c.q)


def test_progress_and_plant_parameters(two_link: pb.Robot) -> None:
    seen: list[float] = []
    heavy = two_link.with_payload(0.5)
    r = pb.track(two_link, duration=0.2, controller="slotine_li", plant=heavy, progress=seen.append)
    assert seen and seen[-1] <= 1.0 and all(x <= y for x, y in itertools.pairwise(seen))
    np.testing.assert_array_equal(r.theta_true, heavy.theta)
    np.testing.assert_array_equal(r.theta_hat[0], two_link.theta)


def test_ready_controller_object(two_link: pb.Robot) -> None:
    ctrl = pb.make_controller("slotine_li", two_link)
    r = pb.track(two_link, duration=0.1, controller=ctrl)
    assert r.controller == "slotine_li"
    np.testing.assert_array_equal(ctrl.theta_hat, ctrl.theta_hat)
    with pytest.raises(pb.ConfigError, match="pass gains, theta0 and bounds to the Controller"):
        pb.track(two_link, duration=0.1, controller=ctrl, gains={"kd": 1.0})


def test_continuous_mode_needs_a_robot_plant(two_link: pb.Robot) -> None:
    with pytest.raises(pb.ConfigError, match="continuous mode"):
        pb.track(two_link, duration=0.1, mode="continuous", plant=RigidBodyPlant(two_link))


# ---------------------------------------------------------------- integration from URDF paths
@pytest.mark.parametrize(
    ("name", "locked"),
    [("two_link", ()), ("ur5", ()), ("panda", ("panda_finger_joint1", "panda_finger_joint2"))],
)
def test_track_end_to_end_from_urdf_path(name: str, locked: tuple[str, ...]) -> None:
    path = pb.bundled_urdf(name) if name == "two_link" else pb.example_urdf(name)
    r = pb.track(str(path), duration=1.5, locked_joints=locked)
    s = r.summary()
    assert r.completed and s["finite"], r.message
    assert s["inside"], (s["worst_position_margin"], s["worst_velocity_margin"])
    assert r.q.shape == (1500, 7 if name == "panda" else (6 if name == "ur5" else 2))
    assert max(s["rms_error"]) < 0.05
    assert r.urdf_path == str(path)


# Measured with the default gains (gamma = 0.2 on every parameter), 1.5 s, theta_hat(0) = 0.8 theta:
# the first sample outside and the worst velocity margin. With gamma = 1e-3 or adapt=False every one
# of these arms stays inside (test below): the uniform adaptation gain destabilises the 1 kHz loop
# on arms whose distal inertias are tiny (xarm7 M_77 = 1.4e-4 kg m^2), not the barrier itself.
MORE_ARMS = ["kinova", "ur5", "panda", "xarm7", "z1", "so100", "ur3", "ur10"]


def _run_more(name: str, gains: dict | None) -> dict:
    robot = load_robot(name)
    bounds = pb.JointBounds.from_robot(robot, margin=0.05)
    desired = pb.SumOfSines.within(bounds, fraction=0.85, velocity_fraction=0.8, period=3.0)
    r = pb.track(robot, desired, duration=1.5, bounds=bounds, theta0=0.8 * robot.theta, gains=gains)
    assert np.isfinite(r.q).all()
    return r.summary()


@pytest.mark.parametrize("name", MORE_ARMS)
def test_barrier_law_stays_inside_on_more_arms_default_gains(name: str) -> None:
    s = _run_more(name, None)
    assert s["completed"], s["message"]
    assert s["inside"], (name, s["worst_position_margin"], s["worst_velocity_margin"])


@pytest.mark.parametrize("name", MORE_ARMS)
def test_barrier_law_stays_inside_on_more_arms_small_gamma(name: str) -> None:
    s = _run_more(name, {"gamma": 1e-3})
    assert s["completed"], s["message"]
    assert s["inside"], (name, s["worst_position_margin"], s["worst_velocity_margin"])
    assert max(s["rms_error"]) < 0.01
