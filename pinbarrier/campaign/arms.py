"""Arms the code generates: random serial chains written as URDF text (tests and campaigns)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def random_arm_urdf(
    rng: np.random.Generator, dof: int, kinds: Sequence[str] = ("revolute", "revolute", "prismatic", "continuous")
) -> str:
    """A serial chain of ``dof`` joints (drawn from ``kinds``: revolute, prismatic or continuous; random axes,
    offsets, limits) whose links are random solid boxes (so every inertia is a physical one)."""
    links = ['<link name="base"/>']
    joints = []
    for i in range(dof):
        size = rng.uniform(0.03, 0.4, 3)
        mass = rng.uniform(0.2, 5.0)
        ixx, iyy, izz = (mass / 12.0 * (size[[1, 0, 0]] ** 2 + size[[2, 2, 1]] ** 2)).tolist()
        com = rng.uniform(-0.1, 0.1, 3)
        links.append(
            f'<link name="link{i}"><inertial><origin xyz="{com[0]} {com[1]} {com[2]}" rpy="0 0 0"/>'
            f'<mass value="{mass}"/><inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/>'
            "</inertial></link>"
        )
        kind = rng.choice(list(kinds))
        axis = rng.standard_normal(3)
        axis /= np.linalg.norm(axis)
        xyz = rng.uniform(-0.3, 0.3, 3)
        rpy = rng.uniform(-np.pi, np.pi, 3)
        if kind == "prismatic":
            lo, up = -rng.uniform(0.05, 0.5), rng.uniform(0.05, 0.5)
        else:
            lo, up = -rng.uniform(0.5, 3.0), rng.uniform(0.5, 3.0)
        effort, velocity = rng.uniform(50.0, 300.0), rng.uniform(1.0, 4.0)
        limit = (
            f'<limit effort="{effort}" velocity="{velocity}"/>'
            if kind == "continuous"
            else f'<limit lower="{lo}" upper="{up}" effort="{effort}" velocity="{velocity}"/>'
        )
        parent = "base" if i == 0 else f"link{i - 1}"
        joints.append(
            f'<joint name="j{i}" type="{kind}"><parent link="{parent}"/><child link="link{i}"/>'
            f'<origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/>'
            f'<axis xyz="{axis[0]} {axis[1]} {axis[2]}"/>{limit}</joint>'
        )
    return f'<?xml version="1.0"?><robot name="random{dof}">{"".join(links)}{"".join(joints)}</robot>'
