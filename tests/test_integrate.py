"""pinbarrier/integrate.py and the continuous-time runs built on it: a trial point outside the
domain rejects the step, only the solution reaching a bound ends the run."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

import pinbarrier as pb
from pinbarrier import seed
from pinbarrier.controllers.base import Controller
from pinbarrier.errors import ConfigError, NonFiniteError
from pinbarrier.integrate import integrate


def oscillator(t: float, x: np.ndarray) -> np.ndarray:
    return np.array([x[1], -x[0]])


def exact(t: np.ndarray) -> np.ndarray:
    return np.column_stack([np.cos(t), -np.sin(t)])


GRID = np.arange(0.0, 5.0, 0.01)


def test_matches_exact_solution_and_solve_ivp() -> None:
    sol = integrate(oscillator, (0.0, 5.0), [1.0, 0.0], GRID, max_step=0.05)
    assert sol.status == "completed" and sol.t_end == 5.0 and sol.n_domain_rejected == 0
    np.testing.assert_array_equal(sol.t, GRID)
    assert np.abs(sol.x - exact(GRID)).max() < 2e-7
    ref = solve_ivp(oscillator, (0.0, 5.0), [1.0, 0.0], t_eval=GRID, rtol=1e-7, atol=1e-9, max_step=0.05)
    assert np.abs(sol.x - ref.y.T).max() < 2e-7


@settings(max_examples=25, deadline=None)
@given(
    delta=st.floats(1e-5, 1e-2),
    component=st.integers(0, 1),
    sign=st.sampled_from([-1.0, 1.0]),
    t_hole=st.floats(0.0, 4.0),
)
def test_trial_domain_holes_never_change_the_solution(delta: float, component: int, sign: float, t_hole: float) -> None:
    """The RHS is undefined on the side of the exact solution at distance > delta, from t_hole on.
    Stages and rejected end points land there; the solution does not: same answer as without the hole."""
    holes = [0]

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        if t >= t_hole and sign * (x[component] - exact(np.array([t]))[0, component]) > delta:
            holes[0] += 1
            raise NonFiniteError("in the hole")
        return oscillator(t, x)

    free = integrate(oscillator, (0.0, 5.0), [1.0, 0.0], GRID, max_step=0.5)
    holed = integrate(rhs, (0.0, 5.0), [1.0, 0.0], GRID, max_step=0.5)
    assert holed.status == "completed" and len(holed.t) == len(GRID)
    assert holed.n_domain_rejected == holes[0]
    assert np.abs(holed.x - free.x).max() < 2e-6
    assert np.abs(holed.x - exact(GRID)).max() < 2e-6


def test_holes_are_hit_and_solve_ivp_dies_on_them() -> None:
    """The property above is not vacuous: with a 1e-4 hole trial points do land in it, and
    solve_ivp, which has no way to reject them, stops."""

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        if x[1] + np.sin(t) > 1e-4:
            raise NonFiniteError("in the hole")
        return oscillator(t, x)

    sol = integrate(rhs, (0.0, 5.0), [1.0, 0.0], GRID, max_step=0.5)
    assert sol.status == "completed" and sol.n_domain_rejected > 0
    assert np.abs(sol.x - exact(GRID)).max() < 2e-6
    with pytest.raises(NonFiniteError):
        solve_ivp(rhs, (0.0, 5.0), [1.0, 0.0], rtol=1e-7, atol=1e-9, max_step=0.5)


def test_event_located_on_the_dense_output() -> None:
    """x = cos t crosses 0.5 at t = pi/3, between output times."""
    grid = np.arange(0.0, 2.0, 0.1)
    sol = integrate(oscillator, (0.0, 2.0), [1.0, 0.0], grid, max_step=0.3, events=lambda t, x: [x[0] - 0.5])
    assert sol.status == "event" and sol.crossings[-1].index == 0
    assert sol.t_end == pytest.approx(np.pi / 3, abs=1e-7)
    assert sol.x_end[0] == pytest.approx(0.5, abs=1e-7)
    np.testing.assert_array_equal(sol.t, grid[grid < np.pi / 3])  # the samples before the event are kept
    free = integrate(oscillator, (0.0, 2.0), [1.0, 0.0], grid, max_step=0.3, events=lambda t, x: [x[0] - 0.5],
                     terminal=False)  # fmt: skip
    assert free.status == "completed" and len(free.crossings) == 1
    assert free.crossings[0].t == pytest.approx(np.pi / 3, abs=1e-7)


def test_domain_edge_ends_the_run_at_the_crossing() -> None:
    """An RHS undefined for x < 0.5 (x = cos t): the run ends where the solution reaches it."""

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        if x[0] <= 0.5:
            raise NonFiniteError("outside")
        return oscillator(t, x)

    grid = np.arange(0.0, 2.0, 0.01)
    sol = integrate(rhs, (0.0, 2.0), [1.0, 0.0], grid, max_step=0.1)
    assert sol.status == "domain" and isinstance(sol.error, NonFiniteError)
    assert sol.t_end == pytest.approx(np.pi / 3, abs=1e-7)
    assert len(sol.t) == np.count_nonzero(grid <= sol.t_end)


def test_bad_arguments() -> None:
    with pytest.raises(ConfigError, match="t_span"):
        integrate(oscillator, (1.0, 0.0), [1.0, 0.0], [])
    with pytest.raises(ConfigError, match="t_eval"):
        integrate(oscillator, (0.0, 1.0), [1.0, 0.0], [0.5, 0.2])
    with pytest.raises(ConfigError, match="terminal"):
        integrate(oscillator, (0.0, 1.0), [1.0, 0.0], [0.5], events=lambda t, x: x, terminal=[True])


# ---------------------------------------------------------------- continuous-time runs


class ZeroTorque(Controller, register=False):
    """No torque at all; ``strict`` makes it undefined outside the bounds like the printed law."""

    name = "zero"

    def __init__(self, *args: object, strict: bool = True, q1_min: float = -np.inf, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.strict, self.q1_min = strict, q1_min

    def parameters(self) -> np.ndarray:
        return np.zeros((self.robot.nv, 0))

    def terms(self, q, dq, q_d, dq_d, ddq_d, P, out):  # type: ignore[no-untyped-def]  # plain Python: a test law
        b = self.bounds
        if self.strict and not (b.position.contains(q).all() and b.velocity.contains(dq).all()):
            return np.nan  # outside the law's domain (the base raises NonFiniteError)
        if q[0] <= self.q1_min:
            return np.nan
        out[:] = 0.0
        return 0.0

    def _command(self, Y, theta, aux, qc):  # type: ignore[no-untyped-def]
        return np.zeros(self.robot.nv), True

    def _learns(self) -> bool:
        return False


def _rest(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return np.zeros(2), np.zeros(2), np.zeros(2)


@pytest.fixture(scope="module")
def falling() -> tuple[pb.Robot, pb.JointBounds, float]:
    """The 2-link arm released at rest, horizontal: joint 1 reaches q̇1 = -5 at t_star (solve_ivp event)."""
    robot = seed.robot()
    bounds = pb.JointBounds((-4.4, -7.1), (4.1, 4.2), (-5.0, -50.0), (4.2, 50.0), robot.joint_names)

    def f(t: float, x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[2:], robot.forward_dynamics(x[:2], x[2:], np.zeros(2))])

    def hit(t: float, x: np.ndarray) -> float:
        return x[2] + 5.0

    hit.terminal = True  # type: ignore[attr-defined]
    ref = solve_ivp(f, (0.0, 1.0), np.zeros(4), events=hit, rtol=1e-10, atol=1e-12, max_step=1e-3)
    assert ref.status == 1
    return robot, bounds, float(ref.t_events[0][0])


@pytest.mark.parametrize("strict", [True, False])
def test_run_that_truly_crosses(falling: tuple[pb.Robot, pb.JointBounds, float], strict: bool) -> None:
    robot, bounds, t_star = falling
    assert 0.05 < t_star < 0.2  # measured 0.0895 s
    ctrl = ZeroTorque(robot, bounds, kd=1.0, gamma=1.0, strict=strict)
    r = pb.simulate(ctrl, robot, _rest, duration=1.0, mode="continuous", q0=[0.0, 0.0], dq0=[0.0, 0.0])
    if strict:  # undefined past the bound: the run ends there, at the right time
        assert not r.completed and r.finite
        assert r.message.startswith("bound crossed at t = ")
        assert "'joint1' velocity" in r.message and "lower bound -5" in r.message
        t_stop = float(r.message.split("t = ")[1].split(" s")[0])
        assert t_stop == pytest.approx(t_star, abs=1e-6)
        assert r.t[-1] <= t_stop < r.t[-1] + 1e-3  # every sample before it is kept
        assert r.fine_margins[2, 0] == pytest.approx(0.0, abs=1e-6)
    else:  # defined past it: the run goes on, like the sampled loop, and the margin shows the crossing
        assert r.completed
        assert r.fine_margins[2, 0] < -1.0
        k = int(np.flatnonzero(r.dq[:, 0] <= -5.0)[0])
        assert r.t[k - 1] < t_star <= r.t[k]


def test_printed_law_grazes_the_bound_and_completes() -> None:
    """The seed scenario, printed law: q̇2 passes 0.022 rad/s below 4.93 at t ≈ 1.1 s and the run
    goes on (the 50 ms-restarted solve_ivp stopped it at t = 1.0-1.05 s on a trial point)."""
    robot = seed.robot()
    q0, dq0 = seed.initial_state("rest_offset")
    r = pb.track(robot, seed.desired(), duration=1.5, controller="paper", bounds=seed.bounds(robot.joint_names),
                 gains=seed.gains(robot, "gain"), theta0=seed.theta0(robot, "half"), q0=q0, dq0=dq0,
                 mode="continuous")  # fmt: skip
    assert r.completed, r.message
    s = r.summary()
    assert 0.0 < s["worst_velocity_margin"] < 0.05  # measured +0.022 (q̇2 upper)
    assert r.fine_margins[3, 1] == pytest.approx(s["worst_velocity_margin"])


def test_chunked_and_whole_run_integration_agree() -> None:
    """The printed law's closed loop over 0-1.2 s (through the graze) in one pass and restarted every
    50 ms from the previous end: the same solution to the tolerance. Tight error control (rtol 1e-9): at the
    default 1e-7 the two step sequences' errors, amplified by the graze, differ by 2e-5 to 1.4e-4 rad/s from one
    machine to another (the compiled kernels' rounding), which says nothing about the restart."""
    robot = seed.robot()
    b = seed.bounds(robot.joint_names)
    ctrl = pb.make_controller("paper", robot, b, theta0=seed.theta0(robot, "half"), **seed.gains(robot, "gain"))
    des = seed.desired()
    q0, dq0 = seed.initial_state("rest_offset")

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        tau, dth = ctrl.compute(x[:2], x[2:4], *des(t), theta_hat=x[4:])
        tau = np.clip(tau, -robot.effort_limit, robot.effort_limit)
        return np.concatenate([x[2:4], robot.forward_dynamics(x[:2], x[2:4], tau), dth])

    grid = np.arange(0.0, 1.2, 1e-3)
    x0 = np.concatenate([q0, dq0, ctrl.theta_hat])
    tol = dict(max_step=1e-3, rtol=1e-9, atol=1e-11)
    whole = integrate(rhs, (0.0, 1.2), x0, grid, **tol)
    assert whole.status == "completed"
    pieces, x = [], x0
    for start in range(0, len(grid), 50):
        inner = grid[start : start + 50]
        end = grid[start + 50] if start + 50 < len(grid) else 1.2
        sol = integrate(rhs, (inner[0], end), x, inner, **tol)
        assert sol.status == "completed"
        pieces.append(sol.x)
        x = sol.x_end
    chunked = np.vstack(pieces)
    assert chunked.shape == whole.x.shape
    # measured 3.0e-8 rad and 6.5e-7 rad/s (2026-12-24, AMD EPYC); a restart that lost any state would be off by
    # the step error of a cold start, orders above
    assert np.abs(chunked[:, :2] - whole.x[:, :2]).max() < 1e-6
    assert np.abs(chunked[:, 2:4] - whole.x[:, 2:4]).max() < 1e-5


def test_law_undefined_on_the_solution_inside_the_bounds(falling: tuple[pb.Robot, pb.JointBounds, float]) -> None:
    """A law whose domain ends inside the bounds (q1 > -0.2): the run ends where the solution meets
    that edge, reported as non-finite controller output, not as a bound crossing."""
    robot, bounds, _ = falling
    wide = pb.JointBounds(bounds.q_lower, bounds.q_upper, (-50.0, -50.0), (50.0, 50.0), robot.joint_names)
    ctrl = ZeroTorque(robot, wide, kd=1.0, gamma=1.0, q1_min=-0.2)
    r = pb.simulate(ctrl, robot, _rest, duration=1.0, mode="continuous", q0=[0.0, 0.0], dq0=[0.0, 0.0])
    assert not r.completed and not r.finite
    assert "non-finite controller output" in r.message and "every bound at least" in r.message
    assert not r.message.startswith("bound crossed")

    def f(t: float, x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[2:], robot.forward_dynamics(x[:2], x[2:], np.zeros(2))])

    def edge(t: float, x: np.ndarray) -> float:
        return x[0] + 0.2

    edge.terminal = True  # type: ignore[attr-defined]
    ref = solve_ivp(f, (0.0, 1.0), np.zeros(4), events=edge, rtol=1e-10, atol=1e-12, max_step=1e-3)
    t_stop = float(r.message.split("t = ")[1].split(" s")[0])
    assert t_stop == pytest.approx(float(ref.t_events[0][0]), abs=1e-6)


def test_step_budget_stops_a_stiff_run() -> None:
    """x' = -1e6 (x - cos t): explicit steps are stability-limited to ~3e-6, so 200 attempts cover < 1 ms."""
    sol = integrate(lambda t, x: -1e6 * (x - np.cos(t)), (0.0, 1.0), [1.0], np.arange(0.0, 1.0, 0.01), max_steps=200)
    assert sol.status == "budget" and "200 steps used" in sol.message
    assert 0.0 < sol.t_end < 1e-3 and len(sol.t) == 1
