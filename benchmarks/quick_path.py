"""The filter's quick path (docs/theory.md §8.5) against the full search, sample by sample, along campaign trials.

    python benchmarks/quick_path.py --sets .cache/certified_v15.sets.json --arms ur5 random:4 --trials 4

Every trial of ``certified_campaign.run_trial`` (the arm's declared set from ``--sets``) runs as in the campaign but
with the quick path on (``SafetyFilter(quick=True)`` with the floor ``--floor``, 0 by default as in the runs of
docs/benchmarks.md; the filter's own default since QUICK_FLOOR is 0.25); at every sample a twin filter with the same
design and the quick path off (the search) steps on the same inputs. Per arm: samples, the share the quick path decided, the samples whose
torques differ (bit for bit), and those where the full search clipped a command the quick path let through. The
certificate's own samples along the desired path count too.

With ``--outcomes``, each trial instead runs twice, with the quick path on and off (the search alone), and
the table compares the certified law's outcomes: crossings, runs with an uncertified sample, and the
median ratio of the tracking RMS (on / off).

    python benchmarks/quick_path.py --sets .cache/certified_v15.sets.json --arms kinova so100 --trials 30 --outcomes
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
    ap.add_argument("--outcomes", action="store_true", help="compare whole runs with the quick path on and off")
    ap.add_argument("--floor", type=float, default=0.0, help="the quick path's floor kappa (default 0)")
    args = ap.parse_args()
    sets = json.loads(args.sets.read_text())
    if args.outcomes:
        outcomes(sets, args.arms, args.trials, args.floor)
        return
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
    SafetyFilter.__init__ = _with_quick(SafetyFilter.__init__, True, args.floor)  # type: ignore[method-assign]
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


def _with_quick(init: Any, on: bool, floor: float = 0.0) -> Any:
    """``SafetyFilter.__init__`` with ``quick=on`` (and ``quick_floor=floor``) unless the caller says otherwise (the
    campaign's filters are built inside ``certify``, which passes None for both)."""

    def init_quick(self: SafetyFilter, *a: Any, **kw: Any) -> None:
        given = {k: v for k, v in kw.items() if v is not None}
        init(self, *a, **{"quick": on, **({"quick_floor": floor} if on else {}), **given})

    return init_quick


def outcomes(sets: dict[str, Any], arms: list[str], trials: int, floor: float) -> None:
    """Each trial with the quick path on (floor ``floor``) and off (the search): the certified law's outcomes side by
    side."""
    init = SafetyFilter.__init__

    print("| arm | declared set | trials accepted | crossed (on / off) | runs with an uncertified sample (on / off) "
          "| clipped samples (on / off) | RMS on / off (median, range) |")  # fmt: skip
    print("|" + "---|" * 7)
    for arm in arms:
        s = sets[arm]
        rows: list[tuple[dict[str, Any], dict[str, Any]]] = []
        for i in range(trials):
            job = (arm, s["w"], s["frac"], s["push"], i, 0, 1.0)
            runs = []
            for quick in (True, False):
                SafetyFilter.__init__ = _with_quick(init, quick, floor)  # type: ignore[method-assign]
                try:
                    runs.append(cc.run_trial(job))
                finally:
                    SafetyFilter.__init__ = init  # type: ignore[method-assign]
            on, off = runs
            if on["accepted"]:
                rows.append((on["certified"], off["certified"]))
        ratio = [a["rms"] / b["rms"] for a, b in rows if a["rms"] and b["rms"]]
        cnt = [[sum(bool(r[k][f] if f != "uncertified" else r[k][f] > 0) for r in rows) for k in (0, 1)]
               for f in ("crossed", "uncertified")]  # fmt: skip
        clip = [sum(r[k]["clipped"] for r in rows) for k in (0, 1)]
        print(f"| {arm} | ±{100 * s['w']:.0f} %, {100 * s['frac']:.1f} % | {len(rows)} of {trials} "
              f"| {cnt[0][0]} / {cnt[0][1]} | {cnt[1][0]} / {cnt[1][1]} | {clip[0]} / {clip[1]} "
              f"| {np.median(ratio):.3f} ({min(ratio):.3f}–{max(ratio):.3f}) |", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
