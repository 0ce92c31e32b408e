"""A stick-figure SMPL-X body: joint positions from a body pose, for drawing the human reference.

The stack carries SMPL-X *rotations* only (``HumanPoseReference``: 21
parent-relative axis-angles and the root orientation, the AMASS layout);
the body model that turns them into joint positions (shape-dependent,
licensed) is not part of it. To show what a human reference asks for, this
module poses a fixed mean-adult skeleton instead: rest offsets of the 22
joints, in SMPL-X's canonical axes (x = the body's left, y = up,
z = forward), chained through the pose by forward kinematics. Bone lengths
are round anthropometric figures for a ~1.70 m adult, not the model's — the
picture is right in posture, not in proportions.

ROS-free and vectorised over frames: the sim's video ghost and the browser
viewer both draw from :func:`joint_positions`.
"""

from __future__ import annotations

import numpy as np

from m3imic_core import layout, robot
from m3imic_core import rotations as rot

#: the 22 joints: the pelvis (root) and layout.SMPLX_BODY_JOINTS
JOINTS: tuple[str, ...] = ("pelvis",) + layout.SMPLX_BODY_JOINTS
#: parent of each of JOINTS (index into JOINTS; -1 for the pelvis)
PARENTS: tuple[int, ...] = (-1,) + layout.SMPLX_PARENTS

# Rest offset of each joint from its parent [m], canonical axes (left, up, forward).
_REST = {
    "pelvis": (0.0, 0.0, 0.0),
    "left_hip": (0.06, -0.09, 0.0),
    "right_hip": (-0.06, -0.09, 0.0),
    "spine1": (0.0, 0.11, -0.02),
    "left_knee": (0.0, -0.38, 0.0),
    "right_knee": (0.0, -0.38, 0.0),
    "spine2": (0.0, 0.13, 0.0),
    "left_ankle": (0.0, -0.40, -0.04),
    "right_ankle": (0.0, -0.40, -0.04),
    "spine3": (0.0, 0.055, 0.0),
    "left_foot": (0.0, -0.06, 0.12),
    "right_foot": (0.0, -0.06, 0.12),
    "neck": (0.0, 0.21, -0.03),
    "left_collar": (0.07, 0.12, 0.0),
    "right_collar": (-0.07, 0.12, 0.0),
    "head": (0.0, 0.09, 0.05),
    "left_shoulder": (0.11, 0.03, -0.01),
    "right_shoulder": (-0.11, 0.03, -0.01),
    "left_elbow": (0.26, 0.0, 0.0),
    "right_elbow": (-0.26, 0.0, 0.0),
    "left_wrist": (0.25, 0.0, 0.0),
    "right_wrist": (-0.25, 0.0, 0.0),
}
#: (22, 3) rest offsets from the parent joint [m], in JOINTS order
REST_OFFSETS = np.array([_REST[j] for j in JOINTS], dtype=np.float64)
#: hip to ankle of the mean adult [m]: thigh + shank rest offsets
LEG_LENGTH = float(np.linalg.norm(_REST["left_knee"]) + np.linalg.norm(_REST["left_ankle"]))

#: pelvis height of the rest skeleton standing on its feet [m] (hip + thigh + shank + foot drop)
REST_PELVIS_HEIGHT = float(
    -(REST_OFFSETS[1, 1] + REST_OFFSETS[4, 1] + REST_OFFSETS[7, 1] + REST_OFFSETS[10, 1])
)

#: bone scale that gives the rest skeleton the G1's standing pelvis height (drawn over the robot)
SCALE_TO_G1 = robot.DEFAULT_ROOT_HEIGHT / REST_PELVIS_HEIGHT

#: root orientation (wxyz) of a subject standing upright facing +x, the rest pose's natural placing
UPRIGHT_ROOT_WXYZ = rot.matrix_to_quat(np.array(layout.SMPLX_CANONICAL_TO_ZUP))

#: (parent, child) index pairs, one per bone
BONES: tuple[tuple[int, int], ...] = tuple((p, j) for j, p in enumerate(PARENTS) if p >= 0)


class SkeletonError(ValueError):
    """A body pose that cannot be posed (wrong shape, non-finite, not a rotation)."""


def joint_positions(
    body_pose: np.ndarray,
    root_quat_wxyz: np.ndarray,
    pelvis_pos: np.ndarray | None = None,
    scale: float = 1.0,
) -> np.ndarray:
    """World positions of the 22 joints, shape ``(..., 22, 3)``.

    ``body_pose``: ``(..., 21, 3)`` parent-relative axis-angles (SMPL-X / AMASS ``pose_body``);
    ``root_quat_wxyz``: ``(..., 4)`` the root's orientation in the Z-up world (AMASS
    ``root_orient``, as the message's ``root_orientation``); ``pelvis_pos``: ``(..., 3)`` where the
    pelvis is drawn (the message has no root translation); ``scale``: bone length factor.
    """
    aa = np.asarray(body_pose, dtype=np.float64)
    q_root = np.asarray(root_quat_wxyz, dtype=np.float64)
    if aa.shape[-2:] != (layout.NUM_SMPLX_JOINTS, 3):
        raise SkeletonError(
            f"body pose of shape {aa.shape}, want (..., {layout.NUM_SMPLX_JOINTS}, 3)"
        )
    if q_root.shape != aa.shape[:-2] + (4,):
        raise SkeletonError(
            f"root orientation of shape {q_root.shape}, want {aa.shape[:-2] + (4,)}"
        )
    if not (np.all(np.isfinite(aa)) and np.all(np.isfinite(q_root))):
        raise SkeletonError("body pose or root orientation has non-finite values")
    norm = np.linalg.norm(q_root, axis=-1)
    if np.any(np.abs(norm - 1.0) > 0.1):
        raise SkeletonError(f"root orientation is not a unit quaternion (norm {norm.min():.3f})")
    local = rot.quat_to_matrix(rot.axis_angle_to_quat(aa))  # (..., 21, 3, 3)
    glob = [rot.quat_to_matrix(q_root / norm[..., None])]  # (..., 3, 3) per joint
    pos = [np.zeros(aa.shape[:-2] + (3,))]
    for j in range(1, len(JOINTS)):
        p = PARENTS[j]
        pos.append(pos[p] + scale * np.einsum("...ab,b->...a", glob[p], REST_OFFSETS[j]))
        glob.append(glob[p] @ local[..., j - 1, :, :])
    out = np.stack(pos, axis=-2)
    if pelvis_pos is not None:
        out = out + np.asarray(pelvis_pos, dtype=np.float64)[..., None, :]
    return out
