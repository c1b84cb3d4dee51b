r"""Per-joint acceleration intervals for one held sample with a bounded acceleration error (``docs/theory.md`` §8.4).

Every function is a pure, vectorised map on per-joint arrays. Over one period :math:`t \in [0, T]`
the true acceleration of joint :math:`j` is any (measurable) signal with
:math:`|a_j(t) - a^*_j| \le \varepsilon_j`; the true start state lies within
:math:`\varepsilon_q, \varepsilon_v` of the measured one. :func:`acceleration_box` returns the
interval of commands :math:`a^*` for which, whatever that signal and start,

* :math:`\delta_1 \le q(t) \le \Delta_1` for every :math:`t \in [0, T]`, including the interior
  extremum :math:`q + \dot q^2/(2|\bar a|)` when the velocity changes sign inside the period;
* :math:`\delta_2 \le \dot q(t) \le \Delta_2` for every :math:`t \in [0, T]`;
* the state at :math:`T` is *viable* for the braking deceleration :math:`b`:
  :math:`\dot q^2 \le 2b(\Delta_1 - q)` if :math:`\dot q > 0`, :math:`\dot q^2 \le 2b(q - \delta_1)` if
  :math:`\dot q < 0` (:func:`viable`).

The upper side is written once (:func:`position_limit`, :func:`velocity_limit`,
:func:`viability_limit`, on the distance :math:`d = \Delta_1 - q` and the velocity :math:`v`); the
lower side is its mirror image :math:`(q, \dot q, a) \to (-q, -\dot q, -a)`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..kernels import jit, vectorize

FloatArray = NDArray[np.float64]


@jit
def _fmax(a: float, b: float) -> float:
    """``np.maximum`` on two floats (a NaN propagates)."""
    return a if (a >= b or a != a) else b


@jit
def _fmin(a: float, b: float) -> float:
    """``np.minimum`` on two floats (a NaN propagates)."""
    return a if (a <= b or a != a) else b


@vectorize("float64(float64, float64, float64)")
def position_limit(d: float, v: float, T: float) -> float:
    r"""Largest :math:`\bar a` with :math:`q + v t + \bar a t^2/2 \le q + d` for all :math:`t \in [0, T]`.

    :math:`2(d - vT)/T^2` (the end of the period) unless the maximum is inside the period
    (:math:`v > 0` and :math:`2d < vT`), where it is :math:`-v^2/(2d)`. ``-inf`` where :math:`d < 0`
    or (:math:`d = 0`, :math:`v > 0`): no acceleration keeps the joint inside. A ufunc: it broadcasts.
    """
    if d < 0 or (d == 0 and v > 0):
        return -math.inf
    if math.isinf(d):  # d = +inf here
        return math.inf
    if v > 0 and 2.0 * d < v * T:
        return -(v * v) / (2.0 * d)
    return 2.0 * (d - v * T) / (T * T)


@vectorize("float64(float64, float64)")
def velocity_limit(dv: float, T: float) -> float:
    r"""Largest :math:`\bar a` with :math:`v + \bar a t \le v + dv` on :math:`[0, T]` (``dv`` = :math:`\Delta_2 - v`)."""
    return -math.inf if dv < 0 else dv / T


@vectorize("float64(float64, float64, float64, float64)")
def viability_limit(d: float, v: float, T: float, b: float) -> float:
    r"""Largest :math:`\bar a` for which the state after :math:`T` at constant :math:`\bar a` is viable
    toward the upper bound: with :math:`w = v + \bar a T`, either :math:`w \le 0` or
    :math:`w^2 \le 2b(d - T(v + w)/2)`, i.e. :math:`w \le w_{\max} = (-bT + \sqrt{b^2T^2 + 8bd - 4bTv})/2`.

    Any signal :math:`a(t) \le \bar a` then gives a viable state too (§8.4, Lemma 4).
    """
    if d < 0:
        return -math.inf
    if math.isinf(d):  # d = +inf here
        return math.inf
    disc = b * b * T * T + 8.0 * b * d - 4.0 * b * T * v
    w_max = 0.5 * (-b * T + math.sqrt(disc)) if disc >= 0 else 0.0
    return (_fmax(w_max, 0.0) - v) / T


def envelope_max(q: ArrayLike, v: ArrayLike, a: ArrayLike, T: float) -> FloatArray:
    r""":math:`\max_{t \in [0, T]} q + vt + at^2/2`, with the interior maximum where :math:`a < 0 < v < -aT`."""
    q, v, a = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (q, v, a)))
    end = q + v * T + 0.5 * a * T**2
    with np.errstate(divide="ignore", invalid="ignore"):
        inner = np.where((a < 0) & (v > 0) & (v < -a * T), q - v**2 / (2.0 * a), -np.inf)
    return np.maximum(np.maximum(q, end), inner)


def viable(
    q: ArrayLike, dq: ArrayLike, q_lo: ArrayLike, q_hi: ArrayLike, dq_lo: ArrayLike, dq_hi: ArrayLike, b: ArrayLike
) -> NDArray[np.bool_]:
    r"""Per joint: inside the bounds and able to stop inside the range at deceleration :math:`b`."""
    q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
    q_lo, q_hi, b = np.asarray(q_lo, float), np.asarray(q_hi, float), np.asarray(b, float)
    inside = (q >= q_lo) & (q <= q_hi) & (dq >= dq_lo) & (dq <= dq_hi)
    with np.errstate(invalid="ignore"):
        up = (dq <= 0) | (dq**2 <= 2.0 * b * (q_hi - q))
        lo = (dq >= 0) | (dq**2 <= 2.0 * b * (q - q_lo))
    return inside & up & lo


class AccelerationBox(NamedTuple):
    """Interval :math:`[\\ell, u]` of admissible commands :math:`a^*` per joint, and the limits it came from.

    The ``*_upper``/``*_lower`` fields are the limits on the *true* acceleration (before the error
    :math:`\\varepsilon` is taken off), at the worst corner of the sensor box.
    """

    lower: FloatArray
    upper: FloatArray
    position_upper: FloatArray
    velocity_upper: FloatArray
    viability_upper: FloatArray
    position_lower: FloatArray
    velocity_lower: FloatArray
    viability_lower: FloatArray

    @property
    def empty(self) -> NDArray[np.bool_]:
        return ~(self.lower <= self.upper)


def acceleration_box(
    q: ArrayLike,
    dq: ArrayLike,
    q_lo: ArrayLike,
    q_hi: ArrayLike,
    dq_lo: ArrayLike,
    dq_hi: ArrayLike,
    T: float,
    b: ArrayLike,
    eps_a: ArrayLike,
    eps_q: ArrayLike = 0.0,
    eps_v: ArrayLike = 0.0,
    a_max: ArrayLike = np.inf,
    end_margin_v: ArrayLike = 0.0,
    viable_start: bool = False,
    every_instant: bool = False,
) -> AccelerationBox:
    r"""Commands :math:`a^* \in [\ell, u]` (§8.4, Theorem 1): measured state ``(q, dq)``, true state within
    ``(eps_q, eps_v)`` of it, true acceleration within ``eps_a`` of :math:`a^*` over the period, and
    :math:`|a^*| \le` ``a_max`` (the effort-feasible box, §8.5). ``end_margin_v``: the velocity at the end of the
    period is kept that much inside the velocity bounds and the viability curve (the filter passes
    :math:`2\varepsilon_v`, so that the next sample's worst sensor corner is inside again, §8.5).
    ``viable_start``: the true start is known to be inside the bounds and viable for ``b`` with the velocity
    padded by ``end_margin_v`` (what the previous certified period guaranteed, Theorem 2's induction); then no
    limit needs more than braking at ``b`` (position and viability) or than holding the velocity (§8.5, Lemma 7).
    ``every_instant``: the padded conditions hold at every instant of :math:`[0, T]`, not only at its end (the
    position limit is then read at the padded velocity too; Lemma 4c, for a sample that may come at any time)."""
    args = np.broadcast_arrays(
        *(np.asarray(x, dtype=float) for x in (q, dq, q_lo, q_hi, dq_lo, dq_hi, b, eps_a, eps_q, eps_q, eps_v, eps_v)),
        np.asarray(a_max, dtype=float), np.asarray(end_margin_v, dtype=float),
    )  # fmt: skip
    pad = args[-1] if every_instant else np.zeros_like(args[-1])
    shape = args[0].shape
    flat = [np.ascontiguousarray(x).reshape(-1) for x in (*args, pad)]
    rows = box_rows(*flat[:6], float(T), *flat[6:], bool(viable_start))
    return AccelerationBox(*(r.reshape(shape) for r in rows))


@jit
def box_rows(q, dq, q_lo, q_hi, dq_lo, dq_hi, T, b, eps_a, eps_q_up, eps_q_dn, eps_v_up, eps_v_dn, a_max, e_v, e_p,  # type: ignore[no-untyped-def]
             viable_start):  # fmt: skip
    """:func:`acceleration_box` on (n,) float arrays: the rows ``lower, upper, pu, vu, bu, pl, vl, bl`` (the
    filter calls it directly). The true start lies in :math:`[q - \\varepsilon_{q,dn}, q + \\varepsilon_{q,up}]`
    and likewise for the velocity (one-sided offsets: a delayed torque's start, §8.5); ``e_p`` pads the velocity
    the position limit is read at (Lemma 4c), ``e_v`` the end velocity and the viability curve."""
    out = np.empty((8, q.shape[0]))
    for j in range(q.shape[0]):
        # The limits decrease in q and in dq (upper side), so the worst true start is the corner (q+, dq+).
        qp, vp = q[j] + eps_q_up[j], dq[j] + eps_v_up[j]
        qm, vm = q[j] - eps_q_dn[j], dq[j] - eps_v_dn[j]
        pu = position_limit(q_hi[j] - qp, vp + e_p[j], T)
        # the end velocity kept e_v inside: (dq_hi - vp)/T - e_v/T (still -inf only if the start is outside); on the
        # viability curve the start is read as vp + e_v: then the end velocity plus e_v is viable (§8.5)
        vu = velocity_limit(dq_hi[j] - vp, T) - e_v[j] / T
        bu = viability_limit(q_hi[j] - qp, vp + e_v[j], T, b[j])
        pl = -position_limit(qm - q_lo[j], -vm + e_p[j], T)
        vl = -velocity_limit(vm - dq_lo[j], T) + e_v[j] / T
        bl = -viability_limit(qm - q_lo[j], -vm + e_v[j], T, b[j])
        if viable_start:  # Lemma 7: over the viable set the corner's demand is at most b (or 0 for the velocity)
            pu, bu, vu = _fmax(pu, -b[j]), _fmax(bu, -b[j]), _fmax(vu, 0.0)
            pl, bl, vl = _fmin(pl, b[j]), _fmin(bl, b[j]), _fmin(vl, 0.0)
        out[0, j] = _fmax(_fmax(_fmax(pl, vl), bl) + eps_a[j], -a_max[j])
        out[1, j] = _fmin(_fmin(_fmin(pu, vu), bu) - eps_a[j], a_max[j])
        out[2, j], out[3, j], out[4, j], out[5, j], out[6, j], out[7, j] = pu, vu, bu, pl, vl, bl
    return out
