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

from typing import Any

import numpy as np

from ..errors import ConfigError
from .base import FloatArray
from .slotine_li import SlotineLi


class ClampedSlotineLi(SlotineLi):
    """Slotine–Li whose reference is clamped to the position and velocity limits (``k_position`` in 1/s)."""

    name = "clamped"

    def __init__(self, *args: Any, k_position: float = 10.0, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if not (np.isfinite(k_position) and k_position > 0):
            raise ConfigError(f"k_position must be finite and > 0, got {k_position}")
        self.k_position = float(k_position)

    def reference(
        self, q: FloatArray, dq: FloatArray, q_d: FloatArray, dq_d: FloatArray, ddq_d: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        b = self.bounds
        qd = np.clip(q_d, b.q_lower, b.q_upper)
        u = dq_d - self.lam * (q - qd)
        du = ddq_d - self.lam * (dq - dq_d)
        with np.errstate(invalid="ignore"):  # inf * 0 never happens: bounds are finite or ±inf
            pos_hi = self.k_position * (b.q_upper - q)
            pos_lo = self.k_position * (b.q_lower - q)
        hi = np.minimum(b.dq_upper, pos_hi)
        lo = np.maximum(b.dq_lower, pos_lo)
        dq_r = np.clip(u, lo, hi)
        ddq_r = np.where(
            u > hi,
            np.where(pos_hi < b.dq_upper, -self.k_position * dq, 0.0),
            np.where(u < lo, np.where(pos_lo > b.dq_lower, -self.k_position * dq, 0.0), du),
        )
        return dq_r, ddq_r
