"""Certified safety layer, measured: trials inside each arm's declared set, on every arm we have (issue 10).

For each arm the declared set is fixed first: with pushes if possible, the largest payload fraction of the moving
mass, then the largest per-link scale range of the grids, whose design passes the certificate's braking check
(:func:`choose_set`). Each trial then draws a desired sinusoid (SumOfSines within the bounds: 50–95 % of each
half-range, peak speed up to 30–90 % of each velocity bound), a plant inside the
set (corners in half the trials), a pick-up or a drop of the payload mid-run in half of them, pushes (square
pulses at the declared bound) in half, and uniform sensor noise at the declared bound. A trial is *feasible* if
the desired motion needs at most 90 % of every effort limit on its true plant(s) (inverse dynamics every 5 ms).
Each trial is certified before it runs; every trial the certificate accepts runs the barrier law through the
layer, and on the same plant, pushes and noise level: the barrier law alone, the unconstrained Slotine–Li law, and
the ``del_prete`` baseline (computed torque on the nominal model with Del Prete's acceleration intervals, no
adaptation, no robustness). Every substep of the RK4 plant integration is checked against the bounds.

Rows go to ``--cache`` (JSON lines, one per trial) as they finish, so an interrupted campaign resumes;
``--table`` prints the table from the cache. Trials are drawn from ``(seed, arm, index)``, so the table does not
depend on how the work is split.

``--timed N`` adds N trials per arm of the certified law with a declared timing (``late = delay = T/2``, Theorem 3
of docs/theory.md §8.5) in a loop whose samples come 0.5 T to 1.5 T apart and whose torques reach the plant up to
T/2 after their sample (the previous torque acting meanwhile); ``--table`` then prints their table too.

    nice -n 10 python benchmarks/certified_campaign.py --trials 100 --workers 2
    python benchmarks/certified_campaign.py --trials 0 --timed 60 --workers 2
    python benchmarks/certified_campaign.py --table
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import multiprocessing as mp
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

import pinbarrier as pb
from pinbarrier.campaign.arms import random_arm_urdf
from pinbarrier.safety import SafetyFilter, Uncertainty, certify, holding_need, moving_mass
from pinbarrier.safety.loop import run_loop

ROOT = Path(__file__).resolve().parents[1]
PYBULLET_DATA = ROOT / ".cache" / "pybullet_data"  # tests/fetch_pybullet_data.py puts the pybullet wheel's arms here
T = 1e-3
VEL = 0.5  # velocity bounds: this fraction of the URDF's
ARM_NAMES = (
    "two_link", "panda", "ur3", "ur5", "ur10", "kinova", "xarm7", "z1", "so100", "so101", "double_pendulum",
    "pb:kuka_iiwa/model.urdf", "pb:xarm/xarm6_robot.urdf", "pb:franka_panda/panda.urdf",
    "random:4", "random:5", "random:6",
)  # fmt: skip
# Arms with rotor inertia (``--arms panda+rotor ur5+rotor ur10+rotor``; not in the default campaign): the URDFs
# declare none, and 0.1 kg m² on every joint is what MuJoCo Menagerie's models of these arms declare
# (franka_emika_panda/panda.xml, universal_robots_ur5e/ur5e.xml and universal_robots_ur10e/ur10e.xml, the e-series
# standing in for the UR5 and UR10: a modelling value, not a manufacturer's). Their trials are drawn as their base
# arm's.
ROTOR = {"panda+rotor": ("panda", 0.1), "ur5+rotor": ("ur5", 0.1), "ur10+rotor": ("ur10", 0.1)}
# kept for --timing: (scale half-width, velocity fraction)
ARMS = {"two_link": (0.1, 0.5), "panda": (0.02, 0.5), "ur5": (0.02, 0.5), "ur3": (0.05, 0.5), "ur10": (0.05, 0.5)}
# fractions of the moving mass, largest first; 1 % steps up to 10 % since v10 (the braking margin is not monotone
# in the payload, and v9's grid 0.05, 0.1 left UR5's 6-9 % and random:4's 6-9 % untried)
PAYLOADS = (0.2, 0.15, 0.1, 0.09, 0.08, 0.07, 0.06, 0.05, 0.04, 0.03, 0.02, 0.015, 0.01, 0.0075, 0.005, 0.0025, 0.0)
SCALES = (0.1, 0.05, 0.02)
PUSH, Q_ERR, DQ_ERR = 0.002, 1e-4, 1e-3  # push as a fraction of the effort limit; sensor errors (rad, rad/s)
PUSHES = (PUSH, 0.0)
# the set search's probe trials (another seed than the campaign's 0) and the share of them a set's certificate must
# accept. 9 of 10 let pybullet's iiwa declare 1 % (b = 0.8 x the margin) that accepted 80 % of the campaign's
# trials (.cache/certified_v8.jsonl); 19 of 20 asks the probes for the campaign's 90 % with some room. 19 of 20 let
# random:5 declare 9 % (with the second route) that accepted 88 % of the campaign's trials (.cache/certified_v11.jsonl):
# 38 of 40 since v12
PROBES, PROBE_SEED, PROBE_SHARE = 40, 1, 0.95
TIMED = (0.5 * T, 0.5 * T)  # "timed" trials: declared late and delay (Theorem 3), and the loop's jitter within them
# A2's form for every design of the run (``--drift``; docs/theory.md §8.3), through the environment so that the
# spawned workers see it too
DRIFT = os.environ.get("PINBARRIER_CAMPAIGN_DRIFT", "constant")
# the quick path's floor for the certified runs (``--quick-floor``; ``off``: the search alone, ``--no-quick-path``;
# unset: the default filter, which since QUICK_FLOOR takes the quick path with 0.25)
QUICK_FLOOR = os.environ.get("PINBARRIER_CAMPAIGN_QUICK_FLOOR")
FINGERS = ("panda_finger_joint1", "panda_finger_joint2")


@functools.cache
def load(name: str) -> pb.Robot:
    """``two_link``, an example arm, ``pb:<path under pybullet_data>`` or ``random:<dof>`` (revolute, seeded); loaded
    once per process (the set search, the table and every trial share it; a random arm writes one URDF file)."""
    if name in ROTOR:
        base, armature = ROTOR[name]
        return load(base).with_armature(armature)
    if name == "two_link":
        return pb.Robot.from_urdf(pb.bundled_urdf("two_link"))
    if name.startswith("pb:"):
        path = PYBULLET_DATA / name[3:]
        if not path.is_file():
            raise FileNotFoundError(f"{path}: run `python tests/fetch_pybullet_data.py`")
        locked = FINGERS if "franka" in name else ()
        return pb.Robot.from_urdf(path, locked_joints=locked)
    if name.startswith("random:"):
        dof = int(name.split(":")[1])
        text = random_arm_urdf(np.random.default_rng(500 + dof), dof, kinds=("revolute",))
        with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as f:
            f.write(text)
        return pb.Robot.from_urdf(f.name)
    return pb.Robot.from_example(name)


def campaign_bounds(r: pb.Robot, vel: float = VEL) -> pb.JointBounds:
    """5 % inside the URDF range, velocity bounds × ``vel``; a joint without a range (kinova's continuous joints,
    the double pendulum) gets the finite-range variant ±π, and one without a velocity limit ±2 rad/s (before
    ``vel``), so that its trials are like every other joint's."""
    b = pb.JointBounds.from_robot(r, margin=0.05)
    q_lo = np.where(np.isfinite(b.q_lower), b.q_lower, -np.pi)
    q_hi = np.where(np.isfinite(b.q_upper), b.q_upper, np.pi)
    dq_lo = np.where(np.isfinite(b.dq_lower), b.dq_lower, -2.0)
    dq_hi = np.where(np.isfinite(b.dq_upper), b.dq_upper, 2.0)
    return pb.JointBounds(q_lo, q_hi, vel * dq_lo, vel * dq_hi, b.joint_names)


def declared(r: pb.Robot, w: float, frac: float, push: float = PUSH) -> Uncertainty:
    return Uncertainty.for_robot(
        r,
        scale=(1 - w, 1 + w),
        payload_mass=frac * moving_mass(r),
        com_lower=(-0.02,) * 3,
        com_upper=(0.02,) * 3,
        pickup=True,
        push=push * np.where(np.isfinite(r.effort_limit), r.effort_limit, 0.0),
        q_error=Q_ERR,
        dq_error=DQ_ERR,
    )


def choose_set(
    name: str,
    probes: int = PROBES,
    probe_seed: int = PROBE_SEED,
    timing: tuple[float, float] = (0.0, 0.0),
    scales: tuple[float, ...] = SCALES,
    pushes: tuple[float, ...] = PUSHES,
) -> dict[str, Any]:
    """The largest payload fraction, then with pushes if a set passes with them, then the largest scale range of
    the grids whose design passes the braking check (every joint's margin > 0) and whose certificate accepts at
    least ``PROBE_SHARE`` of ``probes`` probe trials drawn with ``probe_seed`` (not the campaign's seed; a set whose braking
    margin is positive but tiny passes check 3 and then refuses every motion); the smallest set of the grids if
    none does (then every trial is refused). ``timing``: the declared (late, delay) of the sets searched; ``scales``
    and ``pushes``: the grids searched (the campaign's by default; :func:`frontier_table` gives one scale each)."""
    r = load(name)
    bounds = campaign_bounds(r)
    t0 = time.perf_counter()
    for frac in PAYLOADS:
        for push in pushes:
            for w in scales:
                u = dataclasses.replace(declared(r, w, frac, push), late=timing[0], delay=timing[1])
                design = SafetyFilter(r, bounds, u, T, drift=DRIFT).design
                if not (design.margin > 0).all():
                    continue
                accepted = 0
                for i in range(probes):
                    des, q0, dq0 = draw_trial(name, bounds, i, probe_seed)[:3]
                    accepted += certify(r, bounds, u, des, q0, dq0, T, duration=1.0, design=design, remedies=False).ok
                if accepted >= PROBE_SHARE * probes:
                    return dict(arm=name, w=w, frac=frac, push=push, passes=True, search_s=time.perf_counter() - t0,
                                payload_kg=frac * moving_mass(r), moving_mass=moving_mass(r),
                                probes_accepted=f"{accepted}/{probes}")  # fmt: skip
    return dict(arm=name, w=scales[-1], frac=0.0, push=0.0, passes=False, search_s=time.perf_counter() - t0,
                payload_kg=0.0, moving_mass=moving_mass(r))  # fmt: skip


def draw_trial(name: str, bounds: pb.JointBounds, index: int, seed: int):  # type: ignore[no-untyped-def]
    """The desired motion, start and random stream of trial ``(seed, arm, index)``: (des, q0, dq0, rng)."""
    rng = np.random.default_rng([seed, ARM_NAMES.index(ROTOR.get(name, (name,))[0]), index])
    des = pb.SumOfSines.within(
        bounds, float(rng.uniform(0.5, 0.95)), float(rng.uniform(0.3, 0.9)), period=float(rng.uniform(1, 3)),
        phase=rng.uniform(0, 2 * np.pi, bounds.nv),
    )  # fmt: skip
    q0, dq0, _ = des(0.0)
    return des, q0, dq0, rng


def holding_payload(name: str, w: float, effort_fraction: float = 0.9) -> float:
    """The largest payload (fraction of the moving mass) whose heaviest plant of the scale range ±``w`` still holds
    itself everywhere within ``effort_fraction`` of the effort limits, by Propositions 6–7 (check 2 of the
    certificate): what gravity alone allows, beside what the certificate passes."""
    from pinbarrier.safety.holding import largest_payload

    r = load(name)
    return largest_payload(r, declared(r, w, 0.0, 0.0), effort_fraction * r.effort_limit) / moving_mass(r)


@functools.cache
def _arm(
    name: str, w: float, frac: float, push: float, late: float = 0.0, delay: float = 0.0
) -> tuple[pb.Robot, pb.JointBounds, Uncertainty, Any]:
    r = load(name)
    bounds = campaign_bounds(r)
    u = dataclasses.replace(declared(r, w, frac, push), late=late, delay=delay)
    return r, bounds, u, SafetyFilter(r, bounds, u, T, drift=DRIFT).design


def _feasible(plants: list[pb.Robot], des, duration: float, limit: np.ndarray) -> bool:  # type: ignore[no-untyped-def]
    for t in np.arange(0.0, duration + 1e-12, 0.005):
        q, dq, ddq = des(float(t))
        for p in plants:
            if (np.abs(p.inverse_dynamics(q, dq, ddq)) > 0.9 * limit).any():
                return False
    return True


def _rms(res) -> float:  # type: ignore[no-untyped-def]
    return float(np.sqrt(np.mean((res.q - res.q_d) ** 2)))


def run_trial(job: tuple[Any, ...]) -> dict[str, Any]:
    """One trial (see the module docstring); ``job = (arm, w, frac, push, index, seed, duration[, plant])``; with
    ``plant = "mujoco"`` the same trial's certified run on MuJoCo plants of the same parameters, nothing else."""
    name, w, frac, push, index, seed, duration = job[:7]
    plant_kind = job[7] if len(job) > 7 else "pinocchio"
    r, bounds, u, design = _arm(name, w, frac, push, *(TIMED if plant_kind == "timed" else (0.0, 0.0)))
    des, q0, dq0, rng = draw_trial(name, bounds, index, seed)
    corner = rng.random() < 0.5
    p1 = r.with_parameters(u.sample_plant(r, rng, corner=corner))
    p2 = r.with_parameters(u.sample_plant(r, rng, corner=corner)) if rng.random() < 0.5 else p1
    t_switch = float(rng.uniform(0.2, 0.8)) * duration
    ext = _pulses(u.push, rng.uniform(0, 6, r.nv)) if rng.random() < 0.5 else None
    loop_seed = int(rng.integers(2**31))
    row: dict[str, Any] = dict(arm=name, index=index, seed=seed, duration=duration, w=w, frac=frac, push=push,
                               plant=plant_kind)  # fmt: skip
    limit = np.where(np.isfinite(r.effort_limit), r.effort_limit, np.inf)
    row["feasible"] = _feasible([p1, p2] if p2 is not p1 else [p1], des, duration, limit)
    t0 = time.perf_counter()
    quick: dict[str, Any] = {}
    if QUICK_FLOOR == "off":
        quick = {"quick_path": False}
    elif QUICK_FLOOR is not None:
        quick = {"quick_path": True, "quick_floor": float(QUICK_FLOOR)}
    cert = certify(r, bounds, u, des, q0, dq0, T, duration=duration, design=design, remedies=False, **quick)
    row["cert_s"] = time.perf_counter() - t0
    row["accepted"] = bool(cert.ok)
    row["refusal"] = sorted({f.check for f in cert.findings}) if not cert.ok else []
    if not cert.ok:
        return row

    def plant_at(t: float) -> pb.Robot:
        return p1 if t < t_switch else p2

    noise = (u.q_error, u.dq_error)
    if plant_kind == "mujoco":
        from pinbarrier.mujoco_plant import MujocoPlant

        try:
            m1 = MujocoPlant(p1)
            m2 = MujocoPlant(p2) if p2 is not p1 else m1
        except pb.PinbarrierError as exc:  # e.g. MuJoCo refuses pybullet's xarm6 (inertia breaks A + B >= C)
            row["mujoco_error"] = str(exc).splitlines()[0][-160:]
            return row
        res = run_loop(pb.make_controller("barrier", r, bounds), cert.safety_filter,
                       lambda t: m1 if t < t_switch else m2, bounds, des, q0, dq0, duration, T, push=ext, noise=noise,
                       rng=np.random.default_rng(loop_seed), integrate=lambda p, q, dq, tau, h: p.step(q, dq, tau, h))  # fmt: skip
        row["certified"] = dict(crossed=res.crossings > 0, finite=bool(res.finite), uncertified=int(res.uncertified),
                                worst_margin=float(res.worst_margin))  # fmt: skip
        return row
    if plant_kind == "timed":  # samples from 0.5 T to T + late apart, torques delayed up to delay (Theorem 3)
        late, delay = TIMED
        g = np.random.default_rng([loop_seed, 1])
        res = run_loop(pb.make_controller("barrier", r, bounds), cert.safety_filter, plant_at, bounds, des, q0, dq0,
                       duration, T, push=ext, noise=noise, rng=np.random.default_rng(loop_seed),
                       timing=lambda k: (T * g.uniform(0.5, 1.0) if g.random() < 0.3 else T + late * g.random(),
                                         delay * g.random()))  # fmt: skip
        row["certified"] = dict(crossed=res.crossings > 0, finite=bool(res.finite), uncertified=int(res.uncertified),
                                worst_margin=float(res.worst_margin))  # fmt: skip
        return row
    runs = {
        "certified": ("barrier", cert.safety_filter),
        "barrier": ("barrier", None),
        "slotine_li": ("slotine_li", None),
        "del_prete": ("del_prete", None),
    }
    for key, (law, layer) in runs.items():
        gains = {"control_period": T} if law == "del_prete" else {}
        res = run_loop(pb.make_controller(law, r, bounds, **gains), layer, plant_at, bounds, des, q0, dq0, duration, T,
                       push=ext, noise=noise, rng=np.random.default_rng(loop_seed))  # fmt: skip
        row[key] = dict(crossed=res.crossings > 0, finite=bool(res.finite), uncertified=int(res.uncertified),
                        clipped=int(res.clipped), rms=_rms(res) if res.finite else None,
                        worst_margin=float(res.worst_margin), one_torque=int(res.one_torque))  # fmt: skip
    return row


def _choose_set_job(job: tuple[str, int, int, tuple[float, float]]) -> dict[str, Any]:
    return choose_set(*job)


def _key(row: dict[str, Any]) -> tuple[Any, ...]:
    return (row["arm"], row["index"], row["seed"], row["duration"], row.get("plant", "pinocchio"))


def campaign(
    arms: list[str],
    trials: int,
    duration: float,
    seed: int,
    workers: int,
    cache: Path,
    mujoco: int = 0,
    first: int = 0,
    timed: int = 0,
    timed_sets: bool = False,
) -> None:
    rows = read_rows(cache)
    sets_path = cache.with_suffix(".sets.json")
    sets = json.loads(sets_path.read_text()) if sets_path.is_file() else {}
    missing = [(name, PROBES, PROBE_SEED, TIMED if timed_sets else (0.0, 0.0)) for name in arms if name not in sets]
    if missing:  # the set searches, in parallel: each is tens of seconds to minutes
        with mp.get_context("spawn").Pool(max(1, min(workers, len(missing)))) as pool:
            for found in pool.imap_unordered(_choose_set_job, missing):
                sets[found["arm"]] = found
                sets_path.write_text(json.dumps(sets, indent=1))
                print(json.dumps(found), flush=True)
    done = {_key(r) for r in rows if "mujoco_error" not in r}  # a MuJoCo plant that failed to build is retried
    # arm by arm: a worker then reuses each arm's design (choose_design keeps 16; 17 arms in turn would compute
    # one per trial, up to a minute each where the design cuts the payload into 1024 cells)
    jobs = [(a, sets[a]["w"], sets[a]["frac"], sets[a]["push"], i, seed, duration, "pinocchio")
            for a in arms for i in range(first, trials) if (a, i, seed, duration, "pinocchio") not in done]  # fmt: skip
    jobs += [(a, sets[a]["w"], sets[a]["frac"], sets[a]["push"], i, seed, duration, "mujoco")
             for a in arms for i in range(mujoco) if (a, i, seed, duration, "mujoco") not in done]  # fmt: skip
    jobs += [(a, sets[a]["w"], sets[a]["frac"], sets[a]["push"], i, seed, duration, "timed")
             for a in arms for i in range(timed) if (a, i, seed, duration, "timed") not in done]  # fmt: skip
    print(f"{len(jobs)} trials to run ({len(done)} cached)", flush=True)
    with cache.open("a") as out:
        if workers > 1:
            with mp.get_context("spawn").Pool(workers) as pool:
                for row in pool.imap_unordered(run_trial, jobs):
                    out.write(json.dumps(row) + "\n")
                    out.flush()
        else:
            for job in jobs:
                out.write(json.dumps(run_trial(job)) + "\n")
                out.flush()


def read_rows(cache: Path) -> list[dict[str, Any]]:
    """The cache's rows, the last one of each trial (a retried trial appends a row)."""
    rows = [json.loads(x) for x in cache.read_text().splitlines()] if cache.is_file() else []
    return list({_key(r): r for r in rows}.values())


def table(cache: Path, arms: list[str] | None = None) -> str:
    rows = read_rows(cache)
    sets = json.loads(cache.with_suffix(".sets.json").read_text())
    names = [a for a in (arms or ARM_NAMES) if any(r["arm"] == a for r in rows)]
    out = [
        "| arm | declared set: scale, payload (of moving mass), push | payload holding allows | trials | feasible "
        "| accepted of feasible "
        "| refused by | crossed (certified) | non-finite | runs with an uncertified sample | RMS certified / SL "
        "| RMS certified / barrier alone | crossed: barrier alone, SL, del_prete | MuJoCo plant: crossed (certified) |",
        "|" + "---|" * 14,
    ]
    for a in names:
        rs = [r for r in rows if r["arm"] == a and r.get("plant", "pinocchio") == "pinocchio"]
        mj_all = [r for r in rows if r["arm"] == a and r.get("plant") == "mujoco" and r["accepted"]]
        mj = [r for r in mj_all if "certified" in r]
        s = sets[a]
        feas, acc, rate, why = _acceptance(rs)

        def ratio(other: str, rows_: list[dict[str, Any]] = acc) -> str:
            v = [r["certified"]["rms"] / r[other]["rms"] for r in rows_
                 if r["certified"]["rms"] is not None and r[other]["rms"] and not r[other]["crossed"]]  # fmt: skip
            return f"{np.median(v):.2f} (n={len(v)})" if v else "–"

        def crossed(key: str, rows_: list[dict[str, Any]] = acc) -> str:
            return f"{sum(r[key]['crossed'] for r in rows_)}"

        pay = f"{s['frac']:.1%} ({s['payload_kg']:.3g} kg of {s['moving_mass']:.3g} kg)"
        out.append(
            f"| {a} | ±{s['w']:.0%}, {pay}, {s['push']:.1%} τmax{'' if s['passes'] else ' (no set of the grids passes)'} "
            f"| {holding_payload(a, s['w']):.0%} | {len(rs)} | {len(feas)} | {rate} | {why} "
            f"| {crossed('certified')} of {len(acc)} | {sum(not r['certified']['finite'] for r in acc)} "
            f"| {sum(r['certified']['uncertified'] > 0 for r in acc)} | {ratio('slotine_li')} | {ratio('barrier')} "
            f"| {crossed('barrier')}, {crossed('slotine_li')}, {crossed('del_prete')} "
            f"| {sum(r['certified']['crossed'] for r in mj)} of {len(mj)}, non-finite "
            f"{sum(not r['certified']['finite'] for r in mj)}"
            f"{_mujoco_note([r for r in mj_all if 'mujoco_error' in r])} |"
        )
    return "\n".join(out)


def _acceptance(rs: list[dict[str, Any]]) -> tuple[list[dict[str, Any]], list[dict[str, Any]], str, str]:
    """Of one arm's trials: the feasible ones, the accepted ones, "accepted of feasible" and what refused the rest."""
    feas = [r for r in rs if r["feasible"]]
    acc = [r for r in rs if r["accepted"]]
    acc_f = [r for r in feas if r["accepted"]]
    why: dict[str, int] = {}
    for r in feas:
        for c in r["refusal"]:
            why[c] = why.get(c, 0) + 1
    rate = f"{len(acc_f)}/{len(feas)} ({len(acc_f) / len(feas):.0%})" if feas else "–"
    return feas, acc, rate, ", ".join(f"{k} {v}" for k, v in sorted(why.items())) or "–"


def timed_table(cache: Path, arms: list[str] | None = None) -> str:
    """The "timed" trials (Theorem 3): the campaign's sets with late = delay = T/2 declared, the certified law in a
    loop whose samples come 0.5 T to 1.5 T apart and whose torques arrive up to T/2 after their sample."""
    rows = [r for r in read_rows(cache) if r.get("plant") == "timed"]
    names = [a for a in (arms or ARM_NAMES) if any(r["arm"] == a for r in rows)]
    if not names:
        return ""
    out = ["| arm | timed trials | feasible | accepted of feasible | refused by | crossed | non-finite "
           "| runs with an uncertified sample |", "|" + "---|" * 8]  # fmt: skip
    for a in names:
        rs = [r for r in rows if r["arm"] == a]
        feas, acc, rate, why = _acceptance(rs)
        out.append(
            f"| {a} | {len(rs)} | {len(feas)} | {rate} | {why} "
            f"| {sum(r['certified']['crossed'] for r in acc)} of {len(acc)} | {sum(not r['certified']['finite'] for r in acc)} "
            f"| {sum(r['certified']['uncertified'] > 0 for r in acc)} |"
        )  # fmt: skip
    return "\n".join(out)


def _mujoco_note(refused: list[dict[str, Any]]) -> str:
    """Why the MuJoCo plant was not built, from the rows' errors (none: empty)."""
    if not refused:
        return ""
    err = refused[0]["mujoco_error"]
    why = "continuous joints" if "continuous" in err else "MuJoCo refuses the URDF" if "could not load" in err else err
    return f" ({len(refused)} refused: {why})"


def margins(names: list[str]) -> None:
    """Braking margins of the design (positive = certifiable) over the set search's grids, per arm: the campaign's
    bounds, sensor errors and centre box (:func:`choose_set` before its probe trials)."""
    for name in names:
        r = load(name)
        bounds = campaign_bounds(r)
        for frac in PAYLOADS:
            for push in PUSHES:
                for w in SCALES:
                    m = SafetyFilter(r, bounds, declared(r, w, frac, push), T).design.margin
                    verdict = "passes" if (m > 0).all() else "fails"
                    print(f"{name} scale ±{w:.2f} payload {frac:.3f} push {push:.4f}: {verdict}, "
                          f"smallest margin {m.min():.3g} rad/s² ({r.joint_names[int(m.argmin())]})", flush=True)  # fmt: skip


FACTORS = (1.0, 1.25, 1.5, 2.0, 3.0)  # --sampled: the sampled errors times each factor, a bound that loose


def sampled_least_box(name: str, frac: float, w: float = 0.02, plants: int = 200) -> dict[str, Any]:
    """:func:`pinbarrier.safety.sampled.sampled_braking` for one arm: links ±w, a payload of ``frac`` of the moving
    mass, no push, the campaign's bounds, each of :data:`FACTORS` on the sampled errors."""
    from pinbarrier.safety.sampled import one_torque_braking, sampled_braking

    r = load(name)
    sf = SafetyFilter(r, campaign_bounds(r), declared(r, w, frac, 0.0), T)
    out = sampled_braking(sf.plant_set, sf.bounds, plants, FACTORS)
    one = one_torque_braking(sf.plant_set, sf.bounds, plants)
    return {"arm": name, "payload": frac, "links": w, "states": out[0].states, "fits": {x.factor: x.fits for x in out},
            "leaves": out[0].leaves, "worst_effort_share": out[0].effort_share, "margin": float(sf.design.margin.min()),
            "one_torque": one.braked, "one_torque_decel": one.deceleration}  # fmt: skip


def sampled_table(names: list[str], fractions: list[float]) -> str:
    """:func:`sampled_least_box` for each arm and payload, as a markdown table."""
    rows = ["| arm | payload (of moving mass) | design states whose sampled least box fits the effort, leaves it | largest effort "
            "share of those boxes (Proposition 5) | largest factor on the sampled errors that still fits at every "
            "state | one torque brakes every joint (design states) | its least common deceleration [rad/s²] | the "
            "certificate's smallest braking margin [rad/s²] |", "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for name in names:
        for frac in fractions:
            x = sampled_least_box(name, frac)
            n, fits = x["states"], x["fits"]
            share = f"{x['worst_effort_share']:.2f}" if fits[1.0] else "–"
            factor = max((k for k in FACTORS if fits[k] == n), default=None)
            rows.append(f"| {name} | {frac:.0%} | {fits[1.0]} of {n}, {x['leaves']} | {share} | "
                        f"{'none' if factor is None else f'{factor:g}'} | {x['one_torque']} of {n} | "
                        f"{x['one_torque_decel']:.3g} | {x['margin']:.3g} |")  # fmt: skip
            print(rows[-1], flush=True)
    return "\n".join(rows)


def _frontier_job(job: tuple[str, float]) -> dict[str, Any]:
    return choose_set(job[0], scales=(job[1],), pushes=(0.0,))


def frontier_table(names: list[str], workers: int) -> str:
    """Each arm's largest payload per links' scale range (no push), by the set search's rule (braking check and
    ``PROBE_SHARE`` of the probe trials): what the campaign's one set per arm trades away."""
    jobs = [(a, w) for a in names for w in SCALES]
    with mp.get_context("spawn").Pool(max(1, workers)) as pool:
        found = {(x["arm"], x["w"]): x for x in pool.imap_unordered(_frontier_job, jobs)}
    head = " | ".join(f"links ±{w:.0%}" for w in SCALES)
    rows = [f"| arm | {head} |", "|---|" + "---|" * len(SCALES)]
    for a in names:
        cells = []
        for w in SCALES:
            x = found[(a, w)]
            cells.append(f"{x['frac']:.2%} ({x['payload_kg']:.3g} kg)" if x["passes"] else "none")
        rows.append(f"| {a} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def holding_table(names: list[str], w: float = 0.02, effort_fraction: float = 0.9) -> str:
    """What gravity allows each arm (links ±``w``, the campaign's bounds and centre box), from both sides: the payload
    Proposition 6 passes (the certificate's check 2) and the payload above which a plant that
    :func:`pinbarrier.safety.holding_need` found cannot hold itself within ``effort_fraction`` of its effort limits
    (the search's need is exact: no bound can pass above it); and at 10 % payload, Proposition 6's bound over that
    need on the joint it loads most."""
    from pinbarrier.safety.holding import lever_bound, payload_held, subtree_bound

    rows = ["| arm | payload Propositions 6–7 pass (of moving mass) | no holding bound passes above (search) | at 10 %: "
            "most loaded joint, Proposition 6 / need found | Proposition 7 / need found | search time [s] |",
            "|---|---|---|---|---|---|"]  # fmt: skip
    for name in names:
        r, b = load(name), campaign_bounds(load(name))
        mass = moving_mass(r)
        room = effort_fraction * r.effort_limit
        t0 = time.perf_counter()
        hn = holding_need(r, declared(r, w, 0.5, 0.0), b)  # a heavy payload, so that the search looks where it weighs
        dt = time.perf_counter() - t0
        if hn is None:
            rows.append(f"| {name} | {holding_payload(name, w, effort_fraction):.1%} | – (not revolute) | – | – | – |")
            continue
        cap = payload_held(hn, room) / mass
        u10 = declared(r, w, 0.1, 0.0)
        links, per_kg = lever_bound(r, u10)
        p6, p7, need = links + u10.payload_mass * per_kg, subtree_bound(r, u10), holding_need(r, u10, b).need
        j = int(np.argmax(p6))
        rows.append(f"| {name} | {holding_payload(name, w, effort_fraction):.1%} | {cap:.1%} | "
                    f"{r.joint_names[j]}: {p6[j]:.4g} / {need[j]:.4g} = {p6[j] / max(need[j], 1e-12):.3f} | "
                    f"{p7[j]:.4g} / {need[j]:.4g} = {p7[j] / max(need[j], 1e-12):.3f} | {dt:.2f} |")  # fmt: skip
        print(rows[-1], flush=True)
    return "\n".join(rows)


def bounds_demo() -> None:
    """Lemma 2 alone against Lemma 3 on the 2-link arm at q = 0, against the worst of sampled corner plants."""
    import itertools

    from pinbarrier.safety.plant_set import PlantSet, acceleration_error

    r = load("two_link")
    u = Uncertainty.for_robot(r)
    ps = PlantSet(r, u)
    q = np.zeros(2)
    t = ps.terms(q, q)
    eb = ps.model_error(t, ps.theta_center, np.array([51.0, 276.0]))
    cs = acceleration_error(t.N, eb.rho, u.sigma, u.scale[1])
    worst = np.zeros(2)
    for s in itertools.product(u.scale, repeat=2):
        Mp, hp = (t.M_link * np.array(s)).sum(2), (t.h_link * np.array(s)).sum(1)
        for sg in itertools.product([-1.0, 1.0], repeat=2):
            a = eb.a_box * np.array(sg)
            worst = np.maximum(worst, np.abs(np.linalg.solve(Mp, eb.M_hat @ a + eb.h_hat - hp) - a))
    print(f"2-link, q = 0, |a*| <= {eb.a_box.round(1)}: Lemma 2 {cs.round(1)}, Lemma 2+3 {eb.eps_model.round(1)}, "
          f"worst corner plant and command {worst.round(1)} rad/s²")  # fmt: skip


def timing(names: list[str]) -> None:
    """Certificate of a 5 s run (design included, and with the design reused) and one filter step, per arm;
    ``arm@fraction`` declares that payload (of the moving mass; e.g. ``ur5@0.1``, whose design takes the second
    route), else none."""
    import pinocchio as pin

    for label in names:
        name, _, frac = label.partition("@")
        r = load(name)
        w, vel = ARMS.get(name, (0.02, VEL))
        b0 = pb.JointBounds.from_robot(r, margin=0.05)
        bounds = pb.JointBounds(b0.q_lower, b0.q_upper, vel * b0.dq_lower, vel * b0.dq_upper, b0.joint_names)
        u = declared(r, w, float(frac or 0.0))
        des = pb.SumOfSines.within(bounds, 0.8, 0.3)
        q0, dq0, _ = des(0.0)
        t0 = time.perf_counter()
        cert = certify(r, bounds, u, des, q0, dq0, T, duration=5.0, remedies=False)
        t_full = time.perf_counter() - t0
        t0 = time.perf_counter()
        certify(r, bounds, u, des, q0, dq0, T, duration=5.0, design=cert.design, remedies=False)
        t_reuse = time.perf_counter() - t0
        sf = cert.safety_filter
        reps = 200
        t0 = time.perf_counter()
        for _ in range(reps):
            sf.step(q0, dq0, np.zeros(r.nv), r.theta)
        t_step = (time.perf_counter() - t0) / reps
        qc = r.configuration(q0)
        t0 = time.perf_counter()
        for _ in range(reps):
            pin.computeJointTorqueRegressor(r.model, r.data, qc, dq0, dq0)
        t_reg = (time.perf_counter() - t0) / reps
        print(f"{label:9s} certificate of a 5 s run: {t_full:.2f} s (design included), {t_reuse:.2f} s (design reused); "
              f"filter step {1e3 * t_step:.2f} ms = {t_step / t_reg:.0f}× one computeJointTorqueRegressor "
              f"({1e6 * t_reg:.1f} µs); certified: {cert.ok}; design states on the second route: "
              f"{int(cert.design.one_torque.sum())}", flush=True)  # fmt: skip


def _pulses(level: np.ndarray, phase: np.ndarray):  # type: ignore[no-untyped-def]
    """Square pulses at the declared bound on every joint."""
    return lambda t: level * np.sign(np.sin(30 * t + phase))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trials", type=int, default=100, help="trials per arm")
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--first", type=int, default=0, help="first trial index (split a long run over processes)")
    ap.add_argument("--mujoco", type=int, default=0, help="trials per arm also run on the MuJoCo plant (certified)")
    ap.add_argument(
        "--timed", type=int, default=0, help="trials per arm with a declared and jittered timing (certified)"
    )
    ap.add_argument("--timed-sets", action="store_true", help="search the sets with that timing declared (new cache)")
    ap.add_argument("--arms", nargs="+", default=list(ARM_NAMES))
    ap.add_argument("--cache", type=Path, default=ROOT / ".cache" / "certified_campaign.jsonl")
    ap.add_argument("--drift", choices=("constant", "torque-free"), default=None,
                    help="A2's form for the designs (default: constant; run v14 used torque-free)")  # fmt: skip
    ap.add_argument("--quick-floor", type=float, default=None, metavar="KAPPA",
                    help="certified runs with the quick path on the box max(|a*|, KAPPA cA) (use a new cache)")  # fmt: skip
    ap.add_argument("--no-quick-path", action="store_true",
                    help="certified runs with the search alone (the default before QUICK_FLOOR; use a new cache)")  # fmt: skip
    ap.add_argument("--table", action="store_true", help="only print the table from the cache")
    ap.add_argument("--margins", action="store_true", help="only print the braking margins over a grid of sets")
    ap.add_argument("--bounds-demo", action="store_true", help="only compare the error bounds on the 2-link arm")
    ap.add_argument("--timing", action="store_true", help="only time the certificate and the filter step")
    ap.add_argument("--holding", action="store_true", help="only print what gravity allows each arm, from both sides")
    ap.add_argument("--frontier", action="store_true", help="only print each arm's largest payload per scale range")
    ap.add_argument(
        "--sampled", nargs="*", type=float, metavar="FRACTION",
        help="only print the least braking box with sampled errors, and what one torque per design state does (default payloads 0.05 0.1 of the moving mass)",
    )  # fmt: skip
    args = ap.parse_args()
    if args.drift is not None:  # before any worker starts: they read it at import
        global DRIFT
        DRIFT = os.environ["PINBARRIER_CAMPAIGN_DRIFT"] = args.drift
    if args.quick_floor is not None or args.no_quick_path:
        if args.quick_floor is not None and args.no_quick_path:
            ap.error("--quick-floor is the quick path's floor: not with --no-quick-path")
        global QUICK_FLOOR
        QUICK_FLOOR = os.environ["PINBARRIER_CAMPAIGN_QUICK_FLOOR"] = (
            "off" if args.no_quick_path else str(args.quick_floor)
        )
    if args.sampled is not None:
        print(sampled_table(args.arms, args.sampled or [0.05, 0.1]))
        return
    if args.frontier:
        print(frontier_table(args.arms, args.workers))
        return
    if args.holding:
        print(holding_table(args.arms))
        return
    if args.timing:
        timing([a for a in args.arms if a.partition("@")[0] in ARMS] if args.arms != list(ARM_NAMES) else list(ARMS))
        return
    if args.bounds_demo:
        bounds_demo()
        return
    if args.margins:
        margins(args.arms)
        return
    if not args.table:
        args.cache.parent.mkdir(parents=True, exist_ok=True)
        campaign(args.arms, args.trials, args.duration, args.seed, args.workers, args.cache, args.mujoco, args.first,
                 args.timed, args.timed_sets)  # fmt: skip
    print(table(args.cache, args.arms))
    print(timed_table(args.cache, args.arms))


if __name__ == "__main__":
    main()
