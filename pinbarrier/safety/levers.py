r"""Lever arms of a chain, over every configuration: the lengths Proposition 6 (holding) and Lemma 8 (drift) use
(``docs/theory.md`` §8.3, §8.6)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

if TYPE_CHECKING:
    from ..robot import Robot
    from .uncertainty import Uncertainty

FloatArray = NDArray[np.float64]


def lever_arms(robot: Robot, uncertainty: Uncertainty) -> tuple[FloatArray, FloatArray]:
    r""":math:`r_{il}` (n × n_b) and :math:`r_{i,pay}` (n): upper bounds of the distance from joint i's axis to body l's
    centre of mass (to the payload) over every configuration; 0 where joint i does not move body l."""
    model = robot.model
    n = robot.nv
    R = np.zeros((n, n))
    R_pay = np.zeros(n)
    offsets = [float(np.linalg.norm(model.jointPlacements[k].translation)) for k in range(model.njoints)]
    # a prismatic joint moves everything after it by up to its travel: part of every distance across it (inf if
    # the joint has no finite range)
    travel = [0.0] + [
        max(abs(float(robot.lower[k - 1])), abs(float(robot.upper[k - 1]))) if joint_kind(model, k) == "P" else 0.0
        for k in range(1, model.njoints)
    ]
    corner = float(np.linalg.norm(uncertainty.com_corners(), axis=1).max())
    for body in range(1, model.njoints):
        dist = 0.0
        chain = []
        for k in moving_joints(model, body):  # from the body up to the root, accumulating the offsets
            chain.append((k, dist))
            dist += offsets[k] + travel[k]
        for i, d in chain:  # i: an ancestor-or-self joint of the body; d: offsets from i (excl.) to the body (incl.)
            prismatic = joint_kind(model, i) == "P"
            R[i - 1, body - 1] = 1.0 if prismatic else d + float(np.linalg.norm(model.inertias[body].lever))
            if body - 1 == uncertainty.payload_body:
                R_pay[i - 1] = 1.0 if prismatic else d + corner
    return R, R_pay


def gravity_factors(robot: Robot) -> FloatArray:
    r""":math:`s_i \ge |\hat g \times z_i(q)|` (revolute joint :math:`i`) or :math:`|\hat g \cdot z_i(q)|` (prismatic)
    over every configuration, :math:`\hat g` the direction of gravity and :math:`z_i` the joint's axis in the world:
    the value at the neutral configuration where that angle cannot change (every revolute joint that moves the axis
    turns about an axis parallel to gravity, which keeps it; e.g. a base's vertical yaw joint, then 0), else 1
    (Proposition 6)."""
    return _axes_to_gravity(robot)[0]


def vertical_joints(robot: Robot) -> set[int]:
    """The revolute joints (Pinocchio indices) whose axis is parallel to gravity at every configuration: those
    that only joints of this set turn (from the base down; e.g. a base's yaw joint). Turning about one of them
    keeps gravity, so no gravity torque depends on its angle."""
    return _axes_to_gravity(robot)[1] - {0}


def _axes_to_gravity(robot: Robot) -> tuple[FloatArray, set[int]]:
    """:func:`gravity_factors` and :func:`vertical_joints` (with the universe, 0), from one pass."""
    model = robot.model
    g = np.asarray(model.gravity.linear, dtype=float)
    vertical = {0}  # joints whose axis is parallel to gravity at every configuration (0: the universe)
    if not np.linalg.norm(g) > 0:
        return np.zeros(robot.nv), vertical
    g_hat = g / np.linalg.norm(g)
    data = model.createData()
    pin.computeJointJacobians(model, data, robot.configuration(robot.neutral()))
    J = np.asarray(data.J, dtype=float).reshape(6, robot.nv)  # world frame: linear rows 0-2, angular 3-5
    s = np.ones(robot.nv)
    for k in range(1, model.njoints):
        v = model.joints[k].idx_v
        kind = joint_kind(model, k)
        revolute = kind == "R"
        turning = [a for a in moving_joints(model, k)[1:] if joint_kind(model, a) != "P"]  # all but translations
        if kind in ("R", "P") and all(a in vertical for a in turning):  # the axis keeps its angle to gravity
            z = J[3:, v] if revolute else J[:3, v]
            s[v] = float(np.linalg.norm(np.cross(g_hat, z))) if revolute else abs(float(g_hat @ z))
            if revolute and s[v] < 1e-12:
                vertical.add(k)
    return s, vertical


def revolute_chain(robot: Robot) -> bool:
    """Whether every joint is revolute (continuous included): where Lemma 8 and Proposition 7 are derived."""
    return all(joint_kind(robot.model, k) == "R" for k in range(1, robot.model.njoints))


def moving_joints(model: Any, body: int) -> list[int]:
    """The joints that move ``body`` (a Pinocchio joint index): its own, then its ancestors up to the root."""
    chain = []
    while body > 0:
        chain.append(body)
        body = model.parents[body]
    return chain


def joint_kind(model: Any, k: int) -> str:
    """``"R"`` (revolute, continuous included), ``"P"`` (prismatic) or another letter, for joint ``k`` of the model."""
    return str(model.joints[k].shortname().replace("JointModel", ""))[:1]
