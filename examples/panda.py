"""Franka Panda (7 DoF, fingers locked) tracking sinusoids near its URDF limits, barrier vs Slotine–Li.

    python examples/panda.py --out out/panda

The true plant is 20 % heavier than the model the controllers start from (every inertial
parameter × 1.2, i.e. θ̂(0) = θ/1.2) and carries a 1 kg payload 10 cm beyond the flange; each
joint follows one sinusoid reaching 90 % of its (5 %-shrunk) range at up to 80 % of its velocity
limit, phases spread over the joints; the arm starts on the desired state (``--ramp`` would start
it at rest, but a smooth step multiplies the velocity by up to 1.9 × amplitude / ramp, which for
these amplitudes needs a ramp of several seconds to stay under the velocity bounds). Prints a summary table per law and writes
``<law>.npz`` (and, when ``pinbarrier.plots`` is available, the figures) into ``--out``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import pinbarrier as pb


def scenario(
    robot: pb.Robot, fraction: float = 0.9, velocity_fraction: float = 0.8, period: float = 4.0, ramp: float = 0.0
) -> tuple[pb.JointBounds, pb.SumOfSines]:
    """Bounds 5 % inside the URDF limits and one sinusoid per joint near them (optionally ramped in)."""
    bounds = pb.JointBounds.from_robot(robot, margin=0.05)
    s = pb.SumOfSines.within(bounds, fraction=fraction, velocity_fraction=velocity_fraction, period=period)
    # phases spread over the joints so they do not all peak together
    phase = np.linspace(0.0, np.pi, robot.nv, endpoint=False)[None, :]
    return bounds, pb.SumOfSines(s.center, s.amplitude, s.omega, phase, ramp=ramp)


def run(
    name: str,
    out: Path,
    duration: float,
    payload: float,
    scale: float,
    laws: tuple[str, ...],
    plots: bool,
    ramp: float = 0.0,
) -> list[pb.TrackingResult]:
    """Run every law in ``laws`` on the example arm ``name``; print and save each result."""
    robot = pb.Robot.from_example(name)
    bounds, desired = scenario(robot, ramp=ramp)
    plant = robot.with_parameters(scale * robot.theta).with_payload(payload, com=(0.0, 0.0, 0.1))
    print(
        f"{name}: {robot.nv} joints, plant = {scale:g} x nominal parameters + {payload:g} kg payload; "
        f"controllers start from the nominal URDF parameters; {duration:g} s at 1 kHz\n"
    )
    results = []
    for law in laws:
        start = time.perf_counter()
        result = pb.track(robot, desired, duration=duration, controller=law, bounds=bounds, plant=plant)
        wall = time.perf_counter() - start
        print(result.format_summary(settle_time=min(2.0, 0.5 * duration)))
        print(f"(wall time {wall:.1f} s)\n")
        result.save(out / f"{law}.npz")
        if plots:
            try:
                from pinbarrier.plots import write_plots
            except ImportError:
                plots = False
            else:
                write_plots(result, out / law)
        results.append(result)
    return results


def main(name: str = "panda") -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path(f"out/{name}"))
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--payload", type=float, default=1.0, help="kg, 10 cm beyond the last joint")
    parser.add_argument("--scale", type=float, default=1.2, help="true parameters / nominal")
    parser.add_argument("--laws", nargs="+", default=["barrier", "slotine_li"])
    parser.add_argument("--ramp", type=float, default=0.0, help="seconds of smooth start from rest (0: none)")
    parser.add_argument("--no-plots", action="store_true")
    args = parser.parse_args()
    run(name, args.out, args.duration, args.payload, args.scale, tuple(args.laws), not args.no_plots, args.ramp)


if __name__ == "__main__":
    main()
