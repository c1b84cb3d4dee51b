"""The estimate's physical consistency (pinbarrier/consistency.py): the pseudo-inertia against Pinocchio's, the
compiled consistency step against a numpy restatement on random bodies and boxes, what it guarantees (inside the
box, every body at or above its floor, a consistent body untouched), and along adaptive runs on real and generated
arms with unknown payloads: every sample's estimate consistent and its mass matrix positive definite, where the
box alone leaves most samples inconsistent."""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from conftest import load_robot
from hypothesis import given, settings
from hypothesis import strategies as st
from test_chain import generated

import pinbarrier as pb
from pinbarrier.consistency import (
    CUTS,
    FLOOR,
    consistency_of,
    cut,
    eigh4,
    keep_consistent,
    least_eigenvalues,
    pseudo_inertia,
)
from pinbarrier.controllers import make_controller
from pinbarrier.controllers.projection import ParameterBox
from pinbarrier.safety import moving_mass


def rigid_body(rng: np.random.Generator) -> np.ndarray:
    """The 10 parameters of a random rigid body: a box of random size, mass and centre, randomly rotated."""
    m = rng.uniform(0.05, 5.0)
    a, b, c = rng.uniform(0.01, 0.4, 3)
    inertia = m / 12 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    R = pin.exp3(rng.normal(size=3))
    return np.asarray(pin.Inertia(m, rng.uniform(-0.2, 0.2, 3), R @ inertia @ R.T).toDynamicParameters())


def pseudo(p: np.ndarray) -> np.ndarray:
    """The pseudo-inertia [[tr(I)/2 - I, mc], [mc^T, m]] written out with numpy."""
    inertia = np.array([[p[4], p[5], p[7]], [p[5], p[6], p[8]], [p[7], p[8], p[9]]])
    J = np.zeros((4, 4))
    J[:3, :3] = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    J[:3, 3] = J[3, :3] = p[1:4]
    J[3, 3] = p[0]
    return J


def projected(
    x: np.ndarray, a: np.ndarray, c: float, g: np.ndarray, lo: np.ndarray, up: np.ndarray
) -> np.ndarray | None:
    """The projection of x (in the box) in the metric 1/g onto {a.theta >= c} and the box, by the KKT conditions
    solved exactly: theta(mu) = clip(x + mu g a) is piecewise linear in mu; walk its breakpoints to where a.theta
    reaches c. None if it never does."""
    d = g * a
    bound = np.where(d > 0, up, lo)
    with np.errstate(divide="ignore", invalid="ignore"):
        stops = np.where(d != 0, (bound - x) / d, np.inf)
    mu = 0.0
    for nxt in sorted({*stops[np.isfinite(stops)].tolist(), np.inf}):
        free = (stops > mu) & (d != 0)
        slope = float(a[free] @ d[free])
        f = float(a @ np.clip(x + mu * d, lo, up))
        if f >= c:
            return np.clip(x + mu * d, lo, up)
        if slope > 0 and f + slope * (nxt - mu) >= c:
            return np.clip(x + (mu + (c - f) / slope) * d, lo, up)
        mu = nxt
        if not np.isfinite(mu):
            return None
    return None


def restated(theta: np.ndarray, lower: np.ndarray, upper: np.ndarray, gamma: np.ndarray, cons: Any) -> np.ndarray:
    """The consistency step of the module docstring, per body with numpy: below its floor, up to CUTS projections
    (metric 1/gamma) onto the box and the half-space of the least eigenvector, then the bisection toward theta0 if
    the body is still below."""
    theta = theta.copy()
    for b in range(theta.size // 10):
        sl, eps, tol = slice(10 * b, 10 * b + 10), cons.eps[b], cons.tol[b]
        if np.linalg.eigvalsh(pseudo(theta[sl]))[0] - eps >= -tol:
            continue
        for _ in range(CUTS):
            lam, vecs = np.linalg.eigh(pseudo(theta[sl]))
            v = vecs[:, 0]
            a = np.array([pseudo(e) for e in np.eye(10)]) @ v @ v  # d(v^T J v)/d theta: J is linear in theta
            aim = eps + tol + min(eps - lam[0], cons.aim[b])  # as far above the floor as below it, at most aim
            new = projected(theta[sl], a, aim, gamma[sl], lower[sl], upper[sl])
            if new is None:
                break
            theta[sl] = new
            if np.linalg.eigvalsh(pseudo(theta[sl]))[0] - eps >= -tol:
                break
        if np.linalg.eigvalsh(pseudo(theta[sl]))[0] - eps < -tol:
            J, J0 = pseudo(theta[sl]), pseudo(cons.theta0[sl])
            lo, hi = 0.0, 1.0
            for _ in range(53):
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if np.linalg.eigvalsh((1 - mid) * J + mid * J0)[0] - eps >= -tol else (mid, hi)
            theta[sl] = (1 - hi) * theta[sl] + hi * cons.theta0[sl]
    return theta


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_pseudo_inertia_is_pinocchios(seed: int) -> None:
    p = rigid_body(np.random.default_rng(seed))
    J = pseudo_inertia(p)
    ref = pin.PseudoInertia.FromDynamicParameters(p).toMatrix()
    np.testing.assert_allclose(J, ref, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(J, pseudo(p), rtol=1e-13, atol=1e-15)
    assert np.linalg.eigvalsh(J)[0] > 0  # a rigid body of positive size


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_cut_is_the_exact_kkt_projection(seed: int) -> None:
    """The compiled cut against the numpy restatement's breakpoint walk, on random points of random boxes (some
    coordinates on a face), random directions and levels, and gains with zero entries (a parameter the adaptation
    does not move): the same point, or both None where the half-space and the box do not meet along the ray."""
    rng = np.random.default_rng(seed)
    lo, up = -rng.uniform(0.1, 2.0, 10), rng.uniform(0.1, 2.0, 10)
    x = rng.uniform(lo, up)
    faces = rng.random(10) < 0.3
    x[faces] = np.where(rng.random(int(faces.sum())) < 0.5, lo[faces], up[faces])
    a = rng.normal(size=10) * (rng.random(10) < 0.8)
    g = np.exp(rng.uniform(-6, 6, 10)) * (rng.random(10) < 0.8)
    c = float(a @ x) + rng.uniform(-0.5, 3.0)
    ref = projected(x, a, c, g, lo, up)
    theta = np.concatenate([rng.normal(size=10), x])  # the body at offset 10, as in a two-body estimate
    g2, lo2, up2 = (np.concatenate([np.ones(10), v]) for v in (g, lo, up))
    ok = cut(theta, 10, a, c, g2, lo2, up2)
    if ref is None:
        assert not ok and np.array_equal(theta[10:], x)
    else:
        assert ok
        np.testing.assert_allclose(theta[10:], ref, rtol=1e-9, atol=1e-10)  # two sums of the same terms
        assert float(a @ theta[10:]) >= c - 1e-9 * (1 + abs(c))


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["random", "pseudo", "clustered", "rank-one"]), st.booleans())
def test_eigh4_is_an_eigendecomposition(seed: int, kind: str, warm: bool) -> None:
    """The hand-written Jacobi: A V = V diag(w), V orthogonal, w ascending and equal to LAPACK's to 1e-14 |A|, on
    random symmetric matrices, pseudo-inertias of rigid bodies, clustered spectra and rank one; started cold or from
    a nearby matrix's eigenvectors, as the cuts start it."""
    rng = np.random.default_rng(seed)
    if kind == "pseudo":
        A = pseudo(rigid_body(rng))
    elif kind == "clustered":
        Q = np.linalg.qr(rng.normal(size=(4, 4)))[0]
        A = Q @ np.diag([1.0, 1.0 + 1e-9, 1.0 + 2e-9, 3.0]) @ Q.T
    elif kind == "rank-one":
        u = rng.normal(size=4)
        A = np.outer(u, u)
    else:
        A = rng.normal(size=(4, 4)) * 10.0 ** rng.uniform(-6, 3)
    A = 0.5 * (A + A.T)
    w, V = np.empty(4), np.empty((4, 4))
    if warm:
        B = A + 1e-3 * np.abs(A).max() * np.diag(rng.normal(size=4))
        V[:] = np.linalg.eigh(B)[1]
    eigh4(A, w, V, warm)
    scale = np.linalg.norm(A)
    np.testing.assert_allclose(w, np.linalg.eigvalsh(A), rtol=0, atol=1e-14 * scale + 1e-300)
    assert (np.diff(w) >= 0).all()
    np.testing.assert_allclose(V.T @ V, np.eye(4), rtol=0, atol=1e-13)
    np.testing.assert_allclose(A @ V, V * w, rtol=0, atol=1e-13 * scale + 1e-300)


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 4), st.floats(0.01, 3.0))
def test_the_step_keeps_the_box_and_the_floor_and_leaves_consistent_bodies(seed: int, nb: int, spread: float) -> None:
    """Random consistent theta0 (one body may be massless, one a point mass), its default box, and estimates drawn
    around it and clipped to the box: after the step every body is in the box and at or above its floor (to the
    tolerance), a body that was there is untouched bit for bit, and the step equals the numpy restatement."""
    rng = np.random.default_rng(seed)
    bodies = [rigid_body(rng) for _ in range(nb)]
    if nb > 1 and rng.random() < 0.5:
        bodies[0] = np.zeros(10)  # a massless body (a URDF link without <inertial>)
    if nb > 2 and rng.random() < 0.5:
        c, m = rng.uniform(-0.1, 0.1, 3), rng.uniform(0.1, 2.0)
        bodies[1] = np.asarray(pin.Inertia(m, c, np.zeros((3, 3))).toDynamicParameters())  # a point mass: rank 1
    theta0 = np.concatenate(bodies)
    cons = consistency_of(theta0)
    box = ParameterBox.around(theta0)
    theta = np.clip(theta0 + spread * rng.normal(size=theta0.size) * (0.1 + np.abs(theta0)), box.lower, box.upper)
    before = theta.copy()
    lam_before = least_eigenvalues(before)
    gamma = np.exp(rng.uniform(-8, 2, theta.size))  # a diagonal adaptation gain of widely spread entries
    moved = keep_consistent(theta, box.lower, box.upper, gamma, cons)
    assert box.contains(theta)
    lam = least_eigenvalues(theta)
    assert (lam >= cons.eps - 2 * cons.tol).all(), (lam, cons.eps)
    inside = lam_before >= cons.eps + cons.tol  # well inside: no rounding question about the decision
    for b in np.flatnonzero(inside):
        np.testing.assert_array_equal(theta[10 * b : 10 * b + 10], before[10 * b : 10 * b + 10])
    assert moved >= int((lam_before < cons.eps - cons.tol).sum())
    np.testing.assert_allclose(theta, restated(before, box.lower, box.upper, gamma, cons), rtol=1e-9, atol=1e-12)


def test_floor_is_a_fraction_of_the_initial_least_eigenvalue() -> None:
    p = rigid_body(np.random.default_rng(1))
    cons = consistency_of(np.concatenate([p, np.zeros(10)]))
    assert cons.eps[0] == pytest.approx(FLOOR * np.linalg.eigvalsh(pseudo(p))[0]) and cons.eps[1] == 0.0


def test_an_inconsistent_initial_estimate_is_named_and_kept_no_worse() -> None:
    """A theta0 with a body that is not a rigid body (here a negative mass) is accepted with a warning that names
    the body; its floor is its own least eigenvalue, so the step keeps it no less consistent than it started (a
    URDF whose inertia breaks the triangle inequality, pybullet's xArm6, loads and runs the same way)."""
    robot = load_robot("two_link")
    theta0 = robot.theta.copy()
    theta0[10] = -1.0  # a negative mass on the second body
    box = ParameterBox.around(theta0)
    with pytest.warns(pb.PinbarrierWarning, match=r"'joint2'.*not a rigid body.*mass -1 kg"):
        law = make_controller("slotine_li", robot, theta0=theta0, box=box)  # on by default
    lam0 = least_eigenvalues(theta0)
    assert law.consistency is not None and law.consistency.eps[1] == lam0[1] < 0
    theta = theta0 + np.random.default_rng(2).normal(size=theta0.size)
    theta = np.clip(theta, box.lower, box.upper)
    keep_consistent(theta, box.lower, box.upper, law.gamma, law.consistency)
    assert (least_eigenvalues(theta) >= law.consistency.eps - 2 * law.consistency.tol).all()
    assert make_controller("slotine_li", robot, theta0=theta0, box=box, consistent=False).consistency is None


def mass_matrix_of(robot: pb.Robot, q: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """M(q) of the parameters theta: column j is Y(q, 0, 0, e_j) theta - Y(q, 0, 0, 0) theta, plus the armature."""
    n, z = robot.nv, np.zeros(robot.nv)
    g = robot.regressor(q, z, z, z) @ theta
    M = np.column_stack([robot.regressor(q, z, z, np.eye(n)[j]) @ theta - g for j in range(n)])
    return M + np.diag(robot.model.armature)


@pytest.mark.parametrize("name", ["two_link", "ur5", "panda", "xarm7", "generated"])
@pytest.mark.parametrize("law", ["barrier", "slotine_li"])
def test_adaptive_runs_keep_every_estimate_consistent(name: str, law: str) -> None:
    """A 1 s run with an unknown payload of 30 % of the moving mass: with the box alone, some sample's estimate has a
    body with a negative pseudo-inertia eigenvalue; with the consistency step (the default), none, and the
    estimate's mass matrix is positive definite at the run's states."""
    robot = generated(5, 5) if name == "generated" else load_robot(name)
    b = pb.JointBounds.from_robot(robot, margin=0.05)
    des = pb.SumOfSines.within(b, 0.8, 0.6)
    plant = robot.with_payload(0.3 * moving_mass(robot))
    runs = {}
    for consistent in (False, True):
        ctrl = make_controller(law, robot, b, consistent=consistent)
        res = pb.track(robot, des, duration=1.0, controller=ctrl, plant=plant, saturate=False)
        lam = np.array([least_eigenvalues(th) for th in res.theta_hat[::10]])
        runs[consistent] = (res, lam, ctrl)
    _, lam_off, _ = runs[False]
    res, lam_on, ctrl = runs[True]
    assert (lam_off < -1e-9).any(), "the box alone stayed consistent here: the comparison shows nothing"
    cons = ctrl.consistency
    assert (lam_on >= cons.eps - 2 * cons.tol).all() and ctrl.consistency_moves > 0
    for k in range(0, len(res.t), 100):
        M = mass_matrix_of(robot, res.q[k], res.theta_hat[k])
        assert np.linalg.eigvalsh(0.5 * (M + M.T))[0] > 0


def test_the_config_takes_the_consistency_gain(tmp_path: Any) -> None:
    from pinbarrier.config import load_config

    path = tmp_path / "run.toml"
    path.write_text("[gains]\nconsistent = false\n")
    assert load_config(path).gains["consistent"] is False
    path.write_text('[gains]\nconsistent = "no"\n')
    with pytest.raises(pb.ConfigError, match="consistent"):
        load_config(path)


def test_cuts_never_move_the_estimate_away_from_a_consistent_truth() -> None:
    """Proposition C (iii): for a true theta* in the box, every body a proper rigid body above its floor, the step
    brings no estimate farther from theta* in the metric 1/gamma (its floor plus the aim, AIM), unless it took the bisection toward theta0. Over
    300 random draws of small steps out of the set (an adaptation step's size), most decided by the cuts alone."""
    from pinbarrier.consistency import retract

    checked = 0
    for seed in range(300):
        rng = np.random.default_rng(seed)
        nb = 1 + seed % 3
        theta0 = np.concatenate([rigid_body(rng) for _ in range(nb)])
        cons, box = consistency_of(theta0), ParameterBox.around(theta0)
        truth = np.concatenate([rigid_body(rng) for _ in range(nb)])
        if not (box.contains(truth) and (least_eigenvalues(truth) >= cons.eps + cons.tol + cons.aim).all()):
            continue  # outside the proposition's hypothesis (a thin body below theta0's floor)
        gamma = np.exp(rng.uniform(-6, 1, theta0.size))
        step = rng.uniform(0.005, 0.05) * rng.normal(size=theta0.size) * (0.1 + np.abs(theta0))
        theta = np.clip(theta0 + step, box.lower, box.upper)
        before = float(((theta - truth) ** 2 / gamma).sum())
        moved, bisected = retract(theta, box.lower, box.upper, gamma, *cons)
        if moved and not bisected:
            checked += 1
            assert float(((theta - truth) ** 2 / gamma).sum()) <= before * (1 + 1e-9) + 1e-18
    assert checked >= 100, checked  # the cuts decided often enough for the check to mean something
