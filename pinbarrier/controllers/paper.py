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

``reading="eq33"`` takes the chapter's other reading, :math:`\mathcal K = \partial B^{-1}/\partial\varphi = J`
(for the sensitivity study, :class:`pinbarrier.seed.PaperLawEq33`).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ConfigError
from ..kernels import columns, jit, logit, put, table
from .base import Controller, FloatArray


class Params(NamedTuple):
    """Per-joint constants: each interval (a, A) of the transform, its width A - a and offset
    :math:`\\mu` (theory §1; ``bounded`` = 0 for the identity), :math:`\\Lambda`, :math:`\\beta`."""

    pos_bounded: float
    pos_lo: float
    pos_up: float
    pos_mu: float
    pos_width: float
    vel_bounded: float
    vel_lo: float
    vel_up: float
    vel_mu: float
    vel_width: float
    lam: float
    kd: float
    k_is_j: float
    """1: read :math:`\\mathcal K` as :math:`J = dB^{-1}/d\\varphi` (eq. 33), 0: as :math:`B'` (eqs. 24-27)."""


C = columns(Params)


@jit
def paper_terms(q, dq, q_d, dq_d, ddq_d, P, out):  # type: ignore[no-untyped-def]
    """Seed eqs. (37)-(43) per joint; NaN if a state is outside its interval (B undefined there)."""
    for j in range(q.shape[0]):
        x, v, xd, vd, ad = q[j], dq[j], q_d[j], dq_d[j], ddq_d[j]
        if P[j, C.pos_bounded] > 0.0:
            lo, up, mu, wd = P[j, C.pos_lo], P[j, C.pos_up], P[j, C.pos_mu], P[j, C.pos_width]
            if not (lo < x and x < up):
                return math.nan
            phi1, phi1_d = logit(x, lo, up, mu), logit(xd, lo, up, mu)  # eq. (22)
            K1 = (x - lo) * (up - x) / wd if P[j, C.k_is_j] > 0.0 else wd / ((x - lo) * (up - x))
        else:
            phi1, phi1_d, K1 = x, xd, 1.0
        if P[j, C.vel_bounded] > 0.0:
            lo, up, mu, wd = P[j, C.vel_lo], P[j, C.vel_up], P[j, C.vel_mu], P[j, C.vel_width]
            if not (lo < v and v < up):
                return math.nan
            phi2, phi2_d = logit(v, lo, up, mu), logit(vd, lo, up, mu)
            K2 = (v - lo) * (up - v) / wd if P[j, C.k_is_j] > 0.0 else wd / ((v - lo) * (up - v))
            dphi2_d = wd / ((vd - lo) * (up - vd)) * ad  # B'(dq_d) ddq_d
        else:
            phi2, phi2_d, K2, dphi2_d = v, vd, 1.0, ad
        e1, e2 = phi1 - phi1_d, phi2 - phi2_d
        a = dphi2_d - P[j, C.lam] * e2  # eq. (38)
        dq_r = (phi2_d - P[j, C.lam] * e1) / K1  # K1^-1 v, eq. (39)
        r = e2 + P[j, C.lam] * e1  # eq. (40)
        put(out, j, v, dq_r, a / K2, -P[j, C.kd] * K2 * r, K2 * r)  # tau_fb of eq. (41), w of eq. (43)
    return 1.0


class PaperLaw(Controller):
    """Seed eqs. (37)–(43) as printed, on the bounds' barrier transforms.

    Args (besides :class:`~pinbarrier.controllers.base.Controller`'s):
        reading: ``"eq24"`` (default, :math:`\\mathcal K = B'`) or ``"eq33"`` (:math:`\\mathcal K = J`).
    """

    name = "paper"
    terms = staticmethod(paper_terms)

    def __init__(self, *args: Any, reading: str = "eq24", **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if reading not in ("eq24", "eq33"):
            raise ConfigError(f"reading must be 'eq24' (K = B') or 'eq33' (K = dB^-1/dphi), got {reading!r}")
        self.reading = reading

    def parameters(self) -> FloatArray:
        pos, vel = self.bounds.position, self.bounds.velocity
        values: dict[str, ArrayLike] = {"lam": self.lam, "kd": self.kd, "k_is_j": float(self.reading == "eq33")}
        for key, tr in (("pos", pos), ("vel", vel)):
            values |= {f"{key}_bounded": tr.bounded, f"{key}_lo": tr.safe_lower, f"{key}_up": tr.safe_upper}
            values |= {f"{key}_mu": tr.mu, f"{key}_width": tr.width}
        return table(Params, values, self.robot.nv)

    def coordinate_gains(self, q: FloatArray, dq: FloatArray) -> tuple[FloatArray, FloatArray]:
        """:math:`(\\mathcal K_1, \\mathcal K_2)` in the law's reading."""
        pos, vel = self.bounds.position, self.bounds.velocity
        if self.reading == "eq33":
            return pos.dinverse_at(q), vel.dinverse_at(dq)
        return pos.dforward(q), vel.dforward(dq)

    def _describe_outside(self, q: FloatArray, dq: FloatArray) -> str:
        for kind, x, tr in (("position", q, self.bounds.position), ("velocity", dq, self.bounds.velocity)):
            inside = tr.contains(x)
            if not inside.all():
                i = int(np.flatnonzero(~inside)[0])
                return (
                    f"joint {self.robot.joint_names[i]!r} {kind} {x[i]:.6g} is outside "
                    f"({tr.lower[i]:.6g}, {tr.upper[i]:.6g}); the barrier transform is undefined there"
                )
        return "the state is outside the barrier intervals"
