r"""Slotine–Li adaptive tracking without any barrier (the seed's "without BF").

.. math::
   \tilde q = q - q_d,\quad \dot q_r = \dot q_d - \Lambda\tilde q,\quad
   \ddot q_r = \ddot q_d - \Lambda(\dot q - \dot q_d),\quad s = \dot q - \dot q_r,

   \tau = Y(q, \dot q, \dot q_r, \ddot q_r)\hat\theta - K_D s,\qquad
   \dot{\hat\theta} = \mathrm{proj}(-\Gamma Y^T s).

With :math:`V = \tfrac12 s^T M s + \tfrac12\tilde\theta^T\Gamma^{-1}\tilde\theta` and
:math:`\dot M - 2C` skew, :math:`\dot V = -s^T K_D s \le 0`: :math:`s \to 0`, hence
:math:`\tilde q \to 0`. Nothing keeps :math:`q` or :math:`\dot q` inside their bounds.
"""

from __future__ import annotations

from .base import Controller, FloatArray, LawTerms


class SlotineLi(Controller):
    """Slotine–Li adaptive law, no barrier (bounds are only reported, never enforced)."""

    name = "slotine_li"

    def reference(
        self, q: FloatArray, dq: FloatArray, q_d: FloatArray, dq_d: FloatArray, ddq_d: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """:math:`(\\dot q_r, \\ddot q_r)`."""
        return dq_d - self.lam * (q - q_d), ddq_d - self.lam * (dq - dq_d)

    def law(self, q: FloatArray, dq: FloatArray, q_d: FloatArray, dq_d: FloatArray, ddq_d: FloatArray) -> LawTerms:
        dq_r, ddq_r = self.reference(q, dq, q_d, dq_d, ddq_d)
        s = dq - dq_r
        return LawTerms(self.robot.regressor(q, dq, dq_r, ddq_r), -self.kd * s, s)
