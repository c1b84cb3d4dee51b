"""The holding check's two sides (``pinbarrier/safety/holding.py``, docs/theory.md §8.6): Proposition 6's bound from
above, and a search whose needs are exact, from below. On arms nobody here wrote (example-robot-data's, pybullet's)
and on arms the tests generate."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
from conftest import load_robot
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import pinbarrier as pb
from pinbarrier.campaign.arms import random_arm_urdf
from pinbarrier.safety import Uncertainty, certify, holding_bound, holding_need, moving_mass
from pinbarrier.safety.holding import _Points, largest_payload, payload_held, subtree_bound

PYBULLET_DATA = Path(__file__).resolve().parents[1] / ".cache" / "pybullet_data"
ARMS = ("two_link", "panda", "ur5", "ur10", "xarm7", "z1", "kinova", "so101", "talos_left_arm")


def _generated(seed: int, dof: int, kinds: tuple[str, ...] = ("revolute", "continuous")) -> pb.Robot:
    with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as f:
        f.write(random_arm_urdf(np.random.default_rng(seed), dof, kinds=kinds))
    return pb.Robot.from_urdf(f.name)


def _robot(name: str) -> pb.Robot:
    if name.startswith("pybullet:"):
        path = PYBULLET_DATA / name.split(":", 1)[1]
        if not path.exists():
            pytest.skip(f"{path} not unpacked (make test fetches it)")
        return pb.Robot.from_urdf(path)
    if name.startswith("random:"):
        return _generated(int(name.split(":")[1]), 3 + int(name.split(":")[1]) % 4)
    return load_robot(name)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(name=st.sampled_from(("panda", "ur5", "kinova", "random:1", "random:2")), seed=st.integers(0, 2**31 - 1))
def test_point_torques_sum_to_pinocchios_gravity_and_their_gradient_is_exact(name: str, seed: int) -> None:
    """Each point's gravity torque sums to Pinocchio's g(q) (the payload's corners carry 1 kg each, so they are left
    out of the sum), and the gradient formulas (k ⪯ i: rigid rotation; i ≺ k: the point turns about o_k) match
    central differences."""
    r = _robot(name)
    rng = np.random.default_rng(seed)
    pts = _Points(r, Uncertainty.for_robot(r))
    lo = np.where(np.isfinite(r.lower), r.lower, -np.pi)
    up = np.where(np.isfinite(r.upper), r.upper, np.pi)
    q = rng.uniform(lo, up)
    gamma, grad = pts.terms(q)
    assert np.allclose(gamma[:, : r.nv].sum(axis=1), r.gravity(q), atol=1e-10)
    h = 1e-6
    fd = np.stack([(pts.terms(q + h * e)[0] - pts.terms(q - h * e)[0]) / (2 * h) for e in np.eye(r.nv)], axis=-1)
    assert np.allclose(grad, fd, atol=1e-6 * (1.0 + np.abs(fd).max()))


@pytest.mark.parametrize("name", [*ARMS, "pybullet:kuka_iiwa/model.urdf", "pybullet:xarm/xarm6_robot.urdf",
                                  "random:3", "random:4", "random:5"])  # fmt: skip
def test_holding_need_is_needed_by_a_plant_of_the_set_and_below_proposition_6(name: str) -> None:
    """Each need is what one plant of the set (its parameters returned; ``plant_theta`` refuses one outside the set)
    needs at the configuration returned, inside the bounds; and no need exceeds Proposition 6's bound, which holds
    for every plant and configuration (this would fail if the bound were not one)."""
    r = _robot(name)
    b = pb.JointBounds.from_robot(r, margin=0.05)
    u = Uncertainty.for_robot(r, scale=(0.9, 1.1), payload_mass=0.1 * moving_mass(r))
    hn = holding_need(r, u, b)
    assert hn is not None
    lo = np.where(np.isfinite(b.q_lower), b.q_lower, -np.pi)
    up = np.where(np.isfinite(b.q_upper), b.q_upper, np.pi)
    for i in range(r.nv):
        assert ((hn.q[i] >= lo) & (hn.q[i] <= up)).all()
        need = abs(r.with_parameters(hn.theta[i]).gravity(hn.q[i])[i])
        assert need == pytest.approx(hn.need[i], rel=1e-9, abs=1e-9)
    assert (hn.need <= holding_bound(r, u) * (1 + 1e-9) + 1e-9).all()
    # at the most loaded joint the search comes near the bound (it searches; a roll joint far below its bound,
    # which lines its lever arms up as if they turned about a horizontal axis, is no sign of a failed search)
    j = int(np.argmax(holding_bound(r, u)))
    assert hn.need[j] >= 0.5 * holding_bound(r, u)[j]


def test_holding_need_refuses_arms_with_prismatic_joints() -> None:
    """The point-torque formulas are for revolute joints: on another arm there is no search (None), and the
    certificate keeps Proposition 6 alone."""
    r = _generated(7, 4, kinds=("revolute", "prismatic"))
    assert any(r.model.joints[k].shortname().startswith("JointModelP") for k in range(1, r.model.njoints))
    assert holding_need(r, Uncertainty.for_robot(r), pb.JointBounds.from_robot(r)) is None


def test_payload_held_caps_the_payload_that_can_pass() -> None:
    """Above ``payload_held`` a plant of the set needs more than the room at the configuration found: with that
    payload declared, the same plant (scales, corner) at that configuration proves it."""
    r = load_robot("panda")
    b = pb.JointBounds.from_robot(r, margin=0.05)
    u = Uncertainty.for_robot(r, scale=(0.98, 1.02), payload_mass=0.3 * moving_mass(r))
    room = 0.9 * r.effort_limit
    hn = holding_need(r, u, b)
    cap = payload_held(hn, room)
    assert 0 < cap < u.payload_mass
    j = int(np.argmin(np.where(hn.per_kg > 0, (room - hn.links) / np.where(hn.per_kg > 0, hn.per_kg, 1), np.inf)))
    for m, over in ((1.01 * cap, True), (0.99 * cap, False)):
        assert bool(hn.links[j] + m * hn.per_kg[j] > room[j]) is over


@pytest.mark.parametrize(("shoulder", "fraction", "cause", "code"),
                         [(0.3, 0.15, "may be what refuses this set", "holding: bounds"),
                          (None, 0.3, "no bound can pass the holding check", "holding: arm")])  # fmt: skip
def test_certificate_tells_the_holding_checks_causes_apart(
    shoulder: float | None, fraction: float, cause: str, code: str
) -> None:
    """The Panda with joint 2 kept within ±0.3 rad of upright, at 15 % payload: the bounds (which hold at every
    configuration, the ranges ignored) refuse joint 2, while what a plant of the set needs inside these bounds is
    far within the room: the note says the bounds refused it. At 30 % over the whole range a plant needs more than
    the room: the note says no bound can pass, and names the configuration. ``causes`` says it as a code."""
    r = load_robot("panda")
    b = pb.JointBounds.from_robot(r, margin=0.05)
    if shoulder is not None:
        lo, hi = b.q_lower.copy(), b.q_upper.copy()
        lo[1], hi[1] = -shoulder, shoulder
        b = pb.JointBounds(lo, hi, b.dq_lower, b.dq_upper, r.joint_names)
    u = Uncertainty.for_robot(r, scale=(0.98, 1.02), payload_mass=fraction * moving_mass(r))
    q0 = 0.5 * (b.q_lower + b.q_upper)
    cert = certify(r, b, u, lambda t: (q0, np.zeros(r.nv), np.zeros(r.nv)), q0, np.zeros(r.nv), 1e-3, duration=0.1)
    assert any(f.check == "holding" and f.joint == "panda_joint2" for f in cert.findings)
    assert any(cause in n for n in cert.notes), cert.notes
    assert code in cert.causes and cert.as_dict()["causes"] == list(cert.causes)  # the same, for scripts


def test_certificate_names_every_joint_without_a_velocity_bound() -> None:
    """A URDF without <limit velocity> on some joints (pybullet's pendulum5 has none): one finding per such joint,
    each naming it and saying where to give the bound, before anything is computed."""
    r = load_robot("ur5")
    b = pb.JointBounds.from_robot(r, margin=0.05)
    dq_lo, dq_up = b.dq_lower.copy(), b.dq_upper.copy()
    dq_lo[[1, 4]], dq_up[[1, 4]] = -np.inf, np.inf
    b = pb.JointBounds(b.q_lower, b.q_upper, dq_lo, dq_up, r.joint_names)
    q0 = 0.5 * (b.q_lower + b.q_upper)
    cert = certify(r, b, Uncertainty.for_robot(r), lambda t: (q0, 0 * q0, 0 * q0), q0, 0 * q0, 1e-3)
    assert not cert.ok
    missing = [f for f in cert.findings if "no finite velocity bound" in f.message]
    assert [f.joint for f in missing] == [r.joint_names[1], r.joint_names[4]]
    assert all(f"[joints.{f.joint}]" in f.remedy for f in missing)
    assert {f.check for f in cert.findings} == {"bounds"}  # (an infinite bound is also wider than the URDF's)
    assert np.isnan(cert.holding).all()  # not computed, and not shown as zeros


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), dof=st.integers(2, 7), fraction=st.sampled_from((0.0, 0.1, 0.5)))
def test_subtree_bound_holds_for_every_plant_and_configuration(seed: int, dof: int, fraction: float) -> None:
    """Proposition 7 on generated chains (random axes and offsets, continuous joints too): no corner plant of the set
    (scales at their ends, the payload 0 or full at a corner of its box) exceeds it at any of 40 random
    configurations over the whole circle, the ranges ignored as the proposition does; nor does the largest need
    that :func:`holding_need`'s ascent finds over the circle, each exact for a plant of the set."""
    r = _generated(seed, dof)
    rng = np.random.default_rng(seed)
    u = Uncertainty.for_robot(r, scale=(0.8, 1.2), payload_mass=fraction * moving_mass(r))
    bound = subtree_bound(r, u)
    assert bound is not None
    for _ in range(40):
        p = r.with_parameters(u.sample_plant(r, rng, corner=True))
        assert (np.abs(p.gravity(rng.uniform(-np.pi, np.pi, r.nv))) <= bound + 1e-9).all()
    # where the search pushes each joint's need up, over the whole circle (the sharpest place for a bound to fail)
    circle = pb.JointBounds(-np.pi * np.ones(r.nv), np.pi * np.ones(r.nv), -np.ones(r.nv), np.ones(r.nv))
    hn = holding_need(r, u, circle, samples=64)
    assert (hn.need <= bound * (1 + 1e-9) + 1e-9).all(), (hn.need, bound)


@pytest.mark.parametrize(
    "name", ["two_link", "panda", "ur3", "ur5", "ur10", "kinova", "xarm7", "z1", "so101", "double_pendulum"]
)
def test_subtree_bound_is_within_two_percent_of_a_need_found(name: str) -> None:
    """Measured tightness, kept: on these arms Proposition 7 is within 2 % of what a plant of the set needs at a
    configuration the search found (so within 2 % of the true maximum), on the joint it loads most (at 10 %
    payload, links ±2 %). Proposition 6 is 1–20 % above on the same joints."""
    r = _robot(name)
    b = pb.JointBounds.from_robot(r, margin=0.05)
    u = Uncertainty.for_robot(r, scale=(0.98, 1.02), payload_mass=0.1 * moving_mass(r))
    bound = subtree_bound(r, u)
    j = int(np.argmax(bound))
    assert bound[j] <= 1.02 * holding_need(r, u, b, samples=256).need[j]


def test_largest_payload_is_the_edge_of_the_holding_check() -> None:
    """The payload ``largest_payload`` names passes the holding check (both bounds) and 1 % more does not."""
    r = load_robot("panda")
    u = Uncertainty.for_robot(r, scale=(0.98, 1.02), payload_mass=1.0)
    room = 0.9 * r.effort_limit
    m = largest_payload(r, u, room)
    assert 0.1 * moving_mass(r) < m < 0.15 * moving_mass(r)  # Proposition 6 alone: 4.8 %
    from dataclasses import replace

    assert (holding_bound(r, replace(u, payload_mass=m)) <= room).all()
    assert not (holding_bound(r, replace(u, payload_mass=1.01 * m)) <= room).all()


def test_extremes_of_many_parts_stay_bounds() -> None:
    """With more vertex sums than it enumerates, the extremes are each part's added: still bounds of every sum
    (checked on random sums), and the axial range exact (it is linear)."""
    from pinbarrier.safety.holding import MAX_VERTICES, _extremes

    rng = np.random.default_rng(0)
    z = np.array([0.0, 0.0, 1.0])
    parts = [list(rng.standard_normal((4, 3))) for _ in range(8)]  # 4**8 > MAX_VERTICES
    assert 4**8 > MAX_VERTICES
    r_max, n_max, a_lo, a_hi = _extremes(z, parts)
    for _ in range(500):
        x = sum(p[rng.integers(4)] for p in parts)
        assert np.linalg.norm(x[:2]) <= r_max + 1e-12 and np.linalg.norm(x) <= n_max + 1e-12
        assert a_lo - 1e-12 <= x[2] <= a_hi + 1e-12
    assert a_hi == pytest.approx(sum(max(v[2] for v in p) for p in parts))


@settings(max_examples=200, deadline=None)
@given(
    top=st.floats(1e-3, 1e3),
    share=st.floats(0.0, 1.0),
    holes=st.lists(st.floats(0.0, 1.0), max_size=5),
)
def test_bisect_down_returns_a_value_that_fits(top: float, share: float, holes: list[float]) -> None:
    """:func:`bisect_down`: on a threshold (monotone) it returns the threshold rounded down to 3 digits, from below;
    on a non-monotone predicate (the threshold with holes cut into it) whatever it returns fits."""
    from pinbarrier.safety.holding import bisect_down

    x_star = share * top

    def below(x: float) -> bool:
        return x <= x_star

    got = bisect_down(below, 0.0, top)
    assert got <= x_star and x_star - got <= 1e-2 * x_star + top * 2.0**-13  # 3 digits, 14 halvings
    cut = [h * top for h in holes]

    def holed(x: float) -> bool:
        return x <= x_star and all(abs(x - c) > 1e-3 * top for c in cut)

    got = bisect_down(holed, 0.0, top, monotone=False)
    assert got == 0.0 or holed(got)
