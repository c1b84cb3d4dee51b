"""Certified safety layer, measured: trials inside the declared set, on five arms (issue 10).

For each arm: the declared set (per-link scale range, the largest payload fraction of a grid that passes the
certificate's braking check, pushes, sensor errors) is fixed first; then each trial draws a desired sinusoid,
a plant inside the set (corners in part of the trials), a pick-up or a drop of the payload mid-run in half of
them, pushes (square pulses at the declared bound) in half, and uniform sensor noise at the declared bound.
Each trial is certified before it runs; accepted trials run the barrier law through the layer, and the
unconstrained Slotine–Li law on the same plant for the RMS comparison, and the ``del_prete`` baseline
(computed torque on the nominal model with Del Prete's acceleration intervals, no adaptation, no robustness)
with its own noise stream. Every substep of the RK4 plant integration is checked against the bounds.

    nice -n 10 python benchmarks/certified_campaign.py --trials 12 --duration 1.0

Prints one line per arm: crossings, non-finite runs, certificate acceptance, RMS ratio.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import pinbarrier as pb
from pinbarrier.safety import SafetyFilter, Uncertainty, certify, moving_mass
from pinbarrier.safety.loop import run_loop

T = 1e-3
# arm: (scale half-width, velocity fraction of the URDF bounds)
ARMS = {"two_link": (0.1, 0.5), "panda": (0.02, 0.5), "ur5": (0.02, 0.5), "ur3": (0.05, 0.5), "ur10": (0.05, 0.5)}
PAYLOAD_GRID = (0.2, 0.1, 0.05, 0.02, 0.01, 0.005, 0.002, 0.0)
PUSH, Q_ERR, DQ_ERR = 0.002, 1e-4, 1e-3  # push as a fraction of the effort limit; sensor errors (rad, rad/s)
PUSH_GRID = (0.002, 0.0005, 0.0)


def load(name: str) -> pb.Robot:
    return pb.Robot.from_urdf(pb.bundled_urdf("two_link")) if name == "two_link" else pb.Robot.from_example(name)


def declared(r: pb.Robot, w: float, frac: float, push: float = PUSH) -> Uncertainty:
    return Uncertainty.for_robot(
        r,
        scale=(1 - w, 1 + w),
        payload_mass=frac * moving_mass(r),
        com_lower=(-0.02,) * 3,
        com_upper=(0.02,) * 3,
        pickup=True,
        push=push * r.effort_limit,
        q_error=Q_ERR,
        dq_error=DQ_ERR,
    )


def arm_campaign(name: str, trials: int, duration: float, seed: int, verbose: bool = False) -> dict[str, float]:
    r = load(name)
    w, vel = ARMS[name]
    b0 = pb.JointBounds.from_robot(r, margin=0.05)
    bounds = pb.JointBounds(b0.q_lower, b0.q_upper, vel * b0.dq_lower, vel * b0.dq_upper, b0.joint_names)
    # the declared set: the largest push, then the largest payload of the grids whose braking check passes
    # with at least a quarter of the margin of no payload
    u, sf = None, None
    for push in PUSH_GRID:
        base = SafetyFilter(r, bounds, declared(r, w, 0.0, push), T).design.margin
        if not (base > 0).all():
            continue
        for frac in PAYLOAD_GRID:
            u = declared(r, w, frac, push)
            sf = SafetyFilter(r, bounds, u, T)
            if (sf.design.margin >= 0.25 * base).all():
                break
        break
    if u is None or sf is None:
        u = declared(r, w, 0.0, 0.0)
        sf = SafetyFilter(r, bounds, u, T)
        frac, push = 0.0, 0.0
    rng = np.random.default_rng(seed)
    stats = dict(accepted=0, crossings=0, nonfinite=0, uncertified=0, cert_time=0.0, rms=[], rms_sl=[], sl_cross=0)
    dp = dict(crossings=0, nonfinite=0, rms=[], rms_sl=[])  # the del_prete baseline on the same accepted trials
    for trial in range(trials):
        des = pb.SumOfSines.within(
            bounds, float(rng.uniform(0.5, 0.95)), float(rng.uniform(0.1, 0.5)), period=float(rng.uniform(1, 3)),
            phase=rng.uniform(0, 2 * np.pi, r.nv),
        )  # fmt: skip
        q0, dq0, _ = des(0.0)
        t0 = time.perf_counter()
        cert = certify(r, bounds, u, des, q0, dq0, T, duration=duration, design=sf.design, remedies=False)
        stats["cert_time"] += time.perf_counter() - t0
        if not cert.ok:
            if verbose:
                print(cert.format())
            continue
        stats["accepted"] += 1
        corner = rng.random() < 0.5
        p1 = r.with_parameters(u.sample_plant(r, rng, corner=corner))
        theta2 = u.sample_plant(r, rng, corner=corner)
        p2 = r.with_parameters(theta2) if rng.random() < 0.5 else p1  # pick-up / drop: another plant of the set
        t_switch = float(rng.uniform(0.2, 0.8)) * duration
        ext = _pulses(u.push, rng.uniform(0, 6, r.nv)) if rng.random() < 0.5 else None

        def plant_at(t: float, a=p1, b=p2, ts=t_switch) -> pb.Robot:  # type: ignore[no-untyped-def]
            return a if t < ts else b

        noise = (u.q_error, u.dq_error)
        res = run_loop(pb.make_controller("barrier", r, bounds), cert.safety_filter, plant_at, bounds, des, q0, dq0,
                       duration, T, push=ext, noise=noise, rng=rng)  # fmt: skip
        stats["crossings"] += res.crossings > 0
        stats["nonfinite"] += not res.finite
        stats["uncertified"] += res.uncertified > 0
        sl = run_loop(pb.make_controller("slotine_li", r, bounds), None, plant_at, bounds, des, q0, dq0, duration, T,
                      push=ext, noise=noise, rng=rng)  # fmt: skip
        stats["sl_cross"] += sl.crossings > 0
        # del_prete (nominal model, no adaptation, no robustness) on the same plant, pushes and noise level; its
        # own noise stream, so that adding it leaves the draws of every other run unchanged
        dpr = run_loop(pb.make_controller("del_prete", r, bounds, control_period=T), None, plant_at, bounds, des, q0,
                       dq0, duration, T, push=ext, noise=noise, rng=np.random.default_rng([seed, trial]))  # fmt: skip
        dp["crossings"] += dpr.crossings > 0
        dp["nonfinite"] += not dpr.finite
        if dpr.finite and sl.finite and sl.crossings == 0:
            dp["rms"].append(float(np.sqrt(np.mean((dpr.q - dpr.q_d) ** 2))))
            dp["rms_sl"].append(float(np.sqrt(np.mean((sl.q - sl.q_d) ** 2))))
        if res.finite and sl.finite and sl.crossings == 0:
            stats["rms"].append(float(np.sqrt(np.mean((res.q - res.q_d) ** 2))))
            stats["rms_sl"].append(float(np.sqrt(np.mean((sl.q - sl.q_d) ** 2))))
    ratio = float(np.median(np.array(stats["rms"]) / np.array(stats["rms_sl"]))) if stats["rms"] else float("nan")
    dp_ratio = float(np.median(np.array(dp["rms"]) / np.array(dp["rms_sl"]))) if dp["rms"] else float("nan")
    print(
        f"{name:9s} scale ±{w:.2f}  payload {frac:.3f}×{moving_mass(r):.1f} kg = {u.payload_mass:.3f} kg  "
        f"push {push:.4f}×effort  "
        f"v×{vel}  trials {trials}  accepted {stats['accepted']}  crossed {stats['crossings']}  "
        f"non-finite {stats['nonfinite']}  runs with an uncertified sample {stats['uncertified']}  "
        f"SL crossed {stats['sl_cross']}  median RMS/SL {ratio:.2f} (n={len(stats['rms'])})  "
        f"certificate {stats['cert_time'] / trials:.2f} s/trial  "
        f"del_prete: crossed {dp['crossings']}  non-finite {dp['nonfinite']}  median RMS/SL {dp_ratio:.2f} "
        f"(n={len(dp['rms'])})",
        flush=True,
    )
    stats["del_prete"] = dp
    return stats


def margins(names: list[str]) -> None:
    """Braking margins of the design (positive = certifiable) over a grid of declared sets, per arm (sensor errors
    and centre box as in the campaign)."""
    for name in names:
        r = load(name)
        _, vel = ARMS[name]
        b0 = pb.JointBounds.from_robot(r, margin=0.05)
        bounds = pb.JointBounds(b0.q_lower, b0.q_upper, vel * b0.dq_lower, vel * b0.dq_upper, b0.joint_names)
        for w in (0.2, 0.1, 0.05, 0.02):
            for frac in (0.0, 0.01, 0.02, 0.05, 0.1, 0.2):
                for push in (PUSH, 0.0):
                    u = declared(r, w, frac, push)
                    m = SafetyFilter(r, bounds, u, T).design.margin
                    verdict = "passes" if (m > 0).all() else "fails"
                    print(f"{name:9s} v×{vel} scale ±{w:.2f} payload {frac:.2f} push {push:.4f}: {verdict}, "
                          f"smallest margin {m.min():.3g} rad/s² ({r.joint_names[int(m.argmin())]})", flush=True)  # fmt: skip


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
    """Certificate of a 5 s run (design included, and with the design reused) and one filter step, per arm."""
    import pinocchio as pin

    for name in names:
        r = load(name)
        w, vel = ARMS[name]
        b0 = pb.JointBounds.from_robot(r, margin=0.05)
        bounds = pb.JointBounds(b0.q_lower, b0.q_upper, vel * b0.dq_lower, vel * b0.dq_upper, b0.joint_names)
        u = declared(r, w, 0.0)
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
        print(f"{name:9s} certificate of a 5 s run: {t_full:.2f} s (design included), {t_reuse:.2f} s (design reused); "
              f"filter step {1e3 * t_step:.2f} ms = {t_step / t_reg:.0f}× one computeJointTorqueRegressor "
              f"({1e6 * t_reg:.1f} µs); certified: {cert.ok}", flush=True)  # fmt: skip


def _pulses(level: np.ndarray, phase: np.ndarray):  # type: ignore[no-untyped-def]
    """Square pulses at the declared bound on every joint."""
    return lambda t: level * np.sign(np.sin(30 * t + phase))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--trials", type=int, default=12)
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--arms", nargs="+", default=list(ARMS))
    ap.add_argument("--verbose", action="store_true", help="print the certificate of every refused trial")
    ap.add_argument("--margins", action="store_true", help="only print the braking margins over a grid of sets")
    ap.add_argument("--bounds-demo", action="store_true", help="only compare the error bounds on the 2-link arm")
    ap.add_argument("--timing", action="store_true", help="only time the certificate and the filter step")
    args = ap.parse_args()
    if args.timing:
        timing(args.arms)
        return
    if args.bounds_demo:
        bounds_demo()
        return
    if args.margins:
        margins(args.arms)
        return
    for name in args.arms:
        arm_campaign(name, args.trials, args.duration, args.seed, args.verbose)


if __name__ == "__main__":
    main()
