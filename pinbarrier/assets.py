"""Where the URDFs live: the bundled ones under ``urdf/`` and example-robot-data's.

example-robot-data (6.x, from PyPI) ships its robots under
``site-packages/cmeel.prefix/share/example-robot-data/robots/`` but no Python module; the folder is
found through the distribution's ``package.xml``, and ``package://example-robot-data/...`` resolves
against its parent ``share/`` folder.
"""

from __future__ import annotations

import importlib.metadata
from pathlib import Path
from typing import NamedTuple

from .errors import URDFError

BUNDLED_DIR = Path(__file__).resolve().parent.parent / "urdf"
"""Bundled URDFs (in a source checkout or an editable install)."""


class ExampleArm(NamedTuple):
    """An arm from example-robot-data: URDF path relative to ``robots/`` and joints to lock."""

    relative_path: str
    locked_joints: tuple[str, ...] = ()


EXAMPLE_ARMS: dict[str, ExampleArm] = {
    "panda": ExampleArm("panda_description/urdf/panda.urdf", ("panda_finger_joint1", "panda_finger_joint2")),
    "ur3": ExampleArm("ur_description/urdf/ur3_robot.urdf"),
    "ur5": ExampleArm("ur_description/urdf/ur5_robot.urdf"),
    "ur10": ExampleArm("ur_description/urdf/ur10_robot.urdf"),
    "kinova": ExampleArm("kinova_description/robots/kinova.urdf"),
    "xarm7": ExampleArm("xarm_description/urdf/xarm7.urdf"),
    "z1": ExampleArm("z1_description/urdf/z1.urdf"),
    # the gripper joint carries the jaw: locked, so a payload lands on the wrist, not on the jaw
    "so100": ExampleArm("so_arm_description/urdf/so100.urdf", ("gripper",)),
    "so101": ExampleArm("so_arm_description/urdf/so101.urdf", ("gripper",)),
    "double_pendulum": ExampleArm("double_pendulum_description/urdf/double_pendulum.urdf"),
}
"""Serial arms shipped by example-robot-data that pinbarrier is tested on."""


def example_robot_data_share() -> Path:
    """The ``share/`` folder that ``package://example-robot-data/...`` resolves against."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:
        raise URDFError("example-robot-data is not installed: run `pip install example-robot-data`") from exc
    for f in dist.files or ():
        if str(f).endswith("example-robot-data/package.xml"):
            return Path(str(dist.locate_file(f))).resolve().parent.parent
    raise URDFError("example-robot-data is installed but its package.xml was not found; reinstall it")


def example_robot_data_dir() -> Path:
    """The ``robots/`` folder of example-robot-data."""
    return example_robot_data_share() / "example-robot-data" / "robots"


def example_urdf(name: str) -> Path:
    """Path of the URDF of an example arm (see :data:`EXAMPLE_ARMS`)."""
    if name not in EXAMPLE_ARMS:
        raise URDFError(f"unknown example arm {name!r}; choose one of {sorted(EXAMPLE_ARMS)}")
    return example_robot_data_dir() / EXAMPLE_ARMS[name].relative_path


def bundled_urdf(name: str = "two_link") -> Path:
    """Path of a URDF bundled with pinbarrier (``urdf/<name>.urdf``)."""
    path = BUNDLED_DIR / f"{name}.urdf"
    if not path.is_file():
        available = sorted(p.stem for p in BUNDLED_DIR.glob("*.urdf"))
        raise URDFError(f"no bundled URDF {name!r} in {BUNDLED_DIR}; available: {available}")
    return path
