r"""Slotine–Li adaptive tracking without any barrier (the seed's "without BF"; theory §4.1).

.. math::
   \tilde q = q - q_d,\quad \dot q_r = \dot q_d - \Lambda\tilde q,\quad
   \ddot q_r = \ddot q_d - \Lambda(\dot q - \dot q_d),\quad s = \dot q - \dot q_r,

   \tau = Y(q, \dot q, \dot q_r, \ddot q_r)\hat\theta - K_D s,\qquad
   \dot{\hat\theta} = \mathrm{proj}(-\Gamma Y^T s)\quad (w = s).

With :math:`V = \tfrac12 s^T M s + \tfrac12\tilde\theta^T\Gamma^{-1}\tilde\theta` and
:math:`\dot M - 2C` skew, :math:`\dot V = -s^T K_D s \le 0`: :math:`s \to 0`, hence
:math:`\tilde q \to 0`. Nothing keeps :math:`q` or :math:`\dot q` inside their bounds.
"""

from __future__ import annotations

from typing import NamedTuple

from ..kernels import columns, jit, put, table
from .base import Controller, FloatArray


class Params(NamedTuple):
    """Per-joint constants of the law: :math:`\\Lambda` and :math:`K_D`."""

    lam: float
    kd: float


C = columns(Params)


@jit
def slotine_li_terms(q, dq, q_d, dq_d, ddq_d, P, out):  # type: ignore[no-untyped-def]
    """Per joint j: the reference, :math:`s`, :math:`\\tau_{fb} = -K_D s`, :math:`w = s`."""
    for j in range(q.shape[0]):
        lam = P[j, C.lam]
        dq_r = dq_d[j] - lam * (q[j] - q_d[j])
        s = dq[j] - dq_r
        put(out, j, dq[j], dq_r, ddq_d[j] - lam * (dq[j] - dq_d[j]), -P[j, C.kd] * s, s)
    return 1.0


class SlotineLi(Controller):
    """Slotine–Li adaptive law, no barrier (bounds are only reported, never enforced)."""

    name = "slotine_li"
    terms = staticmethod(slotine_li_terms)

    def parameters(self) -> FloatArray:
        return table(Params, {"lam": self.lam, "kd": self.kd}, self.robot.nv)
