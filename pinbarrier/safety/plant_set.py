r"""Bounds on the acceleration error over the declared plant set (``docs/theory.md`` §8.2–8.3).

At the measured state :math:`x_m = (q_m, \dot q_m)` the layer applies
:math:`\tau = Y(x_m, a^*)\hat\theta = \hat M(q_m)a^* + \hat h(x_m)` (``Y`` the regressor with
:math:`\dot q_r = \dot q`, i.e. :math:`Y\theta = ` RNEA). The acceleration a plant :math:`\theta_p` of
the set would have at :math:`x_m` under :math:`\tau + \tau_{ext}` is

.. math:: a^{(m)} = a^* + M_p(q_m)^{-1}\big(\underbrace{Y(x_m, a^*)(\hat\theta - \theta_p)}_{r} + \tau_{ext}\big).

:func:`torque_box` bounds :math:`|r_i| + e_i \le \rho_i` over every :math:`s_l`, payload mass and
centre of the set and every :math:`|a^*_k| \le \bar A_k` (exact per link, interval arithmetic for the
payload's centre); :func:`acceleration_error` (Lemma 2) turns it into
:math:`|a^{(m)}_j - a^*_j| \le \varepsilon^m_j = \sigma^{-1}\sqrt{N_{jj}\,\rho^T|N|\rho}` with
:math:`N = M(q_m)^{-1}` of the URDF model, using :math:`M_p \succeq \sigma M` (each body's
contribution :math:`J_l^T I_l J_l` is PSD and is scaled by :math:`s_l \ge \sigma`; the payload's is PSD).
Lemma 3 and 5 are :func:`preconditioned_terms` and the ``pc_*`` functions, Lemma 6 :func:`payload_force_terms`
and ``pf_*``.

Every bound is one numba-compiled function over float arrays (:func:`pinbarrier.kernels.jit`): the
NamedTuple methods below call it, and so do the filter's search (:mod:`.filter`) and the design
(:mod:`.design`), so each is written once. The kinematic terms (:meth:`PlantSet.raw_terms`: the bias regressor and
the bodies' Jacobians, from which :func:`body_mass` sums the mass matrix and :func:`body_regressor` gives the
payload body's share of its regressor) come from the robot's compiled chain (:mod:`pinbarrier.chain`) in one call,
or from Pinocchio's where the chain does not reproduce them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..chain import BiasTerms, inertia_times
from ..kernels import jit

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


@jit
def matvec(A, x, absolute=False):  # type: ignore[no-untyped-def]
    """:math:`Ax`, or :math:`|A|x` without forming :math:`|A|`, as a loop: numpy's ``@`` on a 7×7 array costs 3× more
    in a compiled kernel (BLAS call, allocation)."""
    out = np.empty(A.shape[0])
    for i in range(A.shape[0]):
        s = 0.0
        for k in range(A.shape[1]):
            s += (abs(A[i, k]) if absolute else A[i, k]) * x[k]
        out[i] = s
    return out


@jit
def norm3(x):  # type: ignore[no-untyped-def]
    """Euclidean norm of a short vector, as a loop."""
    s = 0.0
    for i in range(x.shape[0]):
        s += x[i] * x[i]
    return np.sqrt(s)


@jit
def box_sum(w, lo, hi):  # type: ignore[no-untyped-def]
    r"""Interval ``(lo, hi)`` of :math:`\sum_l w_l x_l` over the box :math:`x_l \in [lo_l, hi_l]`, the sum over the last
    axis of ``w`` (exact: the sum is affine in each :math:`x_l`)."""
    flat = np.ascontiguousarray(w).reshape((-1, w.shape[-1]))
    s_lo, s_hi = np.empty(flat.shape[0]), np.empty(flat.shape[0])
    for r in range(flat.shape[0]):
        a, b = 0.0, 0.0
        for k in range(flat.shape[1]):
            x, y = flat[r, k] * lo[k], flat[r, k] * hi[k]
            a += min(x, y)
            b += max(x, y)
        s_lo[r], s_hi[r] = a, b
    return s_lo.reshape(w.shape[:-1]), s_hi.reshape(w.shape[:-1])


@jit
def interval_abs_bound(w, phi_lo, phi_hi):  # type: ignore[no-untyped-def]
    r""":math:`\max |w\cdot\varphi|` over :math:`\varphi` in the box ``[phi_lo, phi_hi]`` (last axis of ``w``)."""
    lo, hi = box_sum(w, phi_lo, phi_hi)
    return np.maximum(np.abs(lo), np.abs(hi))


@jit
def scale_abs_bound(c, contrib, s_lo, s_hi):  # type: ignore[no-untyped-def]
    r""":math:`\max_{s_l \in [s_{lo}, s_{hi}]} |c - \sum_l s_l b_l|` with ``contrib`` = :math:`b` on the last axis (exact:
    the expression is affine in each :math:`s_l`)."""
    n_l = contrib.shape[-1]
    lo, hi = box_sum(contrib, np.full(n_l, s_lo), np.full(n_l, s_hi))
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
    Js: FloatArray  # (nb, 6, n): each body's Jacobian in its own frame (M of any parameters: model_terms)
    YM_L: FloatArray  # (n_k, n_i, 10): column k of M per parameter of the payload's body (zeros without one)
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
    IK: FloatArray  # (I - K)^{-1}; meaningful only if ``invertible``
    D_M: FloatArray  # |R M̂ - [P]|
    D_h: FloatArray  # |R ĥ - [R h_p]| + |R| e  (>= |β|)
    beta_lo: FloatArray  # interval of β = R(ĥ - h_p) + R τ_ext
    beta_hi: FloatArray
    invertible: bool = True  # rho(K) < 1 (else Lemmas 3 and 5 give no bound: +inf)

    def error(self, m: FloatArray) -> FloatArray:
        r"""Lemma 3: :math:`|a^{(m)} - a^*| \le (I - K)^{-1}(D_M m + D_h)` for :math:`|a^*| \le m`."""
        return pc_error(self, np.asarray(m, dtype=float))  # type: ignore[no-any-return]

    def magnitude(self, m: FloatArray) -> FloatArray:
        r"""Lemma 5 (i): :math:`|a^{(m)}| \le (I - K)^{-1}(|RM̂|m + D_h)` for :math:`|a^*| \le m`."""
        return pc_magnitude(self, np.asarray(m, dtype=float))  # type: ignore[no-any-return]

    def command_limits(
        self, m: FloatArray, a_mag: FloatArray, lower: FloatArray, upper: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        r"""Lemma 5 (ii): commands :math:`a^*_j` in the returned interval give :math:`\ell_j \le a^{(m)}_j \le u_j`
        (``lower``, ``upper``) for every plant, when :math:`|a^*| \le m` and :math:`|a^{(m)}| \le` ``a_mag``
        (:func:`pc_command_limits`)."""
        args = (np.asarray(x, dtype=float) for x in (m, a_mag, lower, upper))
        return pc_command_limits(self, *args)  # type: ignore[no-any-return]

    def braking_capacity(self, m: FloatArray, a_mag: FloatArray) -> FloatArray:
        r"""Lemma 5 (ii) read the other way: the largest :math:`D_j` such that :math:`a^*_j = -m_j` gives
        :math:`a^{(m)}_j \le -D_j` and :math:`a^*_j = m_j` gives :math:`a^{(m)}_j \ge D_j`, for every plant
        (negative: not even 0 can be guaranteed). ``-inf`` where the row bound does not apply."""
        return pc_braking_capacity(self, np.asarray(m, dtype=float), np.asarray(a_mag, dtype=float))  # type: ignore[no-any-return]

    def _row(self, m: FloatArray, a_mag: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Row :math:`j` of Lemma 5: :math:`p_{lo}, p_{hi}, g` and the coupling :math:`o` (:func:`pc_row`)."""
        return pc_row(self, np.asarray(m, dtype=float), np.asarray(a_mag, dtype=float))  # type: ignore[no-any-return]


@jit
def pc_error(pc, m):  # type: ignore[no-untyped-def]
    """:meth:`Preconditioned.error` (Lemma 3)."""
    if not pc.invertible:
        return np.full(m.shape[0], np.inf)
    return matvec(pc.IK, matvec(pc.D_M, m) + pc.D_h)


@jit
def pc_magnitude(pc, m):  # type: ignore[no-untyped-def]
    """:meth:`Preconditioned.magnitude` (Lemma 5 (i))."""
    if not pc.invertible:
        return np.full(m.shape[0], np.inf)
    return matvec(pc.IK, matvec(pc.RMh, m, True) + pc.D_h)


@jit
def pc_row(pc, m, a_mag):  # type: ignore[no-untyped-def]
    """Row :math:`j` of Lemma 5: :math:`p_{lo}, p_{hi}, g` and the coupling :math:`o`."""
    n = m.shape[0]
    p_lo, p_hi, g, o = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    for j in range(n):
        s = 0.0
        for k in range(n):
            if k != j:
                s += max(abs(pc.P_lo[j, k]), abs(pc.P_hi[j, k])) * a_mag[k] + abs(pc.RMh[j, k]) * m[k]
        o[j] = s
        p_lo[j], p_hi[j], g[j] = pc.P_lo[j, j], pc.P_hi[j, j], pc.RMh[j, j]
    return p_lo, p_hi, g, o


@jit
def pc_braking_capacity(pc, m, a_mag):  # type: ignore[no-untyped-def]
    """:meth:`Preconditioned.braking_capacity` (Lemma 5 (ii) read the other way)."""
    p_lo, p_hi, g, o = pc_row(pc, m, a_mag)
    up = g * m - o - pc.beta_hi  # a* = -m: P_jj a_j <= -up
    dn = g * m - o + pc.beta_lo  # a* = +m: P_jj a_j >= dn
    cap = np.minimum(np.where(up >= 0, up / p_hi, up / p_lo), np.where(dn >= 0, dn / p_hi, dn / p_lo))
    return np.where((p_lo > 0) & (g > 0) & np.isfinite(cap), cap, -np.inf)


@jit
def pc_command_limits(pc, m, a_mag, lower, upper):  # type: ignore[no-untyped-def]
    r"""Lemma 5 (ii) (:meth:`Preconditioned.command_limits`).

    Row :math:`j` of :math:`Pa = RM̂a^* + \beta` is :math:`P_{jj}a_j = g_ja^*_j + n_j` with
    :math:`g = \mathrm{diag}(RM̂)`, :math:`|n_j - \beta_j| \le o_j = \sum_{k\ne j}|RM̂|_{jk}m_k +
    \max|[P]_{jk}|\,a_{mag,k}`; :math:`P_{jj} \in [p_{lo}, p_{hi}]` with :math:`p_{lo} > 0` keeps the sign, so
    the upper limit is :math:`(u_j p - o_j - \beta_{hi,j})/g_j`, :math:`p = p_{lo}` if :math:`u_j \ge 0` else
    :math:`p_{hi}`. Empty (``+inf``, ``-inf``) on a joint where :math:`p_{lo} \le 0` or :math:`g_j \le 0`."""
    p_lo, p_hi, g, o = pc_row(pc, m, a_mag)
    n = m.shape[0]
    lo, hi = np.full(n, np.inf), np.full(n, -np.inf)
    for j in range(n):
        if p_lo[j] > 0 and g[j] > 0 and np.isfinite(o[j]):
            u_t = upper[j] * (p_lo[j] if upper[j] >= 0 else p_hi[j])
            l_t = lower[j] * (p_lo[j] if lower[j] <= 0 else p_hi[j])
            hi[j] = (u_t - o[j] - pc.beta_hi[j]) / g[j]
            lo[j] = (l_t + o[j] - pc.beta_lo[j]) / g[j]
    return lo, hi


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
        if a_star is None:
            return pf_error(self, np.asarray(m, dtype=float))  # type: ignore[no-any-return]
        a = np.asarray(a_star, dtype=float)
        return pf_bound(self, np.abs(a), float(np.linalg.norm(self.J0 @ a + self.alpha_g)))  # type: ignore[no-any-return]


@jit
def pf_error(pf, m):  # type: ignore[no-untyped-def]
    """:meth:`PayloadForce.error` for the box :math:`|a^*| \\le m`: :math:`|u| \\le |α_0 − g| + |J_0|m`."""
    return pf_bound(pf, m, norm3(pf.u0 + matvec(pf.absJ0, m)))


@jit
def pf_bound(pf, m, u):  # type: ignore[no-untyped-def]
    """Lemma 6's bound for :math:`|a^*| \\le m` given a bound ``u`` on :math:`|u|`, u = J_0 a* + α_0 − g."""
    h = 0.5 * pf.m_bar
    du = pf.d * (norm3(matvec(pf.absJw, m)) + pf.spin)  # >= |Δu|
    z = pf.rho_h + matvec(pf.W, m) + h * pf.jw * pf.d * u  # >= |r_s − (m̄/2) E^T u|
    x = matvec(pf.IR, z)  # >= |M_s^{-1} z|
    Jx = norm3(matvec(pf.absJ0, x)) + pf.d * norm3(matvec(pf.absJw, x))  # >= |J_c M_s^{-1}z|
    e1 = np.minimum(acceleration_error(pf.N, z, pf.sigma, pf.upper), x + pf.nu * pf.m_bar * Jx)
    return e1 + pf.nu * (h * u + pf.m_bar * du)


class ModelAtState(NamedTuple):
    r"""The bounds of §8.2 for one model at one measured state, as functions of the magnitude bound :math:`m`
    on the command (:math:`|a^*| \le m`); built by :meth:`PlantSet.at`. The methods are the compiled functions
    ``ms_*`` below (which the filter's search calls directly)."""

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
        return float(ms_effort_scale(self, np.asarray(A, dtype=float)))

    def fits_effort(self, m: FloatArray) -> bool:
        """Proposition 5 for the box :math:`m`: every :math:`|a^*| \\le m` gives :math:`|\tau| \\le \tau_{\\max}`."""
        return bool(ms_fits_effort(self, np.asarray(m, dtype=float)))

    def rho(self, m: FloatArray) -> FloatArray:
        """Lemma 2's torque box :math:`\rho` for :math:`|a^*| \\le m`."""
        return self.rho_h + self.W @ m

    def error(self, m: FloatArray) -> FloatArray:
        """:math:`\varepsilon^m = \\min(\varepsilon^{cs}, \varepsilon^{pc})` (Lemmas 2 and 3) for :math:`|a^*| \\le m`."""
        return ms_error(self, self.pf, np.asarray(m, dtype=float))  # type: ignore[no-any-return]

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
        args = (np.asarray(x, dtype=float) for x in (m, G_q, G_v, dq, eps_q, eps_v))
        return ms_over_period(self, self.pf, *args, float(T))  # type: ignore[no-any-return]

    def magnitude(self, m: FloatArray, eps: FloatArray) -> FloatArray:
        """A bound on the plant's :math:`|a^{(m)}|`: the smaller of :math:`m + \varepsilon^m` and Lemma 5 (i)."""
        return ms_magnitude(self, np.asarray(m, dtype=float), np.asarray(eps, dtype=float))  # type: ignore[no-any-return]


@jit
def ms_effort_scale(ms, A):  # type: ignore[no-untyped-def]
    """:meth:`ModelAtState.effort_scale` (Proposition 5)."""
    need = matvec(ms.M_hat, A, True)
    c = np.inf
    for i in range(A.shape[0]):
        if np.isfinite(ms.effort[i]):
            c = min(c, (ms.effort[i] - abs(ms.h_hat[i])) / need[i])
    if not np.isfinite(c):
        return 1.0
    # 1 - 1e-12: c·A must pass fits_effort, which rounding at the tight row would otherwise miss by an ulp
    return min(max(c * (1.0 - 1e-12), 0.0), 1.0)


@jit
def ms_fits_effort(ms, m):  # type: ignore[no-untyped-def]
    """:meth:`ModelAtState.fits_effort` (Proposition 5 for the box m)."""
    need = matvec(ms.M_hat, m, True)
    for i in range(m.shape[0]):
        if np.isfinite(ms.effort[i]) and not need[i] + abs(ms.h_hat[i]) <= ms.effort[i]:
            return False
    return True


@jit
def ms_error(ms, pf, m):  # type: ignore[no-untyped-def]
    """:meth:`ModelAtState.error`: the least of Lemmas 2, 3 and (``pf``, for the centre model) 6."""
    eps = np.minimum(acceleration_error(ms.N, ms.rho_h + matvec(ms.W, m), ms.sigma, ms.upper), pc_error(ms.pc, m))
    if pf is not None:
        eps = np.minimum(eps, pf_error(pf, m))
    return eps


@jit
def ms_magnitude(ms, m, eps):  # type: ignore[no-untyped-def]
    """:meth:`ModelAtState.magnitude`: the smaller of :math:`m + \varepsilon^m` and Lemma 5 (i)."""
    return np.minimum(m + eps, pc_magnitude(ms.pc, m))


@jit
def ms_over_period(ms, pf, m, G_q, G_v, dq, eps_q, eps_v, T):  # type: ignore[no-untyped-def]
    """:meth:`ModelAtState.over_period`."""
    eps = ms_error(ms, pf, m)
    a_mag = ms_magnitude(ms, m, eps)
    eta, consistent = drift(G_q, G_v, dq, a_mag, eps_q, eps_v, T)
    return eps, a_mag, eta, consistent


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
        self._corners = uncertainty.com_corners()
        self._push = np.asarray(uncertainty.push, dtype=float)
        self._zero = np.zeros(robot.nv)
        self._c0 = 0.5 * (lo + hi)  # the payload's box centre, where the set's centre model puts half the payload
        self._delta = float(np.linalg.norm(0.5 * (hi - lo)))  # max |c - c0| over the box
        self._gravity = np.array(robot.model.gravity.linear, dtype=float)
        self._no_payload = (np.eye(3), np.zeros(6), np.zeros(6))
        self.chain = robot.chain
        self._ws = self.chain.workspace() if self.chain is not None else None  # step_terms' arrays
        self._ws_state = b""  # the bytes of the float64 (q, dq) whose terms _ws holds
        # state_terms' arguments after Pinocchio's and before the model constants' armature, payload mass and body
        self.state_constants = (np.ascontiguousarray(self.theta_blocks, dtype=float), self._corners, self._c0)
        # model_at_state's and payload_force's arguments after the state's (fixed for the set)
        self.model_constants = (
            self.theta_center, self.armature, float(uncertainty.scale[0]), float(uncertainty.scale[1]), self._push,
            float(uncertainty.payload_mass), int(self.L), self.phi_lo, self.phi_hi, float(uncertainty.sigma),
            np.array(robot.effort_limit, dtype=float), self._gravity, self._delta,
        )  # fmt: skip

    def terms(self, q: ArrayLike, dq: ArrayLike) -> StateTerms:
        """:class:`StateTerms` at the measured state (the bias regressor and the bodies' Jacobians: :meth:`raw_terms`)."""
        raw = self.raw_terms(np.asarray(q, dtype=float), np.asarray(dq, dtype=float))
        YM_L, h_link, M_link, N, kappa, J0, Jw, alpha0, spin = state_terms(
            *raw, *self.state_constants, self.armature, float(self.uncertainty.payload_mass), int(self.L), self._gravity
        )
        kin = None
        if self.uncertainty.payload_mass > 0:
            kin = PayloadKinematics(J0, Jw, alpha0, spin, self._gravity)
        return StateTerms(raw[0], raw[1], YM_L, h_link, M_link, N, kappa, kin)

    def raw_terms(self, q: FloatArray, dq: FloatArray, out: BiasTerms | None = None) -> tuple[FloatArray, ...]:
        """What :func:`state_terms` takes from the kinematics at the measured state (float64 vectors): the bias
        regressor ``Y0`` (Pinocchio's ``computeJointTorqueRegressor(q, dq, 0)``), every body's Jacobian in its own
        frame ``Js`` (from which :func:`body_mass` sums the mass matrix) and, with a payload, its body's rotation,
        spatial acceleration at zero joint acceleration (gravity included) and velocity (placeholders without one).
        From the robot's compiled chain (into ``out``, new arrays if None), or from Pinocchio's calls where the chain
        does not reproduce them (:attr:`~pinbarrier.robot.Robot.chain`)."""
        chain = self.chain
        if chain is None:
            return self._pinocchio_terms(q, dq)
        return self._as_raw(chain.bias_terms(q, dq, int(self.L), out))

    def _as_raw(self, terms: BiasTerms) -> tuple[FloatArray, ...]:
        """The chain's terms as :meth:`raw_terms` gives them: the payload body's placeholders without a payload."""
        if self.uncertainty.payload_mass == 0:
            return (terms.Y0, terms.Js, *self._no_payload)
        return tuple(terms)

    def step_terms(self, q: FloatArray, dq: FloatArray) -> tuple[FloatArray, ...]:
        """:meth:`raw_terms` for the filter's step, in arrays reused from sample to sample; taken as they are where
        :meth:`law_terms` computed them at the same ``(q, dq)`` (one kinematics for the law and its layer)."""
        ws, kept = self._ws, self._ws_state
        self._ws_state = b""  # used once
        if ws is not None and kept == q.tobytes() + dq.tobytes():  # the same floats, bit for bit
            return self._as_raw(ws)
        return self.raw_terms(q, dq, ws)

    def law_terms(
        self, q: FloatArray, v_plus: FloatArray, v_minus: FloatArray, ddq_r: FloatArray, dq: FloatArray
    ) -> FloatArray | None:
        r"""The nominal law's Slotine–Li regressor :math:`Y = R(v_+, \ddot q_r) - R_0(v_-, 0)` at ``q`` and, from the
        same kinematics, this set's :meth:`raw_terms` at ``(q, dq)``, kept for the filter's next :meth:`step_terms`;
        None without a chain (the law then calls Pinocchio)."""
        chain, ws = self.chain, self._ws
        if chain is None or ws is None:
            return None
        Y = chain.law_terms(q, v_plus, v_minus, ddq_r, dq, int(self.L), ws)
        self._ws_state = q.tobytes() + dq.tobytes()
        return Y

    def _pinocchio_terms(self, q: FloatArray, dq: FloatArray) -> tuple[FloatArray, ...]:
        """:meth:`raw_terms` from Pinocchio's calls: one regressor call, ``computeJointJacobians`` and one
        ``getJointJacobian`` per body, and the payload body's placement, velocity and acceleration."""
        r, n = self.robot, self.robot.nv
        qc = r.configuration(q)
        Y0 = pin.computeJointTorqueRegressor(r.model, r.data, qc, dq, self._zero)
        Y0 = np.array(Y0, dtype=float).reshape(n, 10 * self.nb)  # (1, 10) comes back 1-D on a one-joint arm
        pin.computeJointJacobians(r.model, r.data, qc)
        Js = np.empty((self.nb, 6, n))
        for b in range(self.nb):  # one copy, into Js (a (6, 1) Jacobian comes back 1-D)
            Js[b] = pin.getJointJacobian(r.model, r.data, b + 1, pin.LOCAL).reshape(6, n)
        if self.uncertainty.payload_mass == 0:
            return (Y0, Js, *self._no_payload)
        # the regressor's pass at (q, dq, 0) left each body's velocity v and a_gf = a - X g (it starts from -g);
        # computeJointJacobians set oMi: no forwardKinematics pass is needed for the payload's body
        jid, d = self.L + 1, r.data  # getVelocity(LOCAL) is data.v[jid], read at a third of the indexing's cost
        v = pin.getVelocity(r.model, d, jid, pin.LOCAL).vector.copy()
        return Y0, Js, d.oMi[jid].rotation.copy(), d.a_gf[jid].vector.copy(), v

    def payload_force(self, terms: StateTerms) -> PayloadForce | None:
        r"""Lemma 6's pieces at one state (:class:`PayloadForce`), or None without a payload or where
        :math:`\rho(|P^s - I|) \ge 1` (:math:`P^s = M_{sc}^{-1}M_s` over the scales)."""
        kin = terms.kin
        if kin is None or self.uncertainty.payload_mass == 0:
            return None
        pf, ok = payload_force(
            terms.h_link,
            terms.M_link,
            terms.N,
            terms.kappa,
            kin.J0,
            kin.Jw,
            kin.alpha0,
            kin.spin,
            *self.model_constants,
        )
        return pf if ok else None

    def at(self, terms: StateTerms, theta_model: ArrayLike) -> ModelAtState:
        """The bounds of §8.2 for the model ``theta_model`` at the state of ``terms``, as functions of the
        command's magnitude bound :math:`m` (:class:`ModelAtState`)."""
        theta = np.ascontiguousarray(theta_model, dtype=float)
        ms = model_at_state(
            terms.Y0,
            terms.Js,
            terms.YM_L,
            terms.h_link,
            terms.M_link,
            terms.N,
            terms.kappa,
            theta,
            *self.model_constants,
        )
        # Lemma 6 takes the torque to be the set centre's; for any other model only Lemmas 2, 3 and 5 hold
        if np.array_equal(theta, self.theta_center):
            pf = self.payload_force(terms)
            if pf is not None:
                return ms._replace(pf=pf)
        return ms  # type: ignore[no-any-return]

    def model(self, terms: StateTerms, theta: ArrayLike) -> tuple[FloatArray, FloatArray]:
        r""":math:`(\hat M(q_m), \hat h(x_m))` of the parameters ``theta`` from the shared regressor pieces."""
        return model_terms(terms.Js, terms.Y0, np.asarray(theta, dtype=float), self.armature)  # type: ignore[no-any-return]

    def model_error(self, terms: StateTerms, theta_model: ArrayLike, accel_limit: ArrayLike) -> ErrorBound:
        r"""Torque residual and acceleration error bounds for the model ``theta_model`` over the effort-feasible box
        :math:`\bar A = cA` (§8.2, Lemmas 2–3, Proposition 5)."""
        ms = self.at(terms, theta_model)
        scale = ms.effort_scale(np.asarray(accel_limit, dtype=float))
        a_box = scale * np.asarray(accel_limit, dtype=float)
        return ErrorBound(ms.M_hat, ms.h_hat, a_box, scale, ms.rho(a_box), ms.error(a_box))


# ---------------------------------------------------------------------- compiled per-state math (numba)
@jit
def body_mass(J, p):  # type: ignore[no-untyped-def]
    r"""Body :math:`b`'s contribution :math:`M^b_{ik} = J_{b,k}^T I_b J_{b,i}` to the mass matrix, from its Jacobian ``J``
    in its own frame (rows: linear :math:`v`, angular :math:`\omega`) and its 10 dynamic parameters ``p``
    (Pinocchio's order, inertia about the body's origin): :math:`v_k\cdot(m v_i - mc\times\omega_i) +
    \omega_k\cdot(\bar I\omega_i + mc\times v_i)`, the same sum as :math:`Y_M[k, i, 10b:10b+10]\cdot p`
    (:func:`body_regressor`) taken in another order: a spatial force per column first, n times fewer products."""
    n = J.shape[1]
    M = np.zeros((n, n))
    for i in range(n):
        vx, vy, vz, wx, wy, wz = J[0, i], J[1, i], J[2, i], J[3, i], J[4, i], J[5, i]
        if vx == 0.0 and vy == 0.0 and vz == 0.0 and wx == 0.0 and wy == 0.0 and wz == 0.0:
            continue  # joint i does not move body b
        fx, fy, fz, nx, ny, nz = inertia_times(p, vx, vy, vz, wx, wy, wz)  # the spatial force I_b (v_i, w_i)
        for k in range(i, n):
            x = J[0, k] * fx + J[1, k] * fy + J[2, k] * fz + J[3, k] * nx + J[4, k] * ny + J[5, k] * nz
            M[i, k] = x
            M[k, i] = x
    return M


@jit
def body_regressor(J):  # type: ignore[no-untyped-def]
    r""":math:`Y_M[k, i, p] = \partial M^b_{ik}/\partial p` of one body from its Jacobian ``J`` in its own frame
    (rows: linear :math:`v`, angular :math:`\omega`): :math:`M^b_{ik} = J_{b,i}^T I_b J_{b,k}` with the spatial
    inertia about the body's origin, linear in Pinocchio's dynamic parameters
    :math:`(m, mc, I_{xx}, I_{xy}, I_{yy}, I_{xz}, I_{yz}, I_{zz})`: :math:`m\,v_i\cdot v_k`,
    :math:`mc\cdot(v_k\times\omega_i + v_i\times\omega_k)`, :math:`\omega_i^T\bar I\omega_k`."""
    n = J.shape[1]
    Y = np.zeros((n, n, 10))
    for i in range(n):
        vix, viy, viz, wix, wiy, wiz = J[0, i], J[1, i], J[2, i], J[3, i], J[4, i], J[5, i]
        if vix == 0.0 and viy == 0.0 and viz == 0.0 and wix == 0.0 and wiy == 0.0 and wiz == 0.0:
            continue  # joint i does not move the body
        for k in range(i, n):
            vkx, vky, vkz, wkx, wky, wkz = J[0, k], J[1, k], J[2, k], J[3, k], J[4, k], J[5, k]
            y = Y[k, i]
            y[0] = vix * vkx + viy * vky + viz * vkz
            y[1] = (vky * wiz - vkz * wiy) + (viy * wkz - viz * wky)
            y[2] = (vkz * wix - vkx * wiz) + (viz * wkx - vix * wkz)
            y[3] = (vkx * wiy - vky * wix) + (vix * wky - viy * wkx)
            y[4] = wix * wkx
            y[5] = wix * wky + wiy * wkx
            y[6] = wiy * wky
            y[7] = wix * wkz + wiz * wkx
            y[8] = wiy * wkz + wiz * wky
            y[9] = wiz * wkz
            if k != i:
                Y[i, k] = y
    return Y


@jit
def link_terms(Y0, Js, tb, armature):  # type: ignore[no-untyped-def]
    """Body b's contributions ``h_link[i, b]`` to :math:`h_i` and ``M_link[i, k, b]`` to :math:`M_{ik}` (URDF
    parameters ``tb``), and :math:`N = M^{-1}` (armature included)."""
    n, nb = Y0.shape[0], tb.shape[0]
    h_link, M_link = np.zeros((n, nb)), np.empty((n, n, nb))
    M = np.diag(armature)
    for b in range(nb):
        Mb = body_mass(Js[b], tb[b])
        M_link[:, :, b] = Mb
        M += Mb
        for i in range(n):
            h = 0.0
            for p in range(10):
                h += Y0[i, 10 * b + p] * tb[b, p]
            h_link[i, b] = h
    return h_link, M_link, spd_inverse(M)  # M is symmetric to the bit (body_mass mirrors it)


@jit
def payload_motion(J_L, R, a_gf, v, gravity):  # type: ignore[no-untyped-def]
    r"""The payload body's world-aligned Jacobian, classical acceleration at zero joint acceleration and angular
    velocity, from its Jacobian ``J_L`` in its own frame, its rotation ``R`` and the spatial velocity ``v`` and
    ``a_gf`` that the regressor's pass at :math:`(q, \dot q, 0)` left in its frame: that pass starts from
    :math:`-g`, so :math:`a = a_{gf} + X g` and the classical linear acceleration is
    :math:`R(a_{gf,v} + \omega\times v) + g` (``test_payload_motion_is_pinocchios``)."""
    n = J_L.shape[1]
    J = np.empty((6, n))
    for k in range(n):
        for a in range(3):
            J[a, k] = R[a, 0] * J_L[0, k] + R[a, 1] * J_L[1, k] + R[a, 2] * J_L[2, k]
            J[3 + a, k] = R[a, 0] * J_L[3, k] + R[a, 1] * J_L[4, k] + R[a, 2] * J_L[5, k]
    lin = a_gf[:3] + _cross(v[3:], v[:3])
    return J, matvec(R, lin) + gravity, matvec(R, a_gf[3:].copy()), matvec(R, v[3:].copy())


@jit
def state_terms(Y0, Js, R, a_gf, v, tb, corners, c0, armature, m_pay, L, gravity):  # type: ignore[no-untyped-def]
    r""":class:`StateTerms`' computed fields from :meth:`PlantSet.raw_terms` (``Y0, Js, R, a_gf, v``) and the
    set's constants: the payload body's ``YM_L`` (:func:`body_regressor`), ``h_link, M_link, N``
    (:func:`link_terms`), :math:`\kappa` (Lemma 1), and the payload box centre's ``J0``, the body's angular Jacobian
    ``Jw`` and ``alpha0, spin`` (:func:`payload_motion`, :func:`point_kinematics`; zeros without a payload)."""
    h_link, M_link, N = link_terms(Y0, Js, tb, armature)
    n = Y0.shape[0]
    if m_pay == 0:
        return np.zeros((n, n, 10)), h_link, M_link, N, 0.0, np.zeros((3, n)), np.zeros((3, n)), np.zeros(3), 0.0
    kappa = m_pay * max_corner_eigenvalue(Js[L], N, corners)
    J, acc_lin, acc_ang, w = payload_motion(Js[L], R, a_gf, v, gravity)
    J0, alpha0, spin = point_kinematics(J, R, c0, acc_lin, acc_ang, w)
    return body_regressor(Js[L]), h_link, M_link, N, kappa, J0, np.ascontiguousarray(J[3:]), alpha0, spin


@jit
def model_terms(Js, Y0, theta, armature):  # type: ignore[no-untyped-def]
    r""":math:`\hat M = \sum_b M^b(\theta_b) + \mathrm{diag}(\mathrm{armature})` (:func:`body_mass`) and
    :math:`\hat h = Y_0\theta`."""
    M = np.diag(armature)
    for b in range(Js.shape[0]):
        M += body_mass(Js[b], theta[10 * b : 10 * b + 10])
    return M, matvec(Y0, theta)


@jit
def _cross(a, b):  # type: ignore[no-untyped-def]
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@jit
def _point_jacobian(J, c):  # type: ignore[no-untyped-def]
    """Translational Jacobian of the point ``c`` (joint-frame offset in J's axes): :math:`J_v - [c]_\times J_\\omega`."""
    Jc = np.empty((3, J.shape[1]))
    for k in range(J.shape[1]):  # c × ω written out: _cross allocates a vector per column (Lemma 1's kappa, 8 corners
        # per step, costs 3 times more through it)
        wx, wy, wz = J[3, k], J[4, k], J[5, k]
        Jc[0, k] = J[0, k] - (c[1] * wz - c[2] * wy)
        Jc[1, k] = J[1, k] - (c[2] * wx - c[0] * wz)
        Jc[2, k] = J[2, k] - (c[0] * wy - c[1] * wx)
    return Jc


@jit
def point_kinematics(J, R, c0, acc_lin, acc_ang, w):  # type: ignore[no-untyped-def]
    """Payload box centre c0 (body frame): its Jacobian, classical acceleration at zero joint acceleration, and
    :math:`|\\dot\\omega| + |\\omega|^2` (world-aligned axes)."""
    rc = R @ c0  # c0 in world-aligned axes, from the joint's origin
    alpha0 = acc_lin + _cross(acc_ang, rc) + _cross(w, _cross(w, rc))
    return _point_jacobian(J, rc), alpha0, np.linalg.norm(acc_ang) + w @ w


@jit
def max_corner_eigenvalue(J, N, corners):  # type: ignore[no-untyped-def]
    r""":math:`\max_c \lambda_{\max}(J_c N J_c^T)` over the corners ``c`` of the payload's centre box (Lemma 1), with
    :math:`J_c = J_v - [c]_\times J_\omega`: the 6×6 :math:`G = J N J^T` once, then per corner
    :math:`J_cNJ_c^T = G_{vv} - G_{v\omega}[c]_\times^T - [c]_\times G_{\omega v} + [c]_\times G_{\omega\omega}[c]_\times^T`."""
    n = N.shape[0]
    NJ = np.zeros((n, 6))  # N J^T
    for i in range(n):
        for k in range(n):
            x = N[i, k]
            for a in range(6):
                NJ[i, a] += x * J[a, k]
    G = np.zeros((6, 6))
    for a in range(6):
        for b in range(6):
            x = 0.0
            for i in range(n):
                x += J[a, i] * NJ[i, b]
            G[a, b] = x
    best = 0.0
    C, S = np.zeros((3, 3)), np.empty((3, 3))
    for r in range(corners.shape[0]):
        cx, cy, cz = corners[r, 0], corners[r, 1], corners[r, 2]
        C[0, 1], C[0, 2], C[1, 0], C[1, 2], C[2, 0], C[2, 1] = -cz, cy, cz, -cx, -cy, cx
        for a in range(3):
            for b in range(3):
                x = G[a, b]
                for k in range(3):
                    x -= G[a, 3 + k] * C[b, k] + C[a, k] * G[3 + k, b]
                    for m in range(3):
                        x += C[a, k] * G[3 + k, 3 + m] * C[b, m]
                S[a, b] = x
        best = max(best, largest_eigenvalue_3(0.5 * (S + S.T)))
    return best


@jit
def largest_eigenvalue_3(S):  # type: ignore[no-untyped-def]
    """Largest eigenvalue of a symmetric 3×3 matrix in closed form (the trigonometric solution of the
    characteristic cubic; LAPACK's call costs ten times more at this size)."""
    p1 = S[0, 1] ** 2 + S[0, 2] ** 2 + S[1, 2] ** 2
    q = (S[0, 0] + S[1, 1] + S[2, 2]) / 3.0
    p2 = (S[0, 0] - q) ** 2 + (S[1, 1] - q) ** 2 + (S[2, 2] - q) ** 2 + 2.0 * p1
    if p2 == 0.0:  # a multiple of the identity
        return q
    p = np.sqrt(p2 / 6.0)
    B = (S - q * np.eye(3)) / p
    r = 0.5 * (
        B[0, 0] * (B[1, 1] * B[2, 2] - B[1, 2] * B[2, 1])
        - B[0, 1] * (B[1, 0] * B[2, 2] - B[1, 2] * B[2, 0])
        + B[0, 2] * (B[1, 0] * B[2, 1] - B[1, 1] * B[2, 0])
    )
    r = min(max(r, -1.0), 1.0)
    return q + 2.0 * p * np.cos(np.arccos(r) / 3.0)


@jit
def torque_box(Y0, YM_L, h_link, M_link, M_hat, h_hat, armature, s_lo, s_hi, push, m_pay, L, phi_lo, phi_hi):  # type: ignore[no-untyped-def]
    r"""Lemma 2's torque residual box :math:`\rho = \rho_h + Wm` over the set for the model :math:`(\hat M, \hat h)`."""
    rho_h = scale_abs_bound(h_hat, h_link, s_lo, s_hi) + push
    W = scale_abs_bound(M_hat - np.diag(armature), M_link, s_lo, s_hi)  # (n_i, n_k)
    if m_pay > 0:
        rho_h = rho_h + m_pay * interval_abs_bound(Y0[:, 10 * L : 10 * L + 10], phi_lo, phi_hi)
        W = W + m_pay * interval_abs_bound(YM_L, phi_lo, phi_hi).T
    return rho_h, W


@jit
def _rotate(R, contrib):  # type: ignore[no-untyped-def]
    r""":math:`\sum_i R_{ji} b_{ik\ldots}`: ``R`` applied to the first axis of a (n, n, k) array."""
    n_j, n_i, n_k, n_b = R.shape[0], R.shape[1], contrib.shape[1], contrib.shape[2]
    out = np.zeros((n_j, n_k, n_b))
    for j in range(n_j):
        for i in range(n_i):
            r = R[j, i]
            for k in range(n_k):
                for b in range(n_b):
                    out[j, k, b] += r * contrib[i, k, b]
    return out


@jit
def preconditioned_terms(
    YM_L, Y0, h_link, M_link, M_c, armature, M_hat, h_hat, s_lo, s_hi, m_pay, L, phi_lo, phi_hi, push
):  # type: ignore[no-untyped-def]
    r"""The fields of :class:`Preconditioned`, the pieces of Lemmas 3 and 5 (§8.2) at one state for the model
    :math:`(\hat M, \hat h)`: with :math:`R = M_c(q_m)^{-1}`, the intervals of :math:`RM_p` and :math:`R h_p` over the
    set (exact in the scales, interval-bounded in the payload's centre) and what follows from them."""
    R = spd_inverse(M_c)  # M_c is symmetric to the bit (model_terms)
    n = R.shape[0]
    RW_M = np.zeros((n, n, 10))  # RW_M[j, k] = sum_i R[j, i] YM_L[k, i]
    if m_pay > 0:
        for j in range(n):
            for k in range(n):
                for i in range(n):
                    r = R[j, i]
                    for p in range(10):
                        RW_M[j, k, p] += r * YM_L[k, i, p]
    P_lo, P_hi = plant_interval(_rotate(R, M_link), s_lo, s_hi, RW_M, m_pay, phi_lo, phi_hi)
    RD = R * armature  # R @ diag(armature)
    P_lo, P_hi = P_lo + RD, P_hi + RD
    eye = np.eye(n)
    K = np.maximum(np.abs(P_hi - eye), np.abs(P_lo - eye))
    RMh = R @ M_hat
    D_M = np.maximum(np.abs(RMh - P_lo), np.abs(RMh - P_hi))
    Y0_L = np.ascontiguousarray(Y0[:, 10 * L : 10 * L + 10])
    h_lo, h_hi = plant_interval(R @ h_link, s_lo, s_hi, R @ Y0_L, m_pay, phi_lo, phi_hi)
    Rhh = R @ h_hat
    Re = np.abs(R) @ push
    IK, ok = neumann_inverse(K)
    D_h = np.maximum(np.abs(Rhh - h_lo), np.abs(Rhh - h_hi)) + Re
    return RMh, P_lo, P_hi, K, IK, D_M, D_h, Rhh - h_hi - Re, Rhh - h_lo + Re, ok


@jit
def payload_force_terms(h_link, M_link, N, armature, J0, Jw, s_lo, s_hi, push, d):  # type: ignore[no-untyped-def]
    """``nu, IR, rho_h, W, ok`` of :class:`PayloadForce` (see :meth:`PlantSet.payload_force`); ``N`` is
    :math:`M^{-1}` of the URDF links, :math:`M_{sc}^{-1}` itself when the scales' centre is 1."""
    s_c = 0.5 * (s_lo + s_hi)
    n = h_link.shape[0]
    M_sc = s_c * M_link.sum(axis=2)
    R = N if s_c == 1.0 else spd_inverse(M_sc + np.diag(armature))
    unused = np.zeros((1, 1, 1))  # no payload term in P^s
    P_lo, P_hi = plant_interval(_rotate(R, M_link), s_lo, s_hi, unused, 0.0, unused[0, 0], unused[0, 0])
    RA = R * armature - np.eye(n)  # R @ diag(armature) - I
    K = np.maximum(np.abs(P_hi + RA), np.abs(P_lo + RA))
    IK, ok = neumann_inverse(K)  # >= |(P^s)^{-1}| entrywise (Neumann series)
    RJ0, RJw = R @ np.ascontiguousarray(J0.T), R @ np.ascontiguousarray(Jw.T)
    row = np.sqrt((RJ0**2).sum(axis=1)) + d * np.sqrt((RJw**2).sum(axis=1))
    rho_h = scale_abs_bound(s_c * h_link.sum(axis=1), h_link, s_lo, s_hi) + push
    return IK @ row, IK @ np.abs(R), rho_h, scale_abs_bound(M_sc, M_link, s_lo, s_hi), ok


@jit
def no_preconditioning(n):  # type: ignore[no-untyped-def]
    """A :class:`Preconditioned` that bounds nothing (``invertible`` False: Lemmas 3 and 5 give :math:`+\\infty`, their
    command limits are empty): with it a :class:`ModelAtState` holds Lemma 2's bounds alone (the quick path, §8.5)."""
    z, v = np.zeros((n, n)), np.zeros(n)
    return Preconditioned(z, z, z, z, z, z, v, v, v, n < 0)  # n < 0: a bool value (a literal False is another type)


@jit
def model_lemma2(Y0, Js, YM_L, h_link, M_link, N, kappa, theta, theta_c, armature, s_lo, s_hi, push, m_pay, L,  # type: ignore[no-untyped-def]
                 phi_lo, phi_hi, sigma, effort, gravity, d):  # fmt: skip
    """The :class:`ModelAtState` of the model ``theta`` with Lemma 2's bounds alone (:func:`no_preconditioning`, no
    Lemma 6): :math:`\\hat M, \\hat h` and the torque box, what :func:`with_preconditioning` completes."""
    M_hat, h_hat = model_terms(Js, Y0, theta, armature)
    rho_h, W = torque_box(Y0, YM_L, h_link, M_link, M_hat, h_hat, armature, s_lo, s_hi, push, m_pay, L, phi_lo, phi_hi)
    pc = no_preconditioning(Y0.shape[0])
    return ModelAtState(M_hat, h_hat, rho_h, W, N, sigma, max(s_hi, 1.0) + kappa, effort, pc, None)


@jit
def ms_lemma2(ms):  # type: ignore[no-untyped-def]
    """``ms`` with Lemma 2's bounds alone (as :func:`model_lemma2` builds it)."""
    pc = no_preconditioning(ms.M_hat.shape[0])
    return ModelAtState(ms.M_hat, ms.h_hat, ms.rho_h, ms.W, ms.N, ms.sigma, ms.upper, ms.effort, pc, None)


@jit
def with_preconditioning(ms, Y0, Js, YM_L, h_link, M_link, theta, theta_c, armature, s_lo, s_hi, push, m_pay, L,  # type: ignore[no-untyped-def]
                         phi_lo, phi_hi):  # fmt: skip
    """``ms`` (:func:`model_lemma2` of ``theta``) with Lemmas 3 and 5 (:func:`preconditioned_terms`)."""
    M_c = ms.M_hat if (theta == theta_c).all() else model_terms(Js, Y0, theta_c, armature)[0]
    t = preconditioned_terms(
        YM_L, Y0, h_link, M_link, M_c, armature, ms.M_hat, ms.h_hat, s_lo, s_hi, m_pay, L, phi_lo, phi_hi, push
    )
    pc = Preconditioned(t[0], t[1], t[2], t[3], t[4], t[5], t[6], t[7], t[8], t[9])
    return ModelAtState(ms.M_hat, ms.h_hat, ms.rho_h, ms.W, ms.N, ms.sigma, ms.upper, ms.effort, pc, None)


@jit
def model_at_state(Y0, Js, YM_L, h_link, M_link, N, kappa, theta, theta_c, armature, s_lo, s_hi, push, m_pay, L,  # type: ignore[no-untyped-def]
                   phi_lo, phi_hi, sigma, effort, gravity, d):  # fmt: skip
    """:meth:`PlantSet.at` without Lemma 6 (``pf`` None): the :class:`ModelAtState` of the model ``theta``."""
    ms = model_lemma2(
        Y0, Js, YM_L, h_link, M_link, N, kappa, theta, theta_c, armature, s_lo, s_hi, push, m_pay, L, phi_lo, phi_hi,
        sigma, effort, gravity, d,
    )  # fmt: skip
    return with_preconditioning(
        ms, Y0, Js, YM_L, h_link, M_link, theta, theta_c, armature, s_lo, s_hi, push, m_pay, L, phi_lo, phi_hi
    )


@jit
def payload_force(h_link, M_link, N, kappa, J0, Jw, alpha0, spin, theta_c, armature, s_lo, s_hi, push, m_pay, L,  # type: ignore[no-untyped-def]
                  phi_lo, phi_hi, sigma, effort, gravity, d):  # fmt: skip
    """:meth:`PlantSet.payload_force`: the :class:`PayloadForce` at one state and whether Lemma 6 applies there."""
    nu, IR, rho_h, W, ok = payload_force_terms(h_link, M_link, N, armature, J0, Jw, s_lo, s_hi, push, d)
    a_g = alpha0 - gravity
    pf = PayloadForce(
        N, sigma, max(s_hi, 1.0) + kappa, rho_h, W, nu, IR, J0, a_g, np.abs(J0), np.abs(a_g), np.abs(Jw),
        np.sqrt((Jw**2).sum(axis=0)), spin, d, m_pay,
    )  # fmt: skip
    return pf, ok


@jit
def with_payload_force(ms, pf):  # type: ignore[no-untyped-def]
    """``ms`` with Lemma 6's ``pf`` (a compiled ``ms._replace(pf=pf)``)."""
    return ModelAtState(ms.M_hat, ms.h_hat, ms.rho_h, ms.W, ms.N, ms.sigma, ms.upper, ms.effort, ms.pc, pf)


@jit
def spd_inverse(M):  # type: ignore[no-untyped-def]
    """Inverse of a symmetric positive definite matrix by its Cholesky factor, symmetric to the bit (a mass matrix at
    n = 7: a third of LAPACK's call in a compiled kernel); LAPACK's LU if round-off leaves a pivot <= 0."""
    n = M.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return np.ascontiguousarray(np.linalg.inv(M))
        L[j, j] = np.sqrt(s)
        for i in range(j + 1, n):
            x = M[i, j]
            for k in range(j):
                x -= L[i, k] * L[j, k]
            L[i, j] = x / L[j, j]
    Li = np.zeros((n, n))  # L^{-1}, lower triangular
    for j in range(n):
        Li[j, j] = 1.0 / L[j, j]
        for i in range(j + 1, n):
            x = 0.0
            for k in range(j, i):
                x -= L[i, k] * Li[k, j]
            Li[i, j] = x / L[i, i]
    out = np.empty((n, n))  # M^{-1} = L^{-T} L^{-1}
    for i in range(n):
        for k in range(i, n):
            x = 0.0
            for m in range(k, n):
                x += Li[m, i] * Li[m, k]
            out[i, k] = x
            out[k, i] = x
    return out


@jit
def neumann_inverse(K):  # type: ignore[no-untyped-def]
    r""":math:`(I - K)^{-1} = \sum_i K^i \ge 0` for :math:`K \ge 0` with spectral radius below 1, and whether that
    holds (False also when K is not finite or round-off leaves a negative entry).

    :math:`\rho(K) < 1` is tested without eigenvalues: :math:`I - K` is a Z-matrix, and a Z-matrix is a
    nonsingular M-matrix (here: :math:`\rho(K) < 1`) iff all its leading principal minors are positive
    (Berman and Plemmons, *Nonnegative Matrices in the Mathematical Sciences*, Thm. 6.2.3), i.e. iff Gaussian
    elimination without pivoting meets only positive pivots. Gauss–Jordan elimination without pivoting meets the same
    pivots and gives the inverse in the same pass (stable for an M-matrix: no pivoting is needed)."""
    n = K.shape[0]
    A = np.eye(n) - K
    IK = np.eye(n)
    for k in range(n):
        p = A[k, k]
        if not (p > 0.0 and np.isfinite(p)):
            return np.zeros((n, n)), False
        for c in range(n):
            A[k, c] /= p
            IK[k, c] /= p
        for i in range(n):
            if i != k:
                f = A[i, k]
                if f != 0.0:
                    for c in range(n):
                        A[i, c] -= f * A[k, c]
                        IK[i, c] -= f * IK[k, c]
    if not np.isfinite(IK).all():
        return np.zeros((n, n)), False
    return IK, not (IK < -1e-12).any()


@jit
def plant_interval(contrib, s_lo, s_hi, pay_w, m_max, phi_lo, phi_hi):  # type: ignore[no-untyped-def]
    r"""Interval of :math:`\sum_l s_l b_l + m\,w\cdot\varphi(c)` over the set (``contrib`` = :math:`b` on the last axis,
    ``pay_w`` = :math:`w`, unused if ``m_max`` is 0)."""
    n_l = contrib.shape[-1]
    lo, hi = box_sum(contrib, np.full(n_l, s_lo), np.full(n_l, s_hi))
    if m_max > 0:
        p_lo, p_hi = box_sum(pay_w, phi_lo, phi_hi)
        lo = lo + np.minimum(0.0, m_max * p_lo)
        hi = hi + np.maximum(0.0, m_max * p_hi)
    return lo, hi


@jit
def acceleration_error(N, rho, sigma, upper):  # type: ignore[no-untyped-def]
    r""":math:`\varepsilon^m_j`, a bound on :math:`|(M_p^{-1}w)_j|` for every :math:`|w| \le \rho` and every
    :math:`\sigma M \preceq M_p \preceq \bar s M` (§8.2, Lemma 2), :math:`N = M^{-1}`: the smaller of

    * :math:`\sigma^{-1}\sqrt{N_{jj}\,\rho^T|N|\rho}` (Cauchy–Schwarz in the :math:`M_p^{-1}` inner product), and
    * :math:`\gamma^{-1}\big((|N|\rho)_j + \tfrac{\delta}{1-\delta}\sqrt{N_{jj}\,\rho^T|N|\rho}\big)` with
      :math:`\gamma = (\sigma + \bar s)/2`, :math:`\delta = (\bar s - \sigma)/(\bar s + \sigma)` (expansion about
      :math:`\gamma M`).
    """
    Nr = matvec(N, rho, True)
    rNr = 0.0
    for k in range(rho.shape[0]):
        rNr += rho[k] * Nr[k]
    gamma = 0.5 * (sigma + upper)
    delta = (upper - sigma) / (upper + sigma)
    out = np.empty(rho.shape[0])
    for j in range(rho.shape[0]):
        cs = np.sqrt(N[j, j] * rNr)
        out[j] = min(cs / sigma, (Nr[j] + delta / (1.0 - delta) * cs) / gamma)
    return out


@jit
def drift_bound(G_q, G_v, dq, a_box, eps_model, eps_q, eps_v, T, beta=0.5):  # type: ignore[no-untyped-def]
    r"""Drift :math:`\eta = G_q(\hat a)\Delta q + G_v\Delta v` of the acceleration within one period (§8.3, Assumption
    A2; :func:`lipschitz_q`).

    The excursion radii are taken for :math:`|a_j| \le \bar a_j = (1 + \beta)(\bar A_j + \varepsilon^m_j)`:
    :math:`\Delta q = \varepsilon_q + (|\dot q_m| + \varepsilon_v)T + \bar aT^2/2`,
    :math:`\Delta v = \varepsilon_v + \bar aT`. Returns ``(eta, consistent)`` where ``consistent`` is
    :math:`\eta_j < \beta(\bar A_j + \varepsilon^m_j)` (then :math:`|a_j| < \bar a_j` indeed; otherwise the
    state is not certified).
    """
    a_bar = (1.0 + beta) * (a_box + eps_model)
    dQ = eps_q + (np.abs(dq) + eps_v) * T + 0.5 * a_bar * T**2
    dV = eps_v + a_bar * T
    eta = matvec(lipschitz_q(G_q, a_bar), dQ) + matvec(G_v, dV)
    return eta, eta < beta * (a_box + eps_model)


@jit
def lipschitz_q(G_q, a_bar):  # type: ignore[no-untyped-def]
    r"""A2's bound on :math:`|\partial a/\partial q|` where :math:`|a| \le \bar a` (``design.packed``): the smaller
    of the cap ``G_q[j, k, n + 1]`` and the torque-free form :math:`G_q[j, k, 0] + \sum_i G_q[j, k, 1 + i]\bar a_i`."""
    n = G_q.shape[0]
    out = np.empty((n, n))
    for j in range(n):
        for k in range(n):
            cap, s = G_q[j, k, n + 1], G_q[j, k, 0]
            for i in range(n):  # every term is >= 0: once s reaches the cap it is the cap (the default's G0 = inf
                if s >= cap:  # stops here at once, so the constant costs no sum on the filter's path)
                    break
                s += G_q[j, k, 1 + i] * a_bar[i]
            out[j, k] = s if s < cap else cap  # the cap where s is inf or nan
    return out


@jit
def drift_box(G_q, G_v, dq, a_mag, eps_q, eps_v, T, beta=0.5):  # type: ignore[no-untyped-def]
    r""":func:`drift_bound` for a bound ``a_mag`` on :math:`|a^{(m)}|`. Any larger number bounds it too, so where
    Lemma 4's consistency :math:`\eta_j < \beta\,\bar a_j` fails the bound is raised to :math:`2\eta_j/\beta`
    and the drift recomputed (the drift grows by at most :math:`(G_qT^2/2 + G_vT)` times the raise, and
    :math:`G_q(\hat a)` by its torque-free part's slope times the raise, never above its cap). Returns ``(a, eta, consistent)``, ``a`` the raised bound (Lemma 4's box is that of
    :math:`(1 + \beta)a`)."""
    a = a_mag.copy()
    zero = np.zeros_like(a)
    eta, ok = drift_bound(G_q, G_v, dq, a, zero, eps_q, eps_v, T, beta)
    for _ in range(9):  # each raise can make another joint's drift inconsistent; a few rounds settle it
        if ok.all():
            break
        a = np.where(ok, a, np.maximum(a, 2.0 * eta / beta))
        eta, ok = drift_bound(G_q, G_v, dq, a, zero, eps_q, eps_v, T, beta)
    return a, eta, ok


@jit
def drift(G_q, G_v, dq, a_mag, eps_q, eps_v, T, beta=0.5):  # type: ignore[no-untyped-def]
    """:func:`drift_box`'s ``(eta, consistent)``."""
    _, eta, ok = drift_box(G_q, G_v, dq, a_mag, eps_q, eps_v, T, beta)
    return eta, ok
