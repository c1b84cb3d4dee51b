"""Lemma 10 measured: the braking torque one torque per design state certifies for the whole declared set.

    python benchmarks/one_torque_bound.py --payload 0.1 --arms ur5 ur5+rotor panda+rotor

At each of the design's 24 states (the campaign's bounds, links ±2 %, pushes, the payload's centre box ±2 cm, the
payload a fraction of the moving mass), :func:`pinbarrier.safety.one_torque.braking_torque` finds the torque that
decelerates every joint most *for every plant of the set* by Lemma 10 (``docs/theory.md`` §8.2: a bound, with the
payload's centre box cut into ``--cells`` per axis and its mass into ``--mass-cells``), and reports the least such
deceleration over the states. Beside it: the same program over 200 sampled plants' exact accelerations
(:func:`pinbarrier.safety.sampled.one_torque`, a measurement: no bound can do better at a state), and the
certificate's braking margin with its box (the design's, which also covers drift and sensor errors; Lemma 10's
column covers neither). Lemma 10 is not used by the filter: this measures what a layer certifying single torques
could certify, at the design states only.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from certified_campaign import ARM_NAMES, T, campaign_bounds, declared, load

from pinbarrier.safety import SafetyFilter
from pinbarrier.safety.one_torque import braking_torque, one_torque_terms
from pinbarrier.safety.sampled import _sampled_states, one_torque


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--arms", nargs="+", default=[*ARM_NAMES, "ur5+rotor", "panda+rotor", "ur10+rotor"])
    ap.add_argument("--payload", type=float, nargs="+", default=[0.1], help="fractions of the moving mass")
    ap.add_argument("--cells", type=int, default=2)
    ap.add_argument("--mass-cells", type=int, default=2)
    args = ap.parse_args()
    print(
        "| arm | payload | box check's braking margin [rad/s²] | one torque, 200 sampled plants (measured) | one "
        "torque, Lemma 10 (bound) | states where Lemma 10 brakes | s per state |"
    )
    print("|---|---|---|---|---|---|---|")
    for name in args.arms:
        r = load(name)
        for frac in args.payload:
            sf = SafetyFilter(r, campaign_bounds(r), declared(r, 0.02, frac), T)
            sampled, bound, t0 = [], [], time.perf_counter()
            for q, v, _, _, models in _sampled_states(sf.plant_set, sf.bounds, 200, 24, 0):
                sampled.append(one_torque(models, v, r.effort_limit)[1])
                terms = one_torque_terms(sf.plant_set, q, v, args.cells, args.mass_cells)
                bound.append(braking_torque(terms, v, r.effort_limit).deceleration)
            b = np.array(bound)
            per = (time.perf_counter() - t0) / len(b)
            print(f"| {name} | {frac:.0%} | {sf.design.margin.min():.3g} | {min(sampled):.3g} | {b.min():.3g} | "
                  f"{int((b > 0).sum())} of {len(b)} | {per:.2f} |", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
