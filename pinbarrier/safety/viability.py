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

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def position_limit(d: ArrayLike, v: ArrayLike, T: float) -> FloatArray:
    r"""Largest :math:`\bar a` with :math:`q + v t + \bar a t^2/2 \le q + d` for all :math:`t \in [0, T]`.

    :math:`2(d - vT)/T^2` (the end of the period) unless the maximum is inside the period
    (:math:`v > 0` and :math:`2d < vT`), where it is :math:`-v^2/(2d)`. ``-inf`` where :math:`d < 0`
    or (:math:`d = 0`, :math:`v > 0`): no acceleration keeps the joint inside.
    """
    d, v = np.broadcast_arrays(np.asarray(d, dtype=float), np.asarray(v, dtype=float))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        end = 2.0 * (d - v * T) / T**2
        interior = (v > 0) & (2.0 * d < v * T)
        out = np.where(interior, -(v**2) / (2.0 * d), end)
    out = np.where(np.isinf(d) & (d > 0), np.inf, out)
    return np.where((d < 0) | ((d == 0) & (v > 0)), -np.inf, out)


def velocity_limit(dv: ArrayLike, T: float) -> FloatArray:
    r"""Largest :math:`\bar a` with :math:`v + \bar a t \le v + dv` on :math:`[0, T]` (``dv`` = :math:`\Delta_2 - v`)."""
    dv = np.asarray(dv, dtype=float)
    return np.where(dv < 0, -np.inf, dv / T)


def viability_limit(d: ArrayLike, v: ArrayLike, T: float, b: ArrayLike) -> FloatArray:
    r"""Largest :math:`\bar a` for which the state after :math:`T` at constant :math:`\bar a` is viable
    toward the upper bound: with :math:`w = v + \bar a T`, either :math:`w \le 0` or
    :math:`w^2 \le 2b(d - T(v + w)/2)`, i.e. :math:`w \le w_{\max} = (-bT + \sqrt{b^2T^2 + 8bd - 4bTv})/2`.

    Any signal :math:`a(t) \le \bar a` then gives a viable state too (§8.4, Lemma 4).
    """
    d, v, b = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (d, v, b)))
    with np.errstate(invalid="ignore"):
        disc = b**2 * T**2 + 8.0 * b * d - 4.0 * b * T * v
        w_max = np.where(disc >= 0, 0.5 * (-b * T + np.sqrt(np.maximum(disc, 0.0))), 0.0)
    w_lim = np.maximum(w_max, 0.0)
    out = (w_lim - v) / T
    out = np.where(np.isinf(d) & (d > 0), np.inf, out)
    return np.where(d < 0, -np.inf, out)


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
) -> AccelerationBox:
    r"""Commands :math:`a^* \in [\ell, u]` (§8.4, Theorem 1): measured state ``(q, dq)``, true state within
    ``(eps_q, eps_v)`` of it, true acceleration within ``eps_a`` of :math:`a^*` over the period, and
    :math:`|a^*| \le` ``a_max`` (the effort-feasible box, §8.5). ``end_margin_v``: the velocity at the end of the
    period is kept that much inside the velocity bounds and the viability curve (the filter passes
    :math:`2\varepsilon_v`, so that the next sample's worst sensor corner is inside again, §8.5).
    ``viable_start``: the true start is known to be inside the bounds and viable for ``b`` with the velocity
    padded by ``end_margin_v`` (what the previous certified period guaranteed, Theorem 2's induction); then no
    limit needs more than braking at ``b`` (position and viability) or than holding the velocity (§8.5, Lemma 7)."""
    q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
    eps_q, eps_v, eps_a = (np.asarray(x, dtype=float) for x in (eps_q, eps_v, eps_a))
    # The limits decrease in q and in dq (upper side), so the worst true start is the corner (q+, dq+).
    qp, vp = q + eps_q, dq + eps_v
    qm, vm = q - eps_q, dq - eps_v
    e_v = np.asarray(end_margin_v, dtype=float)
    with np.errstate(invalid="ignore"):
        pu = position_limit(np.asarray(q_hi) - qp, vp, T)
        # the end velocity kept e_v inside: (dq_hi - vp)/T - e_v/T (still -inf only if the start is outside); on the
        # viability curve the start is read as vp + e_v: then the end velocity plus e_v is viable (§8.5)
        vu = velocity_limit(np.asarray(dq_hi) - vp, T) - e_v / T
        bu = viability_limit(np.asarray(q_hi) - qp, vp + e_v, T, b)
        pl = -position_limit(qm - np.asarray(q_lo), -vm, T)
        vl = -velocity_limit(vm - np.asarray(dq_lo), T) + e_v / T
        bl = -viability_limit(qm - np.asarray(q_lo), -vm + e_v, T, b)
    if viable_start:  # Lemma 7: over the viable set the corner's demand is at most b (or 0 for the velocity)
        b_arr = np.asarray(b, dtype=float)
        pu, bu, vu = np.maximum(pu, -b_arr), np.maximum(bu, -b_arr), np.maximum(vu, 0.0)
        pl, bl, vl = np.minimum(pl, b_arr), np.minimum(bl, b_arr), np.minimum(vl, 0.0)
    a_max = np.asarray(a_max, dtype=float)
    upper = np.minimum(np.minimum(np.minimum(pu, vu), bu) - eps_a, a_max)
    lower = np.maximum(np.maximum(np.maximum(pl, vl), bl) + eps_a, -a_max)
    return AccelerationBox(lower, upper, pu, vu, bu, pl, vl, bl)
