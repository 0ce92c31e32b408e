"""The SMPL-X body-pose convention of the dataset, and the human pose derived
from a G1 motion.

Convention (the SMPL-X model's own)
-----------------------------------
* 22 joints: the pelvis (root) and the 21 body joints of
  ``m3imic_core.layout.SMPLX_BODY_JOINTS``, parents ``layout.SMPLX_PARENTS``.
* ``pose_body`` (T, 21, 3): parent-relative rotations, axis-angle (rad); the
  identity for every joint is the SMPL-X rest pose (T-pose: legs straight
  down, arms horizontal sideways, palms down).
* Canonical body axes: x = body's left, y = up, z = forward.
* ``root_orient`` (T, 3): the pelvis orientation in a **Z-up** world (as
  AMASS), i.e. ``R_root = R_pelvis_world @ M`` with :data:`CANONICAL_TO_ZUP`
  mapping the canonical axes to a Z-up frame facing +x (x forward, y left,
  z up — the G1 pelvis convention).

A segment's global SMPL-X orientation ``G_i`` (3x3, world) comes from its
source frame ``R_src_i`` by a constant right factor ``G_i = R_src_i @ C_i``.
Local rotations are ``L_i = G_parent(i)^T G_i``.

G1 → SMPL-X correspondence (robot-derived human modality)
---------------------------------------------------------
:data:`G1_LINK_FOR_JOINT` names the G1 link whose orientation drives each
SMPL-X joint; ``None`` means "rigid with its parent" (local = identity: the
G1 has no toes, neck, head or clavicle joints). The three waist joints are
spread over spine1/2/3. ``C_i = R_i(q=0)^T @ M @ D_i`` where ``R_i(q=0)`` is
the link's world orientation with all joints at 0 and the pelvis at
identity, and ``D_i`` is the global SMPL-X orientation of the G1 zero pose
(:func:`g1_zero_pose_globals`): the G1 at q = 0 stands with the upper arms
down and the forearms pointing forward, i.e. SMPL-X shoulders at
``Rz(∓90°)`` and elbows at ``Ry(∓90°)`` (left/right), everything else at rest.
"""

from __future__ import annotations

import os
import tempfile
from functools import lru_cache
from pathlib import Path

import mujoco
import numpy as np

from m3imic_core import layout
from m3imic_core import rotations as rot
from m3imic_core.human_skeleton import JOINTS, PARENTS  # noqa: F401  (22 joints, pelvis first)

#: canonical SMPL-X axes (left, up, forward) as columns in a Z-up world facing +x
CANONICAL_TO_ZUP = np.array(layout.SMPLX_CANONICAL_TO_ZUP)

#: the G1 link whose orientation drives each SMPL-X joint (None: rigid with parent)
G1_LINK_FOR_JOINT: dict[str, str | None] = {
    "pelvis": "pelvis",
    "left_hip": "left_hip_yaw_link",
    "right_hip": "right_hip_yaw_link",
    "spine1": "waist_yaw_link",
    "left_knee": "left_knee_link",
    "right_knee": "right_knee_link",
    "spine2": "waist_roll_link",
    "left_ankle": "left_ankle_roll_link",
    "right_ankle": "right_ankle_roll_link",
    "spine3": "torso_link",
    "left_foot": None,
    "right_foot": None,
    "neck": None,
    "left_collar": None,
    "right_collar": None,
    "head": None,
    "left_shoulder": "left_shoulder_yaw_link",
    "right_shoulder": "right_shoulder_yaw_link",
    "left_elbow": "left_elbow_link",
    "right_elbow": "right_elbow_link",
    "left_wrist": "left_wrist_yaw_link",
    "right_wrist": "right_wrist_yaw_link",
}


def rx(deg: float) -> np.ndarray:
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def ry(deg: float) -> np.ndarray:
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rz(deg: float) -> np.ndarray:
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def globals_from_locals(local: dict[str, np.ndarray]) -> np.ndarray:
    """(22, 3, 3) global canonical orientations from per-joint local rotations (default I)."""
    g = np.empty((len(JOINTS), 3, 3))
    for i, name in enumerate(JOINTS):
        L = local.get(name, np.eye(3))
        g[i] = L if PARENTS[i] < 0 else g[PARENTS[i]] @ L
    return g


#: SMPL-X local rotations of a person standing with arms hanging down
ARMS_DOWN_LOCALS = {"left_shoulder": rz(-90.0), "right_shoulder": rz(90.0)}
#: ... and of the G1 zero pose (forearms forward as well)
G1_ZERO_LOCALS = {**ARMS_DOWN_LOCALS, "left_elbow": ry(-90.0), "right_elbow": ry(90.0)}


def g1_zero_pose_globals() -> np.ndarray:
    """``D_i``: global canonical SMPL-X orientations matching the G1 at q = 0."""
    return globals_from_locals(G1_ZERO_LOCALS)


def local_from_global(g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Global joint orientations (T, 22, 3, 3) -> (pose_body (T,21,3), root_orient (T,3))."""
    par = np.array(PARENTS[1:])
    local = np.swapaxes(g[:, par], -1, -2) @ g[:, 1:]
    pose_body = rot.quat_to_axis_angle(rot.matrix_to_quat(local))
    root = rot.quat_to_axis_angle(rot.matrix_to_quat(g[:, 0]))
    return pose_body, root


def global_from_local(pose_body: np.ndarray, root_orient: np.ndarray) -> np.ndarray:
    """Inverse of :func:`local_from_global`: (T,21,3), (T,3) -> (T, 22, 3, 3)."""
    T = pose_body.shape[0]
    loc = rot.quat_to_matrix(rot.axis_angle_to_quat(pose_body))
    g = np.empty((T, len(JOINTS), 3, 3))
    g[:, 0] = rot.quat_to_matrix(rot.axis_angle_to_quat(root_orient))
    for i in range(1, len(JOINTS)):
        g[:, i] = g[:, PARENTS[i]] @ loc[:, i - 1]
    return g


@lru_cache(maxsize=4)
def _g1_offsets(model_id: int, model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """(body index per SMPL-X joint or -1, C_i (22,3,3)) for the G1 model."""
    data = mujoco.MjData(model)
    data.qpos[:] = 0.0
    data.qpos[3] = 1.0
    mujoco.mj_kinematics(model, data)
    D = g1_zero_pose_globals()
    idx = np.full(len(JOINTS), -1)
    C = np.empty((len(JOINTS), 3, 3))
    for i, name in enumerate(JOINTS):
        link = G1_LINK_FOR_JOINT[name]
        if link is None:
            continue
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, link)
        if bid < 1:
            raise ValueError(f"G1 model has no body {link!r} (SMPL-X joint {name})")
        idx[i] = bid - 1  # index into the clip's body arrays (no world body)
        R0 = rot.quat_to_matrix(data.xquat[bid])
        C[i] = R0.T @ CANONICAL_TO_ZUP @ D[i]
    return idx, C


def smplx_from_g1(model: mujoco.MjModel, all_body_quat_w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The SMPL-X body pose implied by a G1 motion's link orientations.

    ``all_body_quat_w`` (T, nbody-1, 4 wxyz) from ``motion.forward_kinematics``.
    Returns ``pose_body (T, 21, 3)``, ``root_orient (T, 3)`` (Z-up world).
    """
    idx, C = _g1_offsets(id(model), model)
    R = rot.quat_to_matrix(all_body_quat_w)
    T = R.shape[0]
    g = np.empty((T, len(JOINTS), 3, 3))
    for i in range(len(JOINTS)):
        if idx[i] < 0:
            g[:, i] = g[:, PARENTS[i]]
        else:
            g[:, i] = R[:, idx[i]] @ C[i]
    return local_from_global(g)


def write_amass_npz(path: str | os.PathLike, pose_body: np.ndarray, root_orient: np.ndarray,
                    trans: np.ndarray, fps: float, gender: str = "neutral") -> None:
    """An AMASS-style SMPL-X npz (atomic write).

    Fields: ``pose_body (N, 63)``, ``root_orient (N, 3)``, ``trans (N, 3)`` (m,
    Z-up world), ``mocap_frame_rate``, ``betas (16,)`` zeros, ``gender``,
    ``surface_model_type`` "smplx", ``pose_hand (N, 90)`` / ``pose_jaw (N, 3)``
    / ``pose_eye (N, 6)`` zeros. No body-model weights are needed to write or
    read it; ``trans`` is the pelvis joint, not the SMPL-X model origin.
    """
    N = pose_body.shape[0]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".npz", dir=path.parent)
    os.close(fd)
    try:
        np.savez_compressed(
            tmp,
            pose_body=pose_body.reshape(N, 63).astype(np.float32),
            root_orient=root_orient.astype(np.float32),
            trans=trans.astype(np.float32),
            mocap_frame_rate=np.array(float(fps)),
            betas=np.zeros(16, np.float32),
            gender=np.array(gender),
            surface_model_type=np.array("smplx"),
            pose_hand=np.zeros((N, 90), np.float32),
            pose_jaw=np.zeros((N, 3), np.float32),
            pose_eye=np.zeros((N, 6), np.float32),
        )
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
