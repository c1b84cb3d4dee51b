"""The independent MuJoCo plant (pinbarrier/mujoco_plant.py): the same rigid-body model as Pinocchio's."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import load_robot

import pinbarrier as pb
from pinbarrier import seed
from pinbarrier.mujoco_plant import MujocoPlant, urdf_for_mujoco
from pinbarrier.simulation import RigidBodyPlant

ROBOTS = ("two_link", "ur5", "panda", "kinova")


def _true(robot: pb.Robot, rng: np.random.Generator) -> pb.Robot:
    """A perturbed plant: every link scaled by up to ±30 %, plus a 2 kg payload off the last joint's origin."""
    scale = np.repeat(1 + rng.uniform(-0.3, 0.3, robot.nv), 10)
    return robot.with_parameters(robot.theta * scale).with_payload(2.0, (0.03, -0.02, 0.05))


def assert_same_dynamics(plant: MujocoPlant, robot: pb.Robot, rng: np.random.Generator) -> None:
    """MuJoCo's M(q) and bias equal Pinocchio's to 1e-12 at 5 random states (±π where a joint has no range)."""
    lo = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    up = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    for _ in range(5):
        q = lo + (up - lo) * rng.random(robot.nv)
        dq = rng.normal(size=robot.nv)
        M, b = robot.mass_matrix(q), robot.inverse_dynamics(q, dq, np.zeros(robot.nv))
        np.testing.assert_allclose(plant.mass_matrix(q), M, rtol=0, atol=1e-12 * np.abs(M).max())
        np.testing.assert_allclose(plant.bias(q, dq), b, rtol=0, atol=1e-12 * max(1.0, np.abs(b).max()))


@pytest.mark.parametrize("name", ROBOTS)
def test_mass_matrix_and_bias_match_pinocchio(name: str) -> None:
    rng = np.random.default_rng(1)
    robot = _true(load_robot(name), rng)
    assert_same_dynamics(MujocoPlant(robot), robot, rng)


@pytest.mark.parametrize("name", ROBOTS)
def test_step_matches_the_pinocchio_plant(name: str) -> None:
    rng = np.random.default_rng(2)
    robot = _true(load_robot(name), rng)
    mj, pin_plant = MujocoPlant(robot), RigidBodyPlant(robot)
    q, dq = robot.neutral() + 0.1, 0.5 * rng.normal(size=robot.nv)
    tau = 0.2 * np.where(np.isfinite(robot.effort_limit), robot.effort_limit, 10.0) * rng.uniform(-1, 1, robot.nv)
    qa, va, qb, vb = q, dq, q, dq
    for _ in range(200):  # 0.1 s
        qa, va = mj.step(qa, va, tau, 5e-4)
        qb, vb = pin_plant.step(qb, vb, tau, 5e-4)
    np.testing.assert_allclose(qa, qb, atol=1e-9)
    np.testing.assert_allclose(va, vb, atol=1e-8)


def test_limits_and_damping_are_disabled() -> None:
    """Past the URDF limit MuJoCo must not push back: free fall there equals Pinocchio's."""
    robot = load_robot("panda")
    mj, pin_plant = MujocoPlant(robot), RigidBodyPlant(robot)
    q = robot.neutral().copy()
    q[3] = robot.upper[3] + 0.2  # beyond joint 4's upper limit
    dq = np.full(robot.nv, 0.3)
    a = mj.step(q, dq, np.zeros(robot.nv), 1e-3)
    b = pin_plant.step(q, dq, np.zeros(robot.nv), 1e-3)
    np.testing.assert_allclose(a[1], b[1], atol=1e-10)
    assert mj.model.opt.disableflags != 0 and not mj.model.jnt_limited.any()
    assert not mj.model.dof_damping.any() and not mj.model.dof_armature.any()


def test_urdf_text_has_no_meshes_and_fixes_locked_joints() -> None:
    robot = load_robot("panda")
    text = urdf_for_mujoco(robot)
    assert "<mesh" not in text and "package://" not in text
    for name in robot.locked_joints:
        assert f'name="{name}" type="fixed"' in text


def test_simulate_runs_on_the_mujoco_plant() -> None:
    robot = load_robot("two_link")
    b = seed.bounds(robot.joint_names)
    desired = pb.SumOfSines.within(b, fraction=0.9, velocity_fraction=0.8, period=3.0)
    res = pb.track(robot, desired, duration=1.0, bounds=b, plant=MujocoPlant(robot.with_payload(1.0)))
    assert res.summary()["inside"] and res.completed


def test_robot_without_urdf_is_refused() -> None:
    robot = load_robot("two_link")
    bare = pb.Robot(robot.model.copy(), name="bare")
    with pytest.raises(pb.URDFError, match="URDF"):
        MujocoPlant(bare)


PYBULLET_DATA = Path(__file__).resolve().parents[1] / ".cache" / "pybullet_data"


@pytest.mark.parametrize("rel", ["xarm/xarm6_robot.urdf", "kuka_iiwa/model.urdf", "franka_panda/panda.urdf"])
def test_urdfs_nobody_here_wrote_match_pinocchio(rel: str) -> None:
    """pybullet's URDFs, xArm6's inertias breaking the triangle inequality by rounding included: MuJoCo's compiler
    takes them (balanceinertia), and the plant's dynamics are the robot's own."""
    path = PYBULLET_DATA / rel
    if not path.exists():
        pytest.skip(f"{path} absent: run `python tests/fetch_pybullet_data.py`")
    robot = pb.Robot.from_urdf(path)
    assert_same_dynamics(MujocoPlant(robot), robot, np.random.default_rng(3))


def test_armature_is_the_robots_own() -> None:
    """Rotor inertia set on the robot (``model.armature``; Pinocchio's crba, aba and rnea include it) is MuJoCo's
    armature too, so both plants still have the same dynamics."""
    robot = load_robot("ur5").with_armature(np.linspace(0.01, 0.06, 6))
    rng = np.random.default_rng(4)
    assert_same_dynamics(MujocoPlant(robot), robot, rng)
    q = robot.neutral()
    np.testing.assert_allclose(
        np.diag(robot.mass_matrix(q)) - np.diag(load_robot("ur5").mass_matrix(q)), robot.model.armature, atol=1e-12
    )
