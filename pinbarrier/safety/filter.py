r"""The certified safety layer: a filter on the nominal law's commanded acceleration (``docs/theory.md`` §8.5).

At each sample, from the measured state and the estimate :math:`\hat\theta`:

1. for each candidate model (the set's centre :math:`\theta_c`; with ``use_estimate`` also the estimate
   :math:`\hat\theta`), the
   effort-feasible box :math:`\bar A = cA`, the acceleration error bound
   :math:`\varepsilon = \varepsilon^m + \eta` (Lemmas 2–3, Assumption A2) and the interval
   :math:`[\ell, u]` of :func:`~pinbarrier.safety.viability.acceleration_box` (Theorem 1);
2. the candidate with a non-empty interval on every joint and the smallest total
   :math:`\sum_j \varepsilon_j/\bar A_j` is used;
3. :math:`a^* = \mathrm{clip}(a^*_{nom}, \ell, u)`, :math:`\tau = \hat M a^* + \hat h` with that model.

If no candidate has a non-empty interval, the state is *not certified*: the filter still returns a
torque (per joint the nominal command clipped into its interval where that is not empty, else the middle of
the empty interval, within the effort box), and records ``certified = False``; Theorem 1 says nothing about
that sample.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigError, NonFiniteError, ShapeError
from .design import Design, choose_design
from .plant_set import ModelAtState, PlantSet
from .uncertainty import Uncertainty
from .viability import AccelerationBox, acceleration_box

if TYPE_CHECKING:
    from ..bounds import JointBounds
    from ..robot import Robot

FloatArray = NDArray[np.float64]


class FilterStep(NamedTuple):
    """What :meth:`SafetyFilter.filter` decided at one sample."""

    tau: FloatArray
    a_cmd: FloatArray
    a_nominal: FloatArray
    box: AccelerationBox
    epsilon: FloatArray  # ε = ε^m + η, the additive bound on |a(t) − a*| over the period (Lemma 5 may admit more)
    eps_model: FloatArray  # ε^m for the chosen box (Lemmas 2–3)
    drift: FloatArray  # η (Lemma 4)
    a_box: FloatArray  # the magnitude box m of the sample (|a*| <= m), chosen by SafetyFilter.search
    model: str  # "estimate" or "center"
    certified: bool
    clipped: bool


class Interval(NamedTuple):
    """:meth:`SafetyFilter.interval` for one magnitude bound :math:`m`."""

    lower: FloatArray  # certified commands, clipped to ±m
    upper: FloatArray
    lower_free: FloatArray  # before the clip to ±m
    upper_free: FloatArray
    m: FloatArray
    eps: FloatArray  # ε^m(m), Lemmas 2–3
    eta: FloatArray  # drift, Lemma 4
    ok: bool


class SafetyFilter:
    """Certified acceleration filter for a sampled loop with period ``control_period`` (§8.5).

    Args:
        robot: the URDF model (the centre of the plant set is built on it).
        bounds: the joint bounds to keep at every instant.
        uncertainty: the declared plant set.
        control_period: :math:`T`, the torque is held for :math:`T`.
        design: the constants :math:`A, b, G_q, G_v`; default :func:`~pinbarrier.safety.design.choose_design`.
        brake: fraction of the braking margin used as :math:`b` (default design only).
        use_estimate: also try the estimate :math:`\\hat\\theta` as the layer's model (default False: the torque is
            always computed with the set's centre, whose torques are the ones Assumption A2's constants were
            sampled for; the estimate still shapes the nominal command).
    """

    def __init__(
        self,
        robot: Robot,
        bounds: JointBounds,
        uncertainty: Uncertainty,
        control_period: float,
        *,
        design: Design | None = None,
        brake: float = 0.5,
        use_estimate: bool = False,
    ) -> None:
        if not (np.isfinite(control_period) and control_period > 0):
            raise ConfigError(f"control_period must be finite and > 0 s, got {control_period}")
        if bounds.nv != robot.nv or uncertainty.nv != robot.nv:
            raise ShapeError(f"bounds ({bounds.nv}) and uncertainty ({uncertainty.nv}) must be for {robot.nv} joints")
        self.robot, self.bounds, self.uncertainty = robot, bounds, uncertainty
        self.T = float(control_period)
        self.plant_set = PlantSet(robot, uncertainty)
        self.design = design if design is not None else choose_design(self.plant_set, bounds, self.T, brake)
        self.b = np.maximum(self.design.brake, 1e-9)
        self.theta_center = self.plant_set.theta_center
        self.use_estimate = bool(use_estimate)
        self.max_iterations = 30
        self.last: FilterStep | None = None

    # ------------------------------------------------------------------ pieces
    def true_limits(self, q: FloatArray, dq: FloatArray, viable_start: bool = False) -> AccelerationBox:
        """Theorem 1's limits on the true acceleration at the worst start of the sensor box (no error taken off);
        ``viable_start``: the true state is known inside and viable (the previous period was certified, Lemma 7)."""
        u, bd = self.uncertainty, self.bounds
        # the end velocity 2 ε_v inside, so that the next sample's worst sensor corner is inside again (§8.5)
        return acceleration_box(
            q, dq, bd.q_lower, bd.q_upper, bd.dq_lower, bd.dq_upper, self.T, self.b, 0.0, u.q_error, u.dq_error,
            end_margin_v=2.0 * u.dq_error, viable_start=viable_start,
        )  # fmt: skip

    def interval(self, ms: ModelAtState, dq: FloatArray, limits: AccelerationBox, m: FloatArray) -> Interval:
        r"""Commands certified for the magnitude bound :math:`|a^*| \le m` (§8.5): the true acceleration stays in
        ``limits`` over the period by Lemma 3 (additive) or Lemma 5 (row bound), whichever admits more, with the
        drift :math:`\eta` of Lemma 4; then clipped to :math:`\pm m`."""
        u, d = self.uncertainty, self.design
        eps, a_mag, eta, consistent = ms.over_period(m, d.G_q, d.G_v, dq, u.q_error, u.dq_error, self.T)
        U = np.minimum(np.minimum(limits.position_upper, limits.velocity_upper), limits.viability_upper) - eta
        L = np.maximum(np.maximum(limits.position_lower, limits.velocity_lower), limits.viability_lower) + eta
        r_lo, r_hi = ms.pc.command_limits(m, a_mag, L, U)
        with np.errstate(invalid="ignore"):
            hi = np.maximum(U - eps, r_hi)
            lo = np.minimum(L + eps, r_lo)
        ok = bool(
            consistent.all()
            and np.isfinite(eta).all()
            and not np.isnan(lo).any()
            and not np.isnan(hi).any()
            and (np.maximum(lo, -m) <= np.minimum(hi, m)).all()
            and ms.fits_effort(m)
        )
        return Interval(np.maximum(lo, -m), np.minimum(hi, m), lo, hi, m, eps, eta, ok)

    def search(self, ms: ModelAtState, dq: FloatArray, limits: AccelerationBox, a_nom: FloatArray) -> Interval:
        r"""The magnitude bound :math:`m` of the sample (§8.5): the design box :math:`cA` if it is certified; else
        the least :math:`m` that is (the iteration :math:`m \leftarrow` need(:math:`m`) from 0 increases to the least
        fixed point, if any is within the effort box of Proposition 5), and boxes between it and :math:`cA` or shaped to the nominal command;
        of those certified, the one that changes the nominal command least."""
        m_full = ms.effort_scale(self.design.accel_limit) * self.design.accel_limit
        scale = np.where(m_full > 0, m_full, 1.0)

        def change(iv: Interval) -> float:
            return float(np.sum(((np.clip(a_nom, iv.lower, iv.upper) - a_nom) / scale) ** 2))

        # the nominal command's own box, beyond c·A where it asks for more, within the effort box (Proposition 5)
        m_nom = np.maximum(m_full, np.abs(a_nom))
        wider = (m_nom > m_full).any() and ms.fits_effort(m_nom)
        full = self.interval(ms, dq, limits, m_full)
        if full.ok:
            if wider:
                iv = self.interval(ms, dq, limits, m_nom)
                if iv.ok:
                    return min((full, iv), key=change)
            return full
        m = np.zeros_like(m_full)
        fixed = None
        for _ in range(self.max_iterations):
            iv = self.interval(ms, dq, limits, m)
            if iv.ok:
                fixed = iv
                break
            if (iv.lower_free > iv.upper_free).any():  # empty at m: larger m only shrinks the interval
                break
            need = np.maximum(np.maximum(iv.lower_free, -iv.upper_free), 0.0)
            m = np.maximum(m, need * (1.0 + 1e-3) + 1e-9 * (1.0 + m_full))
            if not ms.fits_effort(m):  # beyond c·A is fine (the design's least braking box may be), beyond effort not
                break
        if fixed is None:
            return full
        cands = [fixed]
        shaped = np.maximum(fixed.m, np.abs(a_nom))
        if not ms.fits_effort(shaped):
            shaped = np.maximum(fixed.m, np.minimum(np.abs(a_nom), m_full))
        for m_c in (np.maximum(fixed.m, fixed.m + 0.5 * (m_full - fixed.m)), shaped):
            iv = self.interval(ms, dq, limits, m_c)
            if iv.ok:
                cands.append(iv)
        return min(cands, key=change)

    # ------------------------------------------------------------------ the filter
    def step(
        self,
        q: ArrayLike,
        dq: ArrayLike,
        a_star: ArrayLike | None = None,
        theta_hat: ArrayLike | None = None,
        *,
        tau_nominal: ArrayLike | None = None,
        successor: bool = False,
    ) -> FilterStep:
        r"""Filter the nominal command at the measured state; see the module docstring. ``successor``: the caller
        states that this sample follows a *certified* one by exactly one period on the same arm (a loop); then the
        true state is inside and viable (Theorem 2's induction) and Lemma 7 relaxes the limits.

        The nominal command is ``a_star``, or the torque ``tau_nominal`` of the nominal law, converted to
        :math:`a^* = \hat M^{-1}(\tau - \hat h)` in the estimate ``theta_hat`` (the URDF model if None).
        """
        n = self.robot.nv
        q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
        terms = self.plant_set.terms(q, dq) if q.shape == (n,) and dq.shape == (n,) else None
        if (a_star is None) == (tau_nominal is None):
            raise ConfigError("give the nominal command as a_star or as tau_nominal (one of them)")
        if a_star is None:
            tau_n = np.asarray(tau_nominal, dtype=float)
            if terms is None or tau_n.shape != (n,):
                raise ShapeError(f"q, dq and tau_nominal must have shape ({n},)")
            M_e, h_e = self.plant_set.model(terms, self.robot.theta if theta_hat is None else theta_hat)
            try:
                a_star = np.linalg.solve(M_e, tau_n - h_e)
            except np.linalg.LinAlgError:  # an estimate whose mass matrix is singular: fall back to the URDF's
                M_u, h_u = self.plant_set.model(terms, self.robot.theta)
                a_star = np.linalg.solve(M_u, tau_n - h_u)
        a_nom = np.asarray(a_star, dtype=float)
        for name, x in (("q", q), ("dq", dq), ("a_star", a_nom)):
            if x.shape != (n,):
                raise ShapeError(f"{name} must have shape ({n},), got {x.shape}")
            if not np.isfinite(x).all():
                j = int(np.flatnonzero(~np.isfinite(x))[0])
                raise NonFiniteError(f"safety filter: {name} is {x[j]} at joint {self.robot.joint_names[j]!r}")
        assert terms is not None
        cands = [("center", self.theta_center)]
        if theta_hat is not None and self.use_estimate:
            th = np.asarray(theta_hat, dtype=float)
            if th.shape != (self.robot.n_parameters,) or not np.isfinite(th).all():
                raise NonFiniteError("safety filter: theta_hat must be finite with 10 parameters per body")
            cands.insert(0, ("estimate", th))
        limits = self.true_limits(q, dq, viable_start=bool(successor))
        results = []
        for name, th in cands:
            ms = self.plant_set.at(terms, th)
            iv = self.search(ms, dq, limits, a_nom)
            with np.errstate(divide="ignore", invalid="ignore"):
                score = float(np.sum((iv.eps + iv.eta) / iv.m))
            results.append((not iv.ok, score, name, ms, iv))
        results.sort(key=lambda r: (r[0], r[1]))
        bad, _, name, ms, iv = results[0]
        certified = not bad
        if certified:
            a_cmd = np.clip(a_nom, iv.lower, iv.upper)
        else:  # not certified, best effort without a guarantee: per joint the nominal command clipped into its
            # interval where that is not empty, else the middle of the empty interval (the command that exceeds
            # its two ends least), within the effort box
            m_full = iv.m  # search returns the design box c·A whenever nothing is certified
            with np.errstate(invalid="ignore"):
                a_cmd = np.where(iv.lower <= iv.upper, np.clip(a_nom, iv.lower, iv.upper), 0.5 * (iv.lower + iv.upper))
            a_cmd = np.clip(np.where(np.isfinite(a_cmd), a_cmd, -np.sign(dq) * m_full), -m_full, m_full)
        tau = ms.M_hat @ a_cmd + ms.h_hat
        eff = self.robot.effort_limit
        # Proposition 5 keeps |tau| within the limits unless the holding torque alone exceeds them (c = 0): then the
        # clip below changes the torque and the sample is not certified
        certified = certified and bool((np.abs(tau) <= eff * (1 + 1e-12)).all())
        tau = np.clip(tau, -eff, eff)
        if not np.isfinite(tau).all():
            raise NonFiniteError(f"safety filter: torque {tau} is not finite at q = {q}, dq = {dq}")
        box = limits._replace(lower=iv.lower, upper=iv.upper)
        step = FilterStep(
            tau, a_cmd, a_nom, box, iv.eps + iv.eta, iv.eps, iv.eta, iv.m, name, certified, bool((a_cmd != a_nom).any())
        )
        self.last = step
        return step

    def filter(
        self,
        q: ArrayLike,
        dq: ArrayLike,
        a_star: ArrayLike | None = None,
        theta_hat: ArrayLike | None = None,
        *,
        tau_nominal: ArrayLike | None = None,
    ) -> FloatArray:
        """Torque to hold for one period; details of the decision in :attr:`last`."""
        return self.step(q, dq, a_star, theta_hat, tau_nominal=tau_nominal).tau
