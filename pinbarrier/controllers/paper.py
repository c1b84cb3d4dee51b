r"""The seed's law exactly as printed (eqs. 37–43), kept as the reference.

Transformed state (eq. 22): :math:`\phi_1 = B(q; \delta_1, \Delta_1)`, :math:`\phi_2 = B(\dot q;
\delta_2, \Delta_2)`, desired :math:`\phi_1^d = B(q_d)`, :math:`\phi_2^d = B(\dot q_d)`,
:math:`\dot\phi_2^d = B'(\dot q_d)\ddot q_d`. Reading of :math:`\mathcal K`: the chapter defines
:math:`\mathcal K_{i,j} = (\partial x_{i,j}/\partial\varphi_{i,j})^{-1} = B'(x_{i,j})` in
(24)–(27) but :math:`\partial B^{-1}/\partial\varphi` in (33); we take (24)–(27), the only reading
for which :math:`M\mathcal K_2^{-1}\dot\phi_2 = M\ddot q` in (30). Then, as printed,

.. math::
   a = \dot\phi_2^d - \Lambda\tilde\phi_2,\quad v = \phi_2^d - \Lambda\tilde\phi_1,\quad
   r = \tilde\phi_2 + \Lambda\tilde\phi_1 \qquad (38\text{–}40)

   \tau = Y(q, \dot q, \mathcal K_1^{-1}v, \mathcal K_2^{-1}a)\hat\theta - \beta\mathcal K_2 r,
   \qquad \dot{\hat\theta} = \mathrm{proj}(-\Gamma Y^T\mathcal K_2 r) \qquad (41, 43)

Known defects (measured, see ``docs/theory.md``): (30) writes :math:`C\mathcal K_1^{-1}\phi_2`
where :math:`C\dot q = C B^{-1}(\phi_2)` belongs, and (38) uses :math:`\tilde\phi_2` where the
derivative of :math:`\tilde\phi_1` belongs, so even with exact :math:`\theta` a steady error
remains; the feedback :math:`\beta\mathcal K_2 r` grows like :math:`(B')^2` near a bound, so a
sampled loop goes non-finite. The state must be strictly inside the bounds: outside, :math:`B` is
undefined and :meth:`~Controller.step` raises :class:`~pinbarrier.errors.NonFiniteError`.
"""

from __future__ import annotations

import numpy as np

from ..errors import NonFiniteError
from .base import Controller, FloatArray, LawTerms


class PaperLaw(Controller):
    """Seed eqs. (37)–(43) as printed, on the bounds' barrier transforms."""

    name = "paper"

    def coordinate_gains(self, q: FloatArray, dq: FloatArray) -> tuple[FloatArray, FloatArray]:
        """:math:`(\\mathcal K_1, \\mathcal K_2)`, here :math:`B'(x)` (eqs. 24-27)."""
        return self.bounds.position.dforward(q), self.bounds.velocity.dforward(dq)

    def law(self, q: FloatArray, dq: FloatArray, q_d: FloatArray, dq_d: FloatArray, ddq_d: FloatArray) -> LawTerms:
        pos, vel = self.bounds.position, self.bounds.velocity
        for kind, x, tr in (("position", q, pos), ("velocity", dq, vel)):
            inside = tr.contains(x)
            if not inside.all():
                i = int(np.flatnonzero(~inside)[0])
                raise NonFiniteError(
                    f"{self.name}: joint {self.robot.joint_names[i]!r} {kind} {x[i]:.6g} is outside "
                    f"({tr.lower[i]:.6g}, {tr.upper[i]:.6g}); the barrier transform is undefined there"
                )
        phi1, phi2 = pos.forward(q), vel.forward(dq)
        phi1_d, phi2_d = pos.forward(q_d), vel.forward(dq_d)
        K1, K2 = self.coordinate_gains(q, dq)
        dphi2_d = vel.dforward(dq_d) * ddq_d
        e1, e2 = phi1 - phi1_d, phi2 - phi2_d
        a = dphi2_d - self.lam * e2
        v = phi2_d - self.lam * e1
        r = e2 + self.lam * e1
        Y = self.robot.regressor(q, dq, v / K1, a / K2)
        return LawTerms(Y, -self.kd * K2 * r, K2 * r)
