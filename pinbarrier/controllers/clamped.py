r"""Slotine–Li with its reference clamped to the joint limits: what a ros_control / ros2_control
``joint_limits`` user would build (the baseline "clamped").

The joint-limits interfaces clamp the *command* to the limits from the current state: the
position reference to the range, the velocity reference to the velocity limit, and, as the soft
limits of ``joint_limits_interface`` do, to a position-dependent band
:math:`k_p(a - q) \le \dot q_r \le k_p(A - q)` that drives the joint back inside near a limit.
Applied to the Slotine–Li reference,

.. math::
   \bar q_d = \mathrm{clip}(q_d, a, A),\quad
   u = \dot q_d - \Lambda(q - \bar q_d),\quad
   \dot q_r = \mathrm{clip}\big(u,\ \max(\delta_2, k_p(a - q)),\ \min(\Delta_2, k_p(A - q))\big),

   \ddot q_r = \ddot q_d - \Lambda(\dot q - \dot q_d)\ \text{where } u \text{ is not clipped},\quad
   -k_p\dot q \ \text{on an active position band},\quad 0 \ \text{on an active velocity clamp},

with the Slotine–Li torque and adaptation on :math:`s = \dot q - \dot q_r`. Nothing accounts for
the tracking error or the effort limits, so the state can still cross; the campaign measures how
often.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ConfigError
from ..kernels import columns, jit, put, table
from .base import Controller, FloatArray


class Params(NamedTuple):
    """Per-joint constants: the bounds (±inf where unbounded), :math:`\\Lambda`, :math:`K_D`, :math:`k_p`."""

    q_lower: float
    q_upper: float
    dq_lower: float
    dq_upper: float
    lam: float
    kd: float
    k_position: float


C = columns(Params)


@jit
def clamped_terms(q, dq, q_d, dq_d, ddq_d, P, out):  # type: ignore[no-untyped-def]
    """Per joint: the clamped Slotine–Li reference, :math:`\\tau_{fb} = -K_D s`, :math:`w = s`."""
    for j in range(q.shape[0]):
        x, v, lam, kp = q[j], dq[j], P[j, C.lam], P[j, C.k_position]
        a, A, vlo, vup = P[j, C.q_lower], P[j, C.q_upper], P[j, C.dq_lower], P[j, C.dq_upper]
        qd = min(max(q_d[j], a), A)
        u = dq_d[j] - lam * (x - qd)
        du = ddq_d[j] - lam * (v - dq_d[j])
        pos_hi = kp * (A - x)  # +inf on an unbounded joint
        pos_lo = kp * (a - x)
        hi = min(vup, pos_hi)
        lo = max(vlo, pos_lo)
        dq_r = min(max(u, lo), hi)
        if u > hi:
            ddq_r = -kp * v if pos_hi < vup else 0.0
        elif u < lo:
            ddq_r = -kp * v if pos_lo > vlo else 0.0
        else:
            ddq_r = du
        s = v - dq_r
        put(out, j, v, dq_r, ddq_r, -P[j, C.kd] * s, s)
    return 0.0


class ClampedSlotineLi(Controller):
    """Slotine–Li whose reference is clamped to the position and velocity limits (``k_position`` in 1/s)."""

    name = "clamped"
    terms = staticmethod(clamped_terms)

    def __init__(self, *args: Any, k_position: float = 10.0, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if not (np.isfinite(k_position) and k_position > 0):
            raise ConfigError(f"k_position must be finite and > 0, got {k_position}")
        self.k_position = float(k_position)

    def parameters(self) -> FloatArray:
        b = self.bounds
        values: dict[str, ArrayLike] = {
            "q_lower": b.q_lower,
            "q_upper": b.q_upper,
            "dq_lower": b.dq_lower,
            "dq_upper": b.dq_upper,
        }
        values |= {"lam": self.lam, "kd": self.kd, "k_position": self.k_position}
        return table(Params, values, self.robot.nv)
