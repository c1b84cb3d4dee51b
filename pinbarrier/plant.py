r"""The simulated true robot: what :func:`pinbarrier.simulate` integrates between control samples.

A plant is anything with the shape of :class:`Plant`: :class:`RigidBodyPlant` (Pinocchio's ABA,
classical RK4) here, or :class:`pinbarrier.mujoco_plant.MujocoPlant` as an independent check.
Laws know nothing of plants and plants nothing of laws.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from .kernels import jit
from .robot import Robot

FloatArray = NDArray[np.float64]


class Plant(Protocol):
    """What :func:`~pinbarrier.simulate` needs of the simulated robot."""

    nv: int
    theta: FloatArray
    effort_limit: FloatArray

    def step(self, q: FloatArray, dq: FloatArray, tau: FloatArray, h: float) -> tuple[FloatArray, FloatArray]:
        """State after holding ``tau`` for ``h`` seconds."""
        ...


# Classical RK4 around the four ABA calls. Row i of ``z`` (4, 3n) holds stage i's (q_i, v_i, a_i):
# the state x_i = z[i, :2n], the slope k_i = z[i, n:]. Same operations, same order as the textbook
# formula: the same bits.


@jit
def rk4_first(z: FloatArray, q: FloatArray, dq: FloatArray, a: FloatArray, c: float) -> None:
    """Row 0 = (q, dq, a); row 1's state x_1 = x_0 + c k_0."""
    n = q.shape[0]
    for j in range(n):
        z[0, j], z[0, n + j], z[0, 2 * n + j] = q[j], dq[j], a[j]
    for j in range(2 * n):
        z[1, j] = z[0, j] + c * z[0, n + j]


@jit
def rk4_stage(z: FloatArray, a: FloatArray, i: int, c: float) -> None:
    """Row i-1's acceleration = a; row i's state x_i = x_0 + c k_{i-1}."""
    n = a.shape[0]
    for j in range(n):
        z[i - 1, 2 * n + j] = a[j]
    for j in range(2 * n):
        z[i, j] = z[0, j] + c * z[i - 1, n + j]


@jit
def rk4_final(z: FloatArray, a: FloatArray, sixth: float, out: FloatArray) -> None:
    """Row 3's acceleration = a; out = x_0 + h/6 (k_0 + 2 k_1 + 2 k_2 + k_3), summed left to right."""
    n = a.shape[0]
    for j in range(n):
        z[3, 2 * n + j] = a[j]
    for j in range(2 * n):
        w = z[0, n + j] + 2.0 * z[1, n + j]
        w = w + 2.0 * z[2, n + j]
        w = w + z[3, n + j]
        out[j] = z[0, j] + sixth * w


class RigidBodyPlant:
    r"""The true robot's forward dynamics (Pinocchio ABA), one classical RK4 step per call:

    .. math::
       k_1 = f(x),\ k_2 = f(x + \tfrac h2 k_1),\ k_3 = f(x + \tfrac h2 k_2),\ k_4 = f(x + h k_3),\quad
       x^+ = x + \tfrac h6 (k_1 + 2k_2 + 2k_3 + k_4),

    with :math:`x = (q, \dot q)`, :math:`f(x) = (\dot q, \mathrm{ABA}(q, \dot q, \tau))`. Between the four
    ABA calls the stage arithmetic runs in small compiled kernels on one reused buffer (numpy's
    per-call cost, not the arithmetic, dominates at this size). The returned arrays are new.
    """

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self.nv = n = robot.nv
        self.theta = robot.theta
        self.effort_limit = robot.effort_limit
        self._z = z = np.zeros((4, 3 * n))  # row i: stage i's (q_i, v_i, a_i)
        self._qi = [z[i, :n] for i in range(4)]
        self._vi = [z[i, n : 2 * n] for i in range(4)]
        x = np.zeros(n)  # compile (or load from numba's cache) the kernels now, not at the first step
        rk4_first(np.zeros_like(z), x, x, x, 0.0)
        rk4_stage(np.zeros_like(z), x, 2, 0.0)
        rk4_final(np.zeros_like(z), x, 0.0, np.empty(2 * n))

    def _fd(self, q: FloatArray, dq: FloatArray, tau: FloatArray) -> FloatArray:
        robot = self.robot
        if robot.nq == robot.nv:  # else continuous joints need the (cos, sin) configuration
            return pin.aba(robot.model, robot.data, q, dq, tau)
        return robot.forward_dynamics(q, dq, tau)

    def step(self, q: FloatArray, dq: FloatArray, tau: FloatArray, h: float) -> tuple[FloatArray, FloatArray]:
        fd, z, qi, vi, n = self._fd, self._z, self._qi, self._vi, self.nv
        q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
        rk4_first(z, q, dq, fd(q, dq, tau), 0.5 * h)  # k_1; x + h/2 k_1
        rk4_stage(z, fd(qi[1], vi[1], tau), 2, 0.5 * h)  # k_2; x + h/2 k_2
        rk4_stage(z, fd(qi[2], vi[2], tau), 3, h)  # k_3; x + h k_3
        x_next = np.empty(2 * n)
        rk4_final(z, fd(qi[3], vi[3], tau), h / 6, x_next)  # k_4; x + h/6 (k_1 + 2k_2 + 2k_3 + k_4)
        return x_next[:n], x_next[n:]


def saturate(tau: FloatArray, limit: FloatArray) -> FloatArray:
    """Effort saturation :math:`\\mathrm{clip}(\\tau, -\\tau_{\\max}, \\tau_{\\max})`."""
    return np.clip(tau, -limit, limit)


__all__ = ["Plant", "RigidBodyPlant", "saturate"]
