"""Where the certified layer's step goes on the Panda, on the inputs a certified loop gives it: ``filter_kernel``'s
arguments are recorded at every sample of perf.py's certified 1 s run (``certified_motion``, the plant carrying the
set's payload), then replayed. Each compiled piece of the kernel is timed inside a compiled loop (no call overhead),
the whole kernel both inside a compiled loop and called from Python (its 51 arguments and returned arrays cross the
boundary), and ``SafetyFilter.step``'s kinematic terms (``PlantSet.raw_terms``: the compiled chain; and Pinocchio's calls it replaced, ``PlantSet._pinocchio_terms``). Every figure is also given as
a multiple of one ``computeJointTorqueRegressor`` call timed in the same run (issue 10's unit: ≤ 6 for the whole
certified step). Best of ``--repeats``; one sample in ``--every``.

    python benchmarks/filter_profile.py [--every 20] [--repeats 5] [--calls 200]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numba import njit

sys.path.insert(0, str(Path(__file__).parent))
from perf import certified_motion, robot, table

import pinbarrier as pb
import pinbarrier.safety.filter as F
from pinbarrier.safety.plant_set import (
    model_lemma2,
    payload_force,
    state_terms,
    with_payload_force,
    with_preconditioning,
)
from pinbarrier.safety.viability import AccelerationBox, box_rows


def record(seconds: float = 1.0) -> tuple[pb.Robot, Any, list[tuple[Any, ...]], list[tuple[np.ndarray, ...]]]:
    """The Panda, its certified law's filter, and ``filter_kernel``'s arguments and the filter's (q, dq) at every
    sample of a certified run."""
    r = robot("panda")
    bounds, desired, u = certified_motion(r)
    calls: list[tuple[Any, ...]] = []
    kernel = F.filter_kernel

    def spy(*a: Any) -> Any:  # copies: the state's terms come in arrays the filter reuses from sample to sample
        calls.append(tuple(x.copy() if isinstance(x, np.ndarray) else x for x in a))
        return kernel(*a)

    F.filter_kernel = spy
    try:
        res = pb.track(r, desired, duration=seconds, controller="certified", bounds=bounds, uncertainty=u,
                       plant=r.with_payload(u.payload_mass))  # fmt: skip
    finally:
        F.filter_kernel = kernel
    assert res.meta["certified"], "the profiled motion is not certified"
    sf = pb.make_controller("certified", r, bounds, uncertainty=u).safety
    return r, sf, calls, [(a[21], a[22]) for a in calls]


# each piece in a compiled loop: k calls of the compiled function f (numba compiles one loop per function)
@njit
def _loop(k, f, a):  # type: ignore[no-untyped-def]
    for _ in range(k):
        f(*a)
    return k


def pieces(a: tuple[Any, ...]) -> dict[str, tuple[Callable[..., Any], tuple[Any, ...]]]:
    """``filter_kernel``'s pieces at one sample, in its order (the full search's route, the centre model), each
    with its compiled loop and its arguments."""
    (Y0, Js, R, a_gf, v, tb, corners, c0, theta_c, armature, s_lo, s_hi, push, m_pay, L, phi_lo, phi_hi, sigma,
     effort, gravity, d, q, dq, q_lo, q_hi, dq_lo, dq_hi, H, b, e_a, eq_up, eq_dn, ev_up, ev_dn, a_max, e_v, e_p,
     viable, A, G_q, G_v, eps_q, eps_v, max_iterations, a_in, tau_n, from_tau, *_rest) = a  # fmt: skip
    st_args = (Y0, Js, R, a_gf, v, tb, corners, c0, armature, m_pay, L, gravity)
    YM_L, h_link, M_link, N, kappa, J0, Jw, alpha0, spin = state_terms(*st_args)
    rows_args = (q, dq, q_lo, q_hi, dq_lo, dq_hi, H, b, e_a, eq_up, eq_dn, ev_up, ev_dn, a_max, e_v, e_p, viable)
    lim = AccelerationBox(*box_rows(*rows_args))
    model = (s_lo, s_hi, push, m_pay, L, phi_lo, phi_hi, sigma, effort, gravity, d)
    l2_args = (Y0, Js, YM_L, h_link, M_link, N, kappa, theta_c, theta_c, armature, *model)
    ms2 = model_lemma2(*l2_args)
    pc_args = (
        ms2,
        Y0,
        Js,
        YM_L,
        h_link,
        M_link,
        theta_c,
        theta_c,
        armature,
        s_lo,
        s_hi,
        push,
        m_pay,
        L,
        phi_lo,
        phi_hi,
    )
    ms = with_preconditioning(*pc_args)
    pf_args = (h_link, M_link, N, kappa, J0, Jw, alpha0, spin, theta_c, armature, *model)
    pf, _ok = payload_force(*pf_args)
    ms_pf = with_payload_force(ms, pf)
    a_nom = N @ (tau_n - h_link.sum(axis=1)) if from_tau else a_in
    sb_args = (ms_pf, pf, lim, dq, a_nom, A, G_q, G_v, eps_q, eps_v, H, max_iterations)
    m = F.search_box(*sb_args)[4]
    return {
        "state's terms (state_terms)": (state_terms, st_args),
        "Theorem 1's limits (box_rows)": (box_rows, rows_args),
        "Lemma 2's bounds (model_lemma2)": (model_lemma2, l2_args),
        "Lemmas 3, 5 (with_preconditioning)": (with_preconditioning, pc_args),
        "Lemma 6's payload force (payload_force)": (payload_force, pf_args),
        "the box search (search_box)": (F.search_box, sb_args),
        "one interval (certified_interval)": (F.certified_interval, (ms_pf, pf, lim, dq, m, G_q, G_v, eps_q, eps_v, H)),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--every", type=int, default=20, help="profile one recorded sample in EVERY")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--calls", type=int, default=200, help="calls per timing, per sample")
    args = ap.parse_args(argv)
    r, sf, calls, xs = record()
    sel = calls[:: args.every]
    qc = [r.configuration(a[21]) for a in sel]
    zero = np.zeros(r.nv)

    def best(f: Callable[[], Any]) -> float:  # µs per call, best of the repeats, averaged over the samples
        f()
        out = np.inf
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            for _ in range(args.calls):
                f()
            out = min(out, (time.perf_counter() - t0) / args.calls)
        return 1e6 * out

    def regressor() -> float:
        return float(np.mean([best(lambda q=q, a=a: pin.computeJointTorqueRegressor(r.model, r.data, q, a[22], zero))
                              for q, a in zip(qc, sel, strict=True)]))  # fmt: skip

    def compiled(loop: Callable[..., Any], inputs: list[tuple[Any, ...]]) -> float:
        total = 0.0
        for x in inputs:
            _loop(1, loop, x)
            t = np.inf
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                _loop(args.calls, loop, x)
                t = min(t, (time.perf_counter() - t0) / args.calls)
            total += t
        return 1e6 * total / len(inputs)

    reg = regressor()
    rows: list[tuple[str, float]] = []
    parts = [pieces(a) for a in sel]
    for name in parts[0]:
        loop = parts[0][name][0]
        rows.append((f"- {name}", compiled(loop, [p[name][1] for p in parts])))
    rows.insert(0, ("filter_kernel, in a compiled loop", compiled(F.filter_kernel, sel)))
    kernel = F.filter_kernel
    rows.insert(1, ("filter_kernel, called from Python", float(np.mean([best(lambda a=a: kernel(*a)) for a in sel]))))
    ps = sf.plant_set
    rows.append(("PlantSet.raw_terms (the chain, from Python)", float(np.mean([best(lambda x=x: ps.raw_terms(*x, ps._ws))
                                                                                 for x in xs[:: args.every]]))))  # fmt: skip
    rows.append(("Pinocchio's calls for them (from Python)", float(np.mean([best(lambda x=x: ps._pinocchio_terms(*x))
                                                                              for x in xs[:: args.every]]))))  # fmt: skip
    reg = min(reg, regressor())  # before and after: the machine's state moves
    print(f"Panda, {len(sel)} samples of a certified 1 s run (of {len(calls)}); one regressor call {reg:.2f} µs\n")
    print(table(["piece", "µs per sample", "/ regressor call"], [[n, f"{t:.1f}", f"{t / reg:.1f}"] for n, t in rows]))
    print("\nThe pieces under the kernel: the full search's route at the centre model, each in its own compiled loop "
          "(their sum need not be the kernel's: it takes the search's route only where needed)")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
