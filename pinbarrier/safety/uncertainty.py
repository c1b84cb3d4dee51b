r"""The declared uncertainty: how far the true arm may be from its URDF (``docs/theory.md`` §8.1).

The plant set :math:`\mathcal P` is every arm with parameters

.. math:: \theta_p = (s_1\theta_1, \dots, s_{n_b}\theta_{n_b}) + \theta_{pay}(m, c),\qquad
   s_l \in [s_{lo}, s_{hi}],\ m \in [0, m_{\max}],\ c \in [c_{lo}, c_{hi}]

(:math:`\theta_l` the URDF's 10 parameters of body :math:`l`; :math:`\theta_{pay}` a point mass
:math:`m` at :math:`c` in the frame of ``payload_joint``), driven by
:math:`\tau + \tau_{ext}` with :math:`|\tau_{ext,j}| \le e_j`, and seen through sensors with
:math:`|q_{meas} - q| \le \varepsilon_q`, :math:`|\dot q_{meas} - \dot q| \le \varepsilon_v`.
The scales, the payload mass and its centre may change at any instant (pick-up, drop) when
``pickup`` is true; without it :math:`m` is constant over a run.

The loop's timing: a sample may come up to ``late`` seconds after one period, and the torque computed from a
sample reaches the motors up to ``delay`` seconds after it (the previous torque acts meanwhile), so that one
torque acts at most :math:`H = T + \text{late} + \text{delay}` after the sample it came from (§8.5, Theorem 3).
Default 0 and 0: every torque held exactly one period from its sample.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import UncertaintyError

if TYPE_CHECKING:
    from ..robot import Robot

FloatArray = NDArray[np.float64]

DEFAULT_SCALE = (0.8, 1.2)
DEFAULT_COM_HALF_WIDTH = 0.05  # m: the payload's centre lies in a 10 cm cube about the last joint's frame origin


def _vector(x: ArrayLike | float, n: int, what: str, joint_names: Sequence[str]) -> FloatArray:
    v = np.asarray(x, dtype=float)
    if v.ndim == 0:
        v = np.full(n, float(v))
    if v.shape != (n,):
        raise UncertaintyError(f"{what} must be a number or have one entry per joint ({n}), got shape {v.shape}")
    for j in range(n):
        if not (np.isfinite(v[j]) and v[j] >= 0):
            raise UncertaintyError(
                f"{what} at joint {joint_names[j]!r} is {v[j]}; it must be finite and >= 0 (0 means: no such error)"
            )
    v.setflags(write=False)
    return v


@dataclass(frozen=True)
class Uncertainty:
    """A declared set of plants around a robot's URDF model (validated; see the module docstring).

    Defaults: every body's 10 parameters scaled by one unknown factor in ``scale = (0.8, 1.2)``; no
    payload (``payload_mass = 0``); when a payload mass is given, its centre lies in a cube of
    half-width 0.05 m about the origin of the last joint's frame (``payload_joint = None``); no
    pick-up/drop; no external torque (``push = 0``); exact sensors (``q_error = dq_error = 0``); a loop that holds
    every torque exactly one period from its sample (``late = delay = 0``, seconds).
    ``push``, ``q_error``, ``dq_error`` are a number or one per joint (N·m or N, rad, rad/s).
    Build it with :meth:`for_robot` so that per-joint entries are checked against the arm.
    """

    nv: int
    joint_names: tuple[str, ...]
    scale: tuple[float, float] = DEFAULT_SCALE
    payload_mass: float = 0.0
    payload_joint: str = ""
    com_lower: tuple[float, float, float] = (-DEFAULT_COM_HALF_WIDTH,) * 3
    com_upper: tuple[float, float, float] = (DEFAULT_COM_HALF_WIDTH,) * 3
    pickup: bool = False
    push: FloatArray = field(default_factory=lambda: np.zeros(0))
    q_error: FloatArray = field(default_factory=lambda: np.zeros(0))
    dq_error: FloatArray = field(default_factory=lambda: np.zeros(0))
    late: float = 0.0
    delay: float = 0.0

    def __post_init__(self) -> None:
        n, names = self.nv, self.joint_names
        if len(names) != n:
            raise UncertaintyError(f"{len(names)} joint names for {n} joints")
        s_lo, s_hi = (float(x) for x in self.scale)
        if not (np.isfinite(s_lo) and np.isfinite(s_hi) and 0.0 < s_lo <= s_hi):
            raise UncertaintyError(
                f"scale range ({s_lo}, {s_hi}) must satisfy 0 < s_lo <= s_hi: a body cannot have zero or "
                "negative mass; use e.g. scale = (0.8, 1.2)"
            )
        object.__setattr__(self, "scale", (s_lo, s_hi))
        m = float(self.payload_mass)
        if not (np.isfinite(m) and m >= 0):
            raise UncertaintyError(f"payload_mass is {m} kg; it must be finite and >= 0 (0 = no payload)")
        object.__setattr__(self, "payload_mass", m)
        joint = self.payload_joint or names[-1]
        if joint not in names:
            raise UncertaintyError(f"payload_joint {joint!r} is not a joint of the arm; joints are {list(names)}")
        object.__setattr__(self, "payload_joint", joint)
        lo = np.asarray(self.com_lower, dtype=float)
        hi = np.asarray(self.com_upper, dtype=float)
        if lo.shape != (3,) or hi.shape != (3,) or not (np.isfinite(lo).all() and np.isfinite(hi).all()):
            raise UncertaintyError(f"com_lower/com_upper must be 3 finite numbers (m), got {lo} and {hi}")
        for k, axis in enumerate("xyz"):
            if lo[k] > hi[k]:
                raise UncertaintyError(f"payload centre box along {axis}: lower {lo[k]} m > upper {hi[k]} m; swap them")
        object.__setattr__(self, "com_lower", tuple(lo.tolist()))
        object.__setattr__(self, "com_upper", tuple(hi.tolist()))
        object.__setattr__(self, "pickup", bool(self.pickup))
        for name, what in (("late", "how much later than one period a sample may come"),
                           ("delay", "the longest time from a sample to its torque reaching the motors")):  # fmt: skip
            x = float(getattr(self, name))
            if not (np.isfinite(x) and x >= 0):
                raise UncertaintyError(f"{name} is {x} s ({what}); it must be finite and >= 0 (0: none)")
            object.__setattr__(self, name, x)
        for name in ("push", "q_error", "dq_error"):
            value = getattr(self, name)
            value = 0.0 if np.asarray(value).size == 0 else value
            object.__setattr__(self, name, _vector(value, n, name, names))

    # ------------------------------------------------------------------ construction
    @classmethod
    def for_robot(cls, robot: Robot, **kwargs: Any) -> Uncertainty:
        """The set around ``robot``; keyword arguments as the class fields (defaults in the class docstring)."""
        unknown = set(kwargs) - {f for f in cls.__dataclass_fields__ if f not in ("nv", "joint_names")}
        if unknown:
            raise UncertaintyError(f"unknown uncertainty entries {sorted(unknown)}; known: {cls.fields()}")
        return cls(robot.nv, tuple(robot.joint_names), **kwargs)

    @classmethod
    def fields(cls) -> list[str]:
        return [f for f in cls.__dataclass_fields__ if f not in ("nv", "joint_names")]

    @classmethod
    def from_dict(cls, robot: Robot, data: Mapping[str, Any]) -> Uncertainty:
        """From a TOML table ``[uncertainty]``: ``scale = [0.8, 1.2]``, ``payload_mass = 0.5``,
        ``payload_joint = "..."``, ``com_lower = [..]``, ``com_upper = [..]``, ``pickup = true``,
        ``push = 2.0`` or a list, ``q_error``, ``dq_error``, ``late``, ``delay`` (s); or ``payload_fraction`` (of the moving mass)
        instead of ``payload_mass``."""
        data = dict(data)
        if "payload_fraction" in data:
            if "payload_mass" in data:
                raise UncertaintyError("give payload_mass or payload_fraction, not both")
            frac = float(data.pop("payload_fraction"))
            if not (np.isfinite(frac) and frac >= 0):
                raise UncertaintyError(f"payload_fraction is {frac}; it must be finite and >= 0")
            data["payload_mass"] = frac * moving_mass(robot)
        for key in ("scale", "com_lower", "com_upper"):
            if key in data:
                data[key] = tuple(data[key])
        return cls.for_robot(robot, **data)

    def as_dict(self) -> dict[str, Any]:
        return {
            "scale": list(self.scale),
            "payload_mass": self.payload_mass,
            "payload_joint": self.payload_joint,
            "com_lower": list(self.com_lower),
            "com_upper": list(self.com_upper),
            "pickup": self.pickup,
            "push": self.push.tolist(),
            "q_error": self.q_error.tolist(),
            "dq_error": self.dq_error.tolist(),
            "late": self.late,
            "delay": self.delay,
        }

    # ------------------------------------------------------------------ derived
    def com_corners(self) -> FloatArray:
        """The eight corners of the payload's centre box, (8, 3)."""
        lo, hi = np.asarray(self.com_lower, dtype=float), np.asarray(self.com_upper, dtype=float)
        return np.array([np.where(np.array(bits) == 1, hi, lo) for bits in np.ndindex(2, 2, 2)], dtype=float)

    @property
    def payload_body(self) -> int:
        """0-based body index of the payload's link (Pinocchio joint id − 1)."""
        return self.joint_names.index(self.payload_joint)

    def horizon(self, control_period: float) -> float:
        """:math:`H = T + \\text{late} + \\text{delay}`: the longest time one torque acts after its sample (s)."""
        return float(control_period) + self.late + self.delay

    @property
    def variable_timing(self) -> bool:
        """Whether a torque may act other than exactly one period from its sample (``late`` or ``delay`` > 0)."""
        return self.late > 0 or self.delay > 0

    @property
    def sigma(self) -> float:
        r""":math:`\sigma = \min(s_{lo}, 1)`, so that :math:`M_p(q) \succeq \sigma M(q)` on the whole set (§8.2)."""
        return min(self.scale[0], 1.0)

    def center_theta(self, robot: Robot) -> FloatArray:
        """Parameters of the set's centre: scale (s_lo+s_hi)/2, half the payload mass at the box centre."""
        import pinocchio as pin

        theta = 0.5 * (self.scale[0] + self.scale[1]) * robot.theta
        if self.payload_mass > 0:
            c = 0.5 * (np.asarray(self.com_lower) + np.asarray(self.com_upper))
            b = self.payload_body
            theta[10 * b : 10 * b + 10] += pin.Inertia(
                0.5 * self.payload_mass, c, np.zeros((3, 3))
            ).toDynamicParameters()
        return theta

    def plant_theta(self, robot: Robot, scales: ArrayLike, mass: float = 0.0, com: ArrayLike = (0, 0, 0)) -> FloatArray:
        """Parameters of one plant of the set (raises if it is not inside)."""
        import pinocchio as pin

        s = np.asarray(scales, dtype=float)
        nb = robot.n_parameters // 10
        if s.shape != (nb,) or (s < self.scale[0] - 1e-12).any() or (s > self.scale[1] + 1e-12).any():
            raise UncertaintyError(f"scales {s} are not {nb} numbers in {self.scale}")
        c = np.asarray(com, dtype=float)
        if (
            not 0 <= mass <= self.payload_mass * (1 + 1e-12)
            or (c < np.asarray(self.com_lower) - 1e-12).any()
            or (c > np.asarray(self.com_upper) + 1e-12).any()
        ):
            raise UncertaintyError(f"payload {mass} kg at {c} is outside the declared set")
        theta = (robot.theta.reshape(nb, 10) * s[:, None]).ravel()
        b = self.payload_body
        theta[10 * b : 10 * b + 10] += pin.Inertia(float(mass), c, np.zeros((3, 3))).toDynamicParameters()
        return theta

    def sample_plant(self, robot: Robot, rng: np.random.Generator, corner: bool = False) -> FloatArray:
        """A random plant of the set (``corner``: every scale and the payload at an end of its range)."""
        nb = robot.n_parameters // 10
        lo, hi = self.scale
        if corner:
            s = np.where(rng.random(nb) < 0.5, lo, hi)
            m = self.payload_mass * float(rng.random() < 0.5)
            c = np.where(rng.random(3) < 0.5, self.com_lower, self.com_upper)
        else:
            s = rng.uniform(lo, hi, nb)
            m = self.payload_mass * rng.random()
            c = rng.uniform(self.com_lower, self.com_upper)
        return self.plant_theta(robot, s, m, c)


def moving_mass(robot: Robot) -> float:
    """Sum of the masses of the bodies the joints move (kg)."""
    return float(sum(robot.model.inertias[i].mass for i in range(1, robot.model.njoints)))
