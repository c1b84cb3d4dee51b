r"""Waypoint trajectories: the trajectory a user or a ROS ``JointTrajectory`` message gives as points.

:class:`WaypointTrajectory` is a desired trajectory like the others (:mod:`pinbarrier.trajectories`):
callable ``t -> (q_d, dq_d, ddq_d)`` and vectorised ``.sample(times)``. It is built in one of two ways:

* **timed** (:meth:`WaypointTrajectory.timed`): a time per waypoint. Between points it is the
  Hermite polynomial of the data given at both ends: positions only → a cubic spline with zero
  velocity at both ends (:math:`C^2`); positions and velocities → cubic Hermite; positions,
  velocities and accelerations → quintic Hermite (:math:`C^2`). This is what ``time_from_start`` in a
  ``trajectory_msgs/JointTrajectory`` means.
* **untimed** (:meth:`WaypointTrajectory.through`): positions only, timed by `ruckig
  <https://github.com/pantor/ruckig>`_ (jerk-limited, time-optimal, all joints synchronised) within
  per-joint velocity, acceleration and jerk limits. The free version of ruckig plans one segment at a
  time, so the trajectory comes to rest at every waypoint (it passes through each point exactly).

Before :math:`t = 0` the trajectory holds its first point, after its end it holds its last point,
at rest. The last point must therefore be at rest (zero velocity and acceleration), or the hold after
it would be a jump in the reference.

Bounds. Given ``bounds``, the trajectory is checked against them when it is built, before anything
runs: every waypoint, and the interpolated positions and velocities sampled every ``check_step``
(1 ms by default), must be strictly inside, or :class:`~pinbarrier.errors.StateOutsideBoundsError`
names the first joint, time, value and bound. This is a sampled check: a polynomial may leave the
bounds for less than one ``check_step`` between two samples and not be seen.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .bounds import JointBounds
from .errors import ConfigError, NonFiniteError, ShapeError

FloatArray = NDArray[np.float64]


class WaypointTrajectory:
    """A trajectory through waypoints; use :meth:`timed`, :meth:`through` or :meth:`from_csv`."""

    def __init__(self, kind: str, duration: float, nv: int, joint_names: tuple[str, ...], pieces: object) -> None:
        self.kind = kind  # "timed" or "ruckig"
        self.duration = float(duration)
        self.nv = nv
        self.joint_names = joint_names
        self._pieces = pieces
        self.start, _, _ = self.sample(np.array([0.0]))
        self.end, _, _ = self.sample(np.array([self.duration]))
        self.start, self.end = self.start[0], self.end[0]

    # ------------------------------------------------------------------------------ construction
    @classmethod
    def timed(
        cls,
        times: ArrayLike,
        positions: ArrayLike,
        velocities: ArrayLike | None = None,
        accelerations: ArrayLike | None = None,
        *,
        bounds: JointBounds | None = None,
        joint_names: Sequence[str] | None = None,
        check_step: float = 1e-3,
    ) -> WaypointTrajectory:
        """Waypoints at ``times`` (strictly increasing, first one 0), positions ``(n_points, nv)``."""
        from scipy.interpolate import BPoly, CubicSpline

        t = np.asarray(times, dtype=float)
        p = _points(positions, "positions")
        n_pts, nv = p.shape
        names = _names(joint_names, bounds, nv)
        if t.shape != (n_pts,):
            raise ShapeError(f"{n_pts} waypoints need {n_pts} times, got shape {t.shape}")
        _finite(t[None, :], "times", ("time",))
        if n_pts < 2:
            raise ConfigError("a timed trajectory needs at least 2 waypoints")
        if t[0] != 0.0:
            raise ConfigError(f"the first waypoint's time must be 0, got {t[0]:g} s")
        steps = np.diff(t)
        if (steps <= 0).any():
            k = int(np.flatnonzero(steps <= 0)[0])
            raise ConfigError(
                f"waypoint times must increase strictly: point {k + 1} at {t[k + 1]:g} s is not after {t[k]:g} s"
            )
        _finite(p, "positions", names)
        v = None if velocities is None else _points(velocities, "velocities", p.shape)
        a = None if accelerations is None else _points(accelerations, "accelerations", p.shape)
        if a is not None and v is None:
            raise ConfigError("accelerations without velocities: give velocities too (or neither)")
        for what, x in (("velocities", v), ("accelerations", a)):
            if x is not None:
                _finite(x, what, names)
                if np.any(x[-1] != 0.0):
                    j = int(np.flatnonzero(x[-1] != 0.0)[0])
                    raise ConfigError(
                        f"the last waypoint must be at rest so that holding it afterwards is continuous: "
                        f"joint {names[j]!r} has {what[:-3]}y {x[-1, j]:g}; set it to 0 or add a point at rest"
                    )
        if v is None:
            # C2 cubic spline starting and ending at rest
            q = CubicSpline(t, p, axis=0, bc_type="clamped")
        else:
            cols = [np.stack([p[:, j], v[:, j]] + ([a[:, j]] if a is not None else []), axis=1) for j in range(nv)]
            q = [BPoly.from_derivatives(t, c) for c in cols]
        traj = cls("timed", float(t[-1]), nv, names, _Polynomial(q, nv))
        if bounds is not None:
            traj.check(bounds, check_step)
        return traj

    @classmethod
    def through(
        cls,
        positions: ArrayLike,
        bounds: JointBounds,
        *,
        velocity_fraction: float = 0.5,
        max_velocity: ArrayLike | None = None,
        max_acceleration: ArrayLike | None = None,
        max_jerk: ArrayLike | None = None,
        check_step: float = 1e-3,
    ) -> WaypointTrajectory:
        r"""Positions ``(n_points, nv)`` without times, timed by ruckig, rest to rest between points.

        Limits per joint: ``max_velocity`` (default ``velocity_fraction`` of the velocity bound),
        ``max_acceleration`` (default :math:`2\,v_{max}` per second: full speed in 0.5 s; URDFs carry no
        acceleration limit, give the arm's own when known) and ``max_jerk`` (default
        :math:`10\,a_{max}` per second).
        """
        from ruckig import InputParameter, Result, Ruckig, Trajectory

        p = _points(positions, "positions")
        n_pts, nv = p.shape
        names = _names(None, bounds, nv)
        _finite(p, "positions", names)
        if n_pts < 1:
            raise ConfigError("a trajectory needs at least 1 waypoint")
        if not 0 < velocity_fraction < 1:  # at 1 the cruise would touch the bound, which must hold strictly
            raise ConfigError(f"velocity_fraction must be in (0, 1), got {velocity_fraction}")
        vb = np.minimum(-bounds.dq_lower, bounds.dq_upper)
        vmax = velocity_fraction * vb if max_velocity is None else _limit(max_velocity, nv, "max_velocity", names)
        if not np.isfinite(vmax).all():
            j = int(np.flatnonzero(~np.isfinite(vmax))[0])
            raise ConfigError(f"joint {names[j]!r} has no velocity bound: give max_velocity for it")
        amax = 2.0 * vmax if max_acceleration is None else _limit(max_acceleration, nv, "max_acceleration", names)
        jmax = 10.0 * amax if max_jerk is None else _limit(max_jerk, nv, "max_jerk", names)
        otg = Ruckig(nv)
        segments: list[tuple[float, object]] = []
        t0 = 0.0
        for k in range(1, n_pts):
            inp = InputParameter(nv)
            inp.current_position, inp.target_position = p[k - 1].tolist(), p[k].tolist()
            inp.current_velocity = inp.current_acceleration = [0.0] * nv
            inp.target_velocity = inp.target_acceleration = [0.0] * nv
            inp.max_velocity, inp.max_acceleration, inp.max_jerk = vmax.tolist(), amax.tolist(), jmax.tolist()
            tr = Trajectory(nv)
            result = otg.calculate(inp, tr)
            if result not in (Result.Working, Result.Finished):
                raise ConfigError(f"ruckig could not time the segment from waypoint {k - 1} to {k}: {result}")
            segments.append((t0, tr))
            t0 += float(tr.duration)
        traj = cls("ruckig", t0, nv, names, _Ruckig(segments, p[0], nv))
        traj.check(bounds, check_step)
        return traj

    @classmethod
    def from_csv(
        cls, path: str | Path, bounds: JointBounds, *, velocity_fraction: float = 0.5, check_step: float = 1e-3
    ) -> WaypointTrajectory:
        """Waypoints from a CSV file: a header row naming every joint of ``bounds`` (any order), one row per point.

        A ``time`` column (seconds from the start) makes the trajectory :meth:`timed` (positions only,
        cubic spline at rest at both ends); without it the points are timed by :meth:`through`.
        """
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"waypoint file not found: {path}")
        with path.open(newline="", encoding="utf-8") as f:
            rows = [r for r in csv.reader(f) if r and not r[0].lstrip().startswith("#")]
        if len(rows) < 2:
            raise ConfigError(f"{path}: needs a header row of joint names and at least one waypoint row")
        header = [h.strip() for h in rows[0]]
        names = bounds.joint_names
        missing = [n for n in names if n not in header]
        if missing:
            raise ConfigError(f"{path}: no column for joint(s) {missing}; the header is {header}")
        unknown = [h for h in header if h not in names and h != "time"]
        if unknown:
            raise ConfigError(f"{path}: column(s) {unknown} name no joint of the robot; joints are {list(names)}")
        try:
            data = np.array([[float(x) for x in r] for r in rows[1:]], dtype=float)
        except ValueError as exc:
            raise ConfigError(f"{path}: every waypoint cell must be a number: {exc}") from exc
        if data.shape[1] != len(header):
            raise ConfigError(f"{path}: rows have {data.shape[1]} cells, the header {len(header)}")
        q = data[:, [header.index(n) for n in names]]
        if "time" in header:
            return cls.timed(data[:, header.index("time")], q, bounds=bounds, check_step=check_step)
        return cls.through(q, bounds, velocity_fraction=velocity_fraction, check_step=check_step)

    # ------------------------------------------------------------------------------ evaluation
    def __call__(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        # one instant (the ROS node asks once per joint state): no vectorised machinery
        if t <= 0.0 or t >= self.duration:
            return (self.start if t <= 0.0 else self.end).copy(), np.zeros(self.nv), np.zeros(self.nv)
        return self._pieces.at(float(t))  # type: ignore[attr-defined]

    def sample(self, times: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """All samples at once, each (len(times), nv); held at rest outside ``[0, duration]``."""
        t = np.atleast_1d(np.asarray(times, dtype=float))
        tc = np.clip(t, 0.0, self.duration)
        q, dq, ddq = self._pieces.sample(tc)  # type: ignore[attr-defined]
        outside = (t < 0.0) | (t > self.duration)
        dq[outside] = 0.0
        ddq[outside] = 0.0
        return q, dq, ddq

    def check(self, bounds: JointBounds, step: float = 1e-3) -> None:
        """Waypoints and samples every ``step`` strictly inside ``bounds``, or StateOutsideBoundsError."""
        if bounds.nv != self.nv:
            raise ShapeError(f"bounds are for {bounds.nv} joints, the trajectory has {self.nv}")
        if not (np.isfinite(step) and step > 0):
            raise ConfigError(f"check_step must be finite and > 0, got {step}")
        times = np.union1d(np.arange(0.0, self.duration, step), self._pieces.knots(self.duration))  # type: ignore[attr-defined]
        q, dq, _ = self.sample(times)
        out = (q <= bounds.q_lower) | (q >= bounds.q_upper) | (dq <= bounds.dq_lower) | (dq >= bounds.dq_upper)
        out |= ~(np.isfinite(q) & np.isfinite(dq))
        if out.any():
            k = int(np.flatnonzero(out.any(axis=1))[0])
            bounds.check(q[k], dq[k], "waypoint trajectory", float(times[k]))

    def __repr__(self) -> str:
        return f"WaypointTrajectory({self.kind}, nv={self.nv}, duration={self.duration:.4g} s)"


# ================================================================================ pieces
class _Polynomial:
    """Per-joint scipy piecewise polynomials (or one vector-valued spline)."""

    def __init__(self, q: Any, nv: int) -> None:
        self.nv = nv
        parts: list[Any] = q if isinstance(q, list) else [q]
        self._q = parts
        self._dq = [s.derivative() for s in parts]
        self._ddq = [s.derivative(2) for s in parts]

    def sample(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        def ev(fs: list) -> FloatArray:
            cols = [np.asarray(f(t), dtype=float).reshape(len(t), -1) for f in fs]
            return np.concatenate(cols, axis=1)

        return ev(self._q), ev(self._dq), ev(self._ddq)

    def at(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        q, dq, ddq = self.sample(np.array([t]))
        return q[0], dq[0], ddq[0]

    def knots(self, duration: float) -> FloatArray:
        return np.asarray(self._q[0].x, dtype=np.float64)


class _Ruckig:
    """ruckig segments, each ``(start time, Trajectory)``, rest to rest."""

    def __init__(self, segments: list[tuple[float, object]], first: FloatArray, nv: int) -> None:
        self.segments, self.first, self.nv = segments, first, nv
        self.starts = np.array([s for s, _ in segments])

    def sample(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        out = np.zeros((3, len(t), self.nv))
        if not self.segments:
            out[0] = self.first
            return out[0], out[1], out[2]
        idx = np.clip(np.searchsorted(self.starts, t, side="right") - 1, 0, len(self.segments) - 1)
        for k, (ti, seg) in enumerate(zip(t.tolist(), idx.tolist(), strict=True)):
            start, tr = self.segments[seg]
            p, v, a = tr.at_time(min(ti - start, tr.duration))  # type: ignore[attr-defined]
            out[0, k], out[1, k], out[2, k] = p, v, a
        return out[0], out[1], out[2]

    def at(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        seg = min(max(int(np.searchsorted(self.starts, t, side="right")) - 1, 0), len(self.segments) - 1)
        start, tr = self.segments[seg]
        p, v, a = tr.at_time(min(t - start, tr.duration))  # type: ignore[attr-defined]
        return np.array(p), np.array(v), np.array(a)

    def knots(self, duration: float) -> FloatArray:
        return np.append(self.starts, duration)


# ================================================================================ helpers
def _points(x: ArrayLike, what: str, shape: tuple[int, int] | None = None) -> FloatArray:
    a = np.asarray(x, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2 or (shape is not None and a.shape != shape):
        want = f"{shape}" if shape is not None else "(n_points, nv)"
        raise ShapeError(f"waypoint {what} must have shape {want}, got {np.shape(x)}")
    return a


def _names(names: Sequence[str] | None, bounds: JointBounds | None, nv: int) -> tuple[str, ...]:
    if bounds is not None and bounds.nv != nv:
        raise ShapeError(f"waypoints have {nv} joints, the bounds {bounds.nv}")
    if names is not None:
        if len(names) != nv:
            raise ShapeError(f"{len(names)} joint names for {nv} joints")
        return tuple(names)
    return bounds.joint_names if bounds is not None else tuple(f"joint{i}" for i in range(nv))


def _finite(x: FloatArray, what: str, names: Sequence[str]) -> None:
    bad = ~np.isfinite(x)
    if bad.any():
        k, j = (int(i[0]) for i in np.nonzero(bad))
        joint = names[j] if j < len(names) else f"index {j}"
        raise NonFiniteError(f"waypoint {k}: {what} is {x[k, j]} at joint {joint!r}; every value must be finite")


def _limit(x: ArrayLike, nv: int, what: str, names: Sequence[str]) -> FloatArray:
    a = np.broadcast_to(np.asarray(x, dtype=float), (nv,)).copy()
    bad = ~(np.isfinite(a) & (a > 0))
    if bad.any():
        j = int(np.flatnonzero(bad)[0])
        raise ConfigError(f"{what} must be finite and > 0 for every joint, got {a[j]} at joint {names[j]!r}")
    return a
