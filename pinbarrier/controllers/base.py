r"""Abstract adaptive tracking law.

Every law here has the same shape (seed eqs. 41 and 43, and Slotine–Li):

.. math::
   \tau = Y(q, \dot q, \dot q_r, \ddot q_r)\,\hat\theta + \tau_{fb}, \qquad
   \dot{\hat\theta} = \mathrm{proj}\big(-\Gamma\, Y^T \sigma\big),

where a subclass defines the reference velocity :math:`\dot q_r`, acceleration
:math:`\ddot q_r`, the feedback :math:`\tau_{fb}` and the adaptation signal :math:`\sigma`
(:meth:`Controller.law`). :math:`\Gamma` is the adaptation *gain* (the seed writes
:math:`\Gamma^{-1}` for it). A law is a per-sample object, usable in any loop::

    tau = controller.step(q, dq, q_d, dq_d, ddq_d, dt)   # torque for the next period, estimate updated

:meth:`Controller.compute` is the pure form (torque and :math:`\dot{\hat\theta}` for a given
estimate) used by the continuous-time simulation. A non-finite torque is never returned: it raises
:class:`~pinbarrier.errors.NonFiniteError`.
"""

from __future__ import annotations

import abc
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..bounds import JointBounds
from ..errors import ConfigError, NonFiniteError, ShapeError
from ..robot import Robot
from ..validation import check_dt
from .projection import ParameterBox

if TYPE_CHECKING:
    from ..fast import FastController

FloatArray = NDArray[np.float64]


class LawTerms(NamedTuple):
    """What a law computes at one instant."""

    Y: FloatArray
    """Regressor (nv, n_theta)."""
    feedback: FloatArray
    """:math:`\\tau_{fb}` (nv,)."""
    adapt_signal: FloatArray
    """:math:`\\sigma` in :math:`\\dot{\\hat\\theta} = -\\Gamma Y^T \\sigma` (nv,)."""


def _gain_vector(value: ArrayLike, n: int, what: str) -> FloatArray:
    """A positive gain given as a scalar or per-component vector, as a vector of length ``n``."""
    v = np.asarray(value, dtype=float)
    if v.ndim == 0:
        v = np.full(n, float(v))
    elif v.ndim == 2 and v.shape == (n, n) and np.allclose(v, np.diag(np.diag(v))):
        v = np.diag(v).copy()
    if v.shape != (n,):
        raise ConfigError(f"{what} must be a scalar, a vector of length {n} or a diagonal matrix, got shape {v.shape}")
    if not np.isfinite(v).all() or (v <= 0).any():
        raise ConfigError(f"{what} must be finite and > 0, got {v}")
    return v


def normalized_adaptation_gain(robot: Robot, bounds: JointBounds, rate: float = 5.0, samples: int = 24) -> FloatArray:
    r"""Per-parameter :math:`\Gamma` that gives every identifiable parameter the same share of ``rate``.

    The estimation error enters the closed loop as :math:`M\dot s = \dots + Y\tilde\theta`,
    :math:`\dot{\tilde\theta} = -\Gamma Y^T s`, an oscillator of squared frequency
    :math:`\lambda(M^{-1}Y\Gamma Y^T) \approx \sum_k \Gamma_k c_k` with
    :math:`c_k = \overline{\|M^{-1/2}Y_{:,k}\|^2}` averaged over ``samples`` seeded states inside
    ``bounds``. :math:`\Gamma_k = \omega_a^2/(p\,c_k)` (over the :math:`p` columns that move the
    arm) makes that frequency :math:`\approx\omega_a` on any arm; a scalar :math:`\Gamma` instead
    is far too fast for parameters of 1e-4 and too slow for masses of 10 kg. Columns that never
    move the arm get the smallest gain (they do not change the torque).
    """
    if not (np.isfinite(rate) and rate > 0):
        raise ConfigError(f"adaptation_rate must be finite and > 0, got {rate}")
    rng = np.random.default_rng(0)  # fixed: a law must not depend on a global seed
    pos_lo = np.where(np.isfinite(bounds.q_lower), bounds.q_lower, -np.pi)
    pos_up = np.where(np.isfinite(bounds.q_upper), bounds.q_upper, np.pi)
    v = np.minimum(np.minimum(-bounds.dq_lower, bounds.dq_upper), 2.0)
    c = np.zeros(robot.n_parameters)
    for _ in range(samples):
        q = rng.uniform(pos_lo, pos_up)
        Y = robot.regressor(q, 0.5 * rng.uniform(-v, v), 0.5 * rng.uniform(-v, v), rng.uniform(-2.0, 2.0, robot.nv))
        L = np.linalg.cholesky(robot.inverse_mass_matrix(q))
        c += ((L.T @ Y) ** 2).sum(axis=0)
    c /= samples
    active = c > 1e-12 * c.max()
    gamma = np.where(active, rate**2 / max(int(active.sum()), 1) / np.where(active, c, 1.0), 0.0)
    gamma[~active] = gamma[active].min() if active.any() else 1.0
    return gamma


class Controller(abc.ABC):
    """Adaptive tracking law on a :class:`~pinbarrier.robot.Robot` model.

    Args:
        robot: the controller's model (its nominal parameters are the default estimate).
        bounds: joint bounds; default the URDF limits.
        kd: feedback gain (scalar or per joint); the seed's :math:`\\beta`. Default: per joint,
            ``bandwidth`` times the joint's effective inertia :math:`1/\\sum_i |(M^{-1})_{ji}|` at the
            middle of the range, so that one number suits a 2-link arm and a Panda's wrist alike.
        bandwidth: the default ``kd``'s rate, in 1/s.
        lam: :math:`\\Lambda` (scalar or per joint), in 1/s.
        gamma: adaptation gain :math:`\\Gamma` (scalar, per parameter, or diagonal matrix). Default:
            :func:`normalized_adaptation_gain` at ``adaptation_rate``, one gain per parameter, so that
            light wrist links (inertias of 1e-4 kg m²) and heavy shoulders adapt at the same pace.
        adaptation_rate: :math:`\\omega_a` of the default ``gamma``, in 1/s.
        theta0: initial estimate :math:`\\hat\\theta(0)`; default ``robot.theta``.
        box: projection box; default ``ParameterBox.around(theta0)``.
        adapt: False freezes :math:`\\hat\\theta` (pure computed-torque-like law).
    """

    name: str = "controller"

    def __init__(
        self,
        robot: Robot,
        bounds: JointBounds | None = None,
        *,
        kd: ArrayLike | None = None,
        bandwidth: float = 20.0,
        lam: ArrayLike = 2.0,
        gamma: ArrayLike | None = None,
        adaptation_rate: float = 5.0,
        theta0: ArrayLike | None = None,
        box: ParameterBox | None = None,
        adapt: bool = True,
    ) -> None:
        self.robot = robot
        n, p = robot.nv, robot.n_parameters
        self.bounds = bounds if bounds is not None else JointBounds.from_robot(robot)
        if self.bounds.nv != n:
            raise ShapeError(f"bounds are for {self.bounds.nv} joints, the robot has {n}")
        if kd is None:
            if not (np.isfinite(bandwidth) and bandwidth > 0):
                raise ConfigError(f"bandwidth must be finite and > 0, got {bandwidth}")
            kd = bandwidth / np.abs(robot.inverse_mass_matrix(robot.neutral())).sum(axis=1)
        self.kd = _gain_vector(kd, n, "kd")
        self.lam = _gain_vector(lam, n, "lam")
        if gamma is None:
            gamma = normalized_adaptation_gain(robot, self.bounds, adaptation_rate)
        self.gamma = _gain_vector(gamma, p, "gamma")
        theta0 = robot.theta if theta0 is None else np.asarray(theta0, dtype=float)
        if theta0.shape != (p,):
            raise ShapeError(f"theta0 must have shape ({p},), got {theta0.shape}")
        if not np.isfinite(theta0).all():
            i = int(np.flatnonzero(~np.isfinite(theta0))[0])
            raise NonFiniteError(f"theta0 is {theta0[i]} at parameter {i} ({robot.parameter_names[i]})")
        self.box = box if box is not None else ParameterBox.around(theta0)
        if self.box.lower.shape != (p,):
            raise ShapeError(f"parameter box must have shape ({p},), got {self.box.lower.shape}")
        if not self.box.contains(theta0):
            raise ConfigError("theta0 lies outside the projection box; widen the box or move theta0")
        self.theta0 = theta0.copy()
        self.theta_hat = theta0.copy()
        self.adapt = adapt

    def reset(self, theta0: ArrayLike | None = None) -> None:
        """Start again from ``theta0`` (default: the constructor's)."""
        self.theta_hat = (self.theta0 if theta0 is None else np.asarray(theta0, dtype=float)).copy()

    def fast(self) -> Controller | FastController:
        """The allocation-light per-sample path of this law (:mod:`pinbarrier.fast`), sharing its
        estimate; ``self`` if the law has none. Same ``step`` signature and numbers."""
        from ..fast import fast_controller  # the fast module builds on this one

        return fast_controller(self) or self

    @abc.abstractmethod
    def law(self, q: FloatArray, dq: FloatArray, q_d: FloatArray, dq_d: FloatArray, ddq_d: FloatArray) -> LawTerms:
        """Regressor, feedback and adaptation signal at one instant."""

    def compute(
        self,
        q: ArrayLike,
        dq: ArrayLike,
        q_d: ArrayLike,
        dq_d: ArrayLike,
        ddq_d: ArrayLike,
        theta_hat: ArrayLike | None = None,
    ) -> tuple[FloatArray, FloatArray]:
        """Torque and (projected) :math:`\\dot{\\hat\\theta}` for the estimate ``theta_hat``."""
        th = self.theta_hat if theta_hat is None else np.asarray(theta_hat, dtype=float)
        terms = self.law(*self._inputs(q, dq, q_d, dq_d, ddq_d))
        tau = terms.Y @ th + terms.feedback
        self._check_torque(tau, q, dq)
        if not self.adapt:
            return tau, np.zeros_like(th)
        return tau, self._theta_rate(terms, th)

    def step(
        self, q: ArrayLike, dq: ArrayLike, q_d: ArrayLike, dq_d: ArrayLike, ddq_d: ArrayLike, dt: float
    ) -> FloatArray:
        """One sample: torque to hold for ``dt``; :math:`\\hat\\theta` advanced by ``dt`` (Euler, clipped)."""
        check_dt(dt, self.name)
        terms = self.law(*self._inputs(q, dq, q_d, dq_d, ddq_d))
        tau = terms.Y @ self.theta_hat + terms.feedback
        self._check_torque(tau, q, dq)
        if self.adapt:
            self._advance_theta(terms, dt)
        return tau

    def _theta_rate(self, terms: LawTerms, theta: FloatArray) -> FloatArray:
        """Continuous-time update :math:`\\mathrm{proj}(-\\Gamma Y^T\\sigma)` at ``theta``."""
        return self.box.project_rate(theta, -self.gamma * (terms.Y.T @ terms.adapt_signal))

    def _advance_theta(self, terms: LawTerms, dt: float) -> None:
        """Sampled update: one Euler step of ``dt``, clipped to the box (in place)."""
        check_dt(dt, self.name)  # again here: a law that overrides step() (BarrierLaw) comes through this
        self.theta_hat -= dt * self.gamma * (terms.Y.T @ terms.adapt_signal)
        self.box.clip(self.theta_hat)

    def _inputs(self, *arrays: ArrayLike) -> tuple[FloatArray, ...]:
        n = self.robot.nv
        out = []
        for name, a in zip(("q", "dq", "q_d", "dq_d", "ddq_d"), arrays, strict=True):
            v = np.asarray(a, dtype=float)
            if v.shape != (n,):
                raise ShapeError(f"{name} must have shape ({n},), got {v.shape}")
            if not np.isfinite(v).all():
                i = int(np.flatnonzero(~np.isfinite(v))[0])
                raise NonFiniteError(f"{self.name}: input {name} is {v[i]} at joint {self.robot.joint_names[i]!r}")
            out.append(v)
        return tuple(out)

    def _check_torque(self, tau: FloatArray, q: ArrayLike, dq: ArrayLike) -> None:
        if not np.isfinite(tau).all():
            i = int(np.flatnonzero(~np.isfinite(tau))[0])
            raise NonFiniteError(
                f"{self.name}: torque at joint {self.robot.joint_names[i]!r} is {tau[i]} "
                f"(q = {np.asarray(q)[i]:.6g}, dq = {np.asarray(dq)[i]:.6g}); the law left its domain"
            )
