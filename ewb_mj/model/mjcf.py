"""Write the MJCF model of the double-wedge caliper from the parameters.

The committed ``models/ewb_caliper.xml`` is exactly what :func:`caliper_mjcf`
returns for the nominal parameters (a test checks it); ``ewb-mj build`` rewrites
it, together with the meshes, after a parameter change.

Modelling choices (numbers with a reason are commented in the MJCF itself):

* All contacts are explicit ``<pair>`` elements (the wedge is a child of the
  caliper, and contacts between a body and its parent are filtered otherwise),
  frictionless (``condim=1``) and stiff (direct ``solref``), integrated by the
  ``discrete`` integrator with ``refsafe`` off, so they add well under 1 % to the
  clamp compliance.
* Pad/disc friction is *not* MuJoCo's contact friction: the soft friction cone
  couples the normal force to the slip velocity and chattered at road speed.
  Each pad's slip tendon carries MuJoCo's dry friction (``frictionloss``), whose
  bound :class:`ewb_mj.plants.multibody.MujocoPlant` sets every step to ``mu N`` from
  that pad's own normal force (``mu_s N`` while it sticks): exact Coulomb friction
  with stick, solved implicitly by MuJoCo, with the reaction on the disc.
* The roller screw is a fixed tendon ``screw = (L / 2 pi) theta_M - p_nut`` with
  the axial stiffness and damping; its efficiency is a load-dependent dry friction
  band on the spindle (``frictionloss`` plus a centring torque), set in the loop.
"""

from __future__ import annotations

import math
from pathlib import Path

from ewb_mj.model.geometry import (
    MESH_NAMES,
    PAD_CONTACT_RADIUS_M,
    PAD_THICKNESS_M,
    PART_COLOURS,
    RAMP_HALF_LENGTH_M,
    RAMP_HALF_THICKNESS_M,
    RAMP_HALF_WIDTH_M,
    ROLLER_HALF_LENGTH_M,
    ROLLER_RADIUS_M,
    caliper_geometry,
)
from ewb_mj.model.params import BrakeParameters

__all__ = ["caliper_mjcf", "scene_mjcf", "MESH_NAMES", "REPO_ROOT", "write_model_files"]

REPO_ROOT = Path(__file__).resolve().parents[2]


# Contact and loop-closure impedance. Direct form "-stiffness -damping"
# (acceleration units, scaled by each row's effective mass): with solimp 0.9 it
# gives about 1e11 N/m per kg of effective mass, i.e. 0.5 um of penetration at
# 40 kN for the 0.5 kg wedge, and is critically damped (2 sqrt(1e10) = 2e5).
CONTACT_SOLREF = "-1e10 -2e5"
CONTACT_SOLIMP = "0.9 0.9 0.001 0.5 2"
# Dry friction (the pads' slip tendons while sliding, the spindle): MuJoCo's
# frictionloss rows, solved implicitly with the contacts; above the bound a row
# saturates (exact Coulomb). Below it a row is soft: under the discrete integrator
# its impedance is capped at mjMAXIMP = 0.9999, and it creeps at about
# f (1 - 0.9999) A h whatever solref says (measured: the 0.5 kg wedge's pad at 91 %
# of its bound 1.3e-4 m/s, the same for damping 2e7 and 2e9). That is why a stuck
# pad holds on a shear spring instead (no creep), and why the spindle's row, with
# its far larger effective inertia, creeps only 3e-4 rad/s at 12 V stall.
FRICTION_SOLREF = "-1e10 -2e7"
FRICTION_SOLIMP = "0.99 0.99 0.001 0.5 2"


def _n(x: float) -> str:
    """Format a number compactly and reproducibly."""
    if x == 0:
        return "0"
    return f"{x:.9g}"


def _v(*xs: float) -> str:
    return " ".join(_n(x) for x in xs)


def caliper_mjcf(p: BrakeParameters, *, meshdir: str = "../meshes", visual_meshes: bool = True,
                 disc_mode: str = "bench") -> str:
    """Return the MJCF text of the caliper model for a parameter set.

    Parameters
    ----------
    p : the parameter set.
    meshdir : mesh directory as written in ``<compiler meshdir>``.
    visual_meshes : include the visual mesh geoms (off for the fastest compile).
    disc_mode : ``"bench"`` (the committed model: the drum's speed control holds
        the disc) or ``"free"`` (the rig's rotating inertia joins the disc as
        armature, to be braked to a stop; the drum's speed control is then off).
    """
    if disc_mode not in ("bench", "free"):
        raise ValueError(f"disc_mode: must be bench or free, got {disc_mode!r}")
    g = caliper_geometry(p)
    a = p.wedge_angle_rad
    t2 = 0.5 * p.disc_thickness_m
    r_disc = p.disc_radius_m
    m_d = p.disc_mass_kg
    i_axis = 0.5 * m_d * r_disc**2
    i_diam = 0.25 * m_d * r_disc**2 + m_d * p.disc_thickness_m**2 / 12.0
    lead_ratio = p.screw_ratio_m_per_rad
    if p.caliper_stiffness_law == "linear":
        bridge_stiffness = _v(p.caliper_stiffness_n_per_m, 0, 0)
        law_comment = f"linear caliper: F = {_n(p.caliper_stiffness_n_per_m)} d"
    else:
        bridge_stiffness = _v(p.caliper_k1_n_per_m, 0, p.caliper_k3_n_per_m3)
        law_comment = f"nonlinear caliper: F = {_n(p.caliper_k1_n_per_m)} d + {_n(p.caliper_k3_n_per_m3)} d^3"
    rf, rb = g.ramp_forward_centre, g.ramp_backward_centre
    rc = g.roller_centre
    npin = g.nut_pin
    sc = g.spindle_centre
    ax = g.spindle_axis
    rod_end = g.rod_length_m * ax
    # Wedge block: from the back of the backing plate to the roller.
    wedge_top = g.disc_face_inner_y_m - PAD_THICKNESS_M
    wedge_bottom = rc[1]
    wedge_centre_y = 0.5 * (wedge_top + wedge_bottom)
    # Pad bodies: origin on the pad's friction face.
    pad_inner_y = g.disc_face_inner_y_m
    pad_outer_y = g.disc_face_outer_y_m
    # Caliper housing inertia about its own frame is not relevant (the housing
    # only slides); a box of its mass stands for it.
    vis = visual_meshes
    ramp_size = _v(RAMP_HALF_LENGTH_M, RAMP_HALF_THICKNESS_M, RAMP_HALF_WIDTH_M)
    touch_size = _n(1.5 * PAD_CONTACT_RADIUS_M)


    lines: list[str] = []
    w = lines.append
    w('<mujoco model="ewb_caliper">')
    w("  <!-- Single-motor double-wedge electronic wedge brake (Fox et al., SAE 2006).")
    w("       Generated by ewb_mj.model.mjcf from ewb_mj.model.params: do not edit by hand,")
    w("       run `ewb-mj build` after changing a parameter. SI units throughout. -->")
    w(f'  <compiler angle="radian" meshdir="{meshdir}" autolimits="true"/>')
    w("")
    w("  <!-- discrete: implicit in position, so the 45 MN/m caliper, the 100 MN/m")
    w("       screw and the stiff contacts are stable at this step; refsafe off")
    w("       keeps the contacts as stiff as authored. Gravity is off: 5 N on the")
    w("       wedge against tens of kN, and the brake's mounting angle is arbitrary. -->")
    w(f'  <option timestep="{_n(p.timestep_s)}" integrator="discrete" gravity="0 0 0" tolerance="1e-10">')
    w('    <flag refsafe="disable"/>')
    w("  </option>")
    w("")
    w("  <default>")
    w('    <default class="ewb">')
    w('      <geom contype="0" conaffinity="0"/>')
    w('      <default class="visual">')
    w('        <geom type="mesh" group="2" density="0"/>')
    w("      </default>")
    w('      <default class="collision">')
    w("        <!-- Collision primitives; contacts are generated by the explicit pairs below. -->")
    w('        <geom group="3" density="0"/>')
    w("      </default>")
    w("    </default>")
    w("  </default>")
    w("")
    if vis:
        w("  <asset>")
        for name in MESH_NAMES:
            w(f'    <mesh name="{name}" file="{name}.stl"/>')
        # The parts' colours (geometry.PART_COLOURS): the viewer shows what the docs' renders show.
        for name in MESH_NAMES:
            rgba = " ".join(_n(round(c / 255.0, 4)) for c in PART_COLOURS[name])
            w(f'    <material name="{name}" rgba="{rgba}"/>')
        w("  </asset>")
        w("")
    w("  <worldbody>")
    w('    <light name="key" pos="0.3 -0.6 0.6" dir="-0.3 0.6 -0.6"/>')
    w("    <!-- Brake disc on its hinge (world y). Positive rotation moves the disc")
    w("         surface at the pads along +x: forward braking. -->")
    w('    <body name="disc" childclass="ewb">')
    w(f'      <inertial pos="0 0 0" mass="{_n(m_d)}" diaginertia="{_v(i_diam, i_axis, i_diam)}"/>')
    if disc_mode == "free":
        w(f"      <!-- Free rig: its rotating inertia {_n(p.rig_inertia_kg_m2)} kg m^2 as armature. -->")
        w(f'      <joint name="disc_rotation" type="hinge" axis="0 1 0" armature="{_n(p.rig_inertia_kg_m2)}"/>')
    else:
        w('      <joint name="disc_rotation" type="hinge" axis="0 1 0"/>')
    w(
        f'      <geom class="collision" name="disc_collision" type="cylinder" size="{_v(r_disc, t2)}" zaxis="0 1 0"/>'
    )
    if vis:
        w('      <geom class="visual" name="disc_visual" mesh="disc" material="disc"/>')
    w("    </body>")
    w("")
    w("    <!-- Floating caliper on its guide pins (slide along the disc axis), centred")
    w(f"         on the pads at the effective radius r_eff = {_n(p.effective_radius_m)} m. -->")
    w(f'    <body name="caliper" pos="0 0 {_n(p.effective_radius_m)}" childclass="ewb">')
    w(
        '      <joint name="caliper_guide" type="slide" axis="0 1 0"'
        f' damping="{_n(p.caliper_guide_damping_n_s_per_m)}"/>'
    )
    w(f'      <inertial pos="0 0 0" mass="{_n(p.caliper_mass_kg)}" diaginertia="0.01 0.01 0.01"/>')
    if vis:
        w('      <geom class="visual" name="caliper_visual" mesh="caliper" material="caliper"/>')
    w(f"      <!-- Double ramp: two flanks at +-alpha = {_n(math.degrees(a))} deg. -->")
    w(
        f'      <geom class="collision" name="ramp_forward" type="box" size="{ramp_size}"'
        f' pos="{_v(rf[0], rf[1], 0)}" euler="0 0 {_n(a)}"/>'
    )
    w(
        f'      <geom class="collision" name="ramp_backward" type="box" size="{ramp_size}"'
        f' pos="{_v(rb[0], rb[1], 0)}" euler="0 0 {_n(-a)}"/>'
    )
    if vis:
        w('      <geom class="visual" name="ramp_visual" mesh="ramp" material="ramp"/>')
    w("")
    w("      <!-- Outer pad on the compliant bridge: the bridge's spring law is the")
    w(f"           caliper stiffness ({law_comment}). -->")
    w(f'      <body name="pad_outer" pos="0 {_n(pad_outer_y)} 0">')
    w(
        f'        <joint name="caliper_bridge" type="slide" axis="0 1 0" stiffness="{bridge_stiffness}"'
        f' damping="{_n(p.caliper_bridge_damping_n_s_per_m)}"/>'
    )
    w(f'        <inertial pos="0 {_n(0.5 * PAD_THICKNESS_M)} 0" mass="{_n(p.outer_pad_mass_kg)}"'
      ' diaginertia="1e-4 1e-4 1e-4"/>')
    w("        <!-- The pad's resultant normal force acts through one sphere at r_eff. -->")
    w(
        f'        <geom class="collision" name="pad_outer_contact" type="sphere" size="{_n(PAD_CONTACT_RADIUS_M)}"'
        f' pos="0 {_n(PAD_CONTACT_RADIUS_M)} 0"/>'
    )
    w(f'        <site name="pad_outer_touch" type="sphere" size="{touch_size}" pos="0 {_n(PAD_CONTACT_RADIUS_M)} 0"/>')
    if vis:
        w('        <geom class="visual" name="pad_outer_visual" mesh="pad_outer" material="pad_outer"/>')
    w("      </body>")
    w("")
    w("      <!-- Wedge (with inner pad and backing plate) on the double ramp: free in")
    w("           the caliper's x-y plane, held by the flank contacts, the disc and the rod. -->")
    w('      <body name="wedge">')
    w('        <joint name="wedge_x" type="slide" axis="1 0 0"/>')
    w('        <joint name="wedge_y" type="slide" axis="0 1 0"/>')
    w(f'        <inertial pos="0 {_n(wedge_centre_y)} 0" mass="{_n(p.wedge_mass_kg)}" diaginertia="1e-4 1e-4 1e-4"/>')
    w(
        '        <geom class="collision" name="roller" type="capsule"'
        f' size="{_v(ROLLER_RADIUS_M, ROLLER_HALF_LENGTH_M)}"'
        f' pos="{_v(rc[0], rc[1], 0)}"/>'
    )
    if vis:
        w('        <geom class="visual" name="wedge_visual" mesh="wedge" material="wedge"/>')
    w(f'        <body name="pad_inner" pos="0 {_n(pad_inner_y)} 0">')
    w("          <!-- Massless: the pad's mass is part of m_W. -->")
    w(
        f'          <geom class="collision" name="pad_inner_contact" type="sphere" size="{_n(PAD_CONTACT_RADIUS_M)}"'
        f' pos="0 {_n(-PAD_CONTACT_RADIUS_M)} 0"/>'
    )
    w(f'          <site name="pad_inner_touch" type="sphere" size="{touch_size}"'
      f' pos="0 {_n(-PAD_CONTACT_RADIUS_M)} 0"/>')
    if vis:
        w('          <geom class="visual" name="pad_inner_visual" mesh="pad_inner" material="pad_inner"/>')
    w("        </body>")
    w("      </body>")
    w("")
    w("      <!-- Motor rotor + roller-screw spindle, axis parallel to the forward flank;")
    w("           J_M as armature, D_M as joint damping, the screw's dry friction as frictionloss. -->")
    w(f'      <body name="spindle" pos="{_v(sc[0], sc[1], 0)}">')
    w(
        f'        <joint name="spindle_rotation" type="hinge" axis="{_v(ax[0], ax[1], 0)}"'
        f' armature="{_n(p.motor_inertia_kg_m2)}" damping="{_n(p.motor_damping_nm_s_per_rad)}"'
        f' frictionloss="0" solreffriction="{FRICTION_SOLREF}" solimpfriction="{FRICTION_SOLIMP}"/>'
    )
    w('        <inertial pos="0 0 0" mass="0.2" diaginertia="1e-9 1e-9 1e-9"/>')
    if vis:
        w('        <geom class="visual" name="spindle_visual" mesh="spindle" material="spindle"/>')
    w("      </body>")
    w(f'      <body name="nut" pos="{_v(npin[0], npin[1], 0)}">')
    w(f'        <joint name="nut_travel" type="slide" axis="{_v(ax[0], ax[1], 0)}"/>')
    w(f'        <inertial pos="0 0 0" mass="{_n(p.nut_mass_kg)}" diaginertia="1e-6 1e-6 1e-6"/>')
    if vis:
        w('        <geom class="visual" name="nut_visual" mesh="nut" material="nut"/>')
    w(f"        <!-- Jointed rod, l_rod = {_n(p.rod_length_m)} m: hinge at the nut here, hinge at the")
    w("             wedge through the connect equality (closes nut - rod - wedge). -->")
    w('        <body name="rod">')
    w('          <joint name="rod_swing" type="hinge" axis="0 0 1"/>')
    w(
        f'          <inertial pos="{_v(0.5 * rod_end[0], 0.5 * rod_end[1], 0)}" mass="{_n(p.rod_mass_kg)}"'
        ' diaginertia="1e-7 1e-7 1e-7"/>'
    )
    if vis:
        w('          <geom class="visual" name="rod_visual" mesh="rod" material="rod"/>')
    w("        </body>")
    w("      </body>")
    w("    </body>")
    w("  </worldbody>")
    w("")
    w("  <contact>")
    w("    <!-- Frictionless, stiff: the pads' friction is the slip tendons' dry friction. -->")
    for name, g1, g2 in (
        ("pad_inner_disc", "pad_inner_contact", "disc_collision"),
        ("pad_outer_disc", "pad_outer_contact", "disc_collision"),
        ("roller_forward", "roller", "ramp_forward"),
        ("roller_backward", "roller", "ramp_backward"),
    ):
        w(
            f'    <pair name="{name}" geom1="{g1}" geom2="{g2}" condim="1"'
            f' solref="{CONTACT_SOLREF}" solimp="{CONTACT_SOLIMP}"/>'
        )
    w("  </contact>")
    w("")
    w("  <equality>")
    w(
        f'    <connect name="rod_wedge" body1="rod" body2="wedge" anchor="{_v(rod_end[0], rod_end[1], 0)}"'
        f' solref="{CONTACT_SOLREF}" solimp="{CONTACT_SOLIMP}"/>'
    )
    w("  </equality>")
    w("")
    w("  <tendon>")
    w(f"    <!-- Roller screw: axial deflection = (L / 2 pi) theta_M - p_nut, L = {_n(p.screw_lead_m)} m;")
    w("         K_Axial and D_Axial of screw, bearings and housing. -->")
    w(
        f'    <fixed name="screw" stiffness="{_n(p.axial_stiffness_n_per_m)}" damping="{_n(p.axial_damping_n_s_per_m)}"'
        f' springlength="0 0">'
    )
    w(f'      <joint joint="spindle_rotation" coef="{_n(lead_ratio)}"/>')
    w('      <joint joint="nut_travel" coef="-1"/>')
    w("    </fixed>")
    w("    <!-- Slip coordinates of the pads along the disc's surface motion: their")
    w("         velocity is (pad - disc surface) at each contact point, x at radius r_eff.")
    w("         While a pad slides, its frictionloss is its Coulomb bound mu N, set every step by")
    w("         the loop from the pad's own normal force: MuJoCo's solver saturates at it, against")
    w("         the slip, with the reaction on the disc. Once it stops it sticks on its shear")
    w("         spring (pad_*_friction below) until the spring's force exceeds mu_s N. -->")
    fric = f'frictionloss="0" solreffriction="{FRICTION_SOLREF}" solimpfriction="{FRICTION_SOLIMP}"'
    w(f'    <fixed name="pad_inner_slip" {fric}>')
    w('      <joint joint="wedge_x" coef="1"/>')
    w(f'      <joint joint="disc_rotation" coef="{_n(-p.effective_radius_m)}"/>')
    w("    </fixed>")
    w(f'    <fixed name="pad_outer_slip" {fric}>')
    w(f'      <joint joint="disc_rotation" coef="{_n(-p.effective_radius_m)}"/>')
    w("    </fixed>")
    w("  </tendon>")
    w("")
    w("  <actuator>")
    w("    <!-- Motor driven by terminal voltage (+-U_bat); the current is its activation. -->")
    w(
        f'    <dcmotor name="motor" joint="spindle_rotation" resistance="{_n(p.motor_resistance_ohm)}"'
        f' motorconst="{_v(p.motor_torque_constant_nm_per_a, p.motor_torque_constant_nm_per_a)}"'
        f' inductance="{_v(p.motor_inductance_h, 0)}" ctrlrange="{_v(-p.supply_voltage_v, p.supply_voltage_v)}"/>'
    )
    w("    <!-- Roller-screw efficiency: the spindle's frictionloss is the half-width of the")
    w("         torque band [eta_b, 1 / eta_f] (L / 2 pi) F_ax in which the screw sticks; this")
    w("         torque, set every step by the loop (ewb_mj.plants.multibody), centres the band. -->")
    w('    <motor name="screw_loss" joint="spindle_rotation"/>')
    w("    <!-- A stuck pad's shear spring, anchored where the pad stuck: force = ctrl + biasprm[1]")
    w("         length + biasprm[2] velocity along its slip tendon, set by the loop while the pad")
    w("         sticks (zero while it slides). The discrete integrator treats the spring implicitly.")
    w("         The linearisation (ewb_mj.studies.linearise) differentiates a friction force through it. -->")
    w('    <general name="pad_inner_friction" tendon="pad_inner_slip" gainprm="1" biastype="affine" biasprm="0 0 0"/>')
    w('    <general name="pad_outer_friction" tendon="pad_outer_slip" gainprm="1" biastype="affine" biasprm="0 0 0"/>')
    w("    <!-- Roller bench: the drum's speed control holds the disc speed (rad/s). -->")
    kv = "1e5" if disc_mode == "bench" else "0"
    w(f'    <velocity name="disc_speed" joint="disc_rotation" kv="{kv}"/>')
    w("  </actuator>")
    w("")
    w("  <sensor>")
    w('    <jointpos name="motor_angle" joint="spindle_rotation"/>')
    w('    <jointvel name="motor_speed" joint="spindle_rotation"/>')
    w('    <jointpos name="caliper_deflection" joint="caliper_bridge"/>')
    w('    <tendonpos name="screw_deflection" tendon="screw"/>')
    w('    <tendonvel name="screw_deflection_rate" tendon="screw"/>')
    w('    <actuatorfrc name="motor_torque" actuator="motor"/>')
    w('    <touch name="pad_inner_normal_force" site="pad_inner_touch"/>')
    w('    <touch name="pad_outer_normal_force" site="pad_outer_touch"/>')
    w("  </sensor>")
    w("")
    w("  <keyframe>")
    w("    <!-- Released brake: wedge in the ramp's vertex, pads touching, no force. -->")
    w('    <key name="released"/>')
    w("  </keyframe>")
    w("</mujoco>")
    text = "\n".join(lines) + "\n"
    return text


def scene_mjcf() -> str:
    """A viewing scene that includes the caliper model with a floor and lights."""
    return (
        '<mujoco model="ewb_scene">\n'
        '  <include file="ewb_caliper.xml"/>\n'
        "  <statistic center=\"0 0 0.12\" extent=\"0.4\"/>\n"
        "  <visual>\n"
        '    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3"/>\n'
        "  </visual>\n"
        "  <worldbody>\n"
        '    <light name="top" pos="0 0 1.5" directional="true"/>\n'
        '    <geom name="floor" type="plane" size="1 1 0.05" pos="0 0 -0.25" rgba="0.8 0.8 0.8 1"'
        ' contype="0" conaffinity="0"/>\n'
        "  </worldbody>\n"
        "</mujoco>\n"
    )


def write_model_files(p: BrakeParameters, root: Path = REPO_ROOT) -> list[Path]:
    """Write ``models/ewb_caliper.xml``, ``models/scene.xml`` and ``meshes/*.stl``."""
    from ewb_mj.model.meshes import write_meshes

    written = write_meshes(p, root / "meshes")
    models = root / "models"
    models.mkdir(parents=True, exist_ok=True)
    for name, text in (("ewb_caliper.xml", caliper_mjcf(p)), ("scene.xml", scene_mjcf())):
        path = models / name
        path.write_text(text)
        written.append(path)
    return written
