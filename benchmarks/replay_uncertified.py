"""Replay the certified runs of a campaign cache that crossed a bound or had an uncertified sample, with this code.

Each trial is drawn again from its row's ``(arm, set, index, seed)`` (``certified_campaign.run_trial``), so a change
of the layer can be compared on exactly the runs that went wrong; prints one line per run: the cached outcome and
this checkout's (crossed, uncertified samples, samples of the second route, tracking RMS), on the Pinocchio and the
MuJoCo plant (the MuJoCo rows do not record the second route's samples or the RMS).

    python benchmarks/replay_uncertified.py .cache/certified_v14.jsonl --drift torque-free [--arms so100 ur3]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("cache", type=Path)
    parser.add_argument("--drift", choices=("constant", "torque-free"), default="constant")
    parser.add_argument("--arms", nargs="*")
    args = parser.parse_args()
    os.environ["PINBARRIER_CAMPAIGN_DRIFT"] = args.drift  # read when the campaign module is imported
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import certified_campaign as cc

    rows = [json.loads(line) for line in args.cache.read_text().splitlines() if line.strip()]
    bad = [d for d in rows if d["plant"] in ("pinocchio", "mujoco") and d.get("certified")
           and (d["certified"]["crossed"] or d["certified"]["uncertified"] > 0)]  # fmt: skip
    if args.arms:
        bad = [d for d in bad if d["arm"] in args.arms]
    print("| arm | plant | trial | cached: crossed, uncertified, second route | now: the same | RMS now [rad] | s |")
    print("|---|---|---|---|---|---|---|")
    for d in bad:
        t0 = time.perf_counter()
        row = cc.run_trial((d["arm"], d["w"], d["frac"], d["push"], d["index"], d["seed"], d["duration"], d["plant"]))
        was, now = d["certified"], row.get("certified")
        now_s = "refused" if now is None else f"{now['crossed']}, {now['uncertified']}, {now.get('one_torque', '–')}"
        rms = "–" if now is None or now.get("rms") is None else f"{now['rms']:.3g}"
        print(f"| {d['arm']} | {d['plant']} | {d['index']} | {was['crossed']}, {was['uncertified']}, "
              f"{was.get('one_torque', '–')} | {now_s} | "
              f"{rms} | {time.perf_counter() - t0:.0f} |", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
