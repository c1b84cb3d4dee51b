"""Golden data from tsid itself: ``TaskJointPosVelAccBounds`` acceleration bounds on random cases.

tsid is the anchor's own implementation of Del Prete's intervals (RA-L 2018); ``tests/test_del_prete.py``
checks ``pinbarrier.controllers.del_prete.acc_limits`` against the numbers this script saves. tsid does
not install into the project's Python 3.11 venv (libtsid 1.10.0 ships only a cp314 wheel and an sdist that
does not build), so this script runs in its own Python 3.13 venv and imports nothing of pinbarrier:

    /root/.pyenv/versions/3.13.0/bin/python3.13 -m venv /tmp/venv313
    /tmp/venv313/bin/pip install tsid==1.9.0 numpy "cmeel-urdfdom==4.0.1" "cmeel-tinyxml2==10.0.0"
    /tmp/venv313/bin/python benchmarks/tsid_reference.py            # writes tests/data/tsid_del_prete_cases.npz

(the two cmeel pins: libtsid 1.9.0 links liburdfdom 4.0 and libtinyxml2 10, which pip's default
resolution replaces by newer sonames; this resolves to tsid 1.9.0, libpinocchio 3.9.0, eigenpy 3.12.0, and
a fresh venv made with these commands rewrote the committed file byte for byte in its arrays).

Each case builds a fresh task ``TaskJointPosVelAccBounds("b", robot, dt)`` on pinocchio's 6-joint sample
manipulator (the bounds do not depend on the model, only on its joint count), sets random position, velocity
and acceleration bounds, picks which bounds are imposed (``setImposeBounds``; the viability flag always equals
the position flag, as ``setPositionBounds`` sets them) and calls ``compute(0, q, dq, data)``. States are drawn
inside, on and outside the bounds so that every branch of ``computeAccLimits`` (the extremum inside the step,
the non-viable deltas, the conflict resolution) is reached. A fresh task per case because tsid's
``setTimeStep`` changes ``m_dt`` but not the constants derived from it in the constructor.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    import pinocchio as pin
    import tsid

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", type=int, default=600)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=ROOT / "tests" / "data" / "tsid_del_prete_cases.npz")
    args = ap.parse_args(argv)
    model = pin.buildSampleModelManipulator()
    robot = tsid.RobotWrapper(model, tsid.FIXED_BASE_SYSTEM, False)
    n = robot.na
    rng = np.random.default_rng(args.seed)
    cols: dict[str, list[np.ndarray]] = {k: [] for k in ("q", "dq", "q_min", "q_max", "dq_max", "ddq_max", "lb", "ub")}
    dts, flags = [], []
    for k in range(args.cases):
        dt = float(10 ** rng.uniform(-4, -1.5))
        centre, half = rng.uniform(-2, 2, n), rng.uniform(0.05, 3, n)
        q_min, q_max = centre - half, centre + half
        dq_max = rng.uniform(0.1, 5, n)
        set_acc = rng.random() < 0.9  # otherwise tsid keeps its default m_ddqMax = 1e10
        ddq_max = 10 ** rng.uniform(-0.5, 3.5, n) if set_acc else np.full(n, 1e10)
        kind = k % 4  # inside, near a bound (extremum, viability), on a bound, outside
        u = rng.uniform(-1, 1, n)
        if kind == 0:
            q = centre + 0.95 * half * u
        elif kind == 1:
            q = centre + half * np.sign(u) * (1 - 10 ** rng.uniform(-6, -1, n))
        elif kind == 2:
            q = np.where(u > 0, q_max, q_min)
        else:
            q = centre + half * u * rng.uniform(1, 1.2, n)
        dq = dq_max * rng.uniform(-1.3, 1.3, n)
        if kind == 2:
            dq[rng.random(n) < 0.3] = 0.0
        pos, vel, acc = (bool(rng.random() < p) for p in (0.85, 0.85, 0.85))
        acc = acc and set_acc
        task = tsid.TaskJointPosVelAccBounds("b", robot, dt, False)
        task.setPositionBounds(q_min, q_max)
        task.setVelocityBounds(dq_max)
        if set_acc:
            task.setAccelerationBounds(ddq_max)
        task.setImposeBounds(pos, vel, pos, acc)
        c = task.compute(0.0, q, dq, robot.data())
        for name, v in zip(
            cols, (q, dq, q_min, q_max, dq_max, ddq_max, np.array(c.lowerBound), np.array(c.upperBound)), strict=True
        ):
            cols[name].append(np.array(v, dtype=float))
        dts.append(dt)
        flags.append((pos, vel, acc))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        args.out,
        **{k: np.array(v) for k, v in cols.items()},
        dt=np.array(dts),
        impose=np.array(flags, dtype=bool),
        tsid_version=np.array(tsid.__version__ if hasattr(tsid, "__version__") else _dist_version("tsid")),
        pinocchio_version=np.array(pin.__version__),
        command=np.array(
            f"/tmp/venv313/bin/python benchmarks/tsid_reference.py --cases {args.cases} --seed {args.seed}"
        ),
    )
    print(f"wrote {args.out}: {args.cases} cases x {n} joints")
    return 0


def _dist_version(name: str) -> str:
    from importlib.metadata import version

    return version(name)


if __name__ == "__main__":
    raise SystemExit(main())
