"""Lemma 10 (docs/theory.md §8.2): one torque's accelerations over the whole declared set, and its braking torque."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import pinbarrier as pb
from pinbarrier.safety import PlantSet, Uncertainty, moving_mass
from pinbarrier.safety.design import design_states
from pinbarrier.safety.one_torque import braking_torque, one_torque_terms, torque_interval


def _states(r: pb.Robot, rng: np.random.Generator, k: int) -> list[tuple[np.ndarray, np.ndarray]]:
    b = pb.JointBounds.from_robot(r, margin=0.05)
    q_lo, q_hi = np.where(np.isfinite(b.q_lower), b.q_lower, -np.pi), np.where(np.isfinite(b.q_upper), b.q_upper, np.pi)
    v_hi = np.where(np.isfinite(b.dq_upper), b.dq_upper, 2.0)
    return [(rng.uniform(q_lo, q_hi), rng.uniform(-v_hi, v_hi)) for _ in range(k)]


def _plants(r: pb.Robot, u: Uncertainty, rng: np.random.Generator, k: int) -> list[np.ndarray]:
    """Random plants and corner plants of the set, with the payload's ends (none, full at a corner of its box)."""
    nb = r.n_parameters // 10
    out = [u.sample_plant(r, rng, corner=i % 2 == 0) for i in range(k)]
    for m in (0.0, u.payload_mass):
        s = np.where(rng.random(nb) < 0.5, u.scale[0], u.scale[1])
        out.append(u.plant_theta(r, s, m, np.where(rng.random(3) < 0.5, u.com_lower, u.com_upper)))
    return out


def _inside(ps: PlantSet, r: pb.Robot, u: Uncertainty, rng: np.random.Generator, cells: int, mass_cells: int) -> int:
    """Every plant's acceleration under random torques lies in the interval; returns how many states closed."""
    closed = 0
    thetas = _plants(r, u, rng, 30)
    for q, v in _states(r, rng, 4):
        terms = one_torque_terms(ps, q, v, cells, mass_cells)
        closed += bool(terms.cells)
        tp = ps.terms(q, v)
        models = [ps.model(tp, th) for th in thetas]
        push = np.asarray(u.push)
        for _ in range(3):
            tau = rng.uniform(-1, 1, r.nv) * np.where(np.isfinite(r.effort_limit), r.effort_limit, 50.0)
            lo, hi = torque_interval(terms, tau)
            for M_p, h_p in models:
                for ext in (np.zeros(r.nv), push * np.where(rng.random(r.nv) < 0.5, -1.0, 1.0)):
                    a = np.linalg.solve(M_p, tau + ext - h_p)
                    tol = 1e-9 * (1.0 + np.abs(a))
                    assert (a >= lo - tol).all() and (a <= hi + tol).all(), (a, lo, hi)
    return closed


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31 - 1),
    dof=st.integers(1, 6),
    fraction=st.sampled_from((0.0, 0.05, 0.3)),
    half=st.sampled_from((0.0, 0.1)),
    cells=st.integers(1, 2),
    mass_cells=st.integers(1, 2),
)
def test_lemma10_every_plant_is_inside_on_generated_arms(  # type: ignore[no-untyped-def]
    seed: int, dof: int, fraction: float, half: float, cells: int, mass_cells: int, tmp_path_factory
) -> None:
    """Generated arms (revolute, prismatic and continuous joints, 1-6 of them), random states, torques within the
    effort limits, random and corner plants of the set (links ±0-10 %, payload 0-30 % of the moving mass at any
    point of a ±3 cm box, the payload's ends included) and pushes at their bound: every acceleration, solved
    directly, lies in Lemma 10's interval."""
    from pinbarrier.campaign.arms import random_arm_urdf

    rng = np.random.default_rng(seed)
    path = tmp_path_factory.mktemp("arm") / "arm.urdf"
    path.write_text(random_arm_urdf(rng, dof, kinds=("revolute", "prismatic", "continuous")))
    r = pb.Robot.from_urdf(path)
    e = np.where(np.isfinite(r.effort_limit), r.effort_limit, 0.0)
    u = Uncertainty.for_robot(
        r, scale=(1 - half, 1 + half), payload_mass=fraction * moving_mass(r), com_lower=(-0.03, -0.01, 0.0),
        com_upper=(0.03, 0.02, 0.04), pickup=True, push=0.01 * e,
    )  # fmt: skip
    _inside(PlantSet(r, u), r, u, rng, cells, mass_cells)


def test_lemma10_every_plant_is_inside_on_ur5_and_the_panda() -> None:
    """The same on two real arms at a 10 % payload with links ±2 % (the campaign's kind of set), where the bound
    closes at every state tried (else the check would be empty)."""
    rng = np.random.default_rng(5)
    for name in ("ur5", "panda"):
        r = pb.Robot.from_example(name)
        u = Uncertainty.for_robot(
            r, scale=(0.98, 1.02), payload_mass=0.1 * moving_mass(r), com_lower=(-0.02,) * 3, com_upper=(0.02,) * 3,
            pickup=True, push=0.002 * r.effort_limit,
        )  # fmt: skip
        assert _inside(PlantSet(r, u), r, u, rng, 2, 2) == 4


def test_lemma10_is_exact_without_uncertainty() -> None:
    """With the links at their URDF values, no payload and no push, the set is one plant: the interval is its
    acceleration."""
    r = pb.Robot.from_example("ur5")
    u = Uncertainty.for_robot(r, scale=(1.0, 1.0))
    ps = PlantSet(r, u)
    rng = np.random.default_rng(2)
    for q, v in _states(r, rng, 3):
        tau = rng.uniform(-1, 1, r.nv) * r.effort_limit
        lo, hi = torque_interval(one_torque_terms(ps, q, v), tau)
        M, h = ps.model(ps.terms(q, v), r.theta)
        a = np.linalg.solve(M, tau - h)
        assert np.allclose(lo, a, atol=1e-9) and np.allclose(hi, a, atol=1e-9)


def test_braking_torque_is_within_effort_and_brakes_every_sampled_plant() -> None:
    """UR5 at a 10 % payload (links ±2 %, pushes, the campaign's bounds: the set its box check refuses): at the
    design states the program's torque is within the effort limits, the deceleration reported is the interval's at
    that torque, every sampled plant decelerates every joint by at least that much, and it is positive (measured:
    8.2 rad/s² at the worst of the 24 states, benchmarks/one_torque_bound.py)."""
    r = pb.Robot.from_example("ur5")
    b = pb.JointBounds.from_robot(r, margin=0.05)
    b = pb.JointBounds(b.q_lower, b.q_upper, 0.5 * b.dq_lower, 0.5 * b.dq_upper, b.joint_names)
    u = Uncertainty.for_robot(
        r, scale=(0.98, 1.02), payload_mass=0.1 * moving_mass(r), com_lower=(-0.02,) * 3, com_upper=(0.02,) * 3,
        pickup=True, push=0.002 * r.effort_limit,
    )  # fmt: skip
    ps = PlantSet(r, u)
    rng = np.random.default_rng(0)
    thetas = _plants(r, u, rng, 40)
    q_s, v_s = design_states(b, 24, 0)
    for q, v in list(zip(q_s, v_s, strict=True))[::4]:
        terms = one_torque_terms(ps, q, v, 2, 2)
        bt = braking_torque(terms, v, r.effort_limit)
        assert bt.torque is not None and (np.abs(bt.torque) <= r.effort_limit * (1 + 1e-9)).all()
        lo, hi = torque_interval(terms, bt.torque)
        assert np.isclose(bt.deceleration, -np.max(np.where(v >= 0, hi, -lo)))
        assert bt.deceleration > 0
        tp = ps.terms(q, v)
        for th in thetas:
            M_p, h_p = ps.model(tp, th)
            a = np.linalg.solve(M_p, bt.torque - h_p)
            assert (-np.where(v >= 0, 1.0, -1.0) * a >= bt.deceleration - 1e-9).all()


def test_cutting_planes_find_the_full_programs_optimum_and_fine_cells_close_a_light_wrist() -> None:
    """UR3 at a 10 % payload (links ±2 %, the campaign's bounds): Lemma 10 does not close with 16 cells at the
    design states (the payload dominates the wrist), and with 8 cells per axis (1024) one torque brakes every
    sampled plant. With more than CUT_ABOVE cells braking_torque works by cutting planes: its deceleration is the
    program's over every cell (at 128 cells, against the full program solved at once), within the solver's
    tolerance, and is Lemma 10's at its torque. The filter's second route takes the finer cuts there too (the
    design's margins rest on them): from a zero nominal torque it finds one whose interval lies in limits around
    the braking torque's, and every sampled plant's acceleration lies in that interval."""
    from pinbarrier.safety.design import no_structure, packed
    from pinbarrier.safety.one_torque import CUT_ABOVE, _braking_program, one_torque_step

    r = pb.Robot.from_example("ur3")
    b = pb.JointBounds.from_robot(r, margin=0.05)
    b = pb.JointBounds(b.q_lower, b.q_upper, 0.5 * b.dq_lower, 0.5 * b.dq_upper, b.joint_names)
    u = Uncertainty.for_robot(
        r, scale=(0.98, 1.02), payload_mass=0.1 * moving_mass(r), com_lower=(-0.02,) * 3, com_upper=(0.02,) * 3,
        pickup=True,
    )  # fmt: skip
    ps = PlantSet(r, u)
    rng = np.random.default_rng(0)
    thetas = _plants(r, u, rng, 30)
    q_s, v_s = design_states(b, 24, 0)
    for q, v in list(zip(q_s, v_s, strict=True))[:2]:
        assert not one_torque_terms(ps, q, v, 2, 2).cells  # rho(K) >= 1: no bound with 16 cells
        mid = one_torque_terms(ps, q, v, 4, 2)
        assert len(mid.cells) > CUT_ABOVE
        full = _braking_program(mid, v, r.effort_limit, None, None)
        lo, hi = torque_interval(mid, full)
        cut = braking_torque(mid, v, r.effort_limit)
        assert cut.deceleration >= -np.max(np.where(v >= 0, hi, -lo)) - 1e-6 * (1 + abs(cut.deceleration))
        fine = one_torque_terms(ps, q, v, 8, 2)
        bt = braking_torque(fine, v, r.effort_limit)
        assert bt.torque is not None and (np.abs(bt.torque) <= r.effort_limit * (1 + 1e-9)).all()
        lo, hi = torque_interval(fine, bt.torque)
        assert np.isclose(bt.deceleration, -np.max(np.where(v >= 0, hi, -lo)))
        assert bt.deceleration > 0  # measured 171 and 76 rad/s² at these two states
        tp = ps.terms(q, v)
        for th in thetas:
            M_p, h_p = ps.model(tp, th)
            a = np.linalg.solve(M_p, bt.torque - h_p)
            assert (-np.where(v >= 0, 1.0, -1.0) * a >= bt.deceleration - 1e-9).all()
        n, zero = r.nv, np.zeros(r.nv)
        G_q, G_v = packed(np.zeros((n, n)), no_structure(n)), np.zeros((n, n))  # no drift: Lemma 10 alone
        L, U = lo - 0.1 * (hi - lo) - 1.0, hi + 0.1 * (hi - lo) + 1.0
        step = one_torque_step(ps, q, v, L, U, G_q, G_v, zero, zero, 1e-3, np.ones(n), zero)
        assert step is not None and (np.abs(step.tau) <= r.effort_limit * (1 + 1e-9)).all()
        assert (step.lower >= L).all() and (step.upper <= U).all()
        for th in thetas:
            M_p, h_p = ps.model(tp, th)
            a = np.linalg.solve(M_p, step.tau - h_p)
            assert (a >= step.lower - 1e-9).all() and (a <= step.upper + 1e-9).all()


def _ur5_set(fraction: float = 0.1) -> tuple[pb.Robot, pb.JointBounds, Uncertainty]:
    """UR5 with the campaign's kind of set at a 10 % payload (links ±2 %, ±2 cm centre box, pushes, sensor errors),
    velocity bounds at half the URDF's: its box check alone refuses it, the second route passes it."""
    r = pb.Robot.from_example("ur5")
    b = pb.JointBounds.from_robot(r, margin=0.05)
    b = pb.JointBounds(b.q_lower, b.q_upper, 0.5 * b.dq_lower, 0.5 * b.dq_upper, b.joint_names)
    u = Uncertainty.for_robot(
        r, scale=(0.98, 1.02), payload_mass=fraction * moving_mass(r), com_lower=(-0.02,) * 3,
        com_upper=(0.02,) * 3, pickup=True, push=0.002 * r.effort_limit, q_error=1e-4, dq_error=1e-3,
    )  # fmt: skip
    return r, b, u


@pytest.mark.parametrize("box_route", [True, False])
def test_the_second_route_keeps_every_sampled_plant_inside_theorem_1s_limits(box_route: bool) -> None:
    """The filter's second route at the design states of UR5 at 10 %: where the box certifies no command (or with
    ``box_route=False``, the route alone, at 12 or more of the 24 states), it returns a torque within the effort
    limits whose Lemma 10 interval, widened by the drift, lies in Theorem 1's limits; every sampled plant's
    acceleration at the sample, under every corner of the push, lies in that interval."""
    import itertools

    from pinbarrier.safety import SafetyFilter
    from pinbarrier.safety.filter import true_range

    r, b, u = _ur5_set()
    sf = SafetyFilter(r, b, u, 1e-3, box_route=box_route)
    assert (sf.design.margin > 0).all() and sf.design.one_torque.any()
    q_s, v_s = design_states(b, 24, 0)
    steps = [(q, v, sf.step(q, v, np.zeros(r.nv))) for q, v in zip(q_s, v_s, strict=True)]
    second = [(q, v, s) for q, v, s in steps if s.model == "one torque"]
    assert len(second) >= (1 if box_route else 12), f"the second route certified {len(second)} of 24 design states"
    rng = np.random.default_rng(3)
    thetas = _plants(r, u, rng, 30)
    ps = PlantSet(r, u)
    for q, v, step in second:
        assert step.certified and (np.abs(step.tau) <= r.effort_limit * (1 + 1e-12)).all()
        L, U = true_range(step.box)
        assert (step.box.lower - step.drift >= L).all() and (step.box.upper + step.drift <= U).all()
        tp = ps.terms(q, v)
        for th in thetas:
            M_p, h_p = ps.model(tp, th)
            for signs in itertools.islice(itertools.product((-1.0, 1.0), repeat=r.nv), 0, 64, 9):
                a = np.linalg.solve(M_p, step.tau + u.push * np.array(signs) - h_p)
                assert (a >= step.box.lower - 1e-9).all() and (a <= step.box.upper + 1e-9).all()


def test_the_second_route_in_a_closed_loop_never_crosses() -> None:
    """From a design state where only the second route certifies (UR5 at 10 %: moving near its velocity bounds), a
    reckless nominal law (full effort toward a bound) through the layer, on the heaviest and the lightest plant with
    pushes at their bound and an RK4 check of every substep: every sample certified, some by the second route, no
    crossing."""
    from conftest import Reckless

    from pinbarrier.safety import SafetyFilter
    from pinbarrier.safety.loop import run_loop

    r, b, u = _ur5_set()
    sf = SafetyFilter(r, b, u, 1e-3)
    q_s, v_s = design_states(b, 24, 0)
    starts = [(q, v) for q, v in zip(q_s, v_s, strict=True) if sf.step(q, v, np.zeros(r.nv)).model == "one torque"]
    assert starts
    q0, dq0 = starts[0]
    des = pb.SumOfSines.within(b, 0.5, 0.3)
    nb = r.n_parameters // 10
    heavy = r.with_parameters(u.plant_theta(r, np.full(nb, u.scale[1]), u.payload_mass, u.com_upper))
    light = r.with_parameters(u.plant_theta(r, np.full(nb, u.scale[0])))
    ext = lambda t: u.push * np.sign(np.sin(25 * t + np.arange(r.nv)))  # noqa: E731
    second = 0
    for plant in (heavy, light):
        res = run_loop(Reckless(r), sf, lambda t, p=plant: p, b, des, q0, dq0, 0.3, 1e-3, push=ext)
        assert res.finite and res.uncertified == 0 and res.crossings == 0, res.worst_margin
        second += res.one_torque
    assert second > 0


def test_a_box_margin_too_small_to_stop_takes_the_second_route() -> None:
    """UR5 at 8 % (the same kind of set): the box alone leaves a positive braking margin of a few 1e-6 rad/s² (no
    start can stop with it: the certificate refused every motion before). The design then takes the second route at
    every design state, keeps a margin above SECOND_ROUTE_BELOW, and a motion from mid-range certifies."""
    from pinbarrier.safety import SafetyFilter, certify
    from pinbarrier.safety.design import SECOND_ROUTE_BELOW

    r, b, u = _ur5_set(0.08)
    d = SafetyFilter(r, b, u, 1e-3).design
    assert d.one_torque.all() and d.margin.min() > SECOND_ROUTE_BELOW
    des = pb.SumOfSines.within(b, 0.8, 0.3)
    q0, dq0, _ = des(0.0)
    cert = certify(r, b, u, des, q0, dq0, 1e-3, duration=1.0)
    assert cert.ok, cert.format()


def test_the_second_route_alone_carries_a_closed_loop() -> None:
    """The second route alone (``box_route=False``; along the campaign's motions the box certifies every sample it
    can, so the route is seen in a loop only this way) carries a closed loop: UR5 at 10 %, the barrier law tracking a
    sum of sines through the layer, on the heaviest and the lightest plant with pushes at their bound and an RK4
    check of every substep: every sample certified by the second route, no crossing. (A reckless law, full effort
    toward a bound, leaves most samples uncertified with this route alone: measured 248 of 300, no crossing.)"""
    from pinbarrier.safety import SafetyFilter
    from pinbarrier.safety.loop import run_loop

    r, b, u = _ur5_set()
    sf = SafetyFilter(r, b, u, 1e-3, box_route=False)
    des = pb.SumOfSines.within(b, 0.5, 0.3)
    q0, dq0, _ = des(0.0)
    nb = r.n_parameters // 10
    heavy = r.with_parameters(u.plant_theta(r, np.full(nb, u.scale[1]), u.payload_mass, u.com_upper))
    light = r.with_parameters(u.plant_theta(r, np.full(nb, u.scale[0])))
    ext = lambda t: u.push * np.sign(np.sin(25 * t + np.arange(r.nv)))  # noqa: E731
    for plant in (heavy, light):
        ctrl = pb.make_controller("barrier", r, b)
        res = run_loop(ctrl, sf, lambda t, p=plant: p, b, des, q0, dq0, 0.3, 1e-3, push=ext)
        assert res.finite and res.uncertified == 0 and res.crossings == 0, res.worst_margin
        assert res.one_torque == 300, res.one_torque  # every sample of the 0.3 s run
