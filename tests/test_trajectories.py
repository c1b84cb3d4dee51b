"""Desired trajectories (pinbarrier/trajectories.py): exact derivatives, staying inside by construction."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import load_robot
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import pinbarrier as pb


def finite_difference_check(traj: pb.Desired, t: float, h: float = 1e-5, tol: float = 1e-6) -> None:
    q_p, dq_p, _ = traj(t + h)
    q_m, dq_m, _ = traj(t - h)
    _, dq, ddq = traj(t)
    np.testing.assert_allclose(dq, (q_p - q_m) / (2 * h), atol=tol)
    np.testing.assert_allclose(ddq, (dq_p - dq_m) / (2 * h), atol=tol)


@settings(max_examples=50, deadline=None)
@given(t=st.floats(1e-3, 20.0))
def test_seed_trajectory_derivatives(t: float) -> None:
    finite_difference_check(pb.SeedTrajectory(), t)


def test_seed_trajectory_is_eq48() -> None:
    for t in (0.0, 0.7, 3.0):
        q, _, _ = pb.SeedTrajectory()(t)
        assert q[0] == pytest.approx((-4 - 6 * np.exp(-2 * t)) * np.sin(t))
        assert q[1] == pytest.approx((-4 - 3 * np.exp(-t)) * np.cos(t))


@settings(max_examples=50, deadline=None)
@given(t=st.floats(1e-3, 10.0), ramp=st.sampled_from([0.0, 1.5]))
def test_sum_of_sines_derivatives_with_and_without_ramp(t: float, ramp: float) -> None:
    assume(abs(t - ramp) > 1e-3)  # the jerk jumps where the ramp ends (checked separately)
    traj = pb.SumOfSines(
        [0.1, -0.2], [[0.5, 0.3], [0.1, 0.2]], [[1.0, 2.0], [3.0, 0.5]], [[0.0, 1.0], [0.5, 0.0]], ramp=ramp
    )
    finite_difference_check(traj, t)


def test_ramp_starts_at_rest_at_the_center() -> None:
    traj = pb.SumOfSines([0.1, -0.2], [[0.5, 0.3]], [[1.0, 2.0]], [[0.7, 1.0]], ramp=1.0)
    q, dq, ddq = traj(0.0)
    np.testing.assert_allclose(q, [0.1, -0.2])
    np.testing.assert_allclose(dq, 0.0, atol=1e-15)
    np.testing.assert_allclose(ddq, 0.0, atol=1e-15)
    # C2 where the ramp ends (the jerk jumps there, so compare values rather than differences)
    before, after = traj(1.0 - 1e-9), traj(1.0 + 1e-9)
    for a, b in zip(before, after):
        np.testing.assert_allclose(a, b, atol=1e-6)


@pytest.mark.parametrize("name", ["panda", "ur5", "kinova", "z1", "so100"])
@pytest.mark.parametrize("fraction", [0.5, 0.95])
def test_within_stays_inside_the_bounds(name: str, fraction: float) -> None:
    robot = load_robot(name)
    bounds = pb.JointBounds.from_robot(robot, margin=0.05)
    traj = pb.SumOfSines.within(bounds, fraction=fraction, velocity_fraction=0.9, period=2.0)
    samples = [traj(t) for t in np.linspace(0, 30, 3001)]
    q = np.array([s[0] for s in samples])
    dq = np.array([s[1] for s in samples])
    finite = np.isfinite(bounds.q_lower)
    lo, up = np.where(finite, bounds.q_lower, -1.0), np.where(finite, bounds.q_upper, 1.0)
    half, mid = 0.5 * (up - lo), 0.5 * (up + lo)
    assert (np.abs(q - mid)[:, finite] <= fraction * half[finite] + 1e-12).all()
    assert (np.abs(q - mid)[:, finite].max(axis=0) > 0.99 * fraction * half[finite]).all()  # and uses it
    assert (np.abs(dq) <= 0.9 * bounds.dq_upper + 1e-12).all()
    for t in (0.3, 7.0):
        finite_difference_check(traj, t)


def test_within_bad_fraction() -> None:
    b = pb.JointBounds([-1.0], [1.0], [-1.0], [1.0])
    with pytest.raises(pb.ConfigError, match="fraction"):
        pb.SumOfSines.within(b, fraction=1.0)


def test_sum_of_sines_shapes() -> None:
    with pytest.raises(pb.ShapeError, match=r"SumOfSines.omega must have shape \(n_terms, 2\)"):
        pb.SumOfSines([0.0, 0.0], [[1.0, 1.0]], [[1.0, 1.0, 1.0]])
    with pytest.raises(pb.ConfigError, match="ramp"):
        pb.SumOfSines([0.0], [[1.0]], [[1.0]], ramp=-1.0)


@pytest.mark.parametrize(
    "desired",
    [
        pb.SeedTrajectory(),
        pb.SumOfSines(
            [0.1, 0.2], [[1.0, 2.0], [0.3, 0.1]], [[1.0, 2.0], [3.0, 0.5]], [[0.0, 1.0], [2.0, 3.0]], ramp=0.7
        ),
    ],
)
def test_vectorised_sample_equals_pointwise_calls(desired) -> None:
    t = np.arange(0.0, 2.0, 1e-3)
    batch = desired.sample(t)
    for i in range(3):
        pointwise = np.array([desired(float(x))[i] for x in t])
        assert batch[i].shape == pointwise.shape
        np.testing.assert_array_equal(batch[i], pointwise)


def test_sample_desired_checks_a_vectorised_trajectory_shape() -> None:
    from pinbarrier.simulation import sample_desired

    class Bad:
        def __call__(self, t):
            return np.zeros(2), np.zeros(2), np.zeros(2)

        def sample(self, times):
            return np.zeros((len(times), 3)), np.zeros((len(times), 2)), np.zeros((len(times), 2))

    with pytest.raises(pb.ShapeError, match=r"desired\.sample q has shape"):
        sample_desired(Bad(), np.arange(5) * 1e-3, 2)
