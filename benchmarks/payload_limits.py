"""What limits the certified payload (docs/theory.md §8.7): the design's braking check against the payload and the
joints' rotor inertia, and the terms of Lemma 6's bound.

    python benchmarks/payload_limits.py [--arms panda ur5] [--armature 0 0.01 0.05] [--payload 0.05 0.1 0.2]

1. Braking check: for each arm, armature (rotor inertia added to every joint, kg m²; the URDFs here declare none)
   and payload fraction of the moving mass, the smallest braking margin of :func:`pinbarrier.safety.choose_design`
   (positive: the check passes) and its joint. Links ±2 %, the payload's centre in a ±2 cm box at the last joint,
   pick-up and drop, sensor errors 1e-4 rad and 1e-3 rad/s, bounds 5 % inside the URDF range, velocity bounds half
   the URDF's (the campaign's, benchmarks/certified_campaign.py).
2. Lemma 6's terms at the design states, each over the command box m (ε/m; above 1 no braking is left), no
   armature: ε⁽¹⁾ (the scales' residual and the centre's offset), ν(m̄/2)|u| (the payload's force) and
   ν m̄|Δu|, with |u| bounded over the box or computed for the braking vector a* = −sign(v)·m; and Lemma 3's
   bound. The box m is 0.3·a_ref, scaled into the effort box (Proposition 5).
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

import pinbarrier as pb
from pinbarrier.safety import PlantSet, Uncertainty, choose_design, moving_mass
from pinbarrier.safety.design import design_states
from pinbarrier.safety.plant_set import acceleration_error


def setup(name: str, armature: float, frac: float) -> tuple[pb.Robot, pb.JointBounds, Uncertainty]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", pb.PinbarrierWarning)
        r = pb.Robot.from_example(name).with_armature(armature)
    b = pb.JointBounds.from_robot(r, margin=0.05)
    bounds = pb.JointBounds(b.q_lower, b.q_upper, 0.5 * b.dq_lower, 0.5 * b.dq_upper, b.joint_names)
    u = Uncertainty.for_robot(
        r, scale=(0.98, 1.02), payload_mass=frac * moving_mass(r), com_lower=(-0.02,) * 3, com_upper=(0.02,) * 3,
        q_error=1e-4, dq_error=1e-3, pickup=True,
    )  # fmt: skip
    return r, bounds, u


def braking_table(arms: list[str], armatures: list[float], payloads: list[float]) -> str:
    rows = ["| arm | armature [kg m²] | payload (of moving mass) | smallest braking margin [rad/s²] | joint | passes |",
            "|---|---|---|---|---|---|"]  # fmt: skip
    for name in arms:
        for arm in armatures:
            for frac in payloads:
                r, bounds, u = setup(name, arm, frac)
                m = choose_design(PlantSet(r, u), bounds, 1e-3).margin
                j = int(np.argmin(m))
                rows.append(
                    f"| {name} | {arm:g} | {frac:.0%} | {m[j]:.3g} | {r.joint_names[j]} | {bool((m > 0).all())} |"
                )
                print(rows[-1], flush=True)
    return "\n".join(rows)


def lemma6_terms(arms: list[str], payloads: list[float]) -> str:
    rows = ["| arm | payload | term | largest ε/m over the design states, per joint |", "|---|---|---|---|"]
    for name in arms:
        for frac in payloads:
            r, bounds, u = setup(name, 0.0, frac)
            ps = PlantSet(r, u)
            q_s, v_s = design_states(bounds, 24, 0)
            M0 = r.mass_matrix(r.neutral())
            a_ref = np.where(np.isfinite(r.effort_limit), r.effort_limit / np.diag(M0), 50.0)
            parts: dict[str, list[np.ndarray]] = {k: [] for k in ("e1", "force", "force (vector)", "offset", "Lemma 3")}
            for q, v in zip(q_s, v_s, strict=True):
                ms = ps.at(ps.terms(q, v), ps.theta_center)
                pf = ms.pf
                if pf is None:
                    continue
                m = ms.effort_scale(0.3 * a_ref) * 0.3 * a_ref
                h = 0.5 * pf.m_bar
                u_box = float(np.linalg.norm(pf.u0 + pf.absJ0 @ m))
                u_vec = float(np.linalg.norm(pf.J0 @ (-np.sign(v) * m) + pf.alpha_g))
                du = pf.d * (float(np.linalg.norm(pf.absJw @ m)) + pf.spin)
                z = pf.rho_h + pf.W @ m + h * pf.jw * pf.d * u_box
                x = pf.IR @ z
                Jx = float(np.linalg.norm(pf.absJ0 @ x)) + pf.d * float(np.linalg.norm(pf.absJw @ x))
                e1 = np.minimum(acceleration_error(pf.N, z, pf.sigma, pf.upper), x + pf.nu * pf.m_bar * Jx)
                parts["e1"].append(e1 / m)
                parts["force"].append(pf.nu * h * u_box / m)
                parts["force (vector)"].append(pf.nu * h * u_vec / m)
                parts["offset"].append(pf.nu * pf.m_bar * du / m)
                parts["Lemma 3"].append(ms.pc.error(m) / m)
            for k, vals in parts.items():
                rows.append(f"| {name} | {frac:.0%} | {k} | {np.round(np.max(vals, axis=0), 2).tolist()} |")
    return "\n".join(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--arms", nargs="+", default=["panda", "ur5"])
    ap.add_argument("--armature", nargs="+", type=float, default=[0.0, 0.01, 0.05])
    ap.add_argument("--payload", nargs="+", type=float, default=[0.05, 0.1, 0.2])
    args = ap.parse_args()
    print(braking_table(args.arms, args.armature, args.payload), "\n", flush=True)
    print(lemma6_terms(args.arms, [0.1]))


if __name__ == "__main__":
    main()
