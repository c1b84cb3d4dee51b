r"""What no bound can beat: the design's braking check with sampled plants' exact errors (``docs/theory.md`` §8.7).

The braking check (check 3 of the certificate) accepts a declared set only if, at each design state, some magnitude
box :math:`m` within the effort limits (Proposition 5) lets every joint brake both ways at once, for every command
:math:`|a^*| \le m` and every plant. For one plant the true acceleration under the set's centre model is
:math:`a = (I + E)a^* + c` with :math:`E = M_p^{-1}(M_c - M_p)`, :math:`c = M_p^{-1}(h_c - h_p)`, so joint :math:`j`
brakes both ways iff :math:`(1 + E_{jj})m_j > \sum_{k \ne j}|E_{jk}|m_k + |c_j|` (Lemma 5's row form, exact here).
The least box is the limit of :math:`m \leftarrow \max(m, \mathrm{need}(m))` from 0, the need the worst over the
sampled plants. A sound bound's need is at least this one at every :math:`m` and both iterations are monotone, so
every box the check can accept is at least this least box (drift and sensor errors, left out here, only add to it):
where it leaves the effort limits, no bound passes the check. This is a measurement over sampled plants, not a
bound; it tells a failed check's two causes apart (the bounds' conservatism, or the check itself).

:func:`one_torque_braking` asks the question without the box: whether one torque per design state decelerates
every joint on every sampled plant (a linear program). Where it does and the box does not, the check's box
formulation, not the arm, is the limit; where it does not, no layer that must be able to stop every joint at once
can pass.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from scipy.optimize import linprog

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from ..bounds import JointBounds
    from .plant_set import PlantSet

    FloatArray = NDArray[np.float64]


class SampledBraking(NamedTuple):
    """:func:`sampled_braking` for one factor on the sampled errors."""

    factor: float  # the coupling and bias of the sampled errors times this (a bound that loose)
    states: int  # design states
    fits: int  # where the least box settles inside the effort limits
    leaves: int  # where it leaves them: no bound passes the braking check there
    effort_share: float  # the largest share of an effort limit the settled boxes use (Proposition 5)
    state: int  # the first design state it leaves (-1: none)
    joint: int  # the joint whose effort limit it leaves there first (-1: none)


def sampled_braking(
    plant_set: PlantSet,
    bounds: JointBounds,
    plants: int = 200,
    factors: tuple[float, ...] = (1.0,),
    samples: int = 24,
    seed: int = 0,
    iterations: int = 3000,
) -> tuple[SampledBraking, ...]:
    """The least braking box of the design's check with the errors of ``plants`` sampled plants of the set (half at
    corners) computed exactly, at the design's ``samples`` states (:func:`~.design.design_states`), for each factor
    on those errors (module docstring)."""
    robot = plant_set.robot
    effort = robot.effort_limit  # inf where none is declared
    n = robot.nv
    fits, leaves = dict.fromkeys(factors, 0), dict.fromkeys(factors, 0)
    share = dict.fromkeys(factors, 0.0)
    first: dict[float, tuple[int, int]] = dict.fromkeys(factors, (-1, -1))
    for s, (_, _, M_c, h_c, models) in enumerate(_sampled_states(plant_set, bounds, plants, samples, seed)):
        E, c = np.empty((plants, n, n)), np.empty((plants, n))
        for p, (M_p, h_p) in enumerate(models):
            N_p = np.linalg.inv(M_p)
            E[p], c[p] = N_p @ (M_c - M_p), np.abs(N_p @ (h_c - h_p))
        own = 1.0 + np.diagonal(E, axis1=1, axis2=2)  # how much of a joint's own command still acts on it
        off = np.abs(E) * (1.0 - np.eye(n))
        for k in factors:
            m = np.zeros(n)
            for _ in range(iterations):
                need = np.where(own > 0, k * (off @ m + c) / np.where(own > 0, own, 1.0), np.inf).max(axis=0)
                new = np.maximum(m, need)
                torque = np.abs(M_c) @ new + np.abs(h_c)
                if not (torque <= effort).all():
                    leaves[k] += 1
                    if first[k][0] < 0:
                        first[k] = (s, int(np.argmax(np.where(np.isfinite(torque), torque / effort, np.inf))))
                    break
                if np.allclose(new, m, rtol=1e-6, atol=1e-9):
                    fits[k] += 1
                    share[k] = max(share[k], float(np.max(torque / effort)))
                    break
                m = new
    return tuple(SampledBraking(k, samples, fits[k], leaves[k], share[k], *first[k]) for k in factors)


class OneTorque(NamedTuple):
    """:func:`one_torque_braking`: what a single torque per design state can do on the sampled plants."""

    states: int  # design states
    braked: int  # where one torque within the effort limits decelerates every joint on every sampled plant
    deceleration: float  # the smallest over the states of the largest such common deceleration (rad/s²; <= 0: none)
    state: int  # the design state where it is smallest


def one_torque_braking(
    plant_set: PlantSet, bounds: JointBounds, plants: int = 200, samples: int = 24, seed: int = 0
) -> OneTorque:
    r"""Whether *any* torque can brake every joint at once at the design states, on sampled plants (their exact
    accelerations): at each state the largest :math:`t` such that one torque :math:`|\tau| \le \tau_{\max}` gives
    every sampled plant :math:`\mathrm{sign}(\dot q_j)\,a_{p,j} \le -t` on every joint (a linear program in
    :math:`(\tau, t)`, :math:`a_p = M_p^{-1}(\tau - h_p)`). Where :math:`t \le 0`, no torque decelerates every joint
    for every sampled plant: no layer that must be able to stop every joint at once passes that state, however it is
    built. Where :math:`t > 0` but :func:`sampled_braking` finds no box, the limit is the braking check's box (every
    command of one box, each joint braking both ways), not the arm. A measurement over sampled plants, not a bound."""
    worst, where, braked, count = np.inf, -1, 0, 0
    for s, (_, v, _, _, models) in enumerate(_sampled_states(plant_set, bounds, plants, samples, seed)):
        count += 1
        t = one_torque(models, v, plant_set.robot.effort_limit)[1]
        braked += t > 0
        if t < worst:
            worst, where = t, s
    return OneTorque(count, braked, worst, where)


def one_torque(
    models: list[tuple[FloatArray, FloatArray]], v: FloatArray, effort: FloatArray
) -> tuple[FloatArray | None, float]:
    """The linear program of :func:`one_torque_braking` at one state: the torque and its common deceleration
    :math:`t` over the plants ``models`` (their :math:`(M_p, h_p)`) for the velocity ``v``; (None, -inf) if no
    torque within ``effort`` (inf: none) exists, (None, inf) if :math:`t` is unbounded (no effort limit)."""
    n = len(v)
    sign = np.where(v >= 0, 1.0, -1.0)
    rows, rhs = [], []
    for M_p, h_p in models:  # sign_j (N_p tau)_j + t <= sign_j (N_p h_p)_j
        N_p = np.linalg.inv(M_p)
        rows.append(np.hstack([sign[:, None] * N_p, np.ones((n, 1))]))
        rhs.append(sign * (N_p @ h_p))
    cost = np.zeros(n + 1)
    cost[-1] = -1.0  # maximise t
    limits = [(-e, e) if np.isfinite(e) else (None, None) for e in effort]
    lp = linprog(cost, A_ub=np.vstack(rows), b_ub=np.concatenate(rhs), bounds=[*limits, (None, None)], method="highs")
    if lp.status == 0:
        return np.asarray(lp.x[:n]), float(-lp.fun)
    return None, (np.inf if lp.status == 3 else -np.inf)  # 3: unbounded, 2: infeasible


def _sampled_states(
    plant_set: PlantSet, bounds: JointBounds, plants: int, samples: int, seed: int
) -> Iterator[tuple[FloatArray, FloatArray, FloatArray, FloatArray, list[tuple[FloatArray, FloatArray]]]]:
    """At each of the design's ``samples`` states (:func:`~.design.design_states`): ``q, v``, the set centre's
    :math:`M_c, h_c` and ``plants`` sampled plants' :math:`(M_p, h_p)` (half at corners), from the shared
    regressor pieces (exact)."""
    from .design import design_states

    robot, u = plant_set.robot, plant_set.uncertainty
    rng = np.random.default_rng(seed)
    thetas = [u.sample_plant(robot, rng, corner=k % 2 == 0) for k in range(plants)]
    q_s, v_s = design_states(bounds, samples, seed)
    for q, v in zip(q_s, v_s, strict=True):
        terms = plant_set.terms(q, v)
        M_c, h_c = plant_set.model(terms, plant_set.theta_center)
        yield q, v, M_c, h_c, [plant_set.model(terms, th) for th in thetas]
