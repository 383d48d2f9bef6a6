"""The FMU's Python side: the script ``ewb-mj fmu`` packs as ``resources/ewb_caliper_slave.py``.

The FMU's C wrapper (``fmu_wrapper.c``, compiled into ``binaries/linux64/EwbCaliper.so``)
loads this file from the FMU's resources, calls :func:`create` on ``fmi2Instantiate`` and
forwards the FMI calls to the :class:`Slave` it returns. It reads ``ewb_caliper.json``
beside it (:func:`ewb_mj.studies.fmu.fmu_config`) and runs
:class:`ewb_mj.studies.fmu.CaliperCoSimulation`. It imports no ewb_mj when it loads: the
Python running it may need the build environment's site-packages first (:func:`_cosimulation_class`).

:data:`VARIABLES` is the FMU's variable table; the model description is written from it.
"""

from __future__ import annotations

import json
import site
import traceback
import urllib.parse
import urllib.request
from pathlib import Path
from typing import Any, NamedTuple

CONFIG_NAME = "ewb_caliper.json"


class Variable(NamedTuple):
    """One scalar variable of the FMU."""

    name: str
    value_reference: int
    type: str  # "Real" | "Integer"
    causality: str  # "input" | "output" | "parameter"
    variability: str  # "continuous" | "discrete" | "fixed"
    unit: str
    description: str


VARIABLES = (
    Variable("motor_voltage_v", 0, "Real", "input", "continuous", "V",
             "motor terminal voltage (clipped to +-U_bat by the bridge)"),
    Variable("mu", 1, "Real", "input", "continuous", "1", "pad/disc friction coefficient (start: the build's --mu)"),
    Variable("disc_speed_rad_s", 2, "Real", "input", "continuous", "rad/s",
             "the bench's disc speed (start: the bench speed, signed by --direction)"),
    Variable("clamp_force_n", 3, "Real", "output", "continuous", "N", "true clamp force"),
    Variable("clamp_force_measured_n", 4, "Real", "output", "continuous", "N",
             "clamp force as the force sensor reads it"),
    Variable("motor_angle_rad", 5, "Real", "output", "continuous", "rad", "true motor angle"),
    Variable("motor_angle_measured_rad", 6, "Real", "output", "continuous", "rad",
             "motor angle as the encoder reads it"),
    Variable("motor_current_a", 7, "Real", "output", "continuous", "A", "true motor current"),
    Variable("motor_current_measured_a", 8, "Real", "output", "continuous", "A",
             "motor current as the current sensor reads it"),
    Variable("motor_speed_rad_s", 9, "Real", "output", "continuous", "rad/s", "true motor speed"),
    Variable("wedge_position_m", 10, "Real", "output", "continuous", "m", "true wedge position x_W"),
    Variable("brake_torque_nm", 11, "Real", "output", "continuous", "N.m", "the pads' friction torque on the disc"),
    Variable("motor_voltage_applied_v", 12, "Real", "output", "continuous", "V", "the terminal voltage applied"),
    Variable("wheel_direction", 13, "Integer", "output", "discrete", "",
             "wheel-speed sensor: +1 forward, -1 backward, 0 standstill"),
    Variable("seed", 14, "Integer", "parameter", "fixed", "", "sensor noise seed"),
)
_BY_REFERENCE = {v.value_reference: v for v in VARIABLES}

def _resources_path(location: str) -> Path:
    """The resources folder from the ``fmi2Instantiate`` argument (a file URI or a path)."""
    parsed = urllib.parse.urlparse(location)
    if parsed.scheme == "file":
        return Path(urllib.request.url2pathname(parsed.path))
    return Path(location)


def _cosimulation_class(config: dict[str, Any]):
    """:class:`ewb_mj.studies.fmu.CaliperCoSimulation`, from this Python's path or, failing
    that, from the site-packages the FMU was built in."""
    try:
        from ewb_mj.studies.fmu import CaliperCoSimulation
    except ImportError:
        for path in config.get("site_dirs", []):
            if Path(path).is_dir():
                site.addsitedir(path)
        from ewb_mj.studies.fmu import CaliperCoSimulation
    return CaliperCoSimulation


class Slave:
    """One FMU instance: the FMI 2.0 co-simulation calls, in Python.

    Each method returns normally on success; on failure it raises, and the C wrapper
    reports the exception's text through the importer's logger and returns ``fmi2Error``.
    """

    def __init__(self, resources: Path, instance_name: str) -> None:
        self.resources = resources
        self.instance_name = instance_name
        self.config = json.loads((resources / CONFIG_NAME).read_text(encoding="utf-8"))
        self.values: dict[str, float | int] = {v.name: (0.0 if v.type == "Real" else 0) for v in VARIABLES}
        self.values.update(mu=float(self.config["mu"]), disc_speed_rad_s=float(self.config["disc_speed_rad_s"]),
                           seed=int(self.config["seed"]))
        self.start_time_s = 0.0
        self.sim = None

    def setup_experiment(self, start_time_s: float) -> None:
        self.start_time_s = float(start_time_s)

    def enter_initialization_mode(self) -> None:
        pass

    def exit_initialization_mode(self) -> None:
        cls = _cosimulation_class(self.config)
        self.sim = cls(self.config, seed=int(self.values["seed"]))
        self.sim.start(self.start_time_s, mu=float(self.values["mu"]),
                       disc_speed_rad_s=float(self.values["disc_speed_rad_s"]))
        self._publish()

    def _publish(self) -> None:
        self.values.update(self.sim.outputs())

    def _variable(self, vr: int, kind: str) -> Variable:
        var = _BY_REFERENCE.get(int(vr))
        if var is None or var.type != kind:
            raise ValueError(f"no {kind} variable with value reference {vr}")
        return var

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        for vr, value in zip(vrs, values, strict=True):
            var = self._variable(vr, "Real")
            if var.causality != "input":
                raise ValueError(f"{var.name}: an output, cannot be set")
            self.values[var.name] = float(value)

    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        for vr, value in zip(vrs, values, strict=True):
            var = self._variable(vr, "Integer")
            if var.causality != "parameter" or self.sim is not None:
                raise ValueError(f"{var.name}: cannot be set now")
            self.values[var.name] = int(value)

    def get_real(self, vrs: list[int]) -> list[float]:
        return [float(self.values[self._variable(vr, "Real").name]) for vr in vrs]

    def get_integer(self, vrs: list[int]) -> list[int]:
        return [int(self.values[self._variable(vr, "Integer").name]) for vr in vrs]

    def do_step(self, current_time_s: float, step_size_s: float) -> None:
        if self.sim is None:
            self.exit_initialization_mode()
        v = self.values
        self.sim.advance_to(current_time_s + step_size_s, float(v["motor_voltage_v"]), float(v["mu"]),
                            float(v["disc_speed_rad_s"]))
        self._publish()

    def terminate(self) -> None:
        pass

    def reset(self) -> None:
        self.__init__(self.resources, self.instance_name)


def create(resource_location: str, instance_name: str) -> Slave:
    """The C wrapper's entry point on ``fmi2Instantiate``."""
    return Slave(_resources_path(resource_location), instance_name)


def error_text(exc: BaseException) -> str:
    """One line for the importer's log: the exception and where it came from."""
    where = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
    place = f" ({Path(where.filename).name}:{where.lineno})" if where else ""
    return f"{type(exc).__name__}: {exc}{place}"


def call(target: Any, method: str, *args: Any) -> tuple[bool, Any]:
    """What the C wrapper calls: ``(True, result)``, or ``(False, one line)`` if it raised."""
    try:
        return True, getattr(target, method)(*args)
    except Exception as exc:  # the importer gets fmi2Error and this line in its log
        return False, error_text(exc)
