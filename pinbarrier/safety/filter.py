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
torque (the braking command of the centre model, saturated to the effort limits), and records
``certified = False``; Theorem 1 says nothing about that sample.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigError, NonFiniteError, ShapeError
from .design import Design, choose_design
from .plant_set import PlantSet, drift_bound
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
    epsilon: FloatArray  # ε = ε^m + η, the bound on |a(t) − a*| over the period
    eps_model: FloatArray
    drift: FloatArray
    a_box: FloatArray
    model: str  # "estimate" or "center"
    certified: bool
    clipped: bool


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
        self.last: FilterStep | None = None

    # ------------------------------------------------------------------ pieces
    def candidate(self, terms, q: FloatArray, dq: FloatArray, theta: FloatArray):  # type: ignore[no-untyped-def]
        """(ErrorBound, eta, box, certified) for one model at the measured state."""
        u, d = self.uncertainty, self.design
        eb = self.plant_set.model_error(terms, theta, d.accel_limit)
        eta, consistent = drift_bound(d.G_q, d.G_v, dq, eb.a_box, eb.eps_model, u.q_error, u.dq_error, self.T)
        eps = eb.eps_model + eta
        bd = self.bounds
        box = acceleration_box(
            q,
            dq,
            bd.q_lower,
            bd.q_upper,
            bd.dq_lower,
            bd.dq_upper,
            self.T,
            self.b,
            eps,
            u.q_error,
            u.dq_error,
            eb.a_box,
        )
        ok = bool(consistent.all() and np.isfinite(eps).all() and not box.empty.any())
        return eb, eta, box, ok

    # ------------------------------------------------------------------ the filter
    def step(
        self,
        q: ArrayLike,
        dq: ArrayLike,
        a_star: ArrayLike | None = None,
        theta_hat: ArrayLike | None = None,
        *,
        tau_nominal: ArrayLike | None = None,
    ) -> FilterStep:
        r"""Filter the nominal command at the measured state; see the module docstring.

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
        results = []
        for name, th in cands:
            eb, eta, box, ok = self.candidate(terms, q, dq, th)
            with np.errstate(divide="ignore", invalid="ignore"):
                score = float(np.sum((eb.eps_model + eta) / eb.a_box))
            results.append((not ok, score, name, th, eb, eta, box))
        results.sort(key=lambda r: (r[0], r[1]))
        bad, _, name, _th, eb, eta, box = results[0]
        certified = not bad
        if certified:
            a_cmd = np.clip(a_nom, box.lower, box.upper)
        else:  # not certified: brake toward rest inside the effort box, without a guarantee
            a_cmd = np.clip(-np.sign(dq) * eb.a_box, -eb.a_box, eb.a_box)
        tau = eb.M_hat @ a_cmd + eb.h_hat
        eff = self.robot.effort_limit
        # Proposition 5 keeps |tau| within the limits unless the holding torque alone exceeds them (c = 0): then the
        # clip below changes the torque and the sample is not certified
        certified = certified and bool((np.abs(tau) <= eff * (1 + 1e-12)).all())
        tau = np.clip(tau, -eff, eff)
        if not np.isfinite(tau).all():
            raise NonFiniteError(f"safety filter: torque {tau} is not finite at q = {q}, dq = {dq}")
        eps = eb.eps_model + eta
        step = FilterStep(
            tau, a_cmd, a_nom, box, eps, eb.eps_model, eta, eb.a_box, name, certified, bool((a_cmd != a_nom).any())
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
