"""The checks of :func:`pinbarrier.track` and :func:`pinbarrier.simulate`'s arguments, before
anything is sampled or simulated (the low-level number, URDF and path checks are in
:mod:`pinbarrier.validation`)."""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .bounds import JointBounds
from .controllers import Controller, ParameterBox
from .errors import ConfigError, ShapeError
from .robot import Robot
from .validation import check_joint_names, check_number, check_vector

MAX_LOG_FRACTION = 0.5
"""A run may use at most this fraction of the memory available when it starts."""


def _available_memory() -> int:
    try:
        import psutil

        return int(psutil.virtual_memory().available)
    except Exception:  # psutil missing or unsupported platform: assume a small machine
        return 4 << 30


def _bytes(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"):
        if abs(n) < 1024 or unit == "EiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} EiB"  # pragma: no cover


def check_simulate_args(
    controller: Any, plant: Any, desired: Any, duration: float, control_period: float, **options: Any
) -> None:
    """Types and values of :func:`pinbarrier.simulate`'s arguments, before anything is sampled, once
    its timing is known to be valid (:class:`~pinbarrier.simulation.RunConfig`); ``options`` are the
    others by name (``q0``, ``dq0``, ``progress``)."""

    if not isinstance(controller, Controller):
        raise ConfigError(
            f"simulate() needs a Controller (e.g. pb.make_controller('barrier', robot)), got "
            f"{type(controller).__name__} {controller!r}"
        )
    robot = controller.robot
    n, p = robot.nv, robot.n_parameters
    if not callable(desired):
        raise ConfigError(f"desired must be a callable t -> (q, dq, ddq), got {type(desired).__name__} {desired!r}")
    for attr in ("nv", "theta", "effort_limit", "step"):
        if not isinstance(plant, Robot) and not hasattr(plant, attr):
            raise ConfigError(
                f"plant must be a Robot or have nv, theta, effort_limit and step() (see pinbarrier.plant.Plant); "
                f"{type(plant).__name__} has no {attr!r}"
            )
    if plant.nv != n:
        raise ShapeError(f"plant has {plant.nv} joints, the controller's robot {robot.name!r} {n}")
    effort = np.asarray(plant.effort_limit, dtype=float)
    if effort.shape != (n,):
        raise ShapeError(
            f"plant.effort_limit must have shape ({n},) (one per joint of {robot.name!r}), got {effort.shape}"
        )
    bad = np.isnan(effort) | (effort <= 0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ConfigError(
            f"plant.effort_limit of joint {robot.joint_names[i]!r} is {effort[i]}; give a value > 0 (inf for none)"
        )
    theta = np.asarray(plant.theta, dtype=float)
    if theta.shape != (p,):
        raise ShapeError(f"plant.theta must have shape ({p},) (10 per body of {robot.name!r}), got {theta.shape}")
    D, T = duration, control_period
    steps = D / T
    for key in ("q0", "dq0"):
        if options.get(key) is not None:
            check_vector(options[key], n, key, robot.joint_names)
    progress = options.get("progress")
    if progress is not None and not callable(progress):
        raise ConfigError(f"progress must be a callable fraction -> None, got {type(progress).__name__} {progress!r}")
    # The run keeps q, dq, tau, tau_cmd (n each), theta_hat (p) and the desired q, dq, ddq (n each)
    # per sample, plus the time: what np.empty would be asked for.
    per_sample = 8 * (7 * n + p + 1)
    need = round(steps) * per_sample
    limit = MAX_LOG_FRACTION * _available_memory()
    if need > limit:
        longest = math.floor(limit / per_sample) * T
        raise ConfigError(
            f"duration {D:g} s at control_period {T:g} s is {round(steps):.3g} samples; the run's log would need "
            f"{_bytes(need)}, more than the {_bytes(limit)} allowed (half the memory available now): "
            f"the longest run that fits is {longest:.4g} s; shorten it or split it into pieces"
        )


def check_track_args(
    robot: Any,
    controller: Any,
    gains: Any,
    locked_joints: Any,
    *,
    bounds: Any = None,
    theta0: Any = None,
    control_period: Any = 1e-3,
) -> None:
    """Types of :func:`pinbarrier.track`'s arguments, and a controller built for another robot."""

    check_number(control_period, "control_period")
    if bounds is not None and not isinstance(bounds, JointBounds):
        raise ConfigError(f"bounds must be a pb.JointBounds, got {type(bounds).__name__} {bounds!r}")
    if theta0 is not None:
        try:
            np.asarray(theta0, dtype=float)
        except (TypeError, ValueError):
            raise ConfigError(f"theta0 must be numbers (10 per body), got {theta0!r}") from None

    if not isinstance(robot, Robot | str | os.PathLike):
        raise ConfigError(
            f"track() needs a Robot or a URDF path as its first argument, got {type(robot).__name__} {robot!r}; "
            "e.g. pb.track(pb.Robot.load('panda'), duration=1.0)"
        )
    check_joint_names(locked_joints)
    if isinstance(controller, Controller):
        built = controller.robot.urdf_path
        if not isinstance(robot, Robot) and built is not None and Path(robot).expanduser().resolve() != built:
            raise ConfigError(
                f"the controller was built for {built}, not for {robot}; pass its robot, or build it for this URDF"
            )
        if isinstance(robot, Robot) and controller.robot is not robot and not _same_robot(controller.robot, robot):
            raise ConfigError(
                f"the controller was built for robot {controller.robot.name!r} (joints {list(controller.robot.joint_names)}), "
                f"not for {robot.name!r} (joints {list(robot.joint_names)}); build it with this robot"
            )
    elif not isinstance(controller, str):
        raise ConfigError(
            f"controller must be a law's name or a Controller, got {type(controller).__name__} {controller!r}"
        )
    if gains is not None:
        if not isinstance(gains, dict):
            raise ConfigError(f"gains must be a dict of keyword arguments, got {type(gains).__name__} {gains!r}")
        for key, value in gains.items():
            _check_gain(key, value)


def _same_robot(a: Robot, b: Robot) -> bool:
    """Same joints and the same nominal parameters (e.g. ``robot.copy()``)."""
    return a.joint_names == b.joint_names and a.n_parameters == b.n_parameters and np.allclose(a.theta, b.theta)


def _check_gain(key: Any, value: Any) -> None:

    if not isinstance(key, str):
        raise ConfigError(f"gains keys must be names (str), got {key!r}")
    if value is None or isinstance(value, bool | ParameterBox | str | bytes):
        if isinstance(value, str | bytes):
            raise ConfigError(f"gains[{key!r}] must be a number or a vector of numbers, got str {value!r}")
        return
    if isinstance(value, numbers.Number):
        return
    try:
        np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"gains[{key!r}] must be a number or a vector of numbers, got {value!r}") from None


def checked_desired(desired: Callable[[float], Any]) -> Callable[[float], Any]:
    """``desired`` wrapped so that values that are not numbers raise a ConfigError naming the time
    (the vectorised ``sample`` of a shipped trajectory is kept as it is)."""
    if getattr(desired, "_pinbarrier_checked", False):
        return desired
    return _CheckedDesired(desired)


class _CheckedDesired:
    _pinbarrier_checked = True

    def __init__(self, desired: Callable[[float], Any]) -> None:
        self.desired = desired
        sample = getattr(desired, "sample", None)
        if callable(sample):
            self.sample = sample

    def __call__(self, t: float) -> Any:
        values = self.desired(t)
        if isinstance(values, tuple | list) and len(values) == 3:
            for name, v in zip(("q", "dq", "ddq"), values, strict=True):
                if type(v) is np.ndarray and v.dtype == np.float64:
                    continue
                try:
                    np.asarray(v, dtype=float)
                except (TypeError, ValueError):
                    raise ConfigError(f"desired {name} at t = {t:.4g} s must be numbers, got {v!r}") from None
        return values
