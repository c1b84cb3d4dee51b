"""docs/theory.md cannot drift from the code silently: each ``# check: NAME`` block of the page is
run on random inputs and its results are compared with what the code computes."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import load_robot
from scipy.special import expit

import pinbarrier as pb
from pinbarrier import seed
from pinbarrier.consistency import CUTS, consistency_of, keep_consistent
from pinbarrier.controllers.projection import ParameterBox
from pinbarrier.kernels import DDQ_R, DQ_R, FB, W

DOC = Path(__file__).resolve().parents[1] / "docs" / "theory.md"
NUMPY = {
    "log": np.log, "sqrt": np.sqrt, "tanh": np.tanh, "where": np.where, "minimum": np.minimum,
    "maximum": np.maximum, "clip": np.clip, "S": expit, "max": np.max, "min": min, "eigh": np.linalg.eigh,
    "eigvalsh": np.linalg.eigvalsh, "array": np.array,
}  # fmt: skip


def blocks() -> dict[str, str]:
    text = DOC.read_text()
    found = re.findall(r"```python\n# check: (\w+)[^\n]*\n(.*?)```", text, flags=re.S)
    return dict(found)


def run(name: str, **names: Any) -> dict[str, Any]:
    ns = {**NUMPY, **names}
    exec(blocks()[name], ns)  # the page's own formula, as written there
    return ns


def test_every_check_block_is_tested() -> None:
    assert set(blocks()) == set(CHECKS), "a '# check:' block of docs/theory.md without a test here, or the reverse"


def check_transform() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        a, A = np.sort(rng.uniform(-5, 5, 2))
        tr = pb.BarrierTransform([a], [A])
        z = a + (A - a) * rng.uniform(0.01, 0.99, 1)
        ns = run("transform", z=z, a=a, A=A, mu=tr.mu, y=tr.forward(z))
        np.testing.assert_allclose(ns["B"], tr.forward(z), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(ns["B_inv"], z, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(ns["J"], tr.dinverse_at(z), rtol=1e-12)
        np.testing.assert_allclose(ns["J"], tr.dinverse(tr.forward(z)), rtol=1e-9)
        np.testing.assert_allclose(ns["rho"], tr.curvature_at(z), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(ns["dB"], tr.dforward(z), rtol=1e-12)


def _inside(bounds: pb.JointBounds, rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    q, q_d = (bounds.q_lower + (bounds.q_upper - bounds.q_lower) * rng.uniform(0.1, 0.9, n) for _ in range(2))
    dq, dq_d = (bounds.dq_lower + (bounds.dq_upper - bounds.dq_lower) * rng.uniform(0.1, 0.9, n) for _ in range(2))
    return q, dq, q_d, dq_d, rng.standard_normal(n)


def _terms(ctrl: pb.Controller, x: tuple[np.ndarray, ...]) -> np.ndarray:
    ctrl.law(*x)
    return ctrl._out


def check_slotine_li() -> None:
    robot = load_robot("panda")
    ctrl = pb.make_controller("slotine_li", robot, lam=np.linspace(1, 3, robot.nv))
    x = _inside(ctrl.bounds, np.random.default_rng(1), robot.nv)
    out = _terms(ctrl, x)
    ns = run("slotine_li", **dict(zip(("q", "dq", "q_d", "dq_d", "ddq_d"), x, strict=True)), Lam=ctrl.lam, K_D=ctrl.kd)
    for key, row in (("dq_r", DQ_R), ("ddq_r", DDQ_R), ("tau_fb", FB), ("w", W)):
        np.testing.assert_allclose(out[row], ns[key], rtol=1e-13, atol=1e-13, err_msg=key)


def check_paper() -> None:
    robot = load_robot("two_link")
    b = seed.bounds(robot.joint_names)
    ctrl = pb.make_controller("paper", robot, b, kd=3.0, lam=2.5)
    pos, vel = b.position, b.velocity
    for k in range(5):
        x = _inside(b, np.random.default_rng(k), robot.nv)
        out = _terms(ctrl, x)
        ns = run(
            "paper", **dict(zip(("q", "dq", "q_d", "dq_d", "ddq_d"), x, strict=True)), Lam=ctrl.lam, beta=ctrl.kd,
            B1=pos.forward, B2=vel.forward, dB1=pos.dforward, dB2=vel.dforward,
        )  # fmt: skip
        for key, row in (("dq_r", DQ_R), ("ddq_r", DDQ_R), ("tau_fb", FB), ("w", W)):
            np.testing.assert_allclose(out[row], ns[key], rtol=1e-12, atol=1e-12, err_msg=key)


def _barrier(robot: pb.Robot) -> pb.BarrierLaw:
    return pb.BarrierLaw(robot, pb.JointBounds.from_robot(robot, margin=0.05))


def check_barrier_reference() -> None:
    robot = load_robot("panda")
    law = _barrier(robot)
    b = law.bounds
    rng = np.random.default_rng(2)
    for _ in range(20):
        x = _inside(b, rng, robot.nv)
        dq_r, _ = law.reference(*x)
        q, dq, q_d, dq_d, ddq_d = x
        ns = run(
            "barrier_reference", q=q, dq=dq, q_d=q_d, dq_d=dq_d, ddq_d=ddq_d, a=b.q_lower, A=b.q_upper,
            B=b.position.forward, Lam=law.lam, m_v=law.velocity_margin, Delta_2=b.dq_upper, delta_2=b.dq_lower,
            a_b=law.a_brake, A_m=law.q_hi, a_m=law.q_lo, nu=law.nu,
        )  # fmt: skip
        np.testing.assert_allclose(dq_r, ns["dq_r"], rtol=1e-11, atol=1e-12)


def check_barrier_torque() -> None:
    robot = load_robot("ur5")
    law = _barrier(robot)
    b, rng = law.bounds, np.random.default_rng(3)
    law.d_hat = 0.01 * law.effort * rng.uniform(-1, 1, robot.nv)
    for i in range(20):
        x = _inside(b, rng, robot.nv)
        if i % 2:  # a tracking regime too, where the acceleration is not scaled (eta = 1)
            x = (np.clip(x[2] + 1e-3, b.q_lower, b.q_upper), x[3] + 1e-3, *x[2:4], 0.1 * x[4])
        theta = robot.theta * rng.uniform(0.9, 1.1, robot.n_parameters)
        tau, _ = law.compute(*x, theta_hat=theta)
        dq_r, ddq_r = law.reference(*x)
        q, dq = x[0], x[1]
        ns = run(
            "barrier_torque", q=q, dq=dq, dq_r=dq_r, ddq_r=ddq_r, theta=theta, d_hat=law.d_hat,
            Y=robot.regressor(q, dq, dq_r, ddq_r), M=robot.mass_matrix(q), eta=law.scale,
            kappa=law.kappa, T=law.control_period, omega=law.omega, J_c=law.J_c, Kv_c=law.Kv_c,
            J=b.position.dinverse_at(q), Kv=b.velocity.dinverse_at(dq),
        )  # fmt: skip
        assert ns["k"] == pytest.approx(law.damping_rate(q, dq), rel=1e-12)
        np.testing.assert_allclose(tau, ns["tau"], rtol=1e-10, atol=1e-9 * np.max(np.abs(tau)))


def check_adaptation() -> None:
    robot = load_robot("panda")
    ctrl = pb.make_controller("slotine_li", robot, gamma=3.0)  # with the consistency step, the default (§5.1)
    rng = np.random.default_rng(4)
    for _ in range(5):
        x = _inside(ctrl.bounds, rng, robot.nv)
        theta = ctrl.theta_hat.copy()
        terms = ctrl.law(*x)
        _, rate = ctrl.compute(*x)
        ctrl.step(*x, 2e-3)
        cons, lo, up = ctrl.consistency, ctrl.box.lower, ctrl.box.upper
        ns = run(
            "adaptation", theta=theta, T=2e-3, Gamma=ctrl.gamma, Y=terms.Y, w=terms.adapt_signal, lower=lo, upper=up,
            consistent=lambda th, lo=lo, up=up, g=ctrl.gamma, cons=cons: (keep_consistent(th, lo, up, g, cons), th)[1],  # check_consistency
        )  # fmt: skip
        np.testing.assert_allclose(ctrl.theta_hat, ns["theta_next"], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(rate, ns["theta_rate"], rtol=1e-10, atol=1e-15)


def check_consistency() -> None:
    """The page's step against the compiled one, on estimates of the Panda (with a box wide enough that bodies leave
    the consistent set) and of random rigid bodies with a massless one (test_consistency's)."""
    from test_consistency import projected, pseudo, rigid_body

    rng = np.random.default_rng(8)
    for k in range(30):
        theta0 = (
            load_robot("panda").theta
            if k < 10
            else np.concatenate([np.zeros(10)] + [rigid_body(rng) for _ in range(3)])
        )
        cons, box = consistency_of(theta0), ParameterBox.around(theta0)
        theta = np.clip(theta0 + rng.normal(size=theta0.size) * (0.1 + np.abs(theta0)), box.lower, box.upper)
        gamma = np.exp(rng.uniform(-8, 2, theta.size))
        ns = run("consistency", theta=theta, eps=cons.eps, tol=cons.tol, aim=cons.aim, lower=box.lower, upper=box.upper,
                 gamma=gamma, theta0=theta0, pseudo=pseudo, cuts=CUTS, eye=np.eye, projected=projected)  # fmt: skip
        mine = theta.copy()
        keep_consistent(mine, box.lower, box.upper, gamma, cons)
        np.testing.assert_allclose(mine, ns["theta"], rtol=1e-9, atol=1e-12)


CHECKS = {
    "transform": check_transform,
    "slotine_li": check_slotine_li,
    "paper": check_paper,
    "barrier_reference": check_barrier_reference,
    "barrier_torque": check_barrier_torque,
    "adaptation": check_adaptation,
    "consistency": check_consistency,
}


@pytest.mark.parametrize("name", sorted(CHECKS))
def test_documented_formula_matches_the_code(name: str) -> None:
    CHECKS[name]()


def test_a_wrong_formula_in_the_page_fails(monkeypatch: pytest.MonkeyPatch) -> None:
    """The check has teeth: the stale barrier-law formula (feedback scaled, not the acceleration) fails."""
    stale = dict(blocks())
    stale["barrier_torque"] = stale["barrier_torque"].replace(
        "tau = tau_h + eta * tau_a", "tau = Y @ theta + d_hat - eta * k * (M @ s)"
    )
    monkeypatch.setattr(__import__(__name__), "blocks", lambda: stale)
    with pytest.raises(AssertionError):
        check_barrier_torque()
