"""The compiled kinematic chain (pinbarrier/chain.py) against the Pinocchio calls it replaces, per arm, in one
process: the law's Slotine–Li regressor (two ``computeJointTorqueRegressor`` calls), the safety layer's state terms
(``PlantSet._pinocchio_terms``: one regressor call, ``computeJointJacobians``, one ``getJointJacobian`` per body and
the payload body's motion), and both at one state (what the certified law needs per sample). Each as µs per call
and as a multiple of one regressor call timed in the same run; best of ``--repeats`` interleaved repeats, at random
states (the arms' own ranges, speeds ~ N(0, 1)). A payload of 1 % of the moving mass is declared, so the payload
body's terms are part of the layer's.

    python benchmarks/chain.py [--calls 2000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).parent))
from certified_campaign import load  # the campaign's arms, random:<dof> included
from perf import best_times, machine, table

from pinbarrier.safety import Uncertainty, moving_mass
from pinbarrier.safety.plant_set import PlantSet

ARMS = ("two_link", "ur5", "panda", "kinova", "ur10", "z1", "xarm7", "random:6")


def arm_row(name: str, calls: int, repeats: int) -> list[str]:
    r = load(name)
    chain = r.chain
    assert chain is not None, f"{name}: the chain does not reproduce Pinocchio"
    u = Uncertainty.for_robot(r, scale=(0.98, 1.02), payload_mass=0.01 * moving_mass(r))
    ps = PlantSet(r, u)
    rng = np.random.default_rng(0)
    lo = np.where(np.isfinite(r.lower), r.lower, -np.pi)
    up = np.where(np.isfinite(r.upper), r.upper, np.pi)
    xs = [(rng.uniform(lo, up), *rng.standard_normal((3, r.nv))) for _ in range(64)]
    qcs = [r.configuration(x[0]) for x in xs]
    z = np.zeros(r.nv)
    pool = itertools.cycle(range(len(xs)))

    def state() -> tuple[np.ndarray, ...]:
        k = next(pool)
        return (qcs[k], *xs[k])

    def law_pin() -> object:
        qc, _q, dq, dq_r, ddq_r = state()
        return r.split_regressor(qc, 0.5 * (dq + dq_r), 0.5 * (dq - dq_r), ddq_r)

    def law_chain() -> object:
        _qc, q, dq, dq_r, ddq_r = state()
        return chain.split_regressor(q, 0.5 * (dq + dq_r), 0.5 * (dq - dq_r), ddq_r)

    def layer_pin() -> object:
        _qc, q, dq, _v, _a = state()
        return ps._pinocchio_terms(q, dq)

    def layer_chain() -> object:
        _qc, q, dq, _v, _a = state()
        return ps.raw_terms(q, dq, ps._ws)

    def both_pin() -> object:
        qc, q, dq, dq_r, ddq_r = state()
        r.split_regressor(qc, 0.5 * (dq + dq_r), 0.5 * (dq - dq_r), ddq_r)
        return ps._pinocchio_terms(q, dq)

    def both_chain() -> object:
        _qc, q, dq, dq_r, ddq_r = state()
        ps.law_terms(q, 0.5 * (dq + dq_r), 0.5 * (dq - dq_r), ddq_r, dq)
        return ps.step_terms(q, dq)

    q0, dq0 = qcs[0], xs[0][1]
    cands = {
        "floor": lambda: pin.computeJointTorqueRegressor(r.model, r.data, q0, dq0, z),
        "law_pin": law_pin, "law_chain": law_chain, "layer_pin": layer_pin, "layer_chain": layer_chain,
        "both_pin": both_pin, "both_chain": both_chain,
    }  # fmt: skip
    t = best_times(cands, calls, repeats)
    f = t["floor"]
    row = [name, str(r.nv), f"{1e6 * f:.2f} µs"]
    for k in ("law", "layer", "both"):
        p, c = t[f"{k}_pin"], t[f"{k}_chain"]
        row += [f"{p / f:.2f} ({1e6 * p:.1f})", f"{c / f:.2f} ({1e6 * c:.1f})", f"**{p / c:.2f}**"]
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--arms", nargs="+", default=list(ARMS))
    args = ap.parse_args(argv)
    print(machine(), "\n")
    header = ["arm", "n", "1 regressor call"]
    for k in ("law's regressor", "layer's terms", "both at one state"):
        header += [f"{k}: Pinocchio / call (µs)", "chain / call (µs)", "Pinocchio / chain"]
    print(table(header, [arm_row(a, args.calls, args.repeats) for a in args.arms]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
