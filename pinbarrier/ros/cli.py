"""``pinbarrier ros`` and ``pinbarrier ros-sim``: registered in :mod:`pinbarrier.cli` by :func:`add_commands`.

Importing this module does not import rclpy; the commands do, when they run.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

from ..errors import ConfigError
from ..robot import Robot


def _check_ros() -> None:
    try:
        import rclpy  # noqa: F401
    except ImportError as exc:
        raise ConfigError("ROS 2 Python packages not found: pip install 'pinbarrier[ros]'") from exc


def cmd_ros(args: argparse.Namespace) -> int:
    from ..config import bounds_for, load_config, robot_for
    from .node import run_node

    cfg = load_config(args.config, {"controller": args.controller})

    robot = robot_for(args.urdf, cfg, args.lock, args.armature)
    gains = dict(cfg.gains)
    if cfg.controller == "certified":  # the declared set, timing included, before anything starts
        from ..safety.uncertainty import Uncertainty

        unc = dict(cfg.uncertainty or {})
        for key, value in (("late", args.late), ("delay", args.delay)):
            if value is not None:
                unc[key] = value
        gains["uncertainty"] = Uncertainty.from_dict(robot, unc)
        for key in ("quick_path", "quick_floor"):  # unset: the filter's defaults
            if getattr(cfg, key) is not None:
                gains[key] = getattr(cfg, key)
    elif args.late is not None or args.delay is not None:
        raise ConfigError("--late and --delay declare the certified law's timing: use them with --controller certified")
    _check_ros()
    for name, value in (("--control-period", args.control_period), ("--watchdog", args.watchdog)):
        if not value > 0:
            raise ConfigError(f"{name} must be > 0, got {value}")
    return run_node(
        robot,
        bounds_for(robot, cfg),
        controller=cfg.controller,
        gains=gains or None,
        control_period=args.control_period,
        watchdog=args.watchdog,
        hold_time=args.hold_time,
        velocity_fraction=args.velocity_fraction,
        duration=args.duration,
        record=args.record,
        cpu=args.cpu,
        cpu_latency_qos=args.cpu_latency_qos,
    )


def cmd_ros_sim(args: argparse.Namespace) -> int:
    from .sim_node import run_sim

    robot = Robot.load(args.urdf, args.lock or [])
    _check_ros()
    if not (args.rate > 0 and args.payload >= 0):
        raise ConfigError(f"--rate must be > 0 and --payload >= 0, got {args.rate} and {args.payload}")
    return run_sim(
        robot,
        payload=args.payload,
        rate=args.rate,
        duration=args.duration,
        stop_after=args.stop_after,
        shuffle=args.shuffle,
        record=args.record,
        cpu=args.cpu,
        cpu_latency_qos=args.cpu_latency_qos,
    )


def _add_realtime(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cpu", type=int, metavar="N", help="run on CPU N only (pinbarrier.ros.realtime.pin_cpu)")
    p.add_argument(
        "--cpu-latency-qos",
        action="store_true",
        help="hold a 0 us CPU latency request (/dev/cpu_dma_latency, root) while running: idle CPUs poll",
    )


def add_commands(sub: argparse._SubParsersAction, add_robot: Callable[[argparse.ArgumentParser], None]) -> None:
    """Add ``ros`` and ``ros-sim`` to the ``pinbarrier`` parser."""
    p = sub.add_parser("ros", help="run the controller as the ROS 2 node `pinbarrier` (needs pinbarrier[ros])")
    add_robot(p)
    p.add_argument("--controller", choices=("barrier", "certified", "paper", "slotine_li"))
    p.add_argument("--late", type=float, metavar="S", help="certified: a state may come S s later than one period")
    p.add_argument("--delay", type=float, metavar="S", help="certified: a torque reaches the motors within S s")
    p.add_argument("--control-period", type=float, default=2e-3, metavar="S", help="expected period (gains)")
    p.add_argument("--watchdog", type=float, default=0.05, metavar="S", help="no good state for S s: hold")
    p.add_argument("--hold-time", type=float, default=0.5, metavar="S", help="gravity hold, then zero effort")
    p.add_argument("--velocity-fraction", type=float, default=0.5, help="untimed trajectories: speed limit")
    p.add_argument("--duration", type=float, metavar="S", help="exit after S s (default: until Ctrl-C)")
    p.add_argument("--record", type=Path, metavar="NODE.npz", help="save every command on exit")
    _add_realtime(p)
    p.set_defaults(func=cmd_ros)

    p = sub.add_parser("ros-sim", help="a simulated arm on ROS 2 topics (needs pinbarrier[ros])")
    p.add_argument("urdf", help="URDF file, or a short arm name: two_link, panda, ur5, ...")
    p.add_argument("--lock", nargs="+", metavar="JOINT", help="joints to lock at their neutral value")
    p.add_argument("--payload", type=float, default=0.0, metavar="KG", help="unknown mass on the last link")
    p.add_argument("--rate", type=float, default=500.0, metavar="HZ", help="joint states per second")
    p.add_argument("--duration", type=float, metavar="S", help="exit after S s (default: until Ctrl-C)")
    p.add_argument("--stop-after", type=float, metavar="S", help="stop publishing states after S s")
    p.add_argument("--shuffle", action="store_true", help=argparse.SUPPRESS)  # reversed names + one extra (tests)
    p.add_argument("--record", type=Path, metavar="SIM.npz", help="save the true states on exit")
    _add_realtime(p)
    p.set_defaults(func=cmd_ros_sim)
