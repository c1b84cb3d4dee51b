"""The seed scenario (pinbarrier.seed): parameter map, eq. (46)-(48), the reproduction's conclusions, figures."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import pinbarrier as pb
from pinbarrier import seed
from pinbarrier.seed_figures import FIGURES, write_seed_figures

ROOT = Path(__file__).resolve().parent.parent
angles = st.floats(-7.0, 7.0, allow_nan=False)
speeds = st.floats(-10.0, 10.0, allow_nan=False)


@pytest.fixture(scope="module")
def arm() -> pb.Robot:
    return seed.robot()


def _two_link():  # type: ignore[no-untyped-def]
    """examples/two_link.py as a module (examples/ is not a package)."""
    import importlib.util

    if "examples_two_link" not in sys.modules:
        spec = importlib.util.spec_from_file_location("examples_two_link", ROOT / "examples" / "two_link.py")
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        sys.modules["examples_two_link"] = module
    return sys.modules["examples_two_link"]


@pytest.fixture(scope="module")
def scenario_runs() -> dict[str, pb.TrackingResult]:
    """The default seed scenario (rest_offset, θ̂(0) = θ/2, Γ as gain 30) in the 1 kHz loop, 10 s."""
    run = _two_link().run
    return {law: run(law, "sampled") for law in ("paper", "barrier", "slotine_li")}


# ---------------------------------------------------------------- parameters and eq. (46)
@settings(max_examples=40, deadline=None)
@given(q1=angles, q2=angles, dq1=speeds, dq2=speeds)
def test_parameter_map_reproduces_eq46_on_bundled_urdf(
    arm: pb.Robot, q1: float, q2: float, dq1: float, dq2: float
) -> None:
    q, dq = np.array([q1, q2]), np.array([dq1, dq2])
    M, C, G = seed.eq46(seed.seed_parameters(arm.theta), q, dq, g=-arm.model.gravity.linear[2])
    np.testing.assert_allclose(arm.mass_matrix(q), M, atol=1e-12)
    np.testing.assert_allclose(arm.coriolis_matrix(q, dq), C, atol=1e-11)
    np.testing.assert_allclose(arm.gravity(q), G, atol=1e-11)


@settings(max_examples=20, deadline=None)
@given(
    scale=st.lists(st.floats(0.3, 3.0), min_size=6, max_size=6),
    q=st.tuples(angles, angles),
    dq=st.tuples(speeds, speeds),
)
def test_parameter_map_holds_for_other_planar_parameters(
    arm: pb.Robot, scale: list[float], q: tuple[float, float], dq: tuple[float, float]
) -> None:
    """Any θ with mc_z = 0 (m, mc_x, I_yy of both bodies varied) still has eq. (46)'s structure."""
    theta = arm.theta.copy()
    for body in range(2):
        for k, idx in enumerate((0, 1, 6)):  # m, mc_x, I_yy
            theta[10 * body + idx] *= scale[3 * body + k]
    other = arm.with_parameters(theta)
    M, C, G = seed.eq46(seed.seed_parameters(theta), q, dq)
    np.testing.assert_allclose(other.mass_matrix(q), M, atol=1e-11)
    np.testing.assert_allclose(other.coriolis_matrix(q, dq), C, atol=1e-10)
    np.testing.assert_allclose(other.gravity(q), G, atol=1e-10)


def test_bundled_urdf_gives_eq47_except_theta1(arm: pb.Robot) -> None:
    v = seed.seed_parameters(arm.theta)
    np.testing.assert_allclose(v[1:], seed.THETA_PRINTED[1:], atol=1e-12)
    assert v[0] == pytest.approx(0.697, abs=1e-12)
    assert seed.is_physical(v)
    assert not seed.is_physical(seed.THETA_PRINTED)  # 0.217 * (0.325 - 0.217) < 0.240**2
    # with the printed θ, M(q) of eq. (46) is indefinite for |cos q2| > 0.64
    M, _, _ = seed.eq46(seed.THETA_PRINTED, [0.0, 0.0], [0.0, 0.0])
    assert np.linalg.eigvalsh(M).min() < 0


def test_seed_parameters_along_time_axis_and_shape_error() -> None:
    theta = np.random.default_rng(0).normal(size=(7, 20))
    np.testing.assert_allclose(seed.seed_parameters(theta)[3], seed.parameter_map() @ theta[3])
    with pytest.raises(pb.ShapeError):
        seed.seed_parameters(np.zeros(10))


def test_unknown_choices_raise_config_error(arm: pb.Robot) -> None:
    with pytest.raises(pb.ConfigError, match="initial state"):
        seed.initial_state("nowhere")
    with pytest.raises(pb.ConfigError, match="theta0"):
        seed.theta0(arm, "perfect")
    with pytest.raises(pb.ConfigError, match="Gamma"):
        seed.gamma("both")


def test_open_choices_are_consistent(arm: pb.Robot) -> None:
    box = seed.parameter_box(arm)
    assert box.contains(arm.theta)
    for name in seed.THETA0_FRACTIONS:
        assert box.contains(seed.theta0(arm, name))
    b = seed.bounds(arm.joint_names)
    for name in seed.INITIAL_STATES:
        q0, dq0 = seed.initial_state(name)
        b.check(q0, dq0, name)  # strictly inside, or raises
    q0, dq0 = seed.initial_state("desired")
    np.testing.assert_allclose(q0, [0.0, -7.0])
    np.testing.assert_allclose(dq0, [-10.0, 3.0])


# ---------------------------------------------------------------- eq. (48)
@settings(max_examples=50, deadline=None)
@given(t=st.floats(0.0, 20.0, allow_nan=False))
def test_seed_trajectory_derivatives_match_finite_differences(t: float) -> None:
    traj, h = pb.SeedTrajectory(), 1e-5
    q, dq, ddq = traj(t)
    qp, dqp, _ = traj(t + h)
    qm, dqm, _ = traj(t + 2 * h) if t < h else traj(t - h)
    if t < h:  # one-sided at the start (eq. 48 is defined for t >= 0)
        np.testing.assert_allclose(dq, (-3 * q + 4 * qp - qm) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(ddq, (-3 * dq + 4 * dqp - dqm) / (2 * h), atol=1e-5)
    else:
        np.testing.assert_allclose(dq, (qp - qm) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(ddq, (dqp - dqm) / (2 * h), atol=1e-5)
    s, c = np.sin(t), np.cos(t)
    np.testing.assert_allclose(q, [(-4 - 6 * np.exp(-2 * t)) * s, (-4 - 3 * np.exp(-t)) * c], atol=1e-14)


def test_desired_trajectory_hugs_the_bounds() -> None:
    """Why any overshoot crosses: eq. (48) comes within 0.1 rad / 0.03 rad/s of eq. (49)."""
    traj = pb.SeedTrajectory()
    ts = np.arange(0.0, 10.0, 1e-3)
    q = np.array([traj(t)[0] for t in ts])
    dq = np.array([traj(t)[1] for t in ts])
    b = seed.bounds()
    m = b.margins(q, dq)
    assert 0 < min(x.min() for x in m[:2]) < 0.1
    assert 0 < min(x.min() for x in m[2:]) < 0.03


# ---------------------------------------------------------------- the reproduction's conclusions
def test_barrier_run_stays_inside_and_converges(scenario_runs: dict[str, pb.TrackingResult]) -> None:
    c = seed.claim_numbers(scenario_runs["barrier"])
    assert c["completed"]
    assert c["worst_position_margin"] > 0
    assert c["worst_velocity_margin"] > 0
    # practical convergence: the 2.5 rad start error is down to centiradians (docs/reproduction.md has the number)
    assert max(c["rms_last"]) < 0.05
    assert np.isfinite(c["max_seed_parameter_error"]).all()


def test_no_barrier_run_crosses_a_position_bound(scenario_runs: dict[str, pb.TrackingResult]) -> None:
    c = seed.claim_numbers(scenario_runs["slotine_li"])
    assert c["completed"]
    assert c["worst_position_margin"] < 0
    assert min(c["q_margin_lower"][0], 0) == c["worst_position_margin"]  # joint 1, lower bound


def test_printed_law_fails_in_the_sampled_loop(scenario_runs: dict[str, pb.TrackingResult]) -> None:
    r = scenario_runs["paper"]
    assert not r.completed
    assert r.t[-1] < 1.0
    assert "non-finite" in r.message


def test_claim_numbers_window(scenario_runs: dict[str, pb.TrackingResult]) -> None:
    r = scenario_runs["barrier"]
    c = seed.claim_numbers(r, last=2.0)
    late = r.t >= r.t[-1] - 2.0
    np.testing.assert_allclose(c["rms_last"], np.sqrt(np.mean((r.q - r.q_des)[late] ** 2, axis=0)))
    vt = seed.seed_parameters(r.theta_hat) - seed.seed_parameters(r.theta_true)
    np.testing.assert_allclose(c["max_seed_parameter_error"], np.abs(vt).max(axis=0))


def test_eq33_reading_is_a_different_law(arm: pb.Robot) -> None:
    b = seed.bounds(arm.joint_names)
    kw = {"kd": seed.BETA, "lam": seed.LAMBDA, "gamma": 30.0, "box": seed.parameter_box(arm)}
    q, dq = np.array([1.0, -2.0]), np.array([3.0, -1.0])
    qd, dqd, ddqd = pb.SeedTrajectory()(0.5)
    t24 = pb.PaperLaw(arm, b, **kw).law(q, dq, qd, dqd, ddqd)
    t33 = seed.PaperLawEq33(arm, b, **kw).law(q, dq, qd, dqd, ddqd)
    J2 = b.velocity.dinverse_at(dq)
    # same r, K2 = B'(dq) = 1/J2 in (24)-(27) versus K2 = J2 in (33)
    np.testing.assert_allclose(t24.adapt_signal * J2, t33.adapt_signal / J2)
    with pytest.raises(pb.NonFiniteError, match="outside"):
        seed.PaperLawEq33(arm, b, **kw).law(np.array([4.2, 0.0]), dq, qd, dqd, ddqd)
    assert "paper_eq33" not in pb.CONTROLLERS  # a study variant, not a law the CLI offers


# ---------------------------------------------------------------- figures, headless
def test_figures_written_headless(tmp_path: Path, scenario_runs: dict[str, pb.TrackingResult]) -> None:
    paths = write_seed_figures(scenario_runs, tmp_path, suffix="_t")
    assert [p.name for p in paths] == [f"{n}_t.png" for n in FIGURES]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000


def test_example_script_runs_headless(tmp_path: Path) -> None:
    env = {**os.environ, "MPLBACKEND": "Agg"}
    doc = tmp_path / "doc.md"
    doc.write_text("# x\n<!-- seed-claims:start -->\nold\n<!-- seed-claims:end -->\ntail\n")
    cmd = [sys.executable, str(ROOT / "examples" / "two_link.py"), "--out", str(tmp_path), "--duration", "0.5"]
    subprocess.run([*cmd, "--write-docs", str(doc)], check=True, env=env, capture_output=True, timeout=120)
    claims = json.loads((tmp_path / "claims.json").read_text())["claims"]
    assert set(claims) == {"sampled/paper", "sampled/barrier", "sampled/slotine_li"}
    assert (tmp_path / "sampled_barrier.npz").exists() and (tmp_path / "fig2_joint_angles_sampled.png").exists()
    text = doc.read_text()
    assert "\nold\n" not in text and text.endswith("tail\n") and "| sampled | barrier |" in text


def test_seed_run_is_the_scenario_of_the_examples() -> None:
    """seed.run (what examples/two_link.py and seed_sampling.py call) is track() on eqs. (46)-(49)."""
    arm = seed.robot()
    q0, dq0 = seed.initial_state("desired")
    direct = pb.track(
        arm, seed.desired(), duration=0.05, controller="barrier", bounds=seed.bounds(arm.joint_names),
        gains=seed.gains(arm, "inverse"), theta0=seed.theta0(arm, "zero"), q0=q0, dq0=dq0,
    )  # fmt: skip
    via = seed.run("barrier", duration=0.05, start="desired", estimate="zero", gamma_reading="inverse")
    np.testing.assert_array_equal(direct.q, via.q)
    np.testing.assert_array_equal(direct.tau_cmd, via.tau_cmd)
