r"""Simulated runs: a controller driving a plant, sampled-data or continuous-time.

* ``mode="sampled"`` is the loop a real robot runs: the controller reads the state every
  ``control_period`` :math:`T`, its torque is held (zero-order hold) and saturated at the URDF
  effort limits, and the plant :math:`\ddot q = \mathrm{ABA}(q, \dot q, \tau)` of the *true* robot is
  integrated with ``substeps`` classical RK4 steps per period. Bounds are checked on every substep.
* ``mode="continuous"`` is the reference the seed's analysis assumes: the state
  :math:`(q, \dot q, \hat\theta)` is integrated by ``scipy.integrate.solve_ivp`` with the controller
  evaluated continuously (no hold), piecewise so that a failure keeps what came before.

A run that goes non-finite (the controller raises :class:`~pinbarrier.errors.NonFiniteError`, or
the plant state stops being finite) stops cleanly: the result keeps every sample up to then and
its ``message`` says when and where.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from .bounds import JointBounds
from .controllers import CONTROLLERS, Controller, make_controller
from .errors import ConfigError, NonFiniteError, PinbarrierError, ShapeError
from .results import TrackingResult
from .robot import Robot
from .trajectories import Desired, SumOfSines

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


class Plant(Protocol):
    """What :func:`simulate` needs of the simulated robot: any plant with this shape can be used
    (e.g. :class:`RigidBodyPlant`, or a MuJoCo model as an independent check)."""

    nv: int
    theta: FloatArray
    effort_limit: FloatArray

    def step(self, q: FloatArray, dq: FloatArray, tau: FloatArray, h: float) -> tuple[FloatArray, FloatArray]:
        """State after holding ``tau`` for ``h`` seconds."""
        ...


class RigidBodyPlant:
    r"""The true robot's forward dynamics (Pinocchio ABA), one classical RK4 step per call:

    .. math::
       k_1 = f(x),\ k_2 = f(x + \tfrac h2 k_1),\ k_3 = f(x + \tfrac h2 k_2),\ k_4 = f(x + h k_3),\quad
       x^+ = x + \tfrac h6 (k_1 + 2k_2 + 2k_3 + k_4),

    with :math:`x = (q, \dot q)`, :math:`f(x) = (\dot q, \mathrm{ABA}(q, \dot q, \tau))`. Between the four
    ABA calls the stage arithmetic runs in small compiled kernels on one reused buffer
    (:func:`pinbarrier.fast.rk4_stage`; numpy's per-call cost, not the arithmetic, dominates at
    this size), with the operations in the formula's order: the same result to the last bit.
    The returned arrays are new.
    """

    def __init__(self, robot: Robot) -> None:
        from .fast import rk4_final, rk4_first, rk4_stage  # numba kernels, loaded with the plant

        self.robot = robot
        self.nv = n = robot.nv
        self.theta = robot.theta
        self.effort_limit = robot.effort_limit
        self._z = z = np.zeros((4, 3 * n))  # row i: stage i's (q_i, v_i, a_i)
        self._qi = [z[i, :n] for i in range(4)]
        self._vi = [z[i, n : 2 * n] for i in range(4)]
        self._first, self._stage, self._final = rk4_first, rk4_stage, rk4_final
        x = np.zeros(n)  # compile (or load from numba's cache) the kernels now
        rk4_first(np.zeros_like(z), x, x, x, 0.0)
        rk4_stage(np.zeros_like(z), x, 2, 0.0)
        rk4_final(np.zeros_like(z), x, 0.0, np.empty(2 * n))

    def _fd(self, q: FloatArray, dq: FloatArray, tau: FloatArray) -> FloatArray:
        robot = self.robot
        if robot.nq == robot.nv:  # else continuous joints need the (cos, sin) configuration
            return pin.aba(robot.model, robot.data, q, dq, tau)
        return robot.forward_dynamics(q, dq, tau)

    def step(self, q: FloatArray, dq: FloatArray, tau: FloatArray, h: float) -> tuple[FloatArray, FloatArray]:
        fd, z, qi, vi, n = self._fd, self._z, self._qi, self._vi, self.nv
        q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
        self._first(z, q, dq, fd(q, dq, tau), 0.5 * h)  # k_1; x + h/2 k_1
        self._stage(z, fd(qi[1], vi[1], tau), 2, 0.5 * h)  # k_2; x + h/2 k_2
        self._stage(z, fd(qi[2], vi[2], tau), 3, h)  # k_3; x + h k_3
        x_next = np.empty(2 * n)
        self._final(z, fd(qi[3], vi[3], tau), h / 6, x_next)  # k_4; x + h/6 (k_1 + 2k_2 + 2k_3 + k_4)
        return x_next[:n], x_next[n:]


def _saturate(tau: FloatArray, limit: FloatArray) -> FloatArray:
    return np.clip(tau, -limit, limit)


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
    fast: bool = True,
) -> TrackingResult:
    """Run ``controller`` on ``plant`` (a :class:`Robot`, or any :class:`Plant`); see the module docstring.

    Inputs are all checked first. Continuous mode needs a :class:`Robot` plant. ``fast`` lets the
    sampled loop use the law's fast path (:mod:`pinbarrier.fast`: same torque and estimate to
    rounding, tested to 1e-12) where one exists; ``fast=False`` runs :meth:`Controller.step`.
    """
    robot, bounds = controller.robot, controller.bounds
    if mode == "continuous" and not isinstance(plant, Robot):
        raise ConfigError("continuous mode integrates a Robot's dynamics; pass a Robot as plant")
    n = robot.nv
    if plant.nv != n:
        raise ShapeError(f"plant has {plant.nv} joints, the controller's robot {n}")
    if not (np.isfinite(duration) and duration > 0):
        raise ConfigError(f"duration must be finite and > 0, got {duration}")
    if not (np.isfinite(control_period) and 0 < control_period <= duration):
        raise ConfigError(f"control_period must be in (0, duration], got {control_period}")
    if mode not in ("sampled", "continuous"):
        raise ConfigError(f"mode must be 'sampled' or 'continuous', got {mode!r}")
    if int(substeps) < 1:
        raise ConfigError(f"substeps must be >= 1, got {substeps}")
    if not (np.isfinite(noise) and noise >= 0):
        raise ConfigError(f"noise must be finite and >= 0, got {noise}")
    steps = int(round(duration / control_period))
    times: FloatArray = np.arange(steps, dtype=np.float64) * np.float64(control_period)
    q_d, dq_d, ddq_d = sample_desired(desired, times, n, robot.joint_names)
    if check:
        check_desired(bounds, q_d, dq_d, times)
    q = q_d[0].copy() if q0 is None else _vector(q0, n, "q0", robot.joint_names)
    dq = dq_d[0].copy() if dq0 is None else _vector(dq0, n, "dq0", robot.joint_names)
    if check:
        bounds.check(q, dq, "start state")
    limit = plant.effort_limit if saturate else np.full(n, np.inf)
    log = _Log(steps, n, robot.n_parameters)
    if mode == "sampled":
        message = _run_sampled(
            controller,
            RigidBodyPlant(plant) if isinstance(plant, Robot) else plant,
            log,
            q,
            dq,
            q_d,
            dq_d,
            ddq_d,
            times,
            control_period,
            int(substeps),
            limit,
            noise,
            seed,
            bounds,
            progress,
            fast,
        )
    else:
        assert isinstance(plant, Robot)  # checked above
        message = _run_continuous(
            controller,
            plant,
            log,
            q,
            dq,
            desired,
            times,
            control_period,
            limit,
            bounds,
            progress,
        )
    k = log.k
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
        finite=message == "completed" or "non-finite" not in message,
        message=message,
        meta={"substeps": int(substeps), "noise": noise, "saturate": saturate},
    )


class _Log:
    def __init__(self, steps: int, n: int, p: int) -> None:
        from .fast import record_state  # a numba kernel

        self.q, self.dq = np.empty((steps, n)), np.empty((steps, n))
        self.tau, self.tau_cmd = np.empty((steps, n)), np.empty((steps, n))
        self.theta = np.empty((steps, p))
        # Extremes of q and dq over every substep: min_t(q_t - lower) == min_t(q_t) - lower exactly
        # (rounding is monotone), and one compiled call per substep is cheaper than the margins.
        self.ext = np.array([np.full(n, np.inf), np.full(n, -np.inf)] * 2)
        self.q_min, self.q_max, self.dq_min, self.dq_max = self.ext
        self._record = record_state
        record_state(np.zeros(n), np.zeros(n), self.ext.copy())  # compile (or load) it now, not in the loop
        self.k = 0

    def record(self, q: FloatArray, dq: FloatArray) -> bool:
        """Record a state for :meth:`fine`; False, recording nothing, if it is not finite."""
        if not (type(q) is type(dq) is np.ndarray and q.dtype == dq.dtype == np.float64):
            q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)  # what the kernel is compiled for
        return bool(self._record(q, dq, self.ext))

    def margins(self, bounds: JointBounds, q: FloatArray, dq: FloatArray) -> None:
        """Record a (finite) state for :meth:`fine` (``bounds`` is the one :meth:`fine` is asked for)."""
        np.minimum(self.q_min, q, out=self.q_min)
        np.maximum(self.q_max, q, out=self.q_max)
        np.minimum(self.dq_min, dq, out=self.dq_min)
        np.maximum(self.dq_max, dq, out=self.dq_max)

    def fine(self, bounds: JointBounds) -> FloatArray:
        """Worst margins (4, nv) over the recorded states, in the order of :meth:`JointBounds.margins`."""
        m = [self.q_min - bounds.q_lower, bounds.q_upper - self.q_max]
        m += [self.dq_min - bounds.dq_lower, bounds.dq_upper - self.dq_max]
        return np.array(m)  # +inf where nothing was recorded or a bound is infinite


def _run_sampled(
    ctrl: Controller,
    plant: Plant,
    log: _Log,
    q: FloatArray,
    dq: FloatArray,
    q_d: FloatArray,
    dq_d: FloatArray,
    ddq_d: FloatArray,
    times: FloatArray,
    T: float,
    substeps: int,
    limit: FloatArray,
    noise: float,
    seed: int | None,
    bounds: JointBounds,
    progress: Callable[[float], None] | None,
    fast: bool = True,
) -> str:
    rng = np.random.default_rng(seed)
    h = T / substeps
    every = max(1, len(times) // 100)
    # The fast path (pinbarrier.fast) computes the same torque and estimate with fewer numpy calls.
    from .fast import fast_controller  # imported here: it loads numba, which `import pinbarrier` need not

    law = (fast_controller(ctrl) if fast else None) or ctrl
    neg_limit = -limit
    log.margins(bounds, q, dq)
    for k, t in enumerate(times):
        if noise > 0:
            q_meas, dq_meas = q + noise * rng.standard_normal(q.shape), dq + noise * 10 * rng.standard_normal(dq.shape)
        else:
            q_meas, dq_meas = q, dq
        log.theta[k] = ctrl.theta_hat  # the estimate the torque is computed with
        try:
            tau_cmd = law.step(q_meas, dq_meas, q_d[k], dq_d[k], ddq_d[k], T)
        except NonFiniteError as exc:
            return f"stopped at t = {t:.4g} s (sample {k}): non-finite controller output: {exc}"
        tau = np.minimum(np.maximum(tau_cmd, neg_limit), limit)  # saturation (tau_cmd is finite)
        log.q[k], log.dq[k], log.tau[k], log.tau_cmd[k] = q, dq, tau, tau_cmd
        log.k = k + 1
        for _ in range(substeps):
            q, dq = plant.step(q, dq, tau, h)
            if not log.record(q, dq):
                return f"stopped at t = {t:.4g} s (sample {k}): non-finite plant state"
        if progress is not None and k % every == 0:
            progress((k + 1) / len(times))
    return "completed"


def _run_continuous(
    ctrl: Controller,
    plant: Robot,
    log: _Log,
    q: FloatArray,
    dq: FloatArray,
    desired: Desired,
    times: FloatArray,
    T: float,
    limit: FloatArray,
    bounds: JointBounds,
    progress: Callable[[float], None] | None,
) -> str:
    # One pass of pinbarrier.integrate over the whole run: a trial point outside the law's domain
    # rejects the step; only the solution reaching a bound (or a law undefined on it) ends the run.
    from .integrate import integrate

    n = plant.nv

    def rhs(t: float, x: FloatArray) -> FloatArray:
        qx, dqx, th = x[:n], x[n : 2 * n], x[2 * n :]
        tau, dth = ctrl.compute(qx, dqx, *desired(t), theta_hat=th)
        return np.concatenate([dqx, plant.forward_dynamics(qx, dqx, _saturate(tau, limit)), dth])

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
                return _crossing_message(bounds, crossed[-1].index, crossed[-1].t, crossed[-1].x, n)
            return f"stopped at t = {times[k]:.4g} s: non-finite controller output on the solution: {exc}"
        log.q[k], log.dq[k], log.theta[k] = xq, xdq, th
        log.tau_cmd[k], log.tau[k] = tau_cmd, _saturate(tau_cmd, limit)
        log.margins(bounds, xq, xdq)
        log.k = k + 1
    x = sol.x_end
    log.margins(bounds, x[:n], x[n : 2 * n])
    ctrl.theta_hat = x[2 * n :].copy()
    if sol.status == "completed":
        return "completed"
    if sol.status == "domain":
        m = margins(sol.t_end, x)
        assert sol.reach is not None
        # how far the rejected trial points reached: |dq| for a position margin, |ddq| for a velocity one
        near = np.concatenate([sol.reach[:n], sol.reach[:n], sol.reach[n : 2 * n], sol.reach[n : 2 * n]])
        i = int(np.argmin(m - 2.0 * near))
        if m[i] <= 2.0 * near[i]:  # the bound is within the trial points' reach: the solution is at it
            return _crossing_message(bounds, i, sol.t_end, x, n)
        return (
            f"stopped at t = {sol.t_end:.6g} s: non-finite controller output just ahead of the solution "
            f"(every bound at least {m.min():.3g} away): {sol.error}"
        )
    nearest = float(margins(sol.t_end, x).min())
    return (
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


def _vector(x: ArrayLike, n: int, what: str, names: tuple[str, ...] | None = None) -> FloatArray:
    v = np.asarray(x, dtype=float).copy()
    if v.shape != (n,):
        raise ShapeError(f"{what} must have shape ({n},), got {v.shape}")
    if not np.isfinite(v).all():
        i = int(np.flatnonzero(~np.isfinite(v))[0])
        joint = f" at joint {names[i]!r}" if names is not None else f" at index {i}"
        raise NonFiniteError(f"{what} is {v[i]}{joint}: {v}")
    return v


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
    fast: bool = True,
) -> TrackingResult:
    """Track ``desired`` with an adaptive law while keeping every joint inside ``bounds``.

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
        fast: use the law's fast per-sample path (:mod:`pinbarrier.fast`) where one exists.
    """
    if not isinstance(robot, Robot):
        robot = Robot.from_urdf(robot, locked_joints)
    if isinstance(controller, Controller):
        if gains or theta0 is not None or bounds is not None:
            raise ConfigError("pass gains, theta0 and bounds to the Controller you built, not to track()")
        ctrl = controller
        robot = ctrl.robot
    else:
        if bounds is None:
            bounds = JointBounds.from_robot(robot)
        elif bounds.nv != robot.nv:
            raise ShapeError(f"bounds are for {bounds.nv} joints, {robot.name} has {robot.nv}")
        bounds = bounds.with_names(robot.joint_names)
        options = dict(gains or {})
        law = CONTROLLERS.get(controller) if isinstance(controller, str) else None
        valid_period = bool(np.isfinite(control_period) and control_period > 0)  # else simulate() says why
        if law is not None and valid_period and "control_period" in inspect.signature(law.__init__).parameters:
            # a law that sizes its gains for the sample period must know the one it runs at
            options.setdefault("control_period", control_period)
        ctrl = make_controller(controller, robot, bounds, theta0=theta0, **options)
    if desired is None:
        desired = SumOfSines.within(ctrl.bounds, fraction=0.8)
    if plant is None:
        plant = robot.copy()
    return simulate(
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
        fast=fast,
    )
