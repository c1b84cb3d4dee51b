"""Performance benchmark of pinbarrier: control step, simulation speed, campaign scale-out.

Run from the repository root::

    .venv/bin/python benchmarks/perf.py            # prints the table and writes it into docs/benchmarks.md
    .venv/bin/python benchmarks/perf.py --no-write # prints only

Every figure is a ratio of two timings taken in the same run, interleaved (each repeat times every
candidate in turn, and the best repeat counts), so a busy machine shifts both sides alike:

1. **Control step** of each registered law (``Controller.step``: each law has one path, its
   compiled kernels) on the 2-link, UR5 and Panda, divided by one
   ``pinocchio.computeJointTorqueRegressor`` call on the same robot (the floor of any
   regressor-based law). Goal for the Panda: ≤ 6×.
2. **Barrier vs CBF-QP**: the ``"barrier"`` step (the path ``simulate`` uses) divided by a step of
   a CBF-QP safety filter on Slotine–Li (``pinbarrier.controllers.cbf_qp`` when present, else a
   minimal OSQP filter defined here). Goal ≤ 0.5×.
3. **Simulation speed**: simulated seconds per wall second of ``pb.track`` for 10 s of the Panda at
   1 kHz with 2 RK4 substeps (everything included: sampling the trajectory, checks, logging), one
   core. Goal ≥ 20×. The "Pinocchio floor" column is the same ratio if only the Pinocchio calls
   (8 ABA and 2 regressor calls per period) cost time.
4. **Scale-out**: wall time of a batch of safety-campaign trials (``pinbarrier.campaign``, Panda,
   barrier law) on 1 and on 2 workers, Dask ``LocalCluster`` and local processes; speed-up goal
   ≥ 1.8×. Cluster start-up is timed separately. Results are checked to be identical however the
   batch is split.
"""

from __future__ import annotations

import argparse
import datetime as dt
import functools
import itertools
import os
import platform
import re
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from machine import cpu_name

import pinbarrier as pb
from pinbarrier.controllers import make_controller
from pinbarrier.parallel import map_jobs

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "benchmarks.md"
START, END = "<!-- perf:start -->", "<!-- perf:end -->"
ROBOTS = ("two_link", "ur5", "panda")
LAWS = ("slotine_li", "paper", "barrier", "clamped")  # cbf_qp and certified have their own columns


def certified_set(r: pb.Robot) -> Any:
    """The declared set of the certified law's column: links ±2 %, a payload of 1 % of the moving mass in a ±2 cm
    box at the last joint (a set the Panda's certificate passes: benchmarks/certified_campaign.py)."""
    from pinbarrier.safety import Uncertainty, moving_mass

    return Uncertainty.for_robot(
        r, scale=(0.98, 1.02), payload_mass=0.01 * moving_mass(r), com_lower=(-0.02,) * 3, com_upper=(0.02,) * 3
    )


def certified_motion(r: pb.Robot) -> tuple[pb.JointBounds, Any, Any]:
    """A motion the certificate accepts for :func:`certified_set`: velocity bounds halved (as in the certified
    campaign), 80 % of each range at half the speed bound. Returns ``(bounds, desired, uncertainty)``."""
    b = pb.JointBounds.from_robot(r, margin=0.05)
    half = pb.JointBounds(b.q_lower, b.q_upper, 0.5 * b.dq_lower, 0.5 * b.dq_upper, r.joint_names)
    return half, pb.SumOfSines.within(half, 0.8, 0.5), certified_set(r)


def loop_states(r: pb.Robot, seconds: float = 1.0) -> list[tuple[np.ndarray, ...]]:
    """``(q, dq, q_d, dq_d, ddq_d)`` at every sample of a certified run of :func:`certified_motion` (``pb.track``,
    the plant carrying the set's payload): the states a certified law meets in a loop. At random states most
    samples are not certified, and the filter's second route then solves a linear program (milliseconds)."""
    bounds, desired, u = certified_motion(r)
    res = pb.track(r, desired, duration=seconds, controller="certified", bounds=bounds, uncertainty=u,
                   plant=r.with_payload(u.payload_mass))  # fmt: skip
    assert res.meta["certified"], f"{r.name}: perf's certified motion is not certified"
    return [(res.q[k], res.dq[k], res.q_des[k], res.dq_des[k], res.ddq_des[k]) for k in range(len(res.t))]


# ---------------------------------------------------------------------- timing
def best_times(candidates: dict[str, Callable[[], Any]], calls: int, repeats: int) -> dict[str, float]:
    """Seconds per call of each candidate: interleaved repeats, best repeat of each."""
    best = dict.fromkeys(candidates, np.inf)
    for f in candidates.values():
        f()  # warm up (first-call allocations, caches)
    for _ in range(repeats):
        for name, f in candidates.items():
            t0 = time.perf_counter()
            for _ in range(calls):
                f()
            best[name] = min(best[name], (time.perf_counter() - t0) / calls)
    return best


def states(bounds: pb.JointBounds, count: int, seed: int, reach: float = 0.8) -> list[tuple[np.ndarray, ...]]:
    """Random ``(q, dq, q_d, dq_d, ddq_d)`` inside ``reach`` of every range."""
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(bounds.q_lower), bounds.q_lower, -np.pi)
    up = np.where(np.isfinite(bounds.q_upper), bounds.q_upper, np.pi)
    mid, half = 0.5 * (lo + up), 0.5 * reach * (up - lo)
    vmid, vhalf = 0.5 * (bounds.dq_lower + bounds.dq_upper), 0.5 * reach * (bounds.dq_upper - bounds.dq_lower)
    n = bounds.nv
    out = []
    for _ in range(count):
        q, q_d = (mid + half * rng.uniform(-1, 1, n) for _ in range(2))
        dq, dq_d = (vmid + vhalf * rng.uniform(-1, 1, n) for _ in range(2))
        out.append((q, dq, q_d, dq_d, rng.standard_normal(n)))
    return out


def cycling_step(law: Any, xs: Sequence[tuple[np.ndarray, ...]], dt: float = 1e-3) -> Callable[[], Any]:
    """A zero-argument call of ``law.step`` on the next state of ``xs``."""
    pool = itertools.cycle(xs)
    return lambda: law.step(*next(pool), dt)


# ---------------------------------------------------------------------- CBF-QP baseline
class MinimalCbfQp:
    """Slotine–Li behind a CBF-QP filter (OSQP), used only if pinbarrier.controllers.cbf_qp is absent.

    min ||tau - tau0||^2 s.t. a_lo <= M^-1 (tau - h) <= a_up (exponential CBFs of the position and
    velocity bounds), |tau| <= tau_max; the QP's matrix pattern is fixed, its values updated per step.
    """

    name = "cbf_qp (minimal, benchmarks/perf.py)"

    def __init__(self, robot: pb.Robot, bounds: pb.JointBounds, alpha: float = 10.0, alpha_v: float = 20.0) -> None:
        import osqp
        from scipy import sparse

        self.nominal = make_controller("slotine_li", robot, bounds)
        self.robot, self.bounds, self.alpha, self.alpha_v = robot, bounds, alpha, alpha_v
        n = robot.nv
        self.lim = np.where(np.isfinite(robot.effort_limit), robot.effort_limit, 1e20)
        A = sparse.vstack([sparse.csc_matrix(np.ones((n, n))), sparse.eye(n)]).tocsc()
        self.solver = osqp.OSQP()
        self.solver.setup(
            sparse.eye(n, format="csc"),
            np.zeros(n),
            A,
            np.full(2 * n, -1e20),
            np.full(2 * n, 1e20),
            verbose=False,
            eps_abs=1e-5,
            eps_rel=1e-5,
            polish=False,
        )

    def step(self, q: np.ndarray, dq: np.ndarray, q_d: np.ndarray, dq_d: np.ndarray, ddq_d: np.ndarray, dt: float):
        tau0 = self.nominal.step(q, dq, q_d, dq_d, ddq_d, dt)
        r, b, a = self.robot, self.bounds, self.alpha
        Minv = r.inverse_mass_matrix(q)
        a0 = -Minv @ r.inverse_dynamics(q, dq, np.zeros(r.nv))
        with np.errstate(invalid="ignore"):
            up = np.minimum(-2 * a * dq + a * a * (b.q_upper - q), self.alpha_v * (b.dq_upper - dq))
            lo = np.maximum(-2 * a * dq - a * a * (q - b.q_lower), -self.alpha_v * (dq - b.dq_lower))
        # CSC values column by column: M^-1[:, j] then the identity entry
        Ax = np.concatenate([np.append(Minv[:, j], 1.0) for j in range(r.nv)])
        self.solver.update(
            q=-tau0,
            l=np.concatenate([np.nan_to_num(lo - a0, neginf=-1e20), -self.lim]),
            u=np.concatenate([np.nan_to_num(up - a0, posinf=1e20), self.lim]),
            Ax=Ax,
        )
        x = self.solver.solve().x
        return np.clip(x if x is not None and np.isfinite(x).all() else tau0, -self.lim, self.lim)


def cbf_qp_controller(robot: pb.Robot, bounds: pb.JointBounds) -> tuple[Any, str]:
    """The library's CBF-QP law if it exists, else the minimal one above; and its label."""
    try:
        from pinbarrier.controllers.cbf_qp import CbfQpSlotineLi
    except ImportError:
        return MinimalCbfQp(robot, bounds), MinimalCbfQp.name
    return CbfQpSlotineLi(robot, bounds), "pinbarrier.controllers.cbf_qp"


# ---------------------------------------------------------------------- sections
@functools.cache
def robot(name: str) -> pb.Robot:
    return pb.Robot.from_example(name)


def control_step_table(calls: int, repeats: int) -> tuple[list[list[str]], dict[str, Any]]:
    rows, facts = [], {}
    for name in ROBOTS:
        r = robot(name)
        bounds = pb.JointBounds.from_robot(r, margin=0.05)
        xs = states(bounds, 64, seed=1)
        q, dq, _, dq_d, ddq_d = xs[0]
        cands: dict[str, Callable[[], Any]] = {
            "floor": lambda r=r, q=q, dq=dq, a=ddq_d: pin.computeJointTorqueRegressor(r.model, r.data, q, dq, a),
            "regressor": lambda r=r, q=q, dq=dq, v=dq_d, a=ddq_d: r.regressor(q, dq, v, a),
            "aba": lambda r=r, q=q, dq=dq, a=ddq_d: pin.aba(r.model, r.data, q, dq, a),
        }
        for law in LAWS:
            cands[law] = cycling_step(make_controller(law, r, bounds), xs)
        cbf, label = cbf_qp_controller(r, bounds)
        cands["cbf_qp"] = cycling_step(cbf, xs)
        half, _, u = certified_motion(r)
        cands["certified"] = cycling_step(make_controller("certified", r, half, uncertainty=u), loop_states(r))
        t = best_times(cands, calls, repeats)
        floor = t["floor"]
        facts[name] = {k: v for k, v in t.items()}
        facts["cbf_label"] = label
        row = [name, f"{floor * 1e6:.2f} µs", f"{t['regressor'] / floor:.2f}"]
        row += [f"**{t[law] / floor:.1f}**" for law in LAWS]
        row.append(f"{t['cbf_qp'] / floor:.1f}")
        row.append(f"**{t['barrier'] / t['cbf_qp']:.2f}**")
        row.append(f"**{t['certified'] / floor:.0f}**")
        rows.append(row)
    return rows, facts


def simulation_runs(r: pb.Robot) -> dict[str, tuple[Any, dict[str, Any]]]:
    """The simulation table's 10 s runs of ``r``: row name -> (desired motion, ``pb.track``'s keywords but the
    duration). The certified law runs on its declared set (:func:`certified_set`), on a plant inside it (the set's
    payload, centre box), along a motion its certificate accepts (the other laws' motion is too fast for the set:
    its samples would take the second route, a linear program of milliseconds, and the certificate refuses it)."""
    bounds = pb.JointBounds.from_robot(r, margin=0.05)
    desired = pb.SumOfSines.within(bounds, 0.8)
    plant = r.with_payload(1.0)
    half, certifiable, u = certified_motion(r)
    cert = {"controller": "certified", "plant": r.with_payload(u.payload_mass), "uncertainty": u, "bounds": half}
    return {
        "slotine_li": (desired, {"controller": "slotine_li", "bounds": bounds, "plant": plant}),
        "barrier": (desired, {"controller": "barrier", "bounds": bounds, "plant": plant}),
        "certified, a certified motion": (certifiable, cert),
        "certified, a certified motion, search alone": (certifiable, {**cert, "quick_path": False}),
        # the same as the first, with the design computed in the run: the other rows reuse the design the warm-up
        # computed (choose_design keeps the last ones in memory, as a campaign that certifies the same arm and set
        # again does)
        "certified, a certified motion, design not kept": (certifiable, cert),
    }


def simulation_table(repeats: int) -> tuple[list[list[str]], dict[str, float]]:
    r = robot("panda")
    runs = simulation_runs(r)
    bounds, plant = runs["barrier"][1]["bounds"], runs["barrier"][1]["plant"]
    duration, T, substeps = 10.0, 1e-3, 2
    rows, facts = [], {}
    # Pinocchio floor: the calls a period needs, nothing else
    x = states(bounds, 1, seed=3)[0]
    floor_t = best_times(
        {
            "aba": lambda: pin.aba(plant.model, plant.data, x[0], x[1], x[4]),
            "reg": lambda: pin.computeJointTorqueRegressor(r.model, r.data, x[0], x[1], x[4]),
        },
        3000,
        5,
    )
    per_period = 4 * substeps * floor_t["aba"] + 2 * floor_t["reg"]
    facts["floor"] = T / per_period
    walls: dict[str, float] = {}
    messages: dict[str, str] = {}

    def run(law: str, seconds: float) -> Any:
        if law.endswith("design not kept"):
            from pinbarrier.safety.design import clear_design_cache  # here: filter_step.py imports this file

            clear_design_cache()  # beside checkouts older than the design cache
        desired, kw = runs[law]
        return pb.track(r, desired, duration=seconds, **kw)

    for law in runs:  # warm-up: imports, numba's kernel cache, first allocations
        run(law, 0.05)
    for _ in range(repeats):  # interleaved: a burst of load hits every candidate alike
        for law in runs:
            t0 = time.perf_counter()
            res = run(law, duration)
            walls[law] = min(walls.get(law, np.inf), time.perf_counter() - t0)
            messages[law] = res.message
    for law in runs:
        speed = duration / walls[law]
        facts[law] = speed
        rows.append([law, f"**{speed:.1f}×**", f"{facts['floor']:.0f}×", messages[law][:40]])
    return rows, facts


def campaign_batch(trials: int) -> list[Any]:
    """The safety campaign's own jobs (pinbarrier.campaign): Panda trials of the barrier law, each a
    4 s run from its own seeded draw (trajectory near the limits, payload, parameter error)."""
    from pinbarrier import campaign

    return campaign.jobs(["panda"], ["barrier"], {"barrier": trials})


def campaign_trial(job: Any) -> dict[str, Any]:
    """One campaign trial; its row without the measured step time (which is a timing, not a result)."""
    from pinbarrier import campaign

    row = campaign.run_trial(job)
    row.pop("step_time", None)
    return row


def _warm() -> None:
    """Load the robot and the compiled kernels in a worker, as a long campaign would have."""
    from pinbarrier import campaign

    campaign.run_trial(campaign.jobs(["panda"], ["barrier"], {"barrier": 1}, duration=1.6)[0])


def scale_out_table(trials: int, rounds: int = 2) -> tuple[list[list[str]], dict[str, Any]]:
    """1 vs 2 workers, alternated for ``rounds`` rounds (best of each), so a change of the machine's
    load during the run does not pass for a speed-up or a slow-down."""
    from contextlib import ExitStack

    from distributed import Client, LocalCluster

    items = campaign_batch(trials)
    _warm()  # this process runs the 1-worker batches
    rows, facts = [], {}
    reference = map_jobs(campaign_trial, items, workers=1)
    identical = True

    def timed(run: Callable[[], Any]) -> float:
        nonlocal identical
        t0 = time.perf_counter()
        out = run()
        wall = time.perf_counter() - t0
        identical = identical and (out is None or _same_rows(out, reference))
        return wall

    def alternate(by_workers: dict[int, Callable[[], Any]]) -> dict[int, float]:
        best = {w: np.inf for w in by_workers}
        for _ in range(rounds):
            for w, run in by_workers.items():
                best[w] = min(best[w], timed(run))
        return best

    with ExitStack() as stack:
        clients, startup = {}, {}
        for workers in (1, 2):
            t0 = time.perf_counter()
            cluster = stack.enter_context(
                LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0")
            )
            clients[workers] = stack.enter_context(Client(cluster))
            clients[workers].run(_warm)
            startup[workers] = time.perf_counter() - t0
        dask_runs = {w: (lambda w=w: map_jobs(campaign_trial, items, scheduler=clients[w])) for w in (1, 2)}
        walls = {"dask": alternate(dask_runs)}
    # Local processes fork this one: only once the clusters (and their threads) are gone.
    walls["processes"] = alternate({w: (lambda w=w: map_jobs(campaign_trial, items, workers=w)) for w in (1, 2)})
    notes = {
        "dask": f"cluster start-up and warm-up {startup[1]:.1f} s / {startup[2]:.1f} s, not included",
        "processes": "pool start included (forked workers)",
    }
    for name in walls:
        speed = walls[name][1] / walls[name][2]
        facts[name] = speed
        rows.append([name, f"{walls[name][1]:.2f} s", f"{walls[name][2]:.2f} s", f"**{speed:.2f}×**", notes[name]])
    facts["identical"] = identical
    facts["dask_1_vs_local_1"] = walls["dask"][1] / walls["processes"][1]
    return rows, facts


def _same_rows(a: Sequence[dict[str, Any]], b: Sequence[dict[str, Any]]) -> bool:
    """Rows equal, NaN equal to NaN."""

    def norm(row: dict[str, Any]) -> dict[str, Any]:
        return {k: ("nan" if isinstance(v, float) and v != v else v) for k, v in row.items()}

    return len(a) == len(b) and all(norm(x) == norm(y) for x, y in zip(a, b, strict=True))


# ---------------------------------------------------------------------- report
def table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def machine() -> str:
    cpu = cpu_name()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (
        f"{cpu}, {os.cpu_count()} cores ({pb.parallel.default_workers()} usable), {platform.system()} "
        f"{platform.release()}; Python {platform.python_version()}, numpy {np.__version__}, "
        f"Pinocchio {pin.__version__}; 1-min load average at start {load:.2f}"
    )


def goal(value: float, target: float, smaller: bool, unit: str = "×") -> str:
    ok = value <= target if smaller else value >= target
    if ok:
        return f"met ({value:.2f}{unit} vs {'≤' if smaller else '≥'} {target:g}{unit})"
    by = value / target if smaller else target / value
    d = 2 if by >= 1.005 else 4  # at the edge, enough digits that the miss shows (1.7995 is not "1.80 vs 1.8")
    return f"**missed** by a factor {by:.{d}f} ({value:.{d}f}{unit} vs {'≤' if smaller else '≥'} {target:g}{unit})"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--no-write", action="store_true", help="print only, do not update docs/benchmarks.md")
    ap.add_argument("--quick", action="store_true", help="fewer repeats (a smoke test, noisier figures)")
    ap.add_argument("--trials", type=int, default=16, help="campaign trials in the scale-out batch (default 16)")
    args = ap.parse_args(argv)
    calls, repeats, sim_repeats = (200, 3, 1) if args.quick else (1000, 7, 4)
    command = (
        "python benchmarks/perf.py"
        + (" --quick" if args.quick else "")
        + (f" --trials {args.trials}" if args.trials != 16 else "")
    )
    started = dt.datetime.now().astimezone()
    info = machine()
    print(f"pinbarrier performance, {started:%Y-%m-%d %H:%M %Z}\n{info}\n", flush=True)

    step_rows, step = control_step_table(calls, repeats)
    step_md = table(
        [
            "robot",
            "1 regressor call",
            "`robot.regressor` / call",
            *(f"{law} step / call" for law in LAWS),
            "CBF-QP step / call",
            "barrier step / CBF-QP step",
            "certified step / call",
        ],
        step_rows,
    )
    print(step_md + "\n", flush=True)
    sim_rows, sim = simulation_table(sim_repeats)
    sim_md = table(
        ["law", "simulated s / wall s", "Pinocchio floor", "run"],
        sim_rows,
    )
    print(sim_md + "\n", flush=True)
    scale_rows, scale = scale_out_table(args.trials)
    scale_md = table(["backend", "1 worker", "2 workers", "speed-up", "note"], scale_rows)
    print(scale_md + "\n", flush=True)

    panda = step["panda"]
    panda_step = {law: panda[law] / panda["floor"] for law in LAWS}
    barrier_vs_cbf = panda["barrier"] / panda["cbf_qp"]
    goals = [
        *(f"- Panda {law} step ≤ 6 regressor calls: {goal(panda_step[law], 6.0, True)}" for law in LAWS),
        f"- Panda barrier step ≤ 0.5 CBF-QP step: {goal(barrier_vs_cbf, 0.5, True)}",
        f"- Panda certified step ≤ 6 regressor calls (issue 10): "
        f"{goal(panda['certified'] / panda['floor'], 6.0, True)}",
        f"- 10 s Panda run, simulated s per wall s ≥ 20: barrier {goal(sim['barrier'], 20.0, False)}; "
        f"slotine_li {goal(sim['slotine_li'], 20.0, False)}; certified (issue 10), "
        f"on a certified motion {goal(sim['certified, a certified motion'], 20.0, False)} "
        f"({goal(sim['certified, a certified motion, design not kept'], 20.0, False)} with the design computed in "
        f"the run; with the search alone {goal(sim['certified, a certified motion, search alone'], 20.0, False)})",
        f"- speed-up 1 → 2 workers ≥ 1.8: Dask {goal(scale['dask'], 1.8, False)}; "
        f"processes {goal(scale['processes'], 1.8, False)}",
        f"- batch results identical on 1 and 2 workers, both backends: {'yes' if scale['identical'] else '**NO**'}",
    ]
    goals_md = "\n".join(goals)
    load_end = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(goals_md, flush=True)

    body = f"""Command: `{command}` (from the repository root, with the project's `.venv`).
Run {started:%Y-%m-%d %H:%M %Z} on: {info}; at the end {load_end:.2f}.
Every figure is a ratio of timings taken in the same run, interleaved, best of {repeats} repeats
(see the script's docstring); absolute times move with the machine's load, ratios much less.

**Control step** per sample, as a multiple of one `pinocchio.computeJointTorqueRegressor` call on the
same robot (time of that call in the second column): `Controller.step`, the one path of each law
(its compiled kernels; `simulate()` calls the same). CBF-QP:
{step["cbf_label"]} (Slotine–Li plus an OSQP safety filter). Certified: the barrier law through the certified
safety layer (`pinbarrier.safety`, §8 of docs/theory.md) with the declared set of `certified_set` (links ±2 %,
a payload of 1 % of the moving mass), at the samples of a certified 1 s run (`loop_states`: velocity bounds halved,
80 % of each range at half the speed bound); the other laws at random states inside 80 % of the bounds.

{step_md}

**Simulation speed**: simulated seconds per wall second, `pb.track` of the Panda (1 kg payload on
the plant; for the certified law its declared set's payload, 1 % of the moving mass, since the certificate
refuses a plant outside the set, on a motion the certificate accepts: velocity bounds halved, 80 % of each range at
half the speed bound; the other laws' motion is too fast for that set), 10 s at 1 kHz, 2 RK4
substeps, one core, everything included (the certificate too); best of {sim_repeats} interleaved runs (the certified law's default filter
takes the quick path, docs/theory.md §8.5; "search alone": `track(..., quick_path=False)`). The certified
rows reuse the design (§8.6) that the warm-up run computed, which `choose_design` keeps in memory as it does when a
campaign certifies the same arm and set again; the last row computes it in every run. "Pinocchio floor": the
same ratio if only the Pinocchio calls of a period (8 ABA + 2 regressor calls) took time.

{sim_md}

**Scale-out**: {args.trials} trials of the safety campaign (`pinbarrier.campaign`: 4 s Panda runs of
the barrier law, each from its own seeded draw) through `pinbarrier.parallel.map_jobs`, on 1 and
2 workers, alternated for 2 rounds (best of each); the rows are compared (step timings excluded)
to check the split changes nothing.

{scale_md}

Goals (issue 6):

{goals_md}

Where a goal is missed, why. *Simulation speed*: the Pinocchio calls of a period alone would allow
the "Pinocchio floor" ratio above; the rest of the wall time is the Python loop around them (some
40 numpy, Pinocchio and compiled-kernel calls per 1 ms period, each 0.3–1 µs whatever it computes:
trajectory sampling, the law's glue, logging, the RK4 stages), and the barrier law's step costs
more than Slotine–Li's (its `crba`, torque scaling and disturbance update). *Scale-out*: two
workers need two free cores; on this shared 2-core machine other sessions' jobs (see the load
averages above) take part of them, and the figure moves from run to run with that load (1 and 2
workers are alternated to spread it evenly, but that cannot remove it). The processes backend runs its 1-worker batch
in this process; Dask's 1-worker batch runs in a worker process and took
{scale["dask_1_vs_local_1"]:.2f}× as long here (scheduler traffic, the worker's own threads), so
Dask's ratio starts from a slower baseline: on one machine the local processes are the faster
choice, Dask is for going past it (`map_jobs(..., scheduler="tcp://host:8786")`).
"""
    if not args.no_write:
        text = DOC.read_text()
        if START not in text or END not in text:
            print(f"markers {START} / {END} not found in {DOC}", file=sys.stderr)
            return 1
        pattern = re.compile(re.escape(START) + ".*?" + re.escape(END), re.S)
        DOC.write_text(pattern.sub(lambda _: f"{START}\n{body}{END}", text, count=1))
        print(f"\nwritten to {DOC.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
