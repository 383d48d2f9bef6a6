"""Still images of the caliper scene, to check where the parts sit.

Two renderers:

* :func:`render_model_png`: MuJoCo's offscreen renderer on the model with its
  visual meshes, at the released pose or at a simulation's pose, optionally
  with the recorder's translation exaggeration. Needs an OpenGL backend: set
  ``MUJOCO_GL=egl`` (or ``osmesa``) before ``mujoco`` is first imported
  (``python -m ewb_mj.viz.render`` does so).
* :func:`render_recording_png`: the part meshes posed by the transforms logged in
  a Rerun recording (same renderer), which checks the recording itself.

``python -m ewb_mj.viz.render --out docs`` writes ``caliper_render.png`` (released
pose, true scale: an overview and a view along -z) and ``wedge_closeup.png``
(released and backward braking at 10 kN, posed from a recording, translations x20).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported; ignored if it already is

import argparse  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from ewb_mj.model.geometry import PART_COLOURS  # noqa: E402
from ewb_mj.model.meshes import write_meshes  # noqa: E402
from ewb_mj.model.mjcf import caliper_mjcf  # noqa: E402
from ewb_mj.model.params import BrakeParameters, nominal_parameters  # noqa: E402
from ewb_mj.viz.readback import read_column  # noqa: E402
from ewb_mj.viz.recorder import MESH_ENTITIES, exaggerated_poses, released_positions  # noqa: E402

__all__ = ["render_model_png", "render_recording_png", "visual_model", "compose_png", "recorded_poses", "CAMERAS"]

#: Named free cameras: look-at point (m), distance (m), azimuth and elevation (deg), and the
#: view height of an orthographic camera (m; ``None``: perspective).
CAMERAS: dict[str, tuple[tuple[float, float, float], float, float, float, float | None]] = {
    "overview": ((-0.03, -0.03, 0.125), 0.32, 120.0, -48.0, None),
    "top": ((-0.04, -0.025, 0.14), 0.30, 90.0, -89.9, 0.15),
    "closeup": ((-0.03, -0.035, 0.14), 0.30, 90.0, -89.9, 0.11),
}


def visual_model(p: BrakeParameters, width: int = 1600, height: int = 1200) -> mujoco.MjModel:
    """The caliper model with its visual meshes (written to a temporary directory), coloured per part."""
    with tempfile.TemporaryDirectory() as tmp:
        write_meshes(p, Path(tmp))
        m = mujoco.MjModel.from_xml_string(caliper_mjcf(p, meshdir=tmp))
    m.vis.global_.offwidth = max(m.vis.global_.offwidth, width)
    m.vis.global_.offheight = max(m.vis.global_.offheight, height)
    m.vis.headlight.ambient[:] = (0.35, 0.35, 0.35)
    m.vis.headlight.diffuse[:] = (0.6, 0.6, 0.6)
    for name, rgba in PART_COLOURS.items():
        g = m.geom(f"{name}_visual").id
        m.geom_matid[g] = -1
        m.geom_rgba[g] = np.array(rgba) / 255.0
    return m


def _exaggerate_geoms(m: mujoco.MjModel, d: mujoco.MjData, exaggeration: float) -> None:
    """Move every geom with its body to the recorder's exaggerated pose (in ``d.geom_x*``)."""
    shown, rot = exaggerated_poses(m, d, released_positions(m), exaggeration)
    xmat = np.array(d.xmat).reshape(-1, 3, 3)
    for g in range(m.ngeom):
        b = m.geom_bodyid[g]
        r_geom = np.asarray(d.geom_xmat[g]).reshape(3, 3)
        local_pos = xmat[b].T @ (d.geom_xpos[g] - d.xpos[b])
        d.geom_xpos[g] = shown[b] + rot[b] @ local_pos
        d.geom_xmat[g] = (rot[b] @ xmat[b].T @ r_geom).ravel()


def render_model_png(path: Path, p: BrakeParameters, qpos: np.ndarray | None = None, *, exaggeration: float = 1.0,
                     camera: str = "overview", housing_alpha: float = 0.3, width: int = 1200,
                     height: int = 900) -> Path:
    """Render the MuJoCo scene to a PNG.

    Parameters
    ----------
    path : PNG to write.
    p : the parameter set.
    qpos : joint positions of a simulation of the same model (``None``: released keyframe).
    exaggeration : the recorder's translation factor (1 = true scale).
    camera : one of :data:`CAMERAS`.
    housing_alpha : opacity of the caliper housing (it hides the wedge from most sides).
    width, height : image size, pixels.
    """
    m = visual_model(p, width, height)
    m.geom_rgba[m.geom("caliper_visual").id, 3] = housing_alpha
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.keyframe("released").id)
    if qpos is not None:
        d.qpos[:] = qpos
    mujoco.mj_forward(m, d)
    if exaggeration != 1.0:
        _exaggerate_geoms(m, d, exaggeration)
    return _render(m, d, path, camera, width, height)


def _render(m: mujoco.MjModel, d: mujoco.MjData, path: Path, camera: str, width: int, height: int) -> Path:
    """Render the geoms where ``d.geom_xpos``/``d.geom_xmat`` put them, from a named camera."""
    from PIL import Image

    look, dist, az, el, ortho_height = CAMERAS[camera]
    cam = mujoco.MjvCamera()
    cam.lookat[:] = look
    cam.distance, cam.azimuth, cam.elevation = dist, az, el
    if ortho_height is not None:
        cam.orthographic = 1
        m.vis.global_.fovy = ortho_height  # orthographic: the view's height, m
    option = mujoco.MjvOption()
    option.sitegroup[:] = 0  # the touch sensors' sites are not parts
    with mujoco.Renderer(m, height, width) as renderer:
        renderer.update_scene(d, camera=cam, scene_option=option)
        image = renderer.render()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _save_image(Image.fromarray(image), path)
    return path


def compose_png(path: Path, images: list[Path], captions: list[str]) -> Path:
    """Put PNGs side by side with a caption above each."""
    from PIL import Image, ImageDraw

    tiles = [Image.open(i).convert("RGB") for i in images]
    band = 28
    out = Image.new("RGB", (sum(t.width for t in tiles), max(t.height for t in tiles) + band), "white")
    draw = ImageDraw.Draw(out)
    x = 0
    for tile, caption in zip(tiles, captions, strict=True):
        out.paste(tile, (x, band))
        draw.text((x + 8, 7), caption, fill="black")
        x += tile.width
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _save_image(out, path)
    return path


def _save_image(image, path: Path) -> None:
    """A PIL image as a PNG, written atomically."""
    import io

    from ewb_mj.files import write_atomic

    buf = io.BytesIO()
    image.save(buf, format="PNG")
    write_atomic(path, buf.getvalue())


def _quat_xyzw_to_mat(q: np.ndarray) -> np.ndarray:
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.array([q[3], q[0], q[1], q[2]], dtype=float))
    return mat.reshape(3, 3)


def recorded_poses(rrd: Path, time_s: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Body pose (translation m, rotation 3x3) logged nearest to ``time_s`` for every part's body."""
    poses = {}
    for body in sorted({b for b, _ in MESH_ENTITIES.values()}):
        t, trans = read_column(rrd, f"world/{body}", "Transform3D:translation")
        _, quat = read_column(rrd, f"world/{body}", "Transform3D:quaternion")
        i = int(np.argmin(np.abs(t - time_s)))
        poses[body] = (np.array(trans[i][0], dtype=float), _quat_xyzw_to_mat(np.array(quat[i][0], dtype=float)))
    return poses


def render_recording_png(rrd: Path, path: Path, p: BrakeParameters, time_s: float, *, camera: str = "closeup",
                         housing_alpha: float = 0.3, width: int = 1000, height: int = 800) -> Path:
    """Render the part meshes at the poses a recording logged (MuJoCo offscreen renderer), as a PNG.

    Every visual geom is placed from its body's logged ``Transform3D`` (so the
    image shows the recording's scene, exaggeration included), not from a
    simulation state.

    Parameters
    ----------
    rrd : the recording.
    path : PNG to write.
    p : the parameter set the recording was made with (for the meshes).
    time_s : simulated time of the frame, s (the nearest logged frame is used).
    camera : one of :data:`CAMERAS`.
    housing_alpha : opacity of the caliper housing.
    width, height : image size, pixels.
    """
    poses = recorded_poses(rrd, time_s)
    m = visual_model(p, width, height)
    m.geom_rgba[m.geom("caliper_visual").id, 3] = housing_alpha
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    local = np.zeros(9)
    for name, (body, _) in MESH_ENTITIES.items():
        g = m.geom(f"{name}_visual").id
        pos, rot = poses[body]
        mujoco.mju_quat2Mat(local, m.geom_quat[g])
        d.geom_xpos[g] = pos + rot @ m.geom_pos[g]
        d.geom_xmat[g] = (rot @ local.reshape(3, 3)).ravel()
    return _render(m, d, path, camera, width, height)


def main(argv: list[str] | None = None) -> int:
    """Write the documentation images (see the module docstring)."""
    parser = argparse.ArgumentParser(prog="python -m ewb_mj.viz.render", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs"), help="directory for the PNGs")
    args = parser.parse_args(argv)
    from ewb_mj.viz.demo import record_open_loop_demo

    p = nominal_parameters()
    with tempfile.TemporaryDirectory() as tmp:
        overview = render_model_png(Path(tmp) / "overview.png", p, camera="overview", housing_alpha=0.35,
                                    width=900, height=800)
        top = render_model_png(Path(tmp) / "top.png", p, camera="top", housing_alpha=0.35, width=900, height=800)
        print(compose_png(args.out / "caliper_render.png", [overview, top], [
            "Released brake, true scale (MuJoCo offscreen render of models/ewb_caliper.xml's meshes)",
            "Seen along -z through the housing's window (orthographic): x right, y up",
        ]))
        rrd = Path(tmp) / "backward.rrd"
        record_open_loop_demo(rrd, p, "backward", 0.3, clamp_force_n=10e3)
        closeup = render_recording_png(rrd, Path(tmp) / "closeup.png", p, 0.3, width=900, height=800)
        released = render_recording_png(rrd, Path(tmp) / "released.png", p, 0.0, width=900, height=800)
        print(compose_png(args.out / "wedge_closeup.png", [released, closeup], [
            "From the recording, t = 0: released",
            "From the recording, t = 0.3 s: backward braking, 10 kN, mu 0.4, translations x20",
        ]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
