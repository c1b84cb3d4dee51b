r"""The robot model: URDF → Pinocchio, joint limits, dynamics and the Slotine–Li regressor.

Joint coordinates. Every public function takes joint coordinates :math:`q \in \mathbb{R}^{n_v}`: one
number per actuated joint (an angle for revolute and continuous joints, a length for prismatic ones).
Pinocchio stores a continuous joint as :math:`(\cos q, \sin q)`, so its configuration has
:math:`n_q \ne n_v`; :meth:`Robot.configuration` converts.

Dynamics. :math:`M(q)\ddot q + C(q, \dot q)\dot q + g(q) = \tau` with Pinocchio's Christoffel
:math:`C`, for which :math:`\dot M - 2C` is skew and :math:`C(q, v)w` is symmetric bilinear in
:math:`(v, w)`. The inertial parameters :math:`\theta` are 10 per body in Pinocchio's order
:math:`(m, mc_x, mc_y, mc_z, I_{xx}, I_{xy}, I_{yy}, I_{xz}, I_{yz}, I_{zz})` (inertia about the
joint frame's origin).

Slotine–Li regressor. Adaptive laws need :math:`Y` with

.. math::  Y(q, \dot q, \dot q_r, \ddot q_r)\,\theta = M(q)\ddot q_r + C(q, \dot q)\dot q_r + g(q).

Pinocchio's ``computeJointTorqueRegressor(q, v, a)`` gives :math:`R(v, a)` with
:math:`R(v, a)\theta = M a + C(q, v)v + g`; calling it with :math:`v = \dot q_r` puts :math:`\dot q_r`
in both Coriolis slots, which is wrong. With :math:`Q(u) = C(q, u)u` quadratic and
:math:`C(q,v)w` symmetric bilinear, polarisation gives
:math:`C(q, \dot q)\dot q_r = \tfrac14[Q(\dot q + \dot q_r) - Q(\dot q - \dot q_r)]`, hence two calls,
the second on a copy of the model without gravity (:math:`R_0`):

.. math::  Y = R\big(\tfrac12(\dot q + \dot q_r),\ \ddot q_r\big) - R_0\big(\tfrac12(\dot q - \dot q_r),\ 0\big).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from .chain import Chain, chain_of, to_configuration
from .errors import ConfigError, JointError, NonFiniteError, PinbarrierWarning, ShapeError, URDFError
from .validation import (
    check_joint_names,
    check_moves_mass,
    check_number,
    check_path_argument,
    check_urdf_xml,
    check_vector,
)

FloatArray = NDArray[np.float64]

_HUGE = 1e10  # Pinocchio stores "no limit" as ±max float; anything beyond this is unbounded.
PARAMETER_NAMES = ("m", "mc_x", "mc_y", "mc_z", "I_xx", "I_xy", "I_yy", "I_xz", "I_yz", "I_zz")


def _as_vector(x: ArrayLike, n: int, what: str) -> FloatArray:
    """A float vector of length ``n``, or a ShapeError naming ``what``."""
    v = np.asarray(x, dtype=float)
    if v.shape != (n,):
        raise ShapeError(f"{what} must have shape ({n},), got {v.shape}")
    return v


def _validate_urdf(path: Path, locked: Sequence[str] = ()) -> list[str]:
    """Readable errors for a missing or malformed file before Pinocchio sees it; returns the notes
    of :func:`~pinbarrier.validation.check_urdf_xml` (limits read as "none")."""
    if not path.exists():
        raise URDFError(f"URDF file not found: {path}")
    if not path.is_file():
        raise URDFError(f"URDF path is not a file: {path}")
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise URDFError(f"{path} is not well-formed XML: {exc}; fix the file or export it again") from exc
    if root.tag != "robot":
        raise URDFError(f"{path}: root element is <{root.tag}>, a URDF needs <robot>")
    # The mistakes yourdfpy (without a scene graph) and Pinocchio report least readably.
    if root.get("name") is None:
        raise URDFError(f"{path}: <robot> has no name attribute")
    notes = check_urdf_xml(path, root, locked)
    try:
        import yourdfpy

        yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False, build_collision_scene_graph=False)
    except Exception as exc:  # yourdfpy raises many types; all mean "not a valid URDF"
        raise URDFError(f"{path} is not a valid URDF: {exc}") from exc
    return notes


def _reduce(model: pin.Model, locked: Sequence[str]) -> pin.Model:
    """``model`` without the joints ``locked``, fixed at 0 (or the nearest limit).

    Pinocchio finds a locked joint's frame by name, which fails when a link has the joint's name
    (so100's ``gripper``): the joint and its frame are renamed for the call, then named back.
    """
    ids = [model.getJointId(n) for n in locked]
    q_ref = np.clip(pin.neutral(model), model.lowerPositionLimit, model.upperPositionLimit)
    tmp = model.copy()
    renamed: dict[str, str] = {}
    for jid in ids:
        name = tmp.names[jid]
        alias = f"{name}__pinbarrier_locked"
        renamed[alias] = name
        tmp.names[jid] = alias
        for i, frame in enumerate(tmp.frames):
            if frame.type == pin.FrameType.JOINT and frame.parentJoint == jid:
                frame.name = alias
                tmp.frames[i] = frame
    reduced = pin.buildReducedModel(tmp, ids, q_ref)
    for i, frame in enumerate(reduced.frames):
        if frame.name in renamed:
            frame.name = renamed[frame.name]
            reduced.frames[i] = frame
    return reduced


class Robot:
    """A serial arm loaded through Pinocchio, with its limits and dynamics in joint coordinates.

    Use :meth:`from_urdf` or :meth:`from_example`; the constructor takes a ready Pinocchio model.
    """

    def __init__(
        self,
        model: pin.Model,
        *,
        name: str = "robot",
        urdf_path: Path | None = None,
        package_dirs: Sequence[str | Path] = (),
        locked_joints: Sequence[str] = (),
    ) -> None:
        self.model = model
        self.name = name
        self.urdf_path = urdf_path
        self.package_dirs = tuple(str(p) for p in package_dirs)
        self.locked_joints = tuple(locked_joints)
        self.notes: tuple[str, ...] = ()  # limits of the URDF read as "none" (see from_urdf)
        self.joint_names: tuple[str, ...] = tuple(model.names[1:])
        self.nq: int = int(model.nq)
        self.nv: int = int(model.nv)
        idx_q, continuous = [], []
        for j, joint in enumerate(model.joints[1:], start=1):
            if joint.nv != 1:
                raise JointError(
                    f"joint {model.names[j]!r} has {joint.nv} degrees of freedom ({joint.shortname()}); "
                    "pinbarrier controls serial arms of 1-DoF joints: lock it or fix it in the URDF"
                )
            idx_q.append(joint.idx_q)
            continuous.append(joint.nq == 2)
        self._idx_q = np.array(idx_q, dtype=int)
        self.continuous = np.array(continuous, dtype=bool)
        lower = np.array(model.lowerPositionLimit, dtype=float)[self._idx_q]
        upper = np.array(model.upperPositionLimit, dtype=float)[self._idx_q]
        unlimited = self.continuous | (np.abs(lower) > _HUGE) | (np.abs(upper) > _HUGE) | (lower >= upper)
        self.lower: FloatArray = np.where(unlimited, -np.inf, lower)
        self.upper: FloatArray = np.where(unlimited, np.inf, upper)
        vel = np.array(model.velocityLimit, dtype=float)
        eff = np.array(model.effortLimit, dtype=float)
        # URDF omits or zeroes a limit it does not specify: treat as unlimited.
        self.velocity_limit: FloatArray = np.where((vel > 0) & (vel < _HUGE), vel, np.inf)
        self.effort_limit: FloatArray = np.where((eff > 0) & (eff < _HUGE), eff, np.inf)
        self.data = model.createData()
        self._model_nog = model.copy()
        self._model_nog.gravity.linear[:] = 0.0
        self._data_nog = self._model_nog.createData()
        self._zero = np.zeros(self.nv)
        self._chain: Chain | bool | None = False  # not built yet (see chain)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        locked_joints: Sequence[str] = (),
        package_dirs: Sequence[str | Path] | None = None,
    ) -> Robot:
        """Load a URDF; ``locked_joints`` are fixed at 0 (or the nearest limit) and removed.

        ``package_dirs`` resolve ``package://`` mesh paths for visualisation; by default the
        URDF's folder's ancestors and example-robot-data's ``share/`` are searched.
        """
        path = check_path_argument(path, "Robot.from_urdf").expanduser().resolve()
        locked = check_joint_names(locked_joints)
        notes = _validate_urdf(path, locked)
        try:
            model = pin.buildModelFromUrdf(str(path))
        except Exception as exc:
            raise URDFError(f"Pinocchio could not build a model from {path}: {exc}") from exc
        if locked:
            names = list(model.names)
            unknown = [n for n in locked if n not in names]
            if unknown:
                raise JointError(f"cannot lock unknown joint(s) {unknown} in {path.name}; joints are {names[1:]}")
            model = _reduce(model, locked)
        if model.nv == 0:
            raise URDFError(f"{path.name} has no movable joint left to control")
        dirs: list[str | Path] = list(package_dirs) if package_dirs is not None else _default_package_dirs(path)
        robot = cls(model, name=path.stem, urdf_path=path, package_dirs=dirs, locked_joints=locked)
        check_moves_mass(robot)
        robot.notes = tuple(notes)
        for note in notes:  # accepted, but said out loud: the limit is not what a reader may assume
            warnings.warn(note, PinbarrierWarning, stacklevel=2)
        return robot

    @classmethod
    def load(cls, spec: str | Path, locked_joints: Sequence[str] = ()) -> Robot:
        """The one loader: a bundled name (``"two_link"``), an example-robot-data arm (``"panda"``,
        ``"so100"``, ...: see :data:`pinbarrier.assets.EXAMPLE_ARMS`, its default locks applied) or a
        URDF path. ``locked_joints`` are locked in addition."""
        from .assets import BUNDLED_DIR, EXAMPLE_ARMS

        if isinstance(spec, Robot):
            raise URDFError("Robot.load takes a name or a URDF path; you already have a Robot")
        path = check_path_argument(spec, "Robot.load").expanduser()
        locked = check_joint_names(locked_joints)
        text = str(spec)
        name = text.replace("-", "_")
        if isinstance(spec, os.PathLike) or path.suffix.lower() in (".urdf", ".xml") or path.exists() or os.sep in text:
            return cls.from_urdf(path, locked)
        if name in EXAMPLE_ARMS:
            return cls.from_example(name, locked)
        if (BUNDLED_DIR / f"{name}.urdf").is_file():
            robot = cls.from_urdf(BUNDLED_DIR / f"{name}.urdf", locked)
            robot.name = name
            return robot
        raise URDFError(f"{spec!r} is neither a URDF file nor a known arm; known arms: {_known_arms()}")

    @classmethod
    def from_example(cls, name: str, locked_joints: Sequence[str] = ()) -> Robot:
        """An arm from example-robot-data by short name (``"panda"``, ``"ur5"``, ...), fingers and
        grippers locked, or a bundled URDF (``"two_link"``); ``locked_joints`` are locked in addition."""
        from .assets import BUNDLED_DIR, EXAMPLE_ARMS, example_robot_data_share, example_urdf

        extra = check_joint_names(locked_joints)
        arm = EXAMPLE_ARMS.get(name) if isinstance(name, str) else None
        if arm is None:
            if not isinstance(name, str) or not (BUNDLED_DIR / f"{name}.urdf").is_file():
                raise URDFError(f"unknown arm {name!r}; known arms: {_known_arms()}")
            return cls.from_urdf(BUNDLED_DIR / f"{name}.urdf", extra)
        locked = arm.locked_joints + tuple(j for j in extra if j not in arm.locked_joints)
        robot = cls.from_urdf(example_urdf(name), locked, [example_robot_data_share()])
        robot.name = name
        return robot

    def copy(self) -> Robot:
        """An independent copy (own Pinocchio model and data)."""
        out = Robot(
            self.model.copy(),
            name=self.name,
            urdf_path=self.urdf_path,
            package_dirs=self.package_dirs,
            locked_joints=self.locked_joints,
        )
        out.notes = self.notes
        return out

    def with_parameters(self, theta: ArrayLike) -> Robot:
        """A copy whose inertial parameters are ``theta`` (10 per body, Pinocchio order)."""
        theta = _as_vector(theta, self.n_parameters, "theta")
        if not np.isfinite(theta).all():
            raise NonFiniteError("theta contains NaN or inf")
        out = self.copy()
        for i in range(1, out.model.njoints):
            out.model.inertias[i] = pin.Inertia.FromDynamicParameters(theta[10 * (i - 1) : 10 * i])
        out._model_nog = out.model.copy()
        out._model_nog.gravity.linear[:] = 0.0
        out.data, out._data_nog = out.model.createData(), out._model_nog.createData()
        return out

    def with_payload(self, mass: float, com: ArrayLike = (0.0, 0.0, 0.0), joint: str | None = None) -> Robot:
        """A copy carrying a point mass ``mass`` at ``com`` in the frame of ``joint`` (default: last)."""
        m = check_number(mass, "payload mass")
        if not (np.isfinite(m) and m >= 0):
            raise ConfigError(f"payload mass must be finite and >= 0 kg, got {mass}")
        c = check_vector(com, 3, "payload com (x, y, z in the joint's frame, m)")
        j = self.model.njoints - 1 if joint is None else self._joint_id(joint)
        theta = self.theta.copy()
        extra = pin.Inertia(m, c, np.zeros((3, 3)))
        theta[10 * (j - 1) : 10 * j] += extra.toDynamicParameters()
        return self.with_parameters(theta)

    def with_armature(self, armature: ArrayLike) -> Robot:
        """A copy whose joints have the rotor inertia ``armature`` (kg m², or kg for a prismatic joint; one number
        for every joint, or one per joint). URDF has no field for it; Pinocchio's mass matrix, forward and inverse
        dynamics, the simulated plants and the safety layer include it (the regressor, and so the nominal laws'
        parameter model, do not). A larger reflected inertia makes a payload's share of a light wrist smaller,
        which is what limits the certified payload (docs/theory.md §8.7)."""
        scalar = np.ndim(armature) == 0
        values = check_vector(
            np.full(self.nv, check_number(armature, "armature")) if scalar else armature, self.nv, "armature",
            self.joint_names,
        )  # fmt: skip
        bad = np.flatnonzero(values < 0)
        if bad.size:
            j = int(bad[0])
            raise ConfigError(
                f"armature of joint {self.joint_names[j]!r} is {values[j]} (rotor inertia); it must be >= 0 (kg m^2)"
            )
        out = self.copy()
        out.model.armature[:] = values
        out._model_nog.armature[:] = values
        return out

    def _joint_id(self, name: str) -> int:
        if name not in self.joint_names:
            raise JointError(f"unknown joint {name!r}; joints are {list(self.joint_names)}")
        return self.joint_names.index(name) + 1

    @property
    def chain(self) -> Chain | None:
        """This model's compiled kinematic chain (:mod:`pinbarrier.chain`: the per-sample regressors and Jacobians in
        one compiled pass), built and checked against Pinocchio on first use; None where they do not agree, and the
        callers keep Pinocchio's calls. It holds the model's joint placements and gravity as they were then."""
        if self._chain is False:
            self._chain = chain_of(self.model)
        return self._chain  # type: ignore[return-value]

    # ------------------------------------------------------------------ parameters
    @property
    def n_parameters(self) -> int:
        """Length of :attr:`theta`: 10 per body."""
        return 10 * (self.model.njoints - 1)

    @property
    def theta(self) -> FloatArray:
        """Nominal inertial parameters, 10 per body, Pinocchio order (see :data:`PARAMETER_NAMES`)."""
        return np.concatenate([self.model.inertias[i].toDynamicParameters() for i in range(1, self.model.njoints)])

    @property
    def parameter_names(self) -> list[str]:
        return [f"{joint}.{p}" for joint in self.joint_names for p in PARAMETER_NAMES]

    # ------------------------------------------------------------------ coordinates
    def configuration(self, q: ArrayLike) -> FloatArray:
        """Pinocchio configuration (nq,) of joint coordinates ``q`` (nv,)."""
        q = np.asarray(q, dtype=float)
        if self.nq == self.nv:
            return q
        return to_configuration(q, self._idx_q, self.continuous, self.nq)

    def joint_coordinates(self, qc: ArrayLike) -> FloatArray:
        """Joint coordinates (nv,) of a Pinocchio configuration (nq,)."""
        qc = np.asarray(qc, dtype=float)
        if self.nq == self.nv:
            return qc.copy()
        q = qc[self._idx_q].copy()
        cont = self._idx_q[self.continuous]
        q[self.continuous] = np.arctan2(qc[cont + 1], qc[cont])
        return q

    def neutral(self) -> FloatArray:
        """Zero joint coordinates moved inside the position range where 0 is outside it."""
        lo = np.where(np.isfinite(self.lower), self.lower, -1.0)
        up = np.where(np.isfinite(self.upper), self.upper, 1.0)
        return np.where((self.lower < 0) & (self.upper > 0), 0.0, 0.5 * (lo + up))

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: ArrayLike) -> FloatArray:
        """:math:`M(q)`, symmetric (nv, nv)."""
        M = pin.crba(self.model, self.data, self.configuration(_as_vector(q, self.nv, "q")))
        return np.triu(M) + np.triu(M, 1).T

    def inverse_mass_matrix(self, q: ArrayLike) -> FloatArray:
        """:math:`M(q)^{-1}`, symmetric (nv, nv)."""
        Mi = pin.computeMinverse(self.model, self.data, self.configuration(_as_vector(q, self.nv, "q")))
        return np.triu(Mi) + np.triu(Mi, 1).T

    def coriolis_matrix(self, q: ArrayLike, dq: ArrayLike) -> FloatArray:
        """Christoffel :math:`C(q, \\dot q)` (nv, nv)."""
        qc = self.configuration(_as_vector(q, self.nv, "q"))
        return pin.computeCoriolisMatrix(self.model, self.data, qc, _as_vector(dq, self.nv, "dq")).copy()

    def gravity(self, q: ArrayLike) -> FloatArray:
        """:math:`g(q)` (nv,)."""
        qc = self.configuration(_as_vector(q, self.nv, "q"))
        return pin.computeGeneralizedGravity(self.model, self.data, qc).copy()

    def inverse_dynamics(self, q: ArrayLike, dq: ArrayLike, ddq: ArrayLike) -> FloatArray:
        """:math:`M\\ddot q + C\\dot q + g` by RNEA."""
        qc = self.configuration(_as_vector(q, self.nv, "q"))
        return pin.rnea(
            self.model, self.data, qc, _as_vector(dq, self.nv, "dq"), _as_vector(ddq, self.nv, "ddq")
        ).copy()

    def forward_dynamics(self, q: ArrayLike, dq: ArrayLike, tau: ArrayLike) -> FloatArray:
        """:math:`\\ddot q = M^{-1}(\\tau - C\\dot q - g)` by ABA."""
        return pin.aba(self.model, self.data, self.configuration(q), np.asarray(dq, float), np.asarray(tau, float))

    def regressor(self, q: ArrayLike, dq: ArrayLike, dq_r: ArrayLike, ddq_r: ArrayLike) -> FloatArray:
        """Slotine–Li regressor: ``Y @ theta + armature * ddq_r == M(q) ddq_r + C(q, dq) dq_r + g(q)`` (exact;
        the armature, rotor inertia, is known and has no parameter column)."""
        n = self.nv
        qc = self.configuration(_as_vector(q, n, "q"))
        dq, dq_r, ddq_r = _as_vector(dq, n, "dq"), _as_vector(dq_r, n, "dq_r"), _as_vector(ddq_r, n, "ddq_r")
        return self.split_regressor(qc, 0.5 * (dq + dq_r), 0.5 * (dq - dq_r), ddq_r)

    def split_regressor(self, qc: FloatArray, v_plus: FloatArray, v_minus: FloatArray, ddq_r: FloatArray) -> FloatArray:
        """:meth:`regressor` from the Pinocchio configuration ``qc`` and its two velocity arguments,
        ``v_plus = (dq + dq_r)/2`` and ``v_minus = (dq - dq_r)/2`` (theory §3): the per-sample path
        of every law, without conversions. Returns a new (nv, n_parameters) array."""
        # Pinocchio 4 returns a new array from each call: take the difference in place.
        Y = pin.computeJointTorqueRegressor(self.model, self.data, qc, v_plus, ddq_r)
        Y -= pin.computeJointTorqueRegressor(self._model_nog, self._data_nog, qc, v_minus, self._zero)
        return Y if Y.ndim == 2 else Y.reshape(1, -1)  # a 1-DoF arm's regressor comes back 1-D

    def mass_matrix_at(self, qc: FloatArray) -> FloatArray:
        """:math:`M` at the Pinocchio configuration ``qc`` (``crba`` fills both triangles in Pinocchio 4)."""
        M = pin.crba(self.model, self.data, qc)
        return M if M.ndim == 2 else M.reshape(1, 1)

    def frame_placement(self, q: ArrayLike, frame: str | None = None) -> FloatArray:
        """Position (3,) of ``frame`` (default: the last joint's frame) at joint coordinates ``q``."""
        qc = self.configuration(_as_vector(q, self.nv, "q"))
        pin.forwardKinematics(self.model, self.data, qc)
        if frame is None:
            return self.data.oMi[self.model.njoints - 1].translation.copy()
        if not self.model.existFrame(frame):
            raise JointError(f"unknown frame {frame!r}")
        pin.updateFramePlacements(self.model, self.data)
        fid = self.model.getFrameId(frame, pin.FrameType.BODY)  # a link, when a joint has its name too
        if fid >= self.model.nframes:
            fid = self.model.getFrameId(frame)
        return self.data.oMf[fid].translation.copy()

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, nv={self.nv}, joints={list(self.joint_names)})"


def _known_arms() -> list[str]:
    from .assets import BUNDLED_DIR, EXAMPLE_ARMS

    return sorted({*EXAMPLE_ARMS, *(p.stem for p in BUNDLED_DIR.glob("*.urdf"))})


def _default_package_dirs(urdf: Path) -> list[str | Path]:
    dirs: list[str | Path] = [p for p in list(urdf.parents)[:4]]
    try:
        from .assets import example_robot_data_share

        dirs.append(example_robot_data_share())
    except URDFError:
        pass
    return dirs
