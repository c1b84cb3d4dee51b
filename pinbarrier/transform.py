r"""Barrier transform of one state component onto the whole real line.

The seed (eq. 12) defines, for an interval :math:`(a, A)` with :math:`a < 0 < A`,

.. math::  B(z; a, A) = \ln\Big(\frac{A}{a}\,\frac{a - z}{A - z}\Big),

finite inside the interval, :math:`-\infty` at :math:`a` and :math:`+\infty` at :math:`A`, with
:math:`B(0) = 0`. (The seed prints :math:`x` for :math:`z` inside the logarithm: erratum.)
Rewriting the argument, :math:`\frac{A}{a}\frac{a-z}{A-z} = \frac{z-a}{A-z}\big/\frac{-a}{A}`, shows
that the transform is a shifted logit, which generalises to any interval by choosing the point
:math:`z_0 \in (a, A)` that maps to zero:

.. math::  B(z) = \ln\frac{z - a}{A - z} - \mu, \qquad \mu = \ln\frac{z_0 - a}{A - z_0}.

With :math:`z_0 = 0` this is exactly eq. (12); an interval that does not contain 0 (Panda joint 4 is
:math:`[-3.07, -0.07]`) uses its midpoint. With :math:`S(u) = 1/(1 + e^{-u})` the logistic function and
:math:`u = y + \mu`:

.. math::
   B^{-1}(y) = a + (A - a)\,S(u) \qquad\text{(eq. 13)}

   K(y) \equiv \frac{dB^{-1}}{dy} = (A - a)\,S(u)\,(1 - S(u))
        = \frac{(z - a)(A - z)}{A - a} \qquad\text{(eq. 14)}

   \rho(y) \equiv \frac{K'(y)}{K(y)} = 1 - 2S(u) = \frac{A + a - 2z}{A - a} \in (-1, 1)

   \frac{dB}{dz} = \frac{1}{K} = \frac{A - a}{(z - a)(A - z)}.

Written with :math:`S` (``scipy.special.expit``) every function is finite for every finite
:math:`y`: no overflow and no NaN for large :math:`|y|` (in floating point :math:`B^{-1}(y)` rounds
to an end of the interval for :math:`|y| \gtrsim 37`). Components whose interval is unbounded get
the identity transform (:math:`B(z) = z`, :math:`K = 1`, :math:`\rho = 0`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import expit

from .errors import BoundsError

FloatArray = NDArray[np.float64]


class BarrierTransform:
    """Elementwise barrier transform for intervals ``(lower[i], upper[i])``.

    Args:
        lower: lower ends :math:`a`; ``-inf`` (together with ``upper = +inf``) means no barrier.
        upper: upper ends :math:`A`.
        center: the point :math:`z_0` that maps to 0; default 0 where the interval contains it
            (the seed's form), its midpoint elsewhere.
    """

    __slots__ = ("bounded", "center", "lower", "mu", "safe_lower", "safe_upper", "upper", "width")

    def __init__(self, lower: ArrayLike, upper: ArrayLike, center: ArrayLike | None = None) -> None:
        lo = np.atleast_1d(np.asarray(lower, dtype=float)).copy()
        up = np.atleast_1d(np.asarray(upper, dtype=float)).copy()
        if lo.shape != up.shape or lo.ndim != 1:
            raise BoundsError(f"lower and upper must be 1-D of the same shape, got {lo.shape} and {up.shape}")
        if np.isnan(lo).any() or np.isnan(up).any():
            raise BoundsError("barrier bounds contain NaN")
        bounded = np.isfinite(lo) & np.isfinite(up)
        bad = bounded & ~(lo < up)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise BoundsError(f"component {i}: lower {lo[i]:g} must be < upper {up[i]:g}")
        if center is None:
            with np.errstate(invalid="ignore"):  # -inf + inf of unbounded components, masked below
                c = np.where((lo < 0.0) & (up > 0.0), 0.0, 0.5 * (lo + up))
        else:
            c = np.broadcast_to(np.asarray(center, dtype=float), lo.shape).copy()
        c = np.where(bounded, c, 0.0)
        outside = bounded & ~((lo < c) & (c < up))
        if outside.any():
            i = int(np.flatnonzero(outside)[0])
            raise BoundsError(f"component {i}: center {c[i]:g} must lie inside ({lo[i]:g}, {up[i]:g})")
        # Unbounded components: placeholders that keep the formulas finite; masked out below.
        lo_s = np.where(bounded, lo, -1.0)
        up_s = np.where(bounded, up, 1.0)
        for value in (lo, up, c, bounded):
            value.setflags(write=False)
        self.lower: FloatArray = lo
        self.upper: FloatArray = up
        self.center: FloatArray = c
        self.bounded: NDArray[np.bool_] = bounded
        self.mu: FloatArray = np.log((c - lo_s) / (up_s - c)) * bounded
        """:math:`\\mu`, the offset that maps ``center`` to 0 (0 where unbounded)."""
        self.width: FloatArray = up_s - lo_s
        self.safe_lower: FloatArray = lo_s
        """``lower`` where bounded, -1 elsewhere (a placeholder that keeps the formulas finite)."""
        self.safe_upper: FloatArray = up_s
        """``upper`` where bounded, +1 elsewhere."""
        for value in (self.mu, self.width, lo_s, up_s):
            value.setflags(write=False)

    def __repr__(self) -> str:
        return f"BarrierTransform(lower={self.lower.tolist()}, upper={self.upper.tolist()})"

    @property
    def size(self) -> int:
        return int(self.lower.shape[0])

    def forward(self, z: ArrayLike) -> FloatArray:
        """:math:`y = B(z)`; ``±inf`` at the ends, NaN outside the interval."""
        z = np.asarray(z, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            y = np.log(z - self.safe_lower) - np.log(self.safe_upper - z) - self.mu
        return np.where(self.bounded, y, z)

    def inverse(self, y: ArrayLike) -> FloatArray:
        """:math:`z = B^{-1}(y)`, inside the interval for every finite ``y``."""
        y = np.asarray(y, dtype=float)
        u = y + self.mu
        # Measured from the nearer end, so that rounding never lands past an end (a + (A - a)·1.0
        # can exceed A in floating point).
        z = np.where(u > 0, self.safe_upper - self.width * expit(-u), self.safe_lower + self.width * expit(u))
        return np.where(self.bounded, z, y)

    def dinverse(self, y: ArrayLike) -> FloatArray:
        """:math:`K(y) = dB^{-1}/dy > 0`, bounded, tending to 0 at both ends."""
        u = np.asarray(y, dtype=float) + self.mu
        # S(u)S(-u) rather than S(1 - S): 1 - S(u) loses all relative precision for u ≳ 20.
        return np.where(self.bounded, self.width * expit(u) * expit(-u), 1.0)

    def curvature(self, y: ArrayLike) -> FloatArray:
        """:math:`\\rho(y) = K'(y)/K(y) = 1 - 2\\S(u)`, in (-1, 1)."""
        s = expit(np.asarray(y, dtype=float) + self.mu)
        return np.where(self.bounded, 1.0 - 2.0 * s, 0.0)

    def dinverse_at(self, z: ArrayLike) -> FloatArray:
        """:math:`K` as a function of :math:`z`: :math:`(z-a)(A-z)/(A-a)`, exact up to the ends."""
        z = np.asarray(z, dtype=float)
        return np.where(self.bounded, (z - self.safe_lower) * (self.safe_upper - z) / self.width, 1.0)

    def curvature_at(self, z: ArrayLike) -> FloatArray:
        """:math:`\\rho` as a function of :math:`z`: :math:`(A + a - 2z)/(A - a)`."""
        z = np.asarray(z, dtype=float)
        return np.where(self.bounded, (self.safe_upper + self.safe_lower - 2.0 * z) / self.width, 0.0)

    def dforward(self, z: ArrayLike) -> FloatArray:
        """:math:`dB/dz = 1/K`, growing without bound at the ends."""
        z = np.asarray(z, dtype=float)
        with np.errstate(divide="ignore"):
            return np.where(self.bounded, self.width / ((z - self.safe_lower) * (self.safe_upper - z)), 1.0)

    def contains(self, z: ArrayLike) -> NDArray[np.bool_]:
        """Elementwise: ``z`` strictly inside its interval (always true where unbounded)."""
        z = np.asarray(z, dtype=float)
        return np.where(self.bounded, (z > self.lower) & (z < self.upper), np.isfinite(z))
