"""The bodies' poses as the Rerun scene and the renders draw them: translations away from the
released keyframe exaggerated, the rod re-aimed at the shown wedge pin."""

from __future__ import annotations

import math

import mujoco
import numpy as np

__all__ = ["released_positions", "exaggerated_poses", "mat_to_quat_wxyz"]


def _rot_z(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def mat_to_quat_wxyz(mat: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(mat, dtype=float).ravel())
    return q


def released_positions(model: mujoco.MjModel) -> np.ndarray:
    """World positions of the bodies at the ``released`` keyframe, m, shape (nbody, 3)."""
    d = mujoco.MjData(model)
    if any(model.key(k).name == "released" for k in range(model.nkey)):
        mujoco.mj_resetDataKeyframe(model, d, model.keyframe("released").id)
    mujoco.mj_forward(model, d)
    return np.array(d.xpos)


def exaggerated_poses(model: mujoco.MjModel, data: mujoco.MjData, reference_xpos: np.ndarray,
                      exaggeration: float) -> tuple[np.ndarray, np.ndarray]:
    """The bodies' world poses as drawn with exaggerated translations.

    ``shown = reference + exaggeration * (xpos - reference)`` for every body;
    rotations are the true ones, except the rod's, turned about z so that it points
    from the shown nut pin at the shown wedge pin (the ``rod_wedge`` anchor).

    Parameters
    ----------
    model, data : the simulation (kinematics up to date).
    reference_xpos : body positions of the released keyframe, m, shape (nbody, 3).
    exaggeration : translation factor, - (1 = true scale).

    Returns
    -------
    positions : (nbody, 3), m.
    rotations : (nbody, 3, 3).
    """
    shown = reference_xpos + exaggeration * (np.asarray(data.xpos) - reference_xpos)
    rot = np.array(data.xmat).reshape(-1, 3, 3)
    if exaggeration == 1.0:
        return shown, rot
    try:
        eq = model.equality("rod_wedge").id
        rod, wedge = model.body("rod").id, model.body("wedge").id
    except KeyError:
        return shown, rot
    pin = model.eq_data[eq, 3:6]
    true_dir = (data.xpos[wedge] + rot[wedge] @ pin - data.xpos[rod])[:2]
    shown_dir = (shown[wedge] + rot[wedge] @ pin - shown[rod])[:2]
    turn = math.atan2(shown_dir[1], shown_dir[0]) - math.atan2(true_dir[1], true_dir[0])
    rot[rod] = _rot_z(turn) @ rot[rod]
    return shown, rot
