"""Randomized safety campaign: the trial design (:mod:`.design`), one trial run (:mod:`.run`)
and the per-law tables (:mod:`.tables`)."""

from __future__ import annotations

from .design import (
    _ROBOT_ID,
    ROBOTS,
    TrialSpec,
    WarpedSine,
    campaign_bounds,
    check_feasible,
    load_robot,
    make_trial,
    true_plant,
)
from .run import LAWS, VARIANTS, build_controller, jobs, run_trial
from .tables import aggregate, format_ratio, format_table, rms_ratio

__all__ = [
    "LAWS",
    "ROBOTS",
    "VARIANTS",
    "_ROBOT_ID",
    "TrialSpec",
    "WarpedSine",
    "aggregate",
    "build_controller",
    "campaign_bounds",
    "check_feasible",
    "format_ratio",
    "format_table",
    "jobs",
    "load_robot",
    "make_trial",
    "rms_ratio",
    "run_trial",
    "true_plant",
]
