"""Adaptive tracking laws: one abstract base, one law per module."""

from __future__ import annotations

from typing import Any

from ..bounds import JointBounds
from ..errors import ConfigError
from ..robot import Robot
from .barrier import BarrierLaw
from .base import Controller, LawTerms
from .cbf_qp import CbfQpSlotineLi
from .clamped import ClampedSlotineLi
from .paper import PaperLaw
from .projection import ParameterBox
from .slotine_li import SlotineLi

CONTROLLERS: dict[str, type[Controller]] = {
    c.name: c for c in (BarrierLaw, PaperLaw, SlotineLi, ClampedSlotineLi, CbfQpSlotineLi)
}
"""Laws by the name ``track(controller=...)`` accepts."""


def make_controller(name: str, robot: Robot, bounds: JointBounds | None = None, **gains: Any) -> Controller:
    """Build the law called ``name`` with keyword gains (``kd``, ``lam``, ``gamma``, ``theta0``, ``box``...)."""
    if name not in CONTROLLERS:
        raise ConfigError(f"unknown controller {name!r}; choose one of {sorted(CONTROLLERS)}")
    try:
        return CONTROLLERS[name](robot, bounds, **gains)
    except TypeError as exc:
        raise ConfigError(f"controller {name!r}: {exc}") from exc


__all__ = [
    "CONTROLLERS",
    "BarrierLaw",
    "Controller",
    "LawTerms",
    "PaperLaw",
    "ParameterBox",
    "SlotineLi",
    "make_controller",
]
