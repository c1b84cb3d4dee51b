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
          + \eta\,\underbrace{\hat M(q)\,(\ddot q_r - k\,s)}_{\tau_a},\qquad
      \dot{\hat\theta} = \mathrm{proj}(-\Gamma Y^T s),\quad \dot{\hat d} = \mathrm{proj}(-\Gamma_d\, s),

      k = \min\Big(\frac{\kappa}{T},\ \max_j \omega_j \max\big(\tfrac{J_{c,j}}{J_j},
          \tfrac{K_{v,c,j}}{K_{v,j}}\big)^2\Big).

   With :math:`\eta = 1` this is :math:`Y\hat\theta + \hat d - k\hat M s` (the adaptation signal is :math:`w = s`).
   :math:`\hat d` is a constant-torque column appended to the regressor (a disturbance estimate,
   :math:`\Gamma_d = \omega_d^2\,m_j`): with
   :math:`V = \tfrac12 s^TMs + \tfrac12\tilde\theta^T\Gamma^{-1}\tilde\theta + \tfrac12\tilde d^T\Gamma_d^{-1}\tilde d`,
   :math:`\dot V = -k\,s^T\hat M s \le 0`. The damping is a scalar times :math:`\hat M`, so the
   sampled damping loop :math:`s_{k+1}\approx(I - Tk M^{-1}\hat M)s_k` has every eigenvalue at
   :math:`1 - kT\,(\approx 1 - \kappa)` whatever the coupling between joints; the schedule
   :math:`\max(\cdot)^2` (growing like :math:`(B')^2` near a bound, :math:`\omega_j` = ``kd`` over the
   joint's effective inertia :math:`m_j`) is what gives :math:`s_\phi = J^{-1}s \in L_2` in
   continuous time.

5. **Effort limits.** :math:`\eta \in [\eta_{\min}, 1]` is the largest scale for which the command
   stays within the effort limits on every joint whose holding torque :math:`\tau_h` fits. Only
   the commanded *acceleration* :math:`\hat M(\ddot q_r - ks)` is scaled, so the arm decelerates
   along the same joint-space direction, just more slowly; clipping a coupled command joint by
   joint instead lets one joint's braking accelerate another through :math:`M`'s off-diagonal
   terms (measured: on the 2-link arm from q(0) = (−2.5, −7), q̇(0) = (−10, 3), braking joint 1 at
   its 200 N·m limit drove q̇2 9 rad/s past its bound within 20 ms with the earlier scaling of
   the feedback alone; with this split it stays inside). While :math:`\eta < 1` the estimates are
   frozen (anti-windup), and the Lyapunov argument is the saturated one, not the one above.
   :meth:`compute` (continuous time) uses the current :math:`\hat d` without updating it;
   :meth:`step` updates both estimates.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from .. import kernels
from ..errors import ConfigError
from ..kernels import DDQ_R, W, columns, jit, logit, put, table
from .base import Controller, FloatArray

_UNLIMITED_ACCEL = 50.0  # rad/s², braking deceleration assumed for a joint without effort limit


class Params(NamedTuple):
    """Per-joint constants (theory §4.3): the position and velocity intervals, the readings of q
    and dq a hair inside them, :math:`\\Lambda`, the band's caps and braking, the damping schedule."""

    pos_bounded: float
    pos_lo: float
    pos_up: float
    pos_width: float
    pos_mu: float
    q_in_lo: float
    q_in_up: float
    vel_bounded: float
    vel_lo: float
    vel_up: float
    vel_width: float
    dq_in_lo: float
    dq_in_up: float
    lam: float
    q_hi: float
    """:math:`A_m`, the upper end the stopping curve aims at."""
    q_lo: float
    v_hi: float
    """:math:`(1 - m_v)\\Delta_2`."""
    neg_v_lo: float
    """:math:`-(1 - m_v)\\delta_2`."""
    a_brake: float
    a_max: float
    J_c: float
    Kv_c: float
    omega: float
    """:math:`\\omega_j` of the damping schedule."""
    nu: float
    """:math:`\\nu`, the knee of the velocity barrier (one value for every joint)."""


C = columns(Params)


@jit
def band_edge(dist, v_cap, toward, a_brake):  # type: ignore[no-untyped-def]
    """One edge :math:`h` of the viable band toward a bound at ``dist``, and :math:`\\dot h`."""
    stop = math.sqrt(2.0 * a_brake * max(dist, 0.0))
    if stop < v_cap:
        return stop, -a_brake * min(max(toward / max(stop, 1e-12), -1.0), 1.0)
    return v_cap, 0.0


@jit
def soft_cap(u, h, nu):  # type: ignore[no-untyped-def]
    """:math:`(\\sigma, \\partial\\sigma/\\partial u, \\partial\\sigma/\\partial h)` of the upper side: identity
    up to :math:`\\nu h`, then :math:`h(\\nu + (1-\\nu)\\tanh z)`; :math:`\\sigma \\to 0` as :math:`h \\to 0`."""
    hs = max(h, 1e-12)
    if not u > nu * hs:
        return u, 1.0, 0.0
    t = math.tanh((u - nu * hs) / ((1.0 - nu) * hs))
    d_h = nu + (1.0 - nu) * t - (1.0 - t * t) * u / hs if math.isfinite(h) else 0.0
    return hs * (nu + (1.0 - nu) * t), 1.0 - t * t, d_h


@jit
def barrier_terms(q, dq, q_d, dq_d, ddq_d, P, out):  # type: ignore[no-untyped-def]
    """Per joint: the barrier-coordinate reference (1), band (2) and velocity barrier (3) into
    ``out``, :math:`w = s`; returns the uncapped damping rate :math:`\\max_j \\omega_j g_j^2` (4)."""
    k = -math.inf
    for j in range(q.shape[0]):
        x, v, xd, vd, ad = q[j], dq[j], q_d[j], dq_d[j], ddq_d[j]
        lam = P[j, C.lam]
        # 1. position reference in barrier coordinates (q read just inside its interval)
        if P[j, C.pos_bounded] > 0.0:
            lo, up, wd, mu = P[j, C.pos_lo], P[j, C.pos_up], P[j, C.pos_width], P[j, C.pos_mu]
            xb = min(max(x, P[j, C.q_in_lo]), P[j, C.q_in_up])
            J, J_d = (xb - lo) * (up - xb) / wd, (xd - lo) * (up - xd) / wd
            rho, rho_d = (up + lo - 2.0 * xb) / wd, (up + lo - 2.0 * xd) / wd
            e = logit(xb, lo, up, mu) - logit(xd, lo, up, mu)
        else:
            J, J_d, rho, rho_d, e = 1.0, 1.0, 0.0, 0.0, x - xd
        dphi_d = vd / J_d
        ddphi_d = ad / J_d - rho_d * (dphi_d * dphi_d)
        dphi_r = dphi_d - lam * e
        u = J * dphi_r
        du = rho * v * dphi_r + J * ddphi_d - lam * (v - J * dphi_d)
        # 2-3. viable band edge and soft cap on the side u points to
        nu = P[j, C.nu]
        if u > 0:
            h, dh = band_edge(P[j, C.q_hi] - x, P[j, C.v_hi], v, P[j, C.a_brake])
            dq_r, d_u, d_h = soft_cap(u, h, nu)
            ddq_r = d_u * du + d_h * dh
        else:
            h, dh = band_edge(x - P[j, C.q_lo], P[j, C.neg_v_lo], -v, P[j, C.a_brake])
            dq_r, d_u, d_h = soft_cap(-u, h, nu)
            dq_r = -dq_r
            ddq_r = d_u * du - d_h * dh
        a_max = P[j, C.a_max]
        ddq_r = min(max(ddq_r, -a_max), a_max)
        # 4. damping schedule: omega_j max(J_c/J, K_vc/K_v)^2
        if P[j, C.vel_bounded] > 0.0:
            vb = min(max(v, P[j, C.dq_in_lo]), P[j, C.dq_in_up])
            Kv = (vb - P[j, C.vel_lo]) * (P[j, C.vel_up] - vb) / P[j, C.vel_width]
        else:
            Kv = 1.0
        g = max(P[j, C.J_c] / J, P[j, C.Kv_c] / Kv)
        k = max(k, P[j, C.omega] * (g * g))
        put(out, j, v, dq_r, ddq_r, 0.0, v - dq_r)  # tau_fb: the torque stage (5) builds it from M̂
    return k


@jit
def torque_scale(tau_h, tau_a, limit, eta_min):  # type: ignore[no-untyped-def]
    """Largest :math:`\\eta \\le 1` with :math:`|\\tau_h + \\eta\\tau_a| \\le \\tau_{\\max}` on every joint whose
    holding torque fits (at least ``eta_min``)."""
    room = math.inf
    for j in range(tau_h.shape[0]):
        ff, fb, lim = tau_h[j], tau_a[j], limit[j]
        if abs(ff) < lim and abs(fb) > 0.0 and abs(ff + fb) > lim:
            room = min(room, (lim - math.copysign(1.0, fb) * ff) / abs(fb))
    return 1.0 if room == math.inf else min(max(room, eta_min), 1.0)


@jit
def scaled_torque(tau_ff, M, s, ddq_r, k, limit, eta_min, out):  # type: ignore[no-untyped-def]
    """(5) ``out`` = :math:`\\tau_h + \\eta\\tau_a` with :math:`\\tau_h = \\tau_{ff} - \\hat M\\ddot q_r`,
    :math:`\\tau_a = \\hat M(\\ddot q_r - ks)`; returns :math:`\\eta`, NaN if the torque is not finite."""
    n = tau_ff.shape[0]
    hold = np.empty(n)
    acc = np.empty(n)
    for j in range(n):
        Ma, Ms = 0.0, 0.0
        for i in range(n):
            Ma += M[j, i] * ddq_r[i]
            Ms += M[j, i] * s[i]
        hold[j] = tau_ff[j] - Ma
        acc[j] = Ma - k * Ms
    eta = torque_scale(hold, acc, limit, eta_min)
    for j in range(n):
        out[j] = hold[j] + eta * acc[j]
        if not math.isfinite(out[j]):
            return math.nan
    return eta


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
        min_scale: :math:`\\eta_{\\min}`, floor of the acceleration scale (default 0: the holding torque alone).
    """

    name = "barrier"
    terms = staticmethod(barrier_terms)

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
        self.J_c = np.where(pos.bounded, 0.25 * (pos.upper - pos.lower), 1.0)
        self.Kv_c = np.where(vel.bounded, 0.25 * (vel.upper - vel.lower), 1.0)
        self.m = 1.0 / np.abs(robot.inverse_mass_matrix(robot.neutral())).sum(axis=1)
        """:math:`m_j`, each joint's effective inertia at the middle of the range."""
        self.omega = self.kd / self.m  # ω_j, 1/s
        width = np.where(pos.bounded, pos.upper - pos.lower, 0.0)
        self.q_hi = np.where(pos.bounded, pos.upper - self.position_margin * width, np.inf)
        self.q_lo = np.where(pos.bounded, pos.lower + self.position_margin * width, -np.inf)
        self.v_hi = (1.0 - self.velocity_margin) * vel.upper
        self.v_lo = (1.0 - self.velocity_margin) * vel.lower
        self.effort = np.ascontiguousarray(robot.effort_limit, dtype=float)
        a_avail = self._available_deceleration()
        self.a_brake = self.brake * a_avail
        self.a_max = a_avail
        self.gamma_d = self.observer**2 * self.m
        self.d_box = np.where(np.isfinite(self.effort), self.disturbance_box * self.effort, np.inf)
        self.d_hat = np.zeros(n)
        self.scale = 1.0
        """:math:`\\eta`, the acceleration scale of the last evaluation."""
        self._k_cap = self.kappa / self.control_period
        self._tau_ff = np.empty(n)
        self._dt_d = math.nan
        self._dt_gamma_d = np.empty(n)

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

    def parameters(self) -> FloatArray:
        pos, vel = self.bounds.position, self.bounds.velocity
        eps_q = 1e-9 * np.where(pos.bounded, pos.upper - pos.lower, 1.0)  # a reading at a bound is just inside
        eps_v = 1e-9 * np.where(vel.bounded, vel.upper - vel.lower, 1.0)
        values = {
            "pos_bounded": pos.bounded, "pos_lo": pos.safe_lower, "pos_up": pos.safe_upper,
            "pos_width": pos.width, "pos_mu": pos.mu, "q_in_lo": pos.lower + eps_q, "q_in_up": pos.upper - eps_q,
            "vel_bounded": vel.bounded, "vel_lo": vel.safe_lower, "vel_up": vel.safe_upper, "vel_width": vel.width,
            "dq_in_lo": vel.lower + eps_v, "dq_in_up": vel.upper - eps_v, "lam": self.lam,
            "q_hi": self.q_hi, "q_lo": self.q_lo, "v_hi": self.v_hi, "neg_v_lo": -self.v_lo,
            "a_brake": self.a_brake, "a_max": self.a_max, "J_c": self.J_c, "Kv_c": self.Kv_c,
            "omega": self.omega, "nu": self.nu,
        }  # fmt: skip
        return table(Params, values, self.robot.nv)

    def _warm_up(self) -> None:
        super()._warm_up()
        z = np.zeros(self.robot.nv)
        kernels.clip_step(z, z, z, self.d_box, np.empty_like(z))  # the disturbance estimate's update

    def reset(self, theta0: ArrayLike | None = None) -> None:
        super().reset(theta0)
        self.d_hat = np.zeros(self.robot.nv)
        self.scale = 1.0

    # ------------------------------------------------------------------ damping and torque
    def damping_rate(self, q: ArrayLike, dq: ArrayLike) -> float:
        """Scalar :math:`k` of :math:`K = k\\hat M`: barrier-scheduled, capped for the sample period."""
        z = np.zeros(self.robot.nv)
        q = np.asarray(q, dtype=float)
        self._evaluate(self._inputs(q, dq, q, z, z), regressor=False)
        return min(self._k_cap, self._aux)

    def _command(self, Y: FloatArray, theta: FloatArray, aux: float, qc: FloatArray) -> tuple[FloatArray, bool]:
        # Split the command into the part that holds the arm (gravity, Coriolis, d̂) and the
        # commanded acceleration M̂(q̈_r - k s); only the latter is scaled into the effort limits,
        # so every joint keeps its share of the braking (per-joint clipping of a coupled command
        # would let one joint's braking accelerate another through M's off-diagonal terms).
        kernels.torque(Y, theta, self.d_hat, self._armature, self._rows[DDQ_R], self._tau_ff)  # Y θ̂ + D q̈_r + d̂
        tau = np.empty(self.robot.nv)
        out = self._rows
        k = min(self._k_cap, aux)
        eta = scaled_torque(
            self._tau_ff, self.robot.mass_matrix_at(qc), out[W], out[DDQ_R], k, self.effort, self.min_scale, tau
        )
        if eta != eta:  # NaN: the torque is not finite
            return tau, False
        self.scale = eta
        return tau, True

    def _learns(self) -> bool:
        return self.adapt and self.scale >= 1.0  # anti-windup: no learning while the command is scaled down

    def _advance(self, Y: FloatArray, dt: float) -> None:
        Controller._advance(self, Y, dt)
        if self.observer > 0:
            if dt != self._dt_d:
                np.multiply(dt, self.gamma_d, out=self._dt_gamma_d)
                self._dt_d = dt
            d_hat = np.empty(self.robot.nv)  # a new array: callers may hold the old one
            kernels.clip_step(self.d_hat, self._dt_gamma_d, self._rows[W], self.d_box, d_hat)
            self.d_hat = d_hat
