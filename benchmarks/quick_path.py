"""The filter's quick path (docs/theory.md §8.5) against the full search, sample by sample, along campaign trials.

    python benchmarks/quick_path.py --sets .cache/certified_v15.sets.json --arms ur5 random:4 --trials 4

Every trial of ``certified_campaign.run_trial`` (the arm's declared set from ``--sets``) runs as in the campaign;
at every sample the default filter (quick path on) steps, and a twin filter with the same design and
``quick=False`` steps on the same inputs. Per arm: samples, the share the quick path decided, the samples whose
torques differ (bit for bit), and those where the full search clipped a command the quick path let through. The
certificate's own samples along the desired path count too.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import certified_campaign as cc

from pinbarrier.safety import SafetyFilter


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sets", type=Path, required=True, help="a campaign's .sets.json")
    ap.add_argument("--arms", nargs="+", required=True)
    ap.add_argument("--trials", type=int, default=4)
    args = ap.parse_args()
    sets = json.loads(args.sets.read_text())
    stats: Counter[str] = Counter()
    step, twins = SafetyFilter.step, {}

    def twin_step(self: SafetyFilter, q: Any, dq: Any, a_star: Any = None, theta_hat: Any = None, **kw: Any) -> Any:
        out = step(self, q, dq, a_star, theta_hat, **kw)
        if self.quick:  # a twin's own steps are not compared
            twin = twins.get(id(self))
            if twin is None:
                twin = SafetyFilter(self.robot, self.bounds, self.uncertainty, self.T, design=self.design, quick=False)
                twins[id(self)] = twin
            other = step(twin, q, dq, a_star, theta_hat, **kw)
            stats["samples"] += 1
            stats["quick"] += out.quick
            stats["differ"] += not np.array_equal(out.tau, other.tau)
            stats["clipped by the search only"] += out.quick and other.clipped
            stats["certified: quick on / off"] += out.certified
            stats["certified off"] += other.certified
        return out

    SafetyFilter.step = twin_step  # type: ignore[method-assign]
    print("| arm | declared set | trials | samples | quick path | torques differ | clipped by the search only "
          "| certified (quick on / off) |")  # fmt: skip
    print("|" + "---|" * 8)
    for arm in args.arms:
        s = sets[arm]
        stats.clear()
        for i in range(args.trials):
            cc.run_trial((arm, s["w"], s["frac"], s["push"], i, 0, 1.0))
        n = stats["samples"]
        print(f"| {arm} | ±{100 * s['w']:.0f} %, {100 * s['frac']:.1f} %, push {100 * s['push']:.1f} % τmax "
              f"| {args.trials} | {n} | {stats['quick']} ({100 * stats['quick'] / max(n, 1):.0f} %) "
              f"| {stats['differ']} | {stats['clipped by the search only']} "
              f"| {stats['certified: quick on / off']} / {stats['certified off']} |", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
