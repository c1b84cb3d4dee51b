r"""Design constants of the safety layer, computed once per arm (``docs/theory.md`` §8.3, §8.6).

None of these is a bound the guarantee rests on except :func:`drift_constants`, which is the
*Assumption A2* constant (sampled, with a safety factor, and checked by the tests); the rest
(acceleration box :math:`A`, braking deceleration :math:`b`) are choices: Theorem 1 holds for any
:math:`A > 0`, :math:`b > 0`, and the filter checks at every sample that its interval is not empty.
"""

from __future__ import annotations

import hashlib
import pickle
from collections import OrderedDict
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import BoundsError, ConfigError
from ..kernels import jit
from .one_torque import SECOND_ROUTE_BELOW, braking_margin
from .plant_set import ms_effort_scale, ms_fits_effort, ms_over_period, pc_braking_capacity, pc_row

if TYPE_CHECKING:
    from ..bounds import JointBounds
    from .plant_set import PlantSet

FloatArray = NDArray[np.float64]

DRIFT_SAFETY_FACTOR = 2.0
UNLIMITED_ACCEL = 50.0
"""Acceleration scale (rad/s²) of the design box for a joint without an effort limit: a choice, not an actuator's."""


class Design(NamedTuple):
    """Per-joint design constants of :class:`~pinbarrier.safety.SafetyFilter`."""

    accel_limit: FloatArray  # A: half-width of the commanded-acceleration box before the effort scale c
    brake: FloatArray  # b: braking deceleration of the viability condition
    margin: FloatArray  # min over the design states of c·A_j − ε_j (rad/s²); <= 0: joint j cannot brake
    worst_state: NDArray[np.int64]  # index of the design state where the margin is smallest
    G_q: FloatArray  # A2, (n, n, n + 2): |∂a_j/∂q_k| <= min(G_q[j, k, n + 1], G_q[j, k, 0] + Σ_i G_q[j, k, 1 + i]|a_i|)
    G_v: FloatArray  # Assumption A2: |∂a_j/∂dq_k| <= G_v[j, k]
    one_torque: NDArray[np.bool_]  # per design state: its margin is the second route's (Lemma 10, one torque)


def state_box(bounds: JointBounds) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Finite sampling box of the bounds (±π for a joint without a position range); velocity bounds must be finite."""
    if not (np.isfinite(bounds.dq_lower).all() and np.isfinite(bounds.dq_upper).all()):
        j = int(np.flatnonzero(~(np.isfinite(bounds.dq_lower) & np.isfinite(bounds.dq_upper)))[0])
        raise BoundsError(
            f"joint {bounds.joint_names[j]!r} has no finite velocity bound; the safety layer needs one: "
            "set it in the URDF or in the bounds"
        )
    return (*position_box(bounds), np.asarray(bounds.dq_lower), np.asarray(bounds.dq_upper))


def position_box(bounds: JointBounds) -> tuple[FloatArray, FloatArray]:
    """The position bounds, ±π for a joint without a range (a revolute joint's every angle)."""
    ql = np.where(np.isfinite(bounds.q_lower), bounds.q_lower, -np.pi)
    qu = np.where(np.isfinite(bounds.q_upper), bounds.q_upper, np.pi)
    return ql, qu


def design_states(bounds: JointBounds, n: int, seed: int = 0) -> tuple[FloatArray, FloatArray]:
    """``n`` fixed pseudo-random states in the bounds (a design sample, not a bound)."""
    rng = np.random.default_rng(seed)
    ql, qu, vl, vu = state_box(bounds)
    q = ql + (qu - ql) * rng.random((n, bounds.nv))
    v = vl + (vu - vl) * rng.random((n, bounds.nv))
    return q, v


def drift_constants(
    plant_set: PlantSet,
    bounds: JointBounds,
    accel_limit: FloatArray | None = None,
    samples: int = 48,
    seed: int = 1,
) -> tuple[FloatArray, FloatArray]:
    r""":math:`G_q, G_v` of Assumption A2: ``DRIFT_SAFETY_FACTOR`` times the largest :math:`|\partial a/\partial q|`,
    :math:`|\partial a/\partial\dot q|` of the forward dynamics over sampled states, plants at corners of the set
    and torques the filter can output plus the push: :math:`\hat M a + \hat h` (centre model) with
    :math:`|a| \le` ``accel_limit``, or any torque within the effort limits if it is None. A sampled estimate,
    not a bound."""
    robot, u = plant_set.robot, plant_set.uncertainty
    rng = np.random.default_rng(seed)
    q_s, v_s = design_states(bounds, samples, seed)
    eff = np.where(np.isfinite(robot.effort_limit), robot.effort_limit, 100.0) + u.push
    plants = [robot.with_parameters(u.sample_plant(robot, rng, corner=True)) for _ in range(4)]
    plants.append(robot.with_parameters(u.plant_theta(robot, np.full(robot.n_parameters // 10, u.scale[0]))))
    G_q = np.zeros((robot.nv, robot.nv))
    G_v = np.zeros((robot.nv, robot.nv))
    for i in range(samples):
        p = plants[i % len(plants)]
        if accel_limit is None:
            tau = eff * rng.uniform(-1.0, 1.0, robot.nv)
        else:
            a = accel_limit * rng.uniform(-1.0, 1.0, robot.nv)
            tau = plant_set.center_robot.inverse_dynamics(q_s[i], v_s[i], a)
            tau = np.clip(tau, -robot.effort_limit, robot.effort_limit) + u.push * rng.uniform(-1.0, 1.0, robot.nv)
        qc = p.configuration(q_s[i])
        pin.computeABADerivatives(p.model, p.data, qc, v_s[i], tau)
        G_q = np.maximum(G_q, np.abs(p.data.ddq_dq))
        G_v = np.maximum(G_v, np.abs(p.data.ddq_dv))
    return DRIFT_SAFETY_FACTOR * G_q, DRIFT_SAFETY_FACTOR * G_v


def structured_constants(plant_set: PlantSet, bounds: JointBounds, samples: int = 96, seed: int = 2) -> FloatArray:
    r"""The torque-free part of Assumption A2 (``docs/theory.md`` §8.3): ``DRIFT_SAFETY_FACTOR`` times the largest
    :math:`|M^{-1}\partial_{q_k}h|` (``[..., 0]``) and :math:`|M^{-1}\partial_{q_k}M|` (``[..., 1 + i]``, column
    :math:`i` of :math:`M`) over sampled states and corner plants, from exact RNEA derivatives at each. Since
    :math:`\partial_qa = -M^{-1}(\partial_qM\,a + \partial_qh)`, they bound :math:`|\partial a_j/\partial q_k|` by
    :math:`G^0_{jk} + \sum_iH_{jki}|a_i|` for every torque: small where the acceleration is (a braking torque), where
    the constant of :func:`drift_constants` holds for the largest. (n, n, n + 1). A sampled estimate, not a bound."""
    robot, u = plant_set.robot, plant_set.uncertainty
    n = robot.nv
    rng = np.random.default_rng(seed)
    q_s, v_s = design_states(bounds, samples, seed)
    plants = [robot.with_parameters(u.sample_plant(robot, rng, corner=True)) for _ in range(8)]
    plants.append(robot.with_parameters(u.plant_theta(robot, np.full(robot.n_parameters // 10, u.scale[0]))))
    S = np.zeros((n, n, n + 1))
    zero, eye = np.zeros(n), np.eye(n)
    for i in range(samples):
        p = plants[i % len(plants)]
        qc = p.configuration(q_s[i])
        N = np.linalg.inv(pin.crba(p.model, p.data, qc))
        pin.computeRNEADerivatives(p.model, p.data, qc, v_s[i], zero)
        dh_dq = np.array(p.data.dtau_dq)
        S[:, :, 0] = np.maximum(S[:, :, 0], np.abs(N @ dh_dq))
        for c in range(n):  # d(M e_c)/dq = dtau_dq(a = e_c) - dtau_dq(a = 0): column c of M, differentiated
            pin.computeRNEADerivatives(p.model, p.data, qc, v_s[i], eye[c])
            S[:, :, 1 + c] = np.maximum(S[:, :, 1 + c], np.abs(N @ (np.asarray(p.data.dtau_dq) - dh_dq)))
    return DRIFT_SAFETY_FACTOR * S


def no_structure(n: int) -> FloatArray:
    r"""A torque-free part that never binds (:math:`G^0 = \infty`, :math:`H = 0`): A2 is the constant alone."""
    S = np.zeros((n, n, n + 1))
    S[:, :, 0] = np.inf
    return S


DRIFT_FORMS = ("constant", "torque-free")
"""A2's forms (``docs/theory.md`` §8.3): the constant sampled over torques (default), or the smaller of it and the
torque-free form :math:`G^0 + H|a|` (:func:`structured_constants`), which lifts the campaign's sets and, with the
larger braking margins it gives, left more samples uncertified (run v14, docs/benchmarks.md)."""


def packed(G_cap: FloatArray, S: FloatArray) -> FloatArray:
    """A2's :math:`G_q` as the filter takes it, (n, n, n + 2): :func:`structured_constants` ``S`` then the cap
    ``G_cap`` of :func:`drift_constants` (``plant_set.lipschitz_q`` takes the smaller)."""
    return np.ascontiguousarray(np.concatenate([S, G_cap[:, :, None]], axis=2))


BRAKE = 0.8
"""Default fraction of the braking margin used as :math:`b`. Any :math:`0 < b` is within Theorem 1's proof; the rest
of the margin is slack for recursive feasibility (states off the design states may brake less; the filter checks
each sample). 0.5 refused fast motions that 0.8 accepts (pybullet's iiwa 42 → 56 of its first 60 campaign trials,
random:5 49 → 60) with no uncertified sample in 720 trials on 17 arms (docs/benchmarks.md)."""


_DESIGNS: OrderedDict[bytes, Design] = OrderedDict()
DESIGN_CACHE_SIZE = 16
"""How many designs :func:`choose_design` keeps in memory (the last ones asked for)."""


def _design_key(plant_set: PlantSet, bounds: JointBounds, *rest: float) -> bytes:
    """Everything a design is computed from: the model (kinematics, inertias and so the parameters, limits,
    armature), the robot's effort limits, the set, the bounds and the arguments; equal keys give bit-identical
    designs."""
    r = plant_set.robot
    h = hashlib.sha256(pickle.dumps(r.model))
    h.update(pickle.dumps(plant_set.uncertainty))
    for x in (r.effort_limit, bounds.q_lower, bounds.q_upper, bounds.dq_lower, bounds.dq_upper, rest):
        h.update(np.ascontiguousarray(x, dtype=np.float64).tobytes())
    return h.digest()


def clear_design_cache() -> None:
    """Forget the designs :func:`choose_design` keeps (e.g. to time a design)."""
    _DESIGNS.clear()


def choose_design(
    plant_set: PlantSet,
    bounds: JointBounds,
    control_period: float,
    brake: float = BRAKE,
    samples: int = 24,
    seed: int = 0,
    drift: str = "constant",
) -> Design:
    r"""Acceleration box :math:`A = \alpha\,a_{ref}` (:math:`a_{ref,j} = \tau_{\max,j}/M_{jj}` at the middle of the
    range) with :math:`\alpha` on a grid maximising the smallest braking margin :math:`(cA_j - \varepsilon_j)/a_{ref,j}`
    over design states, with the set's centre as model; :math:`b_j = ` ``brake`` × that margin.

    A deterministic function of its inputs (fixed seeds), so the last :data:`DESIGN_CACHE_SIZE` designs are kept in
    memory: a campaign or a sweep that certifies the same arm, set and bounds again reuses it (a copy)."""
    if drift not in DRIFT_FORMS:
        raise ConfigError(f"drift must be one of {DRIFT_FORMS}, got {drift!r}")
    key = _design_key(plant_set, bounds, control_period, brake, samples, seed, DRIFT_FORMS.index(drift))
    if key not in _DESIGNS:
        _DESIGNS[key] = _compute_design(plant_set, bounds, control_period, brake, samples, seed, drift)
        while len(_DESIGNS) > DESIGN_CACHE_SIZE:
            _DESIGNS.popitem(last=False)
    _DESIGNS.move_to_end(key)
    d = _DESIGNS[key]
    return d._replace(**{name: getattr(d, name).copy() for name in d._fields})


def _compute_design(
    plant_set: PlantSet, bounds: JointBounds, control_period: float, brake: float, samples: int, seed: int,
    drift: str = "constant",
) -> Design:  # fmt: skip
    """:func:`choose_design` without the cache."""
    robot = plant_set.robot
    M0 = robot.mass_matrix(robot.neutral())
    a_ref = np.where(np.isfinite(robot.effort_limit), robot.effort_limit / np.diag(M0), UNLIMITED_ACCEL)
    q_s, v_s = design_states(bounds, samples, seed)
    theta_c = plant_set.theta_center
    # the bounds at each design state do not depend on the box: built once
    models = [plant_set.at(plant_set.terms(q, v), theta_c) for q, v in zip(q_s, v_s, strict=True)]
    # G from any torque within the effort limits first, then alternately the box for G and G for the box's torques;
    # the returned G is sampled for the returned box's torques (Assumption A2 is about the torques the filter outputs;
    # with the second route, for any torque within the effort limits too). Each is a cap on A2's torque-free form S,
    # which is smaller where the acceleration is
    S = structured_constants(plant_set, bounds) if drift == "torque-free" else no_structure(robot.nv)
    G_q, G_v = drift_constants(plant_set, bounds)
    G_any = (G_q, G_v)  # for any torque within the effort limits
    window = np.asarray(bounds.dq_upper) - np.asarray(bounds.dq_lower)
    A = a_ref
    for rounds in (0, 1, 2):
        A, _ = _best_box(plant_set, models, a_ref, packed(G_q, S), G_v, v_s, control_period, rounds=rounds,
                         window=window)  # fmt: skip
        G_q, G_v = drift_constants(plant_set, bounds, A)
    margins, second = _state_margins(plant_set, models, q_s, v_s, A, packed(G_q, S), G_v, control_period, window,
                                     False)  # fmt: skip
    if margins.min() < SECOND_ROUTE_BELOW:
        # the second route's torques are any within the effort limits: A2's constants must cover them, and the box's
        # margins are computed again with them; kept only if the worst state is better off than with the box alone
        G2 = np.maximum(G_q, G_any[0]), np.maximum(G_v, G_any[1])
        m2, s2 = _state_margins(plant_set, models, q_s, v_s, A, packed(G2[0], S), G2[1], control_period, window,
                                True)  # fmt: skip
        if s2.any() and m2.min() > margins.min():
            margins, second, (G_q, G_v) = m2, s2, G2
    m = margins.min(axis=0)
    return Design(A, brake * np.maximum(m, 0.0), m, margins.argmin(axis=0), packed(G_q, S), G_v, second)


def _state_margins(plant_set, models, q_s, v_s, A, G_q, G_v, T, window, second_route):  # type: ignore[no-untyped-def]
    """Each design state's braking margin per joint (:func:`_margin`, the box), and where no box brakes every joint
    at some state by :data:`SECOND_ROUTE_BELOW` or more, the second route's (one torque certified by Lemma 10, :func:`~.one_torque.braking_margin`; §8.5,
    §8.6 check 3), with ``second_route``, state by state from the worst while it raises the worst state's margin and
    leaves it positive (a state that cannot brake fails the design: the states after it keep their box's margins).
    Returns ``(margins, second)``, ``second[k]``: state k's margin is the second route's."""
    leasts = _least_boxes(plant_set, models, G_q, G_v, v_s, T)
    margins = np.array(
        [_margin(plant_set, t, A, G_q, G_v, v, T, window, lb) for t, v, lb in zip(models, v_s, leasts, strict=True)]
    )
    second = np.zeros(len(margins), dtype=bool)
    tried = np.zeros(len(margins), dtype=bool)
    while second_route and (margins.min() < SECOND_ROUTE_BELOW or second.any()):
        k = int(np.argmin(margins.min(axis=1)))
        if tried[k]:
            break
        tried[k] = True
        dq = np.asarray(v_s[k], dtype=np.float64)
        room = braking_margin(plant_set, q_s[k], dq, G_q, G_v, *_sensor_errors(plant_set, dq), T, window)
        if not room.min() > margins[k].min():
            break
        margins[k], second[k] = room, True
        if not room.min() > 0:  # this state cannot brake: the design fails check 3 whatever the other states do
            break
    return margins, second


def _best_box(plant_set, models, a_ref, G_q, G_v, v_s, control_period, rounds=2, window=np.inf):  # type: ignore[no-untyped-def]
    """A common scale on a grid, then per-joint scales by coordinate search, maximising the smallest margin."""
    leasts = _least_boxes(plant_set, models, G_q, G_v, v_s, control_period)  # they do not depend on A

    def evaluate(A):  # type: ignore[no-untyped-def]
        margins = np.array(
            [_margin(plant_set, t, A, G_q, G_v, v, control_period, window, lb)
             for t, v, lb in zip(models, v_s, leasts, strict=True)]
        )  # fmt: skip
        return float(np.min(margins.min(axis=0) / a_ref)), margins

    def better(s2: float, s: float) -> bool:  # by more than round-off: ties are common (a state's own least braking
        # box often sets the margin, whatever A is), and a choice among them must not follow the last bit
        return s2 > s + 1e-9 * abs(s)

    grid = [(*evaluate(alpha * a_ref), alpha * a_ref) for alpha in np.geomspace(0.02, 1.0, 8)]
    top = max(g[0] for g in grid)
    score, margins, A = next(g for g in grid if not better(top, g[0]))  # of the best (to round-off), the smallest box
    # (the drift constants, sampled next for the box's torques, grow with it)
    for _ in range(rounds):
        for j in range(A.shape[0]):
            for f in (0.5, 2.0):
                A2 = A.copy()
                A2[j] *= f
                s2, m2 = evaluate(A2)
                if better(s2, score):
                    score, margins, A = s2, m2, A2
    return A, margins


def _sensor_errors(plant_set: PlantSet, dq: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The declared sensor errors, one per joint (contiguous, as the compiled functions take them)."""
    u = plant_set.uncertainty
    f = np.float64
    e_q, e_v = (np.array(np.broadcast_to(np.asarray(x, dtype=f), dq.shape)) for x in (u.q_error, u.dq_error))
    return e_q, e_v


def _least_boxes(plant_set, models, G_q, G_v, v_s, T):  # type: ignore[no-untyped-def]
    """Each design state's least braking box ``(m, found)`` (:func:`least_braking_box_k`) for the drift constants."""
    f = np.float64
    out = []
    for ms, v in zip(models, v_s, strict=True):
        dq = np.asarray(v, dtype=f)
        out.append(least_braking_box_k(ms, ms.pf, G_q, G_v, dq, *_sensor_errors(plant_set, dq), float(T), 60))
    return out


def _margin(plant_set: PlantSet, ms, A, G_q, G_v, dq, T, window, least) -> FloatArray:  # type: ignore[no-untyped-def]
    r"""Braking room at one design state (``ms``, :meth:`PlantSet.at` with the set's centre): with every
    joint commanded at once within the same box :math:`m`, the deceleration each joint is guaranteed (Lemma 3
    additive, or Lemma 5's row bound, whichever is larger) less the drift :math:`\eta`; the best of the boxes
    :math:`m = cA, cA/2, cA/4` (the filter searches such boxes) and of this state's own least braking box and wider
    ones (:func:`least_braking_box`; the filter's search finds it too, §8.5). No more than the velocity window left
    by the error either: (Δ2 − δ2 − 4 ε_v)/(4T) − ε (a period's worth of error must fit in a quarter of the
    velocity range, or the interval is empty mid-range). ``least``: this state's ``(m, found)`` of
    :func:`least_braking_box_k` for the same drift constants."""
    f = np.float64
    dq = np.asarray(dq, dtype=f)
    window = np.array(np.broadcast_to(np.asarray(window, dtype=f), dq.shape))
    args = (*_sensor_errors(plant_set, dq), float(T), window, *least)
    return margin_room(ms, ms.pf, np.asarray(A, dtype=f), G_q, G_v, dq, *args)  # type: ignore[no-any-return]


def least_braking_box(ms, G_q, G_v, dq, eps_q, eps_v, T, iterations: int = 60):  # type: ignore[no-untyped-def]
    r"""The least box :math:`m` in which every joint can be guaranteed to brake both ways by more than the drift
    (additive bound or Lemma 5's row bound), by the monotone iteration :math:`m \leftarrow` need(:math:`m`) from 0;
    None if it leaves the effort box or does not settle (:func:`least_braking_box_k`)."""
    f = np.float64
    a = (np.array(np.broadcast_to(np.asarray(x, dtype=f), np.shape(dq))) for x in (dq, eps_q, eps_v))
    m, found = least_braking_box_k(ms, ms.pf, np.asarray(G_q, f), np.asarray(G_v, f), *a, float(T), int(iterations))
    return m if found else None


@jit
def least_braking_box_k(ms, pf, G_q, G_v, dq, eps_q, eps_v, T, iterations):  # type: ignore[no-untyped-def]
    """:func:`least_braking_box` as ``(m, found)``."""
    m = np.zeros_like(dq)
    pc = ms.pc
    for _ in range(iterations):
        eps, a_mag, eta, ok = ms_over_period(ms, pf, m, G_q, G_v, dq, eps_q, eps_v, T)
        if not ok.all():
            return m, False
        p_lo, p_hi, g, o = pc_row(pc, m, a_mag)
        row = np.maximum(o + pc.beta_hi, o - pc.beta_lo) + eta * p_hi
        row = np.where((p_lo > 0) & (g > 0), row / g, np.inf)
        new = np.maximum(m, np.minimum(eps + eta, row) * (1.0 + 1e-6))
        if not (np.isfinite(new).all() and ms_fits_effort(ms, new)):
            return m, False
        if (np.abs(new - m) <= 1e-12 + 1e-6 * np.abs(m)).all():  # np.allclose(new, m, rtol=1e-6, atol=1e-12)
            return new, True
        m = new
    return m, False


@jit
def margin_room(ms, pf, A, G_q, G_v, dq, eps_q, eps_v, T, window, least, found):  # type: ignore[no-untyped-def]
    """:func:`_margin`'s room, compiled; ``(least, found)`` from :func:`least_braking_box_k` (computed once per state:
    it does not depend on ``A``)."""
    m_full = ms_effort_scale(ms, A) * A
    a_ref = np.where(m_full > 0, A, 1.0)
    boxes = [m_full, 0.5 * m_full, 0.25 * m_full]
    if found:
        for f in (1.0, 1.5, 2.0, 3.0):
            if ms_fits_effort(ms, f * least):
                boxes.append(f * least)
    best, best_score = np.full_like(dq, -np.inf), -np.inf
    for i, m in enumerate(boxes):
        eps, a_mag, eta, ok = ms_over_period(ms, pf, m, G_q, G_v, dq, eps_q, eps_v, T)
        cap = np.maximum(m - eps, pc_braking_capacity(ms.pc, m, a_mag))
        err = m - cap  # what the bound takes off a full command
        room = np.minimum(cap - eta, (window - 4.0 * eps_v) / (4.0 * T) - err - eta)
        room = np.where(ok, room, -np.inf)
        score = np.min(room / a_ref)
        if i == 0 or score > best_score:
            best, best_score = room, score
    return best
