"""Where URDFs live (pinbarrier/assets.py)."""

from __future__ import annotations

import pytest

import pinbarrier as pb
from pinbarrier.assets import EXAMPLE_ARMS


@pytest.mark.parametrize("name", sorted(EXAMPLE_ARMS))
def test_every_example_arm_urdf_exists_and_loads(name: str) -> None:
    path = pb.example_urdf(name)
    assert path.is_file() and path.suffix == ".urdf"
    robot = pb.Robot.from_example(name)
    assert robot.name == name and robot.nv >= 2
    assert robot.locked_joints == EXAMPLE_ARMS[name].locked_joints
    assert not set(robot.locked_joints) & set(robot.joint_names)


def test_example_robot_data_dirs() -> None:
    robots = pb.example_robot_data_dir()
    assert robots.name == "robots" and (robots / "panda_description").is_dir()
    assert (pb.assets.example_robot_data_share() / "example-robot-data" / "package.xml").is_file()


def test_bundled_two_link() -> None:
    p = pb.bundled_urdf()
    assert p.name == "two_link.urdf" and p.is_file()
    assert pb.Robot.from_example("two_link").nv == 2  # from_example falls back to the bundled URDFs


def test_unknown_names_list_the_choices() -> None:
    with pytest.raises(pb.URDFError, match=r"unknown example arm 'puma'; choose one of \[.*'panda'"):
        pb.example_urdf("puma")
    with pytest.raises(pb.URDFError, match=r"no bundled URDF 'puma' .* available: \[.*'two_link'"):
        pb.bundled_urdf("puma")


def test_package_dirs_resolve_meshes() -> None:
    robot = pb.Robot.from_example("panda")
    share = pb.assets.example_robot_data_share()
    assert str(share) in robot.package_dirs
