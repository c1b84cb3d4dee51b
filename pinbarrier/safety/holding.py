r"""Holding against gravity (certificate check 2, ``docs/theory.md`` §8.6): how much torque the heaviest plant of
the set needs to hold itself, from above and from below.

* :func:`holding_bound` — what the check uses: per joint the smaller of two bounds of
  :math:`|g_{p,i}(q)|` that hold for every plant and every configuration.
  * :func:`lever_bound` — Proposition 6, from lever arms (triangle inequality). Any arm. It lines every link up at
    once.
  * :func:`subtree_bound` — Proposition 7, from the leaves: the first moment of what each joint carries, its
    distance from the axis bounded by a ball, a cylinder and (chains) a profile of its axial and radial parts per
    joint. Revolute arms; within 1.7 % of the need found on 15 of the campaign's 17 arms.
  :func:`largest_payload` is the payload at the check's edge.
* :func:`holding_need` — a search, not a bound: configurations in the bounds where some plant of the set needs
  the most torque, that need computed *exactly* there (each link at the end of its scale range that adds to the
  torque's side, the payload full or absent at the corner of its box that adds most). A need above a joint's room
  proves the check cannot pass for this set, whatever the bound; a need below it after the bounds refused says
  their conservatism refused it. The certificate reports which (``Certificate.notes``); :func:`payload_held` is the
  payload above which the plants found fail.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from .design import position_box
from .levers import gravity_factors, lever_arms, moving_joints, revolute_chain, vertical_joints

if TYPE_CHECKING:
    from ..bounds import JointBounds
    from ..robot import Robot
    from .uncertainty import Uncertainty

FloatArray = NDArray[np.float64]

G0 = 9.81
"""Gravity's magnitude in Proposition 6 (m/s²)."""


def lever_bound(robot: Robot, uncertainty: Uncertainty) -> tuple[FloatArray, FloatArray]:
    r"""Proposition 6 as (the links' share at the upper scale, the payload's share per kg):
    :math:`\bar g_i = g_0s_i(\sum_{l\succeq i}s_{hi}m_lr_{il} + m_{\max}r_{i,pay})`, every configuration."""
    R, R_pay = lever_arms(robot, uncertainty)
    s = G0 * gravity_factors(robot)
    masses = np.array([robot.model.inertias[i].mass for i in range(1, robot.model.njoints)])
    return s * (R @ (uncertainty.scale[1] * masses)), s * R_pay


def subtree_bound(robot: Robot, uncertainty: Uncertainty) -> FloatArray | None:
    r"""Proposition 7: :math:`\bar g_i = g_0s_i\rho_i \ge |g_{p,i}(q)|` for every plant and every configuration,
    :math:`\rho_i` a bound on the distance from joint :math:`i`'s axis of the first moment :math:`S_i` of everything
    the joint carries, built from the leaves: each joint's set of :math:`S` (in its own frame) is bounded by a ball
    (:math:`|S| \le B`), a cylinder about its axis (radius :math:`\rho`, axial range :math:`[\zeta_{lo},
    \zeta_{hi}]`) and, on a chain, a profile (:func:`_profile`); the parent's follow from the child's through the
    joint's placement, whatever the child's angle, keeping the tightest (``docs/theory.md`` §8.6). None if a joint
    is not revolute."""
    if not revolute_chain(robot):
        return None
    model = robot.model
    nj = model.njoints
    data = model.createData()
    pin.computeJointJacobians(model, data, robot.configuration(robot.neutral()))
    axis = {}
    for k in range(1, nj):  # a revolute joint's axis in its own frame (constant)
        a = np.asarray(pin.getJointJacobian(model, data, k, pin.LOCAL)).reshape(6, -1)[3:, model.joints[k].idx_v]
        axis[k] = a / np.linalg.norm(a)
    children: dict[int, list[int]] = {k: [] for k in range(nj)}
    for k in range(1, nj):
        children[model.parents[k]].append(k)
    s_lo, s_hi = float(uncertainty.scale[0]), float(uncertainty.scale[1])
    m_max, L = float(uncertainty.payload_mass), uncertainty.payload_body + 1
    corners = uncertainty.com_corners()
    M_lo: dict[int, float] = {}
    M_hi: dict[int, float] = {}
    sets: dict[int, tuple[float, float, float, float]] = {}  # (zeta_lo, zeta_hi, rho, B) of S_k in frame k
    chain = all(len(children[k]) <= 1 for k in range(1, nj))
    profiles: dict[int, FloatArray] = {}  # chains: the upper hull of (axial, radial) of S_k (Proposition 7, profile)
    for k in range(nj - 1, 0, -1):  # Pinocchio numbers a child after its parent
        z, m_k, c_k = axis[k], model.inertias[k].mass, np.asarray(model.inertias[k].lever)
        own = [s * m_k * c_k for s in (s_lo, s_hi)]  # the body's own moment, each end of its scale
        if k == L:  # and the payload: absent, or full at a corner of its box
            own = [o + m * c for o in own for m in (0.0, m_max) for c in corners]
        offsets, ball, cyl = [], 0.0, 0.0
        for ch in children[k]:
            pl = model.jointPlacements[ch]
            t, u = np.asarray(pl.translation), np.asarray(pl.rotation) @ axis[ch]
            zl, zh, rho, B = sets[ch]
            offsets.append(([M * t for M in (M_lo[ch], M_hi[ch])], u, (zl, zh)))
            ball += B
            cyl += rho
        slack = sum(
            sets[ch][2] * float(np.linalg.norm(np.cross(u, z)))
            for ch, (_, u, _) in zip(children[k], offsets, strict=True)
        )

        # ball: each child's S anywhere within |S| <= B; cylinder: its axial part along u ranges over
        # [zeta_lo, zeta_hi] (a rotation about the child's axis keeps it), its radial part has norm <= rho
        rb, nb, zlb, zhb = _extremes(z, [own] + [Mt for Mt, _, _ in offsets])
        rc, nc, zlc, zhc = _extremes(z, [own] + [[x + u * tau for x in Mt for tau in zeta] for Mt, u, zeta in offsets])
        sets[k] = (max(zlb - ball, zlc - slack), min(zhb + ball, zhc + slack), min(rb + ball, rc + cyl),
                   min(nb + ball, nc + cyl))  # fmt: skip
        if chain:
            ch_data = None
            if children[k]:
                ch = children[k][0]
                ch_data = (profiles[ch], offsets[0][0], offsets[0][1])
            profiles[k] = _profile(z, own, ch_data)
            sets[k] = (*sets[k][:2], min(sets[k][2], float(profiles[k][:, 1].max())), sets[k][3])
        M_lo[k] = s_lo * m_k + sum(M_lo[ch] for ch in children[k])
        M_hi[k] = s_hi * m_k + (m_max if k == L else 0.0) + sum(M_hi[ch] for ch in children[k])
    g0 = float(np.linalg.norm(model.gravity.linear))
    return g0 * gravity_factors(robot) * np.array([sets[k][2] for k in range(1, nj)])


PROFILE_ANGLES = 256
"""Angles at which :func:`_profile` turns a child's radial part (the rest of the circle is covered by padding)."""
PROFILE_BINS = 512
"""Axial bins to which :func:`_profile` reduces its points before the hull (each bin by a box that covers it)."""


def _profile(
    z: FloatArray, own: list[FloatArray], child: tuple[FloatArray, list[FloatArray], FloatArray] | None
) -> FloatArray:
    r"""The upper hull of the points :math:`(S\cdot z, |P_\perp S|)` that covers every first moment :math:`S` of a
    joint (Proposition 7, profile form): ``own`` the vertices of everything but the child's turned moment, ``child``
    the child's hull, its offset vertices :math:`M_{ch}t_{ch}` and axis :math:`u` in this frame. The child's radial
    part turns through the whole circle: sampled at :data:`PROFILE_ANGLES` angles, each image padded by
    :math:`\rho\,\Delta\varphi/2` both ways along the axis and outward (the image moves at most :math:`\rho` per
    radian)."""
    base = np.array(own, dtype=float)
    if child is None:
        X = base
        pts = np.column_stack([X @ z, np.linalg.norm(X - np.outer(X @ z, z), axis=1)])
    else:
        hull, offsets, u = child
        base = (base[:, None, :] + np.array(offsets)[None, :, :]).reshape(-1, 3)
        e1 = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(u, e1)
        phi = 2.0 * np.pi * np.arange(PROFILE_ANGLES) / PROFILE_ANGLES
        E = np.outer(np.cos(phi), e1) + np.outer(np.sin(phi), e2)  # unit vectors perpendicular to u
        tau, rho = hull[:, 0], hull[:, 1]
        # (hull vertex, base vertex, angle, 3): base + u tau + rho e
        X = base[None, :, None, :] + (u * tau[:, None])[:, None, None, :] + rho[:, None, None, None] * E[None, None]
        ax = X @ z
        rad = np.linalg.norm(X - ax[..., None] * z, axis=-1)
        pad = np.broadcast_to((rho * np.pi / PROFILE_ANGLES)[:, None, None], ax.shape)
        pts = np.concatenate(
            [np.column_stack([(ax - pad).ravel(), (rad + pad).ravel()]),
             np.column_stack([(ax + pad).ravel(), (rad + pad).ravel()])]
        )  # fmt: skip
    return _upper_hull(pts)


def _upper_hull(pts: FloatArray) -> FloatArray:
    """Vertices, by increasing axial coordinate, of the upper hull of ``pts`` (n, 2): every point lies under the
    polyline between the first and the last axial value. The points are first reduced to :data:`PROFILE_BINS` axial
    bins, each replaced by its two upper corners (a box over its points: a cover, not an approximation)."""
    lo, hi = float(pts[:, 0].min()), float(pts[:, 0].max())
    if hi - lo > 0 and len(pts) > 2 * PROFILE_BINS:
        width = (hi - lo) / PROFILE_BINS
        idx = np.minimum(((pts[:, 0] - lo) / width).astype(np.int64), PROFILE_BINS - 1)
        top = np.full(PROFILE_BINS, -np.inf)
        np.maximum.at(top, idx, pts[:, 1])
        used = np.flatnonzero(np.isfinite(top))
        left = lo + used * width
        pts = np.concatenate([np.column_stack([left, top[used]]), np.column_stack([left + width, top[used]])])
    order = np.lexsort((-pts[:, 1], pts[:, 0]))  # by axial value, the highest first among equal ones
    chain: list[tuple[float, float]] = []
    last = None
    for x, y in pts[order]:
        if last is not None and x == last:  # a lower point at the same axial value: under the one kept
            continue
        last = x
        while len(chain) >= 2:
            (x0, y0), (x1, y1) = chain[-2], chain[-1]
            if (x1 - x0) * (y - y0) - (y1 - y0) * (x - x0) >= 0:  # chain[-1] is not above the segment: drop it
                chain.pop()
            else:
                break
        chain.append((float(x), float(y)))
    return np.array(chain)


MAX_VERTICES = 4096
"""Above this many vertex sums (a joint with many children), :func:`_extremes` adds each part's extremes instead."""


def _extremes(z: FloatArray, choices: list[list[FloatArray]]) -> tuple[float, float, float, float]:
    """Over the sums of one vector from each list (the vertices of a convex set): the largest distance from the
    axis ``z``, the largest norm and the range along ``z`` (each attained at a vertex: convex, or linear)."""
    import itertools

    if np.prod([len(c) for c in choices]) > MAX_VERTICES:  # many children (a hand, a tree): each part's own
        # extremes, summed (the triangle inequality; the axial range is linear, so its ends still add exactly)
        parts = [_extremes(z, [c]) for c in choices]
        return (sum(p[0] for p in parts), sum(p[1] for p in parts), sum(p[2] for p in parts),
                sum(p[3] for p in parts))  # fmt: skip
    r_max = n_max = 0.0
    a_lo, a_hi = np.inf, -np.inf
    for combo in itertools.product(*choices):
        x = np.sum(combo, axis=0)
        xa = float(x @ z)
        r_max = max(r_max, float(np.linalg.norm(x - xa * z)))
        n_max = max(n_max, float(np.linalg.norm(x)))
        a_lo, a_hi = min(a_lo, xa), max(a_hi, xa)
    return r_max, n_max, a_lo, a_hi


def holding_bound(robot: Robot, uncertainty: Uncertainty) -> FloatArray:
    r""":math:`\bar g_i \ge |g_{p,i}(q)|` for every plant of the set and every :math:`q` (check 2): the smaller of
    Proposition 6 (:func:`lever_bound`) and Proposition 7 (:func:`subtree_bound`, revolute arms) per joint."""
    links, per_kg = lever_bound(robot, uncertainty)
    bound = links + uncertainty.payload_mass * per_kg
    sub = subtree_bound(robot, uncertainty)
    return bound if sub is None else np.minimum(bound, sub)


def largest_payload(robot: Robot, uncertainty: Uncertainty, room: ArrayLike, digits: int = 3) -> float:
    """The largest payload mass (kg) with which :func:`holding_bound` stays within ``room`` on every joint, rounded
    down to ``digits`` significant digits (both bounds grow with the payload, so bisection finds it); inf if the
    payload loads no joint, 0 if the links alone exceed the room."""
    from dataclasses import replace

    room = np.asarray(room, dtype=float)

    def fits(m: float) -> bool:
        return bool((holding_bound(robot, replace(uncertainty, payload_mass=m)) <= room).all())

    if not fits(0.0):
        return 0.0
    links, per_kg = lever_bound(robot, uncertainty)
    with np.errstate(divide="ignore", invalid="ignore"):  # Proposition 6 alone passes up to this (affine)
        m_lo = float(max(0.0, np.min(np.where(per_kg > 0, (room - links) / per_kg, np.inf))))
    if not np.isfinite(m_lo):
        return float("inf")
    m_hi = max(2.0 * m_lo, 1e-3)
    while fits(m_hi):
        m_lo, m_hi = m_hi, 2.0 * m_hi
        if m_hi > 1e6:
            return float("inf")
    return bisect_down(fits, m_lo, m_hi, digits)


def bisect_down(
    fits: Callable[[float], bool], lo: float, hi: float, digits: int = 3, steps: int = 14, monotone: bool = True
) -> float:
    """A value in ``[lo, hi)`` that ``fits``, from ``lo`` (which must fit) by bisection toward ``hi`` (which need
    not), rounded down to ``digits`` significant digits. Where ``fits`` is monotone (holding) it is the largest to
    those digits; otherwise (braking, not known to be monotone) one that fits: the rounded value is checked again,
    and the unrounded one kept if it fails."""
    for _ in range(steps):  # 2^-14 of the bracket, below the digits kept
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fits(mid) else (lo, mid)
    e = 10.0 ** (np.floor(np.log10(lo)) - digits + 1) if lo > 0 else 1.0
    down = float(np.floor(lo / e) * e)
    return down if monotone or down == lo or fits(down) else lo


ASCENT_STEPS = 40
"""Gradient steps of :func:`holding_need`'s ascent per joint."""


class HoldingNeed(NamedTuple):
    r"""What :func:`holding_need` found, per joint :math:`i`: at ``q[i]`` a plant of the set needs
    ``need[i]`` :math:`= \max_p|g_{p,i}(q)|` (N·m, exact there); with the payload at its largest, ``links[i]`` of it
    is the links' and ``per_kg[i]`` the payload's per kg (``links + m per_kg`` is that plant's need with ``m`` kg);
    ``theta[i]`` is that plant's parameters (:meth:`Uncertainty.plant_theta`)."""

    need: FloatArray
    q: FloatArray
    links: FloatArray
    per_kg: FloatArray
    theta: FloatArray


class _Points:
    r"""Every body's centre of mass and the payload box's corners, and which joint moves which: the gravity torque
    of each point, :math:`\gamma_{ip}(q) = -m_p\,g\cdot(z_i \times (p - o_i))` (they sum to Pinocchio's
    :math:`g(q)`), and its gradient. Revolute joints only."""

    def __init__(self, robot: Robot, uncertainty: Uncertainty) -> None:
        model, n = robot.model, robot.nv
        self.robot, self.n, self.data = robot, n, model.createData()
        self.g = np.asarray(model.gravity.linear, dtype=float)
        corners = uncertainty.com_corners()
        # points: the n bodies' centres of mass (mass m_l), then the payload box's 8 corners (1 kg) on its body
        self.body = np.concatenate([np.arange(n), np.full(8, uncertainty.payload_body)])
        self.local = np.vstack([[model.inertias[b + 1].lever for b in range(n)], corners])
        self.mass = np.concatenate([[model.inertias[b + 1].mass for b in range(n)], np.ones(8)])
        chain = [set(moving_joints(model, b + 1)) for b in range(n)]  # Pinocchio joint indices
        anc = np.array([[(k + 1) in chain[i] for k in range(n)] for i in range(n)])  # anc[i, k]: k ⪯ i
        moves = np.array([[(i + 1) in chain[b] for b in self.body] for i in range(n)])  # moves[i, p]
        vert = vertical_joints(robot)
        vertical = np.array([(k + 1) in vert for k in range(n)])
        self.on = moves & ~vertical[:, None]  # a vertical joint carries no gravity torque
        # gradient masks (i, p, k): k ⪯ i turns everything joint i carries; i ≺ k turns the point about o_k
        self.m1 = self.on[:, :, None] & anc[:, None, :]
        self.m2 = self.on[:, :, None] & ~anc[:, None, :] & moves.T[None, :, :]

    def terms(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        r""":math:`\gamma_{ip}` at ``q`` (n × points) and :math:`\partial_k\gamma_{ip}` (n × points × n)."""
        r, d, m, g = self.robot, self.data, self.mass, self.g
        pin.computeJointJacobians(r.model, d, r.configuration(q))
        Z = np.array(d.J, dtype=float).reshape(6, self.n)[3:].T  # (n, 3): joint axes in the world
        origins = np.array([d.oMi[k + 1].translation for k in range(self.n)])
        Rb = np.array([d.oMi[k + 1].rotation for k in range(self.n)])
        pts = origins[self.body] + np.einsum("pab,pb->pa", Rb[self.body], self.local)
        w = np.cross(Z[:, None, :], pts[None, :, :] - origins[:, None, :])  # z_i × (p - o_i)
        gamma = np.where(self.on, -m * np.einsum("a,ipa->ip", g, w), 0.0)
        # k ⪯ i: w turns rigidly about z_k, g·(z_k × w) = (g × z_k)·w; i ≺ k: p turns about o_k, z_i stays
        d1 = -m[:, None] * np.einsum("ka,ipa->ipk", np.cross(g, Z), w)
        d2 = m[:, None] * np.einsum("ia,kpa->ipk", np.cross(Z, g), w)
        return gamma, np.where(self.m1, d1, 0.0) + np.where(self.m2, d2, 0.0)


def _plant_need(gamma: FloatArray, grad: FloatArray, n: int, s_lo: float, s_hi: float, m: float):  # type: ignore[no-untyped-def]
    r"""Per joint, at one configuration: the exact :math:`\max_p|g_{p,i}|`, its gradient along the maximising plant
    (each link's scale end and the payload's corner kept as they are at the point), that plant's links' share and
    payload per kg, its scales (n × bodies) and its payload's corner (-1: no payload)."""
    gl, gp = gamma[:, :n], gamma[:, n:]
    rows = np.arange(gamma.shape[0])
    out = []
    for sign in (1.0, -1.0):
        s = np.where(sign * gl >= 0, s_hi, s_lo)  # each link at the scale end that adds to this side
        links = sign * (s * gl).sum(axis=1)
        c = np.argmax(sign * gp, axis=1)  # the payload's worst corner, carried only if it adds
        pay = np.maximum(0.0, sign * gp[rows, c])
        dl = sign * np.einsum("ip,ipk->ik", s, grad[:, :n])
        dp = np.where((pay > 0)[:, None], sign * grad[rows, n + c], 0.0)
        out.append((links + m * pay, dl + m * dp, links, pay, s, np.where(pay > 0, c, -1)))
    up = out[0][0] >= out[1][0]
    return tuple(np.where(up.reshape((-1,) + (1,) * (a.ndim - 1)), a, b) for a, b in zip(out[0], out[1], strict=True))


def holding_need(
    robot: Robot, uncertainty: Uncertainty, bounds: JointBounds, samples: int = 128, seed: int = 0
) -> HoldingNeed | None:
    """Per joint, the largest need found (:class:`HoldingNeed`): ``samples`` random configurations in the bounds'
    position box (±π where a joint has no range), then projected gradient ascent from the best of them for each
    joint. A search (it may miss the maximum); each need it reports is exact. None if a joint is not revolute."""
    if not revolute_chain(robot):
        return None
    pts = _Points(robot, uncertainty)
    n = robot.nv
    ql, qu = position_box(bounds)
    s_lo, s_hi, m = float(uncertainty.scale[0]), float(uncertainty.scale[1]), float(uncertainty.payload_mass)
    rng = np.random.default_rng(seed)
    Q = ql + (qu - ql) * rng.random((samples, n))
    needs = np.array([_plant_need(*pts.terms(q), n, s_lo, s_hi, m)[0] for q in Q])
    best = HoldingNeed(np.zeros(n), np.zeros((n, n)), np.zeros(n), np.zeros(n), np.zeros((n, robot.n_parameters)))
    for i in range(n):
        q = Q[int(np.argmax(needs[:, i]))].copy()
        f, df, links, pay, sc, c = (x[i] for x in _plant_need(*pts.terms(q), n, s_lo, s_hi, m))
        step = 0.25 * float(np.max(qu - ql))
        for _ in range(ASCENT_STEPS):  # along the gradient, the step halved when it does not gain
            if step < 1e-4:
                break
            norm = float(np.linalg.norm(df))
            if not norm > 0:
                break
            q2 = np.clip(q + step * df / norm, ql, qu)
            f2, df2, links2, pay2, sc2, c2 = (x[i] for x in _plant_need(*pts.terms(q2), n, s_lo, s_hi, m))
            if f2 > f:
                q, f, df, links, pay, sc, c = q2, f2, df2, links2, pay2, sc2, c2
            else:
                step *= 0.5
        best.need[i], best.q[i], best.links[i], best.per_kg[i] = f, q, links, pay
        com = pts.local[n + c] if c >= 0 else np.zeros(3)
        best.theta[i] = uncertainty.plant_theta(robot, sc, m if c >= 0 else 0.0, com)
    return best


def payload_held(hn: HoldingNeed, room: ArrayLike) -> float:
    """The largest payload (kg) that the plants :func:`holding_need` found can hold within ``room`` at the
    configurations it found: a declared payload above it cannot pass the holding check (inf if none constrains)."""
    room = np.asarray(room, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        m = np.where(hn.per_kg > 0, (room - hn.links) / hn.per_kg, np.inf)
    return float(max(0.0, m.min(initial=np.inf)))
