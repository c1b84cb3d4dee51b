r"""The certified safety layer: a filter on the nominal law's commanded acceleration (``docs/theory.md`` §8.5).

At each sample, from the measured state and the estimate :math:`\hat\theta`:

0. the search's shortcut (default; not with a declared delay or ``use_estimate``): if the box
   :math:`m = \max(cA, |a^*_{nom}|)`, at least the search's first box, is certified with Lemma 2's bound alone and
   holds the command, the command goes out as it is (``FilterStep.shortcut``) and the steps below are skipped. With
   ``quick=True`` the quick path instead, the same test on the nominal command's own box :math:`m = |a^*_{nom}|`
   (``FilterStep.quick``; both :func:`lemma2_interval`);
1. for each candidate model (the set's centre :math:`\theta_c`; with ``use_estimate`` also the estimate
   :math:`\hat\theta`), the
   effort-feasible box :math:`\bar A = cA`, the acceleration error bound
   :math:`\varepsilon = \varepsilon^m + \eta` (Lemmas 2–3, Assumption A2) and the interval
   :math:`[\ell, u]` of :func:`~pinbarrier.safety.viability.acceleration_box` (Theorem 1);
2. the candidate with a non-empty interval on every joint and the smallest total
   :math:`\sum_j \varepsilon_j/\bar A_j` is used;
3. :math:`a^* = \mathrm{clip}(a^*_{nom}, \ell, u)`, :math:`\tau = \hat M a^* + \hat h` with that model.

If no candidate has a non-empty interval, the filter takes its second route
(:func:`~pinbarrier.safety.one_torque.one_torque_step`): one torque within the effort limits whose every plant's
acceleration Lemma 10 keeps in Theorem 1's limits (``FilterStep.model == "one torque"``). If that fails too, the
state is *not certified*: the filter still returns a torque (per joint the nominal command clipped into its
interval where that is not empty, else the middle of the empty interval, within the effort box), and records
``certified = False``; Theorem 1 says nothing about that sample.

The interval of a box (:func:`certified_interval`) and the box search (:func:`search_box`) are compiled
(numba) over the compiled bounds of :mod:`.plant_set` and :mod:`.viability`. :meth:`SafetyFilter.step` takes the
state's kinematic terms (:meth:`~.plant_set.PlantSet.step_terms`: the robot's compiled chain, or Pinocchio's calls)
and then makes one compiled call,
:func:`filter_kernel`, which runs the same functions as the documented pieces (``PlantSet.terms``/``at``,
:meth:`SafetyFilter.true_limits`, :meth:`SafetyFilter.search`) without building their Python results.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigError, NonFiniteError, ShapeError
from ..kernels import jit
from .design import BRAKE, Design, choose_design
from .drift import DriftConstants, derivative_bounds, proved_drift
from .levers import revolute_chain
from .one_torque import one_torque_step
from .plant_set import (
    ModelAtState,
    PlantSet,
    StateTerms,
    drift_box,
    model_lemma2,
    model_terms,
    ms_effort_scale,
    ms_fits_effort,
    ms_lemma2,
    ms_over_period,
    payload_force,
    pc_command_limits,
    state_terms,
    with_payload_force,
    with_preconditioning,
)
from .uncertainty import Uncertainty
from .viability import AccelerationBox, box_rows

if TYPE_CHECKING:
    from ..bounds import JointBounds
    from ..robot import Robot

FloatArray = NDArray[np.float64]


OUT_ROWS = 17
"""Rows of :func:`filter_kernel`'s ``out``: ``tau, a_cmd, a_nom``, six limits, eight interval arrays."""

QUICK_FLOOR = 0.25
"""The quick path's default box floor :math:`\\kappa` (§8.5): on all 17 campaign arms it left no uncertified sample
beyond the search's own and tracked at 0.5-1.6 times the barrier law's RMS (docs/benchmarks.md)."""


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
    model: str  # "estimate" or "center" (the box), "one torque" (Lemma 10's route: box holds its interval)
    certified: bool
    clipped: bool
    drift_proved: bool | None = None  # Lemma 8's bound <= the drift allowed for (no A2 needed); None: not checked
    quick: bool = False  # decided by the quick path (Lemma 2 alone on the command's own box; §8.5)
    shortcut: bool = False  # decided by the search's shortcut (Lemma 2 alone on max(cA, |a*|); §8.5)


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
    a_mag: FloatArray  # >= |a^(m)| for every command of the box (Lemma 5 (i)); the true |a(t)| <= a_mag + eta


class SafetyFilter:
    """Certified acceleration filter for a sampled loop with period ``control_period`` (§8.5).

    Args:
        robot: the URDF model (the centre of the plant set is built on it).
        bounds: the joint bounds to keep at every instant.
        uncertainty: the declared plant set.
        control_period: :math:`T`, the torque is held for :math:`T`.
        design: the constants :math:`A, b, G_q, G_v`; default :func:`~pinbarrier.safety.design.choose_design`.
        brake: fraction of the braking margin used as :math:`b`, in (0, 1] (default design only; default
            :data:`~pinbarrier.safety.design.BRAKE`).
        use_estimate: also try the estimate :math:`\\hat\\theta` as the layer's model (default False: the torque is
            always computed with the set's centre, as in the campaign's runs; the estimate still shapes the nominal
            command).
        check_drift: at every certified sample, also compute Lemma 8's proved drift bound (revolute joints; about
            (n_b + 2)(n + 1) RNEA-derivative calls) and record in ``FilterStep.drift_proved`` whether it is below the drift the
            interval allowed for: where it is, the sample's guarantee does not rest on Assumption A2.
        drift: Assumption A2's form (default design only): ``"constant"`` (sampled over the torques) or
            ``"torque-free"`` (the smaller of that and :math:`G^0 + H|a|`, ``docs/theory.md`` §8.3): larger sets pass,
            and more samples are left uncertified (run v14, docs/benchmarks.md).
        box_route: certify with the box of commands first (default). False: every sample by the second route
            alone (one torque, Lemma 10; a linear program of 10-50 ms a sample on a 6-joint arm), e.g. to see what
            that route does in a loop: along the campaign's motions the box certifies every sample it can.
        quick: try the quick path first (default None: on, but with a declared ``delay`` or ``check_drift``): the
            box :math:`\\max(|a^*_{nom}|, \\kappa cA)` with Lemma 2's bound alone, which certifies the command as it is
            at most samples of a certified run and costs less than the full search (§8.5). Each sample it decides is
            certified as any other. It keeps commands that the search would clip, so the loop could reach states that
            no box certifies (recursive feasibility, proved for neither): with the floor :math:`\\kappa` = 0.25 the
            campaign saw that on no arm beyond the search's own (docs/benchmarks.md, "The layer's default"). True:
            on (but with a ``delay``, whose next start its wider bounds would widen); False: off (the search, with
            its shortcut).
        shortcut: before the search, try Lemma 2's bound alone on the box :math:`\\max(cA, |a^*_{nom}|)` (default
            True; §8.5). Where it certifies the command as it is, the command goes out and the search is skipped.
            Its box is at least the search's first and Lemma 2's bound at least the search's, so its interval is
            (but for Lemma 4's raise of an inconsistent drift) within the search's, and where it decides, the
            search keeps the command too: measured along campaign loops on 10 arms, and along certified loops in
            ``tests/test_safety.py`` (the torques bit for bit); not proved. False: the search at every sample (the
            filter as in runs v13-v17). Off with a declared ``delay``, with ``quick`` and with ``check_drift``
            (Lemma 8's drift, computed for the interval's larger bound on :math:`|a|`, would prove fewer samples).
        quick_floor: with ``quick``, the quick path's box is :math:`\\max(|a^*_{nom}|, \\kappa cA)`, :math:`\\kappa` =
            ``quick_floor`` in [0, 1] (default None: :data:`QUICK_FLOOR`). A larger :math:`\\kappa` keeps a kept command
            further from Theorem 1's limits, as the search's clip does, and clips more: on UR10 and kinova (200
            campaign trials each) 0 left UR10's trial 26 with 43 uncertified samples, 0.25 and 0.5 none, at a median
            tracking RMS of 1.00 and 1.58 (0.25) and 1.74 and 4.91 (0.5) times the barrier law's (the search alone:
            10.4 and 17.7; docs/benchmarks.md). 1 is the search's shortcut.
        shortcut_backoff: after a sample where the shortcut does not decide, the search alone runs for this many
            samples (default 8): on an arm where Lemma 2's bound is rarely enough (SO-100's light wrist) the
            shortcut's interval would otherwise cost about a tenth of a step at every sample for nothing
            (``benchmarks/shortcut.py``). 0: try it at every sample. Only the cost depends on it.
    """

    def __init__(
        self,
        robot: Robot,
        bounds: JointBounds,
        uncertainty: Uncertainty,
        control_period: float,
        *,
        design: Design | None = None,
        brake: float = BRAKE,
        use_estimate: bool = False,
        check_drift: bool = False,
        box_route: bool = True,
        drift: str = "constant",
        quick: bool | None = None,
        shortcut: bool = True,
        shortcut_backoff: int = 8,
        quick_floor: float | None = None,
    ) -> None:
        if not (np.isfinite(control_period) and control_period > 0):
            raise ConfigError(f"control_period must be finite and > 0 s, got {control_period}")
        if not 0.0 < brake <= 1.0:
            raise ConfigError(f"brake must be in (0, 1] (the fraction of the braking margin used as b), got {brake}")
        if bounds.nv != robot.nv or uncertainty.nv != robot.nv:
            raise ShapeError(f"bounds ({bounds.nv}) and uncertainty ({uncertainty.nv}) must be for {robot.nv} joints")
        self.robot, self.bounds, self.uncertainty = robot, bounds, uncertainty
        self.T = float(control_period)
        # H: the longest time one torque acts after its sample (late samples, delayed torques; §8.5, Theorem 3)
        self.H = uncertainty.horizon(self.T)
        self.delay = uncertainty.delay
        self.plant_set = PlantSet(robot, uncertainty)
        self.design = (
            design if design is not None else choose_design(self.plant_set, bounds, self.H, brake, drift=drift)
        )
        self.b = np.maximum(self.design.brake, 1e-9)
        self.theta_center = self.plant_set.theta_center
        self.use_estimate = bool(use_estimate)
        self.box_route = bool(box_route)
        # by default off with check_drift, as the shortcut: Lemma 8's proved drift grows with Lemma 2's larger bound
        self.quick = (not check_drift if quick is None else bool(quick)) and self.delay == 0
        # the shortcut's interval (Lemma 2's) would also set a delayed run's next start, so it is off there too
        # off with check_drift too: Lemma 8's proved drift grows with the interval's bound on |a|, which is Lemma
        # 2's (larger) on the shortcut's samples, and would leave samples unproved that the search's interval proves
        self.shortcut = bool(shortcut) and not self.quick and self.delay == 0 and not check_drift
        if not (isinstance(shortcut_backoff, int) and shortcut_backoff >= 0):
            raise ConfigError(f"shortcut_backoff must be an integer >= 0 (samples), got {shortcut_backoff!r}")
        self.shortcut_backoff = shortcut_backoff
        quick_floor = QUICK_FLOOR if quick_floor is None else quick_floor
        if not (isinstance(quick_floor, (int, float)) and 0.0 <= quick_floor <= 1.0):
            raise ConfigError(f"quick_floor must be in [0, 1] (a fraction of the search's box cA), got {quick_floor!r}")
        self.quick_floor = float(quick_floor)
        self._floor = self.quick_floor if self.quick else 1.0  # lemma2_box's kappa: the quick path's, or the shortcut's
        self._shortcut_wait = 0  # samples left before the shortcut is tried again
        self.max_iterations = 30
        self.last: FilterStep | None = None
        n = robot.nv
        f = np.float64
        # the per-joint arrays of true_limits, as the compiled box takes them (copies: a broadcast view is read-only,
        # and on a one-joint arm ascontiguousarray would pass it on, a type the kernels would compile again for)
        self._box_args = tuple(
            np.array(np.broadcast_to(np.asarray(x, dtype=f), (n,)))
            for x in (bounds.q_lower, bounds.q_upper, bounds.dq_lower, bounds.dq_upper)
        )
        # the next sample's worst sensor corner must be inside again (§8.5): the end velocity is kept this far inside,
        # at every instant of the horizon when the next sample may come at any instant (Lemma 4c)
        self.velocity_pad = 2.0 * uncertainty.dq_error
        every_instant = self.velocity_pad if uncertainty.variable_timing else 0.0
        self._box_err = tuple(
            np.array(np.broadcast_to(np.asarray(x, dtype=f), (n,)))
            for x in (self.b, 0.0, np.inf, self.velocity_pad, every_instant)
        )
        self._prev_accel: tuple[FloatArray, FloatArray] | None = None  # true acceleration range of the last torque
        self._second_previous: FloatArray | None = None  # the last torque the second route certified (a candidate)
        self.drift_constants: DriftConstants | None = None
        if check_drift:
            if not revolute_chain(robot):
                raise ConfigError(
                    f"{robot.name}: check_drift needs revolute joints (Lemma 8 is derived for them); "
                    "leave check_drift=False (the drift then rests on Assumption A2)"
                )
            self.drift_constants = derivative_bounds(robot, uncertainty)
        # writable copies (the declared arrays are read-only): every compiled call sees one array type, so that no
        # new specialisation is compiled inside a control loop (seen: 6.4 s for one sample of the ROS node)
        self._eq, self._ev = np.array(uncertainty.q_error, dtype=f), np.array(uncertainty.dq_error, dtype=f)
        self._eff_tol = robot.effort_limit * (1 + 1e-12)
        self._zero = np.zeros(n)
        self._design_args = tuple(
            np.asarray(x, dtype=f) for x in (self.design.accel_limit, self.design.G_q, self.design.G_v)
        )
        if self.delay > 0:  # the chained path with a delay, compiled now rather than at its first use in a loop
            lo, hi = np.asarray(bounds.q_lower, dtype=f), np.asarray(bounds.q_upper, dtype=f)
            centre = np.where(np.isfinite(lo + hi), 0.5 * (lo + hi), 0.0)
            self._prev_accel = (np.zeros(n), np.zeros(n))
            self.step(centre, np.zeros(n), np.zeros(n), successor=True)
            self._prev_accel, self.last = None, None

    # ------------------------------------------------------------------ pieces
    def true_limits(
        self, q: FloatArray, dq: FloatArray, viable_start: bool = False, offsets: FloatArray | None = None
    ) -> AccelerationBox:
        """Theorem 1's limits on the true acceleration at the worst start of the sensor box (no error taken off), over
        the horizon :math:`H`; ``viable_start``: the true state is known inside and viable (the previous period was
        certified, Lemma 7). The end velocity is kept 2 ε_v inside, so that the next sample's worst sensor corner is
        inside again (§8.5). ``offsets``: rows ``(q_up, q_dn, v_up, v_dn)`` that the previous torque may still move
        the state by before this one acts (:func:`delay_offsets`)."""
        q, dq = (np.ascontiguousarray(x, dtype=np.float64) for x in (q, dq))
        b, e_a, a_max, e_v, e_p = self._box_err
        err = self._corner_errors(offsets)
        return AccelerationBox(
            *box_rows(q, dq, *self._box_args, self.H, b, e_a, *err, a_max, e_v, e_p, bool(viable_start))
        )

    def search(
        self,
        ms: ModelAtState,
        dq: FloatArray,
        limits: AccelerationBox,
        a_nom: FloatArray,
        offsets: FloatArray | None = None,
    ) -> Interval:
        r"""The magnitude bound :math:`m` of the sample and its interval (§8.5, :func:`search_box`); Lemma 4's box
        starts from the sensor box widened by ``offsets`` (as :meth:`true_limits`) and lasts :math:`H`."""
        A, G_q, G_v = self._design_args
        dq, a_nom = (np.asarray(x, dtype=np.float64) for x in (dq, a_nom))
        eq, ev = self._start_errors(offsets)
        return Interval(*search_box(ms, ms.pf, limits, dq, a_nom, A, G_q, G_v, eq, ev, self.H, self.max_iterations))

    def quick_path(
        self, ms: ModelAtState, dq: FloatArray, limits: AccelerationBox, a_nom: FloatArray
    ) -> Interval | None:
        """The quick path (§8.5) or, if that is off, the search's shortcut: the interval of the box
        :math:`|a^*_{nom}|` (quick path) or :math:`\\max(cA, |a^*_{nom}|)` (shortcut) with Lemma 2's bound alone
        (``ms`` of the centre model: its Lemmas 3, 5 and 6 are left out), if it certifies ``a_nom`` as it is; else
        None (then :meth:`search`)."""
        A, G_q, G_v = self._design_args
        dq, a_nom = (np.asarray(x, dtype=np.float64) for x in (dq, a_nom))
        ms2 = ms_lemma2(ms)
        m = lemma2_box(ms2, a_nom, A, self._floor)
        iv, inside = lemma2_interval(ms2, limits, dq, a_nom, m, G_q, G_v, self._eq, self._ev, self.H)
        return Interval(*iv) if inside else None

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
        states that this sample follows a *certified* one on the same arm (a loop), at most ``late`` s later than one
        period (the declared timing); then the true state is inside and viable (Theorem 2's induction, Theorem 3
        with late samples and delays), Lemma 7 relaxes the limits, and with a ``delay`` the previous torque's
        acceleration range widens the start (:func:`delay_offsets`).

        The nominal command is ``a_star``, or the torque ``tau_nominal`` of the nominal law, converted to
        :math:`a^* = \hat M^{-1}(\tau - \hat h)` in the estimate ``theta_hat`` (the URDF model if None).
        """
        n = self.robot.nv
        # writable float64 copies: a read-only view (a ROS message's buffer) would be a new type to every compiled
        # function, compiled anew in the control loop (seen: 11 s for one sample in the ROS node)
        q, dq = np.array(q, dtype=np.float64), np.array(dq, dtype=np.float64)
        if (a_star is None) == (tau_nominal is None):
            raise ConfigError("give the nominal command as a_star or as tau_nominal (one of them)")
        for name, x in (("q", q), ("dq", dq)):
            if x.shape != (n,):
                raise ShapeError(f"{name} must have shape ({n},), got {x.shape}")
        ps = self.plant_set
        raw = ps.step_terms(q, dq)
        from_tau = a_star is None
        if from_tau:
            tau_n = np.array(tau_nominal, dtype=np.float64)
            if tau_n.shape != (n,):
                raise ShapeError(f"q, dq and tau_nominal must have shape ({n},)")
            if theta_hat is not None:  # the estimate's model: a* = M̂⁻¹(τ − ĥ), else the URDF's (inside the kernel)
                M_e, h_e = model_terms(raw[1], raw[0], np.ascontiguousarray(theta_hat, dtype=np.float64), ps.armature)
                try:
                    a_star, from_tau = np.linalg.solve(M_e, tau_n - h_e), False
                except np.linalg.LinAlgError:  # an estimate whose mass matrix is singular: fall back to the URDF's
                    pass
        else:
            tau_n = self._zero
        a_in = self._zero if a_star is None else np.array(a_star, dtype=np.float64)
        if a_in.shape != (n,):
            raise ShapeError(f"a_star must have shape ({n},), got {a_in.shape}")
        theta_e = self.theta_center
        if theta_hat is not None and self.use_estimate:
            theta_e = np.array(theta_hat, dtype=np.float64)
            if theta_e.shape != (self.robot.n_parameters,) or not np.isfinite(theta_e).all():
                raise NonFiniteError("safety filter: theta_hat must be finite with 10 parameters per body")
        offsets = None
        if successor and self.delay > 0:  # the last torque acts until this one does: its acceleration range
            if self._prev_accel is None:  # not known (the last sample was not this filter's, or not certified)
                successor = False
            else:
                offsets = delay_offsets(dq, self._ev, *self._prev_accel, self.delay)
        b, e_a, a_max, e_v, e_p = self._box_err
        err = self._corner_errors(offsets)
        eq_s, ev_s = self._start_errors(offsets)
        try_shortcut = self.shortcut and self._shortcut_wait == 0
        out = np.empty((OUT_ROWS, n))  # new each sample: the FilterStep returned holds views of it
        model, certified, finite, clipped, by_lemma2, ok = filter_kernel(
            *raw, *ps.state_constants, *ps.model_constants, q, dq, *self._box_args, self.H, b, e_a, *err, a_max, e_v,
            e_p, bool(successor), *self._design_args, eq_s, ev_s, self.max_iterations, a_in, tau_n, from_tau, theta_e,
            theta_e is not self.theta_center, self._eff_tol, self.quick or try_shortcut, self._floor, out,
        )  # fmt: skip
        tau, a_cmd, a_nom, p_up, v_up, via_up, p_lo, v_lo, via_lo, lo, up, lo_f, up_f, m, eps, eta, a_mag = out
        if try_shortcut and not by_lemma2:
            self._shortcut_wait = self.shortcut_backoff
        elif not try_shortcut and self._shortcut_wait > 0:
            self._shortcut_wait -= 1
        if not finite:  # the kernel's one flag for q, dq, a* and the torque: the message is found only then
            for name, x in (("q", q), ("dq", dq), ("a_star", a_nom)):
                if not np.isfinite(x).all():
                    j = int(np.flatnonzero(~np.isfinite(x))[0])
                    raise NonFiniteError(f"safety filter: {name} is {x[j]} at joint {self.robot.joint_names[j]!r}")
            raise NonFiniteError(f"safety filter: torque {tau} is not finite at q = {q}, dq = {dq}")
        iv = Interval(lo, up, lo_f, up_f, m, eps, eta, ok, a_mag)
        box = AccelerationBox(lo, up, p_up, v_up, via_up, p_lo, v_lo, via_lo)
        if not self.box_route:  # the box still gives Theorem 1's limits; its certificate is not used (where the
            # second route finds nothing, the box's torque goes out, uncertified)
            certified = False
        if not certified:  # the second route: one torque certified by Lemma 10 (§8.5)
            second = self._one_torque(q, dq, box, tau_n if tau_nominal is not None else None, a_nom, eq_s, ev_s)
            if second is not None:
                return second
        proved = None
        if certified and self.drift_constants is not None:
            # Lemma 8 within the drift the interval allowed for: every bound of the sample is proved (§8.3)
            terms = ps.terms(q, dq)
            ms = ps.at(terms, theta_e if model == 0 else self.theta_center)
            proved = bool((self.proved_drift(terms, ms, q, dq, iv, offsets) <= iv.eta).all())
        step = FilterStep(
            tau, a_cmd, a_nom, box, iv.eps + iv.eta, iv.eps, iv.eta, iv.m, ("estimate", "center")[model], certified,
            clipped, proved, by_lemma2 and self.quick, by_lemma2 and not self.quick,
        )  # fmt: skip
        self.last = step
        if certified and self.delay > 0:  # the true acceleration while this torque acts (Theorem 1's hypothesis),
            # the range the next sample's delay starts from
            reach = iv.a_mag + iv.eta
            L, U = true_range(box)
            self._prev_accel = (np.maximum(L, -reach), np.minimum(U, reach))
        else:
            self._prev_accel = None
        return step

    def _one_torque(
        self, q: FloatArray, dq: FloatArray, box: AccelerationBox, tau_n: FloatArray | None, a_nom: FloatArray,
        eq: FloatArray, ev: FloatArray,
    ) -> FilterStep | None:  # fmt: skip
        """The second route at a sample the box did not certify (:func:`~.one_torque.one_torque_step`): a torque
        under which every plant's acceleration stays in Theorem 1's limits (already relaxed by Lemma 7 at a
        successor), closest to the nominal torque (``tau_n``, else the centre model's torque of ``a_nom``)."""
        ps = self.plant_set
        M_c, h_c = ps.model(ps.terms(q, dq), self.theta_center)
        tau_nom = M_c @ a_nom + h_c if tau_n is None else tau_n
        L, U = true_range(box)
        A, G_q, G_v = self._design_args
        route = one_torque_step(ps, q, dq, L, U, G_q, G_v, eq, ev, self.H, A, tau_nom, self._second_previous)
        if route is None:
            self._second_previous = None
            return None
        self._second_previous = route.tau
        a_cmd = np.asarray(np.linalg.solve(M_c, route.tau - h_c), dtype=np.float64)
        half = 0.5 * (route.upper - route.lower)
        step = FilterStep(
            route.tau, a_cmd, a_nom, box._replace(lower=route.lower, upper=route.upper), half + route.eta, half,
            route.eta, route.a_mag, "one torque", True, bool(not np.allclose(route.tau, tau_nom)), None,
        )  # fmt: skip
        self.last = step
        if self.delay > 0:  # the true acceleration range while this torque acts (as the box's)
            self._prev_accel = (np.maximum(L, route.lower - route.eta), np.minimum(U, route.upper + route.eta))
        else:
            self._prev_accel = None
        return step

    def _corner_errors(self, offsets: FloatArray | None) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """The sensor box's one-sided widths ``(q_up, q_dn, v_up, v_dn)`` that Theorem 1's worst corner is read at,
        widened by what a delayed torque's predecessor may do (:func:`delay_offsets`)."""
        eq, ev = self._eq, self._ev
        if offsets is None:
            return eq, eq, ev, ev
        return eq + offsets[0], eq + offsets[1], ev + offsets[2], ev + offsets[3]

    def _start_errors(self, offsets: FloatArray | None) -> tuple[FloatArray, FloatArray]:
        """Lemma 4's box starts from the sensor box, widened by what a delayed torque's predecessor may do."""
        if offsets is None:
            return self._eq, self._ev
        return self._eq + np.maximum(offsets[0], offsets[1]), self._ev + np.maximum(offsets[2], offsets[3])

    def proved_drift(
        self,
        terms: StateTerms,
        ms: ModelAtState,
        q: FloatArray,
        dq: FloatArray,
        iv: Interval,
        offsets: FloatArray | None = None,
    ) -> FloatArray:
        """Lemma 8's drift bound over the Lemma 4 box of the interval ``iv`` (:func:`~.drift.proved_drift`)."""
        assert self.drift_constants is not None, "built with check_drift=False"
        _, G_q, G_v = self._design_args
        eq, ev = self._start_errors(offsets)
        a_box, _, _ = drift_box(G_q, G_v, dq, iv.a_mag, eq, ev, self.H)
        return proved_drift(self.plant_set, self.drift_constants, terms, ms, q, dq, iv.a_mag, a_box, eq, ev, self.H)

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


# ---------------------------------------------------------------------- compiled (numba)
@jit
def true_range(lim):  # type: ignore[no-untyped-def]
    """Theorem 1's limits on the true acceleration, together: the largest lower and the smallest upper one."""
    U = np.minimum(np.minimum(lim.position_upper, lim.velocity_upper), lim.viability_upper)
    L = np.maximum(np.maximum(lim.position_lower, lim.velocity_lower), lim.viability_lower)
    return L, U


@jit
def certified_interval(ms, pf, lim, dq, m, G_q, G_v, eps_q, eps_v, T):  # type: ignore[no-untyped-def]
    r"""The fields of :class:`Interval`: commands certified for :math:`|a^*| \le m` (§8.5). The true acceleration
    stays in ``lim`` over the period by Lemma 3 (additive) or Lemma 5 (row bound), whichever admits more, with
    the drift :math:`\eta` of Lemma 4; then clipped to :math:`\pm m`."""
    eps, a_mag, eta, consistent = ms_over_period(ms, pf, m, G_q, G_v, dq, eps_q, eps_v, T)
    L, U = true_range(lim)
    L, U = L + eta, U - eta
    r_lo, r_hi = pc_command_limits(ms.pc, m, a_mag, L, U)
    hi = np.maximum(U - eps, r_hi)
    lo = np.minimum(L + eps, r_lo)
    lower, upper = np.maximum(lo, -m), np.minimum(hi, m)
    ok = (
        consistent.all()
        and np.isfinite(eta).all()
        and not np.isnan(lo).any()
        and not np.isnan(hi).any()
        and (lower <= upper).all()
        and ms_fits_effort(ms, m)
    )
    return lower, upper, lo, hi, m, eps, eta, ok, a_mag


@jit
def _reach(v, a, d):  # type: ignore[no-untyped-def]
    """:math:`\\max_{t \\in [0, d]} vt + at^2/2` (the interior maximum where :math:`a < 0 < v < -ad`)."""
    end = v * d + 0.5 * a * d * d
    best = max(0.0, end)
    if a < 0 < v < -a * d:
        best = max(best, -v * v / (2.0 * a))
    return best


@jit
def delay_offsets(dq, eps_v, a_lo, a_hi, delay):  # type: ignore[no-untyped-def]
    r"""How far the state may move, beyond the sensor box, before the new torque acts: over :math:`[0, d]`,
    :math:`d \le` ``delay``, the previous torque keeps the true acceleration in :math:`[a_{lo}, a_{hi}]` (its
    Theorem 1 hypothesis), so the start of the new torque lies within
    :math:`q_{up} = \max_t (\dot q_m + \varepsilon_v)t + a_{hi}t^2/2` above and
    :math:`v_{up} = \max(0, a_{hi}d)` faster (mirror below). Rows ``(q_up, q_dn, v_up, v_dn)``."""
    n = dq.shape[0]
    out = np.empty((4, n))
    for j in range(n):
        out[0, j] = _reach(dq[j] + eps_v[j], a_hi[j], delay)
        out[1, j] = _reach(-(dq[j] - eps_v[j]), -a_lo[j], delay)
        out[2, j] = max(0.0, a_hi[j] * delay)
        out[3, j] = max(0.0, -a_lo[j] * delay)
    return out


@jit
def _change(iv, a_nom, scale):  # type: ignore[no-untyped-def]
    """How much the interval ``iv`` changes the nominal command (scaled squared clip)."""
    c = 0.0
    for j in range(a_nom.shape[0]):
        x = (min(max(a_nom[j], iv[0][j]), iv[1][j]) - a_nom[j]) / scale[j]
        c += x * x
    return c


@jit
def search_box(ms, pf, lim, dq, a_nom, A, G_q, G_v, eps_q, eps_v, T, max_iterations):  # type: ignore[no-untyped-def]
    r"""The magnitude bound :math:`m` of the sample (§8.5): the design box :math:`cA` if it is certified (or the
    nominal command's own box beyond it, within the effort box of Proposition 5, if that changes the command
    less); else the least :math:`m` that is (the iteration :math:`m \leftarrow` need(:math:`m`) from 0 increases
    to the least fixed point, if any is within the effort box), and boxes between it and :math:`cA` or shaped to
    the nominal command; of those certified, the one that changes the nominal command least. If none is
    certified: the interval of :math:`cA` (not ok)."""
    m_full = ms_effort_scale(ms, A) * A
    scale = np.where(m_full > 0, m_full, 1.0)
    m_nom = np.maximum(m_full, np.abs(a_nom))
    wider = (m_nom > m_full).any() and ms_fits_effort(ms, m_nom)
    full = certified_interval(ms, pf, lim, dq, m_full, G_q, G_v, eps_q, eps_v, T)
    if full[7]:
        if wider:
            iv = certified_interval(ms, pf, lim, dq, m_nom, G_q, G_v, eps_q, eps_v, T)
            if iv[7] and _change(iv, a_nom, scale) < _change(full, a_nom, scale):
                return iv
        return full
    m = np.zeros_like(m_full)
    fixed, found = full, False
    for _ in range(max_iterations):
        iv = certified_interval(ms, pf, lim, dq, m, G_q, G_v, eps_q, eps_v, T)
        if iv[7]:
            fixed, found = iv, True
            break
        if (iv[2] > iv[3]).any():  # empty at m: larger m only shrinks the interval
            break
        need = np.maximum(np.maximum(iv[2], -iv[3]), 0.0)
        m = np.maximum(m, need * (1.0 + 1e-3) + 1e-9 * (1.0 + m_full))
        if not ms_fits_effort(ms, m):  # beyond c·A is fine (the design's least braking box may be), beyond effort not
            break
    if not found:
        return full
    best, best_change = fixed, _change(fixed, a_nom, scale)
    m_f = fixed[4]
    shaped = np.maximum(m_f, np.abs(a_nom))
    if not ms_fits_effort(ms, shaped):
        shaped = np.maximum(m_f, np.minimum(np.abs(a_nom), m_full))
    for m_c in (np.maximum(m_f, m_f + 0.5 * (m_full - m_f)), shaped):
        iv = certified_interval(ms, pf, lim, dq, m_c, G_q, G_v, eps_q, eps_v, T)
        if iv[7]:
            c = _change(iv, a_nom, scale)
            if c < best_change:
                best, best_change = iv, c
    return best


@jit
def lemma2_box(ms2, a_nom, A, floor):  # type: ignore[no-untyped-def]
    r"""The box :math:`\max(|a^*_{nom}|, \kappa cA)` that holds the nominal command, :math:`cA` the search's first
    box (Proposition 5), :math:`\kappa` = ``floor``: 1 for the search's shortcut (at least the search's box), the
    quick path's ``quick_floor`` (0: the command's own box, the least that holds it; §8.5)."""
    return np.maximum(np.abs(a_nom), floor * (ms_effort_scale(ms2, A) * A))


@jit
def lemma2_interval(ms2, lim, dq, a_nom, m, G_q, G_v, eps_q, eps_v, T):  # type: ignore[no-untyped-def]
    r"""The quick path and the search's shortcut (§8.5): the interval of the box ``m`` (:func:`lemma2_box`, which
    holds :math:`a^*_{nom}`) with Lemma 2's bounds alone (``ms2``, :func:`~.plant_set.model_lemma2`), and whether
    it certifies the nominal command as it is (certified, and :math:`\ell \le a^*_{nom} \le u`)."""
    iv = certified_interval(ms2, None, lim, dq, m, G_q, G_v, eps_q, eps_v, T)
    inside = iv[7]
    for j in range(a_nom.shape[0]):
        inside = inside and iv[0][j] <= a_nom[j] <= iv[1][j]
    return iv, inside


@jit
def _candidate(ms2, Y0, Js, YM_L, h_link, M_link, N, kappa, J0, Jw, alpha0, spin, theta, theta_c, armature, s_lo,  # type: ignore[no-untyped-def]
               s_hi, push, m_pay, L, phi_lo, phi_hi, sigma, effort, gravity, d, lim, dq, a_nom, A, G_q, G_v, eps_q,
               eps_v, H, max_iterations):  # fmt: skip
    r""":meth:`PlantSet.at` for the model ``theta`` (Lemma 6 too for the set's centre), from its Lemma 2 part ``ms2``
    (:func:`~.plant_set.model_lemma2`), and its :func:`search_box`: the interval and the model's :math:`\hat M, \hat h`."""
    ms = with_preconditioning(
        ms2, Y0, Js, YM_L, h_link, M_link, theta, theta_c, armature, s_lo, s_hi, push, m_pay, L, phi_lo, phi_hi
    )
    if m_pay > 0 and (theta == theta_c).all():  # Lemma 6 takes the torque to be the set centre's
        pf, ok = payload_force(
            h_link, M_link, N, kappa, J0, Jw, alpha0, spin, theta_c, armature, s_lo, s_hi, push, m_pay, L, phi_lo,
            phi_hi, sigma, effort, gravity, d,
        )  # fmt: skip
        if ok:
            ms_pf = with_payload_force(ms, pf)
            iv = search_box(ms_pf, pf, lim, dq, a_nom, A, G_q, G_v, eps_q, eps_v, H, max_iterations)
            return iv, ms.M_hat, ms.h_hat
    return search_box(ms, None, lim, dq, a_nom, A, G_q, G_v, eps_q, eps_v, H, max_iterations), ms.M_hat, ms.h_hat


@jit
def filter_kernel(Y0, Js, R, a_gf, v, tb, corners, c0,  # type: ignore[no-untyped-def]
                  theta_c, armature, s_lo, s_hi, push, m_pay, L, phi_lo, phi_hi, sigma, effort, gravity, d,
                  q, dq, q_lo, q_hi, dq_lo, dq_hi, H, b, e_a, eq_up, eq_dn, ev_up, ev_dn, a_max, e_v, e_p, viable,
                  A, G_q, G_v, eps_q, eps_v, max_iterations, a_in, tau_n, from_tau, theta_e, use_estimate,
                  effort_tol, lemma2, floor, out):  # fmt: skip
    """One sample of :meth:`SafetyFilter.step` after the kinematic terms (:meth:`PlantSet.raw_terms`): the
    state's terms, Theorem 1's limits, each candidate model's interval (the estimate first, if used, then the
    set's centre; the first certified one with the least score), the command and its torque; with ``lemma2`` (and
    the centre alone) the quick path or the search's shortcut first (:func:`lemma2_interval` on the box
    :func:`lemma2_box` of ``floor``).
    Writes ``tau, a_cmd, a_nom``, the limits of Theorem 1 (:class:`AccelerationBox`'s fields after ``lower,
    upper``) and the interval's arrays (:class:`Interval`'s but ``ok``) into the rows of ``out`` (:data:`OUT_ROWS`
    by n: one array crosses back to Python, not 17) and returns ``model, certified, finite, clipped, lemma2, ok``;
    ``model`` 0 is the estimate, 1 the centre; ``finite``: q, dq, a* and the torque are finite; ``clipped``: the
    command is not the nominal one; ``lemma2``: the quick path or the shortcut decided; ``ok``: the interval's."""
    YM_L, h_link, M_link, N, kappa, J0, Jw, alpha0, spin = state_terms(
        Y0, Js, R, a_gf, v, tb, corners, c0, armature, m_pay, L, gravity
    )
    a_nom = N @ (tau_n - h_link.sum(axis=1)) if from_tau else a_in  # the URDF model's a* of the nominal torque
    rows = box_rows(q, dq, q_lo, q_hi, dq_lo, dq_hi, H, b, e_a, eq_up, eq_dn, ev_up, ev_dn, a_max, e_v, e_p, viable)
    lim = AccelerationBox(rows[0], rows[1], rows[2], rows[3], rows[4], rows[5], rows[6], rows[7])
    model_args = (s_lo, s_hi, push, m_pay, L, phi_lo, phi_hi, sigma, effort, gravity, d)
    ms2 = model_lemma2(Y0, Js, YM_L, h_link, M_link, N, kappa, theta_c, theta_c, armature, *model_args)
    took_lemma2 = False
    if lemma2 and not use_estimate:
        m_q = lemma2_box(ms2, a_nom, A, floor)
        iv, took_lemma2 = lemma2_interval(ms2, lim, dq, a_nom, m_q, G_q, G_v, eps_q, eps_v, H)
    if took_lemma2:
        M_hat, h_hat = ms2.M_hat, ms2.h_hat
    else:
        iv, M_hat, h_hat = _candidate(
            ms2, Y0, Js, YM_L, h_link, M_link, N, kappa, J0, Jw, alpha0, spin, theta_c, theta_c, armature,
            *model_args, lim, dq, a_nom, A, G_q, G_v, eps_q, eps_v, H, max_iterations,
        )  # fmt: skip
    model = 1
    if use_estimate:
        ms2_e = model_lemma2(Y0, Js, YM_L, h_link, M_link, N, kappa, theta_e, theta_c, armature, *model_args)
        iv_e, M_e, h_e = _candidate(
            ms2_e, Y0, Js, YM_L, h_link, M_link, N, kappa, J0, Jw, alpha0, spin, theta_e, theta_c, armature,
            *model_args, lim, dq, a_nom, A, G_q, G_v, eps_q, eps_v, H, max_iterations,
        )  # fmt: skip
        # ranked by (not certified, sum of (ε + η)/m); ties keep the estimate (it comes first)
        s_c, s_e = np.sum((iv[5] + iv[6]) / iv[4]), np.sum((iv_e[5] + iv_e[6]) / iv_e[4])
        if not ((not iv[7]) < (not iv_e[7]) or ((not iv[7]) == (not iv_e[7]) and s_c < s_e)):
            iv, M_hat, h_hat, model = iv_e, M_e, h_e, 0
    lower, upper = iv[0], iv[1]
    certified = iv[7]
    if certified:
        a_cmd = np.minimum(np.maximum(a_nom, lower), upper)
    else:  # not certified, best effort without a guarantee: per joint the nominal command clipped into its
        # interval where that is not empty, else the middle of the empty interval (the command that exceeds
        # its two ends least), within the effort box
        m_full = iv[4]  # search_box returns the design box c·A whenever nothing is certified
        a_cmd = np.where(lower <= upper, np.minimum(np.maximum(a_nom, lower), upper), 0.5 * (lower + upper))
        a_cmd = np.where(np.isfinite(a_cmd), a_cmd, -np.sign(dq) * m_full)
        a_cmd = np.minimum(np.maximum(a_cmd, -m_full), m_full)
    tau = M_hat @ a_cmd + h_hat
    # Proposition 5 keeps |tau| within the limits unless the holding torque alone exceeds them (c = 0): then the
    # clip below changes the torque and the sample is not certified
    certified = certified and (np.abs(tau) <= effort_tol).all()
    tau = np.minimum(np.maximum(tau, -effort), effort)
    finite = np.isfinite(tau).all() and np.isfinite(q).all() and np.isfinite(dq).all() and np.isfinite(a_nom).all()
    out[0], out[1], out[2] = tau, a_cmd, a_nom
    for k in range(6):
        out[3 + k] = rows[2 + k]
    out[9], out[10], out[11], out[12], out[13], out[14], out[15], out[16] = (
        iv[0], iv[1], iv[2], iv[3], iv[4], iv[5], iv[6], iv[8]
    )  # fmt: skip
    return model, certified, finite, bool((a_cmd != a_nom).any()), took_lemma2, iv[7]
