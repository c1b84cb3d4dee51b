"""ROS 2 closed loop: command latency and tracking, beside the in-process simulation of the same trajectory.

For each arm and rate, the ``pinbarrier`` node and the plant node run as two processes over real DDS
(Fast DDS), inside their own network namespace (only loopback; :mod:`pinbarrier.ros.netns`), with a
payload of ``--payload-fraction`` of the arm's moving mass that the controller does not know. The
trajectory goes from the middle of each range to +90 % of the half-range, to −90 %, and back,
timed by ruckig at half the velocity bounds. Reported:

* latency: from the plant publishing a joint state to the plant receiving the first command after
  it (both ends on the same monotonic clock), median and 99th percentile over every state published
  once the loop runs; a state with no answer within one period counts as infinitely late (its
  command, if any, acts a period later still), so a p99 shows "late" when more than 1 % are;
  "p99 of those answered in time" leaves them out;
* late ticks: ticks whose command was not the answer to the previous state;
* RMS: tracking error while following, ROS loop vs :func:`pinbarrier.simulate` (no transport delay,
  no jitter) on the same trajectory, plant and gains;
* crossings: bound crossings of the true plant, checked at every RK4 substep.

Run (as root, for the namespace and SCHED_FIFO)::

    python benchmarks/ros_latency.py [--arms two_link panda] [--rates 500 1000] [--no-realtime]
    python benchmarks/ros_latency.py --delays 0 1 2 3 4    # in-process: how much delay the loop tolerates
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

import pinbarrier as pb
from pinbarrier.ros.harness import closed_loop, loop_waypoints, payload_kg
from pinbarrier.ros.sim_node import start_position


def whole_periods(duration: float, rate: float) -> float:
    """The trajectory's length rounded up to whole control periods (simulate refuses a fraction)."""
    return float(np.ceil(duration * rate - 1e-9)) / rate


def in_process(arm: str, rate: float, payload_fraction: float, velocity_fraction: float) -> dict[str, float]:
    robot = pb.Robot.from_example(arm)
    bounds = pb.JointBounds.from_robot(robot)
    points = np.vstack([start_position(bounds), loop_waypoints(bounds)])
    traj = pb.WaypointTrajectory.through(points, bounds, velocity_fraction=velocity_fraction)
    ctrl = pb.make_controller("barrier", robot, bounds, control_period=1.0 / rate)
    res = pb.simulate(
        ctrl,
        robot.with_payload(payload_kg(robot, payload_fraction)),
        traj,
        duration=whole_periods(traj.duration, rate),
        control_period=1.0 / rate,
    )
    e = res.q - res.q_des
    return {"rms_rad": float(np.sqrt(np.mean(e**2))), "crossings": int((res.fine_margins <= 0).sum())}


def with_delay(
    arm: str, rate: float, delay: int, payload_fraction: float, velocity_fraction: float, law_period: float = 1.0
) -> dict:
    """The ROS loop's plant and law in one process, the command applied ``delay`` samples late (no jitter):
    how much transport delay the loop tolerates."""
    from pinbarrier.simulation import RigidBodyPlant

    robot = pb.Robot.from_example(arm)
    bounds = pb.JointBounds.from_robot(robot)
    points = np.vstack([start_position(bounds), loop_waypoints(bounds)])
    traj = pb.WaypointTrajectory.through(points, bounds, velocity_fraction=velocity_fraction)
    h = 1.0 / rate
    law = pb.make_controller("barrier", robot, bounds, control_period=law_period * h)  # what the law is told
    plant = RigidBodyPlant(robot.with_payload(payload_kg(robot, payload_fraction)))
    q, dq = start_position(bounds), np.zeros(robot.nv)
    sent = [np.zeros(robot.nv)] * (delay + 1)
    q_d, dq_d, ddq_d = traj.sample(np.arange(int(traj.duration * rate)) * h)
    err, worst = [], np.inf
    for k in range(len(q_d)):
        sent.append(np.clip(law.step(q, dq, q_d[k], dq_d[k], ddq_d[k], h), -robot.effort_limit, robot.effort_limit))
        err.append(q - q_d[k])
        for _ in range(2):
            q, dq = plant.step(q, dq, sent[-1 - delay], h / 2)
            worst = min(worst, float(np.min(bounds.margins(q, dq))))
        if not np.isfinite(q).all():
            break
    e = np.array(err)
    return {"delay": delay, "rms_rad": float(np.sqrt(np.mean(e**2))), "worst_margin": worst}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--arms", nargs="+", default=["two_link", "panda"])
    p.add_argument("--rates", nargs="+", type=float, default=[500.0, 1000.0])
    p.add_argument("--payload-fraction", type=float, default=0.2)
    p.add_argument("--velocity-fraction", type=float, default=0.5)
    p.add_argument("--no-realtime", action="store_true", help="run without SCHED_FIFO")
    p.add_argument("--affinity", action="store_true", help="the node on CPU 0, the plant on CPU 1")
    p.add_argument("--cpu-latency-qos", action="store_true", help="both nodes hold a 0 us CPU latency request (root)")
    p.add_argument("--json", type=Path, help="also write the rows here")
    p.add_argument("--delays", nargs="+", type=int, help="instead: in-process runs with this many samples of delay")
    p.add_argument("--law-period", type=float, default=1.0, help="with --delays: the law is told K sample periods")
    args = p.parse_args()
    if args.delays:
        print("| arm | rate | delay [samples] | RMS | worst margin (negative: crossed) |\n|---|---|---|---|---|")
        for arm in args.arms:
            for rate in args.rates:
                for d in args.delays:
                    r = with_delay(arm, rate, d, args.payload_fraction, args.velocity_fraction, args.law_period)
                    print(
                        f"| {arm} | {rate:g} Hz | {d} | {r['rms_rad']:.4f} rad | {r['worst_margin']:.4g} |", flush=True
                    )
        return
    rows = []
    for i, arm in enumerate(args.arms):
        for j, rate in enumerate(args.rates):
            with tempfile.TemporaryDirectory() as tmp:
                s = closed_loop(
                    arm,
                    Path(tmp),
                    60 + 4 * i + j,
                    timeout=300,
                    realtime=None if args.no_realtime else 10,
                    rate=rate,
                    payload_fraction=args.payload_fraction,
                    velocity_fraction=args.velocity_fraction,
                    affinity=args.affinity,
                    cpu_latency_qos=args.cpu_latency_qos,
                )
            ref = in_process(arm, rate, args.payload_fraction, args.velocity_fraction)
            rows.append({"arm": arm, "rate": rate, **{k: v for k, v in s.items() if k != "final_status"}, "ref": ref})
            print(json.dumps(rows[-1]), flush=True)
    head = (
        "| arm | rate | payload | latency median | latency p99 | p99 of those answered in time | late ticks "
        "| node busy median / p99 | of it ControlCore | RMS ROS loop | RMS in-process | crossings ROS / in-process |"
    )
    print()
    print(head)
    print("|" + "---|" * 12)

    def ms(x: float, rate: float) -> str:
        return f"{x:.3f} ms" if np.isfinite(x) else f"> {1e3 / rate:g} ms (late)"

    for r in rows:
        print(
            f"| {r['arm']} | {r['rate']:g} Hz | {r['payload_kg']:.2f} kg | {ms(r['latency_median_ms'], r['rate'])} "
            f"| {ms(r['latency_p99_ms'], r['rate'])} | {r['latency_p99_answered_ms']:.3f} ms "
            f"| {r['late_ticks']} / {r['ticks']} | {r['node_busy_median_ms']:.3f} / {r['node_busy_p99_ms']:.3f} ms "
            f"| {r['node_core_median_ms']:.3f} ms "
            f"| {r['rms_rad']:.4f} rad | {r['ref']['rms_rad']:.4f} rad | {r['crossings']} / {r['ref']['crossings']} |"
        )
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
