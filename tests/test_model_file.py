"""The committed MJCF is what the builder writes, and it follows the layout the issue asks for."""

from __future__ import annotations

import math
import re

import mujoco
import numpy as np
import pytest

from ewb_mj.model.mjcf import REPO_ROOT, caliper_mjcf, caliper_spec, scene_mjcf


def test_committed_model_equals_builder_output(params):
    assert (REPO_ROOT / "models" / "ewb_caliper.xml").read_text() == caliper_mjcf(params)
    assert (REPO_ROOT / "models" / "scene.xml").read_text() == scene_mjcf()


def _arrays(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    """Every numeric array of a compiled model, its options' included."""
    out = {}
    for owner, prefix in ((model, ""), (model.opt, "opt.")):
        for name in dir(owner):
            value = getattr(owner, name) if not name.startswith("_") else None
            if isinstance(value, np.ndarray) and value.dtype.kind in "biuf":
                out[prefix + name] = value
    return out


def test_builder_goes_through_mjspec(params):
    """The model is built by MuJoCo's model-editing API: the spec compiles to the very model
    the committed file does, and the file is the spec's ``to_xml()`` plus the comments."""
    spec = caliper_spec(params)
    assert isinstance(spec, mujoco.MjSpec)
    from_spec = _arrays(spec.compile())
    from_file = _arrays(mujoco.MjModel.from_xml_path(str(REPO_ROOT / "models" / "ewb_caliper.xml")))
    assert from_spec.keys() == from_file.keys() and len(from_spec) > 300
    for name, value in from_spec.items():
        np.testing.assert_array_equal(value, from_file[name], err_msg=name)

    def bare(text: str) -> list[str]:  # without comments and blank lines
        text = re.sub(r"<!--.*?-->", "", text, flags=re.S)
        return [line for line in text.splitlines() if line.strip()]

    assert bare(caliper_spec(params).to_xml()) == bare((REPO_ROOT / "models" / "ewb_caliper.xml").read_text())


def test_written_file_keeps_its_comments():
    """``to_xml`` drops comments; the builder puts back the ones that explain numbers, each on
    the lines before its element, at the element's indentation (two spaces a level)."""
    lines = (REPO_ROOT / "models" / "ewb_caliper.xml").read_text().splitlines()
    text = "\n".join(lines)
    for phrase in ("Fox et al., SAE 2006", "refsafe off", "explicit pairs below", "forward braking",
                   "r_eff = 0.14 m", "+-alpha = 20 deg", "linear caliper: F = 45000000 d", "part of m_W",
                   "l_rod = 0.025 m", "direct form -stiffness -damping", "L = 0.001 m", "mu_s N",
                   "current is its activation", "L / R = 0.000666666667 s", "centres the band",
                   "shear spring, anchored", "holds the disc speed", "Released brake"):
        assert phrase in text, phrase
    starts = [i for i, line in enumerate(lines) if line.lstrip().startswith("<!--")]
    assert len(starts) >= 20
    for i in starts[1:]:  # the header comment sits under <mujoco>; every other one before an element
        j = i
        while "-->" not in lines[j]:
            j += 1
        element = lines[j + 1]
        indent = len(lines[i]) - len(lines[i].lstrip())
        assert element.lstrip().startswith("<") and not element.lstrip().startswith("</"), lines[i]
        assert len(element) - len(element.lstrip()) == indent, lines[i]
    assert all((len(line) - len(line.lstrip())) % 2 == 0 for line in lines if line.lstrip().startswith("<"))


def test_model_has_the_named_parts():
    model = mujoco.MjModel.from_xml_path(str(REPO_ROOT / "models" / "ewb_caliper.xml"))
    for body in ("disc", "caliper", "pad_inner", "pad_outer", "wedge", "spindle", "nut", "rod"):
        model.body(body)
    for geom in ("ramp_forward", "ramp_backward"):
        assert model.geom(geom).type[0] == mujoco.mjtGeom.mjGEOM_BOX  # primitive collision
    assert model.eq("rod_wedge").type[0] == mujoco.mjtEq.mjEQ_CONNECT
    assert model.keyframe("released") is not None
    # Every mesh geom is visual only.
    for g in range(model.ngeom):
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
            assert model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0


def test_flanks_are_at_plus_minus_alpha(params):
    model = mujoco.MjModel.from_xml_string(caliper_mjcf(params, visual_meshes=False))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    for name, sign in (("ramp_forward", 1), ("ramp_backward", -1)):
        x_axis = data.geom_xmat[model.geom(name).id].reshape(3, 3)[:, 0]
        assert math.atan2(x_axis[1], x_axis[0]) == pytest.approx(sign * params.wedge_angle_rad, abs=1e-7)
    # Spindle axis parallel to the forward flank (beta = alpha).
    axis = model.jnt_axis[model.joint("spindle_rotation").id]
    assert math.atan2(axis[1], axis[0]) == pytest.approx(params.wedge_angle_rad, abs=1e-7)


def test_wedge_angle_changes_the_flanks(params):
    other = params.replace(wedge_angle_rad=math.radians(15))
    model = mujoco.MjModel.from_xml_string(caliper_mjcf(other, visual_meshes=False))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    x_axis = data.geom_xmat[model.geom("ramp_forward").id].reshape(3, 3)[:, 0]
    assert np.degrees(math.atan2(x_axis[1], x_axis[0])) == pytest.approx(15.0, abs=1e-6)


def test_visual_parts_carry_the_docs_colours():
    """Each part's visual geom has its own material, in the colour of the renders and of the
    Rerun scene (geometry.PART_COLOURS), so MuJoCo's viewer shows what the docs show."""
    from ewb_mj.model.geometry import MESH_NAMES, PART_COLOURS

    model = mujoco.MjModel.from_xml_path(str(REPO_ROOT / "models" / "scene.xml"))
    for name in MESH_NAMES:
        geom = model.geom(f"{name}_visual")
        material = geom.matid[0]
        assert model.material(material).name == name
        np.testing.assert_allclose(model.mat_rgba[material], np.array(PART_COLOURS[name]) / 255.0, atol=1e-4)
