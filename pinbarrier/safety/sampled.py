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
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from ..bounds import JointBounds
    from .plant_set import PlantSet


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
    from .design import design_states

    robot, u = plant_set.robot, plant_set.uncertainty
    rng = np.random.default_rng(seed)
    thetas = [u.sample_plant(robot, rng, corner=k % 2 == 0) for k in range(plants)]
    effort = robot.effort_limit  # inf where none is declared
    n = robot.nv
    fits, leaves = dict.fromkeys(factors, 0), dict.fromkeys(factors, 0)
    share = dict.fromkeys(factors, 0.0)
    first: dict[float, tuple[int, int]] = dict.fromkeys(factors, (-1, -1))
    q_s, v_s = design_states(bounds, samples, seed)
    for s, (q, v) in enumerate(zip(q_s, v_s, strict=True)):
        terms = plant_set.terms(q, v)
        M_c, h_c = plant_set.model(terms, plant_set.theta_center)
        E, c = np.empty((plants, n, n)), np.empty((plants, n))
        for p, th in enumerate(thetas):  # each plant's M_p, h_p from the shared regressor pieces (exact)
            M_p, h_p = plant_set.model(terms, th)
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
