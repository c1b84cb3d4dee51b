"""Every registered law against its plain numpy restatement (tests/reference_laws.py), and the
machinery every law shares. Parametrised over CONTROLLERS: a new law file is tested here by
being defined."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import load_robot
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reference_laws import REFERENCES, ReferenceStep

import pinbarrier as pb
from pinbarrier import kernels
from pinbarrier.controllers import CONTROLLERS, make_controller
from pinbarrier.plant import RigidBodyPlant
from pinbarrier.simulation import record_state

ROBOTS = ("two_link", "ur5", "panda")
LAWS = tuple(CONTROLLERS)
RTOL = 1e-12
RTOL_QP = 1e-6
"""cbf_qp: OSQP (tolerance 1e-5) maps nominal torques equal to 1e-16 to filtered ones equal to ~1e-12 (measured
2.3e-12 on a Panda state), and up to 2.6e-7 on UR5 along the path of the consistency-kept estimate (its estimate
equal to 8e-16; the law and the reference share one solver, so each warm-starts from the other's last solution);
the nominal torque itself is held to RTOL like every law."""


def _rtol(law: str) -> float:
    return RTOL_QP if law == "cbf_qp" else RTOL


def _bounds(robot: pb.Robot) -> pb.JointBounds:
    return pb.JointBounds.from_robot(robot, margin=0.05)


def _state(bounds: pb.JointBounds, rng: np.random.Generator, reach: float = 0.98) -> tuple[np.ndarray, ...]:
    """Random (q, dq, q_d, dq_d, ddq_d) strictly inside the bounds; ``reach`` of each range is used."""
    lo = np.where(np.isfinite(bounds.q_lower), bounds.q_lower, -np.pi)
    up = np.where(np.isfinite(bounds.q_upper), bounds.q_upper, np.pi)
    mid, half = 0.5 * (lo + up), 0.5 * reach * (up - lo)
    vmid, vhalf = 0.5 * (bounds.dq_lower + bounds.dq_upper), 0.5 * reach * (bounds.dq_upper - bounds.dq_lower)
    n = bounds.nv
    q, q_d = (mid + half * rng.uniform(-1, 1, n) for _ in range(2))
    dq, dq_d = (vmid + vhalf * rng.uniform(-1, 1, n) for _ in range(2))
    return q, dq, q_d, dq_d, 5.0 * rng.standard_normal(n)


def _near_state(bounds: pb.JointBounds, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """A state close to a slow desired one: a tracking regime, where the barrier law's torque fits
    the effort limits and its estimates adapt (far-off states mostly exercise the torque scaling)."""
    q, dq, q_d, dq_d, ddq_d = _state(bounds, rng, reach=0.9)
    dq_d = 0.2 * dq_d
    q = np.clip(q_d + 0.01 * rng.standard_normal(bounds.nv), bounds.q_lower + 1e-3, bounds.q_upper - 1e-3)
    dq = dq_d + 0.02 * rng.standard_normal(bounds.nv)
    return q, dq, q_d, dq_d, 0.2 * ddq_d


def _pair(law: str, robot: pb.Robot, bounds: pb.JointBounds | None = None, **gains: object):  # type: ignore[no-untyped-def]
    """The law and its numpy restatement, on two identical, independent controllers."""
    bounds = _bounds(robot) if bounds is None else bounds
    return make_controller(law, robot, bounds, **gains), ReferenceStep(make_controller(law, robot, bounds, **gains))


def _close(a: np.ndarray, b: np.ndarray) -> float:
    """Largest error relative to the largest entry of ``a``."""
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(a)), 1e-300))


def test_every_registered_law_has_a_reference() -> None:
    missing = set(CONTROLLERS) - set(REFERENCES)
    assert not missing, f"add a numpy restatement of {sorted(missing)} to tests/reference_laws.py"


@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("law", LAWS)
def test_same_torque_and_estimate_over_many_steps(law: str, name: str) -> None:
    robot = load_robot(name)
    ctrl, ref = _pair(law, robot, gamma=5.0)  # a large gain, so the estimate moves visibly
    if law == "certified":  # random states do not follow each other: no Lemma 7 chaining
        ctrl.chain_samples = False  # type: ignore[attr-defined]
    rng = np.random.default_rng(7)
    theta0 = ctrl.theta_hat.copy()
    scales = set()
    for i in range(40):
        x = _state(ctrl.bounds, rng) if i % 3 == 0 else _near_state(ctrl.bounds, rng)
        assert _close(ref.step(*x, 1e-3), ctrl.step(*x, 1e-3)) < _rtol(law)
        assert _close(ref.theta_hat, ctrl.theta_hat) < RTOL
        if law == "barrier":
            assert _close(ref.d_hat, ctrl.d_hat) < RTOL or not ref.d_hat.any()
            assert ref.scale == pytest.approx(ctrl.scale, rel=RTOL)
            scales.add(ctrl.scale < 1.0)
    if law == "certified":  # random states: the layer overrides the command (and freezes learning) at each
        assert ctrl.filtered_samples > 0
    elif ctrl.adapt:  # a law that never adapts (del_prete) must keep its nominal estimate
        assert not np.allclose(ctrl.theta_hat, theta0), "the estimate must have moved for the comparison to mean much"
    else:
        np.testing.assert_array_equal(ctrl.theta_hat, theta0)
    if law == "barrier":
        assert scales == {True, False}, "both the scaled and the unscaled branch must be exercised"


@pytest.mark.parametrize("law", LAWS)
def test_every_law_includes_the_armature(law: str) -> None:
    """Rotor inertia has no column in the regressor (theory §3): every law adds :math:`D\\ddot q_r`, so with the
    true parameters and no tracking error Slotine–Li's torque is Pinocchio's inverse dynamics, armature included;
    and every law still equals its restatement on an arm with armature."""
    robot = load_robot("ur5").with_armature(np.linspace(0.02, 0.12, 6))
    ctrl, ref = _pair(law, robot, gamma=5.0)
    if law == "certified":
        ctrl.chain_samples = False  # type: ignore[attr-defined]
    rng = np.random.default_rng(3)
    for _ in range(8):
        x = _near_state(ctrl.bounds, rng)
        assert _close(ref.step(*x, 1e-3), ctrl.step(*x, 1e-3)) < _rtol(law)
    if law == "slotine_li":
        q, dq, _, _, ddq = _near_state(ctrl.bounds, rng)
        ctrl.theta_hat = robot.theta
        tau = ctrl.step(q, dq, q, dq, ddq, 1e-3)
        np.testing.assert_allclose(tau, robot.inverse_dynamics(q, dq, ddq), rtol=1e-10, atol=1e-10)
        assert np.abs(robot.model.armature * ddq).max() > 1e-3  # the term the test is about is not negligible


@pytest.mark.parametrize("law", LAWS)
def test_compute_is_the_continuous_form(law: str, panda: pb.Robot) -> None:
    ctrl, ref = _pair(law, panda, gamma=3.0)
    rng = np.random.default_rng(17)
    for _ in range(10):
        x = _near_state(ctrl.bounds, rng)
        theta = ctrl.theta_hat * rng.uniform(0.9, 1.1, ctrl.theta_hat.shape)
        tau, rate = ctrl.compute(*x, theta_hat=theta)
        tau_ref, rate_ref = ref.compute(*x, theta)
        assert _close(tau_ref, tau) < _rtol(law)
        assert np.max(np.abs(rate - rate_ref)) <= RTOL * max(np.max(np.abs(rate_ref)), 1e-300) * 10


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**32 - 1), law=st.sampled_from(LAWS), name=st.sampled_from(ROBOTS))
def test_one_step_equivalence_property(seed: int, law: str, name: str) -> None:
    """Any state inside the bounds (up to 99.9 % of each range), any robot, any law."""
    robot = load_robot(name)
    ctrl, ref = _pair(law, robot, gamma=2.0)
    x = _state(ctrl.bounds, np.random.default_rng(seed), reach=0.999)
    dt = 10 ** np.random.default_rng(seed + 1).uniform(-4, -2)
    assert _close(ref.step(*x, dt), ctrl.step(*x, dt)) < _rtol(law)
    assert _close(ref.theta_hat, ctrl.theta_hat) < RTOL


@pytest.mark.parametrize("law", LAWS)
def test_continuous_joints_use_the_configuration(law: str) -> None:
    """nq != nv: joint coordinates become Pinocchio's (cos, sin) as in Robot.regressor."""
    robot = load_robot("double_pendulum_continuous")
    assert robot.nq != robot.nv
    n = robot.nv
    bounds = pb.JointBounds(np.full(n, -np.inf), np.full(n, np.inf), -np.ones(n), np.ones(n))
    ctrl, ref = _pair(law, robot, bounds)
    rng = np.random.default_rng(3)
    for _ in range(10):
        x = (rng.uniform(-6, 6, n), rng.uniform(-0.9, 0.9, n), rng.uniform(-6, 6, n), rng.uniform(-0.9, 0.9, n))
        x = (*x, rng.standard_normal(n))
        assert _close(ref.step(*x, 1e-3), ctrl.step(*x, 1e-3)) < _rtol(law)
        assert _close(ref.theta_hat, ctrl.theta_hat) < RTOL


@pytest.mark.parametrize("law", LAWS)
def test_frozen_estimate_and_changing_period(law: str, panda: pb.Robot) -> None:
    ctrl, ref = _pair(law, panda, adapt=False)
    rng = np.random.default_rng(11)
    for dt in (1e-3, 2e-3, 1e-3, 5e-4):
        x = _state(ctrl.bounds, rng)
        assert _close(ref.step(*x, dt), ctrl.step(*x, dt)) < _rtol(law)
    np.testing.assert_array_equal(ctrl.theta_hat, ctrl.theta0)
    ctrl, ref = _pair(law, panda, gamma=3.0)
    for dt in (1e-3, 2e-3, 1e-3, 5e-4):  # the cached T·Γ must follow dt
        x = _state(ctrl.bounds, rng)
        ref.step(*x, dt)
        ctrl.step(*x, dt)
        assert _close(ref.theta_hat, ctrl.theta_hat) < RTOL


@pytest.mark.parametrize("law", LAWS)
def test_bad_inputs_raise_and_leave_the_estimate(law: str, two_link: pb.Robot) -> None:
    ctrl, ref = _pair(law, two_link)
    x = list(_state(ctrl.bounds, np.random.default_rng(5)))
    theta = ctrl.theta_hat.copy()
    nan = list(x)
    nan[1] = np.array([0.1, np.nan])
    with pytest.raises(pb.NonFiniteError, match="dq"):
        ctrl.step(*nan, 1e-3)
    wrong = list(x)
    wrong[0] = np.zeros(1)  # would broadcast silently in numpy
    with pytest.raises(pb.ShapeError):
        ctrl.step(*wrong, 1e-3)
    for dt in (-1e-3, 0.0, float("nan"), float("inf"), "1e-3"):
        with pytest.raises(pb.ConfigError, match="dt"):
            ctrl.step(*x, dt)
    np.testing.assert_array_equal(ctrl.theta_hat, theta)  # untouched by a failed step
    # Lists, ints and strided views are converted (same numbers)
    assert _close(ref.step(*x, 1e-3), ctrl.step(*[v.tolist() for v in x], 1e-3)) < _rtol(law)
    wide = np.repeat(x[1], 2)[::2]
    assert _close(ref.step(x[0], wide, *x[2:], 1e-3), ctrl.step(x[0], wide, *x[2:], 1e-3)) < _rtol(law)


def test_paper_outside_its_interval_names_the_joint(two_link: pb.Robot) -> None:
    ctrl = make_controller("paper", two_link, _bounds(two_link))
    q, dq, q_d, dq_d, ddq_d = _state(ctrl.bounds, np.random.default_rng(5))
    q = q.copy()
    q[1] = ctrl.bounds.q_upper[1] + 0.01
    with pytest.raises(pb.NonFiniteError, match=r"joint2' position .* is outside"):
        ctrl.step(q, dq, q_d, dq_d, ddq_d, 1e-3)


def test_a_new_law_is_registered_by_being_defined(two_link: pb.Robot) -> None:
    """One class with a name and a kernel: make_controller, track and the campaign see it."""
    from pinbarrier import campaign
    from pinbarrier.controllers.slotine_li import SlotineLi

    class Halved(SlotineLi):
        name = "test_halved"

        def _command(self, Y, theta, aux, qc):  # type: ignore[no-untyped-def]
            tau, finite = super()._command(Y, theta, aux, qc)
            return 0.5 * tau, finite

    try:
        assert CONTROLLERS["test_halved"] is Halved
        full = make_controller("slotine_li", two_link)
        half = make_controller("test_halved", two_link)
        x = _state(full.bounds, np.random.default_rng(1))
        np.testing.assert_allclose(half.step(*x, 1e-3), 0.5 * full.step(*x, 1e-3), rtol=1e-13)
        assert pb.track(two_link, duration=0.01, controller="test_halved").controller == "test_halved"
        assert "test_halved" in (*CONTROLLERS, *campaign.VARIANTS)
    finally:
        del CONTROLLERS["test_halved"]


def test_two_laws_with_one_name_are_refused() -> None:
    from pinbarrier.controllers.slotine_li import SlotineLi

    with pytest.raises(pb.ConfigError, match="two laws are called 'slotine_li'"):

        class Other(SlotineLi):
            name = "slotine_li"


@pytest.mark.skipif(not kernels.COMPILED, reason="numba not installed: the kernels already run as plain Python")
@pytest.mark.parametrize("law", [law for law in LAWS if law != "cbf_qp"])
def test_plain_python_kernels_give_the_same_step(law: str, panda: pb.Robot) -> None:
    """The kernels' uncompiled form (what runs without numba) is the same law."""
    ctrl, _ = _pair(law, panda, gamma=2.0)
    compiled = type(ctrl).terms
    plain = compiled.py_func
    rng = np.random.default_rng(21)
    P = ctrl.parameters()
    for i in range(10):
        x = _state(ctrl.bounds, rng) if i % 2 else _near_state(ctrl.bounds, rng)
        a, b = np.zeros((6, panda.nv)), np.zeros((6, panda.nv))
        ra, rb = compiled(*x, P, a), plain(*x, P, b)
        assert ra == pytest.approx(rb, rel=1e-14)
        np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-300)


def _textbook_rk4(robot: pb.Robot, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, h: float) -> tuple:
    fd = robot.forward_dynamics
    a1 = fd(q, dq, tau)
    q2, v2 = q + 0.5 * h * dq, dq + 0.5 * h * a1
    a2 = fd(q2, v2, tau)
    q3, v3 = q + 0.5 * h * v2, dq + 0.5 * h * a2
    a3 = fd(q3, v3, tau)
    q4, v4 = q + h * v3, dq + h * a3
    a4 = fd(q4, v4, tau)
    return q + h / 6 * (dq + 2 * v2 + 2 * v3 + v4), dq + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)


@pytest.mark.parametrize("name", [*ROBOTS, "double_pendulum_continuous"])
def test_buffered_rk4_plant_is_the_textbook_formula_to_the_bit(name: str) -> None:
    robot = load_robot(name)
    plant = RigidBodyPlant(robot.copy())
    rng = np.random.default_rng(2)
    for _ in range(5):
        q, dq, tau = rng.uniform(-1, 1, robot.nv), rng.uniform(-1, 1, robot.nv), rng.uniform(-5, 5, robot.nv)
        q_next, dq_next = plant.step(q, dq, tau, 5e-4)
        q_ref, dq_ref = _textbook_rk4(robot, q, dq, tau, 5e-4)
        np.testing.assert_array_equal(q_next, q_ref)
        np.testing.assert_array_equal(dq_next, dq_ref)
        again = plant.step(q, dq, tau, 5e-4)  # buffers reused: earlier results must not change
        np.testing.assert_array_equal(q_next, again[0])
        np.testing.assert_array_equal(dq_next, again[1])


def test_fine_margins_are_the_worst_over_every_substep(two_link: pb.Robot) -> None:
    """The loop keeps extremes of q and dq instead of margins; the result is the margins' minimum."""
    bounds = _bounds(two_link)
    run = pb.simulate(
        make_controller("slotine_li", two_link, bounds),
        two_link,
        pb.SumOfSines.within(bounds, 0.7),
        duration=0.2,
        substeps=1,
    )
    sampled = np.array(bounds.margins(run.q, run.dq)).min(axis=1)
    assert (run.fine_margins <= sampled + 1e-15).all()
    assert np.all(sampled - run.fine_margins < 0.05)  # substeps add one sample each: close to the samples


def test_record_state_keeps_extremes_and_refuses_non_finite() -> None:
    rng = np.random.default_rng(8)
    states = [(rng.standard_normal(4), rng.standard_normal(4)) for _ in range(20)]
    ext = np.array([np.full(4, np.inf), np.full(4, -np.inf)] * 2)
    for q, dq in states:
        assert record_state(q, dq, ext)
    qs, dqs = np.array([s[0] for s in states]), np.array([s[1] for s in states])
    np.testing.assert_array_equal(ext, [qs.min(0), qs.max(0), dqs.min(0), dqs.max(0)])
    before = ext.copy()
    for bad in (np.nan, np.inf, -np.inf):
        q = np.full(4, 100.0)
        q[2] = bad
        assert not record_state(q, np.zeros(4), ext)
        assert not record_state(np.zeros(4), q, ext)
    np.testing.assert_array_equal(ext, before)  # nothing recorded from a non-finite state


@pytest.mark.parametrize(
    "gains",
    [
        {"observer": 0.0},
        {"nu": 0.5, "kappa": 1.5, "brake": 1.0, "velocity_margin": 0.2, "position_margin": 0.05},
        {"min_scale": 0.9, "disturbance_box": 0.01, "control_period": 2e-3},
    ],
)
def test_barrier_options(gains: dict, ur5: pb.Robot) -> None:
    """The barrier law's own options reach its kernels (observer off, knee, cap, margins, scale floor)."""
    ctrl, ref = _pair("barrier", ur5, gamma=3.0, **gains)
    rng = np.random.default_rng(13)
    for i in range(30):
        x = _state(ctrl.bounds, rng) if i % 3 == 0 else _near_state(ctrl.bounds, rng)
        assert _close(ref.step(*x, 1e-3), ctrl.step(*x, 1e-3)) < RTOL
        assert _close(ref.theta_hat, ctrl.theta_hat) < RTOL
        assert np.max(np.abs(ref.d_hat - ctrl.d_hat)) <= RTOL * max(np.max(np.abs(ref.d_hat)), 1e-300)
        assert ref.scale == pytest.approx(ctrl.scale, rel=RTOL)


@pytest.mark.parametrize("law", LAWS)
def test_kernels_are_ready_when_the_law_is_built(law: str, two_link: pb.Robot) -> None:
    """Compiled (or loaded from the cache) at construction, never at the first sample of a loop; the
    warm-up leaves the estimate and the law's state as they were."""
    ctrl = make_controller(law, two_link)
    if kernels.COMPILED:
        assert type(ctrl).terms.signatures and kernels.torque.signatures and kernels.adapt.signatures
    np.testing.assert_array_equal(ctrl.theta_hat, ctrl.theta0)
    assert getattr(ctrl, "scale", 1.0) == 1.0 and not np.any(getattr(ctrl, "d_hat", 0.0))


def test_plant_kernels_are_ready_when_the_plant_is_built(two_link: pb.Robot) -> None:
    """A plant node's first step must not stall on numba (measured: a 60-sample watchdog trip at a
    ROS plant node's start when the RK4 kernels compiled at the first step)."""
    from pinbarrier import plant

    RigidBodyPlant(two_link.copy())
    if kernels.COMPILED:
        assert plant.rk4_first.signatures and plant.rk4_stage.signatures and plant.rk4_final.signatures


def test_numba_cache_is_one_folder_per_source_of_the_compiled_modules(
    monkeypatch: pytest.MonkeyPatch, tmp_path
) -> None:  # type: ignore[no-untyped-def]
    """numba's per-file cache misses a change to a kernel another file's cached kernel compiled in (kernels._cache_dir);
    the project keys one folder by the source of every module with compiled code, and leaves NUMBA_CACHE_DIR alone."""
    import numba.core.config

    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    folder = kernels._cache_dir()
    assert folder is not None and folder.startswith(str(tmp_path / "pinbarrier" / "numba"))
    assert len(folder.rsplit("/", 1)[1]) == 16 and folder == kernels._cache_dir()  # the same source, the same folder
    assert numba.core.config.CACHE_DIR.rsplit("/", 1)[1] == folder.rsplit("/", 1)[1]  # what this process uses
    monkeypatch.setenv("NUMBA_CACHE_DIR", "/somewhere")
    assert kernels._cache_dir() is None
