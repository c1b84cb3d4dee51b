"""Certified safety layer: a declared plant set, per-sample acceleration intervals that keep every joint inside its
bounds at every instant for every plant of the set, and a certificate before the run (``docs/theory.md`` §8)."""

from __future__ import annotations

from .certificate import Certificate, Finding, PayloadSearch, certify, largest_certified_payload, require_certificate
from .design import Design, choose_design
from .filter import FilterStep, SafetyFilter
from .holding import HoldingNeed, holding_bound, holding_need
from .plant_set import PlantSet
from .sampled import OneTorque, SampledBraking, one_torque_braking, sampled_braking
from .uncertainty import Uncertainty, moving_mass
from .viability import AccelerationBox, acceleration_box

__all__ = [
    "AccelerationBox",
    "Certificate",
    "Design",
    "FilterStep",
    "Finding",
    "HoldingNeed",
    "OneTorque",
    "PayloadSearch",
    "PlantSet",
    "SafetyFilter",
    "SampledBraking",
    "Uncertainty",
    "acceleration_box",
    "certify",
    "choose_design",
    "holding_bound",
    "holding_need",
    "largest_certified_payload",
    "moving_mass",
    "one_torque_braking",
    "require_certificate",
    "sampled_braking",
]
