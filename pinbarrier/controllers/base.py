r"""The one abstract base of every tracking law, and the registry that lists them.

Every law here has the same shape (seed eqs. 41 and 43, and Slotine–Li; ``docs/theory.md`` §4):

.. math::
   \tau = Y(q, \dot q, \dot q_r, \ddot q_r)\,\hat\theta + \tau_{fb}, \qquad
   \dot{\hat\theta} = \mathrm{proj}\big(-\Gamma\, Y^T w\big),

where a law defines the reference velocity :math:`\dot q_r`, acceleration :math:`\ddot q_r`,
the feedback :math:`\tau_{fb}` and the adaptation signal :math:`w`. :math:`\Gamma` is the
adaptation *gain* (the seed writes :math:`\Gamma^{-1}` for it).

**A law is one file.** It subclasses :class:`Controller` with a ``name``, builds its per-joint
constants once (:meth:`Controller.parameters`, a table whose columns a ``NamedTuple`` names) and
gives one compiled kernel, :attr:`Controller.terms`, that writes the per-joint terms of one sample
(:mod:`pinbarrier.kernels`). Defining the class registers it: it appears in
:data:`CONTROLLERS`, :func:`~pinbarrier.controllers.make_controller`, ``track(controller=...)``,
the CLI, the campaign and the law-generic tests. The same kernel serves the sampled loop
(:meth:`Controller.step`) and continuous time (:meth:`Controller.compute`); there is no second
copy of a law to keep equal (the tests hold a plain numpy restatement of each, as a check).

A non-finite torque is never returned: it raises :class:`~pinbarrier.errors.NonFiniteError`.
"""

from __future__ import annotations

import abc
import math
from typing import Any, ClassVar, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import kernels
from ..bounds import JointBounds
from ..consistency import adapt_consistent, consistency_of, floors_of
from ..errors import ConfigError, NonFiniteError, ShapeError
from ..kernels import DDQ_R, DQ_R, FB, V_MINUS, V_PLUS, W
from ..robot import Robot
from ..validation import check_dt
from .projection import ParameterBox

FloatArray = NDArray[np.float64]
_F64 = np.dtype(np.float64)

CONTROLLERS: dict[str, type[Controller]] = {}
"""Laws by the name ``track(controller=...)`` accepts; filled by defining a :class:`Controller`."""


class LawTerms(NamedTuple):
    """What a law computes at one instant."""

    Y: FloatArray
    """Regressor (nv, n_theta)."""
    feedback: FloatArray
    """:math:`\\tau_{fb} = \\tau - Y\\hat\\theta - D\\ddot q_r` (nv,), :math:`D` the armature."""
    adapt_signal: FloatArray
    """:math:`w` in :math:`\\dot{\\hat\\theta} = -\\Gamma Y^T w` (nv,)."""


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


class _CompiledAtConstruction(abc.ABCMeta):
    """Runs :meth:`Controller._warm_up` once the law is fully constructed (its subclass included), so
    that numba compiles or loads the kernels then, never at the first sample of a control loop."""

    def __call__(cls, *args: Any, **kwargs: Any) -> Any:
        law = super().__call__(*args, **kwargs)
        law._warm_up()
        return law


class Controller(metaclass=_CompiledAtConstruction):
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
        consistent: after each sampled step, move every body whose estimate left the physically consistent set
            (pseudo-inertia positive semidefinite) back into it, in the adaptation's metric
            (:mod:`pinbarrier.consistency`; default True; its cost is in docs/benchmarks.md, "A physically consistent
            estimate"): then :math:`\\hat M(q)` is a mass matrix at every :math:`q` (docs/theory.md §5.1). A body of
            ``theta0`` that is not a rigid body is kept no less consistent than it started. False: the box alone
            (continuous time, :meth:`compute`, uses the box alone).
    """

    name: ClassVar[str] = "controller"
    terms: ClassVar[Any]
    """The law's compiled per-joint kernel ``terms(q, dq, q_d, dq_d, ddq_d, P, out) -> float``: it
    fills the rows ``V_PLUS, V_MINUS, DDQ_R, FB, W, DQ_R`` of ``out`` (:mod:`pinbarrier.kernels`)
    and returns a number the law's :meth:`_command` may use, NaN where the state is outside the
    law's domain."""

    def __init_subclass__(cls, register: bool = True, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if register and "name" in cls.__dict__:
            if cls.name in CONTROLLERS and CONTROLLERS[cls.name].__qualname__ != cls.__qualname__:
                raise ConfigError(f"two laws are called {cls.name!r}: {CONTROLLERS[cls.name]} and {cls}")
            CONTROLLERS[cls.name] = cls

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
        consistent: bool = True,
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
        given = theta0 is not None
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
        self._theta = theta0.copy()
        self.adapt = adapt
        self.consistency = None
        if consistent:  # warned for a theta0 passed in: the URDF's own inertias were warned about at loading
            names = [str(robot.model.names[j]) for j in range(1, robot.model.njoints)]
            self.consistency = consistency_of(theta0, names, warn=given)
            self._floors = floors_of(self.consistency)
        self.consistency_moves = 0
        """Bodies moved back into the consistent set so far (each body at each sample counts once)."""
        self.consistency_bisections = 0
        """Of those, the moves that took the bisection toward ``theta0`` (the cuts did not lift the body)."""
        self._out = np.zeros((6, n))  # rows V_PLUS, V_MINUS, DDQ_R, FB, W, DQ_R of the terms kernel
        self._rows = tuple(self._out)  # the same rows as views, made once (a view costs a call per sample)
        self._armature = np.array(robot.model.armature, dtype=float)  # D: known rotor inertia, not in Y (§3)
        self._same_q = robot.nq == robot.nv  # else the configuration needs (cos, sin) per continuous joint
        self._dt = math.nan
        self._dt_gamma = np.empty(p)
        self._P = np.zeros((n, 0))  # the law's table: built by _warm_up, once the subclass is constructed

    @property
    def theta_hat(self) -> FloatArray:
        """:math:`\\hat\\theta`, updated in place by :meth:`step`."""
        return self._theta

    @theta_hat.setter
    def theta_hat(self, value: ArrayLike) -> None:
        v = np.array(value, dtype=float)  # a float64 copy: the kernels update it in place
        if v.shape != self._theta.shape:
            raise ShapeError(f"theta_hat must have shape {self._theta.shape}, got {v.shape}")
        self._theta = v

    def reset(self, theta0: ArrayLike | None = None) -> None:
        """Start again from ``theta0`` (default: the constructor's; the consistency step keeps moving bodies back
        toward the constructor's, which it checked)."""
        self.theta_hat = self.theta0 if theta0 is None else theta0

    # ------------------------------------------------------------------ what a law defines
    @abc.abstractmethod
    def parameters(self) -> FloatArray:
        """The law's per-joint constants, the table ``P`` its :attr:`terms` kernel reads (built once)."""

    def _command(self, Y: FloatArray, theta: FloatArray, aux: float, qc: FloatArray) -> tuple[FloatArray, bool]:
        """Torque from the regressor and the terms, :math:`Y\\hat\\theta + D\\ddot q_r + \\tau_{fb}` (a new array;
        :math:`D` the armature), and
        whether it is finite."""
        tau = np.empty(self.robot.nv)
        return tau, kernels.torque(Y, theta, self._rows[FB], self._armature, self._rows[DDQ_R], tau)

    def _learns(self) -> bool:
        """Whether the estimate moves at this sample (after :meth:`_command`)."""
        return self.adapt

    def _describe_outside(self, q: FloatArray, dq: FloatArray) -> str:
        """Why the terms kernel returned NaN (a law with a domain says which joint left it)."""
        return "the state is outside the law's domain"

    # ------------------------------------------------------------------ the per-sample API
    def step(
        self, q: ArrayLike, dq: ArrayLike, q_d: ArrayLike, dq_d: ArrayLike, ddq_d: ArrayLike, dt: float
    ) -> FloatArray:
        """One sample: torque to hold for ``dt``; :math:`\\hat\\theta` advanced by ``dt`` (Euler, clipped)."""
        if not (type(dt) is float and 0.0 < dt < math.inf):
            dt = check_dt(dt, self.name)
        Y, tau = self._torque(self._inputs(q, dq, q_d, dq_d, ddq_d), self._theta)
        if self._learns():
            self._advance(Y, dt)
        return tau

    def compute(
        self,
        q: ArrayLike,
        dq: ArrayLike,
        q_d: ArrayLike,
        dq_d: ArrayLike,
        ddq_d: ArrayLike,
        theta_hat: ArrayLike | None = None,
    ) -> tuple[FloatArray, FloatArray]:
        """Torque and (projected) :math:`\\dot{\\hat\\theta}` for the estimate ``theta_hat`` (continuous time)."""
        th = self._theta if theta_hat is None else np.ascontiguousarray(theta_hat, dtype=float)
        Y, tau = self._torque(self._inputs(q, dq, q_d, dq_d, ddq_d), th)
        rate = np.zeros_like(th)
        if self._learns():
            kernels.adapt_rate(th, Y, self._rows[W], self.gamma, self.box.lower, self.box.upper, rate)
        return tau, rate

    def law(self, q: ArrayLike, dq: ArrayLike, q_d: ArrayLike, dq_d: ArrayLike, ddq_d: ArrayLike) -> LawTerms:
        """Regressor, feedback and adaptation signal at one instant (copies; the estimate is not moved)."""
        Y, tau = self._torque(self._inputs(q, dq, q_d, dq_d, ddq_d), self._theta)
        return LawTerms(Y, tau - Y @ self._theta - self._armature * self._out[DDQ_R], self._out[W].copy())

    def reference(
        self, q: ArrayLike, dq: ArrayLike, q_d: ArrayLike, dq_d: ArrayLike, ddq_d: ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        """:math:`(\\dot q_r, \\ddot q_r)` at one instant."""
        self._evaluate(self._inputs(q, dq, q_d, dq_d, ddq_d), regressor=False)
        return self._out[DQ_R].copy(), self._out[DDQ_R].copy()

    # ------------------------------------------------------------------ machinery
    def _warm_up(self) -> None:
        """Build the parameter table and run every kernel once on a state inside the bounds (the
        estimate, the law's own state and its results are left as they were)."""
        self._P = self.parameters()
        pos, vel = self.bounds.position, self.bounds.velocity
        q, dq = np.array(pos.center, dtype=float), np.array(vel.center, dtype=float)
        state = self.__dict__.copy()
        try:
            Y, qc = self._evaluate((q, dq, q, dq, np.zeros_like(q)))
            self._command(Y, self._theta.copy(), self._aux, qc)
            lo, up, theta = self.box.lower, self.box.upper, self._theta.copy()
            zero = np.zeros_like(theta)
            if self.consistency is None:  # the call _advance makes
                kernels.adapt(theta, Y, self._rows[W], zero, lo, up)
            else:
                adapt_consistent(
                    theta, Y, self._rows[W], zero, lo, up, self.gamma, self.consistency.theta0, self._floors
                )
            kernels.adapt_rate(theta, Y, self._rows[W], self.gamma, lo, up, np.empty_like(theta))
        finally:
            self.__dict__.update({k: v for k, v in state.items() if k != "_P"})

    def _torque(self, x: tuple[FloatArray, ...], theta: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The regressor and the (finite) torque at the checked inputs ``x`` for the estimate ``theta``."""
        Y, qc = self._evaluate(x)
        tau, finite = self._command(Y, theta, self._aux, qc)
        if not finite:
            self._raise_nonfinite_torque(tau, x)
        return Y, tau

    def _evaluate(self, x: tuple[FloatArray, ...], regressor: bool = True) -> tuple[FloatArray, FloatArray]:
        """Run the terms kernel on the checked inputs ``x``; the regressor and the configuration."""
        q, dq = x[0], x[1]
        self._x = x  # the inputs of this evaluation, for a law whose command needs the state
        aux = self.terms(*x, self._P, self._out)
        if aux != aux:  # NaN: outside the law's domain, or a non-finite input reached a kernel test
            self._raise_if_nonfinite(x)
            raise NonFiniteError(f"{self.name}: {self._describe_outside(q, dq)}")
        self._aux = aux
        qc = q if self._same_q else self.robot.configuration(q)
        if not regressor:
            return self._out, qc
        return self._regressor(x, qc), qc

    def _regressor(self, x: tuple[FloatArray, ...], qc: FloatArray) -> FloatArray:
        """The Slotine–Li regressor at the inputs ``x`` (configuration ``qc``) from the terms kernel's rows."""
        rows = self._rows
        return self.robot.split_regressor(qc, rows[V_PLUS], rows[V_MINUS], rows[DDQ_R])

    def _advance(self, Y: FloatArray, dt: float) -> None:
        """Sampled update: one Euler step of ``dt``, clipped to the box (in place)."""
        if dt != self._dt:
            np.multiply(dt, self.gamma, out=self._dt_gamma)
            self._dt = dt
        if self.consistency is None:
            kernels.adapt(self._theta, Y, self._rows[W], self._dt_gamma, self.box.lower, self.box.upper)
            return
        moved, bisected = adapt_consistent(
            self._theta, Y, self._rows[W], self._dt_gamma, self.box.lower, self.box.upper, self.gamma,
            self.consistency.theta0, self._floors,
        )  # fmt: skip
        self.consistency_moves += moved
        self.consistency_bisections += bisected

    def _inputs(self, *arrays: ArrayLike) -> tuple[FloatArray, ...]:
        """The five state/desired vectors as float64 arrays of shape (nv,). Plain float64 arrays pass
        as they are (their finiteness is checked through the torque they give); anything else is
        converted and checked here."""
        n = self.robot.nv
        shape = (n,)
        for a in arrays:
            if type(a) is not np.ndarray or a.shape != shape or a.dtype != _F64:
                break
        else:
            return arrays  # type: ignore[return-value]
        out = []
        for name, a in zip(("q", "dq", "q_d", "dq_d", "ddq_d"), arrays, strict=True):
            try:
                v = np.ascontiguousarray(a, dtype=float)
            except (TypeError, ValueError) as exc:
                raise ShapeError(f"{self.name}: {name} must be {n} numbers, got {a!r}") from exc
            if v.shape != (n,):
                raise ShapeError(f"{name} must have shape ({n},), got {v.shape}")
            out.append(v)
        self._raise_if_nonfinite(tuple(out))
        return tuple(out)

    def _raise_if_nonfinite(self, x: tuple[FloatArray, ...]) -> None:
        for name, v in zip(("q", "dq", "q_d", "dq_d", "ddq_d"), x, strict=True):
            if not np.isfinite(v).all():
                i = int(np.flatnonzero(~np.isfinite(v))[0])
                raise NonFiniteError(f"{self.name}: input {name} is {v[i]} at joint {self.robot.joint_names[i]!r}")

    def _raise_nonfinite_torque(self, tau: FloatArray, x: tuple[FloatArray, ...]) -> None:
        self._raise_if_nonfinite(x)  # a non-finite input is the likelier cause: name it
        i = int(np.flatnonzero(~np.isfinite(tau))[0])
        raise NonFiniteError(
            f"{self.name}: torque at joint {self.robot.joint_names[i]!r} is {tau[i]} "
            f"(q = {x[0][i]:.6g}, dq = {x[1][i]:.6g}); the law left its domain"
        )
