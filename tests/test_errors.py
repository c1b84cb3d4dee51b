"""Input checking before any run (pinbarrier/errors.py and its callers).

Every bad input must raise a :class:`pinbarrier.PinbarrierError` subclass *before* the run, with a
message that names what is wrong: the file, the joint, the time, the value and the bound.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import pinbarrier as pb
from pinbarrier import seed

ERRORS = (
    pb.URDFError,
    pb.JointError,
    pb.BoundsError,
    pb.StateOutsideBoundsError,
    pb.ShapeError,
    pb.NonFiniteError,
    pb.ConfigError,
)


def test_every_error_is_a_pinbarrier_error() -> None:
    for err in ERRORS:
        assert issubclass(err, pb.PinbarrierError)
    assert issubclass(pb.StateOutsideBoundsError, pb.BoundsError)


# ---------------------------------------------------------------- URDF files
def write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_missing_urdf(tmp_path: Path) -> None:
    missing = tmp_path / "nowhere.urdf"
    with pytest.raises(pb.URDFError, match="not found") as info:
        pb.Robot.from_urdf(missing)
    assert str(missing) in str(info.value)
    with pytest.raises(pb.URDFError, match="not found"):  # track() from a path checks the same way
        pb.track(missing, duration=0.1)


def test_directory_instead_of_urdf(tmp_path: Path) -> None:
    with pytest.raises(pb.URDFError, match="not a file"):
        pb.Robot.from_urdf(tmp_path)


def test_malformed_xml(tmp_path: Path) -> None:
    p = write(tmp_path, "broken.urdf", '<robot name="r"><link name="a"/>')
    with pytest.raises(pb.URDFError, match=r"broken\.urdf is not well-formed XML: .*line 1"):
        pb.Robot.from_urdf(p)


def test_xml_that_is_not_urdf(tmp_path: Path) -> None:
    p = write(tmp_path, "page.urdf", '<?xml version="1.0"?><html><body/></html>')
    with pytest.raises(pb.URDFError, match=r"root element is <html>, a URDF needs <robot>"):
        pb.Robot.from_urdf(p)


def test_robot_without_name(tmp_path: Path) -> None:
    p = write(tmp_path, "anon.urdf", '<robot><link name="a"/></robot>')
    with pytest.raises(pb.URDFError, match="no name attribute"):
        pb.Robot.from_urdf(p)


def test_joint_naming_a_missing_link(tmp_path: Path) -> None:
    p = write(
        tmp_path,
        "dangling.urdf",
        '<robot name="r"><link name="a"/><link name="b"/>'
        '<joint name="elbow" type="revolute"><parent link="a"/><child link="zz"/>'
        '<limit lower="0" upper="1" effort="1" velocity="1"/></joint></robot>',
    )
    with pytest.raises(pb.URDFError, match=r"joint 'elbow' names child link 'zz'"):
        pb.Robot.from_urdf(p)


def test_urdf_without_movable_joint(tmp_path: Path) -> None:
    p = write(
        tmp_path,
        "rigid.urdf",
        '<robot name="r"><link name="a"/><link name="b"/>'
        '<joint name="weld" type="fixed"><parent link="a"/><child link="b"/></joint></robot>',
    )
    with pytest.raises(pb.URDFError, match="no movable joint"):
        pb.Robot.from_urdf(p)


def test_unknown_locked_joint_named() -> None:
    with pytest.raises(pb.JointError, match=r"\['wrist_9'\]"):
        pb.Robot.from_urdf(pb.bundled_urdf("two_link"), locked_joints=("wrist_9",))
    with pytest.raises(pb.JointError, match="wrist_9"):
        pb.track(pb.bundled_urdf("two_link"), duration=0.1, locked_joints=("wrist_9",))


# ---------------------------------------------------------------- bounds
def test_lower_not_below_upper_names_joint_and_values() -> None:
    with pytest.raises(pb.BoundsError, match=r"joint 'elbow': position lower bound 1 must be < upper bound 1"):
        pb.JointBounds([0, 1], [1, 1], [-1, -1], [1, 1], joint_names=("shoulder", "elbow"))
    with pytest.raises(pb.BoundsError, match=r"joint 'shoulder': velocity lower bound 2 must be < upper bound -2"):
        pb.JointBounds([0, 0], [1, 1], [2, -1], [-2, 1], joint_names=("shoulder", "elbow"))


def test_velocity_bounds_must_contain_zero() -> None:
    with pytest.raises(pb.BoundsError, match=r"joint 'j0': velocity bounds \(0.5, 1\) must contain 0"):
        pb.JointBounds([0], [1], [0.5], [1], joint_names=("j0",))


def test_bounds_wrong_shape_and_nan() -> None:
    with pytest.raises(pb.ShapeError, match=r"dq_upper must have shape \(2,\), got \(3,\)"):
        pb.JointBounds([0, 1], [1, 2], [-1, -1], [1, 1, 3])
    with pytest.raises(pb.BoundsError, match="q_upper contains NaN at joint index 1"):
        pb.JointBounds([0, 1], [1, np.nan], [-1, -1], [1, 1])
    with pytest.raises(pb.ShapeError, match="3 joint names for 2 joints"):
        pb.JointBounds([0, 1], [1, 2], [-1, -1], [1, 1], joint_names=("a", "b", "c"))


def test_bounds_for_wrong_robot(two_link: pb.Robot, panda: pb.Robot) -> None:
    with pytest.raises(pb.ShapeError, match="bounds are for 7 joints"):
        pb.track(two_link, duration=0.1, bounds=pb.JointBounds.from_robot(panda))


# ---------------------------------------------------------------- desired trajectory and start state
@pytest.fixture(scope="module")
def seed_setup() -> tuple[pb.Robot, pb.JointBounds]:
    r = seed.robot()
    return r, seed.bounds(r.joint_names)


def test_desired_leaving_the_bounds_names_joint_time_value_bound(seed_setup: tuple) -> None:
    robot, bounds = seed_setup

    def desired(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.array([0.0, 3.0 + 20.0 * t]), np.array([0.0, 0.0]), np.zeros(2)  # joint2 reaches 4.2 at t = 0.06

    with pytest.raises(pb.StateOutsideBoundsError) as info:
        pb.track(robot, desired, duration=0.2, bounds=bounds)
    msg = str(info.value)
    for part in ("desired trajectory", "t = 0.06 s", "'joint2'", "position 4.2", "upper bound 4.2"):
        assert part in msg, (part, msg)


def test_desired_velocity_outside_names_it(seed_setup: tuple) -> None:
    robot, bounds = seed_setup

    def desired(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        v = -11.0 if t > 0.05 else 0.0
        return np.zeros(2), np.array([v, 0.0]), np.zeros(2)

    with pytest.raises(
        pb.StateOutsideBoundsError, match=r"t = 0.051 s: joint 'joint1' velocity -11 .*lower bound -10.2"
    ):
        pb.track(robot, desired, duration=0.2, bounds=bounds)


def test_seed_trajectory_outside_urdf_bounds_is_caught_at_the_right_time(seed_setup: tuple) -> None:
    """Eq. (48) with bounds tighter than eq. (49): q_d1 = (-4 - 6e^{-2t}) sin t dips below -4.2 near t = 1.2 s."""
    robot, _ = seed_setup
    tight = pb.JointBounds([-4.2, -7.1], [4.1, 4.2], [-10.2, -4.2], [10.2, 4.93], robot.joint_names)
    q1 = np.array([pb.SeedTrajectory()(t)[0][0] for t in np.arange(0, 3, 1e-3)])
    first = int(np.flatnonzero(q1 <= -4.2)[0]) * 1e-3
    assert 0.5 < first < 2.0
    with pytest.raises(pb.StateOutsideBoundsError, match=rf"t = {first:.4g} s: joint 'joint1' position") as info:
        pb.track(robot, pb.SeedTrajectory(), duration=3.0, bounds=tight)
    assert "lower bound -4.2" in str(info.value)


def test_start_state_outside(seed_setup: tuple) -> None:
    robot, bounds = seed_setup
    with pytest.raises(pb.StateOutsideBoundsError) as info:
        pb.track(robot, pb.SeedTrajectory(), duration=0.1, bounds=bounds, q0=[4.5, 0.0])
    msg = str(info.value)
    for part in ("start state", "'joint1'", "position 4.5", "(-4.4, 4.1)", "upper bound 4.1"):
        assert part in msg, (part, msg)
    with pytest.raises(pb.StateOutsideBoundsError, match=r"'joint2' velocity -5 .*lower bound -4.2"):
        pb.track(robot, pb.SeedTrajectory(), duration=0.1, bounds=bounds, dq0=[0.0, -5.0])


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"q0": [np.nan, 0.0]}, r"q0 is nan at joint 'joint1'"),
        ({"dq0": [0.0, np.inf]}, r"dq0 is inf at joint 'joint2'"),
        ({"theta0": np.r_[np.ones(13), np.nan, np.ones(6)]}, r"theta0 is nan at parameter 13 \(joint2.mc_z\)"),
    ],
)
def test_non_finite_inputs(seed_setup: tuple, kw: dict, match: str) -> None:
    robot, bounds = seed_setup
    with pytest.raises(pb.NonFiniteError, match=match):
        pb.track(robot, pb.SeedTrajectory(), duration=0.1, bounds=bounds, **kw)


def test_non_finite_desired_names_time_and_joint(seed_setup: tuple) -> None:
    robot, bounds = seed_setup

    def desired(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        bad = np.nan if t >= 0.03 else 0.0
        return np.zeros(2), np.zeros(2), np.array([0.0, bad])

    with pytest.raises(pb.NonFiniteError, match=r"desired ddq at t = 0.03 s is nan at joint 'joint2'"):
        pb.track(robot, desired, duration=0.1, bounds=bounds)


def test_desired_raising_is_wrapped(seed_setup: tuple) -> None:
    robot, bounds = seed_setup

    def desired(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if t > 0.02:
            raise ZeroDivisionError("oops")
        return np.zeros(2), np.zeros(2), np.zeros(2)

    with pytest.raises(pb.ConfigError, match=r"desired trajectory raised at t = 0.021 s: ZeroDivisionError"):
        pb.track(robot, desired, duration=0.1, bounds=bounds)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"q0": np.zeros(3)}, r"q0 must have shape \(2,\), got \(3,\)"),
        ({"theta0": np.ones(3)}, r"theta0 must have shape \(20,\), got \(3,\)"),
        ({"gains": {"lam": [1.0, 2.0, 3.0]}}, "lam must be a scalar, a vector of length 2"),
    ],
)
def test_wrong_shapes(seed_setup: tuple, kw: dict, match: str) -> None:
    robot, bounds = seed_setup
    with pytest.raises((pb.ShapeError, pb.ConfigError), match=match):
        pb.track(robot, pb.SeedTrajectory(), duration=0.1, bounds=bounds, **kw)


def test_desired_wrong_shape(seed_setup: tuple) -> None:
    robot, bounds = seed_setup
    with pytest.raises(pb.ShapeError, match=r"desired q at t = 0 s has shape \(3,\), expected \(2,\)"):
        pb.track(robot, lambda t: (np.zeros(3), np.zeros(2), np.zeros(2)), duration=0.1, bounds=bounds)
    with pytest.raises(pb.ShapeError, match="must return a tuple"):
        pb.track(robot, lambda t: np.zeros(2), duration=0.1, bounds=bounds)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"controller": "pid"}, r"unknown controller 'pid'; choose one of \[.*'barrier'.*'paper'.*'slotine_li'"),
        ({"gains": {"kd": -1.0}}, "kd must be finite and > 0"),
        ({"gains": {"gamma": np.nan}}, "gamma must be finite and > 0"),
        ({"gains": {"foo": 1.0}}, "foo"),
        ({"duration": -1.0}, "duration must be finite and > 0"),
        ({"control_period": 0.0}, r"control_period must be in \(0, duration\]"),
        ({"mode": "magic"}, "mode must be 'sampled' or 'continuous'"),
    ],
)
def test_bad_configuration(seed_setup: tuple, kw: dict, match: str) -> None:
    robot, bounds = seed_setup
    args = {"duration": 0.1, **kw}
    with pytest.raises(pb.ConfigError, match=match):
        pb.track(robot, pb.SeedTrajectory(), bounds=bounds, **args)


def test_checks_happen_before_the_run(seed_setup: tuple) -> None:
    """A desired trajectory that leaves the bounds at the very end fails at once, not after the run."""
    robot, bounds = seed_setup
    calls: list[float] = []

    def desired(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        calls.append(t)
        q2 = 4.3 if t >= 0.999 else 0.0
        return np.array([0.0, q2]), np.zeros(2), np.zeros(2)

    ctrl = pb.make_controller("slotine_li", robot, bounds)
    theta = ctrl.theta_hat.copy()
    with pytest.raises(pb.StateOutsideBoundsError, match=r"t = 0\.999 s"):
        pb.track(robot, desired, duration=1.0, controller=ctrl)
    assert len(calls) == 1000  # sampled once over the run, nothing simulated
    np.testing.assert_array_equal(ctrl.theta_hat, theta)


def test_save_is_atomic(tmp_path: Path, two_link: pb.Robot, monkeypatch: pytest.MonkeyPatch) -> None:
    """A save that fails half-way leaves the previous file intact and no temporary behind."""
    result = pb.track(two_link, duration=0.05)
    target = tmp_path / "run.npz"
    result.save(target)
    before = target.read_bytes()

    def exploding_savez(file: object, *args: object, **kwargs: object) -> None:
        Path(str(file)).write_bytes(b"PK\x03\x04 half a zip")
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", exploding_savez)
    with pytest.raises(OSError, match="disk full"):
        result.save(target)
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.npz"]
    monkeypatch.undo()
    pb.TrackingResult.load(target)  # still readable
