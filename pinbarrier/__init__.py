"""pinbarrier: safe adaptive trajectory tracking for any URDF arm, through barrier transforms.

Quick start::

    import pinbarrier as pb
    robot = pb.Robot.load("panda")
    result = pb.track(robot, duration=5.0)          # recommended "barrier" law, 1 kHz loop
    print(result.format_summary())
"""

from __future__ import annotations

from .assets import bundled_urdf, example_robot_data_dir, example_urdf
from .bounds import JointBounds
from .controllers import (
    CONTROLLERS,
    BarrierLaw,
    Controller,
    LawTerms,
    PaperLaw,
    ParameterBox,
    SlotineLi,
    make_controller,
)
from .errors import (
    BoundsError,
    ConfigError,
    InertiaError,
    IsolationError,
    JointError,
    NonFiniteError,
    NotCertifiedError,
    OutputPathError,
    PinbarrierError,
    PinbarrierWarning,
    ResultFileError,
    ShapeError,
    StateOutsideBoundsError,
    URDFError,
)
from .plant import Plant, RigidBodyPlant
from .results import RunStatus, TrackingResult
from .robot import Robot
from .safety import Certificate, SafetyFilter, Uncertainty, certify
from .simulation import RunConfig, simulate, track
from .trajectories import Desired, SeedTrajectory, SumOfSines
from .transform import BarrierTransform
from .waypoints import WaypointTrajectory

__version__ = "0.1.0"

__all__ = [
    "CONTROLLERS",
    "BarrierLaw",
    "BarrierTransform",
    "BoundsError",
    "Certificate",
    "ConfigError",
    "Controller",
    "Desired",
    "InertiaError",
    "IsolationError",
    "JointBounds",
    "JointError",
    "LawTerms",
    "NonFiniteError",
    "NotCertifiedError",
    "OutputPathError",
    "PaperLaw",
    "ParameterBox",
    "PinbarrierError",
    "PinbarrierWarning",
    "Plant",
    "ResultFileError",
    "RigidBodyPlant",
    "Robot",
    "RunConfig",
    "RunStatus",
    "SafetyFilter",
    "SeedTrajectory",
    "ShapeError",
    "SlotineLi",
    "StateOutsideBoundsError",
    "SumOfSines",
    "TrackingResult",
    "URDFError",
    "Uncertainty",
    "WaypointTrajectory",
    "bundled_urdf",
    "certify",
    "example_robot_data_dir",
    "example_urdf",
    "make_controller",
    "simulate",
    "track",
]
