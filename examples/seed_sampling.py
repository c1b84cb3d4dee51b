"""Where the printed law fails: the sampled loop, and how that depends on the control period.

    python examples/seed_sampling.py              # ~1-2 min: 2 s runs at T = 1 ms, 0.1 ms, 10 us
    python examples/seed_sampling.py --long       # adds the default cell for 10 s at T = 10 us (~5 min)

The seed scenario (``pinbarrier.seed``: bounds (49), trajectory (48), β, Λ, Γ read as the gain,
θ̂(0) = θ/2) with the printed law ("paper") in the sampled loop, from the ``desired`` and the
``rest_offset`` starts. For each run: how long it ran and its worst velocity margin; for the 1 ms
runs, the per-sample loop gain of the velocity feedback, :math:`T\\beta B'(\\dot q_j)^2 (M^{-1})_{jj}`
(``docs/theory.md`` §4.2), where it first exceeds 2, and the last samples before the stop.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import pinbarrier as pb
from pinbarrier import seed


def run(initial_state: str, T: float, duration: float) -> pb.TrackingResult:
    return seed.run("paper", "sampled", duration=duration, control_period=T, start=initial_state)


def loop_gain(r: pb.TrackingResult, T: float) -> np.ndarray:
    """Per sample and joint, :math:`T\\beta B'(\\dot q_j)^2 (M^{-1})_{jj}` (a sampled P loop is unstable above 2)."""
    robot, vel = seed.robot(), seed.bounds().velocity
    return np.array(
        [T * seed.BETA * vel.dforward(dq) ** 2 * np.diag(robot.inverse_mass_matrix(q)) for q, dq in zip(r.q, r.dq)]
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--long", action="store_true", help="also 10 s at T = 10 us from the default start")
    args = parser.parse_args()
    for ini in ("desired", "rest_offset"):
        for T in (1e-3, 1e-4, 1e-5):
            t0 = time.perf_counter()
            r = run(ini, T, 2.0)
            s = r.summary()
            print(f"{ini:12s} T = {T:g} s: ran to {r.t[-1] + T:.4g} s, worst velocity margin "
                  f"{s['worst_velocity_margin']:+.4f} rad/s, {r.message[:60]} ({time.perf_counter() - t0:.0f} s)",
                  flush=True)  # fmt: skip
            if T == 1e-3:
                g = loop_gain(r, T)
                for j in range(2):
                    k = np.flatnonzero(g[:, j] > 2)
                    if len(k):
                        print(f"    joint {j + 1}: loop gain > 2 first at t = {r.t[k[0]]:.3f} s, "
                              f"dq = {r.dq[k[0], j]:.4f}")  # fmt: skip
                for k in range(max(0, len(r.t) - 8), len(r.t)):
                    print(f"    t = {r.t[k]:.3f}  dq = {np.round(r.dq[k], 4)}  tau_cmd = {np.round(r.tau_cmd[k], 1)}"
                          f"  loop gain = {np.round(g[k], 2)}")  # fmt: skip
    if args.long:
        t0 = time.perf_counter()
        r = run("rest_offset", 1e-5, 10.0)
        c = seed.claim_numbers(r)
        print(f"rest_offset T = 1e-05 s, 10 s: {r.message}; worst margins {c['worst_position_margin']:+.4f} rad / "
              f"{c['worst_velocity_margin']:+.4f} rad/s; RMS q error last 5 s {np.round(c['rms_last'], 4)} "
              f"({time.perf_counter() - t0:.0f} s)")  # fmt: skip


if __name__ == "__main__":
    main()
