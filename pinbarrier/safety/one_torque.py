r"""Lemma 10 (``docs/theory.md`` §8.2): one torque's accelerations over the whole declared set, and the braking
torque it certifies.

For one torque :math:`\tau` at one state, every plant of the set (links' scales, the payload's mass and centre, a
push) has its acceleration inside :func:`torque_interval`'s bounds. The payload's centre box is cut into ``cells``
per axis and its mass range into ``mass_cells`` (geometric: :math:`[0, \bar m/2^{k-1}], \dots, [\bar m/2, \bar m]`).
In each cell the mass is treated exactly at the cell's centre :math:`c_i` by Woodbury (Lemma 9,
:mod:`.payload_mass`), and everything else is a torque :math:`r` on that reference system, bounded by

.. math:: |r| \le \beta + K\bar a,\qquad |a - a_{ref}| \le (I - ZK)^{-1}Z(\beta + K\bar a_{ref}),

with :math:`Z \ge |(M_{sc} + mJ_i^TJ_i)^{-1}|` over the cell's masses (Woodbury again), :math:`\bar a_{ref}` Lemma 9's
bound on :math:`|a_{ref}|`, and :math:`\beta, K` from the links' scales (exact), the push and the payload's offset
:math:`|c - c_i| \le d_i` within the cell. Every end is piecewise linear in :math:`\tau`, so :func:`braking_torque`
finds the torque that decelerates every joint most for every plant of the set by one linear program (scipy's HiGHS).
This is proved (Lemma 10) and **not used by the filter**: no check of the certificate calls it;
``benchmarks/one_torque_bound.py`` measures what it would certify.
"""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from scipy.optimize import linprog

from .payload_mass import mass_directions
from .plant_set import neumann_inverse, payload_motion

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

    from .plant_set import PlantSet

    FloatArray = NDArray[np.float64]


class Cell(NamedTuple):
    r"""One cell of the payload's mass range and centre box at one state: its reference system and the bound on the
    rest. With :math:`u = J N(\tau - h) + \kappa` and :math:`w_{jl} = (GV)_{jl}(V^Tu)_l`, the reference's
    acceleration is :math:`a_s - \sum_l\varphi_lw_{jl}` with :math:`\varphi_l \in [\varphi_{a,l}, \varphi_{b,l}]`."""

    J: FloatArray  # (3, n): translational Jacobian of the cell's centre c_i (world-aligned)
    kappa: FloatArray  # (3,): alpha(c_i) - g, the centre's acceleration at zero joint acceleration, against gravity
    GV: FloatArray  # (n, 3) and V (3, 3): Lemma 9's directions at c_i (payload_mass.mass_directions)
    V: FloatArray
    phi_a: FloatArray  # (3,): phi_l at the cell's least and largest mass
    phi_b: FloatArray
    C: FloatArray  # (n, n): (I - ZK)^{-1} Z K >= 0, the error per unit of |a_ref|
    c0: FloatArray  # (n,): (I - ZK)^{-1} Z beta >= 0, the error's constant part


class OneTorqueTerms(NamedTuple):
    """What :func:`torque_interval` and :func:`braking_torque` need at one state (:func:`one_torque_terms`)."""

    N: FloatArray  # M_sc^{-1}: the arm at the centre scales without the payload (armature included)
    h: FloatArray  # h_sc: its bias
    cells: tuple[Cell, ...]  # empty: the bound does not close at this state (rho(ZK) >= 1 in some cell)


def one_torque_terms(
    plant_set: PlantSet, q: ArrayLike, dq: ArrayLike, cells: int = 2, mass_cells: int = 1
) -> OneTorqueTerms:
    r"""Lemma 10's pieces at the measured state ``(q, dq)``, the payload's centre box cut into ``cells`` per axis
    and its mass range into ``mass_cells`` (``docs/theory.md`` §8.2)."""
    ps, u = plant_set, plant_set.uncertainty
    qa, va = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
    terms = ps.terms(qa, va)
    s_lo, s_hi = float(u.scale[0]), float(u.scale[1])
    s_c, hw = 0.5 * (s_lo + s_hi), 0.5 * (s_hi - s_lo)  # |s_l - s_c| <= hw
    M = s_c * terms.M_link.sum(axis=2) + np.diag(ps.armature)
    h = s_c * terms.h_link.sum(axis=1)
    N = np.linalg.inv(M)
    N = 0.5 * (N + N.T)
    m_bar = float(u.payload_mass)
    n, nb = len(h), terms.h_link.shape[1]
    push = np.asarray(u.push, dtype=float)
    # the rest acts through (M_sc + m J^T J)^{-1}, bounded entrywise per body before summing (keeps the
    # cancellations inside M^{-1} h_l and M^{-1} M_l, as Lemma 3's preconditioner does)
    X_s = np.hstack([terms.h_link, terms.M_link.reshape(n, n * nb), np.eye(n)])
    if m_bar == 0:  # the arm alone: one reference, a_ref = N(tau - h_sc)
        cell = _cell(M, N, X_s, nb, hw, push, np.zeros((3, n)), np.zeros(3), 0.0, 0.0, None)
        return OneTorqueTerms(N, h, () if cell is None else (cell,))
    raw = ps.pinocchio_terms(qa, va)
    J6, acc_lin, acc_ang, w = payload_motion(raw[1][ps.L], raw[2], raw[3], raw[4], ps._gravity)
    R, Jw = raw[2], J6[3:]
    w_col = np.linalg.norm(Jw, axis=0)  # |omega_k|: the body's angular velocity per unit of joint k's rate
    spin = float(np.linalg.norm(acc_ang) + w @ w)  # |alpha(c) - alpha(c_i)| <= spin |c - c_i|
    lo, hi = np.asarray(u.com_lower, dtype=float), np.asarray(u.com_upper, dtype=float)
    d = float(np.linalg.norm(0.5 * (hi - lo) / cells))  # every cell's half-diagonal
    mass_edges = [0.0] + [m_bar * 2.0 ** (k - mass_cells + 1) for k in range(mass_cells)]
    axis = [(lo[a] + (hi[a] - lo[a]) * (np.arange(cells) + 0.5) / cells) for a in range(3)]
    X = np.hstack([X_s, Jw.T])
    out = []
    for c_body in np.stack(np.meshgrid(*axis, indexing="ij"), axis=-1).reshape(-1, 3):
        c = R @ c_body
        J = J6[:3] - _skew(c) @ Jw  # J_v - [c]x J_w
        kappa = acc_lin + np.cross(acc_ang, c) + np.cross(w, np.cross(w, c)) - ps._gravity
        offset = (d, spin, w_col, np.linalg.norm(J, axis=0), float(np.linalg.norm(kappa)))
        for m_a, m_b in itertools.pairwise(mass_edges):
            cell = _cell(M, N, X, nb, hw, push, J, kappa, m_a, m_b, offset)
            if cell is None:
                return OneTorqueTerms(N, h, ())
            out.append(cell)
    return OneTorqueTerms(N, h, tuple(out))


def _cell(
    M: FloatArray, N: FloatArray, X: FloatArray, nb: int, hw: float, push: FloatArray, J: FloatArray, kappa: FloatArray,
    m_a: float, m_b: float, offset: tuple[float, float, FloatArray, FloatArray, float] | None,
) -> Cell | None:  # fmt: skip
    r"""A cell from its reference point (``J``, ``kappa``) and masses :math:`[m_a, m_b]`; ``X`` stacks the bodies'
        :math:`h_l`, :math:`M_l`, the identity and (with a payload) :math:`J_\omega^T`, each bounded through the
        reference's inverse; ``offset`` is :math:`(d, \mathrm{spin}, |\omega_k|, |J_{i,k}|, |\kappa|)`. None where
        :math:`
    ho(K) \ge 1`."""
    n = len(N)
    GV, V, lam = mass_directions(M, J)
    phi_a, phi_b = m_a / (1.0 + m_a * lam), m_b / (1.0 + m_b * lam)
    corners = _corners(phi_a, phi_b)
    # (M + m J^T J)^{-1} X = N X - GV diag(phi(m)) GV^T X, affine in each phi_l in [phi_a,l, phi_b,l]: its entries'
    # largest magnitude is at a corner of that box
    NX, GX = N @ X, GV.T @ X
    B = np.max(np.abs([NX - (GV * p) @ GX for p in corners]), axis=0)
    B_h, B_M, B_I = B[:, :nb], B[:, nb : nb + n * nb].reshape(n, n, nb), B[:, nb + n * nb : nb + n * nb + n]
    beta = hw * B_h.sum(axis=1) + B_I @ push  # the links' bias (exact in each s_l) and the push
    K = hw * B_M.sum(axis=2)  # the links' inertia times |a|
    if offset is not None:  # the payload at c = c_i + delta, |delta| <= d (docs/theory.md, Lemma 10)
        d, spin, w_col, j_col, k_norm = offset
        F = np.linalg.norm(np.max(np.abs([(GV * p) @ V.T for p in corners]), axis=0), axis=1)  # m M^-1 J^T, rows
        B_w = np.linalg.norm(B[:, -3:], axis=1)  # M^-1 J_w^T, rows
        beta += d * spin * F + m_b * d * B_w * (k_norm + d * spin)
        K += d * np.outer(F, w_col) + m_b * d * np.outer(B_w, j_col + d * w_col)
    W, ok = neumann_inverse(np.ascontiguousarray(K))
    if not ok:
        return None
    return Cell(J, kappa, GV, V, phi_a, phi_b, W @ K, W @ beta)


def _corners(a: FloatArray, b: FloatArray) -> list[FloatArray]:
    """The 8 corners of the box [a, b] in R³ (an entry of the inverse is affine in each phi_l: its extremes are at
    corners)."""
    return [np.where([(k >> i) & 1 for i in range(3)], b, a) for k in range(8)]


def _skew(c: FloatArray) -> FloatArray:
    return np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])


def _reference(terms: OneTorqueTerms, cell: Cell, tau: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Lemma 9 in the cell: the reference's bounds over the cell's masses."""
    a_s = terms.N @ (tau - terms.h)
    w = cell.GV * (cell.V.T @ (cell.J @ a_s + cell.kappa))[None, :]
    base = a_s - w @ cell.phi_a
    spread = w * (cell.phi_b - cell.phi_a)[None, :]
    return base - np.maximum(spread, 0).sum(axis=1), base + np.maximum(-spread, 0).sum(axis=1), a_s


def torque_interval(terms: OneTorqueTerms, tau: ArrayLike) -> tuple[FloatArray, FloatArray]:
    r"""Lemma 10: per joint, bounds on the acceleration of every plant of the set under the torque ``tau`` at the
    state of ``terms`` (:func:`one_torque_terms`); ``(-inf, inf)`` where the bound does not close."""
    t = np.asarray(tau, dtype=float)
    n = len(terms.h)
    if not terms.cells:
        return np.full(n, -np.inf), np.full(n, np.inf)
    lo, hi = np.full(n, np.inf), np.full(n, -np.inf)
    for cell in terms.cells:
        lo_r, hi_r, _ = _reference(terms, cell, t)
        err = cell.C @ np.maximum(np.abs(lo_r), np.abs(hi_r)) + cell.c0
        lo, hi = np.minimum(lo, lo_r - err), np.maximum(hi, hi_r + err)
    return lo, hi


class BrakingTorque(NamedTuple):
    """:func:`braking_torque`: the torque and the deceleration Lemma 10 guarantees for it on every joint."""

    torque: FloatArray | None  # None: no torque within the effort limits (or the bound does not close)
    deceleration: float  # the least over the joints of -sign(dq_j) a_j's bound at that torque (rad/s²); -inf: none


def braking_torque(terms: OneTorqueTerms, dq: ArrayLike, effort: ArrayLike) -> BrakingTorque:
    r"""The torque :math:`|\tau| \le` ``effort`` that maximises the deceleration :math:`t` Lemma 10 guarantees on
    every joint against its velocity ``dq`` (:math:`\mathrm{sign}(\dot q_j)a_j \le -t` for every plant of the set),
    by one linear program. In each cell the positive and negative parts of the spread of Lemma 9's terms and the
    bound on :math:`|a_{ref}|` are variables, each above its value (which only loosens the constraints); the
    deceleration returned is recomputed by :func:`torque_interval` at the torque found."""
    v = np.asarray(dq, dtype=float)
    n = len(v)
    if not terms.cells:
        return BrakingTorque(None, -np.inf)
    sign = np.where(v >= 0, 1.0, -1.0)
    N, h = terms.N, terms.h
    per = 7 * n  # per cell: P+ (n x 3), P- (n x 3), A (n)
    size = n + 1 + len(terms.cells) * per
    A_rows: list[FloatArray] = []
    b_rows: list[FloatArray] = []
    for i, cell in enumerate(terms.cells):
        base = n + 1 + i * per
        plus = base + np.arange(3 * n).reshape(n, 3)
        minus = plus + 3 * n
        amax = base + 6 * n + np.arange(n)
        # V^T u = VB tau + Vb; the reference's affine part aff = Aff tau + aff0; spread_jl = S_jl . tau + s_jl
        VB, Vb = cell.V.T @ cell.J @ N, cell.V.T @ (cell.kappa - cell.J @ N @ h)
        Aff, aff0 = N - (cell.GV * cell.phi_a) @ VB, -N @ h - (cell.GV * cell.phi_a) @ Vb
        coef = cell.GV * (cell.phi_b - cell.phi_a)[None, :]  # (n, 3)
        # P+_jl >= spread_jl, P-_jl >= -spread_jl
        S = coef[:, :, None] * VB[None, :, :]  # (n, 3, n)
        s0 = coef * Vb[None, :]
        for sgn, var in ((1.0, plus), (-1.0, minus)):
            block = np.zeros((3 * n, size))
            block[:, :n] = sgn * S.reshape(3 * n, n)
            block[np.arange(3 * n), var.ravel()] = -1.0
            A_rows.append(block)
            b_rows.append(-sgn * s0.ravel())
        # |a_ref| <= A: aff + sum P- <= A and -aff + sum P+ <= A
        for sgn, var in ((1.0, minus), (-1.0, plus)):
            block = np.zeros((n, size))
            block[:, :n] = sgn * Aff
            block[np.arange(n)[:, None], var] = 1.0
            block[np.arange(n), amax] = -1.0
            A_rows.append(block)
            b_rows.append(-sgn * aff0)
        # the braking side + the error + t <= 0: hi = aff + sum P- + C A + c0; mirror -lo = -aff + sum P+ + C A + c0
        block = np.zeros((n, size))
        block[:, :n] = sign[:, None] * Aff
        side = np.where(sign[:, None] > 0, minus, plus)
        block[np.arange(n)[:, None], side] = 1.0
        block[:, amax] = cell.C
        block[:, n] = 1.0
        A_rows.append(block)
        b_rows.append(-sign * aff0 - cell.c0)
    cost = np.zeros(size)
    cost[n] = -1.0
    e = np.asarray(effort, dtype=float)
    bounds = [(-x, x) if np.isfinite(x) else (None, None) for x in e]
    bounds += [(None, None)] + [(0.0, None)] * (size - n - 1)
    lp = linprog(cost, A_ub=np.vstack(A_rows), b_ub=np.concatenate(b_rows), bounds=bounds, method="highs")
    if lp.status != 0:
        return BrakingTorque(None, np.inf if lp.status == 3 else -np.inf)
    tau = np.asarray(lp.x[:n])
    lo, hi = torque_interval(terms, tau)  # the guarantee at the torque found, from the bound itself
    return BrakingTorque(tau, float(-np.max(np.where(v >= 0, hi, -lo))))
