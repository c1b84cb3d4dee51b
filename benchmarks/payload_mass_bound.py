"""One ingredient of a layer that certifies single torques, measured: the payload's mass by its exact structure.

    python benchmarks/payload_mass_bound.py --arms ur10 panda --payload 0.1

At each of the design's 24 states (the campaign's bounds, links ±2 %, the payload's centre box ±2 cm), take the torque
of :func:`pinbarrier.safety.sampled.one_torque` (the one that brakes every joint most on 200 sampled plants). Then,
with the links at their URDF values and the payload at its box centre, let only the payload's mass vary in
:math:`[0, \\bar m]`. By Woodbury, with :math:`a_s = M_s^{-1}(\\tau - h_s)` the arm's acceleration without the payload,
:math:`G = M_s^{-1}J_c^T`, :math:`\\Lambda^{-1} = J_cM_s^{-1}J_c^T = V\\mathrm{diag}(\\lambda)V^T` and
:math:`u = J_ca_s + \\alpha_c - g`, the acceleration with a point mass :math:`m` is exactly

    a(m) = a_s - G V diag(phi_i(m)) V^T u,    phi_i(m) = m / (1 + m lambda_i),

and each :math:`\\varphi_i` is increasing, in :math:`[0, \\bar m/(1 + \\bar m\\lambda_i)]`. Treating the three as
independent gives an interval of every joint's acceleration over the mass range (a bound, for this slice of the set).
The table compares the common deceleration it guarantees with the exact one (the mass on a grid of 201 values) and
with the sampled plants' (which also vary the links and the centre). The certificate's braking margin for the whole
set is the last column. This is not a bound over the declared set (the links and the centre are fixed here); it
measures how much of the sampled plants' room a bound that keeps the payload's structure could keep.
"""

from __future__ import annotations

import argparse

import numpy as np
from certified_campaign import T, campaign_bounds, declared, load

from pinbarrier.safety import SafetyFilter
from pinbarrier.safety.payload_mass import payload_mass_interval
from pinbarrier.safety.sampled import _sampled_states, one_torque


def mass_slice(sf: SafetyFilter, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> tuple[float, float]:
    """At one state and torque: the common deceleration over the mass slice, exact (grid) and by the Woodbury box."""
    ps, u, r = sf.plant_set, sf.uncertainty, sf.robot
    nb = r.n_parameters // 10
    terms = ps.terms(q, v)
    centre = 0.5 * (np.asarray(u.com_lower) + np.asarray(u.com_upper))
    M_s, h_s = ps.model(terms, u.plant_theta(r, np.ones(nb), 0.0, centre))
    assert terms.kin is not None
    kin = terms.kin
    lo, hi, _ = payload_mass_interval(M_s, kin.J0, tau - h_s, kin.alpha0 - kin.gravity, u.payload_mass)
    grid = []
    for m in np.linspace(0.0, u.payload_mass, 201):
        M_p, h_p = ps.model(terms, u.plant_theta(r, np.ones(nb), float(m), centre))
        grid.append(np.linalg.solve(M_p, tau - h_p))
    ex = np.array(grid)
    up = v >= 0  # decelerate against the velocity
    exact = -np.max(np.where(up, ex.max(axis=0), -ex.min(axis=0)))
    bound = -np.max(np.where(up, hi, -lo))
    return float(exact), float(bound)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--arms", nargs="+", default=["ur10", "panda", "z1", "ur5"])
    ap.add_argument("--payload", type=float, default=0.1, help="payload as a fraction of the moving mass")
    ap.add_argument("--plants", type=int, default=200)
    args = ap.parse_args()
    print(
        "| arm | payload | states | sampled plants: least common deceleration at the LP torque [rad/s²] | mass "
        "slice, exact | mass slice, Woodbury box | states where the Woodbury box brakes | certificate's braking margin "
        "[rad/s²] |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name in args.arms:
        r = load(name)
        sf = SafetyFilter(r, campaign_bounds(r), declared(r, 0.02, args.payload, 0.0), T)
        rows = []
        for q, v, _, _, models in _sampled_states(sf.plant_set, sf.bounds, args.plants, 24, 0):
            tau, t = one_torque(models, v, r.effort_limit)
            if tau is None:
                rows.append((t, np.nan, np.nan))
                continue
            rows.append((t, *mass_slice(sf, q, v, tau)))
        x = np.array(rows)
        print(f"| {name} | {args.payload:.0%} | {len(x)} | {x[:, 0].min():.3g} | {np.nanmin(x[:, 1]):.3g} | "
              f"{np.nanmin(x[:, 2]):.3g} | {int((x[:, 2] > 0).sum())} of {len(x)} | {sf.design.margin.min():.3g} |",
              flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
