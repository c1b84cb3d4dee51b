r"""The ``pinbarrier`` ROS 2 node: an adaptive, bound-keeping effort controller on ros2_control's topics.

Topics (ros2_control conventions):

* subscribes ``/joint_states`` (``sensor_msgs/JointState``): joints matched by name in any order, other
  joints ignored, position and velocity required;
* publishes ``/effort_controller/commands`` (``std_msgs/Float64MultiArray``, the robot's joint order, what
  ``JointGroupEffortController`` listens to) once per received joint state;
* subscribes ``/pinbarrier/joint_trajectory`` (``trajectory_msgs/JointTrajectory``): followed from the
  moment it is checked, built as a :class:`~pinbarrier.waypoints.WaypointTrajectory` from the current hold
  position and checked against the bounds first (in a worker thread, beside the control callbacks);
  refused (logged, and reported on the status topic) if it leaves them, or while another one runs;
* publishes ``/pinbarrier/status`` (``std_msgs/String``, JSON) at a low rate.

Each command is computed with the period measured between two joint states: between their header
stamps (their sampling times) when they carry them, else between their receive times; capped at
``max_dt`` (5 periods), so that one late sample cannot make one huge estimate update.

What it commands, and why (``mode`` in the status):

``hold``
    Before a trajectory arrives and after it ends: the law tracks the last position at rest (the
    first measured position, or the trajectory's last point).
``tracking``
    A trajectory is being followed.
bad sample (``bad``)
    A joint state that is not usable: a required joint missing, position or velocity not finite, or
    a *jump* (a position change from the previous finite sample larger than twice what the velocity
    bound allows in the measured period, plus 1 mrad). It is not fed to the law (the estimate is not
    updated from it). The command is the law's torque for stopping at the last good state
    :math:`(q_g, \dot q_g)`: ``compute(q_g, dq_g, q_g, 0, 0)`` with the current estimate, i.e. what
    the law would command to bring the arm to rest where it was last seen. This stale torque is sent
    only while the last good state is younger than ``watchdog``; after that, bad samples get the
    watchdog's command (below), never an old feedback torque held open-loop.
``recover``
    A finite state *outside* the bounds (the barrier law is not defined there; the bounds were
    crossed, by a disturbance or during a stall): live damping with gravity compensation and a pull
    back to 1 % inside the range, :math:`\tau = \hat g(q) - K_d(\dot q - \Lambda(q_{in} - q))`. Back
    inside, the node holds the position it then measures (the trajectory is dropped).
``watchdog-hold``
    No good joint state for ``watchdog`` seconds (default 50 ms; states late or stopped): a 5 ms timer
    publishes
    :math:`\hat g(q_g) = Y(q_g, 0, 0, 0)\hat\theta`, the estimated gravity torque at the last good
    position, for ``hold_time`` seconds. Without measurements no feedback is possible; this torque
    neither drives the arm nor lets it fall near :math:`q_g` (exactly so if the estimate were exact
    and the arm at rest).
``watchdog-zero``
    After ``hold_time`` more seconds without a good state: zero effort, so that the drive's own
    brake or safety controller takes over.

After a watchdog trip the current trajectory is dropped and, when good states return, the node holds
the first position it then measures (the trajectory's clock ran on without the arm).

Per joint state the node runs as little Python as it can: the state is read from its CDR bytes and
the command written into pre-built bytes (:mod:`.cdr`; rclpy's deserialization only for a layout it
does not read), the garbage collector is frozen after start-up and collected, with the status, right
after a command went out (:mod:`.realtime`); ``--cpu`` and ``--cpu-latency-qos`` are opt-in process
settings. What that buys is measured in docs/benchmarks.md (ROS 2 closed loop).

With ``controller = "certified"`` (the barrier law behind the certified safety layer, its declared
:class:`~pinbarrier.safety.Uncertainty` from the ``[uncertainty]`` table, ``late`` and ``delay`` included) each
sample's torque is the layer's. Theorem 3 of docs/theory.md §8.5 then keeps every joint inside its bounds at
every instant, as long as every sample is certified and chained. Chained means: each joint state stamped at
most one period plus ``late`` after the previous one, and every command in between the law's own on a good
state. A bad sample, a recovery or a watchdog command breaks the chain, and a late stamp is counted in
``chain_breaks``. The status's ``certified`` says whether that has held for every command so far. It also
assumes two things the node cannot measure: that each torque reached the motors within ``delay`` of its state's
sampling time (transports and compute: docs/benchmarks.md, ROS 2 closed loop, measures them), and that the
arm was released with the first command. ``layer`` gives the counts.

Guaranteed (by construction, tested in ``tests/test_ros.py``): one command per received joint state; no
non-finite command ever published; every published command clipped at the URDF effort limits; a
trajectory is followed only if it passed the bounds check; the watchdog sequence above. *Not*
guaranteed: the bounds while states are late or missing (no controller without measurements can
keep them), and real-time deadlines (a Python node, see the README's ROS 2 section).
"""

from __future__ import annotations

import json
import sys
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..bounds import JointBounds
from ..controllers import make_controller
from ..errors import NonFiniteError, PinbarrierError
from ..robot import Robot
from ..waypoints import WaypointTrajectory

FloatArray = NDArray[np.float64]

JOINT_STATES, COMMANDS = "/joint_states", "/effort_controller/commands"
TRAJECTORY, STATUS = "/pinbarrier/joint_trajectory", "/pinbarrier/status"
MODES = ("hold", "tracking", "bad", "watchdog-hold", "watchdog-zero", "recover")


def make_executor() -> Any:
    """rclpy's EventsExecutor where it exists (less overhead per message), else the single-threaded one;
    ``PINBARRIER_ROS_EXECUTOR=single`` forces the latter."""
    import os

    from rclpy.executors import SingleThreadedExecutor

    if os.environ.get("PINBARRIER_ROS_EXECUTOR", "events") == "events":
        try:
            from rclpy.experimental import EventsExecutor

            return EventsExecutor()
        except ImportError:
            pass
    return SingleThreadedExecutor()


class ControlCore:
    """Everything the node decides, without ROS (so it is testable on its own): states in, commands out.

    Times are seconds of one monotonic clock (the node uses ``time.monotonic``).
    """

    def __init__(
        self,
        robot: Robot,
        bounds: JointBounds,
        controller: str = "barrier",
        gains: dict[str, Any] | None = None,
        control_period: float = 2e-3,
        watchdog: float = 0.05,
        hold_time: float = 0.5,
        max_dt: float | None = None,
        velocity_fraction: float = 0.5,
    ) -> None:
        options = dict(gains or {})
        if controller in ("barrier", "certified"):
            options.setdefault("control_period", control_period)
        self.robot, self.bounds = robot, bounds
        self.ctrl = make_controller(controller, robot, bounds, **options)
        self.law = self.ctrl
        self.T = float(control_period)
        # the certified law (Theorem 3 of docs/theory.md §8.5): its samples chain only while the stamps keep the
        # declared timing and every command in between was the law's own on a good state
        self.certified_law = controller == "certified"
        self._chain = False
        law: Any = self.ctrl
        self._on_time = self.T + (law.safety.uncertainty.late if self.certified_law else 0.0)
        self.watchdog, self.hold_time = float(watchdog), float(hold_time)
        self.max_dt = 5.0 * self.T if max_dt is None else float(max_dt)
        self.velocity_fraction = velocity_fraction
        self.limit = robot.effort_limit.copy()
        self.v_bound = np.minimum(-bounds.dq_lower, bounds.dq_upper)
        self._jump_rate = 2.0 * self.v_bound  # a jump: a step larger than twice what the bound allows
        self._lower = np.concatenate((bounds.q_lower, bounds.dq_lower))  # for the stacked margins of on_state
        self._upper = np.concatenate((bounds.q_upper, bounds.dq_upper))
        self.n = robot.nv
        self.zeros = np.zeros(self.n)
        self.q_good: FloatArray | None = None
        self.dq_good = np.zeros(self.n)
        self.t_good: float | None = None
        self.t_prev: float | None = None  # receive time of the previous state, good or bad
        self.q_hold: FloatArray | None = None
        self.traj: WaypointTrajectory | None = None
        self.traj_t0 = 0.0
        self.mode = "hold"
        self.command_mode = "hold"  # what the last command was: a mode, or "bad"
        self.last_q_d = np.zeros(self.n)
        self.tripped_at: float | None = None
        self.recovering = False
        self.q_prev: FloatArray | None = None
        self.trip_theta: FloatArray | None = None
        self.counts = {
            "states": 0,
            "good": 0,
            "bad": 0,
            "late": 0,
            "watchdog": 0,
            "refused": 0,
            "accepted": 0,
            "recover": 0,
            "chain_breaks": 0,
        }
        self.last_bad = ""
        self.last_refusal = ""
        self.worst = (np.inf, "", "")  # (margin, joint, kind) over the good states
        self.periods: deque[float] = deque(maxlen=1000)

    # ------------------------------------------------------------------------------ states in
    def on_state(
        self, t: float, q: FloatArray | None, dq: FloatArray | None, why: str = "", stamp: float | None = None
    ) -> FloatArray:
        """The command for a joint state received at ``t`` (``q`` None: unusable, ``why`` says why).

        The period is measured between the states' ``stamp`` (their sampling times, from the header)
        when they carry one, else between their receive times ``t``.
        """
        counts = self.counts
        counts["states"] += 1
        sample_t = t if stamp is None else stamp
        dt = self.T if self.t_prev is None else sample_t - self.t_prev
        self.t_prev = sample_t
        if dt > 0:
            self.periods.append(dt)
        if dt > 1.5 * self.T:
            counts["late"] += 1
        if why or q is None or dq is None:
            return self._bad(why or "no position or velocity", t)
        # the common case in a few array operations (this runs once per joint state): the smallest of the
        # margins of JointBounds.margins, stacked; > 0 means finite (NaN compares false) and inside
        x = np.concatenate((q, dq))
        worst = float(np.minimum(x - self._lower, self._upper - x).min())
        if not worst > 0.0:  # not finite, or outside: the detailed checks, with their messages
            reason = self._unusable(q, dq, dt)
            if np.isfinite(x).all():
                self.q_prev = q.copy()  # jumps are measured from the previous finite sample
            if reason:
                return self._bad(reason, t)
            return self._recover(q, dq, t)
        # copies: the state may be a read-only view of the message's bytes, a new array type to the compiled laws
        q_prev, q, dq = self.q_prev, q.copy(), dq.copy()
        self.q_prev = q
        if q_prev is not None and (np.abs(q - q_prev) > self._jump_rate * max(dt, self.T) + 1e-3).any():
            return self._bad(self._unusable(q, dq, dt, q_prev), t)
        if self.tripped_at is not None or self.q_hold is None or self.recovering:
            # first state, or back after a watchdog trip or a recovery: hold where the arm is now
            self.q_hold, self.traj, self.tripped_at, self.recovering = q, None, None, False
        q_d, dq_d, ddq_d = self.reference(t)
        self.command_mode, self.last_q_d = self.mode, q_d
        if self.certified_law:
            on_time = 0.0 < dt <= self._on_time * (1 + 1e-9)
            counts["chain_breaks"] += self._chain and not on_time
            self.ctrl.chain_samples = self._chain and on_time  # type: ignore[attr-defined]
        try:
            tau = self.law.step(q, dq, q_d, dq_d, ddq_d, min(dt, self.max_dt) if dt > 0 else self.T)
        except NonFiniteError as exc:
            return self._bad(f"law output not finite: {exc}", t)
        self._chain = True
        self.q_good, self.dq_good, self.t_good = q, dq.copy(), t
        counts["good"] += 1
        if worst < self.worst[0]:
            self._margins(q, dq)  # a new worst margin: which joint and bound (rare)
        return np.clip(tau, -self.limit, self.limit)

    def _unusable(self, q: FloatArray, dq: FloatArray, dt: float, q_prev: FloatArray | None = None) -> str:
        """Why a state is not usable ("" if it is): not finite, or a jump from ``q_prev`` (default: the
        previous finite sample) of more than twice what the velocity bound allows in ``dt``, plus 1 mrad."""
        q_prev = self.q_prev if q_prev is None else q_prev
        if not (np.isfinite(q).all() and np.isfinite(dq).all()):
            j = int(np.flatnonzero(~(np.isfinite(q) & np.isfinite(dq)))[0])
            return f"joint {self.robot.joint_names[j]!r} position {q[j]} / velocity {dq[j]} not finite"
        if q_prev is not None:
            step = np.abs(q - q_prev)
            allowed = self._jump_rate * max(dt, self.T) + 1e-3
            if (step > allowed).any():
                j = int(np.flatnonzero(step > allowed)[0])
                return f"joint {self.robot.joint_names[j]!r} jumped {step[j]:.4g} (more than {allowed[j]:.4g})"
        return ""

    def _break_chain(self) -> None:
        """A command that is not the certified law's own on a good state: the next sample starts a new chain."""
        self._chain = False
        if self.certified_law:
            self.ctrl.chain_samples = False  # type: ignore[attr-defined]

    def bounds_hold(self, q: FloatArray, dq: FloatArray) -> bool:
        b = self.bounds
        return bool(((q > b.q_lower) & (q < b.q_upper) & (dq > b.dq_lower) & (dq < b.dq_upper)).all())

    def _bad(self, reason: str, t: float) -> FloatArray:
        self.counts["bad"] += 1
        self._break_chain()
        self.last_bad, self.command_mode = reason, "bad"
        if self.q_good is not None:
            self.last_q_d = self.q_good
        if self.t_good is not None and t - self.t_good >= self.watchdog:
            late = self.on_timer(t)  # no good state for the watchdog's time: its command, not a stale stop torque
            return late if late is not None else self.zeros.copy()
        return self.brake_command()

    def _recover(self, q: FloatArray, dq: FloatArray, t: float) -> FloatArray:
        r"""A measured state outside the bounds (the barrier law is not defined there): damped pull back
        inside with the estimated gravity, :math:`\tau = \hat g(q) - K_d(\dot q - \Lambda(q_{in} - q))`,
        :math:`q_{in}` the nearest point 1 % of the range inside. With an exact :math:`\hat g`, at
        :math:`q = q_{in}` and no effort limit active, it only removes kinetic energy:
        :math:`V = \tfrac12\dot q^T M\dot q` has :math:`\dot V = \dot q^T(\tau - g) = -\dot q^T K_d\dot q`
        (:math:`\dot M - 2C` skew). Otherwise it is a heuristic. The estimate is not updated."""
        self.counts["recover"] += 1
        self._break_chain()
        self.command_mode, self.recovering = "recover", True
        b = self.bounds
        pad = np.where(np.isfinite(b.q_upper - b.q_lower), 0.01 * (b.q_upper - b.q_lower), 0.0)
        q_in = np.clip(q, b.q_lower + pad, b.q_upper - pad)
        z = self.zeros
        tau = self.robot.regressor(q, z, z, z) @ self.ctrl.theta_hat - self.ctrl.kd * (dq - self.ctrl.lam * (q_in - q))
        self.last_q_d, self.t_good = q_in, t
        self.q_good, self.dq_good = q.copy(), dq.copy()
        return np.clip(tau, -self.limit, self.limit) if np.isfinite(tau).all() else self.hold_command()

    def brake_command(self) -> FloatArray:
        """The law's torque for stopping at the last good state (zero if there was none; the gravity hold if
        the last state seen was outside the bounds, where the law is not defined)."""
        if self.q_good is None:
            return self.zeros.copy()
        if not self.bounds_hold(self.q_good, self.dq_good):  # last seen outside (recovering): the law is not defined
            return self.hold_command()
        try:
            tau, _ = self.ctrl.compute(self.q_good, self.dq_good, self.q_good, self.zeros, self.zeros)
        except PinbarrierError:
            return self.hold_command()
        return np.clip(tau, -self.limit, self.limit)

    def hold_command(self) -> FloatArray:
        """Estimated gravity torque at the last good position: :math:`Y(q_g, 0, 0, 0)\\hat\\theta`."""
        if self.q_good is None:
            return self.zeros.copy()
        z = self.zeros
        tau = self.robot.regressor(self.q_good, z, z, z) @ self.ctrl.theta_hat
        return np.clip(tau, -self.limit, self.limit) if np.isfinite(tau).all() else self.zeros.copy()

    # ------------------------------------------------------------------------------ watchdog
    def on_timer(self, t: float) -> FloatArray | None:
        """Called by a timer: the watchdog's command, or None while states arrive in time."""
        if self.t_good is None:
            return None
        since = t - self.t_good
        if since < self.watchdog:
            return None
        self._break_chain()
        if self.tripped_at is None:
            self.tripped_at = t
            self.counts["watchdog"] += 1
            self.trip_theta = self.ctrl.theta_hat.copy()  # what the hold torque is computed with (for the record)
        if since < self.watchdog + self.hold_time:
            self.mode = self.command_mode = "watchdog-hold"
            return self.hold_command()
        self.mode = self.command_mode = "watchdog-zero"
        return self.zeros.copy()

    # ------------------------------------------------------------------------------ trajectories
    def reference(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Desired state at ``t``: the trajectory's, or the hold position at rest."""
        if self.traj is not None:
            s = t - self.traj_t0
            if s <= self.traj.duration:
                self.mode = "tracking"
                return self.traj(s)
            self.q_hold, self.traj = self.traj.end.copy(), None
        self.mode = "hold"
        assert self.q_hold is not None
        return self.q_hold, self.zeros, self.zeros

    def on_trajectory(
        self,
        t: float,
        names: list[str],
        times: FloatArray,
        positions: FloatArray,
        velocities: FloatArray | None = None,
        accelerations: FloatArray | None = None,
    ) -> str:
        """Accept a trajectory (returns "") or refuse it (returns the reason, nothing changes)."""
        traj = self.prepare(t, names, times, positions, velocities, accelerations)
        return traj if isinstance(traj, str) else self.install(traj, t)

    def prepare(
        self,
        t: float,
        names: list[str],
        times: FloatArray,
        positions: FloatArray,
        velocities: FloatArray | None = None,
        accelerations: FloatArray | None = None,
    ) -> WaypointTrajectory | str:
        """The checked trajectory, or the reason it is refused (counted). Changes nothing else, so the node
        can run it beside the control callbacks (timing and checking a long trajectory takes milliseconds)."""
        try:
            traj = self._build(t, names, times, positions, velocities, accelerations)
        except PinbarrierError as exc:
            traj = str(exc)
        if isinstance(traj, str):
            self.refuse(traj)
        return traj

    def install(self, traj: WaypointTrajectory, t: float) -> str:
        """Follow ``traj`` from ``t``, unless the hold position moved since it was prepared (then refused)."""
        if self.q_hold is None or self.tripped_at is not None or self.traj is not None:
            reason = "the arm's state changed while the trajectory was being checked (watchdog or another trajectory)"
            self.refuse(reason)
            return reason
        if not np.array_equal(traj.start, self.q_hold):
            reason = "the hold position changed while the trajectory was being checked; send it again"
            self.refuse(reason)
            return reason
        self.traj, self.traj_t0 = traj, t
        self.counts["accepted"] += 1
        return ""

    def refuse(self, reason: str) -> None:
        self.counts["refused"] += 1
        self.last_refusal = reason

    def _build(
        self,
        t: float,
        names: list[str],
        times: FloatArray,
        positions: FloatArray,
        velocities: FloatArray | None,
        accelerations: FloatArray | None,
    ) -> WaypointTrajectory | str:
        if self.q_hold is None or self.tripped_at is not None:
            return "no good joint state yet: a trajectory starts from the measured position"
        if self.traj is not None and t - self.traj_t0 <= self.traj.duration:
            return "a trajectory is running: send the next one after it ends"
        missing = [j for j in self.robot.joint_names if j not in names]
        if missing:
            return f"the trajectory names no point for joint(s) {missing}"
        idx = [names.index(j) for j in self.robot.joint_names]
        p = np.asarray(positions, dtype=float)[:, idx]
        v = None if velocities is None else np.asarray(velocities, dtype=float)[:, idx]
        a = None if accelerations is None else np.asarray(accelerations, dtype=float)[:, idx]
        start, _, _ = self.reference(t)
        if len(times) and np.all(np.asarray(times) == 0.0):
            # no times: from the current hold position through the points, timed by ruckig
            traj = WaypointTrajectory.through(
                np.vstack([start, p]), self.bounds, velocity_fraction=self.velocity_fraction
            )
        else:
            # from the current hold position at rest, then the points at their times
            z = np.zeros((1, self.n))
            traj = WaypointTrajectory.timed(
                np.concatenate([[0.0], times]),
                np.vstack([start, p]),
                None if v is None else np.vstack([z, v]),
                None if a is None else np.vstack([z, a]),
                bounds=self.bounds,
            )
        return traj

    # ------------------------------------------------------------------------------ status
    def _margins(self, q: FloatArray, dq: FloatArray) -> None:
        m = np.array(self.bounds.margins(q, dq))
        k = np.unravel_index(int(np.argmin(m)), m.shape)
        if m[k] < self.worst[0]:
            kind = ("position lower", "position upper", "velocity lower", "velocity upper")[int(k[0])]
            self.worst = (float(m[k]), self.robot.joint_names[int(k[1])], kind)

    def covered(self) -> bool:
        """Whether Theorem 3 (docs/theory.md §8.5) covers every command so far: the certified law, every sample
        certified and chained (stamps within one period plus the declared ``late``), no bad sample, recovery or
        watchdog command. It also assumes what the node cannot measure: each torque reached the motors within the
        declared ``delay`` of its state's sampling time, and the first one acted from the first sample."""
        if not self.certified_law:
            return False
        c = self.counts
        quiet = c["bad"] == 0 and c["recover"] == 0 and c["watchdog"] == 0 and c["chain_breaks"] == 0
        return bool(quiet and c["good"] > 0 and self.ctrl.uncertified_samples == 0)  # type: ignore[attr-defined]

    def _layer(self) -> dict[str, Any] | None:
        if not self.certified_law:
            return None
        ctrl: Any = self.ctrl
        u = ctrl.safety.uncertainty
        return {
            "uncertified_samples": int(ctrl.uncertified_samples),
            "filtered_samples": int(ctrl.filtered_samples),
            "chain_breaks": self.counts["chain_breaks"],
            "late_s": u.late,
            "delay_s": u.delay,
            "horizon_s": ctrl.safety.H,
        }

    def status(self, t: float) -> dict[str, Any]:
        per = np.array(self.periods) if self.periods else np.array([np.nan])
        traj = None
        if self.traj is not None:
            traj = {"kind": self.traj.kind, "t": t - self.traj_t0, "duration": self.traj.duration}
        return {
            "mode": self.mode,
            "certified": self.covered(),
            "layer": self._layer(),
            "worst_margin": self.worst[0] if np.isfinite(self.worst[0]) else None,
            "worst_joint": self.worst[1],
            "worst_kind": self.worst[2],
            "estimate_norm": float(np.linalg.norm(self.ctrl.theta_hat)),
            "estimate_change": float(np.linalg.norm(self.ctrl.theta_hat - self.ctrl.theta0)),
            "period_median_ms": float(np.median(per) * 1e3),
            "period_max_ms": float(np.max(per) * 1e3),
            "counts": dict(self.counts),
            "last_bad": self.last_bad,
            "last_refusal": self.last_refusal,
            "trajectory": traj,
        }


class _Record:
    """What the node did, per published command, for tests and benchmarks (``--record run.npz``)."""

    def __init__(self) -> None:
        self.rows: list[tuple[float, int, float, float]] = []  # (time, mode, callback s, of it ControlCore s)
        self.q: list[FloatArray] = []
        self.q_d: list[FloatArray] = []
        self.tau: list[FloatArray] = []
        self.refusals: list[str] = []

    def add(
        self, t: float, mode: str, busy: float, q: FloatArray, q_d: FloatArray, tau: FloatArray, core_s: float = 0.0
    ) -> None:
        self.rows.append((t, MODES.index(mode), busy, core_s))
        self.q.append(q)
        self.q_d.append(q_d)
        self.tau.append(tau)

    def save(self, path: Path, core: ControlCore) -> None:
        rows = np.array(self.rows).reshape(-1, 4)
        n = core.n
        np.savez(
            path,
            t=rows[:, 0],
            mode=rows[:, 1].astype(int),
            busy=rows[:, 2],
            core=rows[:, 3],
            q=np.array(self.q).reshape(-1, n),
            q_d=np.array(self.q_d).reshape(-1, n),
            tau=np.array(self.tau).reshape(-1, n),
            theta_hat=core.ctrl.theta_hat,
            q_good=core.q_good if core.q_good is not None else np.full(n, np.nan),
            trip_theta=core.trip_theta if core.trip_theta is not None else np.full_like(core.ctrl.theta_hat, np.nan),
            modes=np.array(MODES),
            refusals=np.array(self.refusals, dtype=str),
            status=json.dumps(core.status(time.monotonic())),
        )


def run_node(
    robot: Robot,
    bounds: JointBounds,
    *,
    status_rate: float = 2.0,
    duration: float | None = None,
    record: Path | None = None,
    cpu: int | None = None,
    cpu_latency_qos: bool = False,
    **options: Any,
) -> int:
    """Start the ``pinbarrier`` node and spin until Ctrl-C (or ``duration`` seconds); 0 on a clean exit.
    ``options`` are :class:`ControlCore`'s (``controller``, ``gains``, ``control_period``, ``watchdog``, ...).
    ``cpu``: run on that CPU only; ``cpu_latency_qos``: hold a 0 µs CPU latency request while running
    (root; :mod:`.realtime`). The garbage collector is frozen after start-up and collected only in the
    status timer, never inside a joint-state callback."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, String
    from trajectory_msgs.msg import JointTrajectory

    from .cdr import Float64ArrayWriter, JointStateReader
    from .realtime import CpuLatencyRequest, collect_young, pin_cpu, quiet_gc

    sys.setswitchinterval(2e-4)  # a trajectory being checked in its thread must not hold the GIL for 5 ms
    if cpu is not None:
        pin_cpu(cpu)
    latency_request = CpuLatencyRequest(0) if cpu_latency_qos else None
    core = ControlCore(robot, bounds, **options)
    log = _Record() if record is not None else None
    rclpy.init()
    node = rclpy.create_node("pinbarrier")
    logger = node.get_logger()
    # commands: reliable, what JointGroupEffortController's subscription asks for; states: best effort
    # (sensor-data style, matches a reliable publisher too): a lost state is not resent, the next one counts
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(Float64MultiArray, COMMANDS, qos)
    status_pub = node.create_publisher(String, STATUS, 10)
    names = robot.joint_names
    index_cache: dict[tuple[str, ...], list[int] | str] = {}

    identity = list(range(len(names)))

    def indices(msg_names: tuple[str, ...]) -> list[int] | str:
        if msg_names not in index_cache:
            missing = [j for j in names if j not in msg_names]
            order = [msg_names.index(j) for j in names]
            index_cache[msg_names] = (
                f"joint(s) {missing} missing from /joint_states"
                if missing
                else identity
                if order == identity and len(msg_names) == len(names)
                else order
            )
        return index_cache[msg_names]

    # the loop's two messages as CDR bytes (cdr.py): no rclpy message objects per joint state
    reader, writer = JointStateReader(), Float64ArrayWriter(core.n)

    def publish(tau: FloatArray, t_in: float, q: FloatArray, core_s: float = 0.0) -> None:
        pub.publish(writer.message(tau))
        if log is not None:
            log.add(t_in, core.command_mode, time.monotonic() - t_in, q, core.last_q_d, tau, core_s)

    def on_joint_state(raw: bytes) -> None:
        t_in = time.monotonic()
        parsed = reader.read(raw)
        if parsed is None:  # bytes of a layout cdr.py does not read: rclpy's own deserialization
            msg = deserialize_message(raw, JointState)
            parsed = (
                tuple(msg.name),
                np.asarray(msg.position, dtype=np.float64),
                np.asarray(msg.velocity, dtype=np.float64),
                msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec,
            )
        msg_names, position, velocity, stamp = parsed
        idx = indices(msg_names)
        q = dq = None
        why = ""
        if isinstance(idx, str):
            why = idx
        elif len(position) != len(msg_names) or len(velocity) != len(msg_names):
            why = "position and velocity are required for every joint"
        elif idx is identity:  # the robot's joints in its order, nothing else: no reordering copy
            q, dq = position, velocity  # read-only views of the bytes; ControlCore keeps copies
        else:
            q, dq = position[idx], velocity[idx]
        t_core = time.monotonic()
        tau = core.on_state(t_in, q, dq, why, stamp if stamp > 0 else None)
        core_s = time.monotonic() - t_core
        publish(tau, t_in, q if q is not None else np.full(core.n, np.nan), core_s)
        if t_in >= status_due[0]:
            housekeeping(t_in)
        if core.command_mode == "bad":
            logger.warning(f"bad joint state ({core.last_bad}): braking command", throttle_duration_sec=1.0)

    def on_trajectory(msg: JointTrajectory) -> None:
        t = time.monotonic()
        pts = msg.points
        reason, pre = "", True
        if not pts:
            reason = "the trajectory has no points"
        else:
            n_j = len(msg.joint_names)
            has_v = all(len(p.velocities) == n_j for p in pts)
            has_a = all(len(p.accelerations) == n_j for p in pts)
            if any(len(p.positions) != n_j for p in pts):
                reason = "every point needs one position per joint name"
            elif any(len(p.velocities) not in (0, n_j) for p in pts) or (not has_v and any(p.velocities for p in pts)):
                reason = "velocities must be given for every point or for none"
            else:
                times = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in pts])
                pre = False
                args = (
                    t,
                    list(msg.joint_names),
                    times,
                    np.array([p.positions for p in pts], dtype=float),
                    np.array([p.velocities for p in pts], dtype=float) if has_v else None,
                    np.array([p.accelerations for p in pts], dtype=float) if has_v and has_a else None,
                )
                if worker[0] is not None and worker[0].is_alive():
                    reason, pre = "a trajectory is still being checked: send the next one later", True
                else:
                    thread = threading.Thread(target=prepare, args=args, daemon=True)
                    worker[0] = thread
                    thread.start()
                    return
        refused(reason, pre)

    worker: list[threading.Thread | None] = [None]
    ready: list[WaypointTrajectory | str] = []

    def prepare(*args: Any) -> None:
        # beside the control callbacks (the GIL is shared, at a short switch interval)
        ready.append(core.prepare(*args))

    def refused(reason: str, pre: bool) -> None:
        if reason:
            if pre:  # refused here, before the core saw it
                core.refuse(reason)
            logger.error(f"trajectory refused: {reason}")
            if log is not None:
                log.refusals.append(reason)
        else:
            assert core.traj is not None
            logger.info(f"following a {core.traj.kind} trajectory of {core.traj.duration:.3f} s")
        send_status()

    def on_ready() -> None:
        if ready:  # hand a prepared trajectory (or its refusal) over to the control thread
            traj = ready.pop()
            if isinstance(traj, str):
                refused(traj, False)
            else:
                refused(core.install(traj, time.monotonic()), False)

    def on_watchdog() -> None:
        on_ready()
        t = time.monotonic()
        tau = core.on_timer(t)
        if tau is not None:
            pub.publish(writer.message(tau))
            if log is not None:
                q = core.q_good if core.q_good is not None else np.full(core.n, np.nan)
                log.add(t, core.mode, 0.0, q, q, tau)
            logger.warning(
                f"no good joint state for {t - (core.t_good or t):.3f} s: {core.mode}", throttle_duration_sec=1.0
            )

    status_every = 1.0 / status_rate
    status_due = [0.0]  # when the next status (and garbage collection) is due

    def send_status() -> None:
        status_pub.publish(String(data=json.dumps(core.status(time.monotonic()))))

    def housekeeping(now: float) -> None:
        """The status and the garbage collector's only pass (together ~0.3 ms warm): run right after a
        command went out, in the slack before the next state, not from a timer that can fire just before
        a state arrives and delay its command; the timer does it only while no states come."""
        status_due[0] = now + status_every
        send_status()
        collect_young()

    def on_status_timer() -> None:
        now = time.monotonic()
        if now >= status_due[0] + 0.5 * status_every:  # no state callback did it: states are not arriving
            housekeeping(now)

    node.create_subscription(
        JointState,
        JOINT_STATES,
        on_joint_state,
        QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT),
        raw=True,  # bytes, read by cdr.JointStateReader
    )
    node.create_subscription(JointTrajectory, TRAJECTORY, on_trajectory, 10)
    node.create_timer(min(0.005, core.watchdog / 2), on_watchdog)
    node.create_timer(1.0 / status_rate, on_status_timer)
    logger.info(f"pinbarrier node on {robot.name} ({robot.nv} joints, {core.ctrl.name}): {JOINT_STATES} -> {COMMANDS}")
    end = None if duration is None else time.monotonic() + duration
    executor = make_executor()
    executor.add_node(node)
    quiet_gc()  # everything built so far is frozen (never scanned again); no automatic passes from here
    try:
        while rclpy.ok() and (end is None or time.monotonic() < end):
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if latency_request is not None:
            latency_request.release()
        if log is not None and record is not None:
            log.save(record, core)
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0
