"""Cost of the certified safety layer per sample, against the code of another commit.

    python benchmarks/filter_step.py                      # this checkout only
    python benchmarks/filter_step.py --against REV        # alternate with REV (a git worktree is made in /tmp)
    python benchmarks/filter_step.py --against REV --law  # also the whole certified law and 10 s runs

"Panda loop": ``SafetyFilter.step`` on the inputs it had along ``perf.py``'s certified Panda motion (1 s of
``pb.track``, recorded and replayed in order, with their ``successor`` flags), the default filter, the search
alone (``shortcut=False`` and ``quick=False``, where the checkout has them: the default filter before the
shortcut) and the quick path (``quick=True``, where the checkout has it: the default since it has QUICK_FLOOR),
as a multiple of one
``pinocchio.computeJointTorqueRegressor`` call timed in the same process (interleaved best-of-7 timing, as
``benchmarks/perf.py``). With ``--states``, first for each arm the certified law's ``Controller.step`` and
``SafetyFilter.step`` alone at ``perf.py``'s random states and declared set (see :func:`measure`). With
``--against``, the two checkouts run in alternating processes, ``--rounds`` times each, and the table gives every
round (the machine's load moves both alike). With ``--law``, a second table: the certified law's
``Controller.step`` at the samples of perf.py's certified run (``loop_states``) and the barrier law's at perf.py's
random states, per regressor call, and perf.py's 10 s Panda runs of both laws (simulated s per wall s, best of 3).
"""

from __future__ import annotations

import argparse
import inspect
import itertools
import json
import os
import subprocess
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ARMS = ("two_link", "ur5", "panda")


def measure(at_states: bool = False) -> dict[str, dict[str, float]]:
    """This checkout's ratios (run inside the checkout's own process); ``at_states``: also at perf.py's random states
    (most of them not certified: where the box certifies none, the filter's second route solves a linear program
    of milliseconds, since v12, so these columns then time that route)."""
    import pinocchio as pin
    from perf import best_times, certified_set, cycling_step, robot, states

    import pinbarrier as pb
    from pinbarrier.controllers import make_controller

    out = {}
    for name in ARMS if at_states else ():
        r = robot(name)
        bounds = pb.JointBounds.from_robot(r, margin=0.05)
        xs = states(bounds, 64, seed=1)
        q, dq, _, _, ddq_d = xs[0]
        law = make_controller("certified", r, bounds, uncertainty=certified_set(r))
        pool = itertools.cycle(xs)

        def filter_step(sf=law.safety, pool=pool):  # type: ignore[no-untyped-def]
            x = next(pool)
            return sf.step(x[0], x[1], x[4])

        t = best_times(
            {
                "floor": lambda r=r, q=q, dq=dq, a=ddq_d: pin.computeJointTorqueRegressor(r.model, r.data, q, dq, a),
                "law": cycling_step(law, xs),
                "filter": filter_step,
            },
            2000,
            7,
        )
        out[name] = {"law": t["law"] / t["floor"], "filter": t["filter"] / t["floor"], "filter_us": 1e6 * t["filter"]}
    out["loop"] = loop_step()
    return out


LoopInput = tuple[np.ndarray, np.ndarray, np.ndarray, bool]  # q, dq, tau_nominal, successor


@contextmanager
def recorded_loop_inputs() -> Iterator[list[LoopInput]]:
    """``SafetyFilter.step``'s inputs from a control loop while the block runs, in order (the certificate's samples,
    which give a* instead of a nominal torque, are left out)."""
    from pinbarrier.safety import SafetyFilter

    inputs: list[LoopInput] = []
    step = SafetyFilter.step

    def spy(self, q, dq, a_star=None, theta_hat=None, *, tau_nominal=None, successor=False):  # type: ignore[no-untyped-def]
        if tau_nominal is not None:
            inputs.append((np.array(q), np.array(dq), np.array(tau_nominal), bool(successor)))
        return step(self, q, dq, a_star, theta_hat, tau_nominal=tau_nominal, successor=successor)

    SafetyFilter.step = spy  # type: ignore[method-assign]
    try:
        yield inputs
    finally:
        SafetyFilter.step = step  # type: ignore[method-assign]


def replaying(sf: Any, loop: list[LoopInput]) -> Callable[[], Any]:
    """One call of ``sf.step`` per call, on the recorded inputs in turn (cycling)."""
    pool = itertools.cycle(loop)

    def one() -> Any:
        q, dq, tau, succ = next(pool)
        return sf.step(q, dq, tau_nominal=tau, successor=succ)

    return one


def loop_step() -> dict[str, float]:
    """``SafetyFilter.step`` replayed on its inputs along perf.py's certified Panda motion (see the docstring)."""
    import pinocchio as pin
    from perf import best_times, certified_set, robot

    import pinbarrier as pb
    from pinbarrier.safety import SafetyFilter

    r = robot("panda")
    b = pb.JointBounds.from_robot(r, margin=0.05)
    half = pb.JointBounds(b.q_lower, b.q_upper, 0.5 * b.dq_lower, 0.5 * b.dq_upper, r.joint_names)
    u = certified_set(r)
    with recorded_loop_inputs() as loop:
        res = pb.track(r, pb.SumOfSines.within(half, 0.8, 0.5), duration=1.0, controller="certified", bounds=half,
                       plant=r.with_payload(u.payload_mass), uncertainty=u)  # fmt: skip
    assert res.meta["certified"] and len(loop) >= 900, (res.meta["certified"], len(loop))
    filters = {"filter": SafetyFilter(r, half, u, 1e-3)}  # the design the run used (choose_design keeps it)
    params = inspect.signature(SafetyFilter).parameters
    if "shortcut" in params:  # the search alone, where the checkout has the shortcut (and the quick path)
        off = {"quick": False} if "quick" in params else {}
        filters["search"] = SafetyFilter(r, half, u, 1e-3, shortcut=False, **off)
    if "quick" in params:  # the quick path (the default since QUICK_FLOOR; opt-in before) where the checkout has it
        filters["quick"] = SafetyFilter(r, half, u, 1e-3, quick=True)

    q, dq = loop[0][0], loop[0][1]
    z = np.zeros(r.nv)
    cands = {"floor": lambda: pin.computeJointTorqueRegressor(r.model, r.data, q, dq, z)}
    cands.update({k: replaying(sf, loop) for k, sf in filters.items()})
    t = best_times(cands, 1000, 7)
    out = {"law": float("nan"), "filter": t["filter"] / t["floor"], "filter_us": 1e6 * t["filter"]}
    for k in ("search", "quick"):
        out[k] = t[k] / t["floor"] if k in t else float("nan")
        out[f"{k}_us"] = 1e6 * t[k] if k in t else float("nan")
    return out


def law_and_runs() -> dict[str, float]:
    """The certified and the barrier law's steps on the Panda per regressor call (perf.py's states: the samples of
    its certified run, its random states) and its 10 s runs' speed (perf.py's simulation table's two rows)."""
    import time

    import pinocchio as pin
    from perf import best_times, certified_motion, cycling_step, loop_states, robot, simulation_runs, states

    import pinbarrier as pb
    from pinbarrier.controllers import make_controller

    r = robot("panda")
    half, _, u = certified_motion(r)
    xs = loop_states(r)
    b = pb.JointBounds.from_robot(r, margin=0.05)
    q, dq, z = xs[0][0], xs[0][1], np.zeros(r.nv)
    t = best_times(
        {
            "floor": lambda: pin.computeJointTorqueRegressor(r.model, r.data, q, dq, z),
            "certified": cycling_step(make_controller("certified", r, half, uncertainty=u), xs),
            "barrier": cycling_step(make_controller("barrier", r, b), states(b, 64, seed=1)),
        },
        1000,
        5,
    )
    out = {"certified": t["certified"] / t["floor"], "barrier": t["barrier"] / t["floor"], "floor_us": 1e6 * t["floor"]}
    table = simulation_runs(r)  # perf.py's runs, their settings in one place
    runs = {"certified": table["certified, a certified motion"], "barrier": table["barrier"]}
    for law, (desired, kw) in runs.items():
        pb.track(r, desired, duration=0.05, **kw)  # warm-up (the design is kept for the runs)
        best = np.inf
        for _ in range(3):
            t0 = time.perf_counter()
            pb.track(r, desired, duration=10.0, **kw)
            best = min(best, time.perf_counter() - t0)
        out[f"{law}_run"] = 10.0 / best
    return out


def run_in(checkout: Path, at_states: bool, law: bool = False) -> dict[str, dict[str, float]]:
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    code = f"import sys; sys.path.insert(0, {str(ROOT / 'benchmarks')!r}); import filter_step, json; "
    call = "filter_step.law_and_runs()" if law else f"filter_step.measure({at_states})"
    code += f"print(json.dumps({call}))"
    res = subprocess.run(
        [sys.executable, "-c", code], cwd=checkout, env=env, capture_output=True, text=True, check=True
    )
    return json.loads(res.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--against", help="a git revision to compare with")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--states", action="store_true", help="also time the steps at perf.py's random states")
    ap.add_argument("--law", action="store_true", help="also the whole certified law's step and 10 s runs")
    args = ap.parse_args()
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout
    sides = [(f"this checkout ({head.strip()})", ROOT)]
    if args.against:
        other = Path("/tmp") / f"pinbarrier_{args.against}"
        if not other.exists():
            subprocess.run(["git", "worktree", "add", "-f", str(other), args.against], cwd=ROOT, check=True,
                           capture_output=True)  # fmt: skip
        sides.insert(0, (args.against, other))
    arms = ARMS if args.states else ()
    print("| code | round | " + "".join(f"{a}: law step / call, filter step / call (µs) | " for a in arms)
          + "Panda loop: filter step / call (µs) | the same, search alone | the same, quick path on |")  # fmt: skip
    print("|" + "---|" * (5 + len(arms)))
    for k in range(args.rounds):
        for label, path in sides:
            t = run_in(path, args.states)
            cells = [f"{t[a]['law']:.1f}, {t[a]['filter']:.1f} ({t[a]['filter_us']:.0f})" for a in arms]
            cells.append(f"{t['loop']['filter']:.1f} ({t['loop']['filter_us']:.0f})")
            for col in ("search", "quick"):
                cells.append(f"{t['loop'][col]:.1f} ({t['loop'][col + '_us']:.0f})")
            print(f"| {label} | {k + 1} | " + " | ".join(cells) + " |", flush=True)
    if not args.law:
        return
    print("\n| code | round | certified step / call | barrier step / call | certified 10 s run | barrier 10 s run |")
    print("|---|---|---|---|---|---|")
    for k in range(args.rounds):
        for label, path in sides:
            t = run_in(path, False, law=True)  # type: ignore[assignment]
            print(f"| {label} | {k + 1} | {t['certified']:.1f} | {t['barrier']:.1f} | {t['certified_run']:.1f}× | "
                  f"{t['barrier_run']:.1f}× |", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
