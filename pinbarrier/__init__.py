"""pinbarrier: safe adaptive trajectory tracking for any URDF arm, through barrier transforms.

Quick start::

    import pinbarrier as pb
    robot = pb.Robot.from_example("panda")
    result = pb.track(robot, duration=5.0)          # recommended "barrier" law, 1 kHz loop
    print(result.format_summary())
"""

from __future__ import annotations

from .assets import bundled_urdf, example_robot_data_dir, example_urdf
from .barrier import BarrierTransform
from .bounds import JointBounds
from .controllers import CONTROLLERS, BarrierLaw, Controller, PaperLaw, ParameterBox, SlotineLi, make_controller
from .errors import (
    BoundsError,
    ConfigError,
    IsolationError,
    JointError,
    NonFiniteError,
    PinbarrierError,
    ShapeError,
    StateOutsideBoundsError,
    URDFError,
)
from .results import TrackingResult
from .robot import Robot
from .simulation import simulate, track
from .trajectories import Desired, SeedTrajectory, SumOfSines
from .waypoints import WaypointTrajectory

__version__ = "0.1.0"

__all__ = [
    "CONTROLLERS",
    "BarrierLaw",
    "BarrierTransform",
    "BoundsError",
    "ConfigError",
    "Controller",
    "Desired",
    "IsolationError",
    "JointBounds",
    "JointError",
    "NonFiniteError",
    "PaperLaw",
    "ParameterBox",
    "PinbarrierError",
    "Robot",
    "SeedTrajectory",
    "ShapeError",
    "SlotineLi",
    "StateOutsideBoundsError",
    "SumOfSines",
    "TrackingResult",
    "URDFError",
    "WaypointTrajectory",
    "bundled_urdf",
    "example_robot_data_dir",
    "example_urdf",
    "make_controller",
    "simulate",
    "track",
]
