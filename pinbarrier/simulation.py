r"""Simulated runs: a controller driving a plant, sampled-data or continuous-time.

* ``mode="sampled"`` is the loop a real robot runs: the controller reads the state every
  ``control_period`` :math:`T`, its torque is held (zero-order hold) and saturated at the URDF
  effort limits, and the plant :math:`\ddot q = \mathrm{ABA}(q, \dot q, \tau)` of the *true* robot is
  integrated with ``substeps`` classical RK4 steps per period. Bounds are checked on every substep.
* ``mode="continuous"`` is the reference the seed's analysis assumes: the state
  :math:`(q, \dot q, \hat\theta)` is integrated over the whole run by :mod:`pinbarrier.integrate`
  (adaptive RK45) with the controller evaluated continuously (no hold). A trial point of the
  integrator outside the law's domain rejects the step; only the solution reaching a bound ends the
  run (an event on the dense output, ``RunStatus.BOUND_CROSSED``), and the samples before it are kept.

A run that goes non-finite (the controller raises :class:`~pinbarrier.errors.NonFiniteError`, or
the plant state stops being finite) stops cleanly: the result keeps every sample up to then, its
``status`` (:class:`~pinbarrier.results.RunStatus`) says how it ended and its ``message`` when
and where. The plant is :mod:`pinbarrier.plant`'s; this module only orchestrates plant, law and log.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .bounds import JointBounds
from .controllers import CONTROLLERS, Controller, make_controller
from .errors import ConfigError, NonFiniteError, PinbarrierError, ShapeError
from .kernels import jit
from .plant import Plant, RigidBodyPlant, saturate
from .results import RunStatus, TrackingResult
from .robot import Robot
from .run_checks import check_simulate_args, check_track_args, checked_desired
from .safety.uncertainty import Uncertainty
from .trajectories import Desired, SumOfSines
from .validation import check_run_timing, check_vector

FloatArray = NDArray[np.float64]


def sample_desired(
    desired: Desired, times: FloatArray, nv: int, names: tuple[str, ...] | None = None
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Evaluate ``desired`` on ``times``; checks shapes and finiteness, naming the time.

    Errors come in time order (a non-finite sample before a failing one is reported first);
    finiteness is checked on the whole array at once, which is what makes long runs cheap to set up.
    """
    out = np.empty((3, len(times), nv))
    sample = getattr(desired, "sample", None)
    if callable(sample):  # a vectorised trajectory (SumOfSines, SeedTrajectory): one call for the run
        values = sample(times)
        for i, (name, v) in enumerate(zip(("q", "dq", "ddq"), values, strict=True)):
            a = np.asarray(v, dtype=float)
            if a.shape != out.shape[1:]:
                raise ShapeError(f"desired.sample {name} has shape {a.shape}, expected {out.shape[1:]}")
            out[i] = a
        _raise_nonfinite(out, len(times), times, names)
        return out[0], out[1], out[2]
    q_out, dq_out, ddq_out = out
    shape = (nv,)
    for k, t in enumerate(times.tolist()):
        try:
            values = desired(t)
        except PinbarrierError:
            _raise_nonfinite(out, k, times, names)
            raise
        except Exception as exc:
            _raise_nonfinite(out, k, times, names)
            raise ConfigError(f"desired trajectory raised at t = {t:.4g} s: {exc!r}") from exc
        if not isinstance(values, tuple | list) or len(values) != 3:
            _raise_nonfinite(out, k, times, names)
            raise ShapeError("desired(t) must return a tuple (q, dq, ddq)")
        q, dq, ddq = values
        if type(q) is type(dq) is type(ddq) is np.ndarray and q.shape == dq.shape == ddq.shape == shape:
            q_out[k], dq_out[k], ddq_out[k] = q, dq, ddq  # the common case, checked without conversions
            continue
        for i, (name, v) in enumerate(zip(("q", "dq", "ddq"), values, strict=True)):
            a = np.asarray(v, dtype=float)
            if a.shape != (nv,):
                _raise_nonfinite(out, k, times, names)
                raise ShapeError(f"desired {name} at t = {t:.4g} s has shape {a.shape}, expected ({nv},)")
            out[i, k] = a
    _raise_nonfinite(out, len(times), times, names)
    return out[0], out[1], out[2]


def _raise_nonfinite(out: FloatArray, upto: int, times: FloatArray, names: tuple[str, ...] | None) -> None:
    """NonFiniteError for the first non-finite value among the first ``upto`` samples, if any."""
    bad = ~np.isfinite(out[:, :upto])
    if not bad.any():
        return
    k = int(np.flatnonzero(bad.any(axis=(0, 2)))[0])
    i = int(np.flatnonzero(bad[:, k].any(axis=1))[0])
    a, j = out[i, k], int(np.flatnonzero(bad[i, k])[0])
    joint = names[j] if names is not None else f"index {j}"
    name, t = ("q", "dq", "ddq")[i], times[k]
    raise NonFiniteError(f"desired {name} at t = {t:.4g} s is {a[j]} at joint {joint!r}: {a}")


def check_desired(bounds: JointBounds, q_d: FloatArray, dq_d: FloatArray, times: FloatArray) -> None:
    """Every sample of the desired trajectory strictly inside the bounds, or an error naming the first one out."""
    lo = (q_d <= bounds.q_lower) | (q_d >= bounds.q_upper) | (dq_d <= bounds.dq_lower) | (dq_d >= bounds.dq_upper)
    if lo.any():
        k = int(np.flatnonzero(lo.any(axis=1))[0])
        bounds.check(q_d[k], dq_d[k], "desired trajectory", float(times[k]))


@dataclass(frozen=True)
class RunConfig:
    """How a run is simulated (validated on construction; see :func:`simulate`)."""

    duration: float
    control_period: float = 1e-3
    mode: str = "sampled"
    substeps: int = 2
    saturate: bool = True
    noise: float = 0.0
    seed: int | None = 0
    check: bool = True

    def __post_init__(self) -> None:
        check_run_timing(self.duration, self.control_period, self.substeps, self.noise, self.seed, self.saturate)
        if self.mode not in ("sampled", "continuous"):
            raise ConfigError(f"mode must be 'sampled' or 'continuous', got {self.mode!r}")

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.control_period))

    def times(self) -> FloatArray:
        """The sample instants :math:`kT`."""
        return np.arange(self.steps, dtype=np.float64) * np.float64(self.control_period)


@dataclass
class _Run:
    """What a runner needs: the law, the plant, the sampled desired, the log."""

    ctrl: Controller
    config: RunConfig
    log: _Log
    times: FloatArray
    q_d: FloatArray
    dq_d: FloatArray
    ddq_d: FloatArray
    limit: FloatArray
    progress: Callable[[float], None] | None


def simulate(
    controller: Controller,
    plant: Robot | Plant,
    desired: Desired,
    *,
    duration: float,
    control_period: float = 1e-3,
    q0: ArrayLike | None = None,
    dq0: ArrayLike | None = None,
    mode: str = "sampled",
    substeps: int = 2,
    saturate: bool = True,
    noise: float = 0.0,
    seed: int | None = 0,
    check: bool = True,
    progress: Callable[[float], None] | None = None,
) -> TrackingResult:
    """Run ``controller`` on ``plant`` (a :class:`Robot`, or any :class:`~pinbarrier.plant.Plant`);
    see the module docstring. Inputs are all checked first (:class:`RunConfig` and
    :func:`pinbarrier.run_checks.check_simulate_args`). Continuous mode needs a :class:`Robot` plant."""
    config = RunConfig(duration, control_period, mode, substeps, saturate, noise, seed, check)
    check_simulate_args(
        controller, plant, desired, float(duration), float(control_period), q0=q0, dq0=dq0, progress=progress
    )
    desired = checked_desired(desired)
    robot, bounds = controller.robot, controller.bounds
    if mode == "continuous" and not isinstance(plant, Robot):
        raise ConfigError("continuous mode integrates a Robot's dynamics; pass a Robot as plant")
    n = robot.nv
    times = config.times()
    q_d, dq_d, ddq_d = sample_desired(desired, times, n, robot.joint_names)
    if check:
        check_desired(bounds, q_d, dq_d, times)
    q = q_d[0].copy() if q0 is None else check_vector(q0, n, "q0", robot.joint_names).copy()
    dq = dq_d[0].copy() if dq0 is None else check_vector(dq0, n, "dq0", robot.joint_names).copy()
    if check:
        bounds.check(q, dq, "start state")
    limit = plant.effort_limit if saturate else np.full(n, np.inf)
    run = _Run(controller, config, _Log(config.steps, n, robot.n_parameters), times, q_d, dq_d, ddq_d, limit, progress)
    if mode == "sampled":
        status, message = _run_sampled(run, RigidBodyPlant(plant) if isinstance(plant, Robot) else plant, q, dq)
    else:
        assert isinstance(plant, Robot)  # checked above
        status, message = _run_continuous(run, plant, q, dq, desired)
    log, k = run.log, run.log.k
    return TrackingResult(
        t=times[:k],
        q=log.q[:k],
        dq=log.dq[:k],
        q_des=q_d[:k],
        dq_des=dq_d[:k],
        ddq_des=ddq_d[:k],
        tau=log.tau[:k],
        tau_cmd=log.tau_cmd[:k],
        theta_hat=log.theta[:k],
        theta_true=plant.theta,
        fine_margins=log.fine(bounds),
        bounds=bounds,
        effort_limit=plant.effort_limit.copy(),
        controller=controller.name,
        joint_names=robot.joint_names,
        robot_name=robot.name,
        urdf_path=str(robot.urdf_path) if robot.urdf_path else None,
        mode=mode,
        control_period=control_period,
        message=message,
        status=status,
        meta={"substeps": int(substeps), "noise": noise, "saturate": saturate},
    )


@jit
def record_state(q: FloatArray, dq: FloatArray, ext: FloatArray) -> bool:
    """Running extremes ``ext`` = (min q, max q, min dq, max dq) of the simulated states; False,
    recording nothing, if a value is not finite (the simulation stops there)."""
    n = q.shape[0]
    for j in range(n):
        if not (math.isfinite(q[j]) and math.isfinite(dq[j])):
            return False
    for j in range(n):
        ext[0, j] = min(ext[0, j], q[j])
        ext[1, j] = max(ext[1, j], q[j])
        ext[2, j] = min(ext[2, j], dq[j])
        ext[3, j] = max(ext[3, j], dq[j])
    return True


class _Log:
    def __init__(self, steps: int, n: int, p: int) -> None:
        self.q, self.dq = np.empty((steps, n)), np.empty((steps, n))
        self.tau, self.tau_cmd = np.empty((steps, n)), np.empty((steps, n))
        self.theta = np.empty((steps, p))
        # Extremes of q and dq over every substep: min_t(q_t - lower) == min_t(q_t) - lower exactly
        # (rounding is monotone), and one compiled call per substep is cheaper than the margins.
        self.ext = np.array([np.full(n, np.inf), np.full(n, -np.inf)] * 2)
        self.q_min, self.q_max, self.dq_min, self.dq_max = self.ext
        record_state(np.zeros(n), np.zeros(n), self.ext.copy())  # compile (or load) it now, not in the loop
        self.k = 0

    def record(self, q: FloatArray, dq: FloatArray) -> bool:
        """Record a state for :meth:`fine`; False, recording nothing, if it is not finite."""
        if not (type(q) is type(dq) is np.ndarray and q.dtype == dq.dtype == np.float64):
            q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)  # what the kernel is compiled for
        return bool(record_state(q, dq, self.ext))

    def fine(self, bounds: JointBounds) -> FloatArray:
        """Worst margins (4, nv) over the recorded states, in the order of :meth:`JointBounds.margins`."""
        m = [self.q_min - bounds.q_lower, bounds.q_upper - self.q_max]
        m += [self.dq_min - bounds.dq_lower, bounds.dq_upper - self.dq_max]
        return np.array(m)  # +inf where nothing was recorded or a bound is infinite


def _run_sampled(run: _Run, plant: Plant, q: FloatArray, dq: FloatArray) -> tuple[RunStatus, str]:
    ctrl, cfg, log, limit = run.ctrl, run.config, run.log, run.limit
    q_d, dq_d, ddq_d, times = run.q_d, run.dq_d, run.ddq_d, run.times
    T, substeps, noise = cfg.control_period, int(cfg.substeps), cfg.noise
    rng = np.random.default_rng(cfg.seed)
    h = T / substeps
    every = max(1, len(times) // 100)
    neg_limit = -limit
    log.record(q, dq)
    for k, t in enumerate(times):
        if noise > 0:
            q_meas, dq_meas = q + noise * rng.standard_normal(q.shape), dq + noise * 10 * rng.standard_normal(dq.shape)
        else:
            q_meas, dq_meas = q, dq
        log.theta[k] = ctrl.theta_hat  # the estimate the torque is computed with
        try:
            tau_cmd = ctrl.step(q_meas, dq_meas, q_d[k], dq_d[k], ddq_d[k], T)
        except NonFiniteError as exc:
            return (
                RunStatus.CONTROLLER_NONFINITE,
                f"stopped at t = {t:.4g} s (sample {k}): non-finite controller output: {exc}",
            )
        tau = np.minimum(np.maximum(tau_cmd, neg_limit), limit)  # saturation (tau_cmd is finite)
        log.q[k], log.dq[k], log.tau[k], log.tau_cmd[k] = q, dq, tau, tau_cmd
        log.k = k + 1
        for _ in range(substeps):
            q, dq = plant.step(q, dq, tau, h)
            if not log.record(q, dq):
                return RunStatus.PLANT_NONFINITE, f"stopped at t = {t:.4g} s (sample {k}): non-finite plant state"
        if run.progress is not None and k % every == 0:
            run.progress((k + 1) / len(times))
    return RunStatus.COMPLETED, "completed"


def _run_continuous(run: _Run, plant: Robot, q: FloatArray, dq: FloatArray, desired: Desired) -> tuple[RunStatus, str]:
    ctrl, log, times, limit, progress = run.ctrl, run.log, run.times, run.limit, run.progress
    T, bounds = run.config.control_period, ctrl.bounds
    # One pass of pinbarrier.integrate over the whole run: a trial point outside the law's domain
    # rejects the step; only the solution reaching a bound (or a law undefined on it) ends the run.
    from .integrate import integrate

    n = plant.nv

    def rhs(t: float, x: FloatArray) -> FloatArray:
        qx, dqx, th = x[:n], x[n : 2 * n], x[2 * n :]
        tau, dth = ctrl.compute(qx, dqx, *desired(t), theta_hat=th)
        return np.concatenate([dqx, plant.forward_dynamics(qx, dqx, saturate(tau, limit)), dth])

    def margins(t: float, x: FloatArray) -> FloatArray:
        return np.concatenate(bounds.margins(x[:n], x[n : 2 * n]))

    x0 = np.concatenate([q, dq, ctrl.theta_hat])
    t_end = float(times[-1]) + T
    # An explicit method needs about one step per period. A stiff stretch (the barrier's gain grows
    # like B'^2 near a bound) that it crosses only in steps below T/100 would take hours: stop there.
    sol = integrate(
        rhs,
        (float(times[0]), t_end),
        x0,
        times,
        max_step=T,
        events=margins,
        terminal=False,
        progress=progress,
        max_steps=max(20 * len(times), 100_000),
        stall=(2000, 20 * T),
    )
    for k, x in enumerate(sol.x):
        xq, xdq, th = x[:n], x[n : 2 * n], x[2 * n :]
        try:
            tau_cmd, _ = ctrl.compute(xq, xdq, *desired(float(times[k])), theta_hat=th)
        except NonFiniteError as exc:  # the solution itself left the law's domain between two steps
            crossed = [c for c in sol.crossings if c.t <= times[k]]
            if crossed:
                c = crossed[-1]
                return RunStatus.BOUND_CROSSED, _crossing_message(bounds, c.index, c.t, c.x, n)
            return (
                RunStatus.CONTROLLER_NONFINITE,
                f"stopped at t = {times[k]:.4g} s: non-finite controller output on the solution: {exc}",
            )
        log.q[k], log.dq[k], log.theta[k] = xq, xdq, th
        log.tau_cmd[k], log.tau[k] = tau_cmd, saturate(tau_cmd, limit)
        log.record(xq, xdq)
        log.k = k + 1
    x = sol.x_end
    log.record(x[:n], x[n : 2 * n])
    ctrl.theta_hat = x[2 * n :]
    if sol.status == "completed":
        return RunStatus.COMPLETED, "completed"
    if sol.status == "domain":
        m = margins(sol.t_end, x)
        assert sol.reach is not None
        # how far the rejected trial points reached: |dq| for a position margin, |ddq| for a velocity one
        near = np.concatenate([sol.reach[:n], sol.reach[:n], sol.reach[n : 2 * n], sol.reach[n : 2 * n]])
        i = int(np.argmin(m - 2.0 * near))
        if m[i] <= 2.0 * near[i]:  # the bound is within the trial points' reach: the solution is at it
            return RunStatus.BOUND_CROSSED, _crossing_message(bounds, i, sol.t_end, x, n)
        return RunStatus.CONTROLLER_NONFINITE, (
            f"stopped at t = {sol.t_end:.6g} s: non-finite controller output just ahead of the solution "
            f"(every bound at least {m.min():.3g} away): {sol.error}"
        )
    nearest = float(margins(sol.t_end, x).min())
    return RunStatus.INTEGRATION_STOPPED, (
        f"stopped at t = {sol.t_end:.6g} s: integration {sol.status}: {sol.message}; nearest bound {nearest:.3g} away"
    )


def _crossing_message(bounds: JointBounds, i: int, t: float, x: FloatArray, n: int) -> str:
    """The "bound crossed" message for component ``i`` of :meth:`JointBounds.margins` (concatenated) at ``t``."""
    side, j = divmod(i, n)
    kind, end = ("position", "velocity")[side // 2], ("lower", "upper")[side % 2]
    value = (bounds.q_lower, bounds.q_upper, bounds.dq_lower, bounds.dq_upper)[side][j]
    z = x[j] if kind == "position" else x[n + j]
    return (
        f"bound crossed at t = {t:.6g} s: joint {bounds.joint_names[j]!r} {kind} {z:.6g} reached its "
        f"{end} bound {value:.6g}"
    )


def track(
    robot: Robot | str | Path,
    desired: Desired | None = None,
    *,
    duration: float,
    control_period: float = 1e-3,
    controller: str | Controller = "barrier",
    q0: ArrayLike | None = None,
    dq0: ArrayLike | None = None,
    theta0: ArrayLike | None = None,
    plant: Robot | Plant | None = None,
    bounds: JointBounds | None = None,
    gains: dict[str, Any] | None = None,
    locked_joints: tuple[str, ...] = (),
    mode: str = "sampled",
    substeps: int = 2,
    saturate: bool = True,
    noise: float = 0.0,
    seed: int | None = 0,
    progress: Callable[[float], None] | None = None,
    uncertainty: Uncertainty | None = None,
    allow_uncertified: bool = False,
    allow_wider_bounds: bool = False,
    quick_path: bool | None = None,
    quick_floor: float | None = None,
) -> TrackingResult:
    r"""Track ``desired`` with an adaptive law while keeping every joint inside ``bounds``.

    Args:
        robot: a :class:`Robot` or a URDF path (then ``locked_joints`` are locked).
        desired: ``t -> (q, dq, ddq)``; default one sinusoid per joint at 80 % of each range.
        duration: simulated seconds.
        control_period: controller sample period :math:`T` (zero-order hold).
        controller: ``"barrier"`` (recommended), ``"paper"`` (seed as printed), ``"slotine_li"``
            (no barrier), or a ready :class:`~pinbarrier.controllers.Controller`.
        q0, dq0: start state; default the desired state at t = 0.
        theta0: the controller's initial estimate; default the nominal URDF parameters.
        plant: the true robot (e.g. ``robot.with_payload(2.0)``); default the URDF itself.
        bounds: the bounds to keep; default the URDF limits.
        gains: keyword arguments of the law (``kd``, ``lam``, ``gamma``, ``box``, ``adapt``).
        mode: ``"sampled"`` or ``"continuous"``.
        substeps: RK4 plant steps per control period.
        saturate: clip torques at the plant's effort limits.
        noise: standard deviation of encoder noise on q (rad); 10× that on dq.
        uncertainty: the declared plant set (:class:`~pinbarrier.safety.Uncertainty`). Given, the run is
            certified before it starts (:func:`~pinbarrier.safety.require_certificate`, which refuses a run
            it cannot certify with :class:`~pinbarrier.errors.NotCertifiedError`) and runs the
            ``"certified"`` law: the barrier law behind the safety filter (theory §8). The result's
            ``meta["certified"]`` records the outcome (False when no certificate was asked for).
        allow_uncertified: run even where the certificate says no (recorded as not certified).
        quick_path: with ``uncertainty``, whether the safety filter tries its quick path first (docs/theory.md §8.5:
            cheaper per sample and fewer clipped commands); None: the filter's default (on;
            :class:`~pinbarrier.safety.SafetyFilter`), False: the search alone.
        quick_floor: the quick path's box floor :math:`\kappa` in [0, 1] (SafetyFilter's ``quick_floor``; None:
            0.25; 0 the command's own box, larger keeps kept commands further from the limits).
        allow_wider_bounds: accept ``bounds`` wider than the URDF limits (refused otherwise: the
            URDF's limits are the robot's own).
    """
    check_track_args(
        robot, controller, gains, locked_joints, bounds=bounds, theta0=theta0, control_period=control_period
    )
    if not isinstance(robot, Robot):
        robot = Robot.load(robot, locked_joints)
    certificate = None
    if isinstance(controller, Controller):
        if gains or theta0 is not None or bounds is not None:
            raise ConfigError("pass gains, theta0 and bounds to the Controller you built, not to track()")
        if uncertainty is not None:
            raise ConfigError(
                "pass uncertainty with a law's name (controller='certified'), not with a Controller you built; "
                "or build the 'certified' law with safety_filter=pb.certify(...).safety_filter"
            )
        ctrl = controller
        robot = ctrl.robot
        if not allow_wider_bounds:
            check_within_urdf(ctrl.bounds, robot)
        if desired is None:
            desired = SumOfSines.within(ctrl.bounds, fraction=0.8)
    else:
        if bounds is None:
            bounds = JointBounds.from_robot(robot)
        elif bounds.nv != robot.nv:
            raise ShapeError(f"bounds are for {bounds.nv} joints, {robot.name} has {robot.nv}")
        bounds = bounds.with_names(robot.joint_names)
        if not allow_wider_bounds:
            check_within_urdf(bounds, robot)
        if desired is None:
            desired = SumOfSines.within(bounds, fraction=0.8)
        options = dict(gains or {})
        if uncertainty is not None:
            if controller not in ("barrier", "certified"):
                raise ConfigError(
                    f"a certificate covers the 'certified' law (the barrier law behind the safety filter), not "
                    f"{controller!r}; pass controller='barrier' or 'certified', or no uncertainty"
                )
            from .safety import require_certificate

            controller = "certified"
            d0 = desired(0.0)
            certificate = require_certificate(
                robot, bounds, uncertainty, desired, d0[0] if q0 is None else q0, d0[1] if dq0 is None else dq0,
                control_period, duration=duration, allow_uncertified=allow_uncertified,
                allow_wider_bounds=allow_wider_bounds, quick_path=quick_path, quick_floor=quick_floor,
            )  # fmt: skip
            options["safety_filter"] = certificate.safety_filter  # its design is reused, not recomputed
        law = CONTROLLERS.get(controller) if isinstance(controller, str) else None
        valid_period = bool(np.isfinite(control_period) and control_period > 0)  # else simulate() says why
        if law is not None and valid_period and _accepts(law, "control_period"):
            # a law that sizes its gains for the sample period must know the one it runs at
            options.setdefault("control_period", control_period)
        ctrl = make_controller(controller, robot, bounds, theta0=theta0, **options)
    if plant is None:
        plant = robot.copy()
    result = simulate(
        ctrl,
        plant,
        desired,
        duration=duration,
        control_period=control_period,
        q0=q0,
        dq0=dq0,
        mode=mode,
        substeps=substeps,
        saturate=saturate,
        noise=noise,
        seed=seed,
        progress=progress,
    )
    result.meta["certified"] = bool(certificate is not None and certificate.ok)
    if hasattr(ctrl, "consistency"):  # the estimate kept physically consistent (docs/theory.md §5.1), and how often
        result.meta["consistent"] = ctrl.consistency is not None
        result.meta["consistency_moves"] = int(ctrl.consistency_moves)
    if certificate is not None:
        result.meta["uncertified_samples"] = int(getattr(ctrl, "uncertified_samples", 0))
        result.meta["quick_path"] = bool(certificate.safety_filter is not None and certificate.safety_filter.quick)
        if result.meta["quick_path"]:
            result.meta["quick_floor"] = certificate.safety_filter.quick_floor  # type: ignore[union-attr]
        # the search's shortcut (the default unless the quick path, a delay or check_drift turns it off; §8.5)
        result.meta["shortcut"] = bool(certificate.safety_filter is not None and certificate.safety_filter.shortcut)
    return result


def _accepts(law: type[Controller], option: str) -> bool:
    """Whether the law (or a class it builds on) takes the keyword ``option``."""
    return any(
        option in inspect.signature(c.__dict__["__init__"]).parameters for c in law.__mro__ if "__init__" in c.__dict__
    )


def check_within_urdf(bounds: JointBounds, robot: Robot) -> None:
    """Bounds no wider than the URDF limits, or a BoundsError naming the joint, the value and the limit."""
    from .errors import BoundsError

    wider = bounds.wider_than(robot)
    if wider:
        j, which, value, limit = wider[0]
        raise BoundsError(
            f"joint {robot.joint_names[j]!r}: {which} bound {value:.6g} is wider than the URDF limit "
            f"{limit:.6g}; keep the bounds inside the robot's own limits, or pass allow_wider_bounds=True"
        )
