"""Shared fixtures: robots are loaded once per session (URDF parsing dominates small tests)."""

from __future__ import annotations

import functools
import os
import shutil
from pathlib import Path


def _own_kernel_cache(worker: str) -> None:
    """Give this pytest-xdist worker (and the processes its tests start) a copy of the kernel cache that
    tests/warm_kernels.py filled. Two processes that compile new signatures of one function into one cache can
    leave its index naming the other's data file (numba numbers the data files before writing them): each worker
    writes its own copy instead. The current version's folder is the newest: every import of pinbarrier touches
    it, the controller's (which imported this file first) last."""
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    shared = base / "pinbarrier" / "numba"
    mine = base / "pinbarrier-test-workers" / worker
    shutil.rmtree(mine, ignore_errors=True)
    folders = [p for p in shared.iterdir() if p.is_dir()] if shared.is_dir() else []
    if folders:
        newest = max(folders, key=lambda p: p.stat().st_mtime)
        shutil.copytree(newest, mine / "pinbarrier" / "numba" / newest.name)
    (mine / "pinbarrier" / "numba").mkdir(parents=True, exist_ok=True)
    os.environ["XDG_CACHE_HOME"] = str(mine)  # read when pinbarrier.kernels is imported, just below


if os.environ.get("PYTEST_XDIST_WORKER"):
    for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # a core per worker, not a pool each
        os.environ.setdefault(_var, "1")
    if not os.environ.get("NUMBA_CACHE_DIR"):
        _own_kernel_cache(os.environ["PYTEST_XDIST_WORKER"])

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import pinbarrier as pb  # noqa: E402

# Serial arms of example-robot-data that the library names (pinbarrier.assets.EXAMPLE_ARMS).
EXAMPLE_ARMS = tuple(pb.assets.EXAMPLE_ARMS)

# More serial arms found in example-robot-data's robots/ folder ("any arm means any"): relative
# path and joints to lock. Each is a fixed-base chain of 1-DoF joints once loaded by Pinocchio.
EXTRA_ARMS: dict[str, tuple[str, tuple[str, ...]]] = {
    "ur5_joint_limited": ("ur_description/urdf/ur5_joint_limited_robot.urdf", ()),
    "ur3_gripper": ("ur_description/urdf/ur3_gripper.urdf", ()),
    "double_pendulum_continuous": ("double_pendulum_description/urdf/double_pendulum_continuous.urdf", ()),
    "double_pendulum_simple": ("double_pendulum_description/urdf/double_pendulum_simple.urdf", ()),
    "asr_twodof": ("asr_twodof_description/urdf/TwoDofs.urdf", ()),
    "finger_edu": ("finger_edu_description/robots/finger_edu.urdf", ()),
    "talos_left_arm": ("talos_data/robots/talos_left_arm.urdf", ()),
    "panda_collision": (
        "panda_description/urdf/panda_collision.urdf",
        ("panda_finger_joint1", "panda_finger_joint2"),
    ),
}


@functools.cache
def load_robot(name: str) -> pb.Robot:
    """A robot by short name: ``two_link`` (bundled), an EXAMPLE_ARMS name, or an EXTRA_ARMS name.

    Cached: tests must not mutate the returned model (use ``robot.copy()`` / ``with_parameters``).
    """
    if name in EXTRA_ARMS:
        rel, locked = EXTRA_ARMS[name]
        return pb.Robot.load(pb.example_robot_data_dir() / rel, locked)
    return pb.Robot.load(name)


def random_state(robot: pb.Robot, rng: np.random.Generator, speed: float = 2.0) -> tuple[np.ndarray, ...]:
    """A random ``(q, dq, dq_r, ddq_r)`` with q inside the URDF range (±π where unbounded)."""
    lo = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    up = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    q = rng.uniform(lo, up)
    return q, *(speed * rng.standard_normal(robot.nv) for _ in range(3))


@pytest.fixture(scope="session")
def two_link() -> pb.Robot:
    return load_robot("two_link")


@pytest.fixture(scope="session")
def panda() -> pb.Robot:
    return load_robot("panda")


@pytest.fixture(scope="session")
def ur5() -> pb.Robot:
    return load_robot("ur5")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240607)


@pytest.fixture(scope="session")
def two_link_urdf() -> Path:
    return pb.bundled_urdf("two_link")


class Reckless:
    """A nominal 'law' that drives every joint toward a bound at full effort, switching direction every 0.15 s."""

    def __init__(self, r: pb.Robot) -> None:
        self.r, self.theta_hat, self.t = r, r.theta, 0.0

    def step(self, q, dq, q_d, dq_d, ddq_d, dt):  # type: ignore[no-untyped-def]
        self.t += dt
        sign = 1.0 if int(self.t / 0.15) % 2 == 0 else -1.0
        return np.clip(
            self.r.inverse_dynamics(q, dq, sign * 1e3 * np.ones(self.r.nv)), -self.r.effort_limit, self.r.effort_limit
        )
