"""Find the robot a saved result was run on (the one place the viewer loads a robot by itself)."""

from __future__ import annotations

from pathlib import Path

import pinocchio as pin

from ..errors import URDFError
from ..results import TrackingResult
from ..robot import Robot


def robot_for_result(result: TrackingResult) -> Robot:
    """The robot a saved result was run on: its example arm, or its URDF with the other joints locked."""
    from ..assets import EXAMPLE_ARMS

    if result.robot_name in EXAMPLE_ARMS:
        robot = Robot.load(result.robot_name)
        if robot.joint_names == tuple(result.joint_names):
            return robot
    if not result.urdf_path:
        raise URDFError(f"result of {result.robot_name!r} records no URDF path; pass the robot explicitly")
    full = pin.buildModelFromUrdf(result.urdf_path) if Path(result.urdf_path).is_file() else None
    if full is None:
        raise URDFError(f"URDF of the run not found: {result.urdf_path}; pass the robot explicitly")
    locked = [n for n in list(full.names)[1:] if n not in result.joint_names]
    robot = Robot.load(result.urdf_path, locked)
    robot.name = result.robot_name
    return robot
