"""The certified safety layer on a UR5: declare the uncertainty, certify before the run, then run it.

    python examples/certified.py --out out/certified

1. Declare how far the true arm may be from its URDF (:class:`pinbarrier.Uncertainty`): every link's
   inertial parameters within ±5 %, an unknown payload of up to 5 % of the moving mass whose centre lies
   in a ±2 cm box at the last joint (it may be picked up or dropped during the run), pushes of up to
   0.2 % of each effort limit, and sensor errors of 1e-4 rad and 1e-3 rad/s (the set the campaign
   certifies on the UR5, docs/benchmarks.md).
2. Certify a motion at 90 % of each range and 80 % of each velocity bound for a set with a 30 % payload:
   the certificate refuses it and says which joint, when and why, and what would pass; nothing runs.
3. Certify the same motion for the declared set, and for a loop with a declared timing (states up to 0.5 ms
   late, torques at the motors up to 0.5 ms after their state), then run it with ``pb.track(..., uncertainty=u)`` on a
   plant drawn at a corner of the set (each link at an end of its scale range, the payload at a corner
   of its box). The bounds hold at
   every instant for every plant of the set (docs/theory.md §8, with its assumptions); the run records
   that it was certified and how many samples the layer had to clip.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np

import pinbarrier as pb
from pinbarrier.safety import Uncertainty, certify, moving_mass


def declared(robot: pb.Robot, payload_fraction: float = 0.05) -> Uncertainty:
    """Links ±5 %, a payload (a fraction of the moving mass, ±2 cm box at the last joint), pushes 0.2 % of the
    effort."""
    return Uncertainty.for_robot(
        robot,
        scale=(0.95, 1.05),
        payload_mass=payload_fraction * moving_mass(robot),
        com_lower=(-0.02,) * 3,
        com_upper=(0.02,) * 3,
        pickup=True,
        push=0.002 * robot.effort_limit,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--arm", default="ur5")
    parser.add_argument("--duration", type=float, default=5.0)
    parser.add_argument("--out", type=Path, default=Path("out/certified"))
    parser.add_argument("--no-plots", action="store_true")
    args = parser.parse_args()

    robot = pb.Robot.from_example(args.arm)
    b = pb.JointBounds.from_robot(robot, margin=0.05)  # 5 % inside the URDF range, half its velocity limits
    bounds = pb.JointBounds(b.q_lower, b.q_upper, 0.5 * b.dq_lower, 0.5 * b.dq_upper, b.joint_names)
    u = declared(robot)
    T = 1e-3
    print(f"{args.arm}: {robot.nv} joints; declared set: links ±5 %, payload up to {u.payload_mass:.3g} kg, pushes\n")

    desired = pb.SumOfSines.within(bounds, 0.9, 0.8)
    q0, dq0, _ = desired(0.0)
    heavy = declared(robot, payload_fraction=0.3)
    print(f"the same motion with a declared payload of up to {heavy.payload_mass:.3g} kg (30 % of the moving mass):")
    print(certify(robot, bounds, heavy, desired, q0, dq0, T, duration=args.duration).format(), "\n")

    cert = certify(robot, bounds, u, desired, q0, dq0, T, duration=args.duration)
    print("a motion at 90 % of the ranges and 80 % of the velocity bounds, the declared set above:")
    print(cert.format(), "\n")

    # a real loop's timing: states up to 0.5 ms late, each torque at the motors up to 0.5 ms after its state
    # (docs/theory.md §8.5, Theorem 3); the layer then certifies each torque over T + late + delay
    timed = replace(u, late=5e-4, delay=5e-4)
    print("the same, for a loop whose states may come 0.5 ms late and whose torques arrive 0.5 ms after them:")
    print(certify(robot, bounds, timed, desired, q0, dq0, T, duration=args.duration).format(), "\n")
    if not cert.ok:
        raise SystemExit("not certified: nothing runs")

    # the true arm: a corner of the set, heavier links here and lighter there, carrying the full payload
    rng = np.random.default_rng(0)
    plant = robot.with_parameters(u.sample_plant(robot, rng, corner=True))
    result = pb.track(
        robot, desired, duration=args.duration, control_period=T, bounds=bounds, plant=plant, uncertainty=u, noise=0.0
    )
    print(result.format_summary())
    print(f"certified: {result.meta['certified']}; uncertified samples: {result.meta.get('uncertified_samples')}")
    result.save(args.out / "certified.npz")
    if not args.no_plots:
        from pinbarrier.plots import write_plots

        write_plots(result, args.out / "certified")
        print(f"plots in {args.out / 'certified'}")


if __name__ == "__main__":
    main()
