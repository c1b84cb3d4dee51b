"""The seed's scenario on the bundled 2-link arm, with and without the barrier.

    python examples/two_link.py --out out/two_link

Prints a summary table per run and writes one .npz per run into --out.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pinbarrier as pb
from pinbarrier import seed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("out/two_link"))
    parser.add_argument("--duration", type=float, default=10.0)
    args = parser.parse_args()
    robot = seed.robot()
    bounds = seed.bounds(robot.joint_names)
    for controller in ("barrier", "slotine_li"):
        result = pb.track(
            robot,
            pb.SeedTrajectory(),
            duration=args.duration,
            controller=controller,
            bounds=bounds,
            gains=seed.GAINS,
            theta0=0.7 * robot.theta,
        )
        print(result.format_summary(), "\n")
        result.save(args.out / f"{controller}.npz")


if __name__ == "__main__":
    main()
