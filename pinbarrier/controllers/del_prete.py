r"""Computed torque on the nominal model behind Del Prete's acceleration intervals (baseline "del_prete").

A. Del Prete, *Joint position and velocity bounds in discrete-time acceleration/torque control of
robot manipulators*, IEEE RA-L 3(1), 2018, as implemented in tsid by
``TaskJointPosVelAccBounds::computeAccLimits`` (``src/tasks/task-joint-posVelAcc-bounds.cpp`` of
stack-of-tasks/tsid, commit 0431e6642d3b2a3c2f534baa37830a23e08770e2; docs/theory.md §4.5). Per
joint, with the nominal URDF model (:math:`\hat\theta = \theta_{URDF}`, never adapted):

.. math::
   a_{des} = \ddot q_d + K_v(\dot q_d - \dot q) + K_p(q_d - q),\qquad
   a = \mathrm{clip}\big(a_{des},\ \underline a(q, \dot q),\ \bar a(q, \dot q)\big),\qquad
   \tau = \mathrm{clip}\big(\hat M(q)a + \hat h(q, \dot q),\ -\tau_{\max},\ \tau_{\max}\big),

where :math:`[\underline a, \bar a]` (:func:`acc_limits`) is the intersection of the intervals
from the position bound (with the extremum inside the step), the velocity bound, viability with
the maximum deceleration :math:`\ddot q_{\max}` and the box :math:`\pm\ddot q_{\max}`, over tsid's
horizon :math:`\delta t = 2T` (tsid's constructor stores ``m_dt = 2*dt``).

The box :math:`\ddot q_{\max}` (:func:`nominal_acceleration_box`) is chosen from the effort limits
and the nominal model: :math:`\ddot q_{\max} = s\,w` with :math:`w_i = \tau_{\max,i}/\hat M_{ii}(q_c)`
(what joint i alone reaches at the middle of its range) and the largest :math:`s \le 1` such that
:math:`\sum_i |\hat M_{ji}(q)|\,s\,w_i \le \tau_{\max,j} - |\hat g_j(q)|` for every joint j at 64
seeded configurations inside the position bounds and the middle one (room floored at
:math:`0.05\,\tau_{\max,j}`): any acceleration in the box then fits the effort limits, on the
*nominal* model, at zero velocity, at those configurations -- a sampled choice, not a bound.

Nothing here accounts for model error, payloads, pushes or sensor noise: the intervals hold the
nominal model's prediction, not the true arm's motion. The campaign measures what that costs.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from ..bounds import JointBounds
from ..errors import ConfigError
from ..kernels import columns, jit, put, table
from ..robot import Robot
from .base import Controller, FloatArray, _gain_vector

BIG = 1e10
"""tsid's value of a bound that is not imposed (``Vector::Constant(m_na, 1, 1e10)`` in the constructor)."""


@jit
def acc_limits(q, dq, q_min, q_max, dq_min, dq_max, ddq_max, dt, impose_pos, impose_vel, impose_acc):  # type: ignore[no-untyped-def]
    """One joint's ``(ddqLB, ddqUB)``: tsid's ``TaskJointPosVelAccBounds::computeAccLimits``, line by line.

    ``dt`` is tsid's ``m_dt`` (twice the period given to tsid's constructor). ``impose_pos`` imposes the
    position and the viability bounds (tsid's ``setPositionBounds`` sets both flags); ``ddq_max`` is used
    by viability whether or not ``impose_acc`` imposes the box (tsid's default ``m_ddqMax`` is 1e10).
    The one generalisation: velocity bounds ``[dq_min, dq_max]`` (tsid: ``[-dqMax, dqMax]``).
    """
    minus_dq_over_dt = -dq / dt
    # computeAccLimitsFromPosLimits
    lb_pos, ub_pos = -BIG, BIG
    if impose_pos:
        two_dt_sq = 2.0 / (dt * dt)
        ddq_max_q3 = two_dt_sq * (q_max - q - dt * dq)
        ddq_min_q3 = two_dt_sq * (q_min - q - dt * dq)
        if dq <= 0.0:
            ub_pos = ddq_max_q3
            if ddq_min_q3 < minus_dq_over_dt:
                lb_pos = ddq_min_q3
            elif q != q_min:
                lb_pos = max((dq * dq) / (2.0 * (q - q_min)), minus_dq_over_dt)  # the extremum inside the step
            else:
                lb_pos = 0.0
        else:
            lb_pos = ddq_min_q3
            if ddq_max_q3 > minus_dq_over_dt:
                ub_pos = ddq_max_q3
            elif q != q_max:
                ub_pos = min(-(dq * dq) / (2.0 * (q_max - q)), minus_dq_over_dt)
            else:
                ub_pos = 0.0
    # velocity: dq + dt*ddq inside the velocity bounds
    lb_vel, ub_vel = -BIG, BIG
    if impose_vel:
        lb_vel = (dq_min - dq) / dt
        ub_vel = (dq_max - dq) / dt
    # computeAccLimitsFromViability: after the step, braking at ddq_max must still stop before the bound
    lb_via, ub_via = -BIG, BIG
    if impose_pos:
        dt_square = dt * dt
        two_a = 2.0 * dt_square
        dt_two_dq = 2.0 * (dt * dq)
        dt_ddq_max_dt = ddq_max * dt_square
        q_plus_dt_dq = q + dt * dq
        b_1 = dt_two_dq + dt_ddq_max_dt
        b_2 = dt_two_dq - dt_ddq_max_dt
        c_1 = dq * dq - (2.0 * ddq_max) * (q_max - q_plus_dt_dq)
        delta_1 = b_1 * b_1 - 2.0 * two_a * c_1
        c_2 = dq * dq - (2.0 * ddq_max) * (q_plus_dt_dq - q_min)
        delta_2 = b_2 * b_2 - 2.0 * two_a * c_2
        ddq_1 = (-b_1 + math.sqrt(delta_1)) / two_a if delta_1 >= 0.0 else minus_dq_over_dt
        ddq_2 = (-b_2 - math.sqrt(delta_2)) / two_a if delta_2 >= 0.0 else minus_dq_over_dt
        ub_via = max(ddq_1, minus_dq_over_dt)
        lb_via = min(ddq_2, minus_dq_over_dt)
    lb_acc, ub_acc = -BIG, BIG
    if impose_acc:
        lb_acc, ub_acc = -ddq_max, ddq_max
    # the most conservative limit; on a conflict the position upper bound wins, else the lower bound
    lb = max(max(lb_pos, lb_via), max(lb_vel, lb_acc))
    ub = min(min(ub_pos, ub_via), min(ub_vel, ub_acc))
    if ub < lb:
        if ub == ub_pos:
            lb = ub
        else:
            ub = lb
    return lb, ub


class Params(NamedTuple):
    """Per-joint constants: bounds (tsid's 1e10 where not imposed), flags, :math:`\\ddot q_{\\max}`, gains, horizon."""

    q_lower: float
    q_upper: float
    dq_lower: float
    dq_upper: float
    ddq_max: float
    impose_pos: float
    impose_vel: float
    impose_acc: float
    kp: float
    kv: float
    horizon: float


C = columns(Params)


@jit
def del_prete_terms(q, dq, q_d, dq_d, ddq_d, P, out):  # type: ignore[no-untyped-def]
    """Per joint: :math:`\\dot q_r = \\dot q`, :math:`\\ddot q_r = a` (the clipped PD acceleration), so
    that :math:`Y\\hat\\theta = \\hat M a + \\hat h`; no feedback torque, no adaptation (:math:`w = 0`)."""
    for j in range(q.shape[0]):
        lo, up = acc_limits(
            q[j],
            dq[j],
            P[j, C.q_lower],
            P[j, C.q_upper],
            P[j, C.dq_lower],
            P[j, C.dq_upper],
            P[j, C.ddq_max],
            P[j, C.horizon],
            P[j, C.impose_pos] != 0.0,
            P[j, C.impose_vel] != 0.0,
            P[j, C.impose_acc] != 0.0,
        )
        a_des = ddq_d[j] + P[j, C.kv] * (dq_d[j] - dq[j]) + P[j, C.kp] * (q_d[j] - q[j])
        a = min(max(a_des, lo), up)
        if a_des != a_des:  # keep a NaN input visible (min/max would drop it)
            a = a_des
        put(out, j, dq[j], dq[j], a, 0.0, 0.0)
    return 0.0


def nominal_acceleration_box(robot: Robot, bounds: JointBounds, samples: int = 64, floor: float = 0.05) -> FloatArray:
    """:math:`\\ddot q_{\\max}` from the effort limits and the nominal model (module docstring).

    Joints with no effort limit get tsid's 1e10 and are left out of the scale (nothing limits them).
    """
    n = robot.nv
    tau = robot.effort_limit
    limited = np.isfinite(tau)
    lo = np.where(np.isfinite(bounds.q_lower), bounds.q_lower, -np.pi)
    up = np.where(np.isfinite(bounds.q_upper), bounds.q_upper, np.pi)
    rng = np.random.default_rng(0)  # fixed: a law must not depend on a global seed
    qs = [0.5 * (lo + up), *(rng.uniform(lo, up) for _ in range(samples))]
    w = np.full(n, BIG)
    w[limited] = tau[limited] / np.diag(robot.mass_matrix(qs[0]))[limited]
    s = 1.0
    if limited.any():
        for q in qs:
            M, g = robot.mass_matrix(q), robot.gravity(q)
            room = np.maximum(tau - np.abs(g), floor * tau)[limited]
            load = (np.abs(M)[np.ix_(limited, limited)] * w[limited]).sum(axis=1)
            s = min(s, float(np.min(room / load)))
    return np.where(limited, s * w, BIG)


class DelPrete(Controller):
    """Computed torque on the nominal model with Del Prete's acceleration intervals (no adaptation).

    Args (beyond :class:`Controller`'s; ``kd``, ``lam``, ``gamma`` are not used):
        kp, kv: PD gains on the acceleration (scalar or per joint), 1/s² and 1/s; default
            :math:`\\omega^2` and :math:`2\\omega` with :math:`\\omega` = ``bandwidth`` (critically damped).
        acceleration_limit: :math:`\\ddot q_{\\max}` per joint; default :func:`nominal_acceleration_box`.
        control_period: :math:`T`; the intervals use tsid's horizon :math:`2T`.
    """

    name = "del_prete"
    terms = staticmethod(del_prete_terms)

    def __init__(
        self,
        *args: Any,
        kp: ArrayLike | None = None,
        kv: ArrayLike | None = None,
        acceleration_limit: ArrayLike | None = None,
        control_period: float = 1e-3,
        **kwargs: Any,
    ) -> None:
        if kwargs.get("adapt", False):
            raise ConfigError("del_prete uses the nominal model and never adapts; leave adapt unset or False")
        kwargs["adapt"] = False
        super().__init__(*args, **kwargs)
        bandwidth = float(kwargs.get("bandwidth", 20.0))
        n = self.robot.nv
        self.kp = _gain_vector(bandwidth**2 if kp is None else kp, n, "kp")
        self.kv = _gain_vector(2.0 * bandwidth if kv is None else kv, n, "kv")
        if not (np.isfinite(control_period) and control_period > 0):
            raise ConfigError(f"control_period must be finite and > 0, got {control_period}")
        self.control_period = float(control_period)
        if acceleration_limit is None:
            self.acceleration_limit = nominal_acceleration_box(self.robot, self.bounds)
        else:
            self.acceleration_limit = _gain_vector(acceleration_limit, n, "acceleration_limit")
        self.effort = self.robot.effort_limit.copy()

    def parameters(self) -> FloatArray:
        b = self.bounds
        pos = np.isfinite(b.q_lower) | np.isfinite(b.q_upper)
        vel = np.isfinite(b.dq_lower) | np.isfinite(b.dq_upper)
        acc = np.isfinite(self.acceleration_limit)
        values: dict[str, ArrayLike] = {
            "q_lower": np.maximum(b.q_lower, -BIG),
            "q_upper": np.minimum(b.q_upper, BIG),
            "dq_lower": np.maximum(b.dq_lower, -BIG),
            "dq_upper": np.minimum(b.dq_upper, BIG),
            "ddq_max": np.where(acc, self.acceleration_limit, BIG),
        }
        values |= {"impose_pos": pos, "impose_vel": vel, "impose_acc": acc}
        values |= {"kp": self.kp, "kv": self.kv, "horizon": 2.0 * self.control_period}  # tsid: m_dt = 2*dt
        return table(Params, values, self.robot.nv)

    def _command(self, Y: FloatArray, theta: FloatArray, aux: float, qc: FloatArray) -> tuple[FloatArray, bool]:
        """:math:`\\hat M a + \\hat h`, clipped to the effort limits (a NaN stays a NaN)."""
        tau, finite = super()._command(Y, theta, aux, qc)
        np.clip(tau, -self.effort, self.effort, out=tau)
        return tau, finite
