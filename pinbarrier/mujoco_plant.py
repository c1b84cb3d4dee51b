r"""An independent plant: the robot simulated by MuJoCo instead of Pinocchio.

The campaign's claim should not rest on the controller's own dynamics library, so
:class:`MujocoPlant` implements the :class:`~pinbarrier.plant.Plant` protocol with MuJoCo's
recursive algorithms and its RK4 integrator. It is the *same rigid-body model*:

* the URDF is loaded by MuJoCo's own URDF parser after ``package://`` paths are rewritten to
  absolute ones and every ``<visual>``/``<collision>`` element is dropped (meshes carry no dynamics);
  joints the :class:`~pinbarrier.robot.Robot` locked are made ``fixed`` (at 0, where Pinocchio locks
  them) and static bodies are fused into their parents;
* each moving body's mass, centre of mass and rotational inertia are then overwritten from the
  Pinocchio robot's inertias (so a true plant with parameter errors and a payload,
  :meth:`Robot.with_parameters` / :meth:`Robot.with_payload`, is reproduced exactly): a body frame
  of MuJoCo's URDF import is the child link frame, which is Pinocchio's joint frame;
* MuJoCo's joint limits, damping, friction loss, contacts and all constraints are disabled; each
  joint's armature is the robot's (``model.armature``, 0 unless set: Pinocchio's mass matrix includes
  it); torques enter as generalised forces (``qfrc_applied``).

Then :math:`M(q)` (``mj_fullM``) and the bias :math:`C(q,\dot q)\dot q + g(q)` (``qfrc_bias``) agree
with Pinocchio's to about 1e-14 relative (``tests/test_mujoco_plant.py`` checks this).
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .errors import ConfigError, URDFError
from .robot import Robot

FloatArray = NDArray[np.float64]


def urdf_for_mujoco(robot: Robot) -> str:
    """The robot's URDF text ready for MuJoCo: meshes dropped, package paths absolute, locked joints fixed."""
    if robot.urdf_path is None:
        raise URDFError(f"{robot.name}: a MuJoCo plant needs the robot's URDF file (urdf_path is None)")
    root = ET.parse(robot.urdf_path).getroot()
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    for joint in root.iter("joint"):
        if joint.get("name") in robot.locked_joints:
            lim = joint.find("limit")
            if lim is not None:
                lo, up = float(lim.get("lower", "0")), float(lim.get("upper", "0"))
                if not lo <= 0.0 <= up:
                    raise ConfigError(
                        f"locked joint {joint.get('name')!r} is locked at a limit ({lo}, {up}) that excludes 0; "
                        "the MuJoCo plant fixes locked joints at 0"
                    )
            joint.set("type", "fixed")
    mj = ET.SubElement(root, "mujoco")
    # balanceinertia only lets MuJoCo's compiler accept a URDF whose principal moments break A + B >= C by rounding
    # (pybullet's xArm6): MujocoPlant then overwrites every body's inertia with the robot's own (Pinocchio's) values
    ET.SubElement(mj, "compiler", {"discardvisual": "true", "fusestatic": "true", "balanceinertia": "true"})
    text = ET.tostring(root, encoding="unicode")
    for d in robot.package_dirs:
        text = re.sub(r"package://", str(Path(d)) + "/", text)
    return text


class MujocoPlant:
    """The :class:`~pinbarrier.plant.Plant` of ``robot`` (its current inertial parameters) in MuJoCo."""

    def __init__(self, robot: Robot) -> None:
        import mujoco

        self._mj = mujoco
        try:
            model = mujoco.MjModel.from_xml_string(urdf_for_mujoco(robot))
        except ValueError as exc:
            raise URDFError(f"MuJoCo could not load {robot.urdf_path}: {exc}") from exc
        self.robot = robot
        self.nv = robot.nv
        self.theta = robot.theta
        self.effort_limit = robot.effort_limit.copy()
        names = [model.joint(i).name for i in range(model.njnt)]
        missing = [n for n in robot.joint_names if n not in names]
        if missing or model.nv != robot.nv:
            raise ConfigError(f"MuJoCo model joints {names} do not match the robot's {list(robot.joint_names)}")
        jid = [names.index(n) for n in robot.joint_names]
        self._qadr = np.array([model.jnt_qposadr[j] for j in jid])
        self._vadr = np.array([model.jnt_dofadr[j] for j in jid])
        # a continuous joint is a hinge without limits in MuJoCo: one angle in qpos, as the robot's q (not cos, sin)
        # the same rigid-body model: no limits, damping, friction loss, contacts or constraints; the robot's own
        # armature (rotor inertia), which Pinocchio's crba, aba and rnea include
        model.jnt_limited[:] = 0
        model.dof_damping[:] = 0.0
        model.dof_armature[:] = 0.0
        model.dof_armature[self._vadr] = np.asarray(robot.model.armature, dtype=float)
        model.dof_frictionloss[:] = 0.0
        model.opt.disableflags |= int(
            mujoco.mjtDisableBit.mjDSBL_CONTACT
            | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
            | mujoco.mjtDisableBit.mjDSBL_LIMIT
            | mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS
            | mujoco.mjtDisableBit.mjDSBL_SPRING
            | mujoco.mjtDisableBit.mjDSBL_DAMPER
        )
        model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
        model.opt.gravity[:] = np.asarray(robot.model.gravity.linear)
        for k, j in enumerate(jid):
            body = int(model.jnt_bodyid[j])
            inertia = robot.model.inertias[k + 1]
            mass = float(inertia.mass)
            com = np.asarray(inertia.lever, dtype=float)
            I_c = np.asarray(inertia.inertia, dtype=float)  # about the centre of mass, joint-frame axes
            vals, vecs = np.linalg.eigh(0.5 * (I_c + I_c.T))
            if np.linalg.det(vecs) < 0:
                vecs[:, 0] = -vecs[:, 0]
            quat = np.zeros(4)
            mujoco.mju_mat2Quat(quat, vecs.flatten())
            model.body_mass[body] = mass
            model.body_ipos[body] = com
            model.body_iquat[body] = quat
            model.body_inertia[body] = np.maximum(vals, 0.0)
        self.model = model
        self.data = mujoco.MjData(model)
        mujoco.mj_setConst(model, self.data)

    @classmethod
    def from_robot(cls, robot: Robot) -> MujocoPlant:
        return cls(robot)

    def _set(self, q: FloatArray, dq: FloatArray) -> None:
        self.data.qpos[self._qadr] = q
        self.data.qvel[self._vadr] = dq

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        """MuJoCo's :math:`M(q)` in the robot's joint order."""
        mj = self._mj
        self._set(np.asarray(q, float), np.zeros(self.nv))
        mj.mj_forward(self.model, self.data)
        M = np.zeros((self.model.nv, self.model.nv))
        mj.mj_fullM(self.model, self.data, M)
        return M[np.ix_(self._vadr, self._vadr)]

    def bias(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        """MuJoCo's :math:`C(q, \\dot q)\\dot q + g(q)` in the robot's joint order."""
        self._set(np.asarray(q, float), np.asarray(dq, float))
        self._mj.mj_forward(self.model, self.data)
        return self.data.qfrc_bias[self._vadr].copy()

    def step(self, q: FloatArray, dq: FloatArray, tau: FloatArray, h: float) -> tuple[FloatArray, FloatArray]:
        """One MuJoCo RK4 step of length ``h`` holding ``tau``."""
        d = self.data
        self.model.opt.timestep = h
        self._set(q, dq)
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[self._vadr] = tau
        d.ctrl[:] = 0.0
        d.time = 0.0
        self._mj.mj_step(self.model, d)
        return d.qpos[self._qadr].copy(), d.qvel[self._vadr].copy()


__all__ = ["MujocoPlant", "urdf_for_mujoco"]
