r"""Projection of the parameter estimate onto a box :math:`\underline\theta \le \hat\theta \le \bar\theta`.

The seed's update (eq. 43) is :math:`\dot{\hat\theta} = \mathrm{proj}(-\Gamma Y^T s)`. For a box the
standard projection operator zeroes each rate component that would push an estimate already on
its face further out; in discrete time (a sample period :math:`T`) the equivalent is to clip the
Euler step :math:`\hat\theta + T\dot{\hat\theta}` to the box. Both keep :math:`\hat\theta` in the box,
which is what bounds :math:`\tilde\theta` (the seed's Remark 2).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigError

FloatArray = NDArray[np.float64]

# Default half-widths of the box around the nominal parameters, by parameter kind (see
# robot.PARAMETER_NAMES): the relative part covers link errors, the absolute part a payload of a
# few kg at up to ~0.3 m from the last joint.
_ABSOLUTE = np.array([5.0, 1.5, 1.5, 1.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5])


class ParameterBox:
    """Box ``lower <= theta_hat <= upper`` (elementwise)."""

    __slots__ = ("lower", "upper")

    def __init__(self, lower: ArrayLike, upper: ArrayLike) -> None:
        lo, up = np.asarray(lower, dtype=float).copy(), np.asarray(upper, dtype=float).copy()
        if lo.shape != up.shape or lo.ndim != 1:
            raise ConfigError(f"parameter box: lower {lo.shape} and upper {up.shape} must be 1-D of one shape")
        if np.isnan(lo).any() or np.isnan(up).any():
            raise ConfigError("parameter box contains NaN")
        bad = ~(lo <= up)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ConfigError(f"parameter box: lower[{i}] = {lo[i]:g} exceeds upper[{i}] = {up[i]:g}")
        self.lower, self.upper = lo, up

    @classmethod
    def around(cls, theta: ArrayLike, relative: float = 0.5, absolute: ArrayLike | None = None) -> ParameterBox:
        """``theta ± (relative·|theta| + absolute)``; ``absolute`` defaults to one value per parameter kind."""
        theta = np.asarray(theta, dtype=float)
        if relative < 0:
            raise ConfigError(f"relative width must be >= 0, got {relative}")
        if absolute is None:
            absolute = np.tile(_ABSOLUTE, theta.shape[0] // 10 + 1)[: theta.shape[0]]
        half = relative * np.abs(theta) + np.asarray(absolute, dtype=float)
        return cls(theta - half, theta + half)

    @classmethod
    def unbounded(cls, n: int) -> ParameterBox:
        return cls(np.full(n, -np.inf), np.full(n, np.inf))

    def contains(self, theta: ArrayLike) -> bool:
        theta = np.asarray(theta, dtype=float)
        return bool(np.all((theta >= self.lower) & (theta <= self.upper)))

    def clip(self, theta: FloatArray) -> FloatArray:
        """Discrete-time projection (in place): clip to the box."""
        return np.clip(theta, self.lower, self.upper, out=theta)

    def project_rate(self, theta: FloatArray, rate: FloatArray) -> FloatArray:
        """Continuous-time projection operator: zero rates that leave the box from its faces."""
        out = (theta <= self.lower) & (rate < 0) | (theta >= self.upper) & (rate > 0)
        return np.where(out, 0.0, rate)
