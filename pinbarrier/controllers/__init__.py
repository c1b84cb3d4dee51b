"""Adaptive tracking laws: one abstract base, one law per module.

Every module of this package is imported here, so a new law is one new file: defining a
:class:`Controller` subclass with a ``name`` registers it in :data:`CONTROLLERS`.
"""

from __future__ import annotations

import importlib
import pkgutil
from typing import Any

from ..bounds import JointBounds
from ..errors import ConfigError
from ..robot import Robot
from .base import CONTROLLERS, Controller, LawTerms
from .projection import ParameterBox

for _module in pkgutil.iter_modules(__path__):
    importlib.import_module(f"{__name__}.{_module.name}")

from .barrier import BarrierLaw  # noqa: E402  (re-exports, after every law is registered)
from .cbf_qp import CbfQpSlotineLi  # noqa: E402
from .clamped import ClampedSlotineLi  # noqa: E402
from .paper import PaperLaw  # noqa: E402
from .slotine_li import SlotineLi  # noqa: E402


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
    "CbfQpSlotineLi",
    "ClampedSlotineLi",
    "Controller",
    "LawTerms",
    "PaperLaw",
    "ParameterBox",
    "SlotineLi",
    "make_controller",
]
