r"""Desired trajectories: callables ``t -> (q_d, dq_d, ddq_d)``, each of shape (nv,).

Any callable with that signature works with :func:`pinbarrier.track`; these are the shipped ones:

* :class:`SeedTrajectory`, the seed's eq. (48) for the 2-link arm:
  :math:`q_{d1} = (-4 - 6e^{-2t})\sin t`, :math:`q_{d2} = (-4 - 3e^{-t})\cos t`;
* :class:`SumOfSines`, :math:`q_d = c + \sum_k A_k \sin(\omega_k t + \varphi_k)` per joint, with
  :meth:`SumOfSines.within` scaling one sinusoid per joint to a chosen fraction of each joint's
  range and velocity bound (so the trajectory is strictly inside by construction).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .bounds import JointBounds
from .errors import ConfigError, ShapeError

FloatArray = NDArray[np.float64]
Desired = Callable[[float], tuple[FloatArray, FloatArray, FloatArray]]
"""Type of a desired trajectory."""


class SeedTrajectory:
    """The seed's eq. (48), with exact first and second derivatives."""

    nv = 2

    def __call__(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        q, dq, ddq = self._eval(t)
        return q, dq, ddq

    def sample(self, times: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """All samples at once, each (len(times), 2): what :func:`~pinbarrier.simulate` uses."""
        q, dq, ddq = self._eval(np.asarray(times, dtype=float))
        return q.T, dq.T, ddq.T

    @staticmethod
    def _eval(t: Any) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Joint axis first; ``t`` a float or an array."""
        s, c = np.sin(t), np.cos(t)
        e2, e1 = np.exp(-2.0 * t), np.exp(-t)
        # q1 = f sin t with f = -4 - 6 e^{-2t}; q2 = g cos t with g = -4 - 3 e^{-t}
        f, df, ddf = -4.0 - 6.0 * e2, 12.0 * e2, -24.0 * e2
        g, dg, ddg = -4.0 - 3.0 * e1, 3.0 * e1, -3.0 * e1
        q = np.array([f * s, g * c])
        dq = np.array([df * s + f * c, dg * c - g * s])
        ddq = np.array([ddf * s + 2.0 * df * c - f * s, ddg * c - 2.0 * dg * s - g * c])
        return q, dq, ddq


class SumOfSines:
    """:math:`q_d = c + \\sum_k A_k \\sin(\\omega_k t + \\varphi_k)`, arrays ``(n_terms, nv)``.

    With ``ramp > 0`` the oscillating part is multiplied by a quintic smooth step from 0 to 1 over
    ``ramp`` seconds (:meth:`_ramp`), so the trajectory starts at rest at ``c``.
    """

    def __init__(
        self,
        center: ArrayLike,
        amplitude: ArrayLike,
        omega: ArrayLike,
        phase: ArrayLike | None = None,
        ramp: float = 0.0,
    ) -> None:
        self.center = np.atleast_1d(np.asarray(center, dtype=float))
        n = self.center.shape[0]
        self.amplitude = np.atleast_2d(np.asarray(amplitude, dtype=float))
        self.omega = np.atleast_2d(np.asarray(omega, dtype=float))
        self.phase = np.zeros_like(self.amplitude) if phase is None else np.atleast_2d(np.asarray(phase, dtype=float))
        for name, a in (("amplitude", self.amplitude), ("omega", self.omega), ("phase", self.phase)):
            if a.shape[1] != n or a.shape != self.amplitude.shape:
                raise ShapeError(f"SumOfSines.{name} must have shape (n_terms, {n}), got {a.shape}")
        if ramp < 0:
            raise ConfigError(f"ramp must be >= 0, got {ramp}")
        self.ramp = float(ramp)
        self.nv = n

    @classmethod
    def within(
        cls,
        bounds: JointBounds,
        fraction: float = 0.9,
        velocity_fraction: float = 0.9,
        period: float = 4.0,
        phase: ArrayLike | None = None,
    ) -> SumOfSines:
        """One sinusoid per joint about the middle of its range, reaching ``fraction`` of the half-range.

        The period is ``period`` unless the peak speed :math:`A\\omega` would exceed
        ``velocity_fraction`` of the velocity bound; then the joint is slowed down. Joints without a
        position range swing ±1 rad.
        """
        if not 0 < fraction < 1 or not 0 < velocity_fraction < 1:
            raise ConfigError("fraction and velocity_fraction must be in (0, 1)")
        lo, up = bounds.q_lower, bounds.q_upper
        finite = np.isfinite(lo) & np.isfinite(up)
        center = np.where(finite, 0.5 * (np.where(finite, lo, 0) + np.where(finite, up, 0)), 0.0)
        amp = np.where(finite, fraction * 0.5 * (np.where(finite, up, 1) - np.where(finite, lo, -1)), 1.0)
        vmax = velocity_fraction * np.minimum(-bounds.dq_lower, bounds.dq_upper)
        omega = np.minimum(2.0 * np.pi / period, vmax / amp)
        ph = np.zeros(bounds.nv) if phase is None else np.asarray(phase, dtype=float)
        return cls(center, amp[None, :], omega[None, :], ph[None, :])

    def __call__(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        q, dq, ddq = self.sample(np.array([t], dtype=float))
        return q[0], dq[0], ddq[0]

    def sample(self, times: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """All samples at once, each (len(times), nv): what :func:`~pinbarrier.simulate` uses."""
        t = np.asarray(times, dtype=float)[:, None, None]  # (N, terms, joints)
        arg = self.omega * t + self.phase
        s, c = np.sin(arg), np.cos(arg)
        x = (self.amplitude * s).sum(axis=1)
        dx = (self.amplitude * self.omega * c).sum(axis=1)
        ddx = -(self.amplitude * self.omega**2 * s).sum(axis=1)
        if self.ramp > 0:
            h, dh, ddh = self._ramp(np.minimum(t[:, :, 0], self.ramp))
            x, dx, ddx = h * x, h * dx + dh * x, h * ddx + 2 * dh * dx + ddh * x
        return self.center + x, dx, ddx

    def _ramp(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Quintic smooth step from 0 to 1 over ``ramp`` seconds (zero slope and curvature at both ends)."""
        T = self.ramp
        x = t / T
        h = 10 * x**3 - 15 * x**4 + 6 * x**5
        dh = (30 * x**2 - 60 * x**3 + 30 * x**4) / T
        ddh = (60 * x - 180 * x**2 + 120 * x**3) / T**2
        return h, dh, ddh
