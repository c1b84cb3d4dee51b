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

* the per-joint terms of each law (:math:`\dot q_r`, :math:`\ddot q_r`, :math:`\tau_{fb}`,
  :math:`\sigma`, the barrier law's viable band, damping schedule and torque scale), the torque
  :math:`Y\hat\theta + \tau_{fb}` and the projected update of :math:`\hat\theta` in small kernels
  compiled by numba (one call each, about 0.5–1 µs, instead of 10–60 numpy calls); each kernel is
  plain Python that mirrors the reference line by line, and runs as such where numba is missing;
* the two Pinocchio regressor calls (each returns a fresh array in Pinocchio 4, so the
  difference is taken in place, no further copy) and the gain product :math:`T\Gamma` cached;
* buffers allocated once; the returned torque is the only new array of a step.

The plant's RK4 stages (:class:`pinbarrier.simulation.RigidBodyPlant`) and the simulation's record
of the state extremes use kernels of this module too (:func:`rk4_stage`, :func:`record_state`).
Kernels are compiled when a fast controller or plant is built (a few seconds the first time, then
loaded from numba's on-disk cache), never in the middle of a control loop.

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
from collections.abc import Callable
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
_F64 = np.dtype(np.float64)

# ---------------------------------------------------------------------- per-joint kernels
# Plain Python over float64 arrays, compiled by numba where it is installed (a dependency of
# pinbarrier; without it they run as they are: same numbers, much slower). Each mirrors the
# reference law line by line; the test suite checks both the compiled and the plain form.
try:
    import numba

    _jit: Callable[[Any], Any] = numba.njit(cache=True, nogil=True)
    COMPILED = True
except ImportError:  # pragma: no cover - numba is a dependency

    def _jit(f: Any) -> Any:
        return f

    COMPILED = False


@_jit
def _torque(Y, theta, fb, out):  # type: ignore[no-untyped-def]
    """``out = Y theta + fb``; True if every entry is finite (a non-finite input reaches it)."""
    finite = True
    for i in range(Y.shape[0]):
        acc = 0.0
        for j in range(Y.shape[1]):
            acc += Y[i, j] * theta[j]
        out[i] = acc + fb[i]
        finite = finite and math.isfinite(out[i])
    return finite


@_jit
def _adapt(theta, Y, s, dt_gamma, lower, upper):  # type: ignore[no-untyped-def]
    """In place: ``theta = clip(theta - dt_gamma * (Y^T s), lower, upper)``."""
    for j in range(Y.shape[1]):
        acc = 0.0
        for i in range(Y.shape[0]):
            acc += s[i] * Y[i, j]
        theta[j] = min(max(theta[j] - dt_gamma[j] * acc, lower[j]), upper[j])


@_jit
def _slotine_li_terms(q, dq, q_d, dq_d, ddq_d, lam, neg_kd, out):  # type: ignore[no-untyped-def]
    """Slotine–Li per joint into ``out`` = (v_plus, v_minus, ddq_r, fb, s)."""
    for j in range(q.shape[0]):
        dq_r = dq_d[j] - lam[j] * (q[j] - q_d[j])
        s = dq[j] - dq_r
        out[0, j] = 0.5 * (dq[j] + dq_r)
        out[1, j] = 0.5 * s
        out[2, j] = ddq_d[j] - lam[j] * (dq[j] - dq_d[j])
        out[3, j] = neg_kd[j] * s
        out[4, j] = s
    return True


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
        self._dt = math.nan
        self._dt_gamma = np.empty(robot.n_parameters)
        # Compile (or load from numba's cache) the shared kernels now, not at the first sample.
        p = robot.n_parameters
        _torque(np.zeros((n, p)), np.zeros(p), np.zeros(n), np.empty(n))
        _adapt(np.zeros(p), np.zeros((n, p)), np.zeros(n), np.zeros(p), np.zeros(p), np.zeros(p))

    @property
    def theta_hat(self) -> FloatArray:
        return self.controller.theta_hat

    def reset(self, theta0: ArrayLike | None = None) -> None:
        self.controller.reset(theta0)

    def _plain(self, *arrays: Any) -> bool:
        """Every input a float64 ndarray of shape (nv,): what the buffers and kernels are made for
        (anything else, a list or an int array, goes to the reference path, which accepts it)."""
        shape = self._shape
        for a in arrays:
            if type(a) is not np.ndarray or a.shape != shape or a.dtype != _F64:
                return False
        return True

    def _terms(self, q: Any, dq: Any, q_d: Any, dq_d: Any, ddq_d: Any) -> bool:
        """Fill ``_v_plus``, ``_v_minus``, ``_ddq_r``, ``_fb``, ``_sig``; False hands over to the reference."""
        raise NotImplementedError

    def _prepare(self, q: Any, dq: Any, q_d: Any, dq_d: Any, ddq_d: Any) -> tuple[Any, FloatArray] | None:
        """The law's terms and the regressor at this sample, or None to hand the sample over to
        the reference ``step`` (unusual input, or a state the kernels do not cover)."""
        try:
            ok = (
                self._plain(q, dq, q_d, dq_d, ddq_d)
                and self.controller.theta_hat.dtype == _F64  # updated in place by a float kernel
                and self._terms(q, dq, q_d, dq_d, ddq_d)
            )
        except _HAND_OVER:
            ok = False
        if not ok:
            return None
        qc = q if self._same_q else self.robot.configuration(q)
        # Pinocchio 4 returns a new array from each call: take the difference in place.
        Y = pin.computeJointTorqueRegressor(self._model, self._data, qc, self._v_plus, self._ddq_r)
        Y -= pin.computeJointTorqueRegressor(self._model0, self._data0, qc, self._v_minus, self._zero)
        return qc, Y

    def step(
        self, q: ArrayLike, dq: ArrayLike, q_d: ArrayLike, dq_d: ArrayLike, ddq_d: ArrayLike, dt: float
    ) -> FloatArray:
        """One sample, as :meth:`Controller.step`: torque to hold for ``dt``, estimate advanced by ``dt``."""
        ctrl = self.controller
        prepared = self._prepare(q, dq, q_d, dq_d, ddq_d)
        if prepared is None:
            return ctrl.step(q, dq, q_d, dq_d, ddq_d, dt)
        _, Y = prepared
        theta = ctrl.theta_hat
        tau = np.empty(self._n)  # the one allocation: the caller keeps the torque
        if not _torque(Y, theta, self._fb, tau):  # also catches non-finite inputs, which reach tau
            return ctrl.step(q, dq, q_d, dq_d, ddq_d, dt)
        if ctrl.adapt:
            if dt != self._dt:
                np.multiply(dt, ctrl.gamma, out=self._dt_gamma)
                self._dt = dt
            _adapt(theta, Y, self._sig, self._dt_gamma, ctrl.box.lower, ctrl.box.upper)
        return tau


class FastSlotineLi(FastController):
    """:class:`~pinbarrier.controllers.SlotineLi` with its per-joint terms in one compiled kernel."""

    def __init__(self, controller: SlotineLi) -> None:
        super().__init__(controller)
        self._lam, self._neg_kd = np.array(controller.lam, dtype=float), -np.array(controller.kd, dtype=float)
        self._out = out = np.zeros((5, self._n))
        self._v_plus, self._v_minus, self._ddq_r, self._fb, self._sig = out
        z = np.zeros(self._n)
        _slotine_li_terms(z, z, z, z, z, self._lam, self._neg_kd, np.empty_like(out))  # compile now

    def _terms(self, q: Any, dq: Any, q_d: Any, dq_d: Any, ddq_d: Any) -> bool:
        return bool(_slotine_li_terms(q, dq, q_d, dq_d, ddq_d, self._lam, self._neg_kd, self._out))


# Classical RK4 of the plant (simulation.RigidBodyPlant) around its four ABA calls. Row i of
# ``z`` (4, 3n) holds stage i's (q_i, v_i, a_i): the state x_i = z[i, :2n], the slope
# k_i = z[i, n:]. Same operations, same order as the textbook formula: the same bits.


@_jit
def rk4_first(z: FloatArray, q: FloatArray, dq: FloatArray, a: FloatArray, c: float) -> None:
    """Row 0 = (q, dq, a); row 1's state x_1 = x_0 + c k_0."""
    n = q.shape[0]
    for j in range(n):
        z[0, j], z[0, n + j], z[0, 2 * n + j] = q[j], dq[j], a[j]
    for j in range(2 * n):
        z[1, j] = z[0, j] + c * z[0, n + j]


@_jit
def rk4_stage(z: FloatArray, a: FloatArray, i: int, c: float) -> None:
    """Row i-1's acceleration = a; row i's state x_i = x_0 + c k_{i-1}."""
    n = a.shape[0]
    for j in range(n):
        z[i - 1, 2 * n + j] = a[j]
    for j in range(2 * n):
        z[i, j] = z[0, j] + c * z[i - 1, n + j]


@_jit
def rk4_final(z: FloatArray, a: FloatArray, sixth: float, out: FloatArray) -> None:
    """Row 3's acceleration = a; out = x_0 + h/6 (k_0 + 2 k_1 + 2 k_2 + k_3), summed left to right."""
    n = a.shape[0]
    for j in range(n):
        z[3, 2 * n + j] = a[j]
    for j in range(2 * n):
        w = z[0, n + j] + 2.0 * z[1, n + j]
        w = w + 2.0 * z[2, n + j]
        w = w + z[3, n + j]
        out[j] = z[0, j] + sixth * w


@_jit
def record_state(q: FloatArray, dq: FloatArray, ext: FloatArray) -> bool:
    """Running extremes ``ext`` = (min q, max q, min dq, max dq) of the simulated states; False,
    recording nothing, if a value is not finite (the simulation stops there)."""
    n = q.shape[0]
    for j in range(n):
        if not (math.isfinite(q[j]) and math.isfinite(dq[j])):
            return False
    for j in range(n):
        ext[0, j] = min(ext[0, j], q[j])
        ext[1, j] = max(ext[1, j], q[j])
        ext[2, j] = min(ext[2, j], dq[j])
        ext[3, j] = max(ext[3, j], dq[j])
    return True


# Columns of the paper kernel's per-joint parameters.
_PAPER_COLUMNS: tuple[str, ...] = ("pos_bounded", "pos_lo", "pos_up", "pos_kappa", "pos_width")
_PAPER_COLUMNS += ("vel_bounded", "vel_lo", "vel_up", "vel_kappa", "vel_width", "lam", "neg_kd")


@_jit
def _paper_terms(q, dq, q_d, dq_d, ddq_d, P, out):  # type: ignore[no-untyped-def]
    """Seed eqs. (37)-(43) per joint into ``out`` = (v_plus, v_minus, ddq_r, fb, sig); False if a
    state is outside its interval (the reference raises there)."""
    for j in range(q.shape[0]):
        x, v, xd, vd, ad = q[j], dq[j], q_d[j], dq_d[j], ddq_d[j]
        lam, nkd = P[j, 10], P[j, 11]
        if P[j, 0] > 0.0:
            lo, up, k, w = P[j, 1], P[j, 2], P[j, 3], P[j, 4]
            if not (lo < x and x < up):
                return False
            phi1 = math.log(x - lo) - math.log(up - x) - k  # B(q), eq. (12)
            phi1_d = math.log(xd - lo) - math.log(up - xd) - k
            K1 = w / ((x - lo) * (up - x))  # B'(q)
        else:
            phi1, phi1_d, K1 = x, xd, 1.0
        if P[j, 5] > 0.0:
            lo, up, k, w = P[j, 6], P[j, 7], P[j, 8], P[j, 9]
            if not (lo < v and v < up):
                return False
            phi2 = math.log(v - lo) - math.log(up - v) - k
            phi2_d = math.log(vd - lo) - math.log(up - vd) - k
            K2 = w / ((v - lo) * (up - v))
            dphi2_d = w / ((vd - lo) * (up - vd)) * ad
        else:
            phi2, phi2_d, K2, dphi2_d = v, vd, 1.0, ad
        e1, e2 = phi1 - phi1_d, phi2 - phi2_d
        a = dphi2_d - lam * e2  # eqs. (38)-(40)
        dq_r = (phi2_d - lam * e1) / K1
        r = e2 + lam * e1
        out[0, j] = 0.5 * (v + dq_r)
        out[1, j] = 0.5 * (v - dq_r)
        out[2, j] = a / K2
        out[3, j] = nkd * K2 * r
        out[4, j] = K2 * r
    return True


_BARRIER_COLUMNS: tuple[str, ...] = ("pos_bounded", "pos_lo", "pos_up", "pos_width", "pos_kappa", "q_in_lo", "q_in_up")
_BARRIER_COLUMNS += ("vel_bounded", "vel_lo", "vel_up", "vel_width", "dq_in_lo", "dq_in_up", "lam")
_BARRIER_COLUMNS += ("q_hi", "q_lo", "v_hi", "neg_v_lo", "a_brake", "a_max", "J_c", "Kv_c", "rate")


@_jit
def _band_edge(dist, v_cap, toward, a_brake):  # type: ignore[no-untyped-def]
    """``BarrierLaw._band_edge`` for one joint: the edge h of the viable band and its rate."""
    stop = math.sqrt(2.0 * a_brake * max(dist, 0.0))
    if stop < v_cap:
        return stop, -a_brake * min(max(toward / max(stop, 1e-12), -1.0), 1.0)
    return v_cap, 0.0


@_jit
def _soft_cap(u, h, nu):  # type: ignore[no-untyped-def]
    """``barrier._soft_cap`` for one joint: (sigma, d sigma/du, d sigma/dh)."""
    hs = max(h, 1e-12)
    if not u > nu * hs:
        return u, 1.0, 0.0
    t = math.tanh((u - nu * hs) / ((1.0 - nu) * hs))
    d_h = nu + (1.0 - nu) * t - (1.0 - t * t) * u / hs if math.isfinite(h) else 0.0
    return hs * (nu + (1.0 - nu) * t), 1.0 - t * t, d_h


@_jit
def _barrier_terms(q, dq, q_d, dq_d, ddq_d, P, nu, out):  # type: ignore[no-untyped-def]
    """``BarrierLaw.reference`` and the damping schedule per joint into ``out`` =
    (v_plus, v_minus, ddq_r, s); returns the uncapped damping rate max_j rate_j growth_j."""
    k = -math.inf
    for j in range(q.shape[0]):
        x, v, xd, vd, ad = q[j], dq[j], q_d[j], dq_d[j], ddq_d[j]
        lam = P[j, 13]
        # Position reference in barrier coordinates (q read just inside its interval)
        if P[j, 0] > 0.0:
            lo, up, w, kap = P[j, 1], P[j, 2], P[j, 3], P[j, 4]
            xb = min(max(x, P[j, 5]), P[j, 6])
            J, J_d = (xb - lo) * (up - xb) / w, (xd - lo) * (up - xd) / w
            rho, rho_d = (up + lo - 2.0 * xb) / w, (up + lo - 2.0 * xd) / w
            e = (math.log(xb - lo) - math.log(up - xb) - kap) - (math.log(xd - lo) - math.log(up - xd) - kap)
        else:
            J, J_d, rho, rho_d, e = 1.0, 1.0, 0.0, 0.0, x - xd
        dphi_d = vd / J_d
        ddphi_d = ad / J_d - rho_d * (dphi_d * dphi_d)
        dphi_r = dphi_d - lam * e
        u = J * dphi_r
        du = rho * v * dphi_r + J * ddphi_d - lam * (v - J * dphi_d)
        # Viable band edge and soft cap on the side u points to
        if u > 0:
            h, dh = _band_edge(P[j, 14] - x, P[j, 16], v, P[j, 18])
            dq_r, d_u, d_h = _soft_cap(u, h, nu)
            ddq_r = d_u * du + d_h * dh
        else:
            h, dh = _band_edge(x - P[j, 15], P[j, 17], -v, P[j, 18])
            dq_r, d_u, d_h = _soft_cap(-u, h, nu)
            dq_r = -dq_r
            ddq_r = d_u * du - d_h * dh
        a_max = P[j, 19]
        ddq_r = min(max(ddq_r, -a_max), a_max)
        # Damping schedule: rate_j max(J_c/J, K_vc/K_v)^2
        if P[j, 7] > 0.0:
            vb = min(max(v, P[j, 11]), P[j, 12])
            Kv = (vb - P[j, 8]) * (P[j, 9] - vb) / P[j, 10]
        else:
            Kv = 1.0
        g = max(P[j, 20] / J, P[j, 21] / Kv)
        k = max(k, P[j, 22] * (g * g))
        out[0, j] = 0.5 * (v + dq_r)
        out[1, j] = 0.5 * (v - dq_r)
        out[2, j] = ddq_r
        out[3, j] = v - dq_r
    return k


@_jit
def _torque_scale(tau_ff, tau_fb, limit, c_min):  # type: ignore[no-untyped-def]
    """``barrier._torque_scale``: the largest c <= 1 keeping the pushed joints inside their limits."""
    room = math.inf
    for j in range(tau_ff.shape[0]):
        ff, fb, lim = tau_ff[j], tau_fb[j], limit[j]
        if abs(ff) < lim and abs(fb) > 0.0 and abs(ff + fb) > lim:
            room = min(room, (lim - math.copysign(1.0, fb) * ff) / abs(fb))
    return 1.0 if room == math.inf else min(max(room, c_min), 1.0)


@_jit
def _scaled_torque(tau_ff, M, s, ddq_r, k, limit, c_min, out):  # type: ignore[no-untyped-def]
    """``BarrierLaw._terms``' torque: holding part tau_h = tau_ff - M̂ q̈_r, acceleration part
    tau_a = M̂ q̈_r - k M̂ s, c = _torque_scale(tau_h, tau_a), out = tau_h + c tau_a.
    Returns c, or NaN if the torque is not finite."""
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
    c = _torque_scale(hold, acc, limit, c_min)
    for j in range(n):
        out[j] = hold[j] + c * acc[j]
        if not math.isfinite(out[j]):
            return math.nan
    return c


@_jit
def _clip_step(x, rate, s, box, out):  # type: ignore[no-untyped-def]
    """``out = clip(x - rate * s, -box, box)`` (the disturbance estimate's update)."""
    for j in range(x.shape[0]):
        out[j] = min(max(x[j] - rate[j] * s[j], -box[j]), box[j])


def _columns(names: tuple[str, ...], values: dict[str, Any], n: int) -> FloatArray:
    """The (n, len(names)) float parameter table of a kernel, bounded flags as 0/1."""
    cols = [np.broadcast_to(np.asarray(values[c], dtype=float), (n,)) for c in names]
    return np.ascontiguousarray(np.column_stack(cols))


class FastPaper(FastController):
    """:class:`~pinbarrier.controllers.PaperLaw` with its per-joint barrier terms in one compiled kernel."""

    def __init__(self, controller: PaperLaw) -> None:
        super().__init__(controller)
        pos, vel = controller.bounds.position, controller.bounds.velocity
        # the transforms' own placeholders on unbounded joints (never used there)
        values = {
            "pos_bounded": pos.bounded, "pos_lo": pos._lo, "pos_up": pos._up,
            "pos_kappa": pos._kappa, "pos_width": pos._width,
            "vel_bounded": vel.bounded, "vel_lo": vel._lo, "vel_up": vel._up,
            "vel_kappa": vel._kappa, "vel_width": vel._width,
            "lam": controller.lam, "neg_kd": -controller.kd,
        }  # fmt: skip
        self._P = _columns(_PAPER_COLUMNS, values, self._n)
        self._out = out = np.zeros((5, self._n))
        self._v_plus, self._v_minus, self._ddq_r, self._fb, self._sig = out
        q, z = np.array(pos.center, dtype=float), np.zeros(self._n)  # a state inside every interval
        _paper_terms(q, z, q, z, z, self._P, np.empty_like(out))  # compile (or load) now, not at the first sample

    def _terms(self, q: Any, dq: Any, q_d: Any, dq_d: Any, ddq_d: Any) -> bool:
        return bool(_paper_terms(q, dq, q_d, dq_d, ddq_d, self._P, self._out))


class FastBarrier(FastController):
    r""":class:`~pinbarrier.controllers.BarrierLaw` with its per-joint reference, band, damping
    schedule and torque scale in compiled kernels; :math:`\hat M s` from one ``crba``."""

    def __init__(self, controller: BarrierLaw) -> None:
        super().__init__(controller)
        self._law = c = controller
        pos, vel = c.bounds.position, c.bounds.velocity
        eps_q = 1e-9 * np.where(pos.bounded, pos.upper - pos.lower, 1.0)  # as barrier._just_inside
        eps_v = 1e-9 * np.where(vel.bounded, vel.upper - vel.lower, 1.0)
        values = {
            "pos_bounded": pos.bounded, "pos_lo": pos._lo, "pos_up": pos._up, "pos_width": pos._width,
            "pos_kappa": pos._kappa, "q_in_lo": pos.lower + eps_q, "q_in_up": pos.upper - eps_q,
            "vel_bounded": vel.bounded, "vel_lo": vel._lo, "vel_up": vel._up, "vel_width": vel._width,
            "dq_in_lo": vel.lower + eps_v, "dq_in_up": vel.upper - eps_v, "lam": c.lam,
            "q_hi": c._q_hi, "q_lo": c._q_lo, "v_hi": c._v_hi, "neg_v_lo": -c._v_lo,
            "a_brake": c.a_brake, "a_max": c.a_max, "J_c": c._J_c, "Kv_c": c._Kv_c, "rate": c._rate,
        }  # fmt: skip
        self._P = _columns(_BARRIER_COLUMNS, values, self._n)
        self._out = out = np.zeros((4, self._n))
        self._v_plus, self._v_minus, self._ddq_r, self._sig = out
        self._limit = np.ascontiguousarray(c.effort, dtype=float)
        self._d_box = np.ascontiguousarray(c._d_box, dtype=float)
        self._nu = float(c.nu)
        self._k_cap = c.kappa / c.control_period
        self._k = 0.0
        self._dt_d = math.nan
        self._dt_gamma_d = np.empty(self._n)
        self._tau_ff = np.empty(self._n)
        q, z = np.array(pos.center, dtype=float), np.zeros(self._n)  # a state inside every interval
        _barrier_terms(q, z, q, z, z, self._P, self._nu, np.empty_like(out))  # compile (or load) now
        _scaled_torque(z, np.eye(self._n), z, z, 0.0, self._limit, 0.0, np.empty(self._n))
        _clip_step(z, z, z, self._d_box, np.empty(self._n))

    def _terms(self, q: Any, dq: Any, q_d: Any, dq_d: Any, ddq_d: Any) -> bool:
        self._k = min(self._k_cap, _barrier_terms(q, dq, q_d, dq_d, ddq_d, self._P, self._nu, self._out))
        return True

    def step(
        self, q: ArrayLike, dq: ArrayLike, q_d: ArrayLike, dq_d: ArrayLike, ddq_d: ArrayLike, dt: float
    ) -> FloatArray:
        r"""One sample, as :meth:`BarrierLaw.step`: torque scaled into the effort limits, estimates
        :math:`\hat\theta`, :math:`\hat d` advanced only while the command is not scaled."""
        ctrl = self._law
        prepared = self._prepare(q, dq, q_d, dq_d, ddq_d)
        if prepared is None:
            return ctrl.step(q, dq, q_d, dq_d, ddq_d, dt)
        qc, Y = prepared
        theta, s = ctrl.theta_hat, self._sig
        tau_ff = self._tau_ff
        _torque(Y, theta, ctrl.d_hat, tau_ff)  # Y θ̂ + d̂
        M = pin.crba(self._model, self._data, qc)  # crba returns the symmetric M
        tau = np.empty(self._n)  # the one allocation: the caller keeps the torque
        c = float(_scaled_torque(tau_ff, M, s, self._ddq_r, self._k, self._limit, ctrl.min_scale, tau))
        if not math.isfinite(c):  # a non-finite torque: the reference raises its error
            return ctrl.step(q, dq, q_d, dq_d, ddq_d, dt)
        ctrl.scale = c
        if ctrl.adapt and c >= 1.0:  # anti-windup, as the reference
            if dt != self._dt:
                np.multiply(dt, ctrl.gamma, out=self._dt_gamma)
                self._dt = dt
            _adapt(theta, Y, s, self._dt_gamma, ctrl.box.lower, ctrl.box.upper)
            if ctrl.observer > 0:
                if dt != self._dt_d:
                    np.multiply(dt, ctrl._gamma_d, out=self._dt_gamma_d)
                    self._dt_d = dt
                d_hat = np.empty(self._n)  # a new array, as the reference's (callers may hold the old one)
                _clip_step(ctrl.d_hat, self._dt_gamma_d, s, self._d_box, d_hat)
                ctrl.d_hat = d_hat
        return tau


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


__all__ = [
    "FastBarrier",
    "FastController",
    "FastPaper",
    "FastSlotineLi",
    "fast_controller",
    "record_state",
    "rk4_final",
    "rk4_first",
    "rk4_stage",
]
