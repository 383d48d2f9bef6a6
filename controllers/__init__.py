"""Brake controllers that run unchanged on the multibody and the reduced plant.

``make_controller(name, params, ...)`` builds one by its registry name.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ewb_mj.controllers.base import BrakeController

__all__ = ["BrakeController", "REGISTRY", "CONTROLLER_DESCRIPTIONS", "CONTROLLER_NAMES", "FORCE_CONTROLLER_NAMES",
           "make_controller"]

#: Registry: name -> "module:factory". Factories take (params, base_period_s, **options).
_REGISTRY: dict[str, str] = {
    "cascaded": "ewb_mj.controllers.cascaded:make_cascaded",
    "state-feedback": "ewb_mj.controllers.state_feedback:make_state_feedback",
    "state-feedback-no-pi": "ewb_mj.controllers.state_feedback:make_state_feedback_no_pi",
    "hybrid": "ewb_mj.controllers.hybrid:make_hybrid",
    "open-loop": "ewb_mj.controllers.open_loop:make_open_loop",
}

#: One line per built-in controller, for ``--help``.
CONTROLLER_DESCRIPTIONS = {
    "cascaded": "current, rate and force loops with the trajectory generator (the paper's Fig. 12)",
    "state-feedback": "PI state feedback: Riccati regulator, Kalman filter, outer PI, limiter, trajectory generator",
    "state-feedback-no-pi": "the state feedback without its integral (a static gain below 1 off the design mu)",
    "hybrid": "the state feedback commanding a current loop",
    "open-loop": "a constant terminal voltage (--voltage), for stall tests",
}

#: The registry, public and read-only: name -> ``"module:factory"``.
REGISTRY = MappingProxyType(_REGISTRY)
CONTROLLER_NAMES: tuple[str, ...] = tuple(_REGISTRY)
#: The force controllers (every name but the open-loop voltage source): the tables' rows.
FORCE_CONTROLLER_NAMES: tuple[str, ...] = tuple(n for n in _REGISTRY if n != "open-loop")


def make_controller(name: str, params, base_period_s: float = 1e-4, **options) -> BrakeController:
    """Build a controller by name; ValueError naming the known ones otherwise."""
    import importlib

    if name not in _REGISTRY:
        raise ValueError(f"unknown controller {name!r}; known: {', '.join(sorted(_REGISTRY)) or 'none'}")
    module, factory = _REGISTRY[name].split(":")
    return getattr(importlib.import_module(module), factory)(params, base_period_s=base_period_s, **options)


def __getattr__(name: str):
    """``BrakeController`` on first use: the registry and the descriptions load without the
    plants (``ewb-mj --help`` starts fast)."""
    if name == "BrakeController":
        from ewb_mj.controllers.base import BrakeController

        return BrakeController
    raise AttributeError(f"module 'controllers' has no attribute {name!r}")
