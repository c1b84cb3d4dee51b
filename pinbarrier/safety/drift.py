r"""A proved bound on the drift of the acceleration over one horizon (``docs/theory.md`` §8.3, Lemma 8).

Assumption A2 bounds how far the true acceleration moves from :math:`a^{(m)}` while the state moves through
Lemma 4's excursion box, with sampled constants. For a chain of revolute joints the same quantity has a proved
bound: :math:`M_p(q)(a - a^{(m)}) = ID_p(x_m, a^{(m)}) - ID_p(x, a^{(m)})` for one torque, and the right side is
its first-order Taylor term at the sample (Pinocchio's exact derivatives of the set's centre, plus the other
plants' deviation) and a second-order remainder over the box. The remainder and the deviation are bounded over
*every* configuration by the chain's lever arms (:func:`derivative_bounds`): with :math:`S_a` the joint twists,
:math:`\partial_r S_a = [S_r, S_a]` for :math:`r \prec a`, and a body's inertia moving with every joint before it,
every derivative of :math:`M_{ij}` is a sum over bodies of :math:`x^TI_ly` for nested brackets :math:`x, y` of
joint twists (gravity: one letter the constant twist of :math:`g`), and
:math:`|x^TI_ly| \le \|x\|_{I_l}\|y\|_{I_l}`.

The filter uses A2's constants to choose the command; :func:`proved_drift` then says, per sample, whether the
proved bound is below the drift the filter allowed for (``FilterStep.drift_proved``). Where it is, that sample's
guarantee does not rest on A2.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from .levers import lever_arms, moving_joints, revolute_chain

if TYPE_CHECKING:
    from ..robot import Robot
    from .plant_set import ModelAtState, PlantSet, StateTerms
    from .uncertainty import Uncertainty

FloatArray = NDArray[np.float64]

_GRAVITY = -1  # the letter of gravity's constant twist in a bracket word


class DriftConstants(NamedTuple):
    """Bounds over every configuration (revolute joints): ``M[k][i, j, r1..rk] >= |d^k M_ij/dq_r1..dq_rk|`` and
    ``g[k][i, r1..rk] >= |d^k g_i/...|`` for every plant of the set; ``pay_M``, ``pay_g`` the same for how much
    the payload's share changes when its centre moves in its box (k = 1, 2 and 1). ``deviation``: one Pinocchio
    model per share of the plants' deviation from the set's centre whose derivatives are taken exactly at the
    sample: each link at half the scale range, and half the payload at its box's centre."""

    M: tuple[FloatArray, ...]  # k = 1, 2, 3
    g: tuple[FloatArray, ...]  # k = 1, 2
    pay_M: tuple[FloatArray, ...]  # k = 1, 2 (zeros without a payload)
    pay_g: tuple[FloatArray, ...]  # k = 1
    deviation: tuple[tuple[pin.Model, pin.Data, pin.Model, pin.Data], ...]
    gamma: tuple[FloatArray, ...]  # christoffel(M[k]): Γ and its first two derivatives, built once
    pay_gamma: tuple[FloatArray, ...]  # christoffel(pay_M[k]), k = 1, 2


def _ancestry(robot: Robot) -> NDArray[np.bool_]:
    """``anc[a, l]``: joint ``a`` is an ancestor of body ``l`` or its own joint."""
    model, n = robot.model, robot.nv
    anc = np.zeros((n, n), dtype=bool)
    for body in range(1, model.njoints):
        anc[np.array(moving_joints(model, body)) - 1, body - 1] = True
    return anc


def _derive(
    terms: list[tuple[tuple[int, ...], tuple[int, ...]]], r: int, anc: NDArray[np.bool_]
) -> list[tuple[tuple[int, ...], tuple[int, ...]]]:
    r""":math:`\partial_r` of a sum of :math:`x^TI_ly` over words, for a joint ``r`` that moves body :math:`l`: minus
    the terms with one letter :math:`a` of :math:`x` (then of :math:`y`) that ``r`` does not move bracketed by
    :math:`S_r` (ad is a derivation; the letters ``r`` moves and :math:`I_l` rotate together, which cancels)."""
    out: list[tuple[tuple[int, ...], tuple[int, ...]]] = []
    for x, y in terms:
        for a in x:
            if a == _GRAVITY or (a != r and not anc[r, a]):
                out.append(((*x, r), y))
        for a in y:
            if a == _GRAVITY or (a != r and not anc[r, a]):
                out.append((x, (*y, r)))
    return out


def _tensors(robot: Robot, bodies: list[tuple[float, float, FloatArray, NDArray[np.bool_]]], order_m: int,
             order_g: int, shift: float | None = None) -> tuple[tuple[FloatArray, ...], tuple[FloatArray, ...]]:  # fmt: skip
    r"""The derivative bounds of :class:`DriftConstants` for ``bodies`` (mass, largest central inertia, lever arms,
    the joints that move it). With ``shift`` = :math:`d` (a point mass whose centre moves by up to :math:`d`):
    bounds on how much each term changes, :math:`|V_x\cdot V_y - V_x^0\cdot V_y^0| \le m\,d(\omega_xV_y +
    \omega_yV_x + \omega_x\omega_yd)`, since a word's velocity moves by :math:`\omega_x \times \delta`."""
    n = robot.nv
    g0 = float(np.linalg.norm(robot.model.gravity.linear))
    anc = _ancestry(robot)
    M = [np.zeros((n, n) + (n,) * k) for k in range(1, order_m + 1)]
    g = [np.zeros((n,) + (n,) * k) for k in range(1, order_g + 1)]
    for mass, lam, rho, support in bodies:

        @functools.cache
        def norm(letters: tuple[int, ...], mass: float = mass, lam: float = lam, rho: FloatArray = rho) -> float:
            # a word's angular part is a unit vector or shorter and its velocity at the body's centre at most the
            # sum of its letters' lever arms; with gravity's letter it is a translation of size at most g0
            if _GRAVITY in letters:
                return float(np.sqrt(mass) * g0)
            return float(np.sqrt(mass * sum(rho[a] for a in letters) ** 2 + lam))

        @functools.cache
        def speed(letters: tuple[int, ...], rho: FloatArray = rho) -> tuple[float, float]:
            """(|angular part| bound, velocity bound at the centre) of a word."""
            return (0.0, g0) if _GRAVITY in letters else (1.0, float(sum(rho[a] for a in letters)))

        def pair(x: tuple[int, ...], y: tuple[int, ...], mass: float = mass) -> float:
            if shift is None:
                return norm(tuple(sorted(x))) * norm(tuple(sorted(y)))
            (wx, vx), (wy, vy) = speed(tuple(sorted(x))), speed(tuple(sorted(y)))
            return mass * shift * (wx * vy + wy * vx + wx * wy * shift)

        joints = [int(j) for j in np.flatnonzero(support)]
        Words = list[tuple[tuple[int, ...], tuple[int, ...]]]
        starts: list[tuple[tuple[int, ...], Words, list[FloatArray], int]] = [
            ((i, j), [((i,), (j,))], M, order_m) for i in joints for j in joints
        ]
        starts += [((i,), [((i,), (_GRAVITY,))], g, order_g) for i in joints]
        for index, first, out, order in starts:
            level: dict[tuple[int, ...], Words] = {(): first}
            for k in range(order):
                nxt: dict[tuple[int, ...], Words] = {}
                for idx, terms in level.items():
                    for r in joints:
                        d = _derive(terms, r, anc)
                        if d:
                            nxt[(*idx, r)] = d
                            out[k][(*index, *idx, r)] += sum(pair(x, y) for x, y in d)
                level = nxt
    return tuple(M), tuple(g)


def derivative_bounds(robot: Robot, uncertainty: Uncertainty) -> DriftConstants:
    r""":class:`DriftConstants` of the set (revolute joints; raises ``ValueError`` otherwise). Bodies: every link at
    the largest scale, and the payload as a point mass :math:`m_{\max}` in its box; the payload's centre moving by up
    to :math:`d`, the half-diagonal of its box; the deviation models."""
    if not revolute_chain(robot):
        raise ValueError(f"{robot.name}: Lemma 8 is derived for revolute joints only")
    model, n, u = robot.model, robot.nv, uncertainty
    rho_links, rho_pay = lever_arms(robot, u)
    anc = _ancestry(robot)
    s_lo, s_hi = u.scale
    scale = max(s_hi, 1.0)
    links = [
        (scale * model.inertias[b + 1].mass, scale * float(np.linalg.eigvalsh(model.inertias[b + 1].inertia).max()),
         rho_links[:, b], anc[:, b])
        for b in range(n)
    ]  # fmt: skip
    payload = [(u.payload_mass, 0.0, rho_pay, anc[:, u.payload_body])] if u.payload_mass > 0 else []
    M, g = _tensors(robot, links + payload, 3, 2)
    lo, hi = np.asarray(u.com_lower), np.asarray(u.com_upper)
    pay_M, pay_g = _tensors(robot, payload, 2, 1, shift=float(np.linalg.norm(0.5 * (hi - lo))))
    # the deviation's shares, each its own model (the other bodies massless; Pinocchio's derivatives are linear in them)
    shares = [(b + 1, pin.Inertia.FromDynamicParameters(0.5 * (s_hi - s_lo) * robot.theta[10 * b : 10 * b + 10]))
              for b in range(n)]  # fmt: skip
    if u.payload_mass > 0:
        shares.append((u.payload_body + 1, pin.Inertia(0.5 * u.payload_mass, 0.5 * (lo + hi), np.zeros((3, 3)))))
    deviation = []
    for joint, inertia in shares:
        with_g = pin.Model(model)
        for k in range(1, with_g.njoints):
            with_g.inertias[k] = inertia if k == joint else pin.Inertia.Zero()
        no_g = pin.Model(with_g)
        no_g.gravity = pin.Motion.Zero()
        deviation.append((with_g, with_g.createData(), no_g, no_g.createData()))
    gamma = tuple(christoffel(D) for D in M)
    return DriftConstants(M, g, pay_M, pay_g, tuple(deviation), gamma, tuple(christoffel(D) for D in pay_M))


def christoffel(D: FloatArray) -> FloatArray:
    r"""A bound on :math:`\Gamma_{ijk} = \tfrac12(\partial_kM_{ij} + \partial_jM_{ik} - \partial_iM_{jk})` (and on its
    derivatives) from bounds ``D[i, j, k, ...]`` on :math:`|\partial_kM_{ij}|` (...)."""
    rest = tuple(range(3, D.ndim))
    return 0.5 * (D + np.swapaxes(D, 1, 2) + np.transpose(D, (2, 0, 1, *rest)))


def proved_drift(
    plant_set: PlantSet,
    constants: DriftConstants,
    terms: StateTerms,
    ms: ModelAtState,
    q: FloatArray,
    dq: FloatArray,
    a_mag: FloatArray,
    a_box: FloatArray,
    eps_q: FloatArray,
    eps_v: FloatArray,
    T: float,
    beta: float = 0.5,
) -> FloatArray:
    r"""Lemma 8: :math:`|a(t) - a^{(m)}| \le \eta` for every plant of the set and every state of Lemma 4's box of
    :math:`\hat a = (1 + \beta)` ``a_box`` over ``T``, when :math:`|a^{(m)}| \le` ``a_mag``; ``inf`` where the
    Neumann bound on :math:`M_p(q)^{-1}` does not apply."""
    n = q.shape[0]
    a_hat = (1.0 + beta) * a_box
    dQ = eps_q + (np.abs(dq) + eps_v) * T + 0.5 * a_hat * T**2
    dV = eps_v + a_hat * T
    v_bar = np.abs(dq) + dV
    c = plant_set.center_robot
    qc = c.configuration(q)
    # first order at the sample, sup over |a| <= a_mag: the centre's exact derivatives, plus every share of the other
    # plants' deviation exactly, plus the payload's centre moving in its box
    models = [(c.model, c.data, c._model_nog, c._data_nog), *constants.deviation]
    J_q, J_v = np.zeros((n, n)), np.zeros((n, n))
    dM = constants.pay_M[0].copy()  # >= |dM_ij/dq_s| of every plant at the sample
    for model, data, no_g, data_no_g in models:
        pin.computeRNEADerivatives(model, data, qc, dq, np.zeros(n))
        J_q += np.abs(data.dtau_dq)
        J_v += np.abs(data.dtau_dv)
        for j in range(n):  # column j of dM/dq: RNEA derivatives at a unit acceleration, no velocity or gravity
            pin.computeRNEADerivatives(no_g, data_no_g, qc, np.zeros(n), np.eye(n)[j])
            dM[:, j, :] += np.abs(data_no_g.dtau_dq)
    pG, pg = constants.pay_gamma, constants.pay_g
    J_q = J_q + np.einsum("ijs,j->is", dM, a_mag)
    J_q += np.einsum("ijks,j,k->is", pG[1], np.abs(dq), np.abs(dq)) + pg[0]
    J_v = J_v + 2.0 * np.einsum("ijk,j->ik", pG[0], np.abs(dq))
    # second order over the box, every plant
    M, g, G = constants.M, constants.g, constants.gamma
    H_qq = np.einsum("ijst,j->ist", M[1], a_mag) + np.einsum("ijkst,j,k->ist", G[2], v_bar, v_bar) + g[1]
    H_qv = 2.0 * np.einsum("ijks,j->isk", G[1], v_bar)
    H_vv = 2.0 * G[0]
    rest = 0.5 * (
        np.einsum("ist,s,t->i", H_qq, dQ, dQ)
        + 2.0 * np.einsum("isk,s,k->i", H_qv, dQ, dV)
        + np.einsum("ijk,j,k->i", H_vv, dV, dV)
    )
    r_bar = J_q @ dQ + J_v @ dV + rest
    # M_p(q) = M_p(q_m) + E over the box; |M_p(q_m)^{-1}| <= Z (Lemma 3's (I - K)^{-1}|R|, Lemma 1's sqrt bound)
    E_bar = np.einsum("ijs,s->ij", dM, dQ) + 0.5 * np.einsum("ijst,s,t->ij", M[1], dQ, dQ)
    N = ms.N
    Z = np.sqrt(np.outer(np.diag(N), np.diag(N))) / ms.sigma
    if ms.pc.invertible:  # |M_p^{-1}| = |(R M_p)^{-1} R| <= (I - K)^{-1}|R|, R = M_c(q_m)^{-1} the centre's
        M_c = plant_set.model(terms, plant_set.theta_center)[0]
        Z = np.minimum(Z, ms.pc.IK @ np.abs(np.linalg.inv(M_c)))
    K = Z @ E_bar
    if not np.isfinite(K).all() or np.max(np.abs(np.linalg.eigvals(K))) >= 1.0:
        return np.full(n, np.inf)
    return np.linalg.solve(np.eye(n) - K, Z @ r_bar)  # type: ignore[no-any-return]
