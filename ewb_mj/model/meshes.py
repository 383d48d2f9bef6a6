"""Visual meshes of the caliper's parts, generated from the parameters.

Every mesh is expressed in the frame of the body that carries it in the MJCF
written by :mod:`ewb_mj.model.mjcf` (the visual geom sits at the body origin with no
offset), using the layout of :func:`ewb_mj.model.geometry.caliper_geometry`:

========== ================ ==========================================================
mesh       body frame       content
========== ================ ==========================================================
disc       disc (world)     ring of ``disc_radius_m`` x ``disc_thickness_m``, axis y,
                            with radial slots so that its rotation shows
caliper    caliper          open housing: inner carrier behind the ramps, bridge over
                            the disc rim, a lip above the outer pad
ramp       caliper          V-shaped double ramp; its two top faces are the top faces
                            of the ``ramp_forward`` / ``ramp_backward`` boxes (+-alpha)
wedge      wedge            block between the backing plate and the roller, its
                            underside parallel to the flanks, the roller, the rod lug
pad_inner  pad_inner        friction material + backing plate towards -y
pad_outer  pad_outer        friction material + backing plate towards +y
spindle    spindle          cylinder along the spindle axis, with a key (rotation)
nut        nut              hexagonal nut along the spindle axis
rod        rod              capsule from the nut pin (origin) to the wedge pin
========== ================ ==========================================================

The meshes are only drawn (collisions use the primitives of the MJCF). They are
closed triangle meshes with outward normals (several overlapping closed parts
per mesh where that is simpler), written as binary STL by :func:`write_meshes`
with a fixed header and vertex order, so the same parameters give the same bytes.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import trimesh

from ewb_mj.model.geometry import (
    MESH_NAMES,
    NUT_HALF_LENGTH_M,
    NUT_RADIUS_M,
    PAD_HEIGHT_M,
    PAD_THICKNESS_M,
    PAD_WIDTH_M,
    RAMP_HALF_LENGTH_M,
    RAMP_HALF_THICKNESS_M,
    RAMP_HALF_WIDTH_M,
    ROD_RADIUS_M,
    ROLLER_HALF_LENGTH_M,
    ROLLER_RADIUS_M,
    SPINDLE_LENGTH_M,
    SPINDLE_RADIUS_M,
    CaliperGeometry,
    caliper_geometry,
)
from ewb_mj.model.params import BrakeParameters

__all__ = ["part_meshes", "write_meshes", "stl_bytes", "ramp_polygon", "FRICTION_MATERIAL_THICKNESS_M"]

#: Friction material part of ``PAD_THICKNESS_M``; the rest is the backing plate, m.
FRICTION_MATERIAL_THICKNESS_M = 0.011
#: The backing plate overhangs the friction material by this much on each side, m.
BACKING_PLATE_OVERHANG_M = 0.002
#: Disc: hub bore radius and the radial band of the slots, m; slot count and angular width.
DISC_BORE_RADIUS_M = 0.045
DISC_SLOT_BAND_M = (0.070, 0.105)
DISC_SLOT_COUNT = 6
DISC_SECTORS = 144  # angular cells of the disc (2.5 deg)
DISC_SLOT_CELLS = 3  # angular cells per slot (7.5 deg)
#: Caliper housing wall thickness and side overhang around the pads, m.
HOUSING_WALL_M = 0.008
HOUSING_MARGIN_M = 0.004
#: Radial clearance between the disc rim and the bridge, and the width of its two bars, m.
BRIDGE_CLEARANCE_M = 0.005
BRIDGE_BAR_WIDTH_M = 0.007
#: Thinnest wedge block left where the flank-parallel underside meets the backing plate, m.
WEDGE_MIN_THICKNESS_M = 0.002
#: Motor can (on the caliper) around the spindle's far end, m.
MOTOR_RADIUS_M = 0.016
MOTOR_HALF_LENGTH_M = 0.020
MOTOR_SPINDLE_OVERLAP_M = 0.010
#: Segments of round parts.
ROUND_SECTIONS = 24

STL_HEADER_PREFIX = b"ewb-mj binary STL: "


# --- primitives ---------------------------------------------------------------------------
def _mesh(vertices: np.ndarray, faces: np.ndarray) -> trimesh.Trimesh:
    """A mesh kept exactly as built (no merging or reordering)."""
    return trimesh.Trimesh(vertices=np.asarray(vertices, dtype=float), faces=np.asarray(faces, dtype=np.int64),
                           process=False)


def _box(lo: tuple[float, float, float], hi: tuple[float, float, float]) -> trimesh.Trimesh:
    """Axis-aligned box between two corners, m."""
    return trimesh.creation.box(bounds=np.array([lo, hi], dtype=float))


def _concat(parts: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """Several closed parts as one mesh (vertices and faces in the order given)."""
    vertices, faces, offset = [], [], 0
    for m in parts:
        vertices.append(np.asarray(m.vertices, dtype=float))
        faces.append(np.asarray(m.faces, dtype=np.int64) + offset)
        offset += len(m.vertices)
    return _mesh(np.vstack(vertices), np.vstack(faces))


def _prism(polygon_xy: np.ndarray, z_half: float) -> trimesh.Trimesh:
    """Extrude a polygon (x, y), counter-clockwise, along z over ``[-z_half, z_half]``.

    The caps are triangulated as a fan from the first vertex, so the polygon must
    be star-shaped from it (true for the convex wedge and the V ramp from its vertex).
    """
    poly = np.asarray(polygon_xy, dtype=float)
    n = len(poly)
    lo = np.column_stack([poly, np.full(n, -z_half)])
    hi = np.column_stack([poly, np.full(n, z_half)])
    faces = []
    for i in range(1, n - 1):
        faces.append((n, n + i, n + i + 1))  # +z cap, counter-clockwise seen from +z
        faces.append((0, i + 1, i))  # -z cap
    for i in range(n):
        j = (i + 1) % n
        faces.append((i, j, n + j))
        faces.append((i, n + j, n + i))
    return _mesh(np.vstack([lo, hi]), np.array(faces))


def _frame_along(axis_xy: np.ndarray) -> np.ndarray:
    """Rotation (3x3) taking local z to ``(ax, ay, 0)`` and local x to world z."""
    w = np.array([axis_xy[0], axis_xy[1], 0.0])
    w /= np.linalg.norm(w)
    u = np.array([0.0, 0.0, 1.0])
    v = np.cross(w, u)
    return np.column_stack([u, v, w])


def _transform(rotation: np.ndarray, translation: np.ndarray | tuple[float, float, float]) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = rotation
    t[:3, 3] = translation
    return t


def _cylinder_along(axis_xy: np.ndarray, radius: float, half_length: float, sections: int,
                    centre: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    """Closed cylinder (``sections``-gon) along an axis in the x-y plane, m."""
    return trimesh.creation.cylinder(radius=radius, height=2.0 * half_length, sections=sections,
                                     transform=_transform(_frame_along(axis_xy), centre))


# --- parts --------------------------------------------------------------------------------
def _disc(p: BrakeParameters) -> trimesh.Trimesh:
    """Annular disc on a polar grid, axis y, with radial through-slots in the hat band."""
    r_slot0, r_slot1 = DISC_SLOT_BAND_M
    radii = np.array([DISC_BORE_RADIUS_M, r_slot0, r_slot1, p.effective_radius_m, p.disc_radius_m])
    n_r, n_t = len(radii), DISC_SECTORS
    theta = 2.0 * np.pi * np.arange(n_t) / n_t
    half_t = 0.5 * p.disc_thickness_m
    # Grid vertices: layer (0: y = -t/2, 1: y = +t/2), ring j, angle i.
    rr, tt = np.meshgrid(radii, theta, indexing="ij")
    ring = np.column_stack([(rr * np.cos(tt)).ravel(), np.zeros(rr.size), (rr * np.sin(tt)).ravel()])
    lower, upper = ring.copy(), ring.copy()
    lower[:, 1], upper[:, 1] = -half_t, half_t
    vertices = np.vstack([lower, upper])

    def vid(layer: int, j: int, i: int) -> int:
        return layer * n_r * n_t + j * n_t + (i % n_t)

    keep = np.ones((n_r - 1, n_t), dtype=bool)
    step = n_t // DISC_SLOT_COUNT
    for k in range(DISC_SLOT_COUNT):
        keep[1, k * step: k * step + DISC_SLOT_CELLS] = False

    def kept(j: int, i: int) -> bool:
        return 0 <= j < n_r - 1 and bool(keep[j, i % n_t])

    faces: list[tuple[int, int, int]] = []

    def quad(a: int, b: int, c: int, d: int) -> None:
        faces.append((a, b, c))
        faces.append((a, c, d))

    for j in range(n_r - 1):
        for i in range(n_t):
            if not keep[j, i]:
                continue
            # (ring, angle) order A(j,i) B(j+1,i) C(j+1,i+1) D(j,i+1) winds to -y.
            quad(vid(0, j, i), vid(0, j + 1, i), vid(0, j + 1, i + 1), vid(0, j, i + 1))  # -y face
            quad(vid(1, j, i), vid(1, j, i + 1), vid(1, j + 1, i + 1), vid(1, j + 1, i))  # +y face
            if not kept(j - 1, i):  # inner arc wall, normal towards the axis
                quad(vid(0, j, i), vid(0, j, i + 1), vid(1, j, i + 1), vid(1, j, i))
            if not kept(j + 1, i):  # outer arc wall
                quad(vid(0, j + 1, i), vid(1, j + 1, i), vid(1, j + 1, i + 1), vid(0, j + 1, i + 1))
            if not kept(j, i - 1):  # radial wall at angle i, normal towards -theta
                quad(vid(0, j, i), vid(1, j, i), vid(1, j + 1, i), vid(0, j + 1, i))
            if not kept(j, i + 1):  # radial wall at angle i + 1, normal towards +theta
                quad(vid(0, j, i + 1), vid(0, j + 1, i + 1), vid(1, j + 1, i + 1), vid(1, j, i + 1))
    return _mesh(vertices, np.array(faces))


def ramp_polygon(p: BrakeParameters, g: CaliperGeometry | None = None) -> np.ndarray:
    """Outline (x, y) of the V double ramp in the caliper frame, counter-clockwise, m.

    The union of the ``ramp_forward`` and ``ramp_backward`` boxes of the MJCF,
    mitred where they meet on the ramp's axis: vertex of the V (top), backward top
    end, backward bottom end, bottom vertex, forward bottom end, forward top end.
    The segment vertex -> forward top end lies in the forward box's top face, the
    segment backward top end -> vertex in the backward box's top face.
    """
    g = g or caliper_geometry(p)
    a = p.wedge_angle_rad
    hl, ht = RAMP_HALF_LENGTH_M, RAMP_HALF_THICKNESS_M
    t_f = np.array([math.cos(a), math.sin(a)])
    t_b = np.array([-math.cos(a), math.sin(a)])
    c_f, c_b = g.ramp_forward_centre, g.ramp_backward_centre
    n_f, n_b = g.ramp_forward_normal, g.ramp_backward_normal

    def meet(point_f: np.ndarray, point_b: np.ndarray) -> np.ndarray:
        """Intersection of the forward line through point_f (along t_f) and the backward one."""
        s = np.linalg.solve(np.column_stack([t_f, -t_b]), point_b - point_f)
        return point_f + s[0] * t_f

    top_vertex = meet(c_f + ht * n_f, c_b + ht * n_b)
    bottom_vertex = meet(c_f - ht * n_f, c_b - ht * n_b)
    return np.array([
        top_vertex,
        c_b + hl * t_b + ht * n_b,
        c_b + hl * t_b - ht * n_b,
        bottom_vertex,
        c_f + hl * t_f - ht * n_f,
        c_f + hl * t_f + ht * n_f,
    ])


def _ramp(p: BrakeParameters, g: CaliperGeometry) -> trimesh.Trimesh:
    return _prism(ramp_polygon(p, g), RAMP_HALF_WIDTH_M)


def _wedge(p: BrakeParameters, g: CaliperGeometry) -> trimesh.Trimesh:
    """Wedge block, roller and rod lug in the wedge frame (= caliper frame at release)."""
    a = p.wedge_angle_rad
    rc = g.roller_centre
    top = g.disc_face_inner_y_m - PAD_THICKNESS_M  # back of the inner backing plate
    half_w = 0.5 * PAD_WIDTH_M
    # Underside: two planes through the roller axis, parallel to the flanks (one
    # roller radius of clearance to each), cut off where the block gets too thin.
    y_cut = top - WEDGE_MIN_THICKNESS_M
    x_cut = min(half_w, (y_cut - rc[1]) / math.tan(a))
    y_end = rc[1] + x_cut * math.tan(a)
    outline = [(rc[0], rc[1]), (x_cut, y_end)]
    if x_cut < half_w:
        outline.append((half_w, y_end))
    outline += [(half_w, top), (-half_w, top)]
    if x_cut < half_w:
        outline.append((-half_w, y_end))
    outline.append((-x_cut, y_end))
    block = _prism(np.array(outline), 0.5 * PAD_HEIGHT_M)
    roller = trimesh.creation.capsule(height=2.0 * ROLLER_HALF_LENGTH_M, radius=ROLLER_RADIUS_M,
                                      count=[ROUND_SECTIONS, ROUND_SECTIONS])
    roller.apply_translation([rc[0], rc[1], 0.0])
    parts = [block, roller]
    # Lug carrying the rod's wedge-side hinge (axis z), joined to the block.
    wp = g.wedge_pin
    lug_r = ROD_RADIUS_M + 0.0015
    lug_half = 2.0 * ROD_RADIUS_M
    parts.append(trimesh.creation.cylinder(radius=lug_r, height=2.0 * lug_half, sections=ROUND_SECTIONS,
                                           transform=_transform(np.eye(3), (wp[0], wp[1], 0.0))))
    underside_y = rc[1] + abs(wp[0] - rc[0]) * math.tan(a)
    if underside_y > wp[1]:
        web = 0.8 * lug_r  # narrower than the lug, so no vertex of the two coincides
        web_top = min(underside_y + 0.001, top)
        parts.append(_box((wp[0] - web, wp[1], -0.9 * lug_half), (wp[0] + web, web_top, 0.9 * lug_half)))
    return _concat(parts)


def _pad(sign: float) -> trimesh.Trimesh:
    """Pad body mesh: friction face at y = 0, material then backing plate towards ``sign`` y."""
    hw, hh = 0.5 * PAD_WIDTH_M, 0.5 * PAD_HEIGHT_M
    f = FRICTION_MATERIAL_THICKNESS_M
    o = BACKING_PLATE_OVERHANG_M

    def span(y0: float, y1: float) -> tuple[float, float]:
        return (min(sign * y0, sign * y1), max(sign * y0, sign * y1))

    fy = span(0.0, f)
    by = span(f, PAD_THICKNESS_M)
    material = _box((-hw, fy[0], -hh), (hw, fy[1], hh))
    plate = _box((-hw - o, by[0], -hh - o), (hw + o, by[1], hh + o))
    return _concat([material, plate])


def _caliper(p: BrakeParameters, g: CaliperGeometry) -> trimesh.Trimesh:
    """Open housing in the caliper frame.

    An inner carrier plate behind the ramps, a bridge over the disc rim (two bars
    along the pad edges, leaving an inspection window over the pads, the wedge and
    the ramp), a lip above the outer pad's backing plate, and the motor can with
    its bracket; the sides (x) and the disc side below the pads (-z) stay open.
    """
    ramp = ramp_polygon(p, g)
    hw = 0.5 * PAD_WIDTH_M + BACKING_PLATE_OVERHANG_M + HOUSING_MARGIN_M
    x_half = max(hw, float(np.max(np.abs(ramp[:, 0]))))
    hh = 0.5 * PAD_HEIGHT_M + BACKING_PLATE_OVERHANG_M
    wall = HOUSING_WALL_M
    # The disc rim in the caliper frame (z radial from the pad centre).
    rim_z = p.disc_radius_m - p.effective_radius_m
    bridge_lo = max(rim_z, hh) + BRIDGE_CLEARANCE_M
    bridge_hi = bridge_lo + wall
    y_back = float(np.min(ramp[:, 1]))  # carrier plate under the ramp
    y_outer = g.disc_face_outer_y_m + PAD_THICKNESS_M
    # The closed boxes overlap without sharing a vertex (so the mesh stays
    # watertight when a reader merges coincident vertices).
    inset = 0.5 * wall
    carrier = _box((-x_half, y_back - wall, -hh - HOUSING_MARGIN_M), (x_half, y_back, bridge_hi))
    bars = [_box((side * (hw - inset) - 0.5 * BRIDGE_BAR_WIDTH_M, y_back - inset, bridge_lo),
                 (side * (hw - inset) + 0.5 * BRIDGE_BAR_WIDTH_M, y_outer + wall, bridge_hi - inset / 2))
            for side in (-1.0, 1.0)]
    lip = _box((-hw, y_outer, hh + 0.001), (hw, y_outer + wall, bridge_hi))
    # Motor can around the spindle's far end, held by a bracket above the drive.
    ax = g.spindle_axis
    far_end = g.spindle_centre - 0.5 * SPINDLE_LENGTH_M * ax
    can_centre = far_end - (MOTOR_HALF_LENGTH_M - MOTOR_SPINDLE_OVERLAP_M) * ax
    can = _cylinder_along(ax, MOTOR_RADIUS_M, MOTOR_HALF_LENGTH_M, ROUND_SECTIONS, (*can_centre, 0.0))
    z_lo = NUT_RADIUS_M + 0.002
    bracket = _box((can_centre[0], y_back - wall, z_lo), (-x_half + inset, y_back, z_lo + wall))
    return _concat([carrier, *bars, lip, can, bracket])


def _spindle(p: BrakeParameters, g: CaliperGeometry) -> trimesh.Trimesh:
    """Spindle cylinder along the spindle axis, centred on the body origin, with a key."""
    ax = g.spindle_axis
    shaft = _cylinder_along(ax, SPINDLE_RADIUS_M, 0.5 * SPINDLE_LENGTH_M, ROUND_SECTIONS)
    # A key along the shaft (in the local x = world z direction) makes its turning visible.
    key_local = _box((SPINDLE_RADIUS_M - 0.001, -0.0012, -0.45 * SPINDLE_LENGTH_M),
                     (SPINDLE_RADIUS_M + 0.0015, 0.0012, 0.45 * SPINDLE_LENGTH_M))
    key_local.apply_transform(_transform(_frame_along(ax), (0.0, 0.0, 0.0)))
    return _concat([shaft, key_local])


def _nut(g: CaliperGeometry) -> trimesh.Trimesh:
    """Hexagonal nut along the spindle axis, centred on the nut pin."""
    return _cylinder_along(g.spindle_axis, NUT_RADIUS_M, NUT_HALF_LENGTH_M, 6)


def _rod(p: BrakeParameters, g: CaliperGeometry) -> trimesh.Trimesh:
    """Capsule from the nut pin (origin) to ``rod_length_m`` along the spindle axis."""
    ax = g.spindle_axis
    end = p.rod_length_m * np.array([ax[0], ax[1], 0.0])
    rod = trimesh.creation.capsule(height=p.rod_length_m, radius=ROD_RADIUS_M,
                                   count=[ROUND_SECTIONS // 2, ROUND_SECTIONS // 2])
    rod.apply_transform(_transform(_frame_along(ax), 0.5 * end))
    return rod


def part_meshes(p: BrakeParameters) -> dict[str, trimesh.Trimesh]:
    """One mesh per :data:`ewb_mj.model.geometry.MESH_NAMES` entry, each in its body's frame (m).

    Parameters
    ----------
    p : the parameter set (disc size, wedge angle, rod length and the layout of
        :func:`ewb_mj.model.geometry.caliper_geometry`).

    Returns
    -------
    dict
        Mesh name -> :class:`trimesh.Trimesh`, in the order of ``MESH_NAMES``.
    """
    g = caliper_geometry(p)
    built = {
        "disc": _disc(p),
        "caliper": _caliper(p, g),
        "ramp": _ramp(p, g),
        "wedge": _wedge(p, g),
        "pad_inner": _pad(-1.0),
        "pad_outer": _pad(+1.0),
        "spindle": _spindle(p, g),
        "nut": _nut(g),
        "rod": _rod(p, g),
    }
    return {name: built[name] for name in MESH_NAMES}


# --- STL --------------------------------------------------------------------------------
def stl_bytes(mesh: trimesh.Trimesh, name: str) -> bytes:
    """Binary STL of a mesh: fixed 80-byte header, faces and vertices in the mesh's order.

    Parameters
    ----------
    mesh : the mesh (metres).
    name : written into the header.
    """
    tri = np.asarray(mesh.vertices, dtype=float)[np.asarray(mesh.faces)]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)
    record = np.zeros(len(tri), dtype=np.dtype([("normal", "<f4", 3), ("vertices", "<f4", (3, 3)), ("attr", "<u2")]))
    record["normal"] = normals
    record["vertices"] = tri
    header = (STL_HEADER_PREFIX + name.encode("ascii"))[:80].ljust(80, b" ")
    return header + struct.pack("<I", len(tri)) + record.tobytes()


def write_meshes(p: BrakeParameters, directory: Path) -> list[Path]:
    """Write ``<name>.stl`` for every part mesh (binary STL, reproducible byte for byte), those
    that changed together and atomically (:func:`ewb_mj.files.write_files_atomic`).

    Parameters
    ----------
    p : the parameter set.
    directory : output directory (created if needed).

    Returns
    -------
    list of Path
        The files written, in the order of ``MESH_NAMES``.
    """
    from ewb_mj.files import write_files_atomic

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    written, changed = [], {}
    for name, mesh in part_meshes(p).items():
        path = directory / f"{name}.stl"
        data = stl_bytes(mesh, name)
        if not path.is_file() or path.read_bytes() != data:
            changed[path] = data
        written.append(path)
    write_files_atomic(changed)  # all the changed meshes, or none (a full disk leaves the earlier ones)
    return written
