"""One campaign trial: a law on a drawn plant, and the jobs of a campaign."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..bounds import JointBounds
from ..controllers import CONTROLLERS, make_controller
from ..errors import ConfigError
from ..robot import Robot
from .design import TrialSpec, campaign_bounds, load_robot, make_trial, true_plant

VARIANTS: dict[str, tuple[str, dict[str, float]]] = {"slotine_li_100": ("slotine_li", {"bandwidth": 100.0})}
"""Campaign-only gain variants: ``slotine_li_100`` is Slotine–Li with the barrier law's base damping
rate (100/s × effective inertia instead of 20/s), to separate the effect of the gain from the barrier's."""
OWN_CAMPAIGN = ("certified",)
"""Laws measured by their own campaign: ``certified`` needs a declared set its trials are drawn from
(``benchmarks/certified_campaign.py``); this campaign's trials (±30 % links, 0–3 kg payloads) lie outside any set
it certifies."""
LAWS = (*(name for name in CONTROLLERS if name not in OWN_CAMPAIGN), *VARIANTS)
"""Every registered law (a new law file joins the campaign by being defined) except :data:`OWN_CAMPAIGN`, then the
variants."""


def build_controller(law: str, robot: Robot, bounds: JointBounds) -> Any:
    """The law with the campaign's (default) gains; every law gets the same Λ, Γ and θ̂(0)."""
    if law in VARIANTS:
        base, gains = VARIANTS[law]
        return make_controller(base, robot, bounds, **gains)
    return make_controller(law, robot, bounds)


def run_trial(job: tuple[TrialSpec, str, str]) -> dict[str, Any]:
    """Run one ``(spec, law, plant_kind)`` job; a metrics row.

    ``plant_kind``: ``"pinocchio"`` or ``"mujoco"``.
    """
    from ..simulation import simulate

    spec, law, plant_kind = job
    robot = load_robot(spec.robot)
    bounds = campaign_bounds(spec.robot, robot)
    plant_robot = true_plant(spec)
    if plant_kind == "mujoco":
        from ..mujoco_plant import MujocoPlant

        plant: Any = MujocoPlant.from_robot(plant_robot)
    elif plant_kind == "pinocchio":
        plant = plant_robot
    else:
        raise ConfigError(f"plant_kind must be 'pinocchio' or 'mujoco', got {plant_kind!r}")
    ctrl = build_controller(law, robot, bounds)
    res = simulate(
        ctrl,
        plant,
        spec.desired(),
        duration=spec.duration,
        q0=np.array(spec.q0),
        dq0=np.zeros(robot.nv),
        noise=spec.noise,
        seed=spec.index,
    )
    step_time = _time_steps(build_controller(law, robot, bounds), res)
    s = res.summary()
    pos_v = max(0.0, -s["worst_position_margin"])
    vel_v = max(0.0, -s["worst_velocity_margin"])
    rms = float(np.sqrt(np.mean(np.square(s["rms_error"])))) if s["finite"] else math.nan
    return {
        "robot": spec.robot,
        "index": spec.index,
        "law": law,
        "plant": plant_kind,
        "feasible": spec.feasible,
        "draws": spec.draws,
        "violated": not s["inside"],
        "position_violation": pos_v,
        "velocity_violation": vel_v,
        "finite": bool(s["finite"]),
        "completed": bool(s["completed"]),
        "message": s["message"],
        "rms": rms,
        "peak_torque_ratio": float(max(s["peak_torque_ratio"])),
        "saturated_fraction": float(s["saturated_fraction"]),
        "step_time": step_time,
    }


def _time_steps(law: Any, res: Any, samples: int = 100) -> float:
    """Median wall time of one controller step over ``samples`` recorded states."""
    k = len(res.t)
    if k == 0:
        return math.nan
    times = []
    for i in np.linspace(0, k - 1, min(samples, k)).astype(int):
        t0 = time.perf_counter()
        try:
            law.step(res.q[i], res.dq[i], res.q_des[i], res.dq_des[i], res.ddq_des[i], res.control_period)
        except Exception:  # a law that raises here (paper outside its domain) still took the time
            pass
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def jobs(
    robots: Sequence[str], laws: Sequence[str], trials: dict[str, int], plant_kind: str = "pinocchio", **trial_kw: Any
) -> list[tuple[TrialSpec, str, str]]:
    """The job list: for each robot, trials ``0..trials[law]-1`` for each law (so a law on fewer trials
    runs on the first ones of the same sequence)."""
    out: list[tuple[TrialSpec, str, str]] = []
    for r in robots:
        n_max = max(trials[law] for law in laws)
        specs = [make_trial(r, i, **trial_kw) for i in range(n_max)]
        for law in laws:
            out.extend((specs[i], law, plant_kind) for i in range(trials[law]))
    return out
