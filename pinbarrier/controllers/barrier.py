r"""The project's recommended law: Slotine–Li on a barrier-coordinate reference, made viable for a
sampled loop with effort limits (derivation and measurements: ``docs/theory.md``, section
"The barrier law"; campaign: ``docs/benchmarks.md``).

1. **Position reference in barrier coordinates.** With :math:`\phi = B(q)` and
   :math:`J = dB^{-1}/d\phi = (q-a)(A-q)/(A-a)` (diagonal),

   .. math::
      \dot\phi_d = \dot q_d / J_d,\quad \ddot\phi_d = \ddot q_d/J_d - \rho_d\dot\phi_d^2,\quad
      e = \phi - \phi_d,\quad \dot\phi_r = \dot\phi_d - \Lambda e,\quad u = J\dot\phi_r,

      \dot u = \rho\,\dot q\,\dot\phi_r + J\ddot\phi_d - \Lambda(\dot q - J\dot\phi_d),

   :math:`\rho = dJ/dq = (A + a - 2q)/(A - a)`. If :math:`\dot q = u` then :math:`\dot e = -\Lambda e`:
   the barrier coordinate error decays and :math:`q` can never reach a bound (:math:`e` finite).

2. **Viable velocity band** :math:`(\ell(q), h(q))`, the velocity interval from which the joint can
   still stop inside its range with a deceleration :math:`a_b` the effort limits allow:

   .. math::
      h = \min\big((1-m_v)\Delta_2,\ \sqrt{2a_b\,(A_m - q)^+}\big),\quad
      \ell = \max\big((1-m_v)\delta_2,\ -\sqrt{2a_b\,(q - a_m)^+}\big),

   with an internal position margin :math:`A_m = A - m_q(A-a)`, :math:`a_m = a + m_q(A-a)` and a
   velocity margin :math:`m_v` that leaves room for the velocity tracking error of the sampled
   loop. :math:`a_b = \beta_b\,\min_q(\tau_{\max} - 1.5|\hat g(q)|)/\max_q \hat M_{jj}(q)` (over
   a fixed sample of configurations): the braking deceleration the effort limit leaves after
   gravity, with a 50 % allowance for the unknown parameters, times ``brake`` :math:`\beta_b`.

3. **Velocity barrier.** :math:`\dot q_r = \sigma(u; \ell, h)`: identity on :math:`[\nu\ell, \nu h]`
   and beyond, toward :math:`h`, :math:`\sigma = h\,(\nu + (1-\nu)\tanh z)`,
   :math:`z = (u - \nu h)/((1-\nu)h)` (:math:`\tanh` is :math:`B^{-1}` of a symmetric interval;
   likewise below). :math:`\sigma` is :math:`C^1`, sign-preserving, and
   :math:`\ell < \dot q_r < h`. Its derivative

   .. math::
      \ddot q_r = \sigma_u\dot u + \sigma_h\dot h + \sigma_\ell\dot\ell,\qquad
      \dot h = -a_b\,\mathrm{clip}(\dot q/h, -1, 1)\ \text{(where the stopping curve is active)},

   is exact while :math:`|\dot q| \le h`; the clip (and a final clip of :math:`\ddot q_r` to
   :math:`\pm a_{\max} = \pm a_b/\beta_b`) keeps the reference acceleration within what the motors
   can give.

4. **Tracking.** :math:`s = \dot q - \dot q_r`,

   .. math::
      \tau = \underbrace{Y(q, \dot q, \dot q_r, \ddot q_r)\hat\theta + \hat d - \hat M\ddot q_r}_{\tau_h}
          + c\,\underbrace{\hat M(q)\,(\ddot q_r - k\,s)}_{\tau_a},\qquad
      \dot{\hat\theta} = \mathrm{proj}(-\Gamma Y^T s),\quad \dot{\hat d} = \mathrm{proj}(-\Gamma_d\, s),

      k = \min\Big(\frac{\kappa}{T},\ \max_j \omega_j \max\big(\tfrac{J_{c,j}}{J_j},
          \tfrac{K_{v,c,j}}{K_{v,j}}\big)^2\Big).

   With :math:`c = 1` this is :math:`Y\hat\theta + \hat d - k\hat M s`.
   :math:`\hat d` is a constant-torque column appended to the regressor (a disturbance estimate,
   :math:`\Gamma_d = \omega_d^2\,m_j`): with
   :math:`V = \tfrac12 s^TMs + \tfrac12\tilde\theta^T\Gamma^{-1}\tilde\theta + \tfrac12\tilde d^T\Gamma_d^{-1}\tilde d`,
   :math:`\dot V = -k\,s^T\hat M s \le 0`. The damping is a scalar times :math:`\hat M`, so the
   sampled damping loop :math:`s_{k+1}\approx(I - Tk M^{-1}\hat M)s_k` has every eigenvalue at
   :math:`1 - kT\,(\approx 1 - \kappa)` whatever the coupling between joints; the schedule
   :math:`\max(\cdot)^2` (growing like :math:`(B')^2` near a bound, :math:`\omega_j` = ``kd`` over the
   joint's effective inertia :math:`m_j`) is what gives :math:`s_\phi = J^{-1}s \in L_2` in
   continuous time.

5. **Effort limits.** :math:`c \in [c_{\min}, 1]` is the largest scale for which the command
   stays within the effort limits on every joint whose holding torque :math:`\tau_h` fits. Only
   the commanded *acceleration* :math:`\hat M(\ddot q_r - ks)` is scaled, so the arm decelerates
   along the same joint-space direction, just more slowly; clipping a coupled command joint by
   joint instead lets one joint's braking accelerate another through :math:`M`'s off-diagonal
   terms (measured: on the 2-link arm from q(0) = (−2.5, −7), q̇(0) = (−10, 3), braking joint 1 at
   its 200 N·m limit drove q̇2 9 rad/s past its bound within 20 ms with the earlier scaling of
   the feedback alone; with this split it stays inside). While :math:`c < 1` the estimates are
   frozen (anti-windup), and the Lyapunov argument is the saturated one, not the one above.
   :meth:`compute` (continuous time) uses the current :math:`\hat d` without updating it;
   :meth:`step` updates both estimates.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..barrier import BarrierTransform
from ..errors import ConfigError
from .base import Controller, FloatArray, LawTerms

_UNLIMITED_ACCEL = 50.0  # rad/s², braking deceleration assumed for a joint without effort limit


class BarrierLaw(Controller):
    """Slotine–Li on a barrier-coordinate reference inside an effort-aware viable velocity band.

    Args (besides :class:`~pinbarrier.controllers.base.Controller`'s; ``bandwidth`` defaults to 100/s here):
        nu: knee of the velocity barrier, fraction of the band where it leaves the identity.
        velocity_margin: :math:`m_v`, fraction of each velocity bound the reference never enters.
        position_margin: :math:`m_q`, fraction of each range kept clear by the stopping curve.
        brake: :math:`\\beta_b`, fraction of the available deceleration the stopping curve uses.
        kappa: damping cap, :math:`kT \\le \\kappa`.
        control_period: the sample period :math:`T` the cap is computed for.
        observer: :math:`\\omega_d` in 1/s of the disturbance estimate (0 disables it).
        disturbance_box: :math:`|\\hat d_j|` is kept below this fraction of the effort limit.
        min_scale: :math:`c_{\\min}`, floor of the acceleration scale (default 0: the holding torque alone).
    """

    name = "barrier"

    def __init__(
        self,
        *args: Any,
        nu: float = 0.9,
        velocity_margin: float = 0.05,
        position_margin: float = 0.002,
        brake: float = 0.5,
        kappa: float = 0.5,
        control_period: float = 1e-3,
        observer: float = 100.0,
        disturbance_box: float = 0.5,
        min_scale: float = 0.0,
        **kwargs: Any,
    ) -> None:
        kwargs.setdefault("bandwidth", 100.0)
        super().__init__(*args, **kwargs)
        for what, value, lo, hi in (
            ("nu (knee of the velocity barrier)", nu, 0.0, 1.0),
            ("velocity_margin", velocity_margin, 0.0, 1.0),
            ("position_margin", position_margin, 0.0, 0.5),
            ("brake", brake, 0.0, 1.0),
            ("kappa (damping cap, as a fraction of 1/T)", kappa, 0.0, 2.0),
            ("disturbance_box", disturbance_box, 0.0, 10.0),
            ("min_scale", min_scale, 0.0, 1.0),
        ):
            if (
                not lo < value < hi
                and not (what == "brake" and value == 1.0)
                and not (what == "min_scale" and value == 0.0)
            ):
                raise ConfigError(f"{what} must be in ({lo}, {hi}), got {value}")
        if not (np.isfinite(control_period) and control_period > 0):
            raise ConfigError(f"control_period must be finite and > 0, got {control_period}")
        if not (np.isfinite(observer) and observer >= 0):
            raise ConfigError(f"observer must be finite and >= 0, got {observer}")
        self.nu, self.kappa, self.control_period = float(nu), float(kappa), float(control_period)
        self.velocity_margin, self.position_margin = float(velocity_margin), float(position_margin)
        self.brake, self.min_scale = float(brake), float(min_scale)
        self.observer, self.disturbance_box = float(observer), float(disturbance_box)
        robot, pos, vel = self.robot, self.bounds.position, self.bounds.velocity
        n = robot.nv
        self._J_c = np.where(pos.bounded, 0.25 * (pos.upper - pos.lower), 1.0)
        self._Kv_c = np.where(vel.bounded, 0.25 * (vel.upper - vel.lower), 1.0)
        self._m = 1.0 / np.abs(robot.inverse_mass_matrix(robot.neutral())).sum(axis=1)
        self._rate = self.kd / self._m  # ω_j, 1/s
        width = np.where(pos.bounded, pos.upper - pos.lower, 0.0)
        self._q_hi = np.where(pos.bounded, pos.upper - self.position_margin * width, np.inf)
        self._q_lo = np.where(pos.bounded, pos.lower + self.position_margin * width, -np.inf)
        self._v_hi = (1.0 - self.velocity_margin) * vel.upper
        self._v_lo = (1.0 - self.velocity_margin) * vel.lower
        self.effort = robot.effort_limit.copy()
        a_avail = self._available_deceleration()
        self.a_brake = self.brake * a_avail
        self.a_max = a_avail
        self._gamma_d = self.observer**2 * self._m
        box = np.where(np.isfinite(self.effort), self.disturbance_box * self.effort, np.inf)
        self._d_box = box
        self.d_hat = np.zeros(n)
        self.scale = 1.0
        """The torque scale :math:`c` of the last evaluation."""

    # ------------------------------------------------------------------ set-up
    def _available_deceleration(self) -> FloatArray:
        """Per joint: :math:`\\min_q(\\tau_{\\max} - 1.5|\\hat g|)/\\max_q \\hat M_{jj}` over a fixed sample of q."""
        robot, pos = self.robot, self.bounds.position
        rng = np.random.default_rng(0)  # fixed: the law must not depend on a global seed
        lo = np.where(pos.bounded, pos.lower, -np.pi)
        up = np.where(pos.bounded, pos.upper, np.pi)
        samples = lo + (up - lo) * rng.random((64, robot.nv))
        g_max = np.zeros(robot.nv)
        m_max = np.zeros(robot.nv)
        for q in samples:
            g_max = np.maximum(g_max, np.abs(robot.gravity(q)))
            m_max = np.maximum(m_max, np.diag(robot.mass_matrix(q)))
        eff = self.effort
        room = np.where(np.isfinite(eff), eff - 1.5 * g_max, np.inf)
        # Never below 20 % of the bare effort limit's deceleration: a joint whose gravity nearly
        # uses its whole limit still gets a (slow) stopping curve rather than none.
        room = np.maximum(room, 0.2 * eff)
        return np.where(np.isfinite(room), room / m_max, _UNLIMITED_ACCEL)

    def reset(self, theta0: ArrayLike | None = None) -> None:
        super().reset(theta0)
        self.d_hat = np.zeros(self.robot.nv)
        self.scale = 1.0

    # ------------------------------------------------------------------ reference
    def reference(
        self, q: FloatArray, dq: FloatArray, q_d: FloatArray, dq_d: FloatArray, ddq_d: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """:math:`(\\dot q_r, \\ddot q_r)` of the barrier reference in the viable band."""
        pos = self.bounds.position
        qb = _just_inside(pos, q)
        J, J_d = pos.dinverse_at(qb), pos.dinverse_at(q_d)
        rho, rho_d = pos.curvature_at(qb), pos.curvature_at(q_d)
        dphi_d = dq_d / J_d
        ddphi_d = ddq_d / J_d - rho_d * dphi_d**2
        dphi_r = dphi_d - self.lam * (pos.forward(qb) - pos.forward(q_d))
        u = J * dphi_r
        du = rho * dq * dphi_r + J * ddphi_d - self.lam * (dq - J * dphi_d)
        hi, dhi = self._band_edge(self._q_hi - q, self._v_hi, dq)
        lo, dlo = self._band_edge(q - self._q_lo, -self._v_lo, -dq)
        # upper side on u, lower side on -u (mirror)
        up_v, up_u, up_h = _soft_cap(u, hi, self.nu)
        lo_v, lo_u, lo_h = _soft_cap(-u, lo, self.nu)
        upper = u > 0
        dq_r = np.where(upper, up_v, -lo_v)
        ddq_r = np.where(upper, up_u * du + up_h * dhi, lo_u * du - lo_h * dlo)
        return dq_r, np.clip(ddq_r, -self.a_max, self.a_max)

    def _band_edge(self, dist: FloatArray, v_cap: FloatArray, toward: FloatArray) -> tuple[FloatArray, FloatArray]:
        """One edge :math:`h` of the viable band (toward a bound at ``dist``) and :math:`\\dot h`."""
        stop = np.sqrt(2.0 * self.a_brake * np.maximum(dist, 0.0))
        active = stop < v_cap
        h = np.where(active, stop, v_cap)
        ratio = np.clip(toward / np.maximum(h, 1e-12), -1.0, 1.0)
        return h, np.where(active, -self.a_brake * ratio, 0.0)

    # ------------------------------------------------------------------ damping and torque
    def damping_rate(self, q: FloatArray, dq: FloatArray) -> float:
        """Scalar :math:`k` of :math:`K = k\\hat M`: barrier-scheduled, capped for the sample period."""
        pos, vel = self.bounds.position, self.bounds.velocity
        J = pos.dinverse_at(_just_inside(pos, q))
        Kv = vel.dinverse_at(_just_inside(vel, dq))
        growth = np.maximum(self._J_c / J, self._Kv_c / Kv) ** 2
        return float(min(self.kappa / self.control_period, float(np.max(self._rate * growth))))

    def _terms(
        self, q: FloatArray, dq: FloatArray, q_d: FloatArray, dq_d: FloatArray, ddq_d: FloatArray, theta: FloatArray
    ) -> tuple[LawTerms, FloatArray, float]:
        dq_r, ddq_r = self.reference(q, dq, q_d, dq_d, ddq_d)
        s = dq - dq_r
        Y = self.robot.regressor(q, dq, dq_r, ddq_r)
        tau_ff = Y @ theta + self.d_hat
        # Split the command into the part that holds the arm (gravity, Coriolis, d̂) and the
        # commanded acceleration M̂(q̈_r - k s); only the latter is scaled into the effort limits,
        # so every joint keeps its share of the braking (per-joint clipping of a coupled command
        # would let one joint's braking accelerate another through M's off-diagonal terms).
        M = self.robot.mass_matrix(q)
        accel = M @ (ddq_r - self.damping_rate(q, dq) * s)
        tau_hold = tau_ff - M @ ddq_r
        c = _torque_scale(tau_hold, accel, self.effort, self.min_scale)
        tau = tau_hold + c * accel
        return LawTerms(Y, tau - Y @ theta, s), tau, c

    def law(self, q: FloatArray, dq: FloatArray, q_d: FloatArray, dq_d: FloatArray, ddq_d: FloatArray) -> LawTerms:
        """Regressor, feedback (:math:`\\hat d - ck\\hat Ms`, scale from the current estimate) and :math:`s`."""
        return self._terms(q, dq, q_d, dq_d, ddq_d, self.theta_hat)[0]

    def compute(
        self,
        q: ArrayLike,
        dq: ArrayLike,
        q_d: ArrayLike,
        dq_d: ArrayLike,
        ddq_d: ArrayLike,
        theta_hat: ArrayLike | None = None,
    ) -> tuple[FloatArray, FloatArray]:
        th = self.theta_hat if theta_hat is None else np.asarray(theta_hat, dtype=float)
        x, v, x_d, v_d, a_d = self._inputs(q, dq, q_d, dq_d, ddq_d)
        terms, tau, c = self._terms(x, v, x_d, v_d, a_d, th)
        self._check_torque(tau, q, dq)
        self.scale = c
        if not self.adapt or c < 1.0:
            return tau, np.zeros_like(th)
        return tau, self._theta_rate(terms, th)

    def step(
        self, q: ArrayLike, dq: ArrayLike, q_d: ArrayLike, dq_d: ArrayLike, ddq_d: ArrayLike, dt: float
    ) -> FloatArray:
        x, v, x_d, v_d, a_d = self._inputs(q, dq, q_d, dq_d, ddq_d)
        terms, tau, c = self._terms(x, v, x_d, v_d, a_d, self.theta_hat)
        self._check_torque(tau, q, dq)
        self.scale = c
        if self.adapt and c >= 1.0:  # anti-windup: no learning while the command is being scaled down
            self._advance_theta(terms, dt)
            if self.observer > 0:
                self.d_hat = np.clip(self.d_hat - dt * self._gamma_d * terms.adapt_signal, -self._d_box, self._d_box)
        return tau


def _soft_cap(u: FloatArray, h: FloatArray, nu: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    r""":math:`(\sigma, \partial\sigma/\partial u, \partial\sigma/\partial h)` of the upper side: identity up to
    :math:`\nu h`, then :math:`h(\nu + (1-\nu)\tanh z)`; :math:`\sigma \to 0` as :math:`h \to 0`."""
    hs = np.maximum(h, 1e-12)
    w = (1.0 - nu) * hs
    above = u > nu * hs
    with np.errstate(over="ignore", invalid="ignore"):
        z = np.where(above, (u - nu * hs) / w, 0.0)
        t = np.tanh(z)
        sig = np.where(above, hs * (nu + (1.0 - nu) * t), u)
        d_u = np.where(above, 1.0 - t * t, 1.0)
        d_h = np.where(above, nu + (1.0 - nu) * t - (1.0 - t * t) * u / hs, 0.0)
    d_h = np.where(np.isfinite(h), d_h, 0.0)
    return sig, d_u, d_h


def _torque_scale(tau_ff: FloatArray, tau_fb: FloatArray, limit: FloatArray, c_min: float) -> float:
    """Largest :math:`c \\le 1` with :math:`|\\tau_{h} + c\\,\\tau_{a}| \\le \\tau_{\\max}` on every joint whose
    holding torque :math:`\\tau_h` (``tau_ff``) fits (at least ``c_min``); :math:`\\tau_a` is ``tau_fb``."""
    fits = np.abs(tau_ff) < limit
    push = fits & (np.abs(tau_fb) > 0) & (np.abs(tau_ff + tau_fb) > limit)
    if not push.any():
        return 1.0
    room = (limit[push] - np.sign(tau_fb[push]) * tau_ff[push]) / np.abs(tau_fb[push])
    return float(np.clip(room.min(), c_min, 1.0))


def _just_inside(tr: BarrierTransform, x: FloatArray) -> FloatArray:
    """``x`` clipped a hair inside its interval: a measurement at or past a bound (sensor noise)
    is read as just inside, where :math:`J \\approx 0`, so the reference asks to stop, the safe answer."""
    eps = 1e-9 * np.where(tr.bounded, tr.upper - tr.lower, 1.0)
    return np.where(tr.bounded, np.clip(x, tr.lower + eps, tr.upper - eps), x)
