"""Which of the seed's Section-5 conclusions hold under which of its open choices.

    python examples/seed_sensitivity.py --write-docs docs/reproduction.md      # ~5-10 min on 2 cores

Grid: initial state × θ̂(0) × reading of Γ × continuous / 1 kHz sampled, for "paper" (as printed,
K = B'(x) of eqs. 24-27), "paper_eq33" (the other reading, K = dB⁻¹/dφ of eq. 33), "barrier" and
"slotine_li"; plus probes of two statements about the printed law (steady error with exact θ and
no adaptation; survival with a high adaptation gain). Conclusions checked per cell:

* C1 "with BF the trajectory never crosses": the run completes and every margin stays > 0;
* C2 "without BF it crosses": slotine_li's worst position margin < 0;
* C3 "tracking error converges": completed and RMS position error over the last 5 s < 0.01 rad
  on both joints (a threshold we chose: 0.1 % of the joint ranges);
* C4 "parameter error stays bounded": completed with finite estimates (then the projection box
  bounds it; max |θ̃| of the seed's five θ is reported).

Writes ``out/seed_sensitivity/grid.json`` and, with --write-docs, the tables between the
``sensitivity`` markers of that file.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

import pinbarrier as pb
from pinbarrier import seed

sys.path.insert(0, str(Path(__file__).resolve().parent))
from two_link import write_between_markers

LAWS = ("paper", "paper_eq33", "barrier", "slotine_li")
MODES = ("continuous", "sampled")
MARK_START, MARK_END = "<!-- sensitivity:start -->", "<!-- sensitivity:end -->"
RMS_CONVERGED = 0.01


def run_cell(job: dict[str, Any]) -> dict[str, Any]:
    """One run; ``job`` names the law, mode and open choices (and optional overrides)."""
    robot = seed.robot()
    bounds = job.get("bounds") or seed.bounds(robot.joint_names)
    if not isinstance(bounds, pb.JointBounds):
        bounds = pb.JointBounds(*bounds, robot.joint_names)
    wide = "bounds" in job  # the ±50 rad/s probe is wider than the URDF's velocity limits on purpose
    q0, dq0 = seed.initial_state(job["initial_state"])
    theta0 = seed.theta0(robot, job["theta0"]) if job["theta0"] != "exact" else robot.theta
    g = seed.gains(robot, "gain")
    g["gamma"] = job.get("gamma_value", seed.gamma(job["gamma"]))
    g["adapt"] = job.get("adapt", True)
    t0 = time.perf_counter()
    if job["law"] == "paper_eq33":
        ctrl = seed.PaperLawEq33(robot, bounds, theta0=theta0, **g)
        r = pb.track(
            robot, seed.desired(), duration=job["duration"], controller=ctrl, q0=q0, dq0=dq0, mode=job["mode"],
            allow_wider_bounds=wide,
        )  # fmt: skip
    else:
        r = pb.track(
            robot,
            seed.desired(),
            duration=job["duration"],
            controller=job["law"],
            bounds=bounds,
            gains=g,
            theta0=theta0,
            q0=q0,
            dq0=dq0,
            mode=job["mode"],
            allow_wider_bounds=wide,
        )
    c = seed.claim_numbers(r)
    c["wall"] = time.perf_counter() - t0
    return {**{k: v for k, v in job.items() if k != "bounds"}, **c}


def grid_jobs(duration: float) -> list[dict[str, Any]]:
    jobs = []
    for ini, th0, gam, mode, law in itertools.product(
        seed.INITIAL_STATES, seed.THETA0_FRACTIONS, seed.GAMMA_READINGS, MODES, LAWS
    ):
        jobs.append(
            {
                "kind": "grid",
                "initial_state": ini,
                "theta0": th0,
                "gamma": gam,
                "mode": mode,
                "law": law,
                "duration": duration,
            }
        )
    return jobs


def probe_jobs(duration: float) -> list[dict[str, Any]]:
    """The printed law under the conditions of the issue's statements about it."""
    jobs = []
    base = {"kind": "probe", "initial_state": "desired", "duration": duration}
    for law, mode in itertools.product(("paper", "paper_eq33"), MODES):
        jobs.append({**base, "law": law, "mode": mode, "theta0": "exact", "gamma": "gain", "adapt": False,
                     "probe": "exact θ, no adaptation"})  # fmt: skip
        for gv in (300.0, 3000.0):
            jobs.append({**base, "law": law, "mode": mode, "theta0": "half", "gamma": "gain", "gamma_value": gv,
                         "probe": f"high adaptation gain {gv:g}"})  # fmt: skip
        wide = (seed.Q_LOWER, seed.Q_UPPER, (-50.0, -50.0), (50.0, 50.0))
        jobs.append({**base, "law": law, "mode": mode, "theta0": "exact", "gamma": "gain", "adapt": False,
                     "bounds": wide, "probe": "exact θ, no adaptation, velocity bounds ±50"})  # fmt: skip
    return jobs


def _ran(c: dict[str, Any]) -> str:
    return f"{c['t_end'] + 1e-3:.3g} s" if c["completed"] else f"**stop {c['t_end']:.3g} s**"


def _cell(c: dict[str, Any]) -> str:
    if not np.isfinite(c["worst_position_margin"]):  # stopped before the first logged sample
        return f"no sample; {_ran(c)}"
    rms = max(c["rms_last"])
    return f"{c['worst_position_margin']:+.3f} / {c['worst_velocity_margin']:+.3f}; {rms:.3g}; {_ran(c)}"


def conclusions(cell: dict[str, dict[str, Any]]) -> dict[str, bool]:
    def inside(c: dict[str, Any]) -> bool:
        return bool(c["completed"] and c["worst_position_margin"] > 0 and c["worst_velocity_margin"] > 0)

    def converged(c: dict[str, Any]) -> bool:
        return bool(c["completed"] and max(c["rms_last"]) < RMS_CONVERGED)

    out = {}
    for law in ("paper", "barrier"):
        out[f"C1 {law}"] = inside(cell[law])
        out[f"C3 {law}"] = converged(cell[law])
        out[f"C4 {law}"] = bool(cell[law]["completed"])
    out["C2"] = cell["slotine_li"]["worst_position_margin"] < 0
    return out


def markdown(results: list[dict[str, Any]], command: str, wall: float) -> str:
    grid = [r for r in results if r["kind"] == "grid"]
    cells: dict[tuple[str, ...], dict[str, dict[str, Any]]] = {}
    for r in grid:
        cells.setdefault((r["initial_state"], r["theta0"], r["gamma"], r["mode"]), {})[r["law"]] = r
    lines = [
        f"Generated by `{command}` on {time.strftime('%Y-%m-%d')} ({wall:.0f} s wall, {os.cpu_count()} cores); "
        f"10 s runs. Each law cell: worst position margin / worst velocity margin [rad, rad/s]; "
        f"max over joints of the RMS position error over the last 5 s [rad]; how long it ran.",
        "",
        "| initial state | θ̂(0) | Γ | mode | " + " | ".join(f'"{law}"' for law in LAWS) + " |",
        "|---|---|---|---|" + "---|" * len(LAWS),
    ]
    for key, cell in cells.items():
        lines.append("| " + " | ".join(key) + " | " + " | ".join(_cell(cell[law]) for law in LAWS) + " |")
    names = list(conclusions(next(iter(cells.values()))))
    lines += [
        "",
        f"Conclusions per cell (✓ holds, ✗ fails; C1 inside all bounds to the end, C2 no-BF run crosses a "
        f"position bound, C3 RMS error over the last 5 s < {RMS_CONVERGED} rad, C4 finite to the end):",
        "",
        "| initial state | θ̂(0) | Γ | mode | " + " | ".join(names) + " |",
        "|---|---|---|---|" + "---|" * len(names),
    ]
    counts = dict.fromkeys(names, 0)
    for key, cell in cells.items():
        ok = conclusions(cell)
        for n in names:
            counts[n] += ok[n]
        lines.append("| " + " | ".join(key) + " | " + " | ".join("✓" if ok[n] else "✗" for n in names) + " |")
    lines.append(
        "| **cells where it holds** | | | | " + " | ".join(f"**{counts[n]}/{len(cells)}**" for n in names) + " |"
    )
    lines += [
        "",
        "Probes of the printed law (start on the desired trajectory):",
        "",
        "| law | mode | probe | ran | worst q / dq margin | RMS q err last 5 s of the run (j1, j2) | stop message |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in results:
        if r["kind"] != "probe":
            continue
        msg = "" if r["completed"] else r["message"].split(": ", 1)[-1][:110]
        if not np.isfinite(r["worst_position_margin"]):
            lines.append(f"| {r['law']} | {r['mode']} | {r['probe']} | {_ran(r)} | no sample | | {msg} |")
            continue
        lines.append(
            f"| {r['law']} | {r['mode']} | {r['probe']} | {_ran(r)} | {r['worst_position_margin']:+.3f} / "
            f"{r['worst_velocity_margin']:+.3f} | {r['rms_last'][0]:.3g}, {r['rms_last'][1]:.3g} "
            f"(window {r['last_window'][0]:.2f}-{r['last_window'][1]:.2f} s) | {msg} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("out/seed_sensitivity"))
    parser.add_argument("--write-docs", type=Path, default=None)
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    parser.add_argument(
        "--from-json", type=Path, default=None, help="re-render the tables from a saved grid.json instead of running"
    )
    args = parser.parse_args()
    if args.from_json is not None:
        saved = json.loads(args.from_json.read_text())
        if args.write_docs is not None:
            cmd = f"MPLBACKEND=Agg .venv/bin/python examples/seed_sensitivity.py --write-docs {args.write_docs}"
            write_between_markers(args.write_docs, MARK_START, MARK_END, markdown(saved["runs"], cmd, saved["wall"]))
        return
    jobs = grid_jobs(args.duration) + probe_jobs(args.duration)
    # slowest first (continuous barrier runs) so the pool finishes evenly
    order = sorted(range(len(jobs)), key=lambda i: (jobs[i]["mode"] != "continuous", jobs[i]["law"] != "barrier"))
    t0 = time.perf_counter()
    results: list[dict[str, Any] | None] = [None] * len(jobs)
    with ProcessPoolExecutor(args.workers) as pool:
        for i, res in zip(order, pool.map(run_cell, [jobs[i] for i in order]), strict=True):
            results[i] = res
            print(f"{res['kind']:5s} {res['initial_state']:13s} {res['theta0']:5s} {res['gamma']:7s} "
                  f"{res['mode']:10s} {res['law']:10s} {_cell(res)} ({res['wall']:.1f} s)", flush=True)  # fmt: skip
    wall = time.perf_counter() - t0
    done = [r for r in results if r is not None]
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "grid.json").write_text(
        json.dumps({"wall": wall, "runs": done}, indent=1, default=lambda o: np.asarray(o).tolist())
    )
    if args.write_docs is not None:
        cmd = f"MPLBACKEND=Agg .venv/bin/python examples/seed_sensitivity.py --write-docs {args.write_docs}"
        write_between_markers(args.write_docs, MARK_START, MARK_END, markdown(done, cmd, wall))
        print("wrote the sensitivity tables into", args.write_docs)
    print(f"{len(done)} runs in {wall:.0f} s")


if __name__ == "__main__":
    main()
