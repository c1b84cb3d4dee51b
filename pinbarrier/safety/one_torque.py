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
The layer's second route (:func:`one_torque_step`, the filter's, and :func:`braking_margin`, the design's) uses it
where no box of commands is certified (``docs/theory.md`` §8.5, §8.6 check 3); ``benchmarks/one_torque_bound.py``
measures the braking it certifies at the design states.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from scipy import sparse
from scipy.optimize import linprog

from .payload_mass import mass_directions
from .plant_set import drift_box, neumann_inverse, payload_motion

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
    stack: Cell | None = None  # the same cells as one Cell of stacked arrays (a leading axis over the cells)


def _stacked(terms: OneTorqueTerms) -> Cell:
    """The cells of ``terms`` stacked (kept in ``terms.stack`` by :func:`one_torque_terms`)."""
    if terms.stack is not None:
        return terms.stack
    return Cell(*(np.stack(x) for x in zip(*terms.cells, strict=True)))


def _subset(terms: OneTorqueTerms, keep: list[int]) -> OneTorqueTerms:
    """``terms`` with the cells ``keep`` only."""
    return terms._replace(cells=tuple(terms.cells[i] for i in keep), stack=Cell(*(x[keep] for x in _stacked(terms))))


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
        zero = np.zeros(1)
        stack = _cells(M, N, X_s, nb, hw, push, np.zeros((1, 3, n)), np.zeros((1, 3)), zero, zero, None)
        return _terms(N, h, stack)
    raw = ps.raw_terms(qa, va)
    J6, acc_lin, acc_ang, w = payload_motion(raw[1][ps.L], raw[2], raw[3], raw[4], ps._gravity)
    R, Jw = raw[2], J6[3:]
    w_col = np.linalg.norm(Jw, axis=0)  # |omega_k|: the body's angular velocity per unit of joint k's rate
    spin = float(np.linalg.norm(acc_ang) + w @ w)  # |alpha(c) - alpha(c_i)| <= spin |c - c_i|
    lo, hi = np.asarray(u.com_lower, dtype=float), np.asarray(u.com_upper, dtype=float)
    d = float(np.linalg.norm(0.5 * (hi - lo) / cells))  # every cell's half-diagonal
    mass_edges = np.array([0.0] + [m_bar * 2.0 ** (k - mass_cells + 1) for k in range(mass_cells)])
    axis = [(lo[a] + (hi[a] - lo[a]) * (np.arange(cells) + 0.5) / cells) for a in range(3)]
    c = np.stack(np.meshgrid(*axis, indexing="ij"), axis=-1).reshape(-1, 3) @ R.T  # the centres, world-aligned
    # J_v - [c]x J_w and alpha(c) - g per centre; then each centre once per mass cell (the masses inner)
    J = J6[None, :3] - np.cross(c[:, :, None], Jw[None], axis=1)
    kappa = acc_lin + np.cross(acc_ang, c) + np.cross(w, np.cross(w, c)) - ps._gravity
    k_m = len(mass_edges) - 1
    J, kappa = np.repeat(J, k_m, axis=0), np.repeat(kappa, k_m, axis=0)
    m_a, m_b = np.tile(mass_edges[:-1], len(c)), np.tile(mass_edges[1:], len(c))
    offset = (d, spin, w_col, np.linalg.norm(J, axis=1), np.linalg.norm(kappa, axis=1))
    return _terms(N, h, _cells(M, N, np.hstack([X_s, Jw.T]), nb, hw, push, J, kappa, m_a, m_b, offset))


def _terms(N: FloatArray, h: FloatArray, stack: Cell | None) -> OneTorqueTerms:
    """The terms from the stacked cells (none: the bound does not close)."""
    if stack is None:
        return OneTorqueTerms(N, h, ())
    return OneTorqueTerms(N, h, tuple(Cell(*x) for x in zip(*stack, strict=True)), stack)


def _cells(
    M: FloatArray, N: FloatArray, X: FloatArray, nb: int, hw: float, push: FloatArray, J: FloatArray, kappa: FloatArray,
    m_a: FloatArray, m_b: FloatArray, offset: tuple[float, float, FloatArray, FloatArray, FloatArray] | None,
) -> Cell | None:  # fmt: skip
    r"""The cells from their reference points (``J`` (k, 3, n), ``kappa`` (k, 3)) and masses
    :math:`[m_a, m_b]` (k each), all at once; ``X`` stacks the bodies' :math:`h_l`, :math:`M_l`, the identity and
    (with a payload) :math:`J_\omega^T`, each bounded through the reference's inverse; ``offset`` is
    :math:`(d, \mathrm{spin}, |\omega_k|, |J_{i,k}|, |\kappa_i|)`. One :class:`Cell` of stacked
    arrays; None where :math:`\rho(K) \ge 1` in some cell."""
    n, k = len(N), len(J)
    GV, V, lam = mass_directions(M, J)
    phi_a, phi_b = m_a[:, None] / (1.0 + m_a[:, None] * lam), m_b[:, None] / (1.0 + m_b[:, None] * lam)
    # (M + m J^T J)^{-1} X = N X - GV diag(phi(m)) GV^T X, affine in each phi_l in [phi_a,l, phi_b,l]: its entries'
    # largest magnitude is at a corner of that box
    corners = np.where(_CORNERS[None], phi_b[:, None], phi_a[:, None])  # (k, 8, 3)
    NX = N @ X
    B = np.empty((k, n, X.shape[1]))
    F = np.zeros((k, n))
    for s in range(0, k, _CHUNK):  # (chunk, 8, n, columns) at a time
        GVp = GV[s : s + _CHUNK, None] * corners[s : s + _CHUNK, :, None, :]  # (chunk, 8, n, 3)
        GX = np.swapaxes(GV[s : s + _CHUNK], 1, 2) @ X  # (chunk, 3, columns)
        B[s : s + _CHUNK] = np.abs(NX - GVp @ GX[:, None]).max(axis=1)
        if offset is not None:  # m M^-1 J^T, rows
            Vt = np.swapaxes(V[s : s + _CHUNK], 1, 2)[:, None]
            F[s : s + _CHUNK] = np.linalg.norm(np.abs(GVp @ Vt).max(axis=1), axis=2)
    B_h, B_M, B_I = B[:, :, :nb], B[:, :, nb : nb + n * nb].reshape(k, n, n, nb), B[:, :, nb + n * nb : nb + n * nb + n]
    beta = hw * B_h.sum(axis=2) + B_I @ push  # the links' bias (exact in each s_l) and the push
    K = hw * B_M.sum(axis=3)  # the links' inertia times |a|
    if offset is not None:  # the payload at c = c_i + delta, |delta| <= d (docs/theory.md, Lemma 10)
        d, spin, w_col, j_col, k_norm = offset
        B_w = np.linalg.norm(B[:, :, -3:], axis=2)  # M^-1 J_w^T, rows
        beta += d * spin * F + (m_b * d)[:, None] * B_w * (k_norm + d * spin)[:, None]
        K += (
            d * F[:, :, None] * w_col[None, None, :]
            + (m_b * d)[:, None, None] * B_w[:, :, None] * (j_col + d * w_col)[:, None, :]
        )
    W = np.empty((k, n, n))
    for i in range(k):
        W[i], ok = neumann_inverse(np.ascontiguousarray(K[i]))
        if not ok:
            return None
    return Cell(J, kappa, GV, V, phi_a, phi_b, W @ K, np.einsum("kji,ki->kj", W, beta))


_CHUNK = 64  # cells per batch in _cells: (64, 8, n, columns) floats, 13 MB on a 7-joint arm
_CORNERS = np.array([[(c >> i) & 1 for i in range(3)] for c in range(8)], dtype=bool)  # the box's 8 corners, per axis


def torque_interval(terms: OneTorqueTerms, tau: ArrayLike) -> tuple[FloatArray, FloatArray]:
    r"""Lemma 10: per joint, bounds on the acceleration of every plant of the set under the torque ``tau`` at the
    state of ``terms`` (:func:`one_torque_terms`); ``(-inf, inf)`` where the bound does not close."""
    n = len(terms.h)
    if not terms.cells:
        return np.full(n, -np.inf), np.full(n, np.inf)
    lo, hi = cell_intervals(terms, tau)
    return lo.min(axis=0), hi.max(axis=0)


def cell_intervals(terms: OneTorqueTerms, tau: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Lemma 10's bounds cell by cell, (cells, n) each: :func:`torque_interval` is their envelope (Lemma 9 in each cell
    for the reference's bounds over the cell's masses, every cell at once)."""
    t = np.asarray(tau, dtype=float)
    J, kappa, GV, V, phi_a, phi_b, C, c0 = _stacked(terms)
    a_s = terms.N @ (t - terms.h)
    w = GV * np.einsum("kil,ki->kl", V, np.einsum("kin,n->ki", J, a_s) + kappa)[:, None, :]
    base = a_s - np.einsum("kjl,kl->kj", w, phi_a)
    spread = w * (phi_b - phi_a)[:, None, :]
    lo_r, hi_r = base - np.maximum(spread, 0).sum(axis=2), base + np.maximum(-spread, 0).sum(axis=2)
    err = np.einsum("kji,ki->kj", C, np.maximum(np.abs(lo_r), np.abs(hi_r))) + c0
    return lo_r - err, hi_r + err


class BrakingTorque(NamedTuple):
    """:func:`braking_torque`: the torque and the deceleration Lemma 10 guarantees for it on every joint."""

    torque: FloatArray | None  # None: no torque within the effort limits (or the bound does not close)
    deceleration: float  # the least over the joints of -sign(dq_j) a_j's bound at that torque (rad/s²); -inf: none


_Form = tuple[list[tuple[Any, Any]], Any]  # an affine form: (columns, values) parts and its constant


class _Rows:
    r"""Sparse rows of :math:`A_{ub}x \le b_{ub}`, appended block by block."""

    def __init__(self) -> None:
        self.r: list[FloatArray] = []
        self.c: list[FloatArray] = []
        self.v: list[FloatArray] = []
        self.b: list[FloatArray] = []
        self.m = 0

    def add(self, parts: list[tuple[ArrayLike, ArrayLike]], rhs: ArrayLike) -> None:
        """One block of rows: each part is (columns, values), both (rows, k) (or broadcastable to it)."""
        b = np.atleast_1d(np.asarray(rhs, dtype=float))
        k = len(b)
        for cols, vals in parts:
            cc = np.asarray(cols).reshape(k, -1)
            va = np.asarray(vals, dtype=float)
            vv = np.broadcast_to(va if va.ndim == 0 else va.reshape(k, -1), cc.shape)
            self.r.append(np.repeat(np.arange(self.m, self.m + k), cc.shape[1]))
            self.c.append(cc.ravel())
            self.v.append(vv.ravel())
        self.b.append(b)
        self.m += k

    def matrix(self, size: int) -> tuple[sparse.csr_matrix, FloatArray]:
        A = sparse.coo_matrix((np.concatenate(self.v), (np.concatenate(self.r), np.concatenate(self.c))),
                              shape=(self.m, size))  # fmt: skip
        return A.tocsr(), np.concatenate(self.b)


def _program(terms: OneTorqueTerms, first: int, rows: _Rows) -> tuple[_Form, _Form]:
    r"""Lemma 10's interval as linear constraints in :math:`\tau` (columns 0..n-1), with each cell's variables from
    column ``first`` on: :math:`P^\pm_{jl}` above the spread's positive and negative parts and :math:`A_j` above
    :math:`|a_{ref,j}|`. Returns the affine forms (parts, constant) of the upper end :math:`\mathrm{hi}_j` and of
    :math:`-\mathrm{lo}_j`, a row per cell and joint (cell-major), every cell's rows in one block."""
    n, k = len(terms.h), len(terms.cells)
    N, h = terms.N, terms.h
    J, kappa, GV, V, phi_a, phi_b, C, c0 = _stacked(terms)
    base = first + 7 * n * np.arange(k)
    plus = base[:, None, None] + np.arange(3 * n).reshape(n, 3)  # (k, n, 3)
    minus = plus + 3 * n
    amax = base[:, None] + 6 * n + np.arange(n)  # (k, n)
    VtJ = np.einsum("kil,kin->kln", V, J)
    VB, Vb = VtJ @ N, np.einsum("kil,ki->kl", V, kappa) - VtJ @ (N @ h)  # V^T u = VB tau + Vb
    GVa = GV * phi_a[:, None, :]
    Aff, aff0 = (N - GVa @ VB).reshape(k * n, n), (-(N @ h) - np.einsum("kjl,kl->kj", GVa, Vb)).ravel()  # the base
    coef = GV * (phi_b - phi_a)[:, None, :]  # spread_jl = coef_jl (V^T u)_l
    S, s0 = (coef[..., None] * VB[:, None]).reshape(k * 3 * n, n), (coef * Vb[:, None, :]).ravel()
    wide, tau_cols = np.broadcast_to(np.arange(n), (k * 3 * n, n)), np.broadcast_to(np.arange(n), (k * n, n))
    amax_row, amax_cols = amax.reshape(-1, 1), np.repeat(amax, n, axis=0)
    for sgn, var in ((1.0, plus), (-1.0, minus)):  # P+ >= spread, P- >= -spread
        rows.add([(wide, sgn * S), (var.reshape(-1, 1), -1.0)], -sgn * s0)
    for sgn, var in ((1.0, minus), (-1.0, plus)):  # aff + sum P- <= A, -aff + sum P+ <= A
        rows.add([(tau_cols, sgn * Aff), (var.reshape(k * n, 3), 1.0), (amax_row, -1.0)], -sgn * aff0)
    C_rows, c0_rows = C.reshape(k * n, n), c0.ravel()
    upper = ([(tau_cols, Aff), (minus.reshape(k * n, 3), 1.0), (amax_cols, C_rows)], aff0 + c0_rows)
    neg_lower = ([(tau_cols, -Aff), (plus.reshape(k * n, 3), 1.0), (amax_cols, C_rows)], -aff0 + c0_rows)
    return upper, neg_lower


def _effort_bounds(effort: ArrayLike) -> list[tuple[float | None, float | None]]:
    return [(-x, x) if np.isfinite(x) else (None, None) for x in np.asarray(effort, dtype=float)]


def _envelope(terms: OneTorqueTerms, rows: _Rows, first: int) -> tuple[Any, Any, Any]:
    """Columns ``hi, -lo, a_bar`` (n each, from ``first`` on; the cells' variables follow them) with Lemma 10's
    constraints: every cell's upper end below ``hi``, its ``-lo`` below ``-lo``, and both below ``a_bar``."""
    n = len(terms.h)
    hi_c, nlo_c, a_c = (first + k * n + np.arange(n).reshape(-1, 1) for k in range(3))
    upper, neg_lower = _program(terms, first + 3 * n, rows)
    k = len(terms.cells)
    for (parts, const), col in ((upper, hi_c), (neg_lower, nlo_c)):
        rows.add([*parts, (np.tile(col, (k, 1)), -1.0)], -const)
    for col in (hi_c, nlo_c):
        rows.add([(col, 1.0), (a_c, -1.0)], np.zeros(n))
    return hi_c, nlo_c, a_c


def _size(terms: OneTorqueTerms, before: int) -> int:
    """Columns of a program with ``before`` leading ones, then hi, -lo, a_bar and the cells' variables."""
    n = len(terms.h)
    return before + 3 * n + 7 * n * len(terms.cells)


def braking_torque(
    terms: OneTorqueTerms,
    dq: ArrayLike,
    effort: ArrayLike,
    drift: tuple[FloatArray, FloatArray] | None = None,
    window: ArrayLike | None = None,
) -> BrakingTorque:
    r"""The torque :math:`|\tau| \le` ``effort`` that maximises the deceleration :math:`t` Lemma 10 guarantees on
    every joint against its velocity ``dq`` (:math:`\mathrm{sign}(\dot q_j)a_j \le -t` for every plant of the set),
    by one linear program (:func:`_braking_program`); the deceleration returned is recomputed by
    :func:`torque_interval` at the torque found, over every cell.

    With ``drift = (eta0, D)`` the program takes off the drift :math:`\eta_0 + D\bar a`, which grows with the bound
    :math:`\bar a \ge |a|` (Lemma 4's is linear in it: :func:`drift_slope`), and with ``window`` :math:`W` it also
    asks :math:`t \le W - (\mathrm{hi} - \mathrm{lo})/2 - \eta` (the design's velocity-window room, §8.6): it does
    not buy braking with accelerations whose drift or spread costs more. The deceleration returned is the braking
    alone, without either.

    With more than :data:`CUT_ABOVE` cells the program is solved over a subset of them and the subset grown by
    cutting planes: at each round's torque every cell is evaluated, and for each joint the cells that set its
    braking side, its upper and its lower end join the program, until none is new or the program's value is met
    (:data:`CUT_ROUNDS` rounds at most). The program over a subset only proposes torques: the guarantee is always
    Lemma 10 over every cell at the torque returned, the best of the rounds'."""
    v = np.asarray(dq, dtype=float)
    if not terms.cells:
        return BrakingTorque(None, -np.inf)
    if len(terms.cells) <= CUT_ABOVE:
        tau = _braking_program(terms, v, effort, drift, window)
        if not isinstance(tau, np.ndarray):
            return BrakingTorque(None, tau)
        lo, hi = torque_interval(terms, tau)  # the guarantee at the torque found, from the bound itself
        return BrakingTorque(tau, float(-np.max(np.where(v >= 0, hi, -lo))))
    n = len(v)
    eta0, D = drift if drift is not None else (np.zeros(n), np.zeros((n, n)))
    W = np.full(n, np.inf) if window is None else np.asarray(window, dtype=float)

    def score(tau: FloatArray) -> tuple[float, float, FloatArray, FloatArray]:
        """The program's objective at ``tau`` over every cell, the braking alone, and the cells' ends."""
        lo, hi = cell_intervals(terms, tau)
        lo_e, hi_e = lo.min(axis=0), hi.max(axis=0)
        eta = eta0 + D @ np.maximum(np.abs(lo_e), np.abs(hi_e))
        side = np.where(v >= 0, hi_e, -lo_e)
        t = np.minimum(-side - eta, W - 0.5 * (hi_e - lo_e) - eta)
        return float(t.min()), float(-side.max()), lo, hi

    _, _, lo, hi = score(np.zeros(n))
    active = sorted(_setting(lo, hi))
    best: BrakingTorque = BrakingTorque(None, -np.inf)
    best_t = -np.inf
    for _ in range(CUT_ROUNDS):
        sub = _subset(terms, active)
        tau = _braking_program(sub, v, effort, drift, window, value=True)
        if not isinstance(tau, tuple):
            return best if best.torque is not None else BrakingTorque(None, tau)
        tau, value = tau
        t, brake, lo, hi = score(tau)
        if t > best_t:
            best, best_t = BrakingTorque(tau, brake), t
        new = _setting(lo, hi) - set(active)
        if not new or value - t <= 1e-6 * (1.0 + abs(t)):
            break
        active = sorted(set(active) | new)
    return best


CUT_ABOVE, CUT_ROUNDS = 64, 12
""":func:`braking_torque` and the second route solve their programs over every cell up to ``CUT_ABOVE`` cells, by
cutting planes above."""


def _setting(lo: FloatArray, hi: FloatArray) -> set[int]:
    """The cells (rows of :func:`cell_intervals`) that set some joint's upper or lower end (a braking side is one of
    them)."""
    return {int(i) for x in (hi, -lo) for i in np.argmax(x, axis=0)}


def _braking_program(
    terms: OneTorqueTerms,
    v: FloatArray,
    effort: ArrayLike,
    drift: tuple[FloatArray, FloatArray] | None,
    window: ArrayLike | None,
    value: bool = False,
) -> Any:
    """:func:`braking_torque`'s linear program over the cells of ``terms``: the torque (with ``value``, and the
    program's optimum), or the deceleration to report where the solver finds none (inf: unbounded)."""
    n = len(v)
    rows = _Rows()
    size = _size(terms, n + 1)  # tau, t first
    t_col = np.full((n, 1), n)
    hi_c, nlo_c, a_c = _envelope(terms, rows, n + 1)
    eta0, D = drift if drift is not None else (np.zeros(n), np.zeros((n, n)))
    a_all = np.broadcast_to(a_c.ravel(), (n, n))
    side = np.where((v >= 0).reshape(-1, 1), hi_c, nlo_c)  # the side that opposes the velocity
    rows.add([(side, 1.0), (t_col, 1.0), (a_all, D)], -eta0)  # side + t + eta <= 0
    if window is not None:
        W = np.asarray(window, dtype=float)
        rows.add([(hi_c, 0.5), (nlo_c, 0.5), (t_col, 1.0), (a_all, D)], W - eta0)  # half the spread + t + eta <= W
    A, b = rows.matrix(size)
    cost = np.zeros(size)
    cost[n] = -1.0
    bounds = [*_effort_bounds(effort)] + [(None, None)] * (3 * n + 1) + [(0.0, None)] * (size - 4 * n - 1)
    lp = linprog(cost, A_ub=A, b_ub=b, bounds=bounds, method="highs")
    if lp.status != 0:
        return np.inf if lp.status == 3 else -np.inf
    tau = np.asarray(lp.x[:n])
    return (tau, float(lp.x[n])) if value else tau


def drift_slope(
    G_q: FloatArray, G_v: FloatArray, dq: FloatArray, eps_q: FloatArray, eps_v: FloatArray, T: float, beta: float = 0.5
) -> tuple[FloatArray, FloatArray]:
    r"""Lemma 4's drift as an affine function of the bound :math:`\bar a` (:func:`~.plant_set.drift_bound`), to first
    order, for the linear programs: :math:`\eta \approx \eta_0 + D\bar a` with :math:`\Delta q_0 = \varepsilon_q +
    (|\dot q| + \varepsilon_v)T`, :math:`G^0 = \min(G_q[..., 0], G_q[..., n + 1])` (the cap),
    :math:`\eta_0 = G^0\Delta q_0 + G_v\varepsilon_v` and :math:`D = (1 + \beta)(G^0T^2/2 + G_vT + H)`,
    :math:`H_{ji} = \sum_kG_q[j, k, 1 + i]\Delta q_{0,k}`; since :math:`\min(c, x + y) \le \min(c, x) + y`, it is
    above :func:`~.plant_set.lipschitz_q`'s drift but for the term in :math:`\bar a^2T^2`. The programs only propose
    torques: they are checked with the drift itself (:func:`_certified`, :func:`braking_margin`)."""
    n = len(dq)
    dq0 = eps_q + (np.abs(dq) + eps_v) * T
    G0 = np.minimum(G_q[:, :, 0], G_q[:, :, n + 1])
    H = np.einsum("jki,k->ji", G_q[:, :, 1 : n + 1], dq0)
    return G0 @ dq0 + G_v @ eps_v, (1.0 + beta) * (0.5 * T**2 * G0 + T * G_v + H)


# ---------------------------------------------------------------------- the layer's second route (docs/theory.md §8.5)
CELLS, MASS_CELLS = 2, 2  # the filter's and the design's cuts of the payload's centre box and mass (16 cells)
# the second route is tried where the box leaves a design state less braking than this (rad/s²), and the design's
# finer cuts while the route leaves less: a margin below it leaves a b no start can use (a joint at 0.1 rad/s with
# 0.5 rad to go needs 0.01), e.g. 2e-6 rad/s² on the Panda with links ±2 % and pushes, where the box's margin is
# positive and the certificate refuses every start
SECOND_ROUTE_BELOW = 0.01


def torque_within(
    terms: OneTorqueTerms,
    lower: ArrayLike,
    upper: ArrayLike,
    effort: ArrayLike,
    tau_nominal: ArrayLike,
    drift: tuple[FloatArray, FloatArray] | None = None,
) -> FloatArray | None:
    r"""A torque :math:`|\tau| \le` ``effort`` under which Lemma 10 keeps every plant's acceleration within
    [``lower`` + η, ``upper`` − η] (infinite ends are no constraint), the closest to ``tau_nominal`` in the
    effort-weighted :math:`\ell_1` distance, by one linear program; with ``drift = (eta0, D)`` the drift is
    :math:`\eta = \eta_0 + D\bar a` for the program's bound :math:`\bar a \ge |a|` (:func:`drift_slope`), else 0.
    The constraints are tightened by 1e-7 relative so that the solver's tolerance does not decide; None if it
    finds no torque. The caller checks the torque (:func:`_certified`)."""
    if not terms.cells:
        return None
    lo_b, hi_b, e, tn = (np.asarray(x, dtype=float) for x in (lower, upper, effort, tau_nominal))
    n = len(tn)
    rows = _Rows()
    size = _size(terms, 2 * n)  # tau, s (|tau - tau_nom| <= s) first
    eye = np.arange(n).reshape(-1, 1)
    for sgn in (1.0, -1.0):  # sgn (tau - tau_nom) <= s
        rows.add([(eye, sgn), (eye + n, -1.0)], sgn * tn)
    hi_c, nlo_c, a_c = _envelope(terms, rows, 2 * n)
    eta0, D = drift if drift is not None else (np.zeros(n), np.zeros((n, n)))
    a_all = np.broadcast_to(a_c.ravel(), (n, n))
    finite = lambda x: np.where(np.isfinite(x), x, 0.0)  # noqa: E731
    tight = 1e-7 * (1.0 + np.abs(finite(hi_b)) + np.abs(finite(lo_b)))
    for col, bound in ((hi_c, hi_b), (nlo_c, -lo_b)):  # hi + eta <= upper, -lo + eta <= -lower
        keep = np.isfinite(bound)
        if keep.any():
            rows.add([(col[keep], 1.0), (a_all[keep], D[keep])], (bound - eta0 - tight)[keep])
    A, b = rows.matrix(size)
    cost = np.zeros(size)
    cost[n : 2 * n] = 1.0 / np.where(np.isfinite(e) & (e > 0), e, 1.0)
    bounds = [*_effort_bounds(e)] + [(0.0, None)] * n + [(None, None)] * (2 * n) + [(0.0, None)] * (size - 4 * n)
    lp = linprog(cost, A_ub=A, b_ub=b, bounds=bounds, method="highs")
    if lp.status != 0:
        return None
    return np.minimum(np.maximum(np.asarray(lp.x[:n]), -e), e)


class OneTorqueStep(NamedTuple):
    """:func:`one_torque_step`: a torque certified by Lemma 10 for one period."""

    tau: FloatArray
    lower: FloatArray  # every plant's acceleration at the sample lies in [lower, upper] (Lemma 10)
    upper: FloatArray
    eta: FloatArray  # Lemma 4's drift over the horizon for a_mag
    a_mag: FloatArray  # >= |a^(m)| (Lemma 4's bound, raised where its consistency asked)


def one_torque_step(
    plant_set: PlantSet, q: ArrayLike, dq: ArrayLike, L: ArrayLike, U: ArrayLike, G_q: FloatArray, G_v: FloatArray,
    eps_q: FloatArray, eps_v: FloatArray, H: float, A: FloatArray, tau_nominal: ArrayLike,
    tau_previous: ArrayLike | None = None,
) -> OneTorqueStep | None:  # fmt: skip
    r"""The layer's second route (``docs/theory.md`` §8.5): a torque within the effort limits whose every plant's
    acceleration stays in Theorem 1's limits ``[L, U]`` over the horizon ``H``. Candidates are checked in turn by
    :func:`_certified` (Lemma 10 at the torque, Lemma 4's drift for its interval's magnitude): the nominal torque
    (clipped to the effort limits), then, with ``tau_previous`` (the last torque this route certified), torques
    between it and the nominal one. Then one linear program (:func:`torque_within`): Lemma 10's interval within
    ``[L + eta, U - eta]`` with Lemma 4's drift :math:`\eta` linear in the program's bound on :math:`|a|`
    (:func:`drift_slope`; sensor errors ``eps_q, eps_v``), and its torque checked like the others. ``A`` (the
    design box) is not used by the program. All this with the payload's cells of :data:`CELLS` first, then, where they
    certify no torque, with each of :data:`DESIGN_CELLS`' finer cuts in turn: the design's margins may rest on them
    (:func:`braking_margin`), and the route must find there what the design counted on. None if nothing is
    certified."""
    Lb, Ub, v = (np.asarray(x, dtype=float) for x in (L, U, dq))
    v = np.ascontiguousarray(v)
    effort = plant_set.robot.effort_limit
    drift = (G_q, G_v, v, eps_q, eps_v, float(H))
    slope = drift_slope(G_q, G_v, v, eps_q, eps_v, float(H))
    tau_n = np.minimum(np.maximum(np.asarray(tau_nominal, dtype=float), -effort), effort)
    candidates = [tau_n]
    if tau_previous is not None:
        tp = np.asarray(tau_previous, dtype=float)
        candidates += [tp + f * (tau_n - tp) for f in (0.5, 0.25, 0.0)]
    for cells, mass_cells in ((CELLS, MASS_CELLS), *DESIGN_CELLS):
        terms = one_torque_terms(plant_set, q, v, cells, mass_cells)
        if not terms.cells:
            continue
        for tau in candidates:
            step = _certified(terms, tau, Lb, Ub, drift)
            if step is not None:
                return step
        step = _within(terms, Lb, Ub, effort, tau_n, slope, drift)
        if step is not None:
            return step
    return None


def _within(
    terms: OneTorqueTerms, L: FloatArray, U: FloatArray, effort: FloatArray, tau_n: FloatArray,
    slope: tuple[FloatArray, FloatArray], drift: tuple[Any, ...],
) -> OneTorqueStep | None:  # fmt: skip
    """:func:`torque_within`'s torque, checked (:func:`_certified`); above :data:`CUT_ABOVE` cells, its program over
    a subset of them grown by cutting planes (the cells that set some joint's end at the torque found join it),
    each torque checked over every cell."""
    if len(terms.cells) <= CUT_ABOVE:
        tau = torque_within(terms, L, U, effort, tau_n, slope)
        return None if tau is None else _certified(terms, tau, L, U, drift)
    active = _setting(*cell_intervals(terms, tau_n))
    for _ in range(CUT_ROUNDS):
        tau = torque_within(_subset(terms, sorted(active)), L, U, effort, tau_n, slope)
        if tau is None:
            return None
        step = _certified(terms, tau, L, U, drift)
        if step is not None:
            return step
        new = _setting(*cell_intervals(terms, tau)) - active
        if not new:
            return None
        active |= new
    return None


def _certified(
    terms: OneTorqueTerms, tau: FloatArray, L: FloatArray, U: FloatArray, drift: tuple[Any, ...]
) -> OneTorqueStep | None:
    """The torque ``tau`` if Lemma 10's interval at it, widened by Lemma 4's drift for that interval's magnitude, lies
    in ``[L, U]`` on every joint (``drift``: :func:`~.plant_set.drift_box`'s arguments but the magnitude)."""
    if not np.isfinite(tau).all():
        return None
    lo, hi = torque_interval(terms, tau)
    a_bar = np.ascontiguousarray(np.maximum(np.abs(lo), np.abs(hi)))
    if not np.isfinite(a_bar).all():
        return None
    G_q, G_v, v, eps_q, eps_v, H = drift
    a_mag, eta, ok = drift_box(G_q, G_v, v, a_bar, eps_q, eps_v, H)
    if ok.all() and (lo - eta >= L).all() and (hi + eta <= U).all():
        return OneTorqueStep(tau, lo, hi, eta, a_mag)
    return None


def braking_margin(
    plant_set: PlantSet, q: ArrayLike, dq: ArrayLike, G_q: FloatArray, G_v: FloatArray, eps_q: FloatArray,
    eps_v: FloatArray, T: float, window: FloatArray, enough: float = SECOND_ROUTE_BELOW,
) -> FloatArray:  # fmt: skip
    r"""The design's braking margin at one state by the second route (§8.6, check 3), per joint: the deceleration
    against the velocity that :func:`braking_torque`'s torque is guaranteed (Lemma 10), less Lemma 4's drift for its
    interval's magnitude, and no more than the velocity window leaves (as the box's margin:
    :math:`(\Delta_2 - \delta_2 - 4\varepsilon_v)/(4T)` less the interval's half-width and the drift). All
    :math:`-\infty` where the bound does not close or no torque exists.

    The payload's cells are those of the filter's second route (:data:`CELLS`, :data:`MASS_CELLS`) first, then the
    finer cuts of :data:`DESIGN_CELLS` while the margin stays below ``enough`` (rad/s²; a light wrist under a
    payload needs them for the bound to close); the best margin is returned. The filter's route
    (:func:`one_torque_step`) takes the same cuts in turn where a coarser one certifies no torque."""
    v = np.asarray(dq, dtype=float)
    best = np.full(len(v), -np.inf)
    for cells, mass_cells in ((CELLS, MASS_CELLS), *DESIGN_CELLS):
        terms = one_torque_terms(plant_set, q, v, cells, mass_cells)
        margin = _braking_margin(plant_set, terms, v, G_q, G_v, eps_q, eps_v, T, window)
        if margin.min() > best.min():
            best = margin
        if best.min() >= enough:
            break
    return best


DESIGN_CELLS = ((4, 2), (8, 2))
""":func:`braking_margin`'s finer cuts of the payload's centre box (per axis) and mass: 128 and 1024 cells."""


def _braking_margin(
    plant_set: PlantSet, terms: OneTorqueTerms, v: FloatArray, G_q: FloatArray, G_v: FloatArray, eps_q: FloatArray,
    eps_v: FloatArray, T: float, window: FloatArray,
) -> FloatArray:  # fmt: skip
    """:func:`braking_margin` with one cut of the payload's cells (``terms``)."""
    room = (window - 4.0 * eps_v) / (4.0 * T)
    bt = braking_torque(terms, v, plant_set.robot.effort_limit, drift_slope(G_q, G_v, v, eps_q, eps_v, T), room)
    if bt.torque is None or not np.isfinite(bt.deceleration):
        return np.full(len(v), -np.inf)
    lo, hi = torque_interval(terms, bt.torque)
    a_bar = np.ascontiguousarray(np.maximum(np.abs(lo), np.abs(hi)))
    _, eta, ok = drift_box(G_q, G_v, np.ascontiguousarray(v), a_bar, eps_q, eps_v, float(T))
    if not ok.all():
        return np.full(len(v), -np.inf)
    brake = -np.where(v >= 0, hi, -lo)  # the deceleration against the velocity each joint is guaranteed
    return np.asarray(np.minimum(brake - eta, room - 0.5 * (hi - lo) - eta), dtype=float)
