"""Where the certified layer's step goes on the Panda: each compiled piece of ``filter_kernel`` timed in a compiled
loop (no Python call overhead), at a random state of ``benchmarks/perf.py`` (not certified) and at the middle of
the range at rest (certified). Microseconds per call.

    python benchmarks/filter_profile.py
"""

import sys
import time

import numpy as np

sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
from numba import njit
from perf import certified_set, make_controller, robot, states

import pinbarrier as pb
from pinbarrier.safety.filter import certified_interval, search_box
from pinbarrier.safety.plant_set import (
    body_regressor,
    link_terms,
    model_at_state,
    payload_force,
    state_terms,
    with_payload_force,
)

r = robot("panda")
bounds = pb.JointBounds.from_robot(r, margin=0.05)
ctl = make_controller("certified", r, bounds, uncertainty=certified_set(r))
sf = ctl.safety
ps = sf.plant_set
xs = states(bounds, 64, seed=1)


@njit
def loop_state(N, raw, sc):
    s = 0.0
    for _ in range(N):
        o = state_terms(*raw, *sc)
        s += o[4]
    return s


@njit
def loop_breg(N, J):
    s = 0.0
    for _ in range(N):
        s += body_regressor(J)[0, 0, 0]
    return s


@njit
def loop_link(N, Y0, Js, tb, arm):
    s = 0.0
    for _ in range(N):
        s += link_terms(Y0, Js, tb, arm)[2][0, 0]
    return s


@njit
def loop_ms(N, Y0, Js, YM_L, h_link, M_link, Nn, kappa, th, mc):
    s = 0.0
    for _ in range(N):
        ms = model_at_state(
            Y0,
            Js,
            YM_L,
            h_link,
            M_link,
            Nn,
            kappa,
            th,
            *mc,
        )
        s += ms.M_hat[0, 0]
    return s


@njit
def loop_pf(N, h_link, M_link, Nn, kappa, J0, Jw, alpha0, spin, mc):
    s = 0.0
    for _ in range(N):
        pf, _ok = payload_force(
            h_link,
            M_link,
            Nn,
            kappa,
            J0,
            Jw,
            alpha0,
            spin,
            *mc,
        )
        s += pf.nu[0]
    return s


@njit
def loop_search(N, ms, pf, lim, dq, a, A, G_q, G_v, eq, ev, H):
    s = 0.0
    for _ in range(N):
        s += search_box(ms, pf, lim, dq, a, A, G_q, G_v, eq, ev, H, 30)[4][0]
    return s


@njit
def loop_ci(N, ms, pf, lim, dq, m, G_q, G_v, eq, ev, H):
    s = 0.0
    for _ in range(N):
        s += certified_interval(ms, pf, lim, dq, m, G_q, G_v, eq, ev, H)[4][0]
    return s


def tm(f, *a, N=2000):
    f(10, *a)
    t = time.perf_counter()
    f(N, *a)
    return (time.perf_counter() - t) / N * 1e6


for label, (q, dq) in (
    ("random", (xs[0][0], xs[0][1])),
    ("centre", (0.5 * (bounds.q_lower + bounds.q_upper), np.zeros(r.nv))),
):
    q = np.ascontiguousarray(q, float)
    dq = np.ascontiguousarray(dq, float)
    raw = ps.pinocchio_terms(q, dq)
    mc = ps.model_constants
    sc = (*ps.state_constants, mc[1], mc[5], mc[6], mc[11])  # then the armature, the payload mass, its body, g
    YM_L, h_link, M_link, Nn, kappa, J0, Jw, alpha0, spin = state_terms(*raw, *sc)
    ms = model_at_state(raw[0], raw[1], YM_L, h_link, M_link, Nn, kappa, sf.theta_center, *mc)
    pf, ok = payload_force(h_link, M_link, Nn, kappa, J0, Jw, alpha0, spin, *mc)
    msp = with_payload_force(ms, pf)
    lim = sf.true_limits(q, dq)
    A, G_q, G_v = sf._design_args
    a = np.zeros(r.nv)
    m_full = A * 0.5
    print(
        label,
        {
            k: round(v, 2)
            for k, v in {
                "state_terms": tm(loop_state, raw, sc),
                " body_regressor (payload body)": tm(loop_breg, raw[1][mc[6]]),
                " link_terms": tm(loop_link, raw[0], raw[1], sc[0], mc[1]),
                "model_at_state": tm(loop_ms, raw[0], raw[1], YM_L, h_link, M_link, Nn, kappa, sf.theta_center, mc),
                "payload_force": tm(loop_pf, h_link, M_link, Nn, kappa, J0, Jw, alpha0, spin, mc),
                "search_box": tm(loop_search, msp, pf, lim, dq, a, A, G_q, G_v, sf._eq, sf._ev, sf.H),
                "certified_interval": tm(loop_ci, msp, pf, lim, dq, m_full, G_q, G_v, sf._eq, sf._ev, sf.H),
            }.items()
        },
    )
