"""``pinbarrier check URDF|ARM ...``: the certificate before a run, from the command line.

Exit status: 0 certified, 4 not certified (the findings and remedies are printed), 2 bad input. The
declared uncertainty comes from the options below, or from a ``[uncertainty]`` table of the TOML file
(keys of :meth:`pinbarrier.safety.Uncertainty.from_dict`); options win.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError

EXIT_NOT_CERTIFIED = 4


def add_quick_path_arguments(p: argparse.ArgumentParser, when: str = "") -> None:
    """``--quick-path``/``--no-quick-path`` and ``--quick-floor`` (``check`` and ``track``; unset: the filter's
    defaults, docs/theory.md §8.5); ``when`` prefixes the help (when the flags apply)."""
    p.add_argument(
        "--quick-path", action=argparse.BooleanOptionalAction, default=None,
        help=f"{when}whether the filter tries its quick path first (default on: more nominal commands kept; "
        "--no-quick-path: the search alone; docs/theory.md §8.5)",
    )  # fmt: skip
    p.add_argument(
        "--quick-floor", type=float, default=None, metavar="KAPPA",
        help="the quick path's box floor in [0, 1] (default 0.25; 0: the command's own box; docs/theory.md §8.5)",
    )  # fmt: skip


def add_check_parser(sub: Any, add_robot: Callable[[argparse.ArgumentParser], None]) -> argparse.ArgumentParser:
    """Register the ``check`` subcommand on ``sub`` (the lead's cli.build_parser calls this)."""
    p = sub.add_parser("check", help="certify, before running, that the bounds hold for every plant of a declared set")
    add_robot(p)
    p.add_argument("--scale", nargs=2, type=float, metavar=("LO", "HI"), help="per-link parameter scale range")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--payload", type=float, metavar="KG", help="largest payload mass")
    g.add_argument("--payload-fraction", type=float, metavar="F", help="largest payload, fraction of the moving mass")
    p.add_argument("--payload-joint", metavar="JOINT", help="joint whose body carries the payload (default: last)")
    p.add_argument("--com-box", type=float, metavar="M", help="half-width of the payload's centre box (m)")
    p.add_argument("--pickup", action="store_true", help="the payload may be picked up or dropped during the run")
    p.add_argument("--push", type=float, metavar="NM", help="bound on the external joint torque, every joint")
    p.add_argument("--q-error", type=float, metavar="RAD", help="bound on the position sensor error")
    p.add_argument("--dq-error", type=float, metavar="RAD_S", help="bound on the velocity sensor error")
    p.add_argument("--late", type=float, metavar="S", help="how much later than one period a sample may come (s)")
    p.add_argument(
        "--delay", type=float, metavar="S", help="longest time from a sample to its torque at the motors (s)"
    )
    p.add_argument("--velocity-scale", type=float, default=1.0, help="multiply the velocity bounds (e.g. 0.5)")
    p.add_argument("--check-drift", action="store_true", help="say where Lemma 8 proves the drift (revolute arms)")
    p.add_argument("--period", type=float, default=None, metavar="S", help="control period (default 0.001)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="run to certify (default 5)")
    p.add_argument("--fraction", type=float, default=None, help="sine amplitude, fraction of each half-range")
    p.add_argument("--velocity-fraction", type=float, default=0.5, help="sine peak speed, fraction of the bound")
    p.add_argument("--allow-wider-bounds", action="store_true", help="accept bounds wider than the URDF limits")
    add_quick_path_arguments(p)
    p.add_argument("--json", action="store_true", help="print the certificate as one JSON document (for scripts)")
    p.add_argument(
        "--largest-payload", action="store_true",
        help="also search the largest payload (up to the declared one, or the moving mass) this run certifies with",
    )  # fmt: skip
    p.set_defaults(func=cmd_check)
    return p


def _read_toml(path: Path | None) -> tuple[dict[str, Any], dict[str, Any]]:
    if path is None:
        return {}, {}
    if not Path(path).is_file():
        raise ConfigError(f"configuration file not found: {path}")
    import tomllib

    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from exc
    unc = data.pop("uncertainty", {})
    if not isinstance(unc, dict):
        raise ConfigError(f"{path}: [uncertainty] must be a table")
    return data, unc


def cmd_check(args: argparse.Namespace) -> int:
    from ..config import bounds_for, parse_config, robot_for
    from ..trajectories import SumOfSines
    from .certificate import certify, largest_certified_payload
    from .uncertainty import Uncertainty

    data, unc = _read_toml(args.config)
    for key, value in (("quick_path", args.quick_path), ("quick_floor", args.quick_floor)):
        if value is not None:  # the command line wins, validated with the file's keys
            data[key] = value
    cfg = parse_config(data, str(args.config) if args.config else "command line")
    robot = robot_for(args.urdf, cfg, args.lock, args.armature)
    bounds = bounds_for(robot, cfg)
    if args.velocity_scale != 1.0:
        if not 0 < args.velocity_scale:
            raise ConfigError(f"--velocity-scale must be > 0, got {args.velocity_scale}")
        from ..bounds import JointBounds

        s = args.velocity_scale
        bounds = JointBounds(
            bounds.q_lower, bounds.q_upper, s * bounds.dq_lower, s * bounds.dq_upper, robot.joint_names
        )
    for key, value in (
        ("scale", args.scale),
        ("payload_mass", args.payload),
        ("payload_fraction", args.payload_fraction),
        ("payload_joint", args.payload_joint),
        ("push", args.push),
        ("q_error", args.q_error),
        ("dq_error", args.dq_error),
        ("late", args.late),
        ("delay", args.delay),
    ):
        if value is not None:
            if key in ("payload_mass", "payload_fraction"):
                unc.pop("payload_mass", None)
                unc.pop("payload_fraction", None)
            unc[key] = value
    if args.com_box is not None:
        unc["com_lower"], unc["com_upper"] = [-args.com_box] * 3, [args.com_box] * 3
    if args.pickup:
        unc["pickup"] = True
    u = Uncertainty.from_dict(robot, unc)
    fraction = args.fraction if args.fraction is not None else cfg.fraction
    desired = SumOfSines.within(bounds, fraction=fraction, velocity_fraction=args.velocity_fraction)
    q0, dq0, _ = desired(0.0)
    period = args.period if args.period is not None else cfg.control_period
    duration = args.duration if args.duration is not None else cfg.duration
    cert = certify(
        robot,
        bounds,
        u,
        desired,
        q0,
        dq0,
        period,
        duration=duration,
        allow_wider_bounds=args.allow_wider_bounds,
        check_drift=args.check_drift,
        quick_path=cfg.quick_path,
        quick_floor=cfg.quick_floor,
    )
    found = None
    if args.largest_payload:  # the exit status stays the declared set's
        found = largest_certified_payload(robot, bounds, u, desired, q0, dq0, period, duration=duration,
                                          allow_wider_bounds=args.allow_wider_bounds,
                                          quick_path=cfg.quick_path, quick_floor=cfg.quick_floor)  # fmt: skip
    if args.json:  # one JSON document on stdout, for scripts (the exit status as without it)
        import json

        doc = {"robot": robot.name, "joints": list(robot.joint_names), "control_period": period,
               "duration": duration, "uncertainty": u.as_dict(), **cert.as_dict(robot.joint_names)}  # fmt: skip
        if found is not None:
            doc["largest_payload"] = {"mass": found.payload_mass, "fraction": found.fraction, "upto": found.upto,
                                      "certified": found.certificate.ok}  # fmt: skip
        print(json.dumps(doc, indent=2))
        return 0 if cert.ok else EXIT_NOT_CERTIFIED
    sf = cert.safety_filter  # None when the checks stopped at the bounds
    quick = (
        "" if sf is None
        else f"; the filter's quick path on (floor {sf.quick_floor:g})" if sf.quick
        else "; the filter's search alone (no quick path)"
    )  # fmt: skip
    print(f"{robot.name}: {robot.nv} joints, T = {period:g} s, {duration:g} s run; uncertainty {u.as_dict()}{quick}")
    armature = np.asarray(robot.model.armature, dtype=float)
    if armature.any():  # known, not part of the declared set (docs/theory.md §8.1)
        names = zip(robot.joint_names, armature, strict=True)
        print("rotor inertia (kg m², known): " + ", ".join(f"{n} {a:.3g}" for n, a in names))
    if np.isfinite(cert.holding).all():  # (not computed when the bounds check stopped the checks)
        print(
            "holding bound (N·m): "
            + ", ".join(f"{n} {g:.3g}" for n, g in zip(robot.joint_names, cert.holding, strict=True))
        )
    if cert.design is not None:
        print("braking deceleration b (rad/s²): " + ", ".join(f"{b:.3g}" for b in cert.design.brake))
    print(cert.format())
    if found is not None:
        if found.certificate.ok:
            print(f"largest payload found that certifies this run: {found.payload_mass:.3g} kg ({found.fraction:.1%} "
                  f"of the moving mass; bisection up to {found.upto:.3g} kg, a search: not proved the largest)")  # fmt: skip
        else:
            print("largest payload found that certifies this run: none (not even without a payload; see the findings)")
    return 0 if cert.ok else EXIT_NOT_CERTIFIED


__all__ = ["EXIT_NOT_CERTIFIED", "add_check_parser", "cmd_check"]
