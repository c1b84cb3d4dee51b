"""The ``pinbarrier`` console script: track a URDF arm, list its limits, look at a run.

::

    pinbarrier track URDF|ARM [--lock JOINT ...] [--trajectory sine|seed|FILE.csv] [--duration S]
                     [--controller LAW] [--config FILE.toml] [--no-quick-path | --quick-floor KAPPA]
                     [--out run.npz] [--plot DIR] [--html run.html] [--view]
    pinbarrier view run.npz [--html run.html] [--seconds S]
    pinbarrier limits URDF|ARM [--lock JOINT ...] [--config FILE.toml]
    pinbarrier demo two-link|panda [--out DIR] [--duration S]
    pinbarrier check URDF|ARM [--scale LO HI] [--payload KG] [--push NM] [--no-quick-path] ...  (exit 4: not certified)
    pinbarrier ros URDF|ARM [--lock J ...] [--controller LAW] [--config FILE.toml]
    pinbarrier ros-sim URDF|ARM [--payload KG] [--rate HZ]

Every command that loads an arm also takes ``--armature KG_M2 ...`` (rotor inertia: one number for every joint,
or one per joint; URDF has no field for it). ``ARM`` is a short name where a URDF is expected: ``two_link`` (bundled) or an example-robot-data
arm (``panda``, ``ur5``, ...; fingers locked). ``LAW`` is any registered law
(:data:`pinbarrier.controllers.CONTROLLERS`: barrier, slotine_li, cbf_qp, clamped, paper). Exit codes: 0 success, 2 bad input (a
:class:`~pinbarrier.errors.PinbarrierError`, message on stderr), 3 the run stopped early (non-finite),
4 not certified (``check``, or ``track`` with an ``[uncertainty]`` table), 5 the run completed but a
joint crossed a bound.

The configuration file (``--config``, TOML) is read by :mod:`pinbarrier.config`, whose docstring
lists its keys. This module only parses arguments; every command calls the library.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .config import Config, bounds_for, load_config, robot_for, run
from .controllers import CONTROLLERS
from .errors import ConfigError, NotCertifiedError, PinbarrierError
from .results import TrackingResult
from .robot import Robot
from .safety.cli import EXIT_NOT_CERTIFIED, add_quick_path_arguments

EXIT_OK, EXIT_INPUT, EXIT_STOPPED, EXIT_CROSSED = 0, 2, 3, 5  # 4: EXIT_NOT_CERTIFIED (safety.cli)


# ================================================================================ robots and runs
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
def _check_outputs(args: argparse.Namespace) -> None:
    """Every output path writable, before the run (not after it)."""
    from .validation import check_output_path

    for key, kind, example in (("out", "file", "run.npz"), ("html", "file", "run.html"), ("plot", "dir", "")):
        if getattr(args, key, None):
            check_output_path(getattr(args, key), kind, f"--{key}", example)


def cmd_track(args: argparse.Namespace) -> int:
    _check_outputs(args)
    keys = ("controller", "trajectory", "duration", "quick_path", "quick_floor")
    cfg = load_config(args.config, {k: getattr(args, k) for k in keys})
    if args.consistent is not None:  # the command line wins over the config's [gains] consistent
        cfg.gains["consistent"] = args.consistent
    robot = robot_for(args.urdf, cfg, args.lock, args.armature)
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
    if not result.summary()["inside"]:
        print("pinbarrier: a joint crossed a bound (see the margins above)", file=sys.stderr)
        return EXIT_CROSSED
    return EXIT_OK


def cmd_view(args: argparse.Namespace) -> int:
    _check_outputs(args)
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
    robot = robot_for(args.urdf, cfg, args.lock, args.armature)
    b = bounds_for(robot, cfg)
    print(f"{robot.name}: {robot.nv} actuated joints (locked: {list(robot.locked_joints) or 'none'})")
    print(
        f"bounds the tracker keeps: URDF limits, margin {cfg.margin:g}"
        + (f", overrides from {cfg.source}" if cfg.joints else "")
    )
    head = ("joint", "URDF lower", "URDF upper", "q lower", "q upper", "dq lower", "dq upper", "effort", "barrier")
    width = max([12, *(len(n) for n in robot.joint_names)])  # joint names whole, never cut
    print(" | ".join([f"{head[0]:>{width}}", *(f"{h:>12}" for h in head[1:])]))
    for i, name in enumerate(robot.joint_names):
        barrier = (
            ("q+dq" if np.isfinite(b.q_lower[i]) else "dq")
            if np.isfinite(b.dq_upper[i])
            else ("q" if np.isfinite(b.q_lower[i]) else "none")
        )
        cells = [
            f"{name:>{width}}",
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
    from .validation import check_output_path
    from .viz import export_html

    out = check_output_path(args.out or f"out/demo_{args.name.replace('-', '_')}", "dir", "--out")
    if args.duration is not None and not (np.isfinite(args.duration) and args.duration > 0):
        raise ConfigError(f"--duration must be > 0 s, got {args.duration:g}")
    if args.name == "two-link":
        robot = seed.robot()
        duration = 10.0 if args.duration is None else args.duration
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
        robot = Robot.load("panda")
        cfg = Config(duration=5.0 if args.duration is None else args.duration, fraction=0.8, margin=0.05)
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
        p.add_argument(
            "--armature", type=float, nargs="+", metavar="KG_M2",
            help="rotor inertia: one number for every joint, or one per joint (URDF has no field for it; "
            "overrides the config's armature)",
        )  # fmt: skip

    p = sub.add_parser("track", help="track a trajectory while keeping every joint inside its bounds")
    add_robot(p)
    p.add_argument(
        "--trajectory", help="sine: one sinusoid per joint; seed: eq. (48); or a waypoints .csv (header: joint names)"
    )
    p.add_argument("--duration", type=float, metavar="S", help="simulated seconds (default 5)")
    p.add_argument("--controller", choices=tuple(CONTROLLERS), help="the law (default barrier)")
    add_quick_path_arguments(p, "with an [uncertainty] table: ")
    p.add_argument(
        "--consistent", action=argparse.BooleanOptionalAction, default=None,
        help="keep the estimate physically consistent (the default; docs/theory.md §5.1); --no-consistent: the "
        "parameter box alone (overrides the config's [gains] consistent)",
    )  # fmt: skip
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

    from .safety.cli import add_check_parser  # the certificate (issue 10): pinbarrier check URDF ...

    add_check_parser(sub, add_robot)

    from .ros.cli import add_commands as add_ros_commands  # ros, ros-sim (rclpy imported only when they run)

    add_ros_commands(sub, add_robot)
    return parser


def _note_first_compile(args: argparse.Namespace) -> None:
    """Say so before a command's first use of compiled kernels on this machine and version (a minute or more of
    silence otherwise)."""
    from . import kernels

    module = {"check": "filter", "track": "kernels", "demo": "kernels", "ros": "kernels", "ros-sim": "kernels"}
    name = getattr(args, "command", None)
    if kernels.COMPILED and name in module and not kernels.compiled_before(module[name]):
        print("pinbarrier: note: compiling the kernels of this version once (about a minute on 2 cores, more for "
              "the certified layer); later runs load them from the cache", file=sys.stderr)  # fmt: skip


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pinbarrier`` console script; returns the exit code."""
    import warnings

    from .errors import PinbarrierWarning

    args = build_parser().parse_args(argv)
    with warnings.catch_warnings():
        # a limit read as "none" (pinbarrier.validation): one line, not a warning's source excerpt
        warnings.simplefilter("always", PinbarrierWarning)
        warnings.showwarning = lambda message, *_: print(f"pinbarrier: note: {message}", file=sys.stderr)
        try:
            _note_first_compile(args)
            return int(args.func(args))
        except NotCertifiedError as exc:  # track with an [uncertainty] the certificate refuses
            print(f"pinbarrier: not certified: {exc}", file=sys.stderr)
            return EXIT_NOT_CERTIFIED
        except PinbarrierError as exc:
            print(f"pinbarrier: error: {exc}", file=sys.stderr)
            return EXIT_INPUT
        except OSError as exc:  # a write that failed after all (disk full, removed folder)
            print(f"pinbarrier: error: {exc}", file=sys.stderr)
            return EXIT_INPUT


if __name__ == "__main__":
    sys.exit(main())
