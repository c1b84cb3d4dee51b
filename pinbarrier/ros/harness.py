"""Close the loop over real ROS 2: the ``pinbarrier`` node and the plant node as two processes, plus a
driver that sends the trajectory and listens to the status. Used by ``tests/test_ros.py`` and
``benchmarks/ros_latency.py``; run it only through :func:`closed_loop`, which starts it inside its own
network namespace (:mod:`.netns`)::

    python -m pinbarrier.ros.harness two_link --rate 500 --payload-fraction 0.2 --out DIR   # (inside unshare -n)

It writes ``DIR/node.npz`` (the node's record), ``DIR/sim.npz`` (the plant's) and ``DIR/summary.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..robot import Robot
from .netns import assert_isolated, run_isolated


def loop_waypoints(bounds: Any, fraction: float = 0.9, full: bool = True) -> np.ndarray:
    """From the middle to +``fraction`` of each half-range, then (``full``) to −``fraction``, and back to the middle."""
    from .sim_node import start_position

    mid = start_position(bounds)
    half = np.where(np.isfinite(bounds.q_upper - bounds.q_lower), 0.5 * (bounds.q_upper - bounds.q_lower), 1.0)
    if not full:
        return np.array([mid + fraction * half, mid])
    return np.array([mid + fraction * half, mid - fraction * half, mid])


def payload_kg(robot: Any, fraction: float) -> float:
    """``fraction`` of the arm's moving mass (every link after the base)."""
    return fraction * float(sum(inertia.mass for inertia in robot.model.inertias[1:]))


def closed_loop(
    arm: str, out: Path, domain_id: int, *, timeout: float = 120.0, realtime: int | None = 10, **options: Any
) -> dict[str, Any]:
    """Run the harness in a fresh network namespace; the summary dict (raises on failure).

    With ``realtime`` (a SCHED_FIFO priority; root only, else ignored) the processes run under
    ``chrt -f``, as a control loop is deployed: on a shared machine a loop without priority misses its
    deadlines whenever other work runs. The kernel's RT throttling still leaves 5 % to everything else.
    """
    argv = [sys.executable, "-m", "pinbarrier.ros.harness", arm, "--out", str(out)]
    chrt = shutil.which("chrt")
    if realtime and chrt and os.geteuid() == 0:
        argv = [chrt, "-f", str(int(realtime)), *argv]
    for key, value in options.items():
        flag = "--" + key.replace("_", "-")
        if value is True:
            argv.append(flag)
        elif value is not None and value is not False:
            argv += [flag, str(value)]
    proc = run_isolated(argv, domain_id, timeout=timeout)
    if proc.returncode != 0:
        raise RuntimeError(f"ROS harness failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-5000:]}")
    return json.loads((out / "summary.json").read_text())


def analyse(out: Path, bounds: Any) -> dict[str, Any]:
    """Numbers of one closed-loop run from its records: bound crossings of the true plant (every RK4
    substep), tracking error while following, command latency seen by the plant, late commands."""
    sim, node = np.load(out / "sim.npz"), np.load(out / "node.npz")
    lo, hi, dlo, dhi = sim["extremes"]
    crossings = int(
        (lo <= bounds.q_lower).sum()
        + (hi >= bounds.q_upper).sum()
        + (dlo <= bounds.dq_lower).sum()
        + (dhi >= bounds.dq_upper).sum()
    )
    modes = [str(m) for m in node["modes"]]
    follow = node["mode"] == modes.index("tracking")
    e = node["q"][follow] - node["q_d"][follow]
    # from the first tick that applied a command (before it, DDS discovery was still matching the nodes)
    pub_t, cmd_t = sim["t"], sim["command_time"]
    k0 = int(np.argmax(np.isfinite(cmd_t))) if np.isfinite(cmd_t).any() else len(cmd_t)
    published = sim["published"][k0:]
    lat = sim["latency"][k0:][published]
    answered = np.isfinite(lat)
    # a tick is served late when the command it applies is older than the previous state's publication
    late = int((cmd_t[k0 + 1 :] < pub_t[k0:-1])[published[1:]].sum())
    margins = np.array([lo - bounds.q_lower, bounds.q_upper - hi, dlo - bounds.dq_lower, bounds.dq_upper - dhi])
    # where the latency goes: plant publish -> node callback starts (hop to the node) -> node has published
    # (busy) -> plant's command callback starts (hop back); per answered state, on the one monotonic clock
    t_pub = (pub_t[k0:] + float(sim["t_start"]))[published]
    t_in = node["t"]
    i = np.clip(np.searchsorted(t_in, t_pub), 0, len(t_in) - 1)  # the node's first callback after the state
    hop_to = t_in[i] - t_pub
    hop_back = lat - hop_to - node["busy"][i]
    chain = answered & (hop_to >= 0) & (hop_to < lat)
    return {
        "crossings": crossings,
        "worst_margin": float(np.min(margins)),
        "tracking_samples": int(follow.sum()),
        "rms_rad": float(np.sqrt(np.mean(e**2))) if e.size else None,
        "max_abs_error_rad": float(np.abs(e).max()) if e.size else None,
        # over every state published; one not answered within a period counts as infinitely late
        "latency_median_ms": float(np.median(np.where(answered, lat, np.inf)) * 1e3) if lat.size else None,
        "latency_p99_ms": float(np.percentile(np.where(answered, lat, np.inf), 99) * 1e3) if lat.size else None,
        "latency_p99_answered_ms": float(np.percentile(lat[answered], 99) * 1e3) if answered.any() else None,
        "node_busy_median_ms": float(np.median(node["busy"][follow]) * 1e3) if follow.any() else None,
        "node_busy_p99_ms": float(np.percentile(node["busy"][follow], 99) * 1e3) if follow.any() else None,
        "node_core_median_ms": float(np.median(node["core"][follow]) * 1e3) if follow.any() else None,
        "hop_to_node_median_ms": float(np.median(hop_to[chain]) * 1e3) if chain.any() else None,
        "hop_to_node_p99_ms": float(np.percentile(hop_to[chain], 99) * 1e3) if chain.any() else None,
        "hop_back_median_ms": float(np.median(hop_back[chain]) * 1e3) if chain.any() else None,
        "hop_back_p99_ms": float(np.percentile(hop_back[chain], 99) * 1e3) if chain.any() else None,
        "unanswered_states": int((~answered).sum()),
        "late_ticks": late,
        "ticks": int(len(pub_t) - k0),
        "plant_overruns": int(sim["overruns"]),
    }


def certified_config(robot: Robot, payload_fraction: float) -> tuple[Any, str]:
    """The bounds and the node's TOML for a certified run: 5 % inside the URDF range, half its velocity limits, a
    declared set that contains the plant (links ±5 %, the payload up to ``payload_fraction`` of the moving mass in a
    ±2 cm box at the last joint, where the plant carries it)."""
    from ..bounds import JointBounds

    b = JointBounds.from_robot(robot, margin=0.05)
    bounds = JointBounds(b.q_lower, b.q_upper, 0.5 * b.dq_lower, 0.5 * b.dq_upper, b.joint_names)
    lines = ["margin = 0.05", "", "[uncertainty]", f"payload_fraction = {payload_fraction!r}", "scale = [0.95, 1.05]",
             "com_lower = [-0.02, -0.02, -0.02]", "com_upper = [0.02, 0.02, 0.02]"]  # fmt: skip
    for name, v in zip(robot.joint_names, bounds.dq_upper, strict=True):
        lines += ["", f"[joints.{name}]", f"velocity = {float(v)!r}"]
    return bounds, "\n".join(lines) + "\n"


def _python(module: str, *args: str) -> list[str]:
    return [sys.executable, "-c", f"import sys; from pinbarrier.cli import main; sys.exit(main({[module, *args]!r}))"]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m pinbarrier.ros.harness")
    p.add_argument("arm")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--rate", type=float, default=500.0)
    p.add_argument("--payload-fraction", type=float, default=0.2)
    p.add_argument("--velocity-fraction", type=float, default=0.5)
    p.add_argument("--half", action="store_true", help="only middle -> +fraction -> middle (shorter)")
    p.add_argument("--fraction", type=float, default=0.9, help="waypoints at this fraction of each half-range")
    p.add_argument("--refuse-first", action="store_true", help="send a trajectory outside the bounds first")
    p.add_argument("--stop-after", type=float, help="freeze the plant process S s into the trajectory, for 1 s")
    p.add_argument("--spacing", type=float, help="send the points S s apart (timed), not untimed")
    p.add_argument("--shuffle", action="store_true", help="the plant publishes reversed names + an extra joint")
    p.add_argument("--hold", type=float, default=0.0, help="seconds to hold before sending the trajectory")
    p.add_argument("--affinity", action="store_true", help="the node on CPU 0, the plant on CPU 1 (if there are two)")
    p.add_argument("--cpu-latency-qos", action="store_true", help="both nodes hold a 0 us CPU latency request")
    p.add_argument("--certified", action="store_true", help="the node runs the certified law (certified_config)")
    p.add_argument("--late", type=float, default=None, help="certified: declared lateness of a state (s)")
    args = p.parse_args(argv)
    assert_isolated()  # before any DDS participant exists
    import rclpy
    from builtin_interfaces.msg import Duration
    from std_msgs.msg import String
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from ..bounds import JointBounds

    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)

    robot = Robot.load(args.arm)
    bounds = JointBounds.from_robot(robot)
    kg = payload_kg(robot, args.payload_fraction)
    rate = f"{args.rate:g}"
    sim_args = ["ros-sim", args.arm, "--payload", f"{kg}", "--rate", rate, "--record", str(out / "sim.npz")]
    node_args = ["ros", args.arm, "--control-period", f"{1 / args.rate}", "--record", str(out / "node.npz")]
    node_args += ["--velocity-fraction", f"{args.velocity_fraction}"]
    if args.certified:
        bounds, text = certified_config(robot, args.payload_fraction)
        (out / "node.toml").write_text(text)
        late = 1 / args.rate if args.late is None else args.late
        # the plant applies the answer to state k from tick k + 1 on: one period of delay (sim_node's docstring)
        node_args += ["--config", str(out / "node.toml"), "--controller", "certified"]
        node_args += ["--late", f"{late}", "--delay", f"{1 / args.rate}"]
    if args.shuffle:
        sim_args.append("--shuffle")
    cpus = sorted(os.sched_getaffinity(0))
    if args.affinity and len(cpus) >= 2:
        node_args += ["--cpu", str(cpus[0])]
        sim_args += ["--cpu", str(cpus[1])]
    if args.cpu_latency_qos:
        node_args.append("--cpu-latency-qos")
        sim_args.append("--cpu-latency-qos")
    logs = {name: (out / f"{name}.log").open("w") for name in ("node", "sim")}
    node = subprocess.Popen(_python(*node_args), stdout=logs["node"], stderr=subprocess.STDOUT)
    sim = None
    summary: dict[str, Any] = {"arm": args.arm, "payload_kg": kg, "rate": args.rate, "refusals": []}
    rclpy.init()
    drv = rclpy.create_node("pinbarrier_test_driver")
    statuses: list[dict[str, Any]] = []
    drv.create_subscription(String, "/pinbarrier/status", lambda m: statuses.append(json.loads(m.data)), 50)
    traj_pub = drv.create_publisher(JointTrajectory, "/pinbarrier/joint_trajectory", 10)

    def spin_until(cond: Any, seconds: float, what: str) -> None:
        end = time.monotonic() + seconds
        while not cond():
            if time.monotonic() > end:
                raise TimeoutError(f"timed out after {seconds:g} s waiting for {what}")
            if node.poll() is not None or (sim is not None and sim.poll() is not None):
                raise RuntimeError(f"a node exited while waiting for {what}; see {out}/*.log")
            rclpy.spin_once(drv, timeout_sec=0.05)

    def send(points: np.ndarray, spacing: float | None = None) -> None:
        msg = JointTrajectory()
        msg.joint_names = list(robot.joint_names)
        for k, q in enumerate(points):  # no times: the node times them with ruckig
            t = 0.0 if spacing is None else (k + 1) * spacing
            stamp = Duration(sec=int(t), nanosec=int(round((t % 1.0) * 1e9)))
            msg.points.append(JointTrajectoryPoint(positions=q.tolist(), time_from_start=stamp))
        traj_pub.publish(msg)

    try:
        spin_until(lambda: bool(statuses) and traj_pub.get_subscription_count() > 0, 60, "the pinbarrier node")
        t_sim0 = time.monotonic()
        sim = subprocess.Popen(_python(*sim_args), stdout=logs["sim"], stderr=subprocess.STDOUT)
        if os.sched_getscheduler(0) != os.SCHED_OTHER:
            # the two nodes inherited the real-time priority; this driver (trajectory, status) is not
            # part of the loop and must not compete with them for a CPU
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        spin_until(lambda: statuses[-1]["counts"]["good"] > 10, 60, "joint states from the plant node")
        summary["startup_s"] = time.monotonic() - t_sim0
        end_hold = time.monotonic() + args.hold
        spin_until(lambda: time.monotonic() > end_hold, args.hold + 5, "the hold")
        if args.refuse_first:
            before = statuses[-1]["counts"]["refused"]
            bad = loop_waypoints(bounds, 0.9)
            bad[0, 0] = bounds.q_upper[0] + 0.1  # first joint past its upper bound
            send(bad)
            spin_until(lambda: statuses[-1]["counts"]["refused"] > before, 10, "the refusal")
            summary["refusals"].append(statuses[-1]["last_refusal"])
            summary["mode_after_refusal"] = statuses[-1]["mode"]
        accepted, refused = statuses[-1]["counts"]["accepted"], statuses[-1]["counts"]["refused"]
        send(loop_waypoints(bounds, args.fraction, full=not args.half), args.spacing)
        spin_until(
            lambda: statuses[-1]["counts"]["accepted"] > accepted or statuses[-1]["counts"]["refused"] > refused,
            10,
            "acceptance",
        )
        st = statuses[-1]
        if st["counts"]["accepted"] <= accepted:
            raise RuntimeError(f"the test trajectory was refused: {st['last_refusal']}")
        duration = float(st["trajectory"]["duration"])
        summary["trajectory_s"] = duration
        t_traj = time.monotonic()
        if args.stop_after is not None:
            # SIGSTOP the plant process: its states stop arriving, as from a stalled driver
            spin_until(lambda: time.monotonic() > t_traj + args.stop_after, args.stop_after + 5, "the stop")
            sim.send_signal(signal.SIGSTOP)
            summary["stopped_at"] = time.monotonic()
            spin_until(lambda: time.monotonic() > summary["stopped_at"] + 1.0, 10, "the watchdog")
            sim.send_signal(signal.SIGCONT)
            summary["resumed_at"] = time.monotonic()
            spin_until(lambda: time.monotonic() > summary["resumed_at"] + 0.5, 10, "the resumption")
        else:
            spin_until(lambda: time.monotonic() > t_traj + duration + 0.5, duration + 10, "the end of the trajectory")
        summary["final_status"] = statuses[-1]
    finally:
        for proc in (sim, node):
            if proc is not None and proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in (sim, node):
            if proc is not None:
                try:
                    proc.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    proc.kill()
        drv.destroy_node()
        rclpy.shutdown()
        for f in logs.values():
            f.close()
    summary["t_traj_monotonic"] = t_traj  # the node's record uses the same (system-wide monotonic) clock
    summary.update(analyse(out, bounds))
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
