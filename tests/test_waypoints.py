"""pb.WaypointTrajectory: timed (Hermite / spline) and untimed (ruckig) waypoints, checked against the bounds."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import pinbarrier as pb
from pinbarrier.errors import ConfigError, NonFiniteError, StateOutsideBoundsError
from pinbarrier.waypoints import WaypointTrajectory


@pytest.fixture(scope="module")
def panda() -> tuple[pb.Robot, pb.JointBounds]:
    robot = pb.Robot.from_example("panda")
    return robot, pb.JointBounds.from_robot(robot)


def _mid_half(b: pb.JointBounds) -> tuple[np.ndarray, np.ndarray]:
    return 0.5 * (b.q_lower + b.q_upper), 0.5 * (b.q_upper - b.q_lower)


@settings(max_examples=15, deadline=None)
@given(st.lists(st.lists(st.floats(-0.9, 0.9), min_size=7, max_size=7), min_size=1, max_size=3), st.floats(0.2, 0.95))
def test_ruckig_passes_through_every_point_at_rest_within_limits(points: list, vf: float) -> None:
    robot = pb.Robot.from_example("panda")
    b = pb.JointBounds.from_robot(robot)
    mid, half = _mid_half(b)
    wp = np.vstack([mid, mid + np.array(points) * half])
    traj = WaypointTrajectory.through(wp, b, velocity_fraction=vf)
    t = np.linspace(0.0, traj.duration, 400)
    q, dq, ddq = traj.sample(t)
    vmax = vf * b.dq_upper
    assert (np.abs(dq) <= vmax * (1 + 1e-9) + 1e-12).all()
    assert (np.abs(ddq) <= 2 * vmax * (1 + 1e-9) + 1e-9).all()
    starts = np.append(np.array([s for s, _ in traj._pieces.segments]), traj.duration)
    qs, dqs, _ = traj.sample(starts)
    np.testing.assert_allclose(qs, wp, atol=1e-9)
    np.testing.assert_allclose(dqs, 0.0, atol=1e-9)
    # holds at rest outside [0, duration]; callable agrees with sample
    q_out, dq_out, _ = traj.sample(np.array([-1.0, traj.duration + 1.0]))
    np.testing.assert_allclose(q_out, wp[[0, -1]], atol=1e-9)
    assert (dq_out == 0).all()
    np.testing.assert_allclose(traj(t[17])[0], q[17])


def test_timed_interpolation_matches_the_given_data(panda: tuple) -> None:
    _, b = panda
    mid, half = _mid_half(b)
    times = np.array([0.0, 1.0, 2.5])
    p = np.array([mid, mid + 0.3 * half, mid - 0.2 * half])
    v = np.array([np.zeros(7), 0.1 * np.ones(7), np.zeros(7)])
    a = np.array([np.zeros(7), -0.2 * np.ones(7), np.zeros(7)])
    for vel, acc in ((None, None), (v, None), (v, a)):
        traj = WaypointTrajectory.timed(times, p, vel, acc, bounds=b)
        q, dq, ddq = traj.sample(times)
        np.testing.assert_allclose(q, p, atol=1e-12)
        if vel is not None:
            np.testing.assert_allclose(dq, vel, atol=1e-12)
        if acc is not None:
            np.testing.assert_allclose(ddq, acc, atol=1e-9)
        # derivatives are consistent (central differences)
        t, h = np.array([0.7]), 1e-5
        np.testing.assert_allclose(
            traj.sample(t)[1], (traj.sample(t + h)[0] - traj.sample(t - h)[0]) / (2 * h), rtol=1e-5, atol=1e-7
        )
    np.testing.assert_allclose(WaypointTrajectory.timed(times, p).sample(np.array([0.0, 2.5]))[1], 0.0, atol=1e-12)


def test_outside_the_bounds_is_refused_before_anything_runs(panda: tuple) -> None:
    _, b = panda
    mid, half = _mid_half(b)
    with pytest.raises(StateOutsideBoundsError, match=r"panda_joint1.*position.*upper bound 2\.8973"):
        WaypointTrajectory.through([mid, mid + 1.01 * half], b)
    with pytest.raises(StateOutsideBoundsError, match=r"velocity .* crosses the upper bound 2\.175"):
        WaypointTrajectory.timed([0.0, 0.2], [mid, mid + 0.5 * half], bounds=b)
    with pytest.raises(NonFiniteError, match="panda_joint3"):
        WaypointTrajectory.timed([0.0, 1.0], [mid, np.where(np.arange(7) == 2, np.nan, mid)], bounds=b)
    with pytest.raises(ConfigError, match="increase strictly"):
        WaypointTrajectory.timed([0.0, 1.0, 1.0], [mid, mid, mid])
    with pytest.raises(ConfigError, match="at rest"):
        WaypointTrajectory.timed([0.0, 1.0], [mid, mid], [np.zeros(7), np.ones(7)])


def test_from_csv_and_track(tmp_path, panda: tuple) -> None:
    robot, b = panda
    mid, half = _mid_half(b)
    names = list(reversed(robot.joint_names))  # columns in any order
    path = tmp_path / "wp.csv"
    rows = [mid, mid + 0.5 * half, mid]
    path.write_text(
        ",".join(names) + "\n" + "\n".join(",".join(f"{r[robot.joint_names.index(n)]}" for n in names) for r in rows)
    )
    traj = WaypointTrajectory.from_csv(path, b)
    assert traj.kind == "ruckig"
    np.testing.assert_allclose(traj.sample(np.array([traj.duration]))[0][0], mid, atol=1e-9)
    timed = tmp_path / "timed.csv"
    timed.write_text(
        "time,"
        + ",".join(names)
        + "\n"
        + "\n".join(
            f"{t}," + ",".join(str(r[robot.joint_names.index(n)]) for n in names) for t, r in zip((0, 1.5, 3), rows)
        )
    )
    assert WaypointTrajectory.from_csv(timed, b).duration == 3.0
    bad = tmp_path / "bad.csv"
    bad.write_text("panda_joint1\n0.0\n")
    with pytest.raises(ConfigError, match="no column for joint"):
        WaypointTrajectory.from_csv(bad, b)
    res = pb.track(robot, traj, duration=np.ceil(traj.duration / 2e-3) * 2e-3, control_period=2e-3)
    assert res.completed and res.fine_margins.min() > 0


def test_cli_track_with_a_waypoint_file(tmp_path, capsys) -> None:
    from pinbarrier.cli import main

    path = tmp_path / "wp.csv"
    path.write_text("time,joint1,joint2\n0,-0.15,-1.45\n1.5,1.0,-0.5\n3,-0.15,-1.45\n")
    assert main(["track", "two_link", "--trajectory", str(path), "--duration", "3", "--quiet"]) == 0
    path.write_text("time,joint1,joint2\n0,-0.15,-1.45\n1.5,4.5,-0.5\n3,-0.15,-1.45\n")
    assert main(["track", "two_link", "--trajectory", str(path), "--duration", "3", "--quiet"]) == 2
    assert "joint 'joint1' position" in capsys.readouterr().err
