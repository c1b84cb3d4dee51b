r"""The project's recommended law: Slotine–Li whose reference lives in barrier coordinates.

Position. With :math:`\phi = B(q)` and :math:`J = dB^{-1}/d\phi = (q-a)(A-q)/(A-a)` (diagonal),
the reference velocity is built in :math:`\phi`-coordinates and mapped back,

.. math::
   \dot\phi_d = \dot q_d / J_d,\quad \ddot\phi_d = \ddot q_d/J_d - \rho_d\dot\phi_d^2,\quad
   e = \phi - \phi_d,\quad \dot\phi_r = \dot\phi_d - \Lambda e,\quad u = J\dot\phi_r,

   \dot u = \rho\,\dot q\,\dot\phi_r + J\ddot\phi_d - \Lambda(\dot q - J\dot\phi_d),

where :math:`\rho = dJ/dq = (A + a - 2q)/(A - a) \in (-1, 1)`. Every factor is bounded for
:math:`q_d` strictly inside; nothing multiplies by :math:`B' = 1/J` (the seed's law does, which is
what blows up at 1 kHz). As :math:`q \to A`, :math:`u \to 0^-` like :math:`(A - q)\ln(A - q)`:
the reference velocity toward a bound vanishes at the bound.

Velocity. The reference is passed through a velocity barrier :math:`\dot q_r = \sigma(u)` that
is the identity on :math:`[\nu\delta_2, \nu\Delta_2]` (``nu``, default 0.9) and, beyond, the
barrier inverse of the outer band with unit slope where it joins,
:math:`\sigma(u) = c + w\tanh((u - c)/w)` with :math:`c = \nu\Delta_2`, :math:`w = (1-\nu)\Delta_2`
(:math:`\tanh` is :math:`B^{-1}` of a symmetric interval), and likewise below. So
:math:`\delta_2 < \dot q_r < \Delta_2` always, :math:`\sigma` is :math:`C^1`, and
:math:`\ddot q_r = \sigma'(u)\dot u`.

Tracking. :math:`s = \dot q - \dot q_r`,

.. math::
   \tau = Y(q, \dot q, \dot q_r, \ddot q_r)\hat\theta - K(q, \dot q)\,s, \qquad
   \dot{\hat\theta} = \mathrm{proj}(-\Gamma Y^T s),

   K_j = \min\Big(k_D \max\big(\tfrac{J_c}{J}, \tfrac{K_{v,c}}{K_v(\dot q)}\big)^2,\
        \frac{\kappa}{T\sum_i |(\hat M^{-1})_{ji}|}\Big)
   \quad\text{(diagonal)},

with :math:`J_c = (A - a)/4` and :math:`K_{v,c}` the largest values of :math:`J` and of the velocity
barrier's :math:`K_v`. This is Slotine–Li written in barrier coordinates: with
:math:`s_\phi = J^{-1}s` and :math:`K_\phi = k_D J_c^2`, the uncapped damping is
:math:`J^{-1}K_\phi J^{-1}`, and :math:`V = \tfrac12 s^T M s + \tfrac12\tilde\theta^T\Gamma^{-1}\tilde\theta`
gives :math:`\dot V = -s_\phi^T K_\phi s_\phi`, so :math:`s_\phi \in L_2` and, from
:math:`\dot e = -\Lambda e + s_\phi` (unsaturated :math:`\sigma`), :math:`e = \phi - \phi_d` is bounded:
:math:`q` never reaches a bound in continuous time, for any parameter error. The damping grows
like :math:`(B')^2` near a bound, which a sampled loop cannot follow, so it is capped (``kappa``,
default 0.5): by Gershgorin the eigenvalues of :math:`TK\hat M^{-1}` (real, as it is similar to a
symmetric positive matrix) are then at most :math:`\kappa`, and the sampled damping loop
:math:`s_{k+1} \approx (I - TM^{-1}K)s_k` stays stable and unoscillating for :math:`\kappa < 1`. Where the cap is active the guarantee becomes
the practical one measured by the safety campaign (``docs/benchmarks.md``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..barrier import BarrierTransform
from ..errors import ConfigError
from .base import Controller, FloatArray, LawTerms


class BarrierLaw(Controller):
    """Slotine–Li on barrier-coordinate references (position and velocity barriers)."""

    name = "barrier"

    def __init__(
        self, *args: Any, nu: float = 0.9, kappa: float = 0.5, control_period: float = 1e-3, **kwargs: Any
    ) -> None:
        super().__init__(*args, **kwargs)
        if not 0.0 < nu < 1.0:
            raise ConfigError(
                f"nu (fraction of the velocity bound where the velocity barrier starts) must be in (0, 1), got {nu}"
            )
        if not 0.0 < kappa < 2.0:
            raise ConfigError(f"kappa (damping cap, as a fraction of M/T) must be in (0, 2), got {kappa}")
        if not control_period > 0:
            raise ConfigError(f"control_period must be > 0, got {control_period}")
        self.nu, self.kappa, self.control_period = float(nu), float(kappa), float(control_period)
        pos, vel = self.bounds.position, self.bounds.velocity
        self._J_c = np.where(pos.bounded, 0.25 * (pos.upper - pos.lower), 1.0)
        self._Kv_c = np.where(vel.bounded, 0.25 * (vel.upper - vel.lower), 1.0)

    def reference(
        self, q: FloatArray, dq: FloatArray, q_d: FloatArray, dq_d: FloatArray, ddq_d: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """:math:`(\\dot q_r, \\ddot q_r)` of the barrier reference."""
        pos = self.bounds.position
        qb = _just_inside(pos, q)
        J, J_d = pos.dinverse_at(qb), pos.dinverse_at(q_d)
        rho, rho_d = pos.curvature_at(qb), pos.curvature_at(q_d)
        dphi_d = dq_d / J_d
        ddphi_d = ddq_d / J_d - rho_d * dphi_d**2
        dphi_r = dphi_d - self.lam * (pos.forward(qb) - pos.forward(q_d))
        u = J * dphi_r
        du = rho * dq * dphi_r + J * ddphi_d - self.lam * (dq - J * dphi_d)
        dq_r, slope = self._velocity_barrier(u)
        return dq_r, slope * du

    def _velocity_barrier(self, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        r""":math:`(\sigma(u), \sigma'(u))`."""
        vel = self.bounds.velocity
        lo, up = self.nu * vel.lower, self.nu * vel.upper
        w_up, w_lo = (1.0 - self.nu) * vel.upper, (1.0 - self.nu) * -vel.lower
        above, below = u > up, u < lo
        t_up = np.tanh((u - up) / w_up) if above.any() else 0.0
        t_lo = np.tanh((u - lo) / w_lo) if below.any() else 0.0
        out = np.where(above, up + w_up * t_up, np.where(below, lo + w_lo * t_lo, u))
        slope = np.where(above, 1.0 - t_up**2, np.where(below, 1.0 - t_lo**2, 1.0))
        return out, slope

    def damping(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        """Diagonal of :math:`K(q, \\dot q)`: barrier-scheduled, capped for the sample period."""
        pos, vel = self.bounds.position, self.bounds.velocity
        J = pos.dinverse_at(_just_inside(pos, q))
        Kv = vel.dinverse_at(_just_inside(vel, dq))
        growth = np.maximum(self._J_c / J, self._Kv_c / Kv) ** 2
        cap = self.kappa / (self.control_period * np.abs(self.robot.inverse_mass_matrix(q)).sum(axis=1))
        return np.minimum(self.kd * growth, cap)

    def law(self, q: FloatArray, dq: FloatArray, q_d: FloatArray, dq_d: FloatArray, ddq_d: FloatArray) -> LawTerms:
        dq_r, ddq_r = self.reference(q, dq, q_d, dq_d, ddq_d)
        s = dq - dq_r
        return LawTerms(self.robot.regressor(q, dq, dq_r, ddq_r), -self.damping(q, dq) * s, s)


def _just_inside(tr: BarrierTransform, x: FloatArray) -> FloatArray:
    """``x`` clipped a hair inside its interval: a measurement at or past a bound (sensor noise)
    is read as just inside, where :math:`J \\approx 0`, so the reference asks to stop, the safe answer."""
    eps = 1e-9 * np.where(tr.bounded, tr.upper - tr.lower, 1.0)
    return np.where(tr.bounded, np.clip(x, tr.lower + eps, tr.upper - eps), x)
