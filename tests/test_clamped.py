"""The reference-clamping baseline (pinbarrier/controllers/clamped.py)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import load_robot
from hypothesis import given, settings
from hypothesis import strategies as st

import pinbarrier as pb
from pinbarrier import seed
from pinbarrier.controllers.clamped import ClampedSlotineLi


@pytest.fixture(scope="module")
def law() -> ClampedSlotineLi:
    robot = load_robot("two_link")
    return ClampedSlotineLi(robot, seed.bounds(robot.joint_names))


def test_registered() -> None:
    assert pb.CONTROLLERS["clamped"] is ClampedSlotineLi


def test_equals_slotine_li_away_from_the_limits(law: ClampedSlotineLi) -> None:
    sl = pb.make_controller("slotine_li", law.robot, law.bounds)
    args = (np.array([0.1, -1.0]), np.array([0.3, 0.2]), np.array([0.15, -1.1]), np.array([0.2, 0.1]), np.ones(2))
    for a, b in zip(law.reference(*args), sl.reference(*args), strict=True):
        np.testing.assert_allclose(a, b)


@given(seed_=st.integers(0, 10_000))
@settings(max_examples=100, deadline=None)
def test_reference_within_the_clamps(law: ClampedSlotineLi, seed_: int) -> None:
    rng = np.random.default_rng(seed_)
    b = law.bounds
    q = rng.uniform(b.q_lower, b.q_upper)
    dq = rng.uniform(b.dq_lower, b.dq_upper)
    q_d = rng.uniform(b.q_lower, b.q_upper)
    dq_d = rng.uniform(b.dq_lower, b.dq_upper)
    dq_r, ddq_r = law.reference(q, dq, q_d, 3 * dq_d, rng.normal(size=2))  # a desired speed beyond the limit
    assert np.all(dq_r <= b.dq_upper) and np.all(dq_r >= b.dq_lower)
    assert np.all(dq_r <= law.k_position * (b.q_upper - q) + 1e-12)
    assert np.all(dq_r >= law.k_position * (b.q_lower - q) - 1e-12)
    assert np.all(np.isfinite(ddq_r))


def test_clamped_reference_acceleration(law: ClampedSlotineLi) -> None:
    b = law.bounds
    q = b.q_upper - 0.05  # position band k_p (A - q) = 0.5 rad/s is active
    dq = np.array([0.4, 0.4])
    dq_r, ddq_r = law.reference(q, dq, q, np.array([3.0, 3.0]), np.zeros(2))
    np.testing.assert_allclose(dq_r, law.k_position * 0.05)
    np.testing.assert_allclose(ddq_r, -law.k_position * dq)  # d/dt k_p (A - q)
    _, ddq_v = law.reference(np.zeros(2), dq, np.zeros(2), np.array([20.0, 20.0]), np.zeros(2))
    np.testing.assert_allclose(ddq_v, 0.0)  # on the velocity clamp the reference is constant


def test_bad_gain_raises() -> None:
    with pytest.raises(pb.ConfigError, match="k_position"):
        ClampedSlotineLi(load_robot("two_link"), k_position=0.0)
