r"""Trial design of the randomized safety campaign: seeded trials, the true plant, feasibility.

A trial is drawn from ``numpy.random.default_rng((seed, robot_id, index))``, so trial ``i`` of a
robot is the same however the campaign is split over workers or machines.

Desired trajectory (per joint, :class:`WarpedSine`): :math:`q_d = c + sA\sin(\omega\tau(t) + \varphi)` with a
time warp :math:`\tau` whose rate :math:`\dot\tau` rises from 0 to 1 by a quintic smooth step over
the first ``ramp`` seconds, so the desired starts at rest and never exceeds its peak speed
:math:`A\omega`. Per joint of range :math:`R`: the side :math:`s = \pm1` it approaches; its closest
approach :math:`\varepsilon = (1-f)R/2` to that bound, :math:`f \sim U(0.90, 0.98)` (it reaches
90–98 % of the range); the time of that approach :math:`t_p \sim U(\text{ramp} + 1, D - 0.2)`;
the peak speed :math:`A\omega = v_f\,\dot q_{\max}`, :math:`v_f \sim U(0.6, 0.9)`; and
:math:`A = \min\big(U(0.6, 1)(R/2 - \varepsilon),\ \tfrac{2}{\pi}v_f\dot q_{\max}(\tau(t_p) - \text{ramp}/2)\big)`,
so that the swing into the bound starts at full speed after the ramp (a quarter period fits) and
the far extreme also stays :math:`\varepsilon` inside. The phase puts the closest approach at
:math:`t_p`. Start: at rest, :math:`q_0 = q_d(0) + U(-o, o)R` (``offset``, 3 %), kept 0.5 % of the
range inside.

True plant: every link's 10 inertial parameters scaled by :math:`1 + U(-0.3, 0.3)` (a physically
consistent body), plus a payload :math:`U(0, 3)` kg at a random point up to 0.1 m from the last
joint's origin; the controller starts from the nominal URDF parameters. Half the trials add
encoder noise (std :math:`U(0, 10^{-4})` rad on :math:`q`, 10× that on :math:`\dot q`).

Feasibility (judged on the *true* plant, independent of any law): the inverse-dynamics torque
:math:`M\ddot q_d + C\dot q_d + g` of the desired trajectory must stay within 90 % of every effort
limit. A draw that fails is redrawn from the same generator (up to ``max_draws`` times; the spec
records ``draws``); a trial still infeasible is reported as such, never counted as a success.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from ..assets import EXAMPLE_ARMS
from ..bounds import JointBounds
from ..errors import ConfigError
from ..robot import Robot

FloatArray = NDArray[np.float64]

ROBOTS = ("two_link", "ur5", "panda")
_ROBOT_ID = {name: i for i, name in enumerate(ROBOTS + tuple(sorted(set(EXAMPLE_ARMS) - set(ROBOTS))))}
"""Robot index in each trial's seed; the issue's three come first, so their trials never change."""


class WarpedSine:
    r""":math:`q_d = c + sA\sin(\omega\tau(t) + \varphi)` per joint with the start-at-rest time warp :math:`\tau`."""

    def __init__(
        self, center: FloatArray, amplitude: FloatArray, omega: FloatArray, phase: FloatArray, ramp: float
    ) -> None:
        self.center, self.amplitude = np.asarray(center, float), np.asarray(amplitude, float)
        self.omega, self.phase = np.asarray(omega, float), np.asarray(phase, float)
        if ramp <= 0:
            raise ConfigError(f"ramp must be > 0, got {ramp}")
        self.ramp = float(ramp)
        self.nv = self.center.shape[0]

    def warp(self, t: float) -> tuple[float, float, float]:
        r""":math:`(\tau, \dot\tau, \ddot\tau)`: :math:`\dot\tau` is the quintic smooth step over ``ramp``."""
        return self.warp_of(t, self.ramp)

    @staticmethod
    def warp_of(t: float, R: float) -> tuple[float, float, float]:
        """:meth:`warp` for a ramp of ``R`` seconds."""
        if t >= R:
            return t - 0.5 * R, 1.0, 0.0  # ∫_0^R of the smooth step is R/2 (it is antisymmetric about R/2)
        x = t / R
        h = 10 * x**3 - 15 * x**4 + 6 * x**5
        dh = (30 * x**2 - 60 * x**3 + 30 * x**4) / R
        tau = R * (2.5 * x**4 - 3 * x**5 + x**6)
        return tau, h, dh

    def __call__(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        tau, dtau, ddtau = self.warp(t)
        arg = self.omega * tau + self.phase
        s, c = np.sin(arg), np.cos(arg)
        A, w = self.amplitude, self.omega
        q = self.center + A * s
        dq = A * w * c * dtau
        ddq = -A * w**2 * s * dtau**2 + A * w * c * ddtau
        return q, dq, ddq


@dataclass(frozen=True)
class TrialSpec:
    """Everything that defines one trial (law-independent)."""

    robot: str
    index: int
    seed: int
    duration: float
    center: list[float]
    amplitude: list[float]
    omega: list[float]
    phase: list[float]
    ramp: float
    q0: list[float]
    link_scale: list[float]
    payload: float
    payload_com: list[float]
    noise: float
    feasible: bool
    draws: int = 1
    infeasible_reason: str = ""
    peak_desired_torque_ratio: list[float] = field(default_factory=list)

    def desired(self) -> WarpedSine:
        return WarpedSine(
            np.array(self.center), np.array(self.amplitude), np.array(self.omega), np.array(self.phase), self.ramp
        )


_ROBOT_CACHE: dict[str, Robot] = {}


def load_robot(name: str) -> Robot:
    """The campaign's robots, cached per process: ``"two_link"`` (bundled), ``"ur5"``, ``"panda"``
    (the issue's three), or any other arm of :data:`pinbarrier.assets.EXAMPLE_ARMS`."""
    if name not in _ROBOT_CACHE:
        if name != "two_link" and name not in EXAMPLE_ARMS:
            raise ConfigError(f"unknown campaign robot {name!r}; choose two_link or one of {sorted(EXAMPLE_ARMS)}")
        _ROBOT_CACHE[name] = Robot.load(name)
    return _ROBOT_CACHE[name]


def campaign_bounds(name: str, robot: Robot) -> JointBounds:
    """The bounds a trial keeps: the seed's eq. (49) for the 2-link arm, the URDF limits for the others."""
    if name == "two_link":
        from .. import seed

        return seed.bounds(robot.joint_names)
    return JointBounds.from_robot(robot)


def true_plant(spec: TrialSpec) -> Robot:
    """The trial's true robot: scaled links plus payload."""
    robot = load_robot(spec.robot)
    theta = robot.theta * np.repeat(np.array(spec.link_scale), 10)
    return robot.with_parameters(theta).with_payload(spec.payload, spec.payload_com)


def make_trial(
    robot_name: str,
    index: int,
    *,
    seed: int = 0,
    duration: float = 4.0,
    offset: float = 0.03,
    ramp: float = 1.0,
    max_payload: float = 3.0,
    link_error: float = 0.3,
    max_draws: int = 20,
) -> TrialSpec:
    """Trial ``index`` of ``robot_name``, drawn from its own seeded generator (see the module docstring)."""
    if robot_name not in _ROBOT_ID:
        raise ConfigError(f"unknown campaign robot {robot_name!r}; choose one of {list(_ROBOT_ID)}")
    if not duration > ramp + 0.5:
        raise ConfigError(f"duration {duration} must exceed ramp {ramp} by at least 0.5 s")
    robot = load_robot(robot_name)
    bounds = campaign_bounds(robot_name, robot)
    unbounded = ~(np.isfinite(bounds.q_lower) & np.isfinite(bounds.q_upper))
    if unbounded.any():
        joint = robot.joint_names[int(np.flatnonzero(unbounded)[0])]
        raise ConfigError(
            f"campaign trials reach 90-98 % of each joint's range; joint {joint!r} of {robot_name} has no finite "
            "range (continuous joint): choose an arm with position limits on every joint"
        )
    rng = np.random.default_rng((int(seed), _ROBOT_ID[robot_name], int(index)))
    spec = None
    for draw in range(1, max_draws + 1):
        spec = _draw(rng, robot_name, index, seed, duration, offset, ramp, max_payload, link_error, draw)
        if spec.feasible:
            break
    assert spec is not None
    return spec


def _draw(
    rng: np.random.Generator,
    robot_name: str,
    index: int,
    seed: int,
    duration: float,
    offset: float,
    ramp: float,
    max_payload: float,
    link_error: float,
    draw: int,
) -> TrialSpec:
    robot = load_robot(robot_name)
    b = campaign_bounds(robot_name, robot)
    n = robot.nv
    lo, up = b.q_lower, b.q_upper
    R = up - lo
    vmax = np.minimum(-b.dq_lower, b.dq_upper)
    side = rng.choice([-1.0, 1.0], size=n)
    f = rng.uniform(0.90, 0.98, size=n)
    eps = (1.0 - f) * R / 2
    vf = rng.uniform(0.6, 0.9, size=n)
    t_peak = rng.uniform(min(ramp + 1.0, duration - 0.2), duration - 0.2, size=n)
    tau_peak = np.array([WarpedSine.warp_of(float(t), ramp)[0] for t in t_peak])
    # the swing toward the bound starts at full speed after the ramp: a quarter period
    # pi/(2 omega) = pi A/(2 v) fits between tau = ramp/2 (end of the ramp) and the closest approach
    A_fit = 2.0 / np.pi * vf * vmax * (tau_peak - 0.5 * ramp)
    A = np.minimum(rng.uniform(0.6, 1.0, size=n) * (R / 2 - eps), A_fit)
    omega = vf * vmax / A
    center = np.where(side > 0, up - eps - A, lo + eps + A)
    phase = np.pi / 2 - omega * tau_peak
    desired = WarpedSine(center, side * A, omega, phase, ramp)
    q_start = desired(0.0)[0]
    q0 = np.clip(q_start + rng.uniform(-offset, offset, size=n) * R, lo + 0.005 * R, up - 0.005 * R)
    scale = 1.0 + rng.uniform(-link_error, link_error, size=n)
    payload = float(rng.uniform(0.0, max_payload))
    direction = rng.normal(size=3)
    com = direction / np.linalg.norm(direction) * rng.uniform(0.0, 0.1)
    noise = float(rng.uniform(0.0, 1e-4)) if rng.random() < 0.5 else 0.0
    spec = TrialSpec(
        robot=robot_name,
        index=int(index),
        seed=int(seed),
        duration=float(duration),
        center=center.tolist(),
        amplitude=(side * A).tolist(),
        omega=omega.tolist(),
        phase=phase.tolist(),
        ramp=float(ramp),
        q0=q0.tolist(),
        link_scale=scale.tolist(),
        payload=payload,
        payload_com=com.tolist(),
        noise=noise,
        feasible=True,
        draws=draw,
    )
    feasible, reason, ratio = check_feasible(spec)
    return replace(spec, feasible=feasible, infeasible_reason=reason, peak_desired_torque_ratio=ratio)


def check_feasible(spec: TrialSpec, fraction: float = 0.9, step: float = 0.01) -> tuple[bool, str, list[float]]:
    """Whether the true plant can follow the desired trajectory within ``fraction`` of its effort limits."""
    plant = true_plant(spec)
    desired = spec.desired()
    limit = plant.effort_limit
    worst = np.zeros(plant.nv)
    for t in np.arange(0.0, spec.duration, step):
        q, dq, ddq = desired(float(t))
        worst = np.maximum(worst, np.abs(plant.inverse_dynamics(q, dq, ddq)) / limit)
    bad = worst > fraction
    if bad.any():
        j = int(np.argmax(worst))
        return False, f"desired needs {worst[j]:.2f} of joint {plant.joint_names[j]!r}'s effort limit", worst.tolist()
    return True, "", worst.tolist()
