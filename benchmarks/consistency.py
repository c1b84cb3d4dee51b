"""The estimate's physical consistency (docs/theory.md §5.1): what the box alone leaves, what the consistency step
costs in tracking and in time.

    python benchmarks/consistency.py [--duration 4] [--arms two_link ur5 ...]

For each arm, law (barrier, slotine_li) and unknown payload (0 and 30 % of the moving mass, on the plant), one run
of ``duration`` s (sinusoids over 80 % of each range at 60 % of each velocity bound, 1 kHz, effort limits) twice: with
the box alone (``consistent=False``) and with the consistency step (``consistent=True``, the default). Columns: the share of samples
(one in 10) whose estimate has a body with a negative pseudo-inertia eigenvalue, box alone; the bodies the step
moved per sample; the tracking RMS with the step over the box alone's; and the law's ``step`` time with the step
over without, at the run's own states (interleaved best of 5, in the same process).
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import certified_campaign as cc

import pinbarrier as pb
from pinbarrier.consistency import least_eigenvalues
from pinbarrier.controllers import make_controller
from pinbarrier.safety import moving_mass

ARMS = ("two_link", "ur5", "ur10", "panda", "kinova", "xarm7", "z1", "so100", "random:5")


def step_time(law: Any, res: Any, repeats: int = 5) -> float:
    """Best time of ``law.step`` over the run's recorded states and desired motion (µs per step)."""
    xs = list(zip(res.q, res.dq, res.q_des, res.dq_des, res.ddq_des, strict=True))[:1000]
    best = np.inf
    for _ in range(repeats):
        law.reset()
        t0 = time.perf_counter()
        for x in xs:
            law.step(*x, 1e-3)
        best = min(best, (time.perf_counter() - t0) / len(xs))
    return 1e6 * best


def row(name: str, law: str, frac: float, duration: float) -> str:
    r = cc.load(name)
    b = pb.JointBounds.from_robot(r, margin=0.05)
    des = pb.SumOfSines.within(b, 0.8, 0.6)
    plant = r.with_payload(frac * moving_mass(r))
    out = {}
    for consistent in (False, True):
        ctrl = make_controller(law, r, b, consistent=consistent)
        res = pb.track(r, des, duration=duration, controller=ctrl, plant=plant)
        lam = np.array([least_eigenvalues(th) for th in res.theta_hat[::10]])
        e = res.q - res.q_des
        out[consistent] = (res, ctrl, float(np.sqrt((e**2).mean())), float((lam < -1e-9).any(axis=1).mean()))
    (res_off, _, rms_off, bad_off), (res_on, law_on, rms_on, bad_on) = out[False], out[True]
    # the same states for both laws' timing: the box alone's run
    t_on, t_off = [], []
    for _ in range(2):
        t_off.append(step_time(make_controller(law, r, b, consistent=False), res_off))
        t_on.append(step_time(make_controller(law, r, b, consistent=True), res_off))
    moves = law_on.consistency_moves / max(len(res_on.t), 1)
    bis = law_on.consistency_bisections / max(law_on.consistency_moves, 1)
    done = "" if res_on.completed and res_off.completed else f" (completed: {res_on.completed}, {res_off.completed})"
    return (f"| {name} | {law} | {100 * frac:.0f} % | {100 * bad_off:.0f} % | {100 * bad_on:.0f} % | {moves:.2f} "
            f"({100 * bis:.0f} % bisected) | {rms_on / rms_off:.3f} ({rms_off:.3g} rad){done} | {min(t_on) / min(t_off):.2f} ({min(t_off):.1f} µs) |")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=4.0)
    ap.add_argument("--arms", nargs="+", default=list(ARMS))
    args = ap.parse_args()
    warnings.simplefilter("ignore", pb.PinbarrierWarning)
    print(
        "| arm | law | payload (of moving mass) | samples inconsistent, box alone | with the step | bodies moved "
        "per sample (by the bisection) | RMS with the step / box alone (box alone's RMS) | step time with / without (without) |"
    )
    print("|" + "---|" * 8)
    for name in args.arms:
        for law in ("barrier", "slotine_li"):
            for frac in (0.0, 0.3):
                print(row(name, law, frac, args.duration), flush=True)


if __name__ == "__main__":
    main()
