"""Lemma 8 (docs/theory.md §8.3): the proved drift bound, against Pinocchio's derivatives and the true drift."""

from __future__ import annotations

import functools
import tempfile

import numpy as np
import pinocchio as pin
import pytest

import pinbarrier as pb
from pinbarrier.campaign.arms import random_arm_urdf
from pinbarrier.errors import ConfigError
from pinbarrier.safety import SafetyFilter, Uncertainty, moving_mass
from pinbarrier.safety.drift import derivative_bounds, proved_drift
from pinbarrier.safety.levers import revolute_chain
from pinbarrier.safety.loop import run_loop
from pinbarrier.safety.plant_set import drift_box

T = 1e-3


@functools.cache
def arm(name: str) -> pb.Robot:
    if name.startswith("random"):
        rng = np.random.default_rng(int(name.split(":")[1]))
        with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as f:
            f.write(random_arm_urdf(rng, 4, kinds=("revolute", "continuous")))
        return pb.Robot.from_urdf(f.name)
    return pb.Robot.load(name)


def _set(r: pb.Robot, w: float = 0.1, frac: float = 0.1) -> Uncertainty:
    return Uncertainty.for_robot(
        r, scale=(1 - w, 1 + w), payload_mass=frac * moving_mass(r), com_lower=(-0.02,) * 3, com_upper=(0.02,) * 3
    )


def _bounds(r: pb.Robot) -> pb.JointBounds:
    b = pb.JointBounds.from_robot(r, margin=0.05)
    q_lo = np.where(np.isfinite(b.q_lower), b.q_lower, -np.pi)
    q_hi = np.where(np.isfinite(b.q_upper), b.q_upper, np.pi)
    dq = np.where(np.isfinite(b.dq_upper), b.dq_upper, 2.0)
    return pb.JointBounds(q_lo, q_hi, -0.5 * dq, 0.5 * dq, b.joint_names)


@pytest.mark.parametrize("name", ["two_link", "ur5", "kinova", "random:3"])
def test_derivative_bounds_hold_against_pinocchio(name: str) -> None:
    """|d^k M/dq^k| (k = 1, 2, 3) and |d^k g/dq^k| (k = 1, 2) below their bounds at random configurations and corner
    plants: Pinocchio's RNEA derivatives, higher orders by central differences of them."""
    r = arm(name)
    u = _set(r)
    c = derivative_bounds(r, u)
    rng = np.random.default_rng(2)
    n, h = r.nv, 1e-4
    worst = 0.0
    for t in range(4):
        p = r.with_parameters(u.sample_plant(r, rng, corner=bool(t % 2)))
        q = rng.uniform(-np.pi, np.pi, n)
        nog, dat = p._model_nog, p._model_nog.createData()

        def dM(q: np.ndarray, p: pb.Robot = p, nog: pin.Model = nog, dat: pin.Data = dat) -> np.ndarray:
            out = np.zeros((n, n, n))
            for j in range(n):
                pin.computeRNEADerivatives(nog, dat, p.configuration(q), np.zeros(n), np.eye(n)[j])
                out[:, j, :] = dat.dtau_dq
            return out

        def d2M(q: np.ndarray) -> np.ndarray:
            return np.stack([(dM(q + h * e) - dM(q - h * e)) / (2 * h) for e in np.eye(n)], axis=-1)

        def dg(q: np.ndarray, p: pb.Robot = p) -> np.ndarray:
            return np.array(pin.computeGeneralizedGravityDerivatives(p.model, p.data, p.configuration(q)))

        d3M = np.stack([(d2M(q + h * e) - d2M(q - h * e)) / (2 * h) for e in np.eye(n)], axis=-1)
        d2g = np.stack([(dg(q + h * e) - dg(q - h * e)) / (2 * h) for e in np.eye(n)], axis=-1)
        for actual, bound, floor in ((dM(q), c.M[0], 1e-12), (d2M(q), c.M[1], 1e-6), (d3M, c.M[2], 1e-3),
                                     (dg(q), c.g[0], 1e-9), (d2g, c.g[1], 1e-5)):  # fmt: skip
            big = np.abs(actual) > floor  # a zero bound with a derivative above round-off counts as inf
            ratio = np.divide(np.abs(actual), bound, out=np.full(bound.shape, np.inf), where=bound > 0)
            worst = max(worst, float(np.max(np.where(big, ratio, 0.0))))
    assert worst <= 1.0 + 1e-6, worst
    assert worst > 0.1  # and not vacuous: some derivative comes close to its bound


@pytest.mark.parametrize("name", ["two_link", "double_pendulum", "ur5"])
def test_proved_drift_bounds_the_true_drift_over_the_box(name: str) -> None:
    """Lemma 8: for plants of the set (corners half the time), states anywhere in Lemma 4's box and torques whose
    acceleration at the sample is within a_mag, |FD(x, tau) - FD(x_m, tau)| <= eta."""
    r = arm(name)
    u = _set(r, 0.05, 0.02)
    bounds = _bounds(r)
    f = SafetyFilter(r, bounds, u, T, check_drift=True)
    consts = f.drift_constants
    assert consts is not None
    rng = np.random.default_rng(4)
    n, worst = r.nv, 0.0
    for _ in range(6):
        q = rng.uniform(bounds.q_lower, bounds.q_upper)
        dq = rng.uniform(bounds.dq_lower, bounds.dq_upper)
        terms = f.plant_set.terms(q, dq)
        ms = f.plant_set.at(terms, f.theta_center)
        a_mag = rng.uniform(0.5, 5.0, n) * np.abs(np.diag(terms.N)) ** 0.5
        _, G_q, G_v = f._design_args
        a_box, _, _ = drift_box(G_q, G_v, dq, a_mag, f._eq, f._ev, T)
        eta = proved_drift(f.plant_set, consts, terms, ms, q, dq, a_mag, a_box, f._eq, f._ev, T)
        dQ = (np.abs(dq)) * T + 0.5 * 1.5 * a_box * T**2
        dV = 1.5 * a_box * T
        for k in range(60):
            p = r.with_parameters(u.sample_plant(r, rng, corner=bool(k % 2)))
            am = a_mag * rng.uniform(-1, 1, n)
            tau = p.inverse_dynamics(q, dq, am)
            x_q = q + dQ * rng.uniform(-1, 1, n)
            x_v = dq + dV * rng.uniform(-1, 1, n)
            worst = max(worst, float(np.max(np.abs(p.forward_dynamics(x_q, x_v, tau) - am) / eta)))
    assert worst <= 1.0, worst


def test_check_drift_needs_revolute_joints() -> None:
    rng = np.random.default_rng(0)
    with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as f:
        f.write(random_arm_urdf(rng, 3, kinds=("prismatic",)))
    r = pb.Robot.from_urdf(f.name)
    assert not revolute_chain(r)
    with pytest.raises(ConfigError, match="revolute"):
        SafetyFilter(r, _bounds(r), Uncertainty.for_robot(r, scale=(0.95, 1.05)), T, check_drift=True)


def test_a_certified_run_whose_guarantee_needs_no_assumption_a2() -> None:
    """The double pendulum with its campaign set (links ±2 %, a 20 % payload picked up or dropped, sensor errors), on
    the campaign's trial 0 (a seeded sinusoid): every sample is certified and Lemma 8 proves its drift, so that run's
    guarantee (Theorem 2) rests on no assumption. (Not every run is: one that passes the links' straight
    configuration is proved only in part; docs/benchmarks.md.)"""
    r = arm("double_pendulum")
    u = Uncertainty.for_robot(
        r, scale=(0.98, 1.02), payload_mass=0.2 * moving_mass(r), com_lower=(-0.02,) * 3, com_upper=(0.02,) * 3,
        q_error=1e-4, dq_error=1e-3, pickup=True,
    )  # fmt: skip
    bounds = _bounds(r)
    rng = np.random.default_rng([0, 10, 0])  # benchmarks/certified_campaign.py's draw of trial 0 on this arm
    amp, vel, period = rng.uniform(0.5, 0.95), rng.uniform(0.3, 0.9), rng.uniform(1, 3)
    des = pb.SumOfSines.within(bounds, float(amp), float(vel), period=float(period), phase=rng.uniform(0, 2 * np.pi, 2))
    q0, dq0, _ = des(0.0)
    f = SafetyFilter(r, bounds, u, T, check_drift=True)
    heavy = r.with_parameters(u.plant_theta(r, np.full(r.n_parameters // 10, u.scale[1]), u.payload_mass, u.com_upper))
    res = run_loop(pb.make_controller("barrier", r, bounds), f, lambda t: heavy if t > 0.4 else r, bounds, des, q0,
                   dq0, 1.0, T, noise=(u.q_error, u.dq_error))  # fmt: skip
    steps = len(res.t) - 1
    assert res.finite and res.uncertified == 0 and res.crossings == 0, res.worst_margin
    assert res.drift_proved == steps, (res.drift_proved, steps)


def test_the_deviation_models_add_up_to_the_scaled_arm() -> None:
    """The exact deviation shares (each link at half the scale range, the others massless): their RNEA derivatives
    add up to half the scale range times the URDF arm's (linearity in the inertias; the payload share is extra)."""
    r = arm("ur5")
    u = Uncertainty.for_robot(r, scale=(0.9, 1.1))
    c = derivative_bounds(r, u)
    assert len(c.deviation) == r.nv and not c.pay_M[0].any()  # no payload: no payload share, no variation
    rng = np.random.default_rng(5)
    q, dq = rng.uniform(-2, 2, r.nv), rng.uniform(-1, 1, r.nv)
    total = np.zeros((r.nv, r.nv))
    for model, data, _, _ in c.deviation:
        pin.computeRNEADerivatives(model, data, q, dq, np.zeros(r.nv))
        total += data.dtau_dq
    pin.computeRNEADerivatives(r.model, r.data, q, dq, np.zeros(r.nv))
    np.testing.assert_allclose(total, 0.1 * r.data.dtau_dq, rtol=1e-9, atol=1e-9)
