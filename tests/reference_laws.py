"""Plain numpy restatements of every law, kept only as a check of the compiled kernels.

Each is the law of docs/theory.md §4 written with whole-vector numpy operations and
``Robot.regressor`` / ``Robot.mass_matrix`` (no kernels, no buffers). A law registered in
``pinbarrier.controllers.CONTROLLERS`` must have an entry in :data:`REFERENCES`: the law-generic
tests fail for a law without one (its test is half of adding a law).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

import pinbarrier as pb
from pinbarrier.consistency import keep_consistent

Arrays = tuple[np.ndarray, ...]


def slotine_li(c: Any, q, dq, q_d, dq_d, ddq_d) -> Arrays:  # type: ignore[no-untyped-def]
    dq_r = dq_d - c.lam * (q - q_d)
    ddq_r = ddq_d - c.lam * (dq - dq_d)
    s = dq - dq_r
    return dq_r, ddq_r, -c.kd * s, s


def clamped(c: Any, q, dq, q_d, dq_d, ddq_d) -> Arrays:  # type: ignore[no-untyped-def]
    b = c.bounds
    qd = np.clip(q_d, b.q_lower, b.q_upper)
    u = dq_d - c.lam * (q - qd)
    du = ddq_d - c.lam * (dq - dq_d)
    with np.errstate(invalid="ignore"):
        pos_hi = c.k_position * (b.q_upper - q)
        pos_lo = c.k_position * (b.q_lower - q)
    hi, lo = np.minimum(b.dq_upper, pos_hi), np.maximum(b.dq_lower, pos_lo)
    dq_r = np.clip(u, lo, hi)
    ddq_r = np.where(
        u > hi,
        np.where(pos_hi < b.dq_upper, -c.k_position * dq, 0.0),
        np.where(u < lo, np.where(pos_lo > b.dq_lower, -c.k_position * dq, 0.0), du),
    )
    s = dq - dq_r
    return dq_r, ddq_r, -c.kd * s, s


def paper(c: Any, q, dq, q_d, dq_d, ddq_d) -> Arrays:  # type: ignore[no-untyped-def]
    pos, vel = c.bounds.position, c.bounds.velocity
    if not (pos.contains(q).all() and vel.contains(dq).all()):
        raise pb.NonFiniteError("outside")
    phi1, phi2, phi1_d, phi2_d = pos.forward(q), vel.forward(dq), pos.forward(q_d), vel.forward(dq_d)
    K1, K2 = c.coordinate_gains(q, dq)
    dphi2_d = vel.dforward(dq_d) * ddq_d
    e1, e2 = phi1 - phi1_d, phi2 - phi2_d
    a = dphi2_d - c.lam * e2
    v = phi2_d - c.lam * e1
    r = e2 + c.lam * e1
    return v / K1, a / K2, -c.kd * K2 * r, K2 * r


def _soft_cap(u: np.ndarray, h: np.ndarray, nu: float) -> Arrays:
    hs = np.maximum(h, 1e-12)
    above = u > nu * hs
    with np.errstate(over="ignore", invalid="ignore"):
        t = np.tanh(np.where(above, (u - nu * hs) / ((1.0 - nu) * hs), 0.0))
        sig = np.where(above, hs * (nu + (1.0 - nu) * t), u)
        d_u = np.where(above, 1.0 - t * t, 1.0)
        d_h = np.where(above, nu + (1.0 - nu) * t - (1.0 - t * t) * u / hs, 0.0)
    return sig, d_u, np.where(np.isfinite(h), d_h, 0.0)


def _band_edge(c: Any, dist: np.ndarray, v_cap: np.ndarray, toward: np.ndarray) -> Arrays:
    stop = np.sqrt(2.0 * c.a_brake * np.maximum(dist, 0.0))
    active = stop < v_cap
    h = np.where(active, stop, v_cap)
    return h, np.where(active, -c.a_brake * np.clip(toward / np.maximum(h, 1e-12), -1.0, 1.0), 0.0)


def _just_inside(tr: pb.BarrierTransform, x: np.ndarray) -> np.ndarray:
    eps = 1e-9 * np.where(tr.bounded, tr.upper - tr.lower, 1.0)
    return np.where(tr.bounded, np.clip(x, tr.lower + eps, tr.upper - eps), x)


def barrier_reference(c: Any, q, dq, q_d, dq_d, ddq_d) -> Arrays:  # type: ignore[no-untyped-def]
    """(dq_r, ddq_r, k): theory §4.3 items 1-4."""
    pos, vel = c.bounds.position, c.bounds.velocity
    qb = _just_inside(pos, q)
    J, J_d = pos.dinverse_at(qb), pos.dinverse_at(q_d)
    rho, rho_d = pos.curvature_at(qb), pos.curvature_at(q_d)
    dphi_d = dq_d / J_d
    ddphi_d = ddq_d / J_d - rho_d * dphi_d**2
    dphi_r = dphi_d - c.lam * (pos.forward(qb) - pos.forward(q_d))
    u = J * dphi_r
    du = rho * dq * dphi_r + J * ddphi_d - c.lam * (dq - J * dphi_d)
    hi, dhi = _band_edge(c, c.q_hi - q, c.v_hi, dq)
    lo, dlo = _band_edge(c, q - c.q_lo, -c.v_lo, -dq)
    up_v, up_u, up_h = _soft_cap(u, hi, c.nu)
    lo_v, lo_u, lo_h = _soft_cap(-u, lo, c.nu)
    upper = u > 0
    dq_r = np.where(upper, up_v, -lo_v)
    ddq_r = np.clip(np.where(upper, up_u * du + up_h * dhi, lo_u * du - lo_h * dlo), -c.a_max, c.a_max)
    Kv = vel.dinverse_at(_just_inside(vel, dq))
    growth = np.maximum(c.J_c / J, c.Kv_c / Kv) ** 2
    k = min(c.kappa / c.control_period, float(np.max(c.omega * growth)))
    return dq_r, ddq_r, k


def torque_scale(tau_h: np.ndarray, tau_a: np.ndarray, limit: np.ndarray, eta_min: float) -> float:
    fits = np.abs(tau_h) < limit
    push = fits & (np.abs(tau_a) > 0) & (np.abs(tau_h + tau_a) > limit)
    if not push.any():
        return 1.0
    room = (limit[push] - np.sign(tau_a[push]) * tau_h[push]) / np.abs(tau_a[push])
    return float(np.clip(room.min(), eta_min, 1.0))


def del_prete_limits(q, dq, q_min, q_max, dq_min, dq_max, ddq_max, dt, pos, vel, acc) -> Arrays:  # type: ignore[no-untyped-def]
    """tsid's TaskJointPosVelAccBounds::computeAccLimits over whole vectors (``pos``, ``vel``, ``acc``: per-joint flags)."""
    big = 1e10
    minus = -dq / dt
    q3_up = 2.0 / (dt * dt) * (q_max - q - dt * dq)
    q3_lo = 2.0 / (dt * dt) * (q_min - q - dt * dq)
    with np.errstate(divide="ignore", invalid="ignore"):
        q2_lo = np.where(q != q_min, np.maximum(dq * dq / (2.0 * (q - q_min)), minus), 0.0)
        q2_up = np.where(q != q_max, np.minimum(-(dq * dq) / (2.0 * (q_max - q)), minus), 0.0)
    neg = dq <= 0.0
    ub_pos = np.where(neg, q3_up, np.where(q3_up > minus, q3_up, q2_up))
    lb_pos = np.where(neg, np.where(q3_lo < minus, q3_lo, q2_lo), q3_lo)
    a, qp = 2.0 * dt * dt, q + dt * dq
    b1, b2 = 2.0 * dt * dq + ddq_max * (dt * dt), 2.0 * dt * dq - ddq_max * (dt * dt)  # tsid's order of operations
    d1 = b1 * b1 - 2.0 * a * (dq * dq - 2.0 * ddq_max * (q_max - qp))
    d2 = b2 * b2 - 2.0 * a * (dq * dq - 2.0 * ddq_max * (qp - q_min))
    ub_via = np.maximum(np.where(d1 >= 0, (-b1 + np.sqrt(np.maximum(d1, 0.0))) / a, minus), minus)
    lb_via = np.minimum(np.where(d2 >= 0, (-b2 - np.sqrt(np.maximum(d2, 0.0))) / a, minus), minus)
    ub_pos, lb_pos = np.where(pos, ub_pos, big), np.where(pos, lb_pos, -big)
    ub_via, lb_via = np.where(pos, ub_via, big), np.where(pos, lb_via, -big)
    ub_vel, lb_vel = np.where(vel, (dq_max - dq) / dt, big), np.where(vel, (dq_min - dq) / dt, -big)
    ub_acc, lb_acc = np.where(acc, ddq_max, big), np.where(acc, -ddq_max, -big)
    lb = np.max([lb_pos, lb_via, lb_vel, lb_acc], axis=0)
    ub = np.min([ub_pos, ub_via, ub_vel, ub_acc], axis=0)
    clash = ub < lb
    return np.where(clash & (ub == ub_pos), ub, lb), np.where(clash & (ub != ub_pos), lb, ub)


def del_prete(c: Any, q, dq, q_d, dq_d, ddq_d) -> Arrays:  # type: ignore[no-untyped-def]
    """Computed torque's reference: dq_r = dq, ddq_r = the PD acceleration clipped into Del Prete's interval."""
    b, big = c.bounds, 1e10
    pos = np.isfinite(b.q_lower) | np.isfinite(b.q_upper)
    vel = np.isfinite(b.dq_lower) | np.isfinite(b.dq_upper)
    lo, up = del_prete_limits(
        q, dq, np.maximum(b.q_lower, -big), np.minimum(b.q_upper, big), np.maximum(b.dq_lower, -big),
        np.minimum(b.dq_upper, big), c.acceleration_limit, 2.0 * c.control_period, pos, vel, True,
    )  # fmt: skip
    a = np.clip(ddq_d + c.kv * (dq_d - dq) + c.kp * (q_d - q), lo, up)
    return dq, a, np.zeros_like(q), np.zeros_like(q)


class ReferenceStep:
    """``step`` of a law, restated with numpy; its own estimate (and the barrier law's d̂)."""

    def __init__(self, ctrl: pb.Controller) -> None:
        self.c = ctrl
        self.theta_hat = ctrl.theta_hat.copy()
        self.d_hat = np.zeros(ctrl.robot.nv)
        self.scale = 1.0

    def torque(self, q, dq, q_d, dq_d, ddq_d, theta) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:  # type: ignore[no-untyped-def]
        """(tau, Y, w, learns)."""
        c, robot = self.c, self.c.robot
        if c.name in ("barrier", "certified"):
            dq_r, ddq_r, k = barrier_reference(c, q, dq, q_d, dq_d, ddq_d)
            s = dq - dq_r
            Y = robot.regressor(q, dq, dq_r, ddq_r)
            M = robot.mass_matrix(q)
            hold = Y @ theta + robot.model.armature * ddq_r + self.d_hat - M @ ddq_r
            accel = M @ (ddq_r - k * s)
            self.scale = torque_scale(hold, accel, c.effort, c.min_scale)
            tau = hold + self.scale * accel
            if c.name == "certified":  # the barrier law's torque through the law's own safety filter
                step = c.safety.step(q, dq, tau_nominal=tau, successor=c.chain_samples and c._prev_certified)
                return step.tau, Y, s, c.adapt and self.scale >= 1.0 and not step.clipped
            return tau, Y, s, c.adapt and self.scale >= 1.0
        dq_r, ddq_r, fb, w = REFERENCES[c.name](c, q, dq, q_d, dq_d, ddq_d)
        Y = robot.regressor(q, dq, dq_r, ddq_r)
        tau = Y @ theta + robot.model.armature * ddq_r + fb  # the armature: known, no column in Y
        if c.name == "cbf_qp":
            tau = c.filter(q, dq, tau)
        if c.name == "del_prete":
            tau = np.clip(tau, -c.effort, c.effort)
        return tau, Y, w, c.adapt

    def step(self, q, dq, q_d, dq_d, ddq_d, dt) -> np.ndarray:  # type: ignore[no-untyped-def]
        c = self.c
        tau, Y, w, learns = self.torque(q, dq, q_d, dq_d, ddq_d, self.theta_hat)
        if learns:
            # Y^T w summed row by row as the kernel sums it: the consistency step after it resolves eigenvectors, which
            # would carry a different rounding of this sum into the estimate (seen: 1.2e-12 of the torque on the Panda)
            grad = np.array([sum(w[i] * Y[i, j] for i in range(Y.shape[0])) for j in range(Y.shape[1])])
            self.theta_hat = np.clip(self.theta_hat - dt * c.gamma * grad, c.box.lower, c.box.upper)
            if c.consistency is not None:  # the library's own step (its math: tests/test_consistency.py)
                keep_consistent(self.theta_hat, c.box.lower, c.box.upper, c.gamma, c.consistency)
            if c.name in ("barrier", "certified") and c.observer > 0:
                self.d_hat = np.clip(self.d_hat - dt * c.gamma_d * w, -c.d_box, c.d_box)
        return tau

    def compute(self, q, dq, q_d, dq_d, ddq_d, theta) -> tuple[np.ndarray, np.ndarray]:  # type: ignore[no-untyped-def]
        c = self.c
        tau, Y, w, learns = self.torque(q, dq, q_d, dq_d, ddq_d, theta)
        if not learns:
            return tau, np.zeros_like(theta)
        return tau, c.box.project_rate(theta, -c.gamma * (Y.T @ w))


REFERENCES: dict[str, Callable[..., Arrays]] = {
    "slotine_li": slotine_li,
    "clamped": clamped,
    "paper": paper,
    "cbf_qp": slotine_li,  # the nominal torque; ReferenceStep applies the law's own QP filter
    "barrier": barrier_reference,
    "certified": barrier_reference,  # ReferenceStep applies the law's own safety filter
    "del_prete": del_prete,  # ReferenceStep clips the torque to the effort limits
}
