r"""Per-joint position and velocity bounds, and the barrier transforms built on them.

The tracker keeps every joint strictly inside :math:`\delta_{1} < q < \Delta_{1}` and
:math:`\delta_{2} < \dot q < \Delta_{2}` (seed notation, eq. 22). Velocity bounds may be asymmetric
(the seed's eq. 49 is). A joint without a finite position range (continuous joints, or a URDF
without limits) gets no position barrier; a joint without a velocity limit gets no velocity barrier.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import BoundsError, ShapeError, StateOutsideBoundsError
from .transform import BarrierTransform

if TYPE_CHECKING:
    from .robot import Robot

FloatArray = NDArray[np.float64]


class JointBounds:
    """Position bounds ``(q_lower, q_upper)`` and velocity bounds ``(dq_lower, dq_upper)``, shape (nv,)."""

    __slots__ = ("dq_lower", "dq_upper", "joint_names", "position", "q_lower", "q_upper", "velocity")

    def __init__(
        self,
        q_lower: ArrayLike,
        q_upper: ArrayLike,
        dq_lower: ArrayLike,
        dq_upper: ArrayLike,
        joint_names: Sequence[str] | None = None,
    ) -> None:
        arrays = []
        for name, x in zip(("q_lower", "q_upper", "dq_lower", "dq_upper"), (q_lower, q_upper, dq_lower, dq_upper)):
            try:
                arrays.append(np.atleast_1d(np.asarray(x, dtype=float)).copy())
            except (TypeError, ValueError):
                raise BoundsError(f"JointBounds.{name} must be numbers (one per joint), got {x!r}") from None
        n = arrays[0].shape[0]
        for name, a in zip(("q_lower", "q_upper", "dq_lower", "dq_upper"), arrays, strict=True):
            if a.shape != (n,):
                raise ShapeError(f"JointBounds.{name} must have shape ({n},), got {a.shape}")
            if np.isnan(a).any():
                raise BoundsError(
                    f"JointBounds.{name} contains NaN at joint index {int(np.flatnonzero(np.isnan(a))[0])}"
                )
        names = tuple(joint_names) if joint_names is not None else tuple(f"joint{i}" for i in range(n))
        if len(names) != n:
            raise ShapeError(f"{len(names)} joint names for {n} joints")
        ql, qu, vl, vu = arrays
        for kind, lo, up in (("position", ql, qu), ("velocity", vl, vu)):
            for i in range(n):
                if not lo[i] < up[i]:
                    raise BoundsError(
                        f"joint {names[i]!r}: {kind} lower bound {lo[i]:g} must be < upper bound {up[i]:g}"
                    )
        for i in range(n):
            if not vl[i] < 0.0 < vu[i]:
                raise BoundsError(
                    f"joint {names[i]!r}: velocity bounds ({vl[i]:g}, {vu[i]:g}) must contain 0 so the arm can stop"
                )
        for a in arrays:
            a.setflags(write=False)
        self.q_lower, self.q_upper, self.dq_lower, self.dq_upper = ql, qu, vl, vu
        self.joint_names = names
        self.position = BarrierTransform(ql, qu)
        self.velocity = BarrierTransform(vl, vu)

    @property
    def nv(self) -> int:
        return int(self.q_lower.shape[0])

    @classmethod
    def from_robot(cls, robot: Robot, margin: float = 0.0) -> JointBounds:
        """Bounds from the URDF limits, each interval shrunk by ``margin`` about its midpoint.

        ``margin=0.05`` keeps 5 % of each half-range clear (position and velocity).
        """
        from .validation import check_number

        margin = check_number(margin, "margin")
        if not 0.0 <= margin < 1.0:
            raise BoundsError(f"margin must be in [0, 1), got {margin}")
        with np.errstate(invalid="ignore"):  # -inf + inf for joints without a range, masked below
            mid = 0.5 * (robot.lower + robot.upper)
        half = 0.5 * (robot.upper - robot.lower)
        finite = np.isfinite(half)
        mid = np.where(finite, mid, 0.0)
        ql = np.where(finite, mid - (1.0 - margin) * half, -np.inf)
        qu = np.where(finite, mid + (1.0 - margin) * half, np.inf)
        v = (1.0 - margin) * robot.velocity_limit
        return cls(ql, qu, -v, v, robot.joint_names)

    def wider_than(self, robot: Robot) -> list[tuple[int, str, float, float]]:
        """Every bound wider than the URDF limits of ``robot``: ``(joint index, which bound, value,
        limit)``, ``which`` one of "lower/upper position/velocity". A bound within 1e-9 (relative) of
        its limit is not wider (:meth:`from_robot` rounds the limits through mid ± half)."""
        out = []
        for which, mine, urdf, sign in (
            ("lower position", self.q_lower, robot.lower, -1.0),
            ("upper position", self.q_upper, robot.upper, 1.0),
            ("lower velocity", self.dq_lower, -robot.velocity_limit, -1.0),
            ("upper velocity", self.dq_upper, robot.velocity_limit, 1.0),
        ):
            with np.errstate(invalid="ignore"):  # inf - inf of a joint without a limit: not wider
                over = sign * (mine - urdf) > 1e-9 * (1.0 + np.abs(urdf))
            out += [(int(j), which, float(mine[j]), float(urdf[j])) for j in np.flatnonzero(over)]
        return sorted(out)

    def with_names(self, joint_names: Sequence[str]) -> JointBounds:
        return JointBounds(self.q_lower, self.q_upper, self.dq_lower, self.dq_upper, joint_names)

    def margins(self, q: ArrayLike, dq: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Signed margins ``(q - q_lower, q_upper - q, dq - dq_lower, dq_upper - dq)``; negative = crossed."""
        q, dq = np.asarray(q, float), np.asarray(dq, float)
        return q - self.q_lower, self.q_upper - q, dq - self.dq_lower, self.dq_upper - dq

    def check(self, q: ArrayLike, dq: ArrayLike, what: str, t: float | None = None) -> None:
        """Raise :class:`StateOutsideBoundsError` if ``(q, dq)`` is not strictly inside; names joint, value, bound."""
        q, dq = np.asarray(q, float), np.asarray(dq, float)
        when = "" if t is None else f" at t = {t:.4g} s"
        for kind, x, lo, up in (
            ("position", q, self.q_lower, self.q_upper),
            ("velocity", dq, self.dq_lower, self.dq_upper),
        ):
            for i in range(self.nv):
                if not np.isfinite(x[i]):
                    raise StateOutsideBoundsError(f"{what}{when}: joint {self.joint_names[i]!r} {kind} is {x[i]}")
                if not lo[i] < x[i] < up[i]:
                    side, bound = ("lower", lo[i]) if x[i] <= lo[i] else ("upper", up[i])
                    raise StateOutsideBoundsError(
                        f"{what}{when}: joint {self.joint_names[i]!r} {kind} {x[i]:.6g} is not strictly inside "
                        f"({lo[i]:.6g}, {up[i]:.6g}), it crosses the {side} bound {bound:.6g}; "
                        "move it inside or widen the bounds"
                    )

    def as_dict(self) -> dict[str, list[float]]:
        return {k: getattr(self, k).tolist() for k in ("q_lower", "q_upper", "dq_lower", "dq_upper")}

    def __repr__(self) -> str:
        return f"JointBounds(nv={self.nv}, joints={list(self.joint_names)})"
