r"""A small sampled loop for the safety layer: nominal law → filter → torque held for :math:`T` → true plant.

The true plant is integrated with RK4 substeps and every substep is checked against the bounds, so a
crossing between samples is seen. Used by the tests and ``benchmarks/certified_campaign.py``; the lead's
:func:`pinbarrier.track` wiring replaces it for normal use.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from ..bounds import JointBounds
    from ..robot import Robot
    from .filter import SafetyFilter

FloatArray = NDArray[np.float64]


class LoopResult(NamedTuple):
    t: FloatArray
    q: FloatArray  # (steps+1, n) at the samples
    dq: FloatArray
    q_d: FloatArray
    crossings: int  # substeps with some joint outside its bounds
    worst_margin: float  # smallest signed margin seen at any substep (negative = crossed)
    uncertified: int  # samples where the filter's interval was empty
    clipped: int  # samples where the filter changed the nominal command
    finite: bool
    drift_proved: int = 0  # samples whose drift Lemma 8 proved (with a filter that checks it; §8.3)
    one_torque: int = 0  # samples certified by the layer's second route (Lemma 10, one torque; §8.5)


def rk4_hold(plant: Robot, q: FloatArray, dq: FloatArray, tau: FloatArray, h: float) -> tuple[FloatArray, FloatArray]:
    def f(x: FloatArray, v: FloatArray) -> FloatArray:
        return np.asarray(plant.forward_dynamics(x, v, tau))

    k1q, k1v = dq, f(q, dq)
    k2q, k2v = dq + 0.5 * h * k1v, f(q + 0.5 * h * k1q, dq + 0.5 * h * k1v)
    k3q, k3v = dq + 0.5 * h * k2v, f(q + 0.5 * h * k2q, dq + 0.5 * h * k2v)
    k4q, k4v = dq + h * k3v, f(q + h * k3q, dq + h * k3v)
    return q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q), dq + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)


def run_loop(
    law,  # type: ignore[no-untyped-def]
    safety: SafetyFilter | None,
    plant_at: Callable[[float], Any],
    bounds: JointBounds,
    desired: Callable[[float], tuple[FloatArray, FloatArray, FloatArray]],
    q0: ArrayLike,
    dq0: ArrayLike,
    duration: float,
    T: float,
    substeps: int = 4,
    push: Callable[[float], FloatArray] | None = None,
    noise: tuple[FloatArray, FloatArray] | None = None,
    rng: np.random.Generator | None = None,
    integrate: Callable[[Any, FloatArray, FloatArray, FloatArray, float], tuple[FloatArray, FloatArray]] = rk4_hold,
    timing: Callable[[int], tuple[float, float]] | None = None,
) -> LoopResult:
    """Run ``duration`` s; ``plant_at(t)`` gives the true plant (pick-up/drop), ``push(t)`` the external torque
    (held per substep), ``noise = (eps_q, eps_v)`` uniform sensor errors; ``integrate(plant, q, dq, tau, h)``
    advances the plant by one substep (default RK4 on Pinocchio's forward dynamics; e.g.
    ``lambda p, q, dq, tau, h: p.step(q, dq, tau, h)`` for a :class:`~pinbarrier.mujoco_plant.MujocoPlant`).
    ``timing(k)`` = (time to the next sample, delay of sample ``k``'s torque): the previous torque acts for the
    delay (at most the time to the next sample), then the new one; default ``(T, 0)``. The first torque acts from
    the first sample (the arm is released then). The law is stepped with the time since the previous sample."""
    rng = rng or np.random.default_rng(0)
    q, dq = np.array(q0, dtype=float), np.array(dq0, dtype=float)
    n = q.shape[0]
    if timing is None:
        steps = int(round(duration / T))
        plan = [(T, 0.0)] * steps
    else:
        plan, elapsed = [], 0.0
        while elapsed < duration - 1e-12:
            h_k, d_k = timing(len(plan))
            plan.append((float(h_k), min(float(d_k), float(h_k))))
            elapsed += float(h_k)
        steps = len(plan)
    Q, V, QD = np.empty((steps + 1, n)), np.empty((steps + 1, n)), np.empty((steps + 1, n))
    Q[0], V[0] = q, dq
    crossings = uncertified = clipped = proved = second = 0
    prev_certified = False  # Lemma 7 only after a certified sample (within the declared timing)
    worst = np.inf
    finite = True
    h = T / substeps
    t, times = 0.0, np.zeros(steps + 1)
    tau_prev: FloatArray | None = None
    for k in range(steps):
        period, delay = plan[k]
        if timing is None:
            t = k * T  # as before: no accumulated round-off in the sample times
        q_d, dq_d, ddq_d = desired(t)
        QD[k] = q_d
        qm, vm = q.copy(), dq.copy()
        if noise is not None:
            qm += noise[0] * rng.uniform(-1, 1, n)
            vm += noise[1] * rng.uniform(-1, 1, n)
        tau_nom = law.step(qm, vm, q_d, dq_d, ddq_d, plan[k - 1][0] if k else T)
        if safety is not None:
            st = safety.step(qm, vm, None, law.theta_hat, tau_nominal=tau_nom, successor=prev_certified)
            prev_certified = st.certified
            tau = st.tau
            uncertified += not st.certified
            clipped += st.clipped
            proved += st.drift_proved is True
            second += st.model == "one torque"
        else:
            tau = tau_nom
        pieces = [(tau_prev if tau_prev is not None else tau, delay), (tau, period - delay)]
        tau_prev = tau
        start = t
        for held, span in pieces:
            count = int(np.ceil(span / h - 1e-9)) if span > 0 else 0
            for i in range(count):
                ti = start + i * (span / count)
                plant = plant_at(ti)
                ext = push(ti) if push is not None else 0.0
                q, dq = integrate(plant, q, dq, held + ext, span / count)
                if not (np.isfinite(q).all() and np.isfinite(dq).all()):
                    finite = False
                    break
                m = min(np.min(x) for x in bounds.margins(q, dq))
                worst = min(worst, float(m))
                crossings += int(m < 0)
            if not finite:
                break
            start += span
        if not finite:
            break
        t += period
        times[k + 1] = t
        Q[k + 1], V[k + 1] = q, dq
    QD[-1] = desired(t if timing is not None else steps * T)[0]
    return LoopResult(
        times if timing is not None else np.arange(steps + 1, dtype=np.float64) * np.float64(T),
        Q,
        V,
        QD,
        int(crossings),
        worst,
        uncertified,
        clipped,
        finite,
        proved,
        second,
    )
