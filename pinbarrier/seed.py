"""The seed chapter's simulation scenario (Section 5), as data.

The 2-link arm is the bundled ``urdf/two_link.urdf``; the desired trajectory is eq. (48)
(:class:`~pinbarrier.trajectories.SeedTrajectory`), the bounds are eq. (49) and the gains
β = 14, Λ = diag(2.01, 2.01), Γ = diag(30, 30) (printed for a 5-parameter θ; here it is read as
the scalar adaptation gain 30 on every parameter: see ``docs/reproduction.md``).
"""

from __future__ import annotations

from typing import Any

from .assets import bundled_urdf
from .bounds import JointBounds
from .robot import Robot

Q_LOWER = (-4.4, -7.1)
Q_UPPER = (4.1, 4.2)
DQ_LOWER = (-10.2, -4.2)
DQ_UPPER = (4.2, 4.93)
GAINS: dict[str, Any] = {"kd": 14.0, "lam": 2.01, "gamma": 30.0}
"""β, Λ and Γ of Section 5."""


def robot() -> Robot:
    """The bundled 2-link arm."""
    return Robot.from_urdf(bundled_urdf("two_link"))


def bounds(joint_names: tuple[str, ...] = ("joint1", "joint2")) -> JointBounds:
    """Eq. (49)."""
    return JointBounds(Q_LOWER, Q_UPPER, DQ_LOWER, DQ_UPPER, joint_names)
