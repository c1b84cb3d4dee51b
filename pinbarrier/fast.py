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


_FAST: dict[type[Controller], type[FastController]] = {SlotineLi: FastSlotineLi, PaperLaw: FastPaper}


def fast_controller(controller: Controller) -> FastController | None:
    """The fast path of ``controller``, or None for a law (or subclass) it does not know.

    Only exact types are accelerated: a subclass may change the law, which the fast path would miss.
    """
    cls = _FAST.get(type(controller))
    return None if cls is None else cls(controller)  # type: ignore[arg-type]


__all__ = ["FastController", "FastPaper", "FastSlotineLi", "fast_controller"]
