"""Geometry of the double-wedge caliper, derived from the parameters.

Frames
------
World: the disc turns about the world y axis through the origin. The pads sit at
radius ``r_eff`` on the +z side, so at the pads the disc surface moves along +x
when the disc turns positively (forward braking) and along -x backward.

Caliper frame (the ``caliper`` body): origin on the disc mid-plane at the pad
centre, x tangential, y along the clamp (disc axis, inner pad on the -y side), z
radial. The wedge moves in the caliper's x-y plane; every hinge of the drive
(the rod) turns about z.

Forward braking: the wedge runs up the ``ramp_forward`` flank along
``(cos a, sin a)``, which is also the spindle axis (beta = alpha). Backward
braking: it runs up ``ramp_backward`` along ``(-cos a, sin a)``, at 2 alpha to the
spindle, and the jointed rod swings.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ewb_mj.model.params import BrakeParameters

#: Visual meshes, one per part, written by :mod:`ewb_mj.model.meshes`.
MESH_NAMES = ("disc", "caliper", "ramp", "wedge", "pad_inner", "pad_outer", "spindle", "nut", "rod")
#: Each part's colour, RGBA 0-255: the MJCF's materials, the Rerun scene and the docs' renders.
PART_COLOURS: dict[str, tuple[int, int, int, int]] = {
    "disc": (150, 152, 160, 255),
    "caliper": (90, 110, 200, 110),
    "ramp": (230, 140, 40, 255),
    "wedge": (60, 180, 90, 255),
    "pad_inner": (120, 75, 50, 255),
    "pad_outer": (120, 75, 50, 255),
    "spindle": (200, 200, 205, 255),
    "nut": (220, 200, 60, 255),
    "rod": (210, 60, 60, 255),
}

__all__ = ["CaliperGeometry", "caliper_geometry", "rod_nut_travel_m", "rod_transmission"]

# Fixed sizes of parts whose dimensions do not enter the physics (visual and
# contact-carrier sizes), metres.
PAD_CONTACT_RADIUS_M = 0.004  # sphere carrying the pad's resultant normal force
PAD_THICKNESS_M = 0.017  # friction material + backing plate
PAD_WIDTH_M = 0.050  # along x (tangential)
PAD_HEIGHT_M = 0.040  # along z (radial)
WEDGE_BODY_THICKNESS_M = 0.010  # wedge block between backing plate and roller
ROLLER_RADIUS_M = 0.005
ROLLER_HALF_LENGTH_M = 0.012
RAMP_HALF_LENGTH_M = 0.014
RAMP_HALF_THICKNESS_M = 0.004
RAMP_HALF_WIDTH_M = 0.014
SPINDLE_RADIUS_M = 0.006
SPINDLE_LENGTH_M = 0.060
NUT_RADIUS_M = 0.010
NUT_HALF_LENGTH_M = 0.008
ROD_RADIUS_M = 0.003


@dataclass(frozen=True)
class CaliperGeometry:
    """Key points of the mechanism in the caliper frame (metres, radians)."""

    alpha_rad: float
    disc_face_inner_y_m: float
    disc_face_outer_y_m: float
    roller_centre: np.ndarray  # (x, y) of the roller axis at release
    ramp_forward_normal: np.ndarray  # unit normal (x, y) of the forward flank, pointing at the roller
    ramp_backward_normal: np.ndarray
    ramp_forward_centre: np.ndarray  # (x, y) of the flank box centre
    ramp_backward_centre: np.ndarray
    spindle_axis: np.ndarray  # unit (x, y)
    wedge_pin: np.ndarray  # (x, y) of the rod's wedge-side hinge at release
    nut_pin: np.ndarray  # (x, y) of the rod's nut-side hinge at release
    spindle_centre: np.ndarray  # (x, y) of the spindle body origin
    rod_length_m: float

    @property
    def forward_travel(self) -> np.ndarray:
        """Unit direction of the wedge's travel in forward braking (x, y)."""
        return np.array([math.cos(self.alpha_rad), math.sin(self.alpha_rad)])

    @property
    def backward_travel(self) -> np.ndarray:
        """Unit direction of the wedge's travel in backward braking (x, y)."""
        return np.array([-math.cos(self.alpha_rad), math.sin(self.alpha_rad)])


def caliper_geometry(p: BrakeParameters) -> CaliperGeometry:
    """Lay the mechanism out from the parameters."""
    a = p.wedge_angle_rad
    ca, sa = math.cos(a), math.sin(a)
    y_inner = -0.5 * p.disc_thickness_m
    roller_y = y_inner - PAD_THICKNESS_M - WEDGE_BODY_THICKNESS_M - ROLLER_RADIUS_M
    roller = np.array([0.0, roller_y])
    n_f = np.array([-sa, ca])
    n_b = np.array([sa, ca])
    t_f = np.array([ca, sa])
    t_b = np.array([-ca, sa])
    # Each flank box: its top face is the flank plane at one roller radius from the
    # roller axis; it starts 1.5 mm behind the touching point (below the other
    # flank's plane, so the roller never meets its edge) and runs up the flank.
    touch_f = roller - ROLLER_RADIUS_M * n_f
    touch_b = roller - ROLLER_RADIUS_M * n_b
    offset = RAMP_HALF_LENGTH_M - 0.0015
    ramp_f = touch_f + offset * t_f - RAMP_HALF_THICKNESS_M * n_f
    ramp_b = touch_b + offset * t_b - RAMP_HALF_THICKNESS_M * n_b
    wedge_pin = np.array([-0.020, roller_y + 0.004])
    nut_pin = wedge_pin - p.rod_length_m * t_f
    spindle_centre = nut_pin - 0.5 * SPINDLE_LENGTH_M * t_f
    return CaliperGeometry(
        alpha_rad=a,
        disc_face_inner_y_m=y_inner,
        disc_face_outer_y_m=-y_inner,
        roller_centre=roller,
        ramp_forward_normal=n_f,
        ramp_backward_normal=n_b,
        ramp_forward_centre=ramp_f,
        ramp_backward_centre=ramp_b,
        spindle_axis=t_f,
        wedge_pin=wedge_pin,
        nut_pin=nut_pin,
        spindle_centre=spindle_centre,
        rod_length_m=p.rod_length_m,
    )


def rod_nut_travel_m(p: BrakeParameters, travel_m: np.ndarray | float, direction: int) -> np.ndarray:
    """Nut travel along the spindle for a wedge travel ``s`` along the active flank.

    Forward (``direction=+1``) the rod only translates: ``p_n = s``. Backward
    (``direction=-1``) the wedge moves at 2 alpha to the spindle; the rod of length
    ``l`` closes the loop::

        p_n(s) = l - s cos(2 alpha) - sqrt(l^2 - s^2 sin^2(2 alpha))

    Parameters
    ----------
    travel_m : wedge travel along the active flank, m (positive into the brake).
    direction : +1 forward, -1 backward.
    """
    s = np.asarray(travel_m, dtype=float)
    if direction > 0:
        return s
    a2 = 2.0 * p.wedge_angle_rad
    length = p.rod_length_m
    return length - s * math.cos(a2) - np.sqrt(length**2 - (s * math.sin(a2)) ** 2)


def rod_transmission(p: BrakeParameters, travel_m: np.ndarray | float, direction: int) -> tuple[np.ndarray, np.ndarray]:
    """Kinematic ratio ``g = dp_n/ds`` of the rod and its slope ``dg/ds`` (1/m).

    Forward ``g = 1``; backward ``g = -cos(2 alpha) + s sin^2(2 alpha) / sqrt(l^2 - s^2 sin^2(2 alpha))``.
    The axial screw force ``F_ax`` (positive pushing the nut along the spindle)
    acts on the wedge's travel coordinate as the generalised force ``g F_ax``.
    """
    s = np.asarray(travel_m, dtype=float)
    if direction > 0:
        return np.ones_like(s), np.zeros_like(s)
    a2 = 2.0 * p.wedge_angle_rad
    length = p.rod_length_m
    root = np.sqrt(length**2 - (s * math.sin(a2)) ** 2)
    g = -math.cos(a2) + s * math.sin(a2) ** 2 / root
    dg = math.sin(a2) ** 2 * length**2 / root**3
    return g, dg
