"""The search's shortcut (docs/theory.md §8.5) along the certified campaign's loops: does it ever change a torque,
how often does it decide, and what does it save or cost per sample.

For each arm, the campaign's trials (``certified_campaign.run_trial``, Pinocchio's plant, the declared sets of runs
v13/v15 below) are run, and the certified law's filter inputs along each run are recorded (``SafetyFilter.step``'s
``q, dq, tau_nominal, successor``). They are replayed in order through two filters of the same design: the default
(the shortcut on) and the search alone (``shortcut=False``). Columns: the samples; where the search keeps the
nominal command; where the shortcut decides; the samples whose torque differs between the two (bit for bit); and
each filter's step on the replayed inputs as a multiple of one ``computeJointTorqueRegressor`` call timed in the
same process (interleaved, best of ``--repeats``; µs in brackets), with their ratio.

    python benchmarks/shortcut.py [--arms panda ur10 so100] [--trials 5] [--calls 300] [--repeats 5]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).parent))
import certified_campaign as cc
from filter_step import LoopInput, recorded_loop_inputs, replaying
from perf import best_times, table

from pinbarrier.safety import SafetyFilter

# the declared sets (scale half-width, payload fraction of the moving mass, push fraction of the effort): run v15's
# search where it changed the set, run v13's elsewhere (docs/benchmarks.md, "Certified safety layer")
SETS = {
    "two_link": (0.05, 0.2, 0.002),
    "ur5": (0.05, 0.2, 0.002),
    "random:4": (0.1, 0.2, 0.002),
    "panda": (0.02, 0.02, 0.0),
    "ur3": (0.02, 0.04, 0.0),
    "ur10": (0.02, 0.015, 0.0),
    "kinova": (0.02, 0.02, 0.0),
    "so100": (0.02, 0.015, 0.0),
    "z1": (0.05, 0.01, 0.0),
    "xarm7": (0.02, 0.002, 0.0),
}


def record(arm: str, trials: int) -> list[LoopInput]:
    """The certified law's filter inputs along the campaign's first ``trials`` runs of ``arm``."""
    with recorded_loop_inputs() as inputs:
        for i in range(trials):
            cc.run_trial((arm, *SETS[arm], i, 0, 1.0, "pinocchio"))
    return inputs


def measure(arm: str, trials: int, calls: int, repeats: int) -> list[str]:
    r, bounds, u, design = cc._arm(arm, *SETS[arm], 0.0, 0.0)
    loop = record(arm, trials)
    on = SafetyFilter(r, bounds, u, cc.T, design=design, quick=False)  # the shortcut (the default before QUICK_FLOOR)
    off = SafetyFilter(r, bounds, u, cc.T, design=design, quick=False, shortcut=False)
    assert on.shortcut and not off.shortcut
    keeps = decides = differs = 0
    for q, dq, tau, succ in loop:
        a = on.step(q, dq, tau_nominal=tau, successor=succ)
        b = off.step(q, dq, tau_nominal=tau, successor=succ)
        keeps += bool(b.certified and not b.clipped)
        decides += a.shortcut
        differs += not np.array_equal(a.tau, b.tau)

    q0, dq0, z = loop[0][0], loop[0][1], np.zeros(r.nv)
    qc = r.configuration(q0)
    t = best_times(
        {
            "floor": lambda: pin.computeJointTorqueRegressor(r.model, r.data, qc, dq0, z),
            "on": replaying(on, loop),
            "off": replaying(off, loop),
        },
        calls,
        repeats,
    )
    n = len(loop)
    return [
        arm,
        str(n),
        f"{keeps} ({100 * keeps / n:.0f}%)",
        f"{decides} ({100 * decides / n:.0f}%)",
        str(differs),
        f"{t['on'] / t['floor']:.1f} ({1e6 * t['on']:.0f})",
        f"{t['off'] / t['floor']:.1f} ({1e6 * t['off']:.0f})",
        f"{t['off'] / t['on']:.2f}",
    ]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arms", nargs="+", default=list(SETS), choices=list(SETS))
    ap.add_argument("--trials", type=int, default=5, help="campaign trials per arm (index 0..)")
    ap.add_argument("--calls", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    head = [
        "arm",
        "samples",
        "search keeps the command",
        "shortcut decides",
        "torques that differ",
        "step / regressor call: default (µs)",
        "search alone (µs)",
        "search alone / default",
    ]
    rows = []
    for arm in args.arms:
        rows.append(measure(arm, args.trials, args.calls, args.repeats))
        print(" | ".join(rows[-1]), file=sys.stderr, flush=True)  # progress
    print(table(head, rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
