"""The run configuration file (TOML) and the run it describes: what ``pinbarrier track
--config`` and the other commands read. Every problem is a ConfigError naming the key.

Configuration file (TOML), every key optional::

    controller = "barrier"        # or any other registered law ("slotine_li", "paper", ...)
    trajectory = "sine"           # or "seed" (2-joint arms)
    duration = 5.0                # s
    control_period = 0.001        # s
    margin = 0.05                 # fraction of each URDF range kept clear (position and velocity)
    fraction = 0.8                # sine amplitude, fraction of each joint's half-range
    theta0_scale = 1.0            # the controller starts from theta0_scale * nominal parameters
    payload = 0.0                 # kg added to the last link of the true plant
    armature = 0.0                # rotor inertia (kg m²) of every joint, or one per joint; URDF has no field for it
    lock = ["panda_finger_joint1"]

    allow_wider_bounds = false    # true: per-joint overrides may be wider than the URDF limits
    allow_uncertified = false     # true: run even where the certificate says no ([uncertainty] below)
    quick_path = true             # the default: the safety filter tries its quick path first (docs/theory.md
                                  # §8.5); false: the search alone
    quick_floor = 0.25            # the quick path's box floor kappa in [0, 1] (the default)

    [gains]                       # numbers, or one number per joint (kd, lam) / parameter (gamma)
    kd = 14.0
    lam = 2.0
    consistent = true             # the default: keep the estimate physically consistent (docs/theory.md §5.1);
                                  # false: the box alone

    [uncertainty]                 # given: the run is certified first (pb.Uncertainty.from_dict keys)
    scale = [0.8, 1.2]
    payload_mass = 0.03

    [joints.panda_joint4]         # per-joint bound overrides (rad, rad/s)
    upper = -0.2
    velocity = 1.5
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .bounds import JointBounds
from .controllers import CONTROLLERS
from .errors import ConfigError
from .results import TrackingResult
from .robot import Robot

_TOP = {
    "controller": str,
    "trajectory": str,
    "duration": float,
    "control_period": float,
    "margin": float,
    "fraction": float,
    "theta0_scale": float,
    "payload": float,
    "lock": list,
    "armature": "numbers",
    "gains": dict,
    "joints": dict,
    "allow_wider_bounds": bool,
    "allow_uncertified": bool,
    "quick_path": bool,
    "quick_floor": float,
    "uncertainty": dict,
}
_GAINS: dict[str, Any] = {
    "kd": "vector", "lam": "vector", "gamma": "vector", "bandwidth": float, "adapt": bool, "consistent": bool,
}  # fmt: skip
_JOINT_KEYS = ("lower", "upper", "velocity", "velocity_lower", "velocity_upper")
TRAJECTORIES = ("sine", "seed")


@dataclass
class Config:
    """A validated configuration: defaults, then the TOML file, then command-line options."""

    controller: str = "barrier"
    trajectory: str = "sine"
    duration: float = 5.0
    control_period: float = 1e-3
    margin: float = 0.0
    fraction: float = 0.8
    theta0_scale: float = 1.0
    payload: float = 0.0
    lock: list[str] = field(default_factory=list)
    armature: float | list[float] | None = None
    """Rotor inertia of the joints (:meth:`pinbarrier.Robot.with_armature`), applied by :func:`robot_for`."""
    gains: dict[str, Any] = field(default_factory=dict)
    joints: dict[str, dict[str, float]] = field(default_factory=dict)
    allow_wider_bounds: bool = False
    allow_uncertified: bool = False
    quick_path: bool | None = None
    """With ``[uncertainty]``: whether the filter tries its quick path first (unset: on, the filter's default;
    ``false``: the search alone; docs/theory.md §8.5)."""
    quick_floor: float | None = None
    r"""The quick path's box floor :math:`\kappa` in [0, 1] (``SafetyFilter(quick_floor=)``; unset: 0.25)."""
    uncertainty: dict[str, Any] | None = None
    """The ``[uncertainty]`` table (read by :meth:`pinbarrier.Uncertainty.from_dict` once the robot is
    known): given, ``run`` certifies the run before it starts."""
    source: str = "defaults"


def _number(value: Any, key: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{where}: {key} must be a number, got {type(value).__name__} {value!r}")
    if not np.isfinite(value):
        raise ConfigError(f"{where}: {key} must be finite, got {value!r}")
    return float(value)


def parse_config(data: dict[str, Any], where: str = "config") -> Config:
    """Validate a parsed TOML table; every problem is a ConfigError naming the key."""
    cfg = Config(source=where)
    for key, value in data.items():
        kind = _TOP.get(key)
        if kind is None:
            raise ConfigError(f"{where}: unknown key {key!r}; known keys are {sorted(_TOP)}")
        if kind is float:
            setattr(cfg, key, _number(value, key, where))
        elif kind is bool:
            if not isinstance(value, bool):
                raise ConfigError(f"{where}: {key} must be true or false, got {value!r}")
            setattr(cfg, key, value)
        elif kind is str:
            if not isinstance(value, str):
                raise ConfigError(f"{where}: {key} must be a string, got {type(value).__name__} {value!r}")
            setattr(cfg, key, value)
        elif kind == "numbers":
            if isinstance(value, list):
                cfg.armature = [_number(v, f"{key}[{i}]", where) for i, v in enumerate(value)]
            else:
                cfg.armature = _number(value, key, where)
        elif kind is list:
            if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
                raise ConfigError(f"{where}: {key} must be a list of joint names, got {value!r}")
            cfg.lock = list(value)
        elif not isinstance(value, dict):
            raise ConfigError(f"{where}: [{key}] must be a table, got {type(value).__name__} {value!r}")
        elif key == "uncertainty":
            cfg.uncertainty = dict(value)
    if cfg.controller not in CONTROLLERS:
        raise ConfigError(f"{where}: controller {cfg.controller!r} is unknown; choose one of {sorted(CONTROLLERS)}")
    if cfg.trajectory not in TRAJECTORIES and not cfg.trajectory.lower().endswith(".csv"):
        raise ConfigError(
            f"{where}: trajectory {cfg.trajectory!r} is unknown; choose one of {list(TRAJECTORIES)} or a waypoints .csv"
        )
    for key, lo, hi in (("duration", 0, np.inf), ("control_period", 0, np.inf), ("fraction", 0, 1)):
        if not lo < getattr(cfg, key) < hi or (key == "fraction" and cfg.fraction >= 1):
            raise ConfigError(f"{where}: {key} must be in ({lo}, {hi}), got {getattr(cfg, key)}")
    if not 0 <= cfg.margin < 1:
        raise ConfigError(f"{where}: margin must be in [0, 1), got {cfg.margin}")
    if cfg.quick_floor is not None and not 0 <= cfg.quick_floor <= 1:
        raise ConfigError(
            f"{where}: quick_floor must be in [0, 1] (a fraction of the search's box cA), got {cfg.quick_floor}"
        )
    if cfg.quick_floor is not None and cfg.quick_path is False:
        raise ConfigError(
            f"{where}: quick_floor = {cfg.quick_floor} is the quick path's box floor, and quick_path is false: "
            "leave quick_path out (the quick path is on by default) or drop quick_floor"
        )
    if cfg.theta0_scale <= 0 or cfg.payload < 0:
        raise ConfigError(f"{where}: theta0_scale must be > 0 and payload >= 0")
    for key, value in data.get("gains", {}).items():
        kind = _GAINS.get(key)
        if kind is None:
            raise ConfigError(f"{where}: unknown gain gains.{key}; known gains are {sorted(_GAINS)}")
        name = f"gains.{key}"
        if kind is bool:
            if not isinstance(value, bool):
                raise ConfigError(f"{where}: {name} must be true or false, got {value!r}")
            cfg.gains[key] = value
        elif kind == "vector" and isinstance(value, list):
            cfg.gains[key] = [_number(v, f"{name}[{i}]", where) for i, v in enumerate(value)]
        else:
            v = _number(value, name, where)
            if v <= 0:
                raise ConfigError(f"{where}: {name} must be > 0, got {v}")
            cfg.gains[key] = v
    for joint, table in data.get("joints", {}).items():
        if not isinstance(table, dict):
            raise ConfigError(f"{where}: [joints.{joint}] must be a table, got {table!r}")
        entry = {}
        for key, value in table.items():
            if key not in _JOINT_KEYS:
                raise ConfigError(f"{where}: unknown key joints.{joint}.{key}; known keys are {list(_JOINT_KEYS)}")
            entry[key] = _number(value, f"joints.{joint}.{key}", where)
        if "velocity" in entry and ("velocity_lower" in entry or "velocity_upper" in entry):
            raise ConfigError(f"{where}: joints.{joint}: give velocity or velocity_lower/velocity_upper, not both")
        cfg.joints[joint] = entry
    return cfg


def load_config(path: str | Path | None, overrides: dict[str, Any] | None = None) -> Config:
    """Read and validate a TOML configuration file (defaults when ``path`` is None); ``overrides`` win."""
    extra = {k: v for k, v in (overrides or {}).items() if v is not None}
    if path is None:
        return parse_config(extra, "command line")
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"configuration file not found: {path}")
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib  # type: ignore[no-redef]
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from exc
    return parse_config({**data, **extra}, str(path))


def robot_for(
    urdf: str | Path, cfg: Config, lock: Sequence[str] | None = (), armature: Sequence[float] | None = None
) -> Robot:
    """The robot a configuration describes: ``urdf`` (a path or a short arm name) with the configuration's locked
    joints, then ``lock``, and its ``armature`` if given, or ``armature`` (the command line's ``--armature``: one
    number for every joint or one per joint) instead (a PinbarrierError naming the joint for a bad value)."""
    robot = Robot.load(urdf, [*cfg.lock, *(lock or ())])
    if armature is not None:
        return robot.with_armature(armature[0] if len(armature) == 1 else list(armature))
    return robot if cfg.armature is None else robot.with_armature(cfg.armature)


def bounds_for(robot: Robot, cfg: Config) -> JointBounds:
    """The bounds the tracker keeps: URDF limits shrunk by ``margin``, then the per-joint overrides."""
    base = JointBounds.from_robot(robot, cfg.margin)
    ql, qu, vl, vu = (np.array(getattr(base, k), dtype=float) for k in ("q_lower", "q_upper", "dq_lower", "dq_upper"))
    for joint, entry in cfg.joints.items():
        if joint not in robot.joint_names:
            raise ConfigError(
                f"{cfg.source}: [joints.{joint}] names no actuated joint of {robot.name}; "
                f"joints are {list(robot.joint_names)}"
            )
        i = robot.joint_names.index(joint)
        ql[i] = entry.get("lower", ql[i])
        qu[i] = entry.get("upper", qu[i])
        if "velocity" in entry:
            vl[i], vu[i] = -abs(entry["velocity"]), abs(entry["velocity"])
        vl[i] = entry.get("velocity_lower", vl[i])
        vu[i] = entry.get("velocity_upper", vu[i])
    return JointBounds(ql, qu, vl, vu, robot.joint_names)


def run(robot: Robot, cfg: Config, progress: Callable[[float], None] | None = None) -> TrackingResult:
    """Track the configured trajectory on ``robot``."""
    from .simulation import track
    from .trajectories import SeedTrajectory, SumOfSines

    bounds = bounds_for(robot, cfg)
    if cfg.trajectory == "seed":
        if robot.nv != 2:
            raise ConfigError(f"trajectory 'seed' is the seed's 2-joint eq. (48); {robot.name} has {robot.nv} joints")
        desired: Any = SeedTrajectory()
    elif cfg.trajectory.lower().endswith(".csv"):
        from .waypoints import WaypointTrajectory

        desired = WaypointTrajectory.from_csv(cfg.trajectory, bounds)
        if desired.duration > cfg.duration:
            print(f"note: the waypoints last {desired.duration:.3f} s, the run {cfg.duration:g} s (--duration)")
    else:
        desired = SumOfSines.within(bounds, fraction=cfg.fraction)
    plant = robot.with_payload(cfg.payload) if cfg.payload > 0 else None
    uncertainty = None
    if cfg.uncertainty is not None:
        from .safety.uncertainty import Uncertainty

        uncertainty = Uncertainty.from_dict(robot, cfg.uncertainty)
    return track(
        robot,
        desired,
        duration=cfg.duration,
        control_period=cfg.control_period,
        controller=cfg.controller,
        bounds=bounds,
        gains=dict(cfg.gains) or None,
        theta0=cfg.theta0_scale * robot.theta if cfg.theta0_scale != 1.0 else None,
        plant=plant,
        progress=progress,
        allow_wider_bounds=cfg.allow_wider_bounds,
        uncertainty=uncertainty,
        allow_uncertified=cfg.allow_uncertified,
        quick_path=cfg.quick_path,
        quick_floor=cfg.quick_floor,
    )
