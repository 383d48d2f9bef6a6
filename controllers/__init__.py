"""Brake controllers that run unchanged on the multibody and the reduced plant.

``make_controller(spec, params, ...)`` builds one by its registry name, an installed plug-in's
name, ``module:factory`` or ``path/to/file.py:factory`` (:mod:`ewb_mj.controllers.registry`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ewb_mj.controllers.registry import BUILTIN, ControllerSpecError, controller_names, load_factory, make_controller

if TYPE_CHECKING:
    from ewb_mj.controllers.base import BrakeController

__all__ = ["BrakeController", "REGISTRY", "CONTROLLER_DESCRIPTIONS", "CONTROLLER_NAMES", "FORCE_CONTROLLER_NAMES",
           "ControllerSpecError", "controller_names", "load_factory", "make_controller"]

#: One line per built-in controller, for ``--help``.
CONTROLLER_DESCRIPTIONS = {
    "cascaded": "current, rate and force loops with the trajectory generator (the paper's Fig. 12)",
    "state-feedback": "PI state feedback: Riccati regulator, Kalman filter, outer PI, limiter, trajectory generator",
    "state-feedback-no-pi": "the state feedback without its integral (a static gain below 1 off the design mu)",
    "hybrid": "the state feedback commanding a current loop",
    "open-loop": "a constant terminal voltage (--voltage), for stall tests",
}

#: The built-in controllers, public and read-only: name -> ``"module:factory"``
#: (:mod:`ewb_mj.controllers.registry` adds plug-ins, modules and files).
REGISTRY = BUILTIN
#: The built-in controllers' names.
CONTROLLER_NAMES: tuple[str, ...] = tuple(BUILTIN)
#: The force controllers (every name but the open-loop voltage source): the tables' rows.
FORCE_CONTROLLER_NAMES: tuple[str, ...] = tuple(n for n in BUILTIN if n != "open-loop")


def __getattr__(name: str):
    """``BrakeController`` on first use: the registry and the descriptions load without the
    plants (``ewb-mj --help`` starts fast)."""
    if name == "BrakeController":
        from ewb_mj.controllers.base import BrakeController

        return BrakeController
    raise AttributeError(f"module 'controllers' has no attribute {name!r}")
