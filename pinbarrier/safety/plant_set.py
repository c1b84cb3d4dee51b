r"""Bounds on the acceleration error over the declared plant set (``docs/theory.md`` §8.2–8.3).

At the measured state :math:`x_m = (q_m, \dot q_m)` the layer applies
:math:`\tau = Y(x_m, a^*)\hat\theta = \hat M(q_m)a^* + \hat h(x_m)` (``Y`` the regressor with
:math:`\dot q_r = \dot q`, i.e. :math:`Y\theta = ` RNEA). The acceleration a plant :math:`\theta_p` of
the set would have at :math:`x_m` under :math:`\tau + \tau_{ext}` is

.. math:: a^{(m)} = a^* + M_p(q_m)^{-1}\big(\underbrace{Y(x_m, a^*)(\hat\theta - \theta_p)}_{r} + \tau_{ext}\big).

:func:`residual_bound` bounds :math:`|r_i| + e_i \le \rho_i` over every :math:`s_l`, payload mass and
centre of the set and every :math:`|a^*_k| \le \bar A_k` (exact per link, interval arithmetic for the
payload's centre); :func:`model_error` turns it into
:math:`|a^{(m)}_j - a^*_j| \le \varepsilon^m_j = \sigma^{-1}\sqrt{N_{jj}\,\rho^T|N|\rho}` with
:math:`N = M(q_m)^{-1}` of the URDF model, using :math:`M_p \succeq \sigma M` (each body's
contribution :math:`J_l^T I_l J_l` is PSD and is scaled by :math:`s_l \ge \sigma`; the payload's is PSD).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from ..robot import Robot
    from .uncertainty import Uncertainty

FloatArray = NDArray[np.float64]


def _square_interval(lo: FloatArray, hi: FloatArray) -> tuple[FloatArray, FloatArray]:
    sq_lo = np.where((lo <= 0) & (hi >= 0), 0.0, np.minimum(lo**2, hi**2))
    return sq_lo, np.maximum(lo**2, hi**2)


def _product_interval(a: tuple[float, float], b: tuple[float, float]) -> tuple[float, float]:
    p = [a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1]]
    return min(p), max(p)


def payload_monomials(com_lower: ArrayLike, com_upper: ArrayLike) -> tuple[FloatArray, FloatArray]:
    r"""Intervals of the 10 components of :math:`\varphi(c)` over the box, :math:`\theta_{pay} = m\,\varphi(c)`:
    :math:`\varphi = (1, c_x, c_y, c_z, c_y^2 + c_z^2, -c_xc_y, c_x^2 + c_z^2, -c_xc_z, -c_yc_z, c_x^2 + c_y^2)`
    (Pinocchio's order; inertia of a point mass about the frame origin)."""
    lo, hi = np.asarray(com_lower, dtype=float), np.asarray(com_upper, dtype=float)
    s_lo, s_hi = _square_interval(lo, hi)
    ivl = [(1.0, 1.0), (lo[0], hi[0]), (lo[1], hi[1]), (lo[2], hi[2])]

    def neg(p: tuple[float, float]) -> tuple[float, float]:
        return -p[1], -p[0]

    x, y, z = ivl[1], ivl[2], ivl[3]
    ivl += [
        (s_lo[1] + s_lo[2], s_hi[1] + s_hi[2]),
        neg(_product_interval(x, y)),
        (s_lo[0] + s_lo[2], s_hi[0] + s_hi[2]),
        neg(_product_interval(x, z)),
        neg(_product_interval(y, z)),
        (s_lo[0] + s_lo[1], s_hi[0] + s_hi[1]),
    ]
    arr = np.array(ivl, dtype=float)
    return arr[:, 0].copy(), arr[:, 1].copy()


def interval_abs_bound(w: FloatArray, phi_lo: FloatArray, phi_hi: FloatArray) -> FloatArray:
    r""":math:`\max |w\cdot\varphi|` over :math:`\varphi` in the box ``[phi_lo, phi_hi]`` (last axis of ``w``)."""
    a, b = w * phi_lo, w * phi_hi
    lo = np.minimum(a, b).sum(axis=-1)
    hi = np.maximum(a, b).sum(axis=-1)
    return np.maximum(np.abs(lo), np.abs(hi))


def scale_abs_bound(c: FloatArray, contrib: FloatArray, s_lo: float, s_hi: float) -> FloatArray:
    r""":math:`\max_{s_l \in [s_{lo}, s_{hi}]} |c - \sum_l s_l b_l|` with ``contrib`` = :math:`b` on the last axis (exact:
    the expression is affine in each :math:`s_l`)."""
    lo = np.minimum(s_lo * contrib, s_hi * contrib).sum(axis=-1)
    hi = np.maximum(s_lo * contrib, s_hi * contrib).sum(axis=-1)
    return np.maximum(np.abs(c - lo), np.abs(c - hi))


class PayloadKinematics(NamedTuple):
    """Kinematics of the payload's body at one measured state (world-aligned axes), for Lemma 6."""

    J0: FloatArray  # (3, n): translational Jacobian of the centre c0 of the payload's box
    Jw: FloatArray  # (3, n): angular Jacobian of the body
    alpha0: FloatArray  # (3,): classical acceleration of c0 at zero joint acceleration
    spin: float  # |ω̇ at zero joint acceleration| + |ω|², so that |α_c − α_0| <= spin·|δ|
    gravity: FloatArray  # (3,): g of the model


class StateTerms(NamedTuple):
    """Regressor pieces at one measured state, computed once and shared by every candidate model."""

    Y0: FloatArray  # (n, 10 nb): Y(x_m, 0), i.e. the bias h = C(q, dq) dq + g per parameter
    YM: FloatArray  # (n_k, n_i, 10 nb): column k of M per parameter (no gravity, no velocity)
    h_link: FloatArray  # (n, nb): URDF body l's contribution to h_i
    M_link: FloatArray  # (n_i, n_k, nb): URDF body l's contribution to M_ik
    N: FloatArray  # (n, n): M(q_m)^{-1} of the URDF model (armature included)
    kappa: float  # payload mass matrix <= kappa * M(q_m) (Lemma 1)
    kin: PayloadKinematics | None = None  # None without a payload


class ErrorBound(NamedTuple):
    """Result of :func:`model_error` for one candidate model :math:`\\hat\\theta`."""

    M_hat: FloatArray
    h_hat: FloatArray
    a_box: FloatArray  # \bar A: the effort-feasible half-width used, c·A
    scale: float  # c
    rho: FloatArray  # torque residual bound incl. the push, per joint
    eps_model: FloatArray  # ε^m


class Preconditioned(NamedTuple):
    r"""Lemmas 3 and 5 (§8.2) at one state and model; :math:`R = M_c(q_m)^{-1}`, :math:`P = RM_p`."""

    RMh: FloatArray  # R M̂
    P_lo: FloatArray  # entrywise interval of P over the set
    P_hi: FloatArray
    K: FloatArray  # >= |P - I|
    IK: FloatArray | None  # (I - K)^{-1}, None unless rho(K) < 1
    D_M: FloatArray  # |R M̂ - [P]|
    D_h: FloatArray  # |R ĥ - [R h_p]| + |R| e  (>= |β|)
    beta_lo: FloatArray  # interval of β = R(ĥ - h_p) + R τ_ext
    beta_hi: FloatArray

    def error(self, m: FloatArray) -> FloatArray:
        r"""Lemma 3: :math:`|a^{(m)} - a^*| \le (I - K)^{-1}(D_M m + D_h)` for :math:`|a^*| \le m`."""
        if self.IK is None:
            return np.full_like(self.D_h, np.inf)
        return self.IK @ (self.D_M @ m + self.D_h)

    def magnitude(self, m: FloatArray) -> FloatArray:
        r"""Lemma 5 (i): :math:`|a^{(m)}| \le (I - K)^{-1}(|RM̂|m + D_h)` for :math:`|a^*| \le m`."""
        if self.IK is None:
            return np.full_like(self.D_h, np.inf)
        return self.IK @ (np.abs(self.RMh) @ m + self.D_h)

    def command_limits(
        self, m: FloatArray, a_mag: FloatArray, lower: FloatArray, upper: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        r"""Lemma 5 (ii): commands :math:`a^*_j` in the returned interval give :math:`\ell_j \le a^{(m)}_j \le u_j`
        (``lower``, ``upper``) for every plant, when :math:`|a^*| \le m` and :math:`|a^{(m)}| \le` ``a_mag``.

        Row :math:`j` of :math:`Pa = RM̂a^* + \beta` is :math:`P_{jj}a_j = g_ja^*_j + n_j` with
        :math:`g = \mathrm{diag}(RM̂)`, :math:`|n_j - \beta_j| \le o_j = \sum_{k\ne j}|RM̂|_{jk}m_k +
        \max|[P]_{jk}|\,a_{mag,k}`; :math:`P_{jj} \in [p_{lo}, p_{hi}]` with :math:`p_{lo} > 0` keeps the sign, so
        the upper limit is :math:`(u_j p - o_j - \beta_{hi,j})/g_j`, :math:`p = p_{lo}` if :math:`u_j \ge 0` else
        :math:`p_{hi}`. Empty (``+inf``, ``-inf``) on a joint where :math:`p_{lo} \le 0` or :math:`g_j \le 0`."""
        p_lo, p_hi, g, o = self._row(m, a_mag)
        with np.errstate(invalid="ignore", over="ignore"):
            u_t = np.where(upper >= 0, upper * p_lo, upper * p_hi)
            l_t = np.where(lower <= 0, lower * p_lo, lower * p_hi)
            hi = (u_t - o - self.beta_hi) / g
            lo = (l_t + o - self.beta_lo) / g
        ok = (p_lo > 0) & (g > 0) & np.isfinite(o)
        return np.where(ok, lo, np.inf), np.where(ok, hi, -np.inf)

    def braking_capacity(self, m: FloatArray, a_mag: FloatArray) -> FloatArray:
        r"""Lemma 5 (ii) read the other way: the largest :math:`D_j` such that :math:`a^*_j = -m_j` gives
        :math:`a^{(m)}_j \le -D_j` and :math:`a^*_j = m_j` gives :math:`a^{(m)}_j \ge D_j`, for every plant
        (negative: not even 0 can be guaranteed). ``-inf`` where the row bound does not apply."""
        p_lo, p_hi, g, o = self._row(m, a_mag)
        with np.errstate(invalid="ignore", divide="ignore"):
            up = g * m - o - self.beta_hi  # a* = -m: P_jj a_j <= -up
            dn = g * m - o + self.beta_lo  # a* = +m: P_jj a_j >= dn
            cap = np.minimum(np.where(up >= 0, up / p_hi, up / p_lo), np.where(dn >= 0, dn / p_hi, dn / p_lo))
        return np.where((p_lo > 0) & (g > 0) & np.isfinite(cap), cap, -np.inf)

    def _row(self, m: FloatArray, a_mag: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Row :math:`j` of Lemma 5: :math:`p_{lo}, p_{hi}, g` and the coupling :math:`o`."""
        g = np.diag(self.RMh)
        P_off = np.maximum(np.abs(self.P_lo), np.abs(self.P_hi))
        with np.errstate(invalid="ignore"):
            o = P_off @ a_mag - np.diag(P_off) * a_mag + np.abs(self.RMh) @ m - np.abs(g) * m
        return np.diag(self.P_lo), np.diag(self.P_hi), g, o


class PayloadForce(NamedTuple):
    r"""Lemma 6 (§8.2) at one state, the set's centre as model: the payload as a force at a point.

    :math:`|a^{(m)}_j - a^*_j| \le \varepsilon^{(1)}_j + \varepsilon^{(2)}_j` for :math:`|a^*| \le m` (:meth:`error`):
    :math:`\varepsilon^{(1)}` is Lemma 2 on the residual of the scales, the push and the centre's offset,
    :math:`\varepsilon^{(2)}_j = \nu_j(\tfrac{\bar m}{2}|u| + \bar m|\Delta u|)` the payload's force."""

    N: FloatArray  # M(q_m)^{-1} of the URDF model (Lemma 2)
    sigma: float
    upper: float
    rho_h: FloatArray  # |h_sc − h_s| over the scales, push included
    W: FloatArray  # |M_sc − M_s| over the scales (armature excluded, it is not scaled)
    nu: FloatArray  # >= |row_j(M_s^{-1} J_c^T)| over the scales and the box
    IR: FloatArray  # (I − K_s)^{-1}|M_sc^{-1}| >= |M_s^{-1}| entrywise
    J0: FloatArray
    alpha_g: FloatArray  # α_0 − g
    absJ0: FloatArray  # |J_0|
    u0: FloatArray  # |α_0 − g|
    absJw: FloatArray  # |J_ω|
    jw: FloatArray  # column norms of J_ω
    spin: float
    d: float  # max |c − c0| over the box
    m_bar: float

    def error(self, m: FloatArray, a_star: FloatArray | None = None) -> FloatArray:
        r""":math:`\varepsilon^{(1)} + \varepsilon^{(2)}` of Lemma 6 for :math:`|a^*| \le m`, or for the one command
        ``a_star`` (then :math:`m = |a^*|` and :math:`u` is exact)."""
        h = 0.5 * self.m_bar
        if a_star is not None:
            m = np.abs(a_star)
            u = float(np.linalg.norm(self.J0 @ a_star + self.alpha_g))
        else:
            u = float(np.linalg.norm(self.u0 + self.absJ0 @ m))  # >= |u|, u = J_0 a* + α_0 − g
        du = self.d * (float(np.linalg.norm(self.absJw @ m)) + self.spin)  # >= |Δu|
        z = self.rho_h + self.W @ m + h * self.jw * self.d * u  # >= |r_s − (m̄/2) E^T u|
        x = self.IR @ z  # >= |M_s^{-1} z|
        Jx = float(np.linalg.norm(self.absJ0 @ x)) + self.d * float(
            np.linalg.norm(self.absJw @ x)
        )  # >= |J_c M_s^{-1}z|
        e1 = np.minimum(acceleration_error(self.N, z, self.sigma, self.upper), x + self.nu * self.m_bar * Jx)
        return e1 + self.nu * (h * u + self.m_bar * du)


class ModelAtState(NamedTuple):
    r"""The bounds of §8.2 for one model at one measured state, as functions of the magnitude bound :math:`m`
    on the command (:math:`|a^*| \le m`); built by :meth:`PlantSet.at`."""

    M_hat: FloatArray
    h_hat: FloatArray
    rho_h: FloatArray  # torque residual at a* = 0, push included (Lemma 2's box, ρ = ρ_h + W m)
    W: FloatArray
    N: FloatArray  # M(q_m)^{-1} of the URDF model
    sigma: float
    upper: float  # s̄ + κ of Lemma 1
    effort: FloatArray
    pc: Preconditioned
    pf: PayloadForce | None = None  # Lemma 6, for the set's centre as model with a payload

    def effort_scale(self, A: FloatArray) -> float:
        """Proposition 5: the largest :math:`c \\le 1` with :math:`|\\hat M|cA + |\\hat h| \\le \tau_{\\max}`."""
        with np.errstate(divide="ignore", invalid="ignore"):
            c_i = np.where(
                np.isfinite(self.effort), (self.effort - np.abs(self.h_hat)) / (np.abs(self.M_hat) @ A), np.inf
            )
        # 1 - 1e-12: c·A must pass fits_effort, which rounding at the tight row would otherwise miss by an ulp
        c = float(np.min(c_i)) * (1.0 - 1e-12)
        return float(np.clip(c, 0.0, 1.0)) if np.isfinite(c) else 1.0

    def fits_effort(self, m: FloatArray) -> bool:
        """Proposition 5 for the box :math:`m`: every :math:`|a^*| \\le m` gives :math:`|\tau| \\le \tau_{\\max}`."""
        need = np.abs(self.M_hat) @ m + np.abs(self.h_hat)
        return bool(np.all(~np.isfinite(self.effort) | (need <= self.effort)))

    def rho(self, m: FloatArray) -> FloatArray:
        """Lemma 2's torque box :math:`\rho` for :math:`|a^*| \\le m`."""
        return self.rho_h + self.W @ m

    def error(self, m: FloatArray) -> FloatArray:
        """:math:`\varepsilon^m = \\min(\varepsilon^{cs}, \varepsilon^{pc})` (Lemmas 2 and 3) for :math:`|a^*| \\le m`."""
        eps = np.minimum(acceleration_error(self.N, self.rho(m), self.sigma, self.upper), self.pc.error(m))
        return eps if self.pf is None else np.minimum(eps, self.pf.error(m))

    def over_period(
        self,
        m: FloatArray,
        G_q: FloatArray,
        G_v: FloatArray,
        dq: FloatArray,
        eps_q: FloatArray,
        eps_v: FloatArray,
        T: float,
    ) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]:
        r"""For the box :math:`|a^*| \le m`: :math:`\varepsilon^m` (Lemmas 2–3), the bound on :math:`|a^{(m)}|` (Lemma 5
        (i)) and the drift :math:`\eta` over the period with its consistency (Lemma 4), as the filter and the
        design use them."""
        eps = self.error(m)
        a_mag = self.magnitude(m, eps)
        eta, consistent = drift(G_q, G_v, dq, a_mag, eps_q, eps_v, T)
        return eps, a_mag, eta, consistent

    def magnitude(self, m: FloatArray, eps: FloatArray) -> FloatArray:
        """A bound on the plant's :math:`|a^{(m)}|`: the smaller of :math:`m + \varepsilon^m` and Lemma 5 (i)."""
        return np.minimum(m + eps, self.pc.magnitude(m))


class PlantSet:
    """The declared set of :class:`~pinbarrier.safety.Uncertainty` on one robot, with the per-state bounds."""

    def __init__(self, robot: Robot, uncertainty: Uncertainty) -> None:
        self.robot = robot
        self.uncertainty = uncertainty
        self.nb = robot.n_parameters // 10
        self.theta_blocks = robot.theta.reshape(self.nb, 10)
        self.armature = np.asarray(robot.model.armature, dtype=float).copy()
        self.phi_lo, self.phi_hi = payload_monomials(uncertainty.com_lower, uncertainty.com_upper)
        self.L = uncertainty.payload_body
        self.theta_center = uncertainty.center_theta(robot)
        self.center_robot = robot.with_parameters(self.theta_center)
        lo, hi = np.asarray(uncertainty.com_lower), np.asarray(uncertainty.com_upper)
        self._corners = [np.where(np.array(bits) == 1, hi, lo) for bits in np.ndindex(2, 2, 2)]
        self._eye = np.eye(robot.nv)
        self._zero = np.zeros(robot.nv)
        self._c0 = 0.5 * (lo + hi)  # the payload's box centre, where the set's centre model puts half the payload
        self._delta = float(np.linalg.norm(0.5 * (hi - lo)))  # max |c - c0| over the box

    def terms(self, q: ArrayLike, dq: ArrayLike) -> StateTerms:
        """:class:`StateTerms` at the measured state (``n + 1`` regressor calls)."""
        r, n = self.robot, self.robot.nv
        qc = r.configuration(np.asarray(q, dtype=float))
        Y0 = pin.computeJointTorqueRegressor(r.model, r.data, qc, np.asarray(dq, dtype=float), self._zero).copy()
        YM = np.empty((n, n, 10 * self.nb))
        for k in range(n):
            YM[k] = pin.computeJointTorqueRegressor(r._model_nog, r._data_nog, qc, self._zero, self._eye[k])
        tb = self.theta_blocks
        h_link = np.einsum("ilp,lp->il", Y0.reshape(n, self.nb, 10), tb)
        M_link = np.einsum("kilp,lp->ikl", YM.reshape(n, n, self.nb, 10), tb)
        M = M_link.sum(axis=2) + np.diag(self.armature)
        N = np.linalg.inv(0.5 * (M + M.T))
        if self.uncertainty.payload_mass == 0:
            return StateTerms(Y0, YM, h_link, M_link, N, 0.0, None)
        pin.computeJointJacobians(r.model, r.data, qc)  # once, for both kappa and the payload's kinematics
        kappa = self.payload_kappa(N)
        return StateTerms(Y0, YM, h_link, M_link, N, kappa, self.payload_kinematics(qc, np.asarray(dq, dtype=float)))

    def payload_kinematics(self, qc: FloatArray, dq: FloatArray) -> PayloadKinematics:
        """:class:`PayloadKinematics` of the payload's body at the configuration ``qc`` and velocity ``dq``, after
        ``computeJointJacobians`` at ``qc`` (:meth:`terms` does it)."""
        r, jid, frame = self.robot, self.L + 1, pin.LOCAL_WORLD_ALIGNED
        pin.forwardKinematics(r.model, r.data, qc, dq, self._zero)
        J = pin.getJointJacobian(r.model, r.data, jid, frame)
        acc = pin.getClassicalAcceleration(r.model, r.data, jid, frame)
        w = pin.getVelocity(r.model, r.data, jid, frame).angular
        rc = r.data.oMi[jid].rotation @ self._c0  # c0 in world-aligned axes, from the joint's origin
        J0 = J[:3] - pin.skew(rc) @ J[3:]
        alpha0 = acc.linear + np.cross(acc.angular, rc) + np.cross(w, np.cross(w, rc))
        spin = float(np.linalg.norm(acc.angular) + w @ w)
        return PayloadKinematics(J0, J[3:].copy(), alpha0, spin, r.model.gravity.linear.copy())

    def payload_force(self, terms: StateTerms) -> PayloadForce | None:
        r"""Lemma 6's pieces at one state (:class:`PayloadForce`), or None without a payload or where
        :math:`\rho(|P^s - I|) \ge 1` (:math:`P^s = M_{sc}^{-1}M_s` over the scales)."""
        kin, u = terms.kin, self.uncertainty
        if kin is None or u.payload_mass == 0:
            return None
        s_lo, s_hi = u.scale
        s_c = 0.5 * (s_lo + s_hi)
        arm = np.diag(self.armature)
        M_sc = s_c * terms.M_link.sum(axis=2)
        R = np.linalg.inv(M_sc + arm)
        no_payload = (self.phi_lo, self.phi_hi)
        P_lo, P_hi = _plant_interval(np.einsum("ji,ikl->jkl", R, terms.M_link), s_lo, s_hi, None, 0.0, no_payload)
        K = np.maximum(np.abs(P_hi + R @ arm - self._eye), np.abs(P_lo + R @ arm - self._eye))
        IK = _neumann_inverse(K)  # >= |(P^s)^{-1}| entrywise (Neumann series)
        if IK is None:
            return None
        d = self._delta
        nu = IK @ (np.linalg.norm(R @ kin.J0.T, axis=1) + d * np.linalg.norm(R @ kin.Jw.T, axis=1))
        return PayloadForce(
            N=terms.N,
            sigma=u.sigma,
            upper=max(s_hi, 1.0) + terms.kappa,
            rho_h=scale_abs_bound(s_c * terms.h_link.sum(axis=1), terms.h_link, s_lo, s_hi) + u.push,
            W=scale_abs_bound(M_sc, terms.M_link, s_lo, s_hi),
            nu=nu,
            IR=IK @ np.abs(R),
            J0=kin.J0,
            alpha_g=kin.alpha0 - kin.gravity,
            absJ0=np.abs(kin.J0),
            u0=np.abs(kin.alpha0 - kin.gravity),
            absJw=np.abs(kin.Jw),
            jw=np.linalg.norm(kin.Jw, axis=0),
            spin=kin.spin,
            d=d,
            m_bar=u.payload_mass,
        )

    def preconditioned(self, terms: StateTerms, M_hat: FloatArray, h_hat: FloatArray) -> Preconditioned:
        r"""The pieces of Lemmas 3 and 5 (§8.2) at one state for the model :math:`(\hat M, \hat h)`: with
        :math:`R = M_c(q_m)^{-1}`, the intervals of :math:`RM_p` and :math:`R h_p` over the set (exact in the scales,
        interval-bounded in the payload's centre) and what follows from them."""
        u = self.uncertainty
        s_lo, s_hi = u.scale
        M_c = np.einsum("kip,p->ik", terms.YM, self.theta_center) + np.diag(self.armature)
        R = np.linalg.inv(0.5 * (M_c + M_c.T))
        m_max, phi, L = u.payload_mass, (self.phi_lo, self.phi_hi), self.L
        RM_l = np.einsum("ji,ikl->jkl", R, terms.M_link)
        RW_M = np.einsum("ji,kip->jkp", R, terms.YM[:, :, 10 * L : 10 * L + 10])
        P_lo, P_hi = _plant_interval(RM_l, s_lo, s_hi, RW_M, m_max, phi)
        RD = R * self.armature  # R @ diag(armature)
        P_lo, P_hi = P_lo + RD, P_hi + RD
        eye = self._eye
        K = np.maximum(np.abs(P_hi - eye), np.abs(P_lo - eye))
        RMh = R @ M_hat
        D_M = np.maximum(np.abs(RMh - P_lo), np.abs(RMh - P_hi))
        h_lo, h_hi = _plant_interval(R @ terms.h_link, s_lo, s_hi, R @ terms.Y0[:, 10 * L : 10 * L + 10], m_max, phi)
        Rhh = R @ h_hat
        Re = np.abs(R) @ u.push
        IK = _neumann_inverse(K)
        return Preconditioned(
            RMh=RMh,
            P_lo=P_lo,
            P_hi=P_hi,
            K=K,
            IK=IK,
            D_M=D_M,
            D_h=np.maximum(np.abs(Rhh - h_lo), np.abs(Rhh - h_hi)) + Re,
            beta_lo=Rhh - h_hi - Re,
            beta_hi=Rhh - h_lo + Re,
        )

    def at(self, terms: StateTerms, theta_model: ArrayLike) -> ModelAtState:
        """The bounds of §8.2 for the model ``theta_model`` at the state of ``terms``, as functions of the
        command's magnitude bound :math:`m` (:class:`ModelAtState`)."""
        u = self.uncertainty
        M_hat, h_hat = self.model(terms, theta_model)
        s_lo, s_hi = u.scale
        rho_h = scale_abs_bound(h_hat, terms.h_link, s_lo, s_hi) + u.push
        W = scale_abs_bound(M_hat - np.diag(self.armature), terms.M_link, s_lo, s_hi)  # (n_i, n_k)
        if u.payload_mass > 0:
            L = self.L
            w_h = terms.Y0[:, 10 * L : 10 * L + 10]  # (n, 10)
            w_M = terms.YM[:, :, 10 * L : 10 * L + 10]  # (k, i, 10)
            rho_h = rho_h + u.payload_mass * interval_abs_bound(w_h, self.phi_lo, self.phi_hi)
            W = W + u.payload_mass * interval_abs_bound(w_M, self.phi_lo, self.phi_hi).T
        return ModelAtState(
            M_hat=M_hat,
            h_hat=h_hat,
            rho_h=rho_h,
            W=W,
            N=terms.N,
            sigma=u.sigma,
            upper=max(u.scale[1], 1.0) + terms.kappa,
            effort=self.robot.effort_limit,
            pc=self.preconditioned(terms, M_hat, h_hat),
            # Lemma 6 takes the torque to be the set centre's; for any other model only Lemmas 2, 3 and 5 hold
            pf=self.payload_force(terms) if np.array_equal(theta_model, self.theta_center) else None,
        )

    def payload_kappa(self, N: FloatArray) -> float:
        r""":math:`\kappa` with :math:`M_{pay}(q) \preceq \kappa M(q)` for every payload of the set (§8.2, Lemma 1):
        :math:`m_{\max}\max_c \lambda_{\max}(J_c N J_c^T)`, :math:`J_c` the point's translational Jacobian; the
        maximum over the centre box is at a corner (the map is convex in :math:`c`). After ``computeJointJacobians``
        at the state's configuration (:meth:`terms` does it)."""
        u, r = self.uncertainty, self.robot
        if u.payload_mass == 0:
            return 0.0
        jid = self.L + 1
        J = pin.getJointJacobian(r.model, r.data, jid, pin.LOCAL)
        best = 0.0
        for c in self._corners:
            Jc = J[:3] - pin.skew(c) @ J[3:]
            best = max(best, float(np.linalg.eigvalsh(Jc @ N @ Jc.T)[-1]))
        return u.payload_mass * best

    def model(self, terms: StateTerms, theta: ArrayLike) -> tuple[FloatArray, FloatArray]:
        r""":math:`(\hat M(q_m), \hat h(x_m))` of the parameters ``theta`` from the shared regressor pieces."""
        th = np.asarray(theta, dtype=float)
        return np.einsum("kip,p->ik", terms.YM, th) + np.diag(self.armature), terms.Y0 @ th

    def model_error(self, terms: StateTerms, theta_model: ArrayLike, accel_limit: ArrayLike) -> ErrorBound:
        r"""Torque residual and acceleration error bounds for the model ``theta_model`` over the effort-feasible box
        :math:`\bar A = cA` (§8.2, Lemmas 2–3, Proposition 5)."""
        ms = self.at(terms, theta_model)
        scale = ms.effort_scale(np.asarray(accel_limit, dtype=float))
        a_box = scale * np.asarray(accel_limit, dtype=float)
        return ErrorBound(ms.M_hat, ms.h_hat, a_box, scale, ms.rho(a_box), ms.error(a_box))


def _neumann_inverse(K: FloatArray) -> FloatArray | None:
    r""":math:`(I - K)^{-1} = \sum_i K^i \ge 0` for :math:`K \ge 0` with spectral radius below 1, else None (also
    None when round-off leaves a negative entry)."""
    if np.max(np.abs(np.linalg.eigvals(K))) >= 1.0:
        return None
    IK = np.asarray(np.linalg.inv(np.eye(K.shape[0]) - K), dtype=np.float64)
    return None if (IK < -1e-12).any() else IK


def _plant_interval(
    contrib: FloatArray,
    s_lo: float,
    s_hi: float,
    pay_w: FloatArray | None,
    m_max: float,
    phi: tuple[FloatArray, FloatArray],
) -> tuple[FloatArray, FloatArray]:
    r"""Interval of :math:`\sum_l s_l b_l + m\,w\cdot\varphi(c)` over the set (``contrib`` = :math:`b` on the last axis)."""
    lo = np.minimum(s_lo * contrib, s_hi * contrib).sum(axis=-1)
    hi = np.maximum(s_lo * contrib, s_hi * contrib).sum(axis=-1)
    if pay_w is not None and m_max > 0:
        a, b = pay_w * phi[0], pay_w * phi[1]
        p_lo, p_hi = np.minimum(a, b).sum(axis=-1), np.maximum(a, b).sum(axis=-1)
        lo = lo + np.minimum(0.0, m_max * p_lo)
        hi = hi + np.maximum(0.0, m_max * p_hi)
    return lo, hi


def acceleration_error(N: FloatArray, rho: FloatArray, sigma: float, upper: float) -> FloatArray:
    r""":math:`\varepsilon^m_j`, a bound on :math:`|(M_p^{-1}w)_j|` for every :math:`|w| \le \rho` and every
    :math:`\sigma M \preceq M_p \preceq \bar s M` (§8.2, Lemma 2), :math:`N = M^{-1}`: the smaller of

    * :math:`\sigma^{-1}\sqrt{N_{jj}\,\rho^T|N|\rho}` (Cauchy–Schwarz in the :math:`M_p^{-1}` inner product), and
    * :math:`\gamma^{-1}\big((|N|\rho)_j + \tfrac{\delta}{1-\delta}\sqrt{N_{jj}\,\rho^T|N|\rho}\big)` with
      :math:`\gamma = (\sigma + \bar s)/2`, :math:`\delta = (\bar s - \sigma)/(\bar s + \sigma)` (expansion about
      :math:`\gamma M`).
    """
    absN = np.abs(N)
    cs = np.sqrt(np.diag(N) * (rho @ absN @ rho))
    gamma = 0.5 * (sigma + upper)
    delta = (upper - sigma) / (upper + sigma)
    around = (absN @ rho + delta / (1.0 - delta) * cs) / gamma
    return np.minimum(cs / sigma, around)


def drift_bound(
    G_q: FloatArray,
    G_v: FloatArray,
    dq: FloatArray,
    a_box: FloatArray,
    eps_model: FloatArray,
    eps_q: FloatArray,
    eps_v: FloatArray,
    T: float,
    beta: float = 0.5,
) -> tuple[FloatArray, NDArray[np.bool_]]:
    r"""Drift :math:`\eta = G_q\Delta q + G_v\Delta v` of the acceleration within one period (§8.3, Assumption A2).

    The excursion radii are taken for :math:`|a_j| \le \bar a_j = (1 + \beta)(\bar A_j + \varepsilon^m_j)`:
    :math:`\Delta q = \varepsilon_q + (|\dot q_m| + \varepsilon_v)T + \bar aT^2/2`,
    :math:`\Delta v = \varepsilon_v + \bar aT`. Returns ``(eta, consistent)`` where ``consistent`` is
    :math:`\eta_j < \beta(\bar A_j + \varepsilon^m_j)` (then :math:`|a_j| < \bar a_j` indeed; otherwise the
    state is not certified).
    """
    a_bar = (1.0 + beta) * (a_box + eps_model)
    dQ = eps_q + (np.abs(dq) + eps_v) * T + 0.5 * a_bar * T**2
    dV = eps_v + a_bar * T
    eta = G_q @ dQ + G_v @ dV
    return eta, eta < beta * (a_box + eps_model)


def drift(
    G_q: FloatArray,
    G_v: FloatArray,
    dq: FloatArray,
    a_mag: FloatArray,
    eps_q: FloatArray,
    eps_v: FloatArray,
    T: float,
    beta: float = 0.5,
) -> tuple[FloatArray, NDArray[np.bool_]]:
    r""":func:`drift_bound` for a bound ``a_mag`` on :math:`|a^{(m)}|`. Any larger number bounds it too, so where
    Lemma 4's consistency :math:`\eta_j < \beta\,\bar a_j` fails the bound is raised to :math:`2\eta_j/\beta`
    and the drift recomputed (the drift grows only by :math:`(G_qT^2/2 + G_vT)` times the raise, tiny for a
    short period)."""
    a = np.asarray(a_mag, dtype=float)
    for _ in range(10):  # each raise can make another joint's drift inconsistent; a few rounds settle it
        eta, ok = drift_bound(G_q, G_v, dq, a, np.zeros_like(a), eps_q, eps_v, T, beta)
        if ok.all():
            break
        a = np.where(ok, a, np.maximum(a, 2.0 * eta / beta))
    return eta, ok
