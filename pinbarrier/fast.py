r"""The allocation-light per-sample path of the control laws, for a real 1 kHz loop.

Every law of :mod:`pinbarrier.controllers` computes, per sample (``docs/theory.md``),

.. math::
   Y = R\big(\tfrac12(\dot q + \dot q_r),\ \ddot q_r\big) - R_0\big(\tfrac12(\dot q - \dot q_r),\ 0\big),
   \qquad \tau = Y\hat\theta + \tau_{fb},\qquad
   \hat\theta \leftarrow \mathrm{clip}\big(\hat\theta - T\,\Gamma\, Y^T\sigma\big),

with :math:`R`, :math:`R_0` Pinocchio's joint-torque regressor with and without gravity
(:meth:`pinbarrier.robot.Robot.regressor`). The readable :meth:`Controller.step
<pinbarrier.controllers.Controller.step>` builds every intermediate as a new array through
general helpers. At :math:`n = 7` a numpy call on a small array costs about 0.3–0.5 µs whatever
it computes, so that overhead, not arithmetic, dominates. A :class:`FastController` computes the
same numbers with

* the per-joint terms of the reference (:math:`\dot q_r`, :math:`\ddot q_r`, :math:`\tau_{fb}`,
  :math:`\sigma`) as preallocated buffers written with ``out=`` (Slotine–Li) or as plain Python
  float arithmetic over the joints (the barrier laws, whose 20–40 scalar operations per joint
  cost less as floats than as as many numpy calls);
* the two Pinocchio regressor calls (each returns a fresh array in Pinocchio 4, so the
  difference is taken in place, no further copy), the gain products :math:`T\Gamma` and
  :math:`-K_D` cached, and the box projection as two in-place ``maximum``/``minimum`` calls.

Equivalence is the contract (``tests/test_fast.py`` checks torque and estimate to 1e-12 relative
on random states for every law and robot). Whatever the fast path does not expect — wrong shapes,
non-finite inputs or torque, a state outside a barrier's interval, a subclass or a law it does
not know — is handed to the reference ``step``, which then returns the same answer or raises its
:class:`~pinbarrier.errors.PinbarrierError`; the estimate is touched only after the torque is
known to be finite, so a hand-over never sees a half-updated state.

The fast controller shares the reference controller's estimate: both read and update
``controller.theta_hat``, so they can be mixed, and :meth:`Controller.reset` works for both.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from .controllers.barrier import BarrierLaw
from .controllers.base import Controller
from .controllers.paper import PaperLaw
from .controllers.slotine_li import SlotineLi

FloatArray = NDArray[np.float64]

# Ordinary failures of float and numpy arithmetic on unexpected input; each means "let the
# reference path decide" (it raises the library's own error or computes the answer).
_HAND_OVER = (ValueError, TypeError, ZeroDivisionError, OverflowError, IndexError)


class FastController:
    """Same ``step`` as the wrapped :class:`~pinbarrier.controllers.Controller`, computed faster.

    Build one with :func:`fast_controller` (or ``controller.fast()``). Attributes ``robot``,
    ``bounds``, ``name`` and ``theta_hat`` mirror the wrapped controller's.
    """

    def __init__(self, controller: Controller) -> None:
        self.controller = controller
        robot = controller.robot
        n = robot.nv
        self.robot, self.bounds, self.name = robot, controller.bounds, controller.name
        self._n = n
        self._shape = (n,)
        self._model, self._data = robot.model, robot.data
        self._model0, self._data0 = robot._model_nog, robot._data_nog
        self._zero = np.zeros(n)
        self._same_q = robot.nq == robot.nv  # else the configuration needs (cos, sin) per continuous joint
        # Buffers of the regressor's inputs and of the per-joint terms.
        self._v_plus, self._v_minus, self._ddq_r = np.empty(n), np.empty(n), np.empty(n)
        self._fb, self._sig = np.empty(n), np.empty(n)
        self._rate = np.empty(robot.n_parameters)
        self._dt = math.nan
        self._dt_gamma = np.empty(robot.n_parameters)

    @property
    def theta_hat(self) -> FloatArray:
        return self.controller.theta_hat

    def reset(self, theta0: ArrayLike | None = None) -> None:
        self.controller.reset(theta0)

    def _terms(self, q: Any, dq: Any, q_d: Any, dq_d: Any, ddq_d: Any) -> bool:
        """Fill ``_v_plus``, ``_v_minus``, ``_ddq_r``, ``_fb``, ``_sig``; False hands over to the reference."""
        raise NotImplementedError

    def step(
        self, q: ArrayLike, dq: ArrayLike, q_d: ArrayLike, dq_d: ArrayLike, ddq_d: ArrayLike, dt: float
    ) -> FloatArray:
        """One sample, as :meth:`Controller.step`: torque to hold for ``dt``, estimate advanced by ``dt``."""
        ctrl = self.controller
        shape = self._shape
        try:
            ok = (
                getattr(q, "shape", None) == shape
                and getattr(dq, "shape", None) == shape
                and getattr(q_d, "shape", None) == shape
                and getattr(dq_d, "shape", None) == shape
                and getattr(ddq_d, "shape", None) == shape
                and self._terms(q, dq, q_d, dq_d, ddq_d)
            )
        except _HAND_OVER:
            ok = False
        if not ok:
            return ctrl.step(q, dq, q_d, dq_d, ddq_d, dt)
        qc = q if self._same_q else self.robot.configuration(q)
        # Pinocchio 4 returns a new array from each call: take the difference in place.
        Y = pin.computeJointTorqueRegressor(self._model, self._data, qc, self._v_plus, self._ddq_r)
        Y -= pin.computeJointTorqueRegressor(self._model0, self._data0, qc, self._v_minus, self._zero)
        theta = ctrl.theta_hat
        tau = Y @ theta
        tau += self._fb
        if not math.isfinite(float(tau.sum())):  # also catches non-finite inputs, which reach tau
            return ctrl.step(q, dq, q_d, dq_d, ddq_d, dt)
        if ctrl.adapt:
            if dt != self._dt:
                np.multiply(dt, ctrl.gamma, out=self._dt_gamma)
                self._dt = dt
            rate = np.dot(self._sig, Y, out=self._rate)
            rate *= self._dt_gamma
            theta -= rate
            np.maximum(theta, ctrl.box.lower, out=theta)
            np.minimum(theta, ctrl.box.upper, out=theta)
        return tau


class FastSlotineLi(FastController):
    """:class:`~pinbarrier.controllers.SlotineLi` with ``out=`` buffers."""

    def __init__(self, controller: SlotineLi) -> None:
        super().__init__(controller)
        self._lam, self._neg_kd = controller.lam, -controller.kd
        self._dq_r, self._tmp = np.empty(self._n), np.empty(self._n)

    def _terms(self, q: Any, dq: Any, q_d: Any, dq_d: Any, ddq_d: Any) -> bool:
        lam, tmp, dq_r, s = self._lam, self._tmp, self._dq_r, self._sig
        np.subtract(q, q_d, out=tmp)  # dq_r = dq_d - lam (q - q_d)
        np.multiply(lam, tmp, out=tmp)
        np.subtract(dq_d, tmp, out=dq_r)
        np.subtract(dq, dq_d, out=tmp)  # ddq_r = ddq_d - lam (dq - dq_d)
        np.multiply(lam, tmp, out=tmp)
        np.subtract(ddq_d, tmp, out=self._ddq_r)
        np.subtract(dq, dq_r, out=s)  # s = dq - dq_r, the adaptation signal
        np.add(dq, dq_r, out=self._v_plus)
        self._v_plus *= 0.5
        np.multiply(0.5, s, out=self._v_minus)  # (dq - dq_r)/2
        np.multiply(self._neg_kd, s, out=self._fb)
        return True


class FastPaper(FastController):
    """:class:`~pinbarrier.controllers.PaperLaw` with the per-joint barrier terms as float arithmetic."""

    def __init__(self, controller: PaperLaw) -> None:
        super().__init__(controller)
        pos, vel = controller.bounds.position, controller.bounds.velocity
        # Per joint: (bounded?, lower, upper, kappa, width) of the position and velocity transforms,
        # with the transforms' own placeholders on unbounded joints (never used there).
        self._joints = [
            (
                bool(pos.bounded[j]),
                *(float(x[j]) for x in (pos._lo, pos._up, pos._kappa, pos._width)),
                bool(vel.bounded[j]),
                *(float(x[j]) for x in (vel._lo, vel._up, vel._kappa, vel._width)),
                float(controller.lam[j]),
                float(-controller.kd[j]),
            )
            for j in range(self._n)
        ]

    def _terms(self, q: Any, dq: Any, q_d: Any, dq_d: Any, ddq_d: Any) -> bool:
        log = math.log
        v_plus, v_minus, ddq_r, fb, sig = [], [], [], [], []
        for (pb_, plo, pup, pk, pw, vb, vlo, vup, vk, vw, lam, nkd), x, v, xd, vd, ad in zip(
            self._joints, q.tolist(), dq.tolist(), q_d.tolist(), dq_d.tolist(), ddq_d.tolist(), strict=True
        ):
            if pb_:
                if not plo < x < pup:
                    return False  # outside: the reference names joint and bound
                phi1 = log(x - plo) - log(pup - x) - pk  # B(q), eq. (12)
                phi1_d = log(xd - plo) - log(pup - xd) - pk
                K1 = pw / ((x - plo) * (pup - x))  # B'(q)
            else:
                phi1, phi1_d, K1 = x, xd, 1.0
            if vb:
                if not vlo < v < vup:
                    return False
                phi2 = log(v - vlo) - log(vup - v) - vk
                phi2_d = log(vd - vlo) - log(vup - vd) - vk
                K2 = vw / ((v - vlo) * (vup - v))
                dphi2_d = vw / ((vd - vlo) * (vup - vd)) * ad
            else:
                phi2, phi2_d, K2, dphi2_d = v, vd, 1.0, ad
            e1, e2 = phi1 - phi1_d, phi2 - phi2_d
            a = dphi2_d - lam * e2  # eqs. (38)-(40)
            dq_r = (phi2_d - lam * e1) / K1
            r = e2 + lam * e1
            v_plus.append(0.5 * (v + dq_r))
            v_minus.append(0.5 * (v - dq_r))
            ddq_r.append(a / K2)
            fb.append(nkd * K2 * r)
            sig.append(K2 * r)
        self._v_plus[:], self._v_minus[:], self._ddq_r[:] = v_plus, v_minus, ddq_r
        self._fb[:], self._sig[:] = fb, sig
        return True


class FastBarrier(FastController):
    r""":class:`~pinbarrier.controllers.BarrierLaw` with its per-joint reference, band, damping
    schedule and torque scale as float arithmetic; :math:`\hat M s` from one ``crba``."""

    def __init__(self, controller: BarrierLaw) -> None:
        super().__init__(controller)
        self._law = c = controller
        pos, vel = c.bounds.position, c.bounds.velocity

        def f(x: ArrayLike, j: int) -> float:
            return float(np.asarray(x)[j])

        eps_q = 1e-9 * np.where(pos.bounded, pos.upper - pos.lower, 1.0)  # as _just_inside
        eps_v = 1e-9 * np.where(vel.bounded, vel.upper - vel.lower, 1.0)
        self._joints = [
            (
                (
                    bool(pos.bounded[j]),
                    f(pos._lo, j),
                    f(pos._up, j),
                    f(pos._width, j),
                    f(pos._kappa, j),
                    f(pos.lower + eps_q, j),
                    f(pos.upper - eps_q, j),
                    bool(vel.bounded[j]),
                    f(vel._lo, j),
                    f(vel._up, j),
                    f(vel._width, j),
                    f(vel.lower + eps_v, j),
                    f(vel.upper - eps_v, j),
                    f(c.lam, j),
                ),
                (
                    f(c._q_hi, j),
                    f(c._q_lo, j),
                    f(c._v_hi, j),
                    f(-c._v_lo, j),
                    f(c.a_brake, j),
                    f(c.a_max, j),
                    f(c._J_c, j),
                    f(c._Kv_c, j),
                    f(c._rate, j),
                    f(c.effort, j),
                ),
            )
            for j in range(self._n)
        ]
        self._limits = [f(c.effort, j) for j in range(self._n)]
        self._nu = c.nu
        self._k_cap = c.kappa / c.control_period
        self._dt_d = math.nan
        self._dt_gamma_d = np.empty(self._n)

    def _terms(self, q: Any, dq: Any, q_d: Any, dq_d: Any, ddq_d: Any) -> bool:
        log = math.log
        nu = self._nu
        v_plus, v_minus, ddq_rs, sig = [], [], [], []
        k = -math.inf  # damping rate before the cap: max_j rate_j growth_j
        for (
            (pb_, plo, pup, pw, pk, pin_lo, pin_up, vb, vlo, vup, vw, vin_lo, vin_up, lam),
            (q_hi, q_lo, v_hi, v_lo_neg, a_brake, a_max, J_c, Kv_c, rate, _),
        ), x, v, xd, vd, ad in zip(
            self._joints, q.tolist(), dq.tolist(), q_d.tolist(), dq_d.tolist(), ddq_d.tolist(), strict=True
        ):
            # Position reference in barrier coordinates (q read just inside its interval)
            if pb_:
                xb = min(max(x, pin_lo), pin_up)
                J, J_d = (xb - plo) * (pup - xb) / pw, (xd - plo) * (pup - xd) / pw
                rho, rho_d = (pup + plo - 2.0 * xb) / pw, (pup + plo - 2.0 * xd) / pw
                e = (log(xb - plo) - log(pup - xb) - pk) - (log(xd - plo) - log(pup - xd) - pk)
            else:
                xb, J, J_d, rho, rho_d, e = x, 1.0, 1.0, 0.0, 0.0, x - xd
            dphi_d = vd / J_d
            ddphi_d = ad / J_d - rho_d * (dphi_d * dphi_d)
            dphi_r = dphi_d - lam * e
            u = J * dphi_r
            du = rho * v * dphi_r + J * ddphi_d - lam * (v - J * dphi_d)
            # Viable band edge and soft cap on the side u points to
            if u > 0:
                h, dh = _band_edge(q_hi - x, v_hi, v, a_brake)
                dq_r, d_u, d_h = _soft_cap(u, h, nu)
                ddq_r = d_u * du + d_h * dh
            else:
                h, dh = _band_edge(x - q_lo, v_lo_neg, -v, a_brake)
                dq_r, d_u, d_h = _soft_cap(-u, h, nu)
                dq_r = -dq_r
                ddq_r = d_u * du - d_h * dh
            ddq_r = min(max(ddq_r, -a_max), a_max)
            s = v - dq_r
            # Damping schedule: rate_j max(J_c/J, K_vc/K_v)^2
            if vb:
                vb_ = min(max(v, vin_lo), vin_up)
                Kv = (vb_ - vlo) * (vup - vb_) / vw
            else:
                Kv = 1.0
            g = max(J_c / J, Kv_c / Kv)
            k = max(k, rate * (g * g))
            v_plus.append(0.5 * (v + dq_r))
            v_minus.append(0.5 * (v - dq_r))
            ddq_rs.append(ddq_r)
            sig.append(s)
        self._v_plus[:], self._v_minus[:], self._ddq_r[:], self._sig[:] = v_plus, v_minus, ddq_rs, sig
        self._k = min(self._k_cap, k)
        return True

    def step(
        self, q: ArrayLike, dq: ArrayLike, q_d: ArrayLike, dq_d: ArrayLike, ddq_d: ArrayLike, dt: float
    ) -> FloatArray:
        r"""One sample, as :meth:`BarrierLaw.step`: torque scaled into the effort limits, estimates
        :math:`\hat\theta`, :math:`\hat d` advanced only while the command is not scaled."""
        ctrl = self._law
        shape = self._shape
        try:
            ok = (
                getattr(q, "shape", None) == shape
                and getattr(dq, "shape", None) == shape
                and getattr(q_d, "shape", None) == shape
                and getattr(dq_d, "shape", None) == shape
                and getattr(ddq_d, "shape", None) == shape
                and self._terms(q, dq, q_d, dq_d, ddq_d)
            )
        except _HAND_OVER:
            ok = False
        if not ok:
            return ctrl.step(q, dq, q_d, dq_d, ddq_d, dt)
        qc = q if self._same_q else self.robot.configuration(q)
        Y = pin.computeJointTorqueRegressor(self._model, self._data, qc, self._v_plus, self._ddq_r)
        Y -= pin.computeJointTorqueRegressor(self._model0, self._data0, qc, self._v_minus, self._zero)
        theta, s = ctrl.theta_hat, self._sig
        tau_ff = Y @ theta
        tau_ff += ctrl.d_hat
        tau_fb = pin.crba(self._model, self._data, qc) @ s  # M̂ s (crba returns the symmetric M)
        tau_fb *= -self._k
        c = _torque_scale(tau_ff.tolist(), tau_fb.tolist(), self._limits, ctrl.min_scale)
        tau = tau_ff + c * tau_fb
        if not math.isfinite(float(tau.sum())):
            return ctrl.step(q, dq, q_d, dq_d, ddq_d, dt)
        ctrl.scale = c
        if ctrl.adapt and c >= 1.0:  # anti-windup, as the reference
            if dt != self._dt:
                np.multiply(dt, ctrl.gamma, out=self._dt_gamma)
                self._dt = dt
            rate = np.dot(s, Y, out=self._rate)
            rate *= self._dt_gamma
            theta -= rate
            np.maximum(theta, ctrl.box.lower, out=theta)
            np.minimum(theta, ctrl.box.upper, out=theta)
            if ctrl.observer > 0:
                if dt != self._dt_d:
                    np.multiply(dt, ctrl._gamma_d, out=self._dt_gamma_d)
                    self._dt_d = dt
                d = ctrl.d_hat - self._dt_gamma_d * s
                ctrl.d_hat = np.minimum(np.maximum(d, -ctrl._d_box, out=d), ctrl._d_box, out=d)
        return tau


def _band_edge(dist: float, v_cap: float, toward: float, a_brake: float) -> tuple[float, float]:
    """Scalar :meth:`BarrierLaw._band_edge`: the edge h and its rate."""
    stop = math.sqrt(2.0 * a_brake * max(dist, 0.0))
    if stop < v_cap:
        return stop, -a_brake * min(max(toward / max(stop, 1e-12), -1.0), 1.0)
    return v_cap, 0.0


def _soft_cap(u: float, h: float, nu: float) -> tuple[float, float, float]:
    """Scalar ``barrier._soft_cap``: (sigma, d sigma/du, d sigma/dh)."""
    hs = max(h, 1e-12)
    if not u > nu * hs:
        return u, 1.0, 0.0
    t = math.tanh((u - nu * hs) / ((1.0 - nu) * hs))
    d_h = nu + (1.0 - nu) * t - (1.0 - t * t) * u / hs if math.isfinite(h) else 0.0
    return hs * (nu + (1.0 - nu) * t), 1.0 - t * t, d_h


def _torque_scale(tau_ff: list[float], tau_fb: list[float], limits: list[float], c_min: float) -> float:
    """Scalar ``barrier._torque_scale``: the largest c <= 1 keeping the pushed joints in their limits."""
    room = math.inf
    for ff, fb, limit in zip(tau_ff, tau_fb, limits, strict=True):
        if abs(ff) < limit and abs(fb) > 0 and abs(ff + fb) > limit:
            room = min(room, (limit - math.copysign(1.0, fb) * ff) / abs(fb))
    return 1.0 if room == math.inf else min(max(room, c_min), 1.0)


_FAST: dict[type[Controller], type[FastController]] = {
    SlotineLi: FastSlotineLi,
    PaperLaw: FastPaper,
    BarrierLaw: FastBarrier,
}


def fast_controller(controller: Controller) -> FastController | None:
    """The fast path of ``controller``, or None for a law (or subclass) it does not know.

    Only exact types are accelerated: a subclass may change the law, which the fast path would miss.
    """
    cls = _FAST.get(type(controller))
    return None if cls is None else cls(controller)  # type: ignore[arg-type]


__all__ = ["FastBarrier", "FastController", "FastPaper", "FastSlotineLi", "fast_controller"]
