"""The nominal parameter set of the single-motor electronic wedge brake.

This module is the project's one source of truth for numbers: the MJCF model
(:mod:`ewb_mj.model.mjcf`), the visual meshes (:mod:`ewb_mj.model.meshes`) and the reduced
state-space model (:mod:`ewb_mj.model.reduced`) are all built from a
:class:`BrakeParameters` instance, so changing one field changes all three.

Every field carries its SI unit in its name. Values marked *assumed* are not in
``nominal-parameters.md`` (the paper gives no numbers); they were chosen for a
PT1-like caliper and are documented here so that a user can override them.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields
from typing import Any

from ewb_mj.files import InputError

__all__ = ["BrakeParameters", "ParameterError", "nominal_parameters", "CALIPER_LAWS", "SCREW_MODELS"]

#: Caliper spring laws the multibody model can use.
CALIPER_LAWS = ("linear", "nonlinear")
#: Roller-screw models: ``ideal`` (efficiency 1) or ``efficiency`` (direction dependent).
SCREW_MODELS = ("ideal", "efficiency")


def caliper_spring_force_n(deflection_m, nonlinear, stiffness_n_per_m, k1_n_per_m, k3_n_per_m3):
    """The caliper spring law, N: ``K_Cal d`` (linear) or ``k1 d + k3 d^3`` (``nonlinear``).

    The one copy of the law: plain arithmetic on floats or arrays (deflection ``d`` in m),
    so that the compiled loop compiles this very function (numba) and the plants call it.
    """
    if nonlinear:
        return k1_n_per_m * deflection_m + k3_n_per_m3 * (deflection_m * deflection_m * deflection_m)
    return stiffness_n_per_m * deflection_m


class ParameterError(InputError):
    """A parameter set that does not validate: the message names the field and the problem."""


def _f(default: float, doc: str, *, positive: bool = True, nonneg: bool = False) -> Any:
    return field(default=default, metadata={"doc": doc, "positive": positive, "nonneg": nonneg})


@dataclass(frozen=True)
class BrakeParameters:
    """Physical parameters of the caliper, drive, motor, disc and sensors (SI units).

    The instance validates itself on construction: a NaN, an infinity, a negative
    or zero value where physics forbids it, or a wedge angle outside (0, 45) deg
    raises :class:`ParameterError` (a :class:`ValueError`) naming the field and its range.

    Use :meth:`replace` to derive a variant, e.g.
    ``nominal_parameters().replace(wedge_angle_rad=math.radians(18))``.
    """

    # --- wedge and caliper -------------------------------------------------------
    wedge_angle_rad: float = _f(math.radians(20.0), "wedge angle alpha (= beta); spindle parallel to the forward flank")
    wedge_mass_kg: float = _f(0.5, "m_W: wedge + inner pad + backing plate")
    caliper_stiffness_n_per_m: float = _f(45e6, "K_Cal: linear caliper (clamp) stiffness; 90 kN at 2.0 mm")
    caliper_k1_n_per_m: float = _f(1.5e7, "nonlinear caliper law F = k1 d + k3 d^3: linear coefficient")
    caliper_k3_n_per_m3: float = _f(7.5e12, "nonlinear caliper law F = k1 d + k3 d^3: cubic coefficient")
    caliper_stiffness_law: str = field(default="linear", metadata={"doc": "caliper spring law: linear | nonlinear"})
    caliper_mass_kg: float = _f(3.0, "floating caliper housing (assumed)")
    outer_pad_mass_kg: float = _f(0.4, "outer pad + backing plate (assumed)")
    caliper_guide_damping_n_s_per_m: float = _f(2.0e3, "viscous damping of the caliper on its guide pins (assumed)")
    caliper_bridge_damping_n_s_per_m: float = _f(2.0e3, "structural damping of the caliper bridge (assumed)")
    # --- drive: roller screw, axial stiffness, rod --------------------------------
    screw_lead_m: float = _f(1.0e-3, "L: roller-screw lead per revolution")
    screw_efficiency_driving: float = _f(0.80, "eta_f: screw efficiency, motor driving the load")
    screw_efficiency_backdriving: float = _f(0.75, "eta_b: screw efficiency, load back-driving the motor")
    screw_model: str = field(default="efficiency", metadata={"doc": "roller-screw model: ideal | efficiency"})
    axial_stiffness_n_per_m: float = _f(1.0e8, "K_Axial: screw, bearings and housing")
    axial_damping_n_s_per_m: float = _f(800.0, "D_Axial: screw, bearings and housing")
    rod_length_m: float = _f(0.025, "l_rod: jointed rod between spindle nut and wedge")
    nut_mass_kg: float = _f(0.05, "spindle nut (assumed)")
    rod_mass_kg: float = _f(0.02, "jointed rod (assumed)")
    # --- motor -------------------------------------------------------------------
    motor_resistance_ohm: float = _f(0.15, "R_M: winding resistance")
    motor_inductance_h: float = _f(1.0e-4, "L_M: winding inductance")
    motor_torque_constant_nm_per_a: float = _f(0.03, "k_M: torque constant (= back-EMF constant, V s/rad)")
    motor_inertia_kg_m2: float = _f(1.5e-5, "J_M: rotor + spindle inertia")
    motor_damping_nm_s_per_rad: float = _f(1.0e-4, "D_M: viscous friction of the motor")
    supply_voltage_v: float = _f(12.0, "U_bat: supply voltage; the motor voltage is limited to +-U_bat")
    quiescent_current_a: float = _f(0.5, "electronics' quiescent battery current (assumed)")
    # --- disc and rig ------------------------------------------------------------
    effective_radius_m: float = _f(0.14, "r_eff: effective friction radius; T = 2 mu F_N r_eff")
    disc_radius_m: float = _f(0.165, "outer disc radius")
    disc_thickness_m: float = _f(0.028, "disc thickness")
    disc_mass_kg: float = _f(8.0, "disc mass (assumed)")
    rig_inertia_kg_m2: float = _f(36.0, "rotating rig inertia at the disc: 400 kg at 0.3 m rolling radius (assumed)")
    wheel_radius_m: float = _f(0.3, "rolling radius used to express rig speed in km/h (assumed)")
    bench_disc_speed_rad_s: float = _f(36.0, "roller-bench disc speed: about 5 m/s at r_eff (assumed)")
    # --- quarter car (the vehicle scenarios) --------------------------------------
    vehicle_mass_kg: float = _f(400.0, "the vehicle's mass share on this wheel (quarter car; the rig's 36 kg m^2 "
                                       "at the 0.3 m rolling radius)")
    wheel_inertia_kg_m2: float = _f(1.0, "wheel and tyre inertia on the disc's axis, besides the disc's (assumed)")
    tyre_slip_speed_floor_m_s: float = _f(
        0.1, "the wheel slip's smallest denominator: below it the tyre force is viscous in the slip velocity")
    gravity_m_s2: float = _f(9.81, "gravitational acceleration: the wheel load is vehicle_mass_kg times it")
    accelerometer_bias_m_s2: float = _f(
        0.05, "the ECU's longitudinal accelerometer reads this much above the true acceleration (assumed)",
        nonneg=True)
    pad_friction_lag_s: float = _f(5e-4, "time constant of the pad normal force seen by the friction law")
    static_friction_ratio: float = _f(1.0, "mu_s / mu: static over kinetic pad friction (in [1, 2])")
    pad_stick_speed_m_s: float = _f(
        3.0e-4, "slip speed below which a sliding pad sticks (its static bound mu_s N then applies)")
    pad_shear_stiffness_n_per_m: float = _f(
        1.0e9, "tangential (shear) stiffness of a stuck pad: friction material and backing plate (assumed)")
    pad_shear_damping_n_s_per_m: float = _f(
        1.0e5, "tangential damping of a stuck pad that does not yield (assumed)")
    # --- sensors -----------------------------------------------------------------
    force_sensor_range_n: float = _f(90e3, "clamp-force sensor range (Hall sensor on the caliper deflection)")
    force_sensor_bits: int = field(default=10, metadata={"doc": "clamp-force sensor resolution, bits",
                                                         "positive": True})
    force_sensor_noise_std_n: float = _f(100.0, "clamp-force sensor noise, 1 sigma (0.1 % of range)", nonneg=True)
    encoder_counts_per_rev: int = field(default=4096, metadata={"doc": "motor angle encoder counts (assumed)",
                                                                "positive": True})
    current_sensor_noise_std_a: float = _f(0.02, "motor current sensor noise, 1 sigma (assumed)", nonneg=True)
    wheel_speed_threshold_rad_s: float = _f(
        0.5, "slowest wheel speed whose direction the wheel-speed sensor reports; below it: standstill (assumed)")
    # --- simulation --------------------------------------------------------------
    timestep_s: float = _f(1.0e-4, "multibody integration step")

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("caliper_stiffness_law", "screw_model"):
                allowed = CALIPER_LAWS if f.name == "caliper_stiffness_law" else SCREW_MODELS
                if value not in allowed:
                    raise ParameterError(f"{f.name}: must be one of {', '.join(allowed)}, got {value!r}")
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f"{f.name}: must be a number, got {value!r}")
            if f.type in ("int",) and not float(value).is_integer():
                raise ParameterError(f"{f.name}: must be an integer, got {value!r}")
            if not math.isfinite(value):
                raise ParameterError(f"{f.name}: must be finite, got {value!r}")
            if f.metadata.get("nonneg"):
                if value < 0:
                    raise ParameterError(f"{f.name}: must be >= 0, got {value!r}")
            elif f.metadata.get("positive") and value <= 0:
                raise ParameterError(f"{f.name}: must be > 0, got {value!r}")
        alpha_deg = math.degrees(self.wedge_angle_rad)
        if not 0.0 < alpha_deg < 45.0:
            raise ParameterError(f"wedge_angle_rad: must be in (0, 45) deg, got {alpha_deg:.6g} deg")
        for name in ("screw_efficiency_driving", "screw_efficiency_backdriving"):
            if getattr(self, name) > 1.0:
                raise ParameterError(f"{name}: must be in (0, 1], got {getattr(self, name)!r}")
        if not 1.0 <= self.static_friction_ratio <= 2.0:
            raise ParameterError(f"static_friction_ratio: must be in [1, 2] (mu_s >= mu), "
                             f"got {self.static_friction_ratio!r}")
        if self.effective_radius_m >= self.disc_radius_m:
            raise ParameterError("effective_radius_m: must be smaller than disc_radius_m")
        if self.timestep_s > 1e-3:
            raise ParameterError(f"timestep_s: must be <= 1e-3 s for the stiff drive, got {self.timestep_s!r}")

    # --- derived quantities --------------------------------------------------------
    @property
    def screw_ratio_m_per_rad(self) -> float:
        """Nut travel per motor radian, L / (2 pi), m/rad."""
        return self.screw_lead_m / (2.0 * math.pi)

    @property
    def stall_torque_nm(self) -> float:
        """Motor torque at standstill with the full supply voltage, N m."""
        return self.motor_torque_constant_nm_per_a * self.supply_voltage_v / self.motor_resistance_ohm

    def caliper_force_n(self, deflection_m: float) -> float:
        """Clamp force of the caliper spring at a deflection, N (selected law, :func:`caliper_spring_force_n`)."""
        return caliper_spring_force_n(deflection_m, self.caliper_stiffness_law != "linear",
                                      self.caliper_stiffness_n_per_m, self.caliper_k1_n_per_m,
                                      self.caliper_k3_n_per_m3)

    def caliper_tangent_stiffness_n_per_m(self, deflection_m: float) -> float:
        """Tangent stiffness dF/dd of the caliper spring, N/m (selected law)."""
        if self.caliper_stiffness_law == "linear":
            return self.caliper_stiffness_n_per_m
        return self.caliper_k1_n_per_m + 3.0 * self.caliper_k3_n_per_m3 * deflection_m**2

    def caliper_deflection_m(self, clamp_force_n: float) -> float:
        """Inverse of :meth:`caliper_force_n`, m (clamp force >= 0)."""
        if self.caliper_stiffness_law == "linear":
            return clamp_force_n / self.caliper_stiffness_n_per_m
        # Newton on the monotone cubic; starts from the linear guess.
        d = clamp_force_n / self.caliper_stiffness_n_per_m
        for _ in range(50):
            step = (self.caliper_force_n(d) - clamp_force_n) / self.caliper_tangent_stiffness_n_per_m(d)
            d -= step
            if abs(step) < 1e-15:
                break
        return d

    # --- conversion ---------------------------------------------------------------
    def replace(self, **changes: Any) -> BrakeParameters:
        """Return a copy with some fields changed (validated)."""
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise ParameterError(f"unknown parameter(s): {', '.join(sorted(unknown))}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """All fields as a plain dict (SI units in the key names)."""
        return dataclasses.asdict(self)

    @classmethod
    def field_docs(cls) -> dict[str, str]:
        """One-line description of every field."""
        return {f.name: f.metadata.get("doc", "") for f in fields(cls)}


def nominal_parameters() -> BrakeParameters:
    """The nominal set of ``nominal-parameters.md``."""
    return BrakeParameters()
