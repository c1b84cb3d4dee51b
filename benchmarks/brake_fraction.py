"""The braking fraction: acceptance and online certification of the certified campaign's trials with
:math:`b = f \\times` the braking margin (``pinbarrier.safety.design.BRAKE`` is the default f).

    python benchmarks/brake_fraction.py F ARM[,ARM...] N [--sets .cache/certified_v5.sets.json]

Runs trials 0..N-1 of each arm exactly as ``benchmarks/certified_campaign.py`` does (same declared sets, same
draws, pinocchio plant), with the design's ``brake`` replaced by ``F x max(margin, 0)``, and prints one JSON line
per arm: accepted trials, refusals by check, and among the accepted ones crossings, non-finite runs, runs with an
uncertified sample, and the median RMS of the certified law.
"""

from __future__ import annotations

import argparse
import functools
import json
from pathlib import Path

import certified_campaign as cc
import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("fraction", type=float)
    ap.add_argument("arms")
    ap.add_argument("trials", type=int)
    ap.add_argument("--sets", type=Path, default=ROOT / ".cache" / "certified_v5.sets.json")
    args = ap.parse_args()
    f = args.fraction
    arm_of = cc._arm

    @functools.cache
    def arm(name, w, frac, push, late=0.0, delay=0.0):  # type: ignore[no-untyped-def]
        r, b, u, d = arm_of(name, w, frac, push, late, delay)
        return r, b, u, d._replace(brake=f * np.maximum(d.margin, 0.0))

    cc._arm = arm
    sets = json.loads(args.sets.read_text())
    for a in args.arms.split(","):
        s = sets[a]
        rows = [cc.run_trial((a, s["w"], s["frac"], s["push"], i, 0, 1.0, "pinocchio")) for i in range(args.trials)]
        acc = [r for r in rows if r["accepted"]]
        print(json.dumps(dict(
            arm=a, brake=f, trials=len(rows), feasible=sum(r["feasible"] for r in rows), accepted=len(acc),
            refusals={k: sum(k in r["refusal"] for r in rows) for k in ("braking", "start", "path")},
            crossed=sum(r["certified"]["crossed"] for r in acc),
            nonfinite=sum(not r["certified"]["finite"] for r in acc),
            uncertified_runs=sum(r["certified"]["uncertified"] > 0 for r in acc),
            rms_med=float(np.median([r["certified"]["rms"] for r in acc])) if acc else None,
        )), flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
