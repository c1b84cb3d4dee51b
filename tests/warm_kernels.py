"""Compile (or load) the project's numba kernels once, in one process, before the test suite starts.

``make test`` runs it first. On a fresh checkout every compiled function is built on first use; without this
step the test process and the subprocesses some tests start (the CLI, the examples, the ROS nodes) compile the
same functions at once and write the same cache files (seen once: a function loaded from a half-written cache
raised "NRT_adapt_ndarray_to_python: descr is NULL"). The numbers computed here are thrown away.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

import pinbarrier as pb
from pinbarrier.controllers import CONTROLLERS, make_controller
from pinbarrier.plant import RigidBodyPlant
from pinbarrier.safety import SafetyFilter, Uncertainty, certify, moving_mass


def main() -> None:
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = pb.Robot.load("two_link")
        bounds = pb.JointBounds.from_robot(robot, margin=0.05)
        slow = pb.JointBounds(bounds.q_lower, bounds.q_upper, 0.5 * bounds.dq_lower, 0.5 * bounds.dq_upper,
                              bounds.joint_names)  # fmt: skip
        q, dq = np.array([0.1, -0.3]), np.array([0.2, -0.1])
        for name in CONTROLLERS:  # every law's kernels (their construction warms them up)
            law = make_controller(name, robot, bounds)
            law.step(q, dq, q, dq, np.zeros(2), 1e-3)
        RigidBodyPlant(robot)
        # the safety layer: payload (Lemma 6), a declared timing (the delayed path) and Lemma 8's check
        u = Uncertainty.for_robot(robot, scale=(0.95, 1.05), payload_mass=0.02 * moving_mass(robot), pickup=True,
                                  com_lower=(-0.02,) * 3, com_upper=(0.02,) * 3, q_error=1e-4, dq_error=1e-3,
                                  late=5e-4, delay=5e-4)  # fmt: skip
        f = SafetyFilter(robot, slow, u, 1e-3, check_drift=True)
        prev = False
        for _ in range(3):
            prev = f.step(q, dq, np.zeros(2), successor=prev).certified
        des = pb.SumOfSines.within(slow, 0.5, 0.3)
        q0, dq0, _ = des(0.0)
        certify(robot, slow, Uncertainty.for_robot(robot), des, q0, dq0, 1e-3, duration=0.1)
        pb.track(robot, des, duration=0.05, bounds=slow)  # the simulation's own kernels
    print(f"kernels ready in {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
