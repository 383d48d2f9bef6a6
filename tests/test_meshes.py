"""Visual meshes: reproducible files, and placed where the MJCF's primitives and joints are.

The references are the parameters and the compiled MuJoCo model (its collision
boxes, joints and equality anchors), not the mesh code's own layout.
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
import trimesh

from ewb_mj.model.meshes import part_meshes, stl_bytes, write_meshes
from ewb_mj.model.mjcf import MESH_NAMES, REPO_ROOT, caliper_mjcf
from ewb_mj.model.params import nominal_parameters

NOMINAL = nominal_parameters()
TOL_M = 1e-6  # float32 STL vertices at 0.2 m are exact to about 1e-8 m


@pytest.fixture(scope="module")
def meshes() -> dict[str, trimesh.Trimesh]:
    return part_meshes(NOMINAL)


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(REPO_ROOT / "models" / "ewb_caliper.xml"))


def _geom_frame(m: mujoco.MjModel, name: str) -> tuple[np.ndarray, np.ndarray]:
    g = m.geom(name)
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, g.quat)
    return np.array(g.pos), rot.reshape(3, 3)


def _face_normals(mesh: trimesh.Trimesh) -> np.ndarray:
    tri = mesh.vertices[mesh.faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def test_regenerated_meshes_match_committed_files(tmp_path: Path) -> None:
    written = write_meshes(NOMINAL, tmp_path)
    assert [p.name for p in written] == [f"{n}.stl" for n in MESH_NAMES]
    for path in written:
        committed = REPO_ROOT / "meshes" / path.name
        assert committed.exists(), f"{committed} is not committed: run `ewb-mj build`"
        assert path.read_bytes() == committed.read_bytes(), f"{path.name} differs from the committed file"


def test_stl_is_deterministic(meshes: dict[str, trimesh.Trimesh]) -> None:
    again = part_meshes(NOMINAL)
    for name in MESH_NAMES:
        data = stl_bytes(meshes[name], name)
        assert data == stl_bytes(again[name], name)
        assert not data.startswith(b"solid")  # binary STL readers must not take it for ASCII
        assert len(data) == 84 + 50 * len(meshes[name].faces)


def test_meshes_are_closed_solids() -> None:
    for name in MESH_NAMES:
        loaded = trimesh.load(REPO_ROOT / "meshes" / f"{name}.stl")
        assert loaded.is_watertight, name
        assert loaded.is_winding_consistent, name
        assert loaded.volume > 0, f"{name}: normals point inwards"


def test_model_with_meshes_compiles_and_meshes_keep_their_body_frame(model: mujoco.MjModel) -> None:
    # MuJoCo re-centres meshes; the compiler must put the geom where the STL vertices say.
    mujoco.MjModel.from_xml_path(str(REPO_ROOT / "models" / "scene.xml"))
    assert model.nmesh == len(MESH_NAMES)
    for name in MESH_NAMES:
        mid = model.mesh(name).id
        adr, num = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
        pos, rot = _geom_frame(model, f"{name}_visual")
        in_body = model.mesh_vert[adr:adr + num] @ rot.T + pos
        stl = trimesh.load(REPO_ROOT / "meshes" / f"{name}.stl")
        np.testing.assert_allclose(in_body.min(axis=0), stl.bounds[0], atol=TOL_M)
        np.testing.assert_allclose(in_body.max(axis=0), stl.bounds[1], atol=TOL_M)


def test_disc_size(meshes: dict[str, trimesh.Trimesh]) -> None:
    v = meshes["disc"].vertices
    radius = np.hypot(v[:, 0], v[:, 2])  # the disc turns about y
    assert radius.max() == pytest.approx(NOMINAL.disc_radius_m, abs=TOL_M)
    assert v[:, 1].min() == pytest.approx(-0.5 * NOMINAL.disc_thickness_m, abs=TOL_M)
    assert v[:, 1].max() == pytest.approx(0.5 * NOMINAL.disc_thickness_m, abs=TOL_M)
    # Slots: the disc's volume is less than the full annulus between its bore and rim.
    annulus = math.pi * (NOMINAL.disc_radius_m**2 - radius.min() ** 2) * NOMINAL.disc_thickness_m
    assert 0.9 * annulus < meshes["disc"].volume < annulus


@pytest.mark.parametrize("flank", ["ramp_forward", "ramp_backward"])
def test_ramp_flanks_lie_on_the_collision_boxes(model: mujoco.MjModel, meshes: dict[str, trimesh.Trimesh],
                                                flank: str) -> None:
    """The ramp mesh's top face on each side is the top face of the MJCF's flank box."""
    alpha = NOMINAL.wedge_angle_rad
    pos, rot = _geom_frame(model, flank)
    half = model.geom(flank).size
    normal = rot[:, 1]
    sign = 1.0 if flank == "ramp_forward" else -1.0
    assert normal == pytest.approx([-sign * math.sin(alpha), math.cos(alpha), 0.0], abs=1e-8)
    ramp = meshes["ramp"]
    on_flank = np.all(np.abs(_face_normals(ramp) - normal) < 1e-8, axis=1)
    assert on_flank.sum() == 2, "one rectangular flank face (two triangles) per side"
    verts = ramp.vertices[np.unique(ramp.faces[on_flank])]
    top_centre = pos + half[1] * normal
    np.testing.assert_allclose((verts - top_centre) @ normal, 0.0, atol=TOL_M)
    # The face ends where the box ends, spans the box's width, and reaches the V's vertex.
    along = (verts - top_centre) @ rot[:, 0]
    outer_end, vertex_end = sorted((abs(along.min()), abs(along.max())))
    assert outer_end == pytest.approx(half[0], abs=TOL_M)
    assert vertex_end > half[0]
    assert np.abs(verts[:, 2]).max() == pytest.approx(half[2], abs=TOL_M)


def test_pads_touch_the_disc_faces(model: mujoco.MjModel, meshes: dict[str, trimesh.Trimesh]) -> None:
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, model.keyframe("released").id)
    mujoco.mj_forward(model, d)
    face = 0.5 * NOMINAL.disc_thickness_m
    for name, disc_face, away in (("pad_inner", -face, -1.0), ("pad_outer", face, 1.0)):
        body = model.body(name).id
        world = meshes[name].vertices @ d.xmat[body].reshape(3, 3).T + d.xpos[body]
        near = world[:, 1].max() if away < 0 else world[:, 1].min()
        assert near == pytest.approx(disc_face, abs=TOL_M), name
        # The pad is centred at the effective radius, on the +z side of the disc axis.
        centre = 0.5 * (world.min(axis=0) + world.max(axis=0))
        assert centre[2] == pytest.approx(NOMINAL.effective_radius_m, abs=TOL_M)
        assert centre[0] == pytest.approx(0.0, abs=TOL_M)


def test_drive_meshes_follow_the_spindle_axis(model: mujoco.MjModel, meshes: dict[str, trimesh.Trimesh]) -> None:
    axis = model.jnt_axis[model.joint("spindle_rotation").id]
    alpha = NOMINAL.wedge_angle_rad
    assert axis == pytest.approx([math.cos(alpha), math.sin(alpha), 0.0], abs=1e-9)
    # Rod: a capsule from its body origin (nut hinge) to the connect anchor (wedge hinge).
    anchor = model.eq_data[model.equality("rod_wedge").id, 0:3]
    assert np.linalg.norm(anchor) == pytest.approx(NOMINAL.rod_length_m, rel=1e-9)
    rod = meshes["rod"].vertices
    along = rod @ axis
    radial = np.linalg.norm(rod - np.outer(along, axis), axis=1)
    assert along.min() == pytest.approx(-radial.max(), abs=TOL_M)
    assert along.max() == pytest.approx(np.linalg.norm(anchor) + radial.max(), abs=TOL_M)
    # Spindle and nut: centred on their body origins, longest along the axis.
    for name, length in (("spindle", 0.060), ("nut", 0.016)):
        v = meshes[name].vertices @ axis
        assert v.max() - v.min() == pytest.approx(length, abs=TOL_M), name
        assert v.max() + v.min() == pytest.approx(0.0, abs=TOL_M), name


def test_wedge_carries_the_roller_and_keeps_clear_of_the_flanks(model: mujoco.MjModel,
                                                                meshes: dict[str, trimesh.Trimesh]) -> None:
    roller_pos = model.geom("roller").pos
    r = model.geom("roller").size[0]
    v = meshes["wedge"].vertices
    # The roller's lowest point (towards the ramp) is in the mesh.
    assert v[:, 1].min() == pytest.approx(roller_pos[1] - r, abs=1e-4)
    # No wedge vertex lies below either flank plane (the mesh rides clear of the ramp),
    # except the rod's hinge lug: the MJCF puts the wedge pin 1.9 mm above the backward
    # flank's plane, closer than the rod's radius (see geometry.caliper_geometry).
    pin = model.eq_data[model.equality("rod_wedge").id, 3:6]  # the connect anchor in the wedge frame
    away_from_pin = np.linalg.norm((v - pin)[:, :2], axis=1) > 0.006
    for flank in ("ramp_forward", "ramp_backward"):
        pos, rot = _geom_frame(model, flank)
        top = pos + model.geom(flank).size[1] * rot[:, 1]
        height = (v[away_from_pin] - top) @ rot[:, 1]
        assert height.min() > -1e-6, flank
    # Its top face is the back of the inner pad's backing plate.
    pad_back = -0.5 * NOMINAL.disc_thickness_m - (meshes["pad_inner"].vertices[:, 1].max()
                                                  - meshes["pad_inner"].vertices[:, 1].min())
    assert v[:, 1].max() == pytest.approx(pad_back, abs=TOL_M)


def test_wedge_angle_changes_ramp_and_wedge() -> None:
    steeper = NOMINAL.replace(wedge_angle_rad=math.radians(25.0))
    base, new = part_meshes(NOMINAL), part_meshes(steeper)
    for name in ("ramp", "wedge"):
        assert stl_bytes(base[name], name) != stl_bytes(new[name], name), name
    for name in ("disc", "pad_inner", "pad_outer"):
        assert stl_bytes(base[name], name) == stl_bytes(new[name], name), name
    # The new ramp's flanks are at +-25 deg, on the new model's boxes.
    m = mujoco.MjModel.from_xml_string(caliper_mjcf(steeper, visual_meshes=False))
    normals = _face_normals(new["ramp"])
    for flank, sign in (("ramp_forward", 1.0), ("ramp_backward", -1.0)):
        expected = np.array([-sign * math.sin(steeper.wedge_angle_rad), math.cos(steeper.wedge_angle_rad), 0.0])
        assert np.any(np.all(np.abs(normals - expected) < 1e-8, axis=1)), flank
        _, rot = _geom_frame(m, flank)
        assert rot[:, 1] == pytest.approx(expected, abs=1e-8)
