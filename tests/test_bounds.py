"""Joint bounds (pinbarrier/bounds.py): from the URDF with a margin, margins, checks, transforms."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import load_robot
from hypothesis import given, settings
from hypothesis import strategies as st

import pinbarrier as pb
from pinbarrier import seed


def test_from_robot_without_margin_is_the_urdf(panda: pb.Robot) -> None:
    b = pb.JointBounds.from_robot(panda)
    np.testing.assert_allclose(b.q_lower, panda.lower)
    np.testing.assert_allclose(b.q_upper, panda.upper)
    np.testing.assert_allclose(b.dq_upper, panda.velocity_limit)
    np.testing.assert_allclose(b.dq_lower, -panda.velocity_limit)
    assert b.joint_names == panda.joint_names and b.nv == 7


@settings(max_examples=50, deadline=None)
@given(margin=st.floats(0.0, 0.99))
def test_margin_keeps_a_fraction_of_each_half_range_clear(margin: float) -> None:
    panda = load_robot("panda")
    b = pb.JointBounds.from_robot(panda, margin=margin)
    half = 0.5 * (panda.upper - panda.lower)
    np.testing.assert_allclose(b.q_lower - panda.lower, margin * half, atol=1e-12)
    np.testing.assert_allclose(panda.upper - b.q_upper, margin * half, atol=1e-12)
    np.testing.assert_allclose(b.dq_upper, (1 - margin) * panda.velocity_limit)
    # Panda joint 4: shrunk about its own midpoint, still excluding 0
    assert b.q_upper[3] < 0 and b.position.center[3] == pytest.approx(0.5 * (panda.lower[3] + panda.upper[3]))


def test_bad_margin() -> None:
    robot = load_robot("two_link")
    for m in (-0.1, 1.0, np.nan):
        with pytest.raises(pb.BoundsError, match="margin must be in"):
            pb.JointBounds.from_robot(robot, margin=m)


def test_continuous_joints_get_no_position_barrier() -> None:
    kinova = load_robot("kinova")
    b = pb.JointBounds.from_robot(kinova, margin=0.05)
    assert np.isinf(b.q_lower[kinova.continuous]).all() and np.isinf(b.q_upper[kinova.continuous]).all()
    assert b.velocity.bounded.all()
    b.check(np.full(6, 2.0) * np.where(kinova.continuous, 50.0, 1.0), np.zeros(6), "state")  # any angle is fine


def test_asymmetric_velocity_bounds_kept() -> None:
    b = seed.bounds()
    np.testing.assert_array_equal(b.dq_lower, [-10.2, -4.2])
    np.testing.assert_array_equal(b.dq_upper, [4.2, 4.93])


def test_margins_and_check() -> None:
    b = pb.JointBounds([-1.0, 0.5], [1.0, 2.0], [-2.0, -1.0], [2.0, 3.0], ("a", "b"))
    lo_q, up_q, lo_v, up_v = b.margins(np.array([0.5, 2.5]), np.array([-2.5, 0.0]))
    np.testing.assert_allclose(lo_q, [1.5, 2.0])
    np.testing.assert_allclose(up_q, [0.5, -0.5])
    np.testing.assert_allclose(lo_v, [-0.5, 1.0])
    np.testing.assert_allclose(up_v, [4.5, 3.0])
    b.check(np.array([0.0, 1.0]), np.zeros(2), "ok")
    with pytest.raises(
        pb.StateOutsideBoundsError, match=r"here at t = 1\.5 s: joint 'b' position 2\.5 .*upper bound 2"
    ):
        b.check(np.array([0.0, 2.5]), np.zeros(2), "here", t=1.5)
    with pytest.raises(pb.StateOutsideBoundsError, match=r"joint 'a' velocity -2 .*lower bound -2"):
        b.check(np.array([0.0, 1.0]), np.array([-2.0, 0.0]), "edge")  # strictly inside: the bound itself is out
    with pytest.raises(pb.StateOutsideBoundsError, match="joint 'a' position is nan"):
        b.check(np.array([np.nan, 1.0]), np.zeros(2), "x")


def test_transforms_follow_the_bounds() -> None:
    b = pb.JointBounds([-1.0, 0.5], [1.0, 2.0], [-2.0, -1.0], [2.0, 3.0])
    np.testing.assert_array_equal(b.position.lower, b.q_lower)
    np.testing.assert_array_equal(b.velocity.upper, b.dq_upper)
    assert b.position.center.tolist() == [0.0, 1.25]


def test_with_names_and_as_dict() -> None:
    b = pb.JointBounds([-1.0], [1.0], [-2.0], [2.0]).with_names(("elbow",))
    assert b.joint_names == ("elbow",)
    assert b.as_dict() == {"q_lower": [-1.0], "q_upper": [1.0], "dq_lower": [-2.0], "dq_upper": [2.0]}
    assert "elbow" in repr(b)


def test_bounds_are_read_only() -> None:
    b = pb.JointBounds([-1.0], [1.0], [-2.0], [2.0])
    with pytest.raises(ValueError, match="read-only"):
        b.q_lower[0] = 5.0


def test_wider_than_reports_each_bound_past_the_urdf_and_tolerates_rounding(panda: pb.Robot) -> None:
    """One comparison for track() and the certificate: bounds equal to the URDF limits (up to the rounding
    of from_robot's mid ± half) are not wider; a widened one is named with its value and limit."""
    v = panda.velocity_limit
    assert pb.JointBounds.from_robot(panda).wider_than(panda) == []
    assert pb.JointBounds(panda.lower, panda.upper, -v, v).wider_than(panda) == []
    up = panda.upper.copy()
    up[3] += 1e-6
    assert pb.JointBounds(panda.lower, up, -0.5 * v, v).wider_than(panda) == [
        (3, "upper position", up[3], panda.upper[3])
    ]
