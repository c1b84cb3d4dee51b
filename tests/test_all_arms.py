"""Every arm loads by path and tracks: each serial arm example-robot-data ships, the arms in the
``pybullet`` wheel's ``pybullet_data/`` (fetched by tests/fetch_pybullet_data.py; skipped without
it), and random 1-6 DoF arms written by the test. Each runs ``track()`` with the barrier law for
1 s (0.3 s for the generated ones) and must finish inside its bounds."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import pinbarrier as pb
from pinbarrier.campaign.arms import random_arm_urdf
from pinbarrier.validation import TRIANGLE_TOLERANCE

ROOT = Path(__file__).resolve().parent.parent
PYBULLET_DATA = ROOT / ".cache" / "pybullet_data"
FINGERS = ("panda_finger_joint1", "panda_finger_joint2")

# Every serial (fixed-base, single-chain) arm of example-robot-data: path under robots/, joints to lock.
EXAMPLE_ROBOT_DATA_ARMS: dict[str, tuple[str, tuple[str, ...]]] = {
    "panda": ("panda_description/urdf/panda.urdf", FINGERS),
    "panda_collision": ("panda_description/urdf/panda_collision.urdf", FINGERS),
    "ur3": ("ur_description/urdf/ur3_robot.urdf", ()),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", ()),
    "ur10": ("ur_description/urdf/ur10_robot.urdf", ()),
    "ur3_joint_limited": ("ur_description/urdf/ur3_joint_limited_robot.urdf", ()),
    "ur5_joint_limited": ("ur_description/urdf/ur5_joint_limited_robot.urdf", ()),
    "ur10_joint_limited": ("ur_description/urdf/ur10_joint_limited_robot.urdf", ()),
    "ur3_gripper": ("ur_description/urdf/ur3_gripper.urdf", ()),
    "ur5_gripper": ("ur_description/urdf/ur5_gripper.urdf", ()),
    "kinova": ("kinova_description/robots/kinova.urdf", ()),
    "z1": ("z1_description/urdf/z1.urdf", ()),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", ()),
    "so100": ("so_arm_description/urdf/so100.urdf", ("gripper",)),
    "so101": ("so_arm_description/urdf/so101.urdf", ("gripper",)),
    "double_pendulum": ("double_pendulum_description/urdf/double_pendulum.urdf", ()),
    "double_pendulum_continuous": ("double_pendulum_description/urdf/double_pendulum_continuous.urdf", ()),
    "double_pendulum_simple": ("double_pendulum_description/urdf/double_pendulum_simple.urdf", ()),
    "asr_twodof": ("asr_twodof_description/urdf/TwoDofs.urdf", ()),
    "finger_edu": ("finger_edu_description/robots/finger_edu.urdf", ()),
    "talos_left_arm": ("talos_data/robots/talos_left_arm.urdf", ()),
}

PYBULLET_ARMS: dict[str, tuple[str, tuple[str, ...]]] = {
    "kuka_iiwa": ("kuka_iiwa/model.urdf", ()),
    "xarm6": ("xarm/xarm6_robot.urdf", ()),
    "franka_panda": ("franka_panda/panda.urdf", FINGERS),
}


# Arms on which the barrier law, run as every other arm here, crosses a bound: a known gap, not a
# pass. pybullet_data's Panda gives every link an inertia of 0.1 kg m^2 (0.2 kg links included) and
# 12 N m to the wrist joints, so the default trajectory asks joint5 for 30.9x its effort limit
# (measured: `pytest tests/test_all_arms.py -k pybullet_franka -rx`): saturated 35 % of the time,
# the velocity bound of panda_joint7 is crossed by 0.93 rad/s. At 50 % of each range it stays inside
# (test_pybullet_panda_crossing_is_the_infeasible_trajectory).
KNOWN_CROSSINGS = {"pybullet:franka_panda": "effort-infeasible default trajectory (see KNOWN_CROSSINGS)"}


def finite_bounds(robot: pb.Robot) -> pb.JointBounds:
    """The URDF limits, with ±π where a joint has no position range (continuous joints, a range of
    0 read as none) and ±3 rad/s (m/s) where it has no velocity limit: every barrier active."""
    b = pb.JointBounds.from_robot(robot)
    ql = np.where(np.isfinite(b.q_lower), b.q_lower, -np.pi)
    qu = np.where(np.isfinite(b.q_upper), b.q_upper, np.pi)
    vu = np.where(np.isfinite(b.dq_upper), b.dq_upper, 3.0)
    return pb.JointBounds(ql, qu, -vu, vu, robot.joint_names)


def run_barrier(robot: pb.Robot, duration: float, known_crossing: str | None = None) -> pb.TrackingResult:
    result = pb.track(robot, duration=duration, controller="barrier", bounds=finite_bounds(robot))
    assert result.completed and result.finite, result.message
    assert len(result.t) == round(duration / result.control_period)
    s = result.summary()
    margins = (robot.name, s["worst_position_margin"], s["worst_velocity_margin"])
    if known_crossing is not None:
        assert not s["inside"], f"{margins}: now inside its bounds, remove it from KNOWN_CROSSINGS"
        pytest.xfail(
            f"{known_crossing}: worst velocity margin {s['worst_velocity_margin']:.3g}, "
            f"peak |tau|/limit {max(s['peak_torque_ratio']):.3g}, saturated {100 * s['saturated_fraction']:.3g} %"
        )
    assert s["inside"], margins
    return result


SHIPPED_ARMS = pytest.mark.parametrize(
    "name",
    [
        *(pytest.param(n, id=n) for n in EXAMPLE_ROBOT_DATA_ARMS),
        *(pytest.param(f"pybullet:{n}", id=f"pybullet_{n}") for n in PYBULLET_ARMS),
    ],
)


def shipped_arm(name: str) -> tuple[Path, tuple[str, ...]]:
    """The URDF path and the joints to lock of an example-robot-data or ``pybullet:`` arm (skip if absent)."""
    if name.startswith("pybullet:"):
        rel, locked = PYBULLET_ARMS[name.split(":", 1)[1]]
        path = PYBULLET_DATA / rel
        if not path.is_file():
            pytest.skip(f"{path} absent: run `python tests/fetch_pybullet_data.py` (downloads the pybullet wheel)")
        return path, locked
    rel, locked = EXAMPLE_ROBOT_DATA_ARMS[name]
    return pb.example_robot_data_dir() / rel, locked


def load_quietly(path: Path, locked: tuple[str, ...]) -> pb.Robot:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", pb.PinbarrierWarning)  # limits read as "none" are checked below
        return pb.Robot.load(path, locked)


@SHIPPED_ARMS
def test_arm_loads_by_path_and_tracks_one_second(name: str) -> None:
    path, locked = shipped_arm(name)
    robot = load_quietly(path, locked)
    assert robot.nv >= 2 and robot.locked_joints == locked
    assert not set(locked) & set(robot.joint_names)
    run_barrier(robot, 1.0, KNOWN_CROSSINGS.get(name))


def test_short_names_lock_the_grippers() -> None:
    """The loader everything uses gives so100/so101 without their gripper (payload on the wrist)."""
    for name in ("so100", "so101"):
        assert pb.Robot.from_example(name).locked_joints == ("gripper",)
        robot = pb.Robot.load(name)
        assert robot.locked_joints == ("gripper",) and "gripper" not in robot.joint_names
        assert robot.nv == 5
        assert robot.with_payload(0.5).theta[-10] == pytest.approx(robot.theta[-10] + 0.5)


def test_notes_name_the_limits_read_as_none() -> None:
    """double_pendulum's joints say lower = upper = 0, velocity = 0, effort = 0: loaded, and said so."""
    with pytest.warns(pb.PinbarrierWarning) as record:
        robot = pb.Robot.load("double_pendulum")
    said = "\n".join(str(w.message) for w in record)
    for joint in ("joint1", "joint2"):
        assert f"joint {joint!r}: <limit> gives lower = upper = 0" in said
        assert f"joint {joint!r}: <limit velocity> is 0, read as no velocity limit" in said
        assert f"joint {joint!r}: <limit effort> is 0, read as no effort limit" in said
    assert len(robot.notes) == 6
    assert np.isinf(robot.lower).all() and np.isinf(robot.velocity_limit).all()


def test_triangle_inequality_tolerance_admits_shipped_arms() -> None:
    """The only shipped arm whose inertias break the triangle inequality is pybullet_data's xarm6
    (by 0.37 % and 7.2 %, under the 10 % tolerance): noted, not refused."""
    for name, (rel, locked) in EXAMPLE_ROBOT_DATA_ARMS.items():
        robot = load_quietly(pb.example_robot_data_dir() / rel, locked)
        assert not [n for n in robot.notes if "triangle" in n], name
    path = PYBULLET_DATA / PYBULLET_ARMS["xarm6"][0]
    if not path.is_file():
        pytest.skip(f"{path} absent: run `python tests/fetch_pybullet_data.py`")
    robot = load_quietly(path, ())
    triangle = [n for n in robot.notes if "triangle" in n]
    assert len(triangle) == 2 and "link 'link2'" in triangle[0] and "link 'link3'" in triangle[1]
    assert "by 0.37 %" in triangle[0] and "by 7.2 %" in triangle[1]
    assert TRIANGLE_TOLERANCE == 0.1


# ---------------------------------------------------------------- arms the code writes (pinbarrier.campaign.arms)
@pytest.mark.parametrize("seed", range(12))
def test_generated_arm_tracks(tmp_path: Path, seed: int) -> None:
    rng = np.random.default_rng(1000 + seed)
    dof = 1 + seed % 6  # every size from 1 to 6 joints, twice
    path = tmp_path / f"random_{seed}.urdf"
    path.write_text(random_arm_urdf(rng, dof))
    robot = pb.Robot.load(path)
    assert robot.nv == dof and robot.notes == ()
    run_barrier(robot, 0.3)


def test_one_joint_arm_from_a_locked_two_link() -> None:
    """two_link with joint1 locked is a 1-DoF arm: regressor (1, 10), every law runs."""
    robot = pb.Robot.load("two_link", ("joint1",))
    assert robot.joint_names == ("joint2",)
    Y = robot.regressor(np.zeros(1), np.ones(1), np.ones(1), np.ones(1))
    assert Y.shape == (1, 10)
    np.testing.assert_allclose(Y @ robot.theta, robot.inverse_dynamics(np.zeros(1), np.ones(1), np.ones(1)))
    run_barrier(robot, 1.0)
    for law in ("paper", "slotine_li"):
        result = pb.track(robot, duration=0.2, controller=law, gains={"gamma": 0.5})
        assert result.completed, (law, result.message)


def test_pybullet_panda_crossing_is_the_infeasible_trajectory() -> None:
    """The KNOWN_CROSSINGS entry is the trajectory's doing: at half of each range (instead of 80 %)
    the same arm needs at most 0.92 of its effort limit, is never saturated and stays inside."""
    rel, locked = PYBULLET_ARMS["franka_panda"]
    path = PYBULLET_DATA / rel
    if not path.is_file():
        pytest.skip(f"{path} absent: run `python tests/fetch_pybullet_data.py`")
    robot = load_quietly(path, locked)
    bounds = finite_bounds(robot)
    s = pb.track(robot, pb.SumOfSines.within(bounds, fraction=0.5), duration=1.0, bounds=bounds).summary()
    assert s["inside"] and s["saturated_fraction"] == 0.0 and max(s["peak_torque_ratio"]) < 1.0, s


# ---------------------------------------------------------------- the certified layer on every arm (issue 10)
def certified_layer_runs(robot: pb.Robot, seed: int = 0) -> None:
    """The compiled safety layer on one arm: design, 20 filter steps at random states inside the bounds (chained
    and not), and a certificate of a slow motion. Every torque finite and within the effort limits; certified or
    not, nothing raises."""
    from pinbarrier.safety import SafetyFilter, Uncertainty, certify, moving_mass

    b = finite_bounds(robot)
    bounds = pb.JointBounds(b.q_lower, b.q_upper, 0.5 * b.dq_lower, 0.5 * b.dq_upper, b.joint_names)
    u = Uncertainty.for_robot(robot, scale=(0.98, 1.02), payload_mass=0.01 * moving_mass(robot))
    f = SafetyFilter(robot, bounds, u, 1e-3)
    rng = np.random.default_rng(seed)
    mid, half = 0.5 * (bounds.q_lower + bounds.q_upper), 0.5 * (bounds.q_upper - bounds.q_lower)
    eff = robot.effort_limit
    for i in range(20):
        q = mid + 0.8 * half * rng.uniform(-1, 1, robot.nv)
        dq = 0.8 * bounds.dq_upper * rng.uniform(-1, 1, robot.nv)
        step = f.step(q, dq, a_star=rng.normal(0.0, 5.0, robot.nv), successor=bool(i % 2))
        assert np.isfinite(step.tau).all() and (np.abs(step.tau) <= eff * (1 + 1e-9)).all(), (robot.name, step)
        assert np.isfinite(step.a_cmd).all() and isinstance(step.certified, bool)
    desired = pb.SumOfSines.within(bounds, 0.3, 0.2)
    q0, dq0, _ = desired(0.0)
    cert = certify(robot, bounds, u, desired, q0, dq0, 1e-3, duration=0.5, design=f.design, remedies=False)
    assert isinstance(cert.ok, bool) and (cert.ok or cert.findings), robot.name


@SHIPPED_ARMS
def test_certified_layer_runs_on_every_arm(name: str) -> None:
    certified_layer_runs(load_quietly(*shipped_arm(name)))


@pytest.mark.parametrize("seed", range(6))
def test_certified_layer_runs_on_generated_arms(tmp_path: Path, seed: int) -> None:
    rng = np.random.default_rng(2000 + seed)
    path = tmp_path / f"random_{seed}.urdf"
    path.write_text(random_arm_urdf(rng, 1 + seed))  # 1 to 6 joints
    certified_layer_runs(pb.Robot.load(path), seed)
