"""Cost of Lemma 10's second route (``pinbarrier.safety.one_torque``) against an earlier commit's, in one process.

At UR5's 24 design states with the campaign's kind of set at a 10 % payload (links ±2 %, ±2 cm centre box, pushes,
sensor errors): the terms for 16, 128 and 1024 payload cells, and one step of the filter's route with 16 cells only
(the same work in both; this checkout's route then tries the finer cuts where 16 certify nothing). The earlier
``one_torque.py`` is read with ``git show`` and imported beside this checkout's, against the same package (so only
that file differs). Best of 3 rounds, ms per state.

    python benchmarks/one_torque_cost.py --against 85ddc18
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import numpy as np

import pinbarrier as pb
import pinbarrier.safety.one_torque as current
from pinbarrier.safety import SafetyFilter, Uncertainty, moving_mass
from pinbarrier.safety.design import design_states

ROOT = Path(__file__).resolve().parents[1]


def against(rev: str) -> ModuleType:
    """``one_torque.py`` at ``rev``, as a module of this checkout's ``pinbarrier.safety`` (its relative imports)."""
    text = subprocess.run(["git", "show", f"{rev}:pinbarrier/safety/one_torque.py"], cwd=ROOT, check=True,
                          capture_output=True, text=True).stdout  # fmt: skip
    path = Path(tempfile.mkdtemp()) / "one_torque.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location("pinbarrier.safety._one_torque_against", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--against", default="85ddc18")
    args = parser.parse_args()
    old = against(args.against)
    r = pb.Robot.from_example("ur5")
    b = pb.JointBounds.from_robot(r, margin=0.05)
    b = pb.JointBounds(b.q_lower, b.q_upper, 0.5 * b.dq_lower, 0.5 * b.dq_upper, b.joint_names)
    u = Uncertainty.for_robot(r, scale=(0.98, 1.02), payload_mass=0.1 * moving_mass(r), com_lower=(-0.02,) * 3,
                              com_upper=(0.02,) * 3, pickup=True, push=0.002 * r.effort_limit, q_error=1e-4,
                              dq_error=1e-3)  # fmt: skip
    sf = SafetyFilter(r, b, u, 1e-3, box_route=False)
    ps, (A, G_q, G_v) = sf.plant_set, sf._design_args
    states = list(zip(*design_states(b, 24, 0), strict=True))
    errors = np.full(r.nv, 1e-4), np.full(r.nv, 1e-3)
    limit = np.full(r.nv, 50.0)

    def per_state(work: Callable[[np.ndarray, np.ndarray], object], rounds: int = 3) -> float:
        best = np.inf
        for _ in range(rounds):
            t0 = time.perf_counter()
            for q, v in states:
                work(q, v)
            best = min(best, (time.perf_counter() - t0) / len(states))
        return best

    print(f"| per state (UR5, 10 %) | {args.against} | this checkout | ratio |")
    print("|---|---|---|---|")
    for cells in (2, 4, 8):
        t = [per_state(lambda q, v, m=m, c=cells: m.one_torque_terms(ps, q, v, c, 2), 3 if cells < 8 else 1)
             for m in (old, current)]  # fmt: skip
        print(f"| terms, {2 * cells**3} cells | {t[0] * 1e3:.2f} ms | {t[1] * 1e3:.2f} ms | {t[0] / t[1]:.1f}× |")
    finer, current.DESIGN_CELLS = current.DESIGN_CELLS, ()  # the same work in both: 16 cells only
    try:
        t = [per_state(lambda q, v, m=m: m.one_torque_step(ps, q, v, -limit, limit, G_q, G_v, *errors, 1e-3, A,
                                                           np.zeros(r.nv))) for m in (old, current)]  # fmt: skip
    finally:
        current.DESIGN_CELLS = finer
    print(f"| the route's step, 16 cells | {t[0] * 1e3:.2f} ms | {t[1] * 1e3:.2f} ms | {t[0] / t[1]:.1f}× |")


if __name__ == "__main__":
    main()
