"""The ``pinbarrier`` console script: track a URDF arm, list its limits, look at a run.

::

    pinbarrier track URDF|ARM [--lock JOINT ...] [--trajectory sine|seed] [--duration S]
                     [--controller barrier|paper|slotine_li] [--config FILE.toml]
                     [--out run.npz] [--plot DIR] [--html run.html] [--view]
    pinbarrier view run.npz [--html run.html] [--seconds S]
    pinbarrier limits URDF|ARM [--lock JOINT ...] [--config FILE.toml]
    pinbarrier demo two-link|panda [--out DIR] [--duration S]

``ARM`` is a short name where a URDF is expected: ``two_link`` (bundled) or an example-robot-data
arm (``panda``, ``ur5``, ...; fingers locked). Exit codes: 0 success, 2 bad input (a
:class:`~pinbarrier.errors.PinbarrierError`, message on stderr), 3 the run stopped early (non-finite).

Configuration file (TOML), every key optional::

    controller = "barrier"        # or "paper", "slotine_li"
    trajectory = "sine"           # or "seed" (2-joint arms)
    duration = 5.0                # s
    control_period = 0.001        # s
    margin = 0.05                 # fraction of each URDF range kept clear (position and velocity)
    fraction = 0.8                # sine amplitude, fraction of each joint's half-range
    theta0_scale = 1.0            # the controller starts from theta0_scale * nominal parameters
    payload = 0.0                 # kg added to the last link of the true plant
    lock = ["panda_finger_joint1"]

    [gains]                       # numbers, or one number per joint (kd, lam) / parameter (gamma)
    kd = 14.0
    lam = 2.0
    gamma = 0.2
    bandwidth = 20.0
    adapt = true

    [joints.panda_joint4]         # per-joint overrides of the bounds the tracker keeps
    lower = -3.0                  # position bounds (rad or m)
    upper = -0.1
    velocity = 2.0                # symmetric velocity bound, or velocity_lower / velocity_upper
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .bounds import JointBounds
from .errors import ConfigError, PinbarrierError, URDFError
from .results import TrackingResult
from .robot import Robot

EXIT_OK, EXIT_INPUT, EXIT_STOPPED = 0, 2, 3

# ================================================================================ configuration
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
    "gains": dict,
    "joints": dict,
}
_GAINS: dict[str, Any] = {"kd": "vector", "lam": "vector", "gamma": "vector", "bandwidth": float, "adapt": bool}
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
    gains: dict[str, Any] = field(default_factory=dict)
    joints: dict[str, dict[str, float]] = field(default_factory=dict)
    source: str = "defaults"


def _number(value: Any, key: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{where}: {key} must be a number, got {type(value).__name__} {value!r}")
    if not np.isfinite(value):
        raise ConfigError(f"{where}: {key} must be finite, got {value!r}")
    return float(value)


def parse_config(data: dict[str, Any], where: str = "config") -> Config:
    """Validate a parsed TOML table; every problem is a ConfigError naming the key."""
    from .controllers import CONTROLLERS

    cfg = Config(source=where)
    for key, value in data.items():
        kind = _TOP.get(key)
        if kind is None:
            raise ConfigError(f"{where}: unknown key {key!r}; known keys are {sorted(_TOP)}")
        if kind is float:
            setattr(cfg, key, _number(value, key, where))
        elif kind is str:
            if not isinstance(value, str):
                raise ConfigError(f"{where}: {key} must be a string, got {type(value).__name__} {value!r}")
            setattr(cfg, key, value)
        elif kind is list:
            if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
                raise ConfigError(f"{where}: {key} must be a list of joint names, got {value!r}")
            cfg.lock = list(value)
        elif not isinstance(value, dict):
            raise ConfigError(f"{where}: [{key}] must be a table, got {type(value).__name__} {value!r}")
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


# ================================================================================ robots and runs
def load_robot(spec: str, lock: Sequence[str] = ()) -> Robot:
    """A URDF path, or the short name of a bundled or example arm (``two_link``, ``panda``, ...)."""
    from .assets import BUNDLED_DIR, EXAMPLE_ARMS

    path = Path(spec).expanduser()
    name = spec.replace("-", "_")
    if path.suffix.lower() in (".urdf", ".xml") or path.exists() or "/" in spec:
        return Robot.from_urdf(path, tuple(lock))
    if name in EXAMPLE_ARMS or (BUNDLED_DIR / f"{name}.urdf").is_file():
        robot = Robot.from_example(name)
        if lock and robot.urdf_path is not None:
            robot = Robot.from_urdf(robot.urdf_path, tuple(robot.locked_joints) + tuple(lock), robot.package_dirs)
            robot.name = name
        return robot
    known = sorted({*EXAMPLE_ARMS, *(p.stem for p in BUNDLED_DIR.glob("*.urdf"))})
    raise URDFError(f"{spec!r} is neither a URDF file nor a known arm; known arms: {known}")


class Progress:
    """``progress(fraction)`` for :func:`pinbarrier.track`: a bar on a terminal, a line per quarter otherwise."""

    def __init__(self, label: str, stream: Any = None, enabled: bool = True) -> None:
        self.label, self.stream, self.enabled = label, stream or sys.stderr, enabled
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.next_line = 0.25

    def __call__(self, fraction: float) -> None:
        if not self.enabled:
            return
        if self.tty:
            bar = "#" * int(30 * fraction)
            self.stream.write(f"\r{self.label} [{bar:<30}] {100 * fraction:5.1f} %")
            if fraction >= 1:
                self.stream.write("\n")
        elif fraction >= self.next_line - 1e-9:
            self.stream.write(f"{self.label}: {100 * fraction:.0f} %\n")
            self.next_line = np.floor(fraction * 4) / 4 + 0.25
        self.stream.flush()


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
    )


def _outputs(result: TrackingResult, robot: Robot, args: argparse.Namespace) -> None:
    if args.out:
        print(f"wrote {result.save(args.out)}")
    if args.plot:
        from .plots import write_plots

        for p in write_plots(result, args.plot):
            print(f"wrote {p}")
    if args.html:
        from .viz import export_html

        path, scene = export_html(result, args.html, robot)
        print(f"wrote {path} ({scene.n_frames} frames; open it in a browser, no server needed)")
        for note in scene.notes:
            print(f"note: {note}")


def _view(result: TrackingResult, robot: Robot | None, seconds: float | None) -> None:
    import time

    from .viz import show

    live = show(result, robot)
    try:
        print(f"meshcat (127.0.0.1 only): {live.url}  — Ctrl-C to stop", flush=True)
        for note in live.scene.notes:
            print(f"note: {note}")
        deadline = None if seconds is None else time.monotonic() + seconds
        while deadline is None or time.monotonic() < deadline:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        live.close()


# ================================================================================ commands
def cmd_track(args: argparse.Namespace) -> int:
    cfg = load_config(args.config, {k: getattr(args, k) for k in ("controller", "trajectory", "duration")})
    robot = load_robot(args.urdf, [*cfg.lock, *(args.lock or [])])
    progress = Progress(f"{robot.name} / {cfg.controller}", enabled=not args.quiet)
    result = run(robot, cfg, progress)
    progress(1.0)
    print(result.format_summary())
    _outputs(result, robot, args)
    if args.view:
        _view(result, robot, args.seconds)
    if not result.completed:
        print(f"pinbarrier: the run stopped early: {result.message}", file=sys.stderr)
        return EXIT_STOPPED
    return EXIT_OK


def cmd_view(args: argparse.Namespace) -> int:
    path = Path(args.run)
    if not path.is_file():
        raise ConfigError(f"run file not found: {path}")
    try:
        result = TrackingResult.load(path)
    except (OSError, ValueError, KeyError) as exc:
        raise ConfigError(f"{path} is not a pinbarrier run (.npz from `pinbarrier track --out`): {exc}") from exc
    from .viz import robot_for_result

    robot = robot_for_result(result)
    if args.html:
        from .viz import export_html

        out, scene = export_html(result, args.html, robot)
        print(f"wrote {out} ({scene.n_frames} frames)")
        return EXIT_OK
    _view(result, robot, args.seconds)
    return EXIT_OK


def cmd_limits(args: argparse.Namespace) -> int:
    cfg = load_config(args.config)
    robot = load_robot(args.urdf, [*cfg.lock, *(args.lock or [])])
    b = bounds_for(robot, cfg)
    print(f"{robot.name}: {robot.nv} actuated joints (locked: {list(robot.locked_joints) or 'none'})")
    print(
        f"bounds the tracker keeps: URDF limits, margin {cfg.margin:g}"
        + (f", overrides from {cfg.source}" if cfg.joints else "")
    )
    head = ("joint", "URDF lower", "URDF upper", "q lower", "q upper", "dq lower", "dq upper", "effort", "barrier")
    print(" | ".join(f"{h:>12}" for h in head))
    for i, name in enumerate(robot.joint_names):
        barrier = (
            ("q+dq" if np.isfinite(b.q_lower[i]) else "dq")
            if np.isfinite(b.dq_upper[i])
            else ("q" if np.isfinite(b.q_lower[i]) else "none")
        )
        cells = [
            f"{name[-12:]:>12}",
            *(
                f"{v:12.5g}"
                for v in (
                    robot.lower[i],
                    robot.upper[i],
                    b.q_lower[i],
                    b.q_upper[i],
                    b.dq_lower[i],
                    b.dq_upper[i],
                    robot.effort_limit[i],
                )
            ),
            f"{barrier:>12}",
        ]
        print(" | ".join(cells))
    return EXIT_OK


def cmd_demo(args: argparse.Namespace) -> int:
    from . import seed
    from .plots import write_plots
    from .simulation import track
    from .trajectories import SeedTrajectory
    from .viz import export_html

    out = Path(args.out or f"out/demo_{args.name.replace('-', '_')}")
    if args.name == "two-link":
        robot = seed.robot()
        duration = args.duration or 10.0
        result = track(
            robot,
            SeedTrajectory(),
            duration=duration,
            controller="barrier",
            bounds=seed.bounds(robot.joint_names),
            gains=seed.GAINS,
            theta0=0.7 * robot.theta,
            progress=Progress("two_link / barrier (seed scenario)", enabled=not args.quiet),
        )
    else:
        robot = Robot.from_example("panda")
        cfg = Config(duration=args.duration or 5.0, fraction=0.8, margin=0.05)
        # the true arm carries 20 % more mass on its last link than the model the controller starts from
        cfg.payload = 0.2 * float(robot.model.inertias[robot.model.njoints - 1].mass)
        result = run(robot, cfg, Progress("panda / barrier (payload error)", enabled=not args.quiet))
    print(result.format_summary())
    print(f"wrote {result.save(out / 'run.npz')}")
    for p in write_plots(result, out / "plots"):
        print(f"wrote {p}")
    if not args.no_html:
        path, scene = export_html(result, out / "replay.html", robot)
        print(f"wrote {path} ({scene.n_frames} frames; open it in a browser, no server needed)")
    return EXIT_OK if result.completed else EXIT_STOPPED


# ================================================================================ entry point
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pinbarrier",
        description="Safe adaptive trajectory tracking for any URDF arm (barrier-transformed Slotine-Li).",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    def add_robot(p: argparse.ArgumentParser) -> None:
        p.add_argument("urdf", help="URDF file, or a short arm name: two_link, panda, ur5, ...")
        p.add_argument("--lock", nargs="+", metavar="JOINT", help="joints to lock at their neutral value")
        p.add_argument("--config", type=Path, help="TOML file: bounds overrides, margin, gains (see docs)")

    p = sub.add_parser("track", help="track a trajectory while keeping every joint inside its bounds")
    add_robot(p)
    p.add_argument(
        "--trajectory", help="sine: one sinusoid per joint; seed: eq. (48); or a waypoints .csv (header: joint names)"
    )
    p.add_argument("--duration", type=float, metavar="S", help="simulated seconds (default 5)")
    p.add_argument("--controller", choices=("barrier", "paper", "slotine_li"))
    p.add_argument("--out", type=Path, metavar="RUN.npz", help="save the run")
    p.add_argument("--plot", type=Path, metavar="DIR", help="write the plots into DIR")
    p.add_argument("--html", type=Path, metavar="RUN.html", help="write a standalone HTML replay")
    p.add_argument("--view", action="store_true", help="play the run in meshcat (served on 127.0.0.1)")
    p.add_argument("--seconds", type=float, help=argparse.SUPPRESS)  # how long --view serves (tests)
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=cmd_track)

    p = sub.add_parser("view", help="play a saved run in meshcat (served on 127.0.0.1)")
    p.add_argument("run", help="a .npz written by `pinbarrier track --out`")
    p.add_argument("--html", type=Path, metavar="RUN.html", help="write a standalone HTML replay instead")
    p.add_argument("--seconds", type=float, help="stop serving after S seconds (default: until Ctrl-C)")
    p.set_defaults(func=cmd_view)

    p = sub.add_parser("limits", help="table of the bounds the tracker would keep")
    add_robot(p)
    p.set_defaults(func=cmd_limits)

    p = sub.add_parser("demo", help="run a bundled demonstration and write its plots and HTML replay")
    p.add_argument("name", choices=("two-link", "panda"))
    p.add_argument("--out", type=Path, metavar="DIR")
    p.add_argument("--duration", type=float, metavar="S")
    p.add_argument("--no-html", action="store_true", help="skip the HTML replay")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=cmd_demo)

    from .ros.cli import add_commands as add_ros_commands  # ros, ros-sim (rclpy imported only when they run)

    add_ros_commands(sub, add_robot)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pinbarrier`` console script; returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except PinbarrierError as exc:
        print(f"pinbarrier: error: {exc}", file=sys.stderr)
        return EXIT_INPUT


if __name__ == "__main__":
    sys.exit(main())
