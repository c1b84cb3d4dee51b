"""Can Assumption A2 be replaced by a proved bound? A rigorous drift bound, measured against the sampled one
(docs/theory.md §8.3, "A proved drift bound, measured").

    python benchmarks/a2_bound.py [--arms two_link ur5 panda] [--states 30] [--checks 40]

For a chain of revolute joints the derivatives of the mass matrix and of gravity are bounded over *every*
configuration by the chain's lengths (as Proposition 6 bounds gravity): with :math:`S_i` the joint twists,
:math:`\\partial S_a/\\partial q_r = [S_r, S_a]` for :math:`r \\prec a`, and a body's inertia moving with every joint
before it, :math:`\\partial_r M_{ij}` and :math:`\\partial_s\\partial_r M_{ij}` are sums over bodies of bilinear forms
:math:`x^T I_l y` of nested brackets of joint twists; :math:`|x^TI_ly| \\le \\|x\\|_{I_l}\\|y\\|_{I_l}` and a bracket
word's velocity at a point is at most the sum of its letters' distances to that point (unit axes). With the
Christoffel symbols this bounds :math:`\\partial ID/\\partial q` and :math:`\\partial ID/\\partial\\dot q` over the
excursion box of Lemma 4; then :math:`M_p(q)(a - a^{(m)}) = ID_p(x_m, a^{(m)}) - ID_p(x, a^{(m)})` and a Neumann
bound on :math:`M_p(q)^{-1}` (Lemma 3's :math:`(I - K)^{-1}|R|`, and :math:`\\sigma^{-1}\\sqrt{N_{jj}N_{kk}}`) give a
drift :math:`\\eta` that is a theorem, not an estimate.

The script prints, per arm of the campaign (its declared set from docs/benchmarks.md):
1. the largest ratio of Pinocchio's derivatives (``computeRNEADerivatives``, ``computeGeneralizedGravityDerivatives``,
   second derivatives by central differences) to the bounds, over random configurations and corner plants (must be
   <= 1: the bounds hold);
2. along one campaign trial, the proved drift over the sampled one (the layer's, A2) and over the design's braking
   margin, median and largest per arm.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parent))
import certified_campaign as cc

import pinbarrier as pb
from pinbarrier.safety import SafetyFilter, Uncertainty
from pinbarrier.safety.certificate import lever_arms

SETS = {"two_link": (0.1, 0.1, 0.002), "ur5": (0.05, 0.05, 0.002), "panda": (0.02, 0.02, 0.0)}
"""(scale half-width, payload fraction, push fraction): the campaign's sets (docs/benchmarks.md)."""


def derivative_bounds(robot: pb.Robot, u: Uncertainty) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``DM[i, j, r] >= |dM_ij/dq_r|``, ``D2[i, j, r, s] >= |d2M_ij/dq_r dq_s|``, ``DG[i, r] >= |dg_i/dq_r|`` over every
    configuration and plant of the set (revolute joints)."""
    model, n = robot.model, robot.nv
    if any("P" in j.shortname().replace("JointModel", "")[:1] for j in model.joints[1:]):
        raise SystemExit(f"{robot.name}: the bound is derived for revolute joints only")
    s_hi = max(float(u.scale[1]), 1.0)
    rho_links, rho_pay = lever_arms(robot, u)
    anc = np.zeros((n, n), bool)  # anc[a, l]: joint a is an ancestor-or-self of body l
    for body in range(1, model.njoints):
        k = body
        while k > 0:
            anc[k - 1, body - 1] = True
            k = model.parents[k]
    bodies = [
        (s_hi * model.inertias[b + 1].mass, s_hi * float(np.linalg.eigvalsh(model.inertias[b + 1].inertia).max()),
         rho_links[:, b], anc[:, b])
        for b in range(n)
    ]  # fmt: skip
    if u.payload_mass > 0:
        bodies.append((float(u.payload_mass), 0.0, rho_pay, anc[:, u.payload_body]))
    DM, D2, DG = np.zeros((n, n, n)), np.zeros((n, n, n, n)), np.zeros((n, n))
    g0 = float(np.linalg.norm(model.gravity.linear))
    for mass, lam, rho, support in bodies:

        def energy(letters: tuple[int, ...], mass: float = mass, lam: float = lam, rho: np.ndarray = rho) -> float:
            return float(np.sqrt(mass * sum(rho[a] for a in letters) ** 2 + lam))

        js = np.flatnonzero(support)
        for i in js:
            for j in js:
                for r in js:
                    first = [((i, r), (j,))] if anc[i, r] and i != r else []
                    first += [((i,), (j, r))] if anc[j, r] and j != r else []
                    DM[i, j, r] += sum(energy(x) * energy(y) for x, y in first)
                    for s in js:
                        for x, y in first:
                            D2[i, j, r, s] += sum(energy((*x, s)) * energy(y) for a in x if anc[a, s] and a != s)
                            D2[i, j, r, s] += sum(energy(x) * energy((*y, s)) for a in y if anc[a, s] and a != s)
            for r in js:
                DG[i, r] += g0 * mass * rho[r if anc[i, r] else i]  # the distal one of joints i and r
    return DM, D2, DG


def check_bounds(robot: pb.Robot, u: Uncertainty, DM: np.ndarray, D2: np.ndarray, DG: np.ndarray, count: int) -> float:
    """Largest |Pinocchio's derivative| / bound over ``count`` random configurations and corner plants."""
    rng = np.random.default_rng(0)
    n, worst, h = robot.nv, 0.0, 1e-5
    for t in range(count):
        p = robot.with_parameters(u.sample_plant(robot, rng, corner=bool(t % 2)))
        q = rng.uniform(-np.pi, np.pi, n)
        nog, dat = p._model_nog, p._model_nog.createData()

        def dM(q: np.ndarray, p: pb.Robot = p, nog: pin.Model = nog, dat: pin.Data = dat) -> np.ndarray:
            out = np.zeros((n, n, n))
            for j in range(n):
                pin.computeRNEADerivatives(nog, dat, p.configuration(q), np.zeros(n), np.eye(n)[j])
                out[:, j, :] = dat.dtau_dq
            return out

        d1 = dM(q)
        d2 = np.stack([(dM(q + h * e) - dM(q - h * e)) / (2 * h) for e in np.eye(n)], axis=-1)
        dg = pin.computeGeneralizedGravityDerivatives(p.model, p.data, p.configuration(q))
        for actual, bound, floor in ((d1, DM, 1e-12), (d2, D2, 1e-6), (dg, DG, 1e-12)):
            big = np.abs(actual) > floor  # a zero bound with a derivative above round-off is a violation: inf
            ratio = np.divide(np.abs(actual), bound, out=np.full(bound.shape, np.inf), where=bound > 0)
            worst = max(worst, float(np.max(np.where(big, ratio, 0.0))))
    return worst


def proved_drift(f: SafetyFilter, DM: np.ndarray, D2: np.ndarray, DG: np.ndarray, q: np.ndarray, dq: np.ndarray,
                 a_mag: np.ndarray, beta: float = 0.5) -> np.ndarray:  # fmt: skip
    """The proved drift over Lemma 4's excursion box for :math:`|a^{(m)}| \\le` ``a_mag``."""
    u, T, n = f.uncertainty, f.T, f.robot.nv
    gam = 0.5 * (DM + DM.transpose(0, 2, 1) + DM.transpose(1, 2, 0))  # Christoffel Γ_ijk from |∂M|
    d2gam = 0.5 * (D2 + D2.transpose(0, 2, 1, 3) + D2.transpose(1, 2, 0, 3))
    a_hat = (1 + beta) * a_mag
    dQ = u.q_error + (np.abs(dq) + u.dq_error) * T + 0.5 * a_hat * T**2
    dV = u.dq_error + a_hat * T
    v_bar = np.abs(dq) + dV
    L_q = np.einsum("ijs,j->is", DM, a_mag) + np.einsum("ijks,j,k->is", d2gam, v_bar, v_bar) + DG
    L_v = 2 * np.einsum("ijk,j->ik", gam, v_bar)
    r_bar = L_q @ dQ + L_v @ dV
    E_bar = np.einsum("ijs,s->ij", DM, dQ)
    terms = f.plant_set.terms(q, dq)
    ms = f.plant_set.at(terms, f.theta_center)
    Z = np.sqrt(np.outer(np.diag(terms.N), np.diag(terms.N))) / u.sigma
    if ms.pc.invertible:
        Z = np.minimum(Z, ms.pc.IK @ np.abs(np.linalg.inv(ms.M_hat)))
    K = Z @ E_bar
    if np.max(np.abs(np.linalg.eigvals(K))) >= 1:
        return np.full(n, np.inf)
    return np.linalg.solve(np.eye(n) - K, Z @ r_bar)  # type: ignore[no-any-return]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--arms", nargs="+", default=list(SETS))
    ap.add_argument("--states", type=int, default=30)
    ap.add_argument("--checks", type=int, default=40)
    args = ap.parse_args()
    print(
        "| arm | set (links, payload) | derivative / bound, worst (≤ 1) | proved η / sampled η: median, max "
        "| proved η / braking margin: median, max |"
    )
    print("|---|---|---|---|---|")
    for name in args.arms:
        w, frac, push = SETS[name]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", pb.PinbarrierWarning)
            r, bounds, u, design = cc._arm(name, w, frac, push)
        f = SafetyFilter(r, bounds, u, cc.T, design=design)
        DM, D2, DG = derivative_bounds(r, u)
        worst = check_bounds(r, u, DM, D2, DG, args.checks)
        des = cc.draw_trial(name, bounds, 0, 0)[0]
        over_sampled, over_margin = [], []
        for t in np.linspace(0.0, 3.0, args.states):
            q, dq, ddq = des(float(t))
            st = f.step(q, dq, a_star=ddq)
            eta = proved_drift(f, DM, D2, DG, q, dq, st.a_box + st.eps_model)
            over_sampled.append(eta / np.maximum(st.drift, 1e-12))
            over_margin.append(eta / design.margin)
        s, m = np.array(over_sampled), np.array(over_margin)
        print(f"| {name} | ±{w:.0%}, {frac:.0%} | {worst:.2f} | {np.median(s):.1f}, {s.max():.0f} "
              f"| {np.median(m):.1f}, {m.max():.0f} |")  # fmt: skip


if __name__ == "__main__":
    main()
