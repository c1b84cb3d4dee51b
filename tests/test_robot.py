r"""Robot model (pinbarrier/robot.py): Slotine–Li regressor, dynamics properties, limits, locking.

The regressor is checked against Pinocchio's own M (CRBA), C (Christoffel) and g on every arm
the library names and on more serial arms of example-robot-data, at random states with
:math:`\dot q \ne \dot q_r`.
"""

from __future__ import annotations

import zlib

import numpy as np
import pinocchio as pin
import pytest
from conftest import EXAMPLE_ARMS, EXTRA_ARMS, load_robot, random_state
from hypothesis import given, settings
from hypothesis import strategies as st

import pinbarrier as pb

ALL_ARMS = ("two_link", *EXAMPLE_ARMS, *EXTRA_ARMS)


def slotine_li_rhs(robot: pb.Robot, q: np.ndarray, dq: np.ndarray, dq_r: np.ndarray, ddq_r: np.ndarray) -> np.ndarray:
    return robot.mass_matrix(q) @ ddq_r + robot.coriolis_matrix(q, dq) @ dq_r + robot.gravity(q)


@pytest.mark.parametrize("name", ALL_ARMS)
def test_regressor_is_exact_slotine_li(name: str) -> None:
    robot = load_robot(name)
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    theta = robot.theta
    assert robot.n_parameters == theta.shape[0] == 10 * robot.nv
    for _ in range(8):
        q, dq, dq_r, ddq_r = random_state(robot, rng)
        Y = robot.regressor(q, dq, dq_r, ddq_r)
        assert Y.shape == (robot.nv, robot.n_parameters)
        rhs = slotine_li_rhs(robot, q, dq, dq_r, ddq_r)
        assert np.abs(Y @ theta - rhs).max() <= 1e-9 * max(1.0, np.abs(rhs).max())
        # the regressor is linear in theta: it holds for other parameters too
        theta2 = theta * rng.uniform(0.5, 1.5, theta.shape)
        other = robot.with_parameters(theta2)
        rhs2 = slotine_li_rhs(other, q, dq, dq_r, ddq_r)
        assert np.abs(Y @ theta2 - rhs2).max() <= 1e-9 * max(1.0, np.abs(rhs2).max())


@pytest.mark.parametrize("name", ["two_link", "ur5", "panda", "kinova"])
def test_regressor_with_dq_r_equal_dq_is_inverse_dynamics(name: str) -> None:
    robot = load_robot(name)
    rng = np.random.default_rng(7)
    q, dq, _, ddq = random_state(robot, rng)
    Y = robot.regressor(q, dq, dq, ddq)
    tau = robot.inverse_dynamics(q, dq, ddq)
    np.testing.assert_allclose(Y @ robot.theta, tau, atol=1e-9 * max(1.0, np.abs(tau).max()))


@pytest.mark.parametrize("name", ["two_link", "ur5", "panda", "kinova"])
def test_naive_pinocchio_regressor_is_not_slotine_li(name: str) -> None:
    """The pitfall: computeJointTorqueRegressor(q, dq_r, ddq_r) puts dq_r in both Coriolis slots."""
    robot = load_robot(name)
    rng = np.random.default_rng(11)
    q, dq, dq_r, ddq_r = random_state(robot, rng)
    qc = robot.configuration(q)
    naive = pin.computeJointTorqueRegressor(robot.model, robot.data, qc, dq_r, ddq_r).copy()
    rhs = slotine_li_rhs(robot, q, dq, dq_r, ddq_r)
    gap = np.abs(naive @ robot.theta - rhs).max()
    assert gap > 1e-3 * max(1.0, np.abs(rhs).max())
    # and the gap is exactly the Coriolis slot mix-up
    expected = robot.coriolis_matrix(q, dq_r) @ dq_r - robot.coriolis_matrix(q, dq) @ dq_r
    np.testing.assert_allclose(naive @ robot.theta - rhs, expected, atol=1e-9 * max(1.0, np.abs(rhs).max()))


@settings(max_examples=60, deadline=None)
@given(
    x=st.lists(st.floats(-5.0, 5.0), min_size=8, max_size=8),
)
def test_regressor_two_link_property(x: list[float]) -> None:
    robot = load_robot("two_link")
    q, dq, dq_r, ddq_r = (np.array(x[2 * i : 2 * i + 2]) for i in range(4))
    rhs = slotine_li_rhs(robot, q, dq, dq_r, ddq_r)
    assert np.abs(robot.regressor(q, dq, dq_r, ddq_r) @ robot.theta - rhs).max() <= 1e-9 * max(1.0, np.abs(rhs).max())


# ---------------------------------------------------------------- M and C
@pytest.mark.parametrize("name", ["two_link", "ur5", "panda", "kinova", "xarm7", "z1", "so100"])
def test_mass_matrix_symmetric_positive_definite(name: str) -> None:
    robot = load_robot(name)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = random_state(robot, rng)[0]
        M = robot.mass_matrix(q)
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0
        np.testing.assert_allclose(robot.inverse_mass_matrix(q) @ M, np.eye(robot.nv), atol=1e-8)


@pytest.mark.parametrize("name", ["two_link", "ur5", "panda", "kinova", "double_pendulum_continuous"])
def test_coriolis_is_christoffel(name: str) -> None:
    """Mdot - 2C is skew (Mdot by central differences along dq), and C(q, dq) dq is RNEA's bias."""
    robot = load_robot(name)
    rng = np.random.default_rng(5)
    for _ in range(4):
        q, dq, _, _ = random_state(robot, rng)
        h = 1e-6
        Mdot = (robot.mass_matrix(q + h * dq) - robot.mass_matrix(q - h * dq)) / (2 * h)
        N = Mdot - 2 * robot.coriolis_matrix(q, dq)
        scale = max(1.0, np.abs(Mdot).max())
        np.testing.assert_allclose(N + N.T, 0.0, atol=1e-6 * scale)
        bias = robot.inverse_dynamics(q, dq, np.zeros(robot.nv)) - robot.gravity(q)
        np.testing.assert_allclose(robot.coriolis_matrix(q, dq) @ dq, bias, atol=1e-9 * scale)


def test_forward_dynamics_inverts_inverse_dynamics(panda: pb.Robot, rng: np.random.Generator) -> None:
    q, dq, _, ddq = random_state(panda, rng)
    tau = panda.inverse_dynamics(q, dq, ddq)
    np.testing.assert_allclose(panda.forward_dynamics(q, dq, tau), ddq, atol=1e-8)


# ---------------------------------------------------------------- coordinates
def test_kinova_continuous_joints_nq_ne_nv() -> None:
    kinova = load_robot("kinova")
    assert (kinova.nq, kinova.nv) == (9, 6)
    assert kinova.continuous.tolist() == [True, False, False, True, False, True]
    assert np.isinf(kinova.lower[kinova.continuous]).all() and np.isinf(kinova.upper[kinova.continuous]).all()
    b = pb.JointBounds.from_robot(kinova)
    assert not b.position.bounded[kinova.continuous].any()
    assert b.position.bounded[~kinova.continuous].all()


@settings(max_examples=100, deadline=None)
@given(q=st.lists(st.floats(-20.0, 20.0), min_size=6, max_size=6))
def test_configuration_round_trip_continuous(q: list[float]) -> None:
    kinova = load_robot("kinova")
    qv = np.array(q)
    qc = kinova.configuration(qv)
    assert qc.shape == (9,)
    back = kinova.joint_coordinates(qc)
    wrapped = np.angle(np.exp(1j * qv))  # continuous joints come back in (-pi, pi]
    expect = np.where(kinova.continuous, wrapped, qv)
    np.testing.assert_allclose(np.exp(1j * back), np.exp(1j * expect), atol=1e-12)
    np.testing.assert_allclose(back[~kinova.continuous], qv[~kinova.continuous], atol=0)
    # and Pinocchio accepts it as a valid configuration (unit complex numbers)
    assert pin.isNormalized(kinova.model, qc, 1e-12)


def test_configuration_is_identity_without_continuous_joints(panda: pb.Robot) -> None:
    q = np.linspace(-1, 1, 7)
    np.testing.assert_array_equal(panda.configuration(q), q)
    np.testing.assert_array_equal(panda.joint_coordinates(q), q)


@pytest.mark.parametrize("name", ["panda", "z1", "so100", "kinova", "ur5"])
def test_neutral_strictly_inside_every_range(name: str) -> None:
    """z1 joint 2 is [0, 2.967] and Panda joint 4 excludes 0: neutral() is the midpoint there."""
    robot = load_robot(name)
    n = robot.neutral()
    bounded = np.isfinite(robot.lower)
    assert ((n > robot.lower) & (n < robot.upper))[bounded].all()
    zero_outside = bounded & ~((robot.lower < 0) & (robot.upper > 0))
    mid = 0.5 * (robot.lower[zero_outside] + robot.upper[zero_outside])
    np.testing.assert_allclose(n[zero_outside], mid)
    np.testing.assert_array_equal(n[~zero_outside], 0.0)


# ---------------------------------------------------------------- parameters
def test_with_parameters_round_trip_and_linearity(panda: pb.Robot, rng: np.random.Generator) -> None:
    theta = panda.theta
    same = panda.with_parameters(theta)
    np.testing.assert_allclose(same.theta, theta, rtol=1e-12, atol=1e-14)
    heavier = panda.with_parameters(1.2 * theta)
    np.testing.assert_allclose(heavier.theta, 1.2 * theta, rtol=1e-12, atol=1e-14)
    q = random_state(panda, rng)[0]
    np.testing.assert_allclose(heavier.mass_matrix(q), 1.2 * panda.mass_matrix(q), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(heavier.gravity(q), 1.2 * panda.gravity(q), rtol=1e-10, atol=1e-10)
    # the original is untouched
    np.testing.assert_array_equal(panda.theta, theta)


def test_with_parameters_rejects_bad_input(panda: pb.Robot) -> None:
    with pytest.raises(pb.ShapeError, match=r"theta must have shape \(70,\)"):
        panda.with_parameters(np.ones(3))
    bad = panda.theta.copy()
    bad[4] = np.nan
    with pytest.raises(pb.NonFiniteError, match="theta"):
        panda.with_parameters(bad)


def test_with_payload_changes_mass(panda: pb.Robot, rng: np.random.Generator) -> None:
    loaded = panda.with_payload(2.0, com=(0.0, 0.0, 0.1))
    dtheta = loaded.theta - panda.theta
    last = slice(10 * (panda.nv - 1), 10 * panda.nv)
    assert dtheta[last][0] == pytest.approx(2.0)  # mass of the last body
    assert dtheta[last][3] == pytest.approx(0.2)  # m c_z
    np.testing.assert_allclose(dtheta[: 10 * (panda.nv - 1)], 0.0, atol=0)
    q = random_state(panda, rng)[0]
    assert not np.allclose(loaded.gravity(q), panda.gravity(q))
    on_joint1 = panda.with_payload(1.0, joint="panda_joint1")
    assert on_joint1.theta[0] == pytest.approx(panda.theta[0] + 1.0)
    with pytest.raises(pb.JointError, match="no_such_joint"):
        panda.with_payload(1.0, joint="no_such_joint")


def test_parameter_names(two_link: pb.Robot) -> None:
    names = two_link.parameter_names
    assert len(names) == two_link.n_parameters
    assert names[0] == "joint1.m" and names[-1] == "joint2.I_zz"


# ---------------------------------------------------------------- limits and locking
def test_panda_limits_from_urdf(panda: pb.Robot) -> None:
    assert panda.nv == panda.nq == 7
    assert panda.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    j4 = 3
    assert panda.lower[j4] == pytest.approx(-3.0718) and panda.upper[j4] == pytest.approx(-0.0698)
    np.testing.assert_allclose(panda.velocity_limit, [2.175] * 4 + [2.61] * 3)
    np.testing.assert_allclose(panda.effort_limit, [87.0] * 4 + [12.0] * 3)
    np.testing.assert_allclose(panda.lower[[0, 1, 5]], [-2.8973, -1.7628, -0.0175])
    np.testing.assert_allclose(panda.upper[[0, 1, 5]], [2.8973, 1.7628, 3.7525])


def test_ur5_limits_from_urdf(ur5: pb.Robot) -> None:
    np.testing.assert_allclose(ur5.upper, [2 * np.pi] * 2 + [np.pi] + [2 * np.pi] * 3)
    np.testing.assert_allclose(ur5.velocity_limit, [3.15] * 3 + [3.2] * 3)
    np.testing.assert_allclose(ur5.effort_limit, [150.0] * 3 + [28.0] * 3)


def test_locked_joints_removed() -> None:
    path = pb.example_urdf("panda")
    full = pb.Robot.from_urdf(path)
    assert full.nv == 9 and "panda_finger_joint1" in full.joint_names
    locked = pb.Robot.from_urdf(path, locked_joints=("panda_finger_joint1", "panda_finger_joint2"))
    assert locked.nv == 7 and not any("finger" in n for n in locked.joint_names)
    assert locked.locked_joints == ("panda_finger_joint1", "panda_finger_joint2")
    # the fingers' mass went into the hand: total gravity on joint 2 unchanged at a test pose
    q = np.array([0.1, -0.4, 0.2, -2.0, 0.3, 1.5, 0.5])
    np.testing.assert_allclose(locked.gravity(q), full.gravity(np.r_[q, 0.0, 0.0])[:7], atol=1e-9)


def test_unknown_joint_to_lock_is_named() -> None:
    with pytest.raises(pb.JointError, match="panda_finger_joint9") as info:
        pb.Robot.from_urdf(pb.example_urdf("panda"), locked_joints=("panda_finger_joint9",))
    assert "panda_joint1" in str(info.value)  # lists the joints that exist


def test_from_example_unknown_name() -> None:
    with pytest.raises(pb.URDFError, match="no_such_arm"):
        pb.Robot.from_example("no_such_arm")


def test_wrong_shapes_raise_shape_error(panda: pb.Robot) -> None:
    with pytest.raises(pb.ShapeError, match=r"q must have shape \(7,\), got \(6,\)"):
        panda.mass_matrix(np.zeros(6))
    with pytest.raises(pb.ShapeError, match=r"dq_r must have shape \(7,\)"):
        panda.regressor(np.zeros(7), np.zeros(7), np.zeros(3), np.zeros(7))


def test_copy_is_independent(two_link: pb.Robot) -> None:
    c = two_link.copy()
    c.model.inertias[1] = pin.Inertia.FromDynamicParameters(2 * c.model.inertias[1].toDynamicParameters())
    assert c.theta[0] == pytest.approx(2 * two_link.theta[0])
    assert two_link.theta[0] != c.theta[0]


def test_frame_placement(two_link: pb.Robot) -> None:
    p0 = two_link.frame_placement(np.zeros(2))
    p1 = two_link.frame_placement(np.array([0.5, 0.0]))
    assert p0.shape == (3,) and not np.allclose(p0, p1)
    with pytest.raises(pb.JointError, match="nope"):
        two_link.frame_placement(np.zeros(2), frame="nope")


def test_with_armature_adds_rotor_inertia_and_refuses_bad_values() -> None:
    """``with_armature``: one number or one per joint, on the mass matrix's diagonal (the original untouched);
    a negative, non-finite or misshaped value is a PinbarrierError naming the joint."""
    r = pb.Robot.from_example("ur5")
    q = r.neutral()
    a = r.with_armature([0.01, 0.02, 0.03, 0.04, 0.05, 0.06])
    np.testing.assert_allclose(np.diag(a.mass_matrix(q) - r.mass_matrix(q)), [0.01, 0.02, 0.03, 0.04, 0.05, 0.06])
    assert (r.model.armature == 0).all() and (r.with_armature(0.5).model.armature == 0.5).all()
    tau = a.inverse_dynamics(q, np.zeros(6), np.ones(6))
    np.testing.assert_allclose(a.mass_matrix(q) @ np.ones(6) + a.inverse_dynamics(q, np.zeros(6), np.zeros(6)), tau)
    with pytest.raises(pb.PinbarrierError, match=r"'elbow_joint' is -0\.1"):
        r.with_armature([0, 0, -0.1, 0, 0, 0])
    with pytest.raises(pb.PinbarrierError, match="'wrist_1_joint'"):
        r.with_armature([0, 0, 0, np.nan, 0, 0])
    with pytest.raises(pb.PinbarrierError, match="shape"):
        r.with_armature([0.1] * 5)
    with pytest.raises(pb.PinbarrierError):
        r.with_armature("heavy")
