"""Lemma 8, the proved drift bound, measured against Assumption A2's sampled one (docs/theory.md §8.3).

    python benchmarks/a2_bound.py [--arms two_link double_pendulum ur5 panda kinova] [--trials 6]

Per arm, the campaign's declared set (docs/benchmarks.md) and the campaign's first ``--trials`` trials: the barrier
law through a layer that checks Lemma 8 (``SafetyFilter(check_drift=True)``), 1 s on a plant at a corner of the set,
sensor noise at the declared bound. Printed per arm: the trials whose every sample had its drift proved, the share
of proved samples over all runs, and along trial 0's desired states the proved drift over the one the interval
allowed for (median, largest). The derivative bounds themselves are checked against Pinocchio in
tests/test_drift.py.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import certified_campaign as cc

import pinbarrier as pb
from pinbarrier.safety import SafetyFilter
from pinbarrier.safety.loop import run_loop

SETS = {
    "two_link": (0.1, 0.1, 0.002),
    "double_pendulum": (0.02, 0.2, 0.002),
    "ur5": (0.05, 0.05, 0.002),
    "panda": (0.02, 0.02, 0.0),
    "kinova": (0.02, 0.02, 0.0),
}
"""(scale half-width, payload fraction, push fraction): the campaign's sets (docs/benchmarks.md)."""


def ratios(f: SafetyFilter, des: pb.SumOfSines, states: int = 30) -> np.ndarray:
    """Proved drift over the drift the interval allowed for, at ``states`` desired states of one trial."""
    out = []
    for t in np.linspace(0.0, 1.0, states):
        q, dq, ddq = des(float(t))
        terms = f.plant_set.terms(q, dq)
        ms = f.plant_set.at(terms, f.theta_center)
        iv = f.search(ms, dq, f.true_limits(q, dq), ddq)
        out.append(np.max(f.proved_drift(terms, ms, q, dq, iv) / iv.eta))
    return np.array(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--arms", nargs="+", default=list(SETS))
    ap.add_argument("--trials", type=int, default=6)
    args = ap.parse_args()
    print(
        "| arm | set (links, payload) | trials fully proved | samples proved | proved η / allowed η at trial 0's "
        "desired states: median, max |"
    )
    print("|---|---|---|---|---|")
    for name in args.arms:
        w, frac, push = SETS[name]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", pb.PinbarrierWarning)
            r, bounds, u, design = cc._arm(name, w, frac, push)
        f = SafetyFilter(r, bounds, u, cc.T, design=design, check_drift=True)
        full = proved = total = 0
        for i in range(args.trials):
            des, q0, dq0, rng = cc.draw_trial(name, bounds, i, 0)
            plant = r.with_parameters(u.sample_plant(r, rng, corner=True))
            res = run_loop(pb.make_controller("barrier", r, bounds), f, lambda t, p=plant: p, bounds, des, q0, dq0, 1.0,
                           cc.T, noise=(u.q_error, u.dq_error), rng=np.random.default_rng(i))  # fmt: skip
            steps = len(res.t) - 1
            full += res.drift_proved == steps
            proved += res.drift_proved
            total += steps
        x = ratios(f, cc.draw_trial(name, bounds, 0, 0)[0])
        print(f"| {name} | ±{w:.0%}, {frac:.0%} | {full} of {args.trials} | {proved / total:.0%} "
              f"| {np.median(x):.2f}, {x.max():.1f} |")  # fmt: skip


if __name__ == "__main__":
    main()
