"""pinbarrier over real ROS 2: the node's decisions (no ROS), the network namespace, and closed loops.

Every ROS 2 process here runs inside its own network namespace (only ``lo``) with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and its own ``ROS_DOMAIN_ID``: no DDS packet leaves
loopback. A machine where the namespace cannot be created FAILS these tests with that message.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import pinbarrier as pb
from pinbarrier.errors import IsolationError
from pinbarrier.ros import netns
from pinbarrier.ros.node import ControlCore

# ================================================================================ the node's decisions


@pytest.fixture
def core() -> ControlCore:
    robot = pb.Robot.from_example("two_link")
    return ControlCore(robot, pb.JointBounds.from_robot(robot), control_period=2e-3, watchdog=0.05, hold_time=0.5)


Q0 = np.array([-0.15, -1.45])


def _settle(core: ControlCore, n: int = 5) -> float:
    t = 0.0
    for _ in range(n):
        core.on_state(t, Q0.copy(), np.zeros(2))
        t += 2e-3
    return t


def test_bad_samples_get_the_stop_command_of_the_last_good_state(core: ControlCore) -> None:
    t = _settle(core)
    q_g, dq_g = core.q_good.copy(), core.dq_good.copy()
    theta = core.ctrl.theta_hat.copy()
    expected, _ = core.ctrl.compute(q_g, dq_g, q_g, np.zeros(2), np.zeros(2))
    bad = [
        (np.array([np.nan, -1.45]), np.zeros(2), "not finite"),
        (Q0, np.array([0.0, np.inf]), "not finite"),
        (Q0 + np.array([0.5, 0.0]), np.zeros(2), "jumped"),
        (Q0, np.zeros(2), "jumped"),  # and back: a jump from the previous finite sample
    ]
    for q, dq, why in bad:
        tau = core.on_state(t, q, dq)
        t += 2e-3
        assert core.command_mode == "bad" and why in core.last_bad
        np.testing.assert_allclose(tau, np.clip(expected, -core.limit, core.limit))
        np.testing.assert_array_equal(core.ctrl.theta_hat, theta)  # a bad sample is not learnt from
    tau = core.on_state(t, None, None, "joint(s) ['joint2'] missing from /joint_states")
    assert core.command_mode == "bad" and "missing" in core.last_bad and np.isfinite(tau).all()
    # bad for longer than the watchdog: the watchdog's gravity hold, not the stale stop torque
    tau = core.on_state(core.t_good + 0.06, None, None, "no position or velocity")
    z = np.zeros(2)
    np.testing.assert_allclose(tau, core.robot.regressor(q_g, z, z, z) @ theta)
    core.on_state(core.t_good + 0.062, Q0.copy(), np.zeros(2))
    assert core.command_mode == "hold"


def test_a_state_outside_the_bounds_is_damped_back_inside(core: ControlCore) -> None:
    t = _settle(core)
    q, dq = np.array([4.12, -1.45]), np.array([1.0, 0.0])  # joint1 past its upper bound 4.1
    tau = core.on_state(t + 1.0, q, dq)  # a second later (else a jump)
    assert core.command_mode == "recover"
    z = np.zeros(2)
    q_in = np.array([4.1 - 0.085, -1.45])
    expected = core.robot.regressor(q, z, z, z) @ core.ctrl.theta_hat - core.ctrl.kd * (dq - core.ctrl.lam * (q_in - q))
    np.testing.assert_allclose(tau, np.clip(expected, -core.limit, core.limit))
    assert tau[0] < 0  # pushes joint1 back down
    core.on_state(t + 1.002, np.array([4.09, -1.45]), np.zeros(2))
    assert core.command_mode == "hold" and np.allclose(core.q_hold, [4.09, -1.45])


def test_watchdog_holds_gravity_then_zero_then_resumes_holding(core: ControlCore) -> None:
    t = _settle(core)
    t_last = t - 2e-3
    assert core.on_timer(t_last + 0.049) is None
    hold = core.on_timer(t_last + 0.051)
    z = np.zeros(2)
    np.testing.assert_allclose(hold, core.robot.regressor(core.q_good, z, z, z) @ core.ctrl.theta_hat)
    assert core.mode == "watchdog-hold" and np.abs(hold).max() > 1.0
    assert (core.on_timer(t_last + 0.5) == hold).all()
    assert (core.on_timer(t_last + 0.56) == 0).all() and core.mode == "watchdog-zero"
    # a trajectory sent during the stall is refused; when states return, the node holds where the arm is
    assert "no good joint state" in core.on_trajectory(t_last + 0.6, ["joint1", "joint2"], np.zeros(1), Q0[None])
    q_new = Q0 + 0.2
    core.on_state(t_last + 0.7, q_new, np.zeros(2))  # not a jump: the allowance grows with the period
    assert core.mode == "hold" and (core.q_hold == q_new).all() and core.traj is None


def test_trajectories_refused_or_followed(core: ControlCore) -> None:
    t = _settle(core)
    names = ["joint2", "joint1"]  # any order
    reason = core.on_trajectory(t, names, np.zeros(1), np.array([[-1.45, 4.2]]))
    assert "joint1" in reason and "crosses the upper bound 4.1" in reason and core.traj is None
    assert "no point for joint" in core.on_trajectory(t, ["joint1"], np.zeros(1), np.array([[0.0]]))
    assert core.counts["refused"] == 2
    assert core.on_trajectory(t, names, np.array([1.0, 2.0]), np.array([[-1.0, 0.5], [-1.45, -0.15]])) == ""
    assert "running" in core.on_trajectory(t + 0.1, names, np.zeros(1), np.array([[-1.45, 0.0]]))
    q_d, _, _ = core.reference(t + 1.0)
    np.testing.assert_allclose(q_d, [0.5, -1.0], atol=1e-12)  # robot order
    core.on_state(t + 2.5, Q0.copy(), np.zeros(2))  # after the end: hold the last point
    assert core.mode == "hold" and np.allclose(core.q_hold, [-0.15, -1.45])


def test_certified_core_keeps_the_bounds_under_jitter_and_delay_and_says_when_a_chain_breaks() -> None:
    """The node's decisions with ``controller = "certified"`` and a declared timing, on a plant of the declared set
    (no ROS): states stamped from 0.5 T to T + late apart, each command reaching the plant up to ``delay`` after
    its state (the previous command acting meanwhile), a trajectory to 0.1 rad from joint1's bound and back. Every
    substep stays inside, every sample is certified and chained, and the status says ``certified``; then one late
    state breaks the chain, and the status says so."""
    from pinbarrier.safety import Uncertainty
    from pinbarrier.safety.loop import rk4_hold

    robot = pb.Robot.from_example("two_link")
    b = pb.JointBounds.from_robot(robot, margin=0.05)
    bounds = pb.JointBounds(b.q_lower, b.q_upper, 0.5 * b.dq_lower, 0.5 * b.dq_upper, b.joint_names)
    T, late, delay = 2e-3, 1e-3, 5e-4
    u = Uncertainty.for_robot(robot, scale=(0.9, 1.1), push=0.002 * robot.effort_limit, late=late, delay=delay)
    core = ControlCore(robot, bounds, controller="certified", gains={"uncertainty": u}, control_period=T)
    assert core.ctrl.safety.H == pytest.approx(T + late + delay)
    plant = robot.with_parameters(u.plant_theta(robot, np.full(2, 1.1)))
    rng = np.random.default_rng(2)
    q, dq = np.array([0.0, -1.0]), np.zeros(2)
    t, tau_prev, crossings = 0.0, None, 0
    goal = np.array([bounds.q_upper[0] - 0.1, 0.5])  # joint1 0.1 rad from its bound, joint2 1.5 rad on
    for k in range(1600):
        if k == 5:
            assert core.on_trajectory(t, list(robot.joint_names), np.array([1.5, 3.0]), np.vstack([goal, q])) == ""
        tau = core.on_state(t, q.copy(), dq.copy(), stamp=t)
        h = T * rng.uniform(0.5, 1.0) if rng.random() < 0.3 else T + late * rng.random()
        d = min(delay * rng.random(), h)
        for held, span in ((tau if tau_prev is None else tau_prev, d), (tau, h - d)):
            for _ in range(4):
                push = u.push * np.sign(rng.uniform(-1, 1, 2))
                q, dq = rk4_hold(plant, q, dq, held + push, span / 4)
                crossings += min(float(np.min(m)) for m in bounds.margins(q, dq)) < 0
        tau_prev, t = tau, t + h
    status = core.status(t)
    assert crossings == 0 and core.counts["good"] == 1600
    assert status["layer"]["uncertified_samples"] == 0 and status["layer"]["chain_breaks"] == 0
    assert status["certified"] and core.worst[0] < 0.15  # the arm came close to joint1's bound
    core.on_state(t + T + late + 1e-4, q.copy(), dq.copy(), stamp=t + T + late + 1e-4)  # one state too late
    assert core.counts["chain_breaks"] == 1 and not core.status(t)["certified"]


def test_core_import_does_not_need_rclpy() -> None:
    code = "import sys, pinbarrier, pinbarrier.cli; pinbarrier.cli.build_parser(); print('rclpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# ================================================================================ the namespace


def test_namespace_has_only_loopback() -> None:
    code = "from pinbarrier.ros.netns import assert_isolated, interfaces; assert_isolated(); print(interfaces())"
    proc = netns.run_isolated([sys.executable, "-c", code], domain_id=40, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "['lo']"


def test_no_namespace_no_run(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(netns.shutil, "which", lambda name: None)
    with pytest.raises(IsolationError, match="cannot create a network namespace"):
        netns.isolated_command(["true"])
    monkeypatch.undo()
    monkeypatch.delenv("ROS_AUTOMATIC_DISCOVERY_RANGE", raising=False)
    with pytest.raises(IsolationError):  # this test process is in the host's namespace
        netns.assert_isolated()


# ================================================================================ closed loops over DDS
def _loop(tmp_path, arm: str, domain: int, **options) -> dict:
    from pinbarrier.ros.harness import closed_loop

    summary = closed_loop(arm, tmp_path, domain, **options)
    print(json.dumps({k: v for k, v in summary.items() if k != "final_status"}))
    return summary


@pytest.mark.slow
@pytest.mark.parametrize(("arm", "domain"), [("two_link", 41), ("panda", 42)])
def test_closed_loop_with_unknown_payload(tmp_path, arm: str, domain: int) -> None:
    options = dict(rate=500, payload_fraction=0.2, half=True, refuse_first=True, shuffle=True)
    starved = []
    for attempt in range(3):
        s = _loop(tmp_path / str(attempt), arm, domain, **options)
        # on every run, starved or not: the bounds hold, the first trajectory is refused, nothing is bad
        assert s["crossings"] == 0 and s["worst_margin"] > 0
        assert "crosses the upper bound" in s["refusals"][0] and s["mode_after_refusal"] == "hold"
        assert s["final_status"]["certified"] is False and s["final_status"]["counts"]["bad"] == 0
        if s["late_ticks"] <= 0.1 * s["ticks"]:
            break
        # the loop did not run at its rate: the shared VM starved both processes (seen in CI: 749 of 2825 and 667 of
        # 3265 ticks late, with no other job of this machine running). The tracking goal is for a loop at 500 Hz, so
        # it is measured on a run that kept the rate
        starved.append(f"{s['late_ticks']} of {s['ticks']} ticks late")
        print(f"starved run ({starved[-1]}, RMS {s['rms_rad']:.3g} rad)")
    else:
        pytest.skip(f"three starved runs ({'; '.join(starved)}): each kept the bounds, but the tracking at 500 Hz "
                    "cannot be measured on a machine that does not keep the rate")  # fmt: skip
    assert s["rms_rad"] is not None and s["rms_rad"] <= 0.05
    assert s["tracking_samples"] > 0.5 * 500 * s["trajectory_s"]  # commands while following, at ~the rate


@pytest.mark.slow
def test_closed_loop_certified_law_over_dds(tmp_path) -> None:
    """The certified law in the node, over DDS at 500 Hz, on a plant inside its declared set (2-link arm, 2 % payload
    unknown to the node): the declared timing is the plant's one period of transport delay and one period of
    lateness (H = 3 T). The bounds hold at every plant substep; while the plant answered every state in time
    (the declared delay held) every sample was certified and chained, and the status says ``certified``."""
    s = _loop(tmp_path, "two_link", 44, rate=500, payload_fraction=0.02, half=True, certified=True)
    st, layer = s["final_status"], s["final_status"]["layer"]
    assert layer is not None and layer["horizon_s"] == pytest.approx(3 * 2e-3) and layer["delay_s"] == 2e-3
    assert s["crossings"] == 0 and s["worst_margin"] > 0
    assert s["tracking_samples"] > 0.5 * 500 * s["trajectory_s"] and st["counts"]["bad"] == 0
    assert layer["uncertified_samples"] == 0
    # the status claims the guarantee only for an unbroken chain
    assert st["certified"] == (layer["chain_breaks"] == 0 and st["counts"]["watchdog"] == 0), st
    if s["late_ticks"] == 0 and s["plant_overruns"] == 0:  # the declared timing held: nothing broke the chain
        assert layer["chain_breaks"] == 0 and st["certified"], st
    else:  # the machine was busy (seen: 5 answers later than one period, 1 plant overrun, 1 chain break)
        print(f"declared timing not held: {s['late_ticks']} late ticks, {s['plant_overruns']} overruns; {layer}")


@pytest.mark.slow
def test_stopped_joint_states_hold_then_zero(tmp_path) -> None:
    # the points are sent with times (the other loops send them untimed): a cubic spline through them
    s = _loop(tmp_path, "two_link", 43, rate=500, payload_fraction=0.2, half=True, stop_after=1.0, spacing=3.0)
    assert s["trajectory_s"] == 6.0
    node = np.load(tmp_path / "node.npz")
    modes = [str(m) for m in node["modes"]]
    mode = np.array([modes[i] for i in node["mode"]])
    t = node["t"]
    hold = np.flatnonzero(mode == "watchdog-hold")
    zero = np.flatnonzero(mode == "watchdog-zero")
    assert hold.size and zero.size
    last_good = hold[0] - 1
    assert mode[last_good] == "tracking"
    # the hold command is the estimated gravity torque at the last good position, constant
    robot = pb.Robot.from_example("two_link")
    z = np.zeros(2)
    g = robot.regressor(node["q"][last_good], z, z, z) @ node["trip_theta"]
    np.testing.assert_allclose(node["tau"][hold], np.broadcast_to(g, (hold.size, 2)), rtol=1e-9, atol=1e-9)
    assert 0.048 <= t[hold[0]] - t[last_good] <= 0.07  # the watchdog (50 ms) and its 5 ms timer
    assert (node["tau"][zero] == 0).all()
    assert 0.49 <= t[zero[0]] - t[hold[0]] <= 0.53  # hold_time 0.5 s
    after = np.flatnonzero(mode[zero[-1] :] == "hold")
    assert s["final_status"]["counts"]["watchdog"] == 1
    assert after.size > 50  # states came back: holding where the arm is (the trajectory was dropped)


def test_a_non_finite_law_output_is_never_published(core: ControlCore, monkeypatch: pytest.MonkeyPatch) -> None:
    t = _settle(core)

    def broken(*args: object) -> np.ndarray:
        raise pb.NonFiniteError("torque at joint 'joint1' is nan")

    monkeypatch.setattr(core.law, "step", broken)
    tau = core.on_state(t, Q0.copy(), np.zeros(2))
    assert core.command_mode == "bad" and "not finite" in core.last_bad and np.isfinite(tau).all()


def test_cli_refuses_bad_options_before_starting_anything(capsys: pytest.CaptureFixture[str]) -> None:
    from pinbarrier.cli import main

    assert main(["ros", "two_link", "--watchdog", "0"]) == 2
    assert "--watchdog must be > 0" in capsys.readouterr().err
    assert main(["ros-sim", "two_link", "--rate", "0"]) == 2
    assert "--rate must be > 0" in capsys.readouterr().err
    assert main(["ros", "no_such_arm"]) == 2


_ROBOT = pb.Robot.from_example("two_link")
_event = st.tuples(
    st.sampled_from(["good", "nan", "jump", "outside", "missing", "timer", "late"]),
    st.floats(-1.0, 1.0),
)


@settings(max_examples=40, deadline=None)
@given(st.lists(_event, min_size=1, max_size=60))
def test_every_command_is_finite_and_within_the_effort_limits(events: list) -> None:
    core = ControlCore(_ROBOT, pb.JointBounds.from_robot(_ROBOT), control_period=2e-3)
    t, q = 0.0, Q0.copy()
    for kind, x in events:
        t += 0.2 if kind == "late" else 2e-3
        if kind == "timer":
            tau = core.on_timer(t)
            if tau is None:
                continue
        elif kind == "missing":
            tau = core.on_state(t, None, None, "joint(s) ['joint1'] missing from /joint_states")
        else:
            q = q + 0.004 * x
            meas = {
                "nan": np.array([np.nan, q[1]]),
                "jump": q + 1.0,
                "outside": np.array([4.1 + abs(x), q[1]]),
            }.get(kind, q)
            tau = core.on_state(t, meas, np.array([x, -x]))
        assert tau.shape == (2,) and np.isfinite(tau).all()
        assert (np.abs(tau) <= core.limit).all()
        assert core.command_mode in ("hold", "tracking", "bad", "watchdog-hold", "watchdog-zero", "recover")
