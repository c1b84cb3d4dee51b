r"""The seed chapter's simulation scenario (Section 5), as data, and the choices it leaves open.

The 2-link arm is the bundled ``urdf/two_link.urdf``; the desired trajectory is eq. (48)
(:class:`~pinbarrier.trajectories.SeedTrajectory`), the bounds are eq. (49) and the gains
β = 14, Λ = diag(2.01, 2.01), Γ = diag(30, 30). Everything the seed does not give is a named
option here, so the reproduction (``examples/two_link.py``) and the sensitivity grid
(``examples/seed_sensitivity.py``) pick from the same list; ``docs/reproduction.md`` justifies
the defaults.

Parameters. Pinocchio's θ has 10 numbers per body, :math:`(m, mc_x, mc_y, mc_z, I_{xx}, I_{xy},
I_{yy}, I_{xz}, I_{yz}, I_{zz})`, inertia about the joint frame's origin. Both joints rotate about
:math:`-y`, link 1 has length :math:`l_1` along :math:`x` and gravity is :math:`-z`, so with
:math:`\vartheta` the seed's five parameters of eq. (46)

.. math::
   \vartheta_1 = I^{(1)}_{yy} + I^{(2)}_{yy} + m_2 l_1^2,\quad
   \vartheta_2 = l_1\,mc^{(2)}_x,\quad \vartheta_3 = I^{(2)}_{yy},\quad
   \vartheta_4 = mc^{(1)}_x + m_2 l_1,\quad \vartheta_5 = mc^{(2)}_x,

a linear map :math:`\vartheta = P\theta` (:func:`parameter_map`). Eq. (46) is exact for any θ
with :math:`mc_z = 0` on both bodies (:math:`mc_z` adds :math:`\sin` terms to the gravity and
Coriolis terms that the seed's model does not have); the remaining entries of θ do not enter the
planar dynamics at all. The adaptive laws estimate all 20 entries, so :math:`\hat\vartheta =
P\hat\theta` and, with a scalar gain γ on θ, the seed parameters adapt with the (non-diagonal)
gain :math:`\gamma P P^T`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .bounds import JointBounds
from .controllers.paper import PaperLaw
from .controllers.projection import ParameterBox
from .errors import ConfigError, ShapeError
from .robot import Robot
from .trajectories import SeedTrajectory

FloatArray = NDArray[np.float64]

Q_LOWER = (-4.4, -7.1)
Q_UPPER = (4.1, 4.2)
DQ_LOWER = (-10.2, -4.2)
DQ_UPPER = (4.2, 4.93)
BETA = 14.0
LAMBDA = 2.01
GAMMA_PRINTED = 30.0
GAINS: dict[str, Any] = {"kd": BETA, "lam": LAMBDA, "gamma": GAMMA_PRINTED, "consistent": False}
"""β, Λ and Γ of Section 5, Γ read as the adaptation gain (see :data:`GAMMA_READINGS`); the chapter's update is the
box projection of eq. 43 alone, without the library's consistency step, on by default elsewhere
(:mod:`pinbarrier.consistency`)."""

L1 = 0.24
"""Length of link 1 (m): the joint-2 origin in the bundled URDF."""
THETA_PRINTED = np.array([0.325, 0.240, 0.217, 2.4, 1.0])
"""Eq. (47) as printed; physically impossible (:func:`is_physical`)."""
SEED_PARAMETER_NAMES = ("theta1", "theta2", "theta3", "theta4", "theta5")

GAMMA_READINGS: dict[str, float] = {"gain": GAMMA_PRINTED, "inverse": 1.0 / GAMMA_PRINTED}
"""Eq. (43) writes :math:`\\Gamma^{-1}` in the update: "gain" reads Γ = diag(30, 30) as the gain
itself (what the text calls "adaptation gains"), "inverse" takes eq. (43) literally (gain 1/30).
Either way it is applied as a scalar to every one of the 20 Pinocchio parameters."""

THETA0_FRACTIONS: dict[str, float] = {"half": 0.5, "zero": 0.0}
"""θ̂(0) as a fraction of the true θ: "half" (every parameter 50 % low, M̂ stays positive
definite), "zero" (nothing known)."""

INITIAL_STATES: dict[str, tuple[tuple[float, float] | None, tuple[float, float] | None]] = {
    "rest_offset": ((-2.5, -7.0), (0.0, 0.0)),
    "desired": (None, None),
    "moving_offset": ((-2.5, -7.0), None),
}
"""(q0, dq0); ``None`` means the desired value at t = 0, :math:`q_d(0) = (0, -7)`,
:math:`\\dot q_d(0) = (-10, 3)`. "rest_offset" (the default): at rest, joint 2 at its desired
start, joint 1 2.5 rad toward its lower bound, which the desired trajectory approaches
(:math:`q_{d1} \\approx -4.30` at t ≈ 1.4 s, 0.10 rad from the bound). "moving_offset": the same
position with the desired velocity."""

DEFAULTS: dict[str, str] = {"initial_state": "rest_offset", "theta0": "half", "gamma": "gain"}


def robot() -> Robot:
    """The bundled 2-link arm (the true plant of the seed scenario)."""
    return Robot.load("two_link")


def bounds(joint_names: tuple[str, ...] = ("joint1", "joint2")) -> JointBounds:
    """Eq. (49)."""
    return JointBounds(Q_LOWER, Q_UPPER, DQ_LOWER, DQ_UPPER, joint_names)


def desired() -> SeedTrajectory:
    """Eq. (48)."""
    return SeedTrajectory()


def initial_state(name: str) -> tuple[FloatArray, FloatArray]:
    """``(q0, dq0)`` of a named start (:data:`INITIAL_STATES`)."""
    if name not in INITIAL_STATES:
        raise ConfigError(f"unknown initial state {name!r}; choose one of {sorted(INITIAL_STATES)}")
    q_d0, dq_d0, _ = SeedTrajectory()(0.0)
    q0, dq0 = INITIAL_STATES[name]
    return (q_d0 if q0 is None else np.array(q0, float)), (dq_d0 if dq0 is None else np.array(dq0, float))


def theta0(robot: Robot, name: str) -> FloatArray:
    """θ̂(0) of a named choice (:data:`THETA0_FRACTIONS`)."""
    if name not in THETA0_FRACTIONS:
        raise ConfigError(f"unknown theta0 choice {name!r}; choose one of {sorted(THETA0_FRACTIONS)}")
    return THETA0_FRACTIONS[name] * robot.theta


def gamma(name: str) -> float:
    """The adaptation gain of a named reading of Γ (:data:`GAMMA_READINGS`)."""
    if name not in GAMMA_READINGS:
        raise ConfigError(f"unknown reading of Gamma {name!r}; choose one of {sorted(GAMMA_READINGS)}")
    return GAMMA_READINGS[name]


def parameter_box(robot: Robot) -> ParameterBox:
    """Projection box :math:`\\theta \\pm (|\\theta| + a_k)`, :math:`a_k` the default absolute width
    per parameter kind: contains the true θ and both θ̂(0) choices, wide enough to rarely bind."""
    return ParameterBox.around(robot.theta, relative=1.0)


def gains(robot: Robot, gamma_reading: str = "gain", **extra: Any) -> dict[str, Any]:
    """Keyword gains of the seed scenario for :func:`pinbarrier.track`."""
    return {"kd": BETA, "lam": LAMBDA, "gamma": gamma(gamma_reading), "box": parameter_box(robot), "consistent": False,
            **extra}  # fmt: skip


def parameter_map(l1: float = L1) -> FloatArray:
    """:math:`P` (5, 20) with :math:`\\vartheta = P\\theta` (module docstring)."""
    P = np.zeros((5, 20))
    m, mcx, iyy = 0, 1, 6  # offsets in a body's 10 parameters
    P[0, iyy] = P[0, 10 + iyy] = 1.0
    P[0, 10 + m] = l1**2
    P[1, 10 + mcx] = l1
    P[2, 10 + iyy] = 1.0
    P[3, mcx] = 1.0
    P[3, 10 + m] = l1
    P[4, 10 + mcx] = 1.0
    return P


def seed_parameters(theta: ArrayLike, l1: float = L1) -> FloatArray:
    """The seed's five parameters of 20 Pinocchio ones; works along a leading time axis too."""
    theta = np.asarray(theta, dtype=float)
    if theta.shape[-1] != 20:
        raise ShapeError(f"theta must have 20 entries (2 bodies x 10) on its last axis, got {theta.shape}")
    return theta @ parameter_map(l1).T


def is_physical(vartheta: ArrayLike) -> bool:
    """Whether eq. (46)'s M is positive definite for every q2: :math:`\\vartheta_3(\\vartheta_1 -
    \\vartheta_3) > \\vartheta_2^2` (det M = θ3(θ1 − θ3) − θ2² cos² q2), and θ1, θ3 > 0."""
    v = np.asarray(vartheta, dtype=float)
    return bool(v[0] > 0 and v[2] > 0 and v[2] * (v[0] - v[2]) > v[1] ** 2)


def eq46(vartheta: ArrayLike, q: ArrayLike, dq: ArrayLike, g: float = 9.81) -> tuple[FloatArray, ...]:
    """M, C, G of eq. (46) for the seed parameters ``vartheta``."""
    t1, t2, t3, t4, t5 = np.asarray(vartheta, dtype=float)
    q1, q2 = np.asarray(q, dtype=float)
    dq1, dq2 = np.asarray(dq, dtype=float)
    c2, s2, c1, c12 = np.cos(q2), np.sin(q2), np.cos(q1), np.cos(q1 + q2)
    M = np.array([[t1 + 2 * t2 * c2, t3 + t2 * c2], [t3 + t2 * c2, t3]])
    C = np.array([[-t2 * s2 * dq2, -t2 * s2 * (dq1 + dq2)], [t2 * s2 * dq1, 0.0]])
    G = np.array([t4 * g * c1 + t5 * g * c12, t5 * g * c12])
    return M, C, G


class PaperLawEq33(PaperLaw, register=False):
    r"""The printed law with the *other* reading of :math:`\mathcal K`: eq. (33)'s
    :math:`\mathcal K = \partial B^{-1}/\partial\varphi = J` instead of (24)–(27)'s
    :math:`(\partial x/\partial\varphi)^{-1} = B'(x) = 1/J`. For the sensitivity study only (not
    registered as a controller): with it :math:`M\mathcal K_2^{-1}\dot\phi_2 = M\ddot q / J_2^2` is
    not :math:`M\ddot q`, so eq. (30) is not the robot's dynamics."""

    name = "paper_eq33"

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("reading", "eq33")
        super().__init__(*args, **kwargs)


def run(
    controller: str = "paper",
    mode: str = "sampled",
    *,
    duration: float = 10.0,
    control_period: float = 1e-3,
    start: str = DEFAULTS["initial_state"],
    estimate: str = DEFAULTS["theta0"],
    gamma_reading: str = DEFAULTS["gamma"],
) -> Any:
    """One run of the seed scenario (eqs. 46-49, the chapter's gains) with the named open choices
    (:data:`INITIAL_STATES`, :data:`THETA0_FRACTIONS`, :data:`GAMMA_READINGS`)."""
    from .simulation import track

    arm = robot()
    q0, dq0 = initial_state(start)
    return track(
        arm,
        desired(),
        duration=duration,
        control_period=control_period,
        controller=controller,
        bounds=bounds(arm.joint_names),
        gains=gains(arm, gamma_reading),
        theta0=theta0(arm, estimate),
        q0=q0,
        dq0=dq0,
        mode=mode,
    )


def claim_numbers(result: Any, last: float = 5.0) -> dict[str, Any]:
    """The numbers beside each Section-5 claim for one run (a :class:`~pinbarrier.TrackingResult`).

    Worst signed margin to each bound (negative = crossed; over the plant's substeps), RMS position
    and velocity error over the final ``last`` seconds of the run, max over time of
    :math:`|\\hat\\vartheta - \\vartheta|` for the five seed parameters, and whether it ran to the end.
    """
    s = result.summary()
    t_end = float(result.t[-1]) if len(result.t) else 0.0
    late = result.t >= max(0.0, t_end - last)
    err = result.q[late] - result.q_des[late]
    derr = result.dq[late] - result.dq_des[late]
    vt = seed_parameters(result.theta_hat) - seed_parameters(result.theta_true)
    return {
        "controller": result.controller,
        "mode": result.mode,
        "completed": bool(result.completed),
        "t_end": t_end,
        "message": result.message,
        "q_margin_lower": s["position_margin_lower"],
        "q_margin_upper": s["position_margin_upper"],
        "dq_margin_lower": s["velocity_margin_lower"],
        "dq_margin_upper": s["velocity_margin_upper"],
        "worst_position_margin": s["worst_position_margin"],
        "worst_velocity_margin": s["worst_velocity_margin"],
        "rms_last": np.sqrt(np.mean(err**2, axis=0)).tolist() if err.size else [np.nan] * result.nv,
        "rms_velocity_last": np.sqrt(np.mean(derr**2, axis=0)).tolist() if derr.size else [np.nan] * result.nv,
        "last_window": [max(0.0, t_end - last), t_end],
        "max_seed_parameter_error": np.abs(vt).max(axis=0).tolist() if vt.size else [np.nan] * 5,
        "final_seed_parameter_error": vt[-1].tolist() if vt.size else [np.nan] * 5,
    }
