"""Dataset arrays of a G1 clip: joint velocities, tracked-body poses and
velocities by forward kinematics, end effectors in the root frame.

Velocities are central finite differences at the clip rate (one-sided at the
ends), the same estimate for every source, so a registry clip and a
retargeted BVH clip carry comparable ``joint_vel`` / ``body_*_vel_w``.
"""

from __future__ import annotations

import mujoco
import numpy as np

from m3imic_core import motion, robot
from m3imic_core import rotations as rot
from m3imic_core.velocities import angular_velocity_world, finite_difference


def clip_arrays(model: mujoco.MjModel, clip: motion.MotionClip) -> dict[str, np.ndarray]:
    """All robot-side dataset fields of ``clip`` (must already be at its final rate).

    Returns ``joint_pos, joint_vel, root_pos, root_quat, ee_pos, ee_quat,
    body_pos_w, body_quat_w, body_lin_vel_w, body_ang_vel_w`` plus
    ``all_body_quat_w`` (every model body, for the SMPL-X derivation; not
    written to the dataset).
    """
    dt = 1.0 / clip.fps
    pos, quat = motion.forward_kinematics(model, clip)  # (T, 30, 3/4) model body order
    tracked = motion.body_indices(model, robot.TRACKED_BODIES)
    ee = motion.body_indices(model, robot.END_EFFECTOR_BODIES)
    root_pos, root_quat = pos[:, 0], quat[:, 0]  # the free-joint body is the pelvis
    rq = np.broadcast_to(root_quat[:, None], (clip.num_frames, len(ee), 4))
    ee_pos = rot.quat_apply_inverse(rq, pos[:, ee] - root_pos[:, None])
    ee_quat = rot.quat_normalize(rot.quat_mul(rot.quat_conjugate(rq), quat[:, ee]))
    bq = quat[:, tracked]
    return {
        "joint_pos": clip.joint_pos,
        "joint_vel": finite_difference(clip.joint_pos, dt),
        "root_pos": root_pos,
        "root_quat": root_quat,
        "ee_pos": ee_pos,
        "ee_quat": ee_quat,
        "body_pos_w": pos[:, tracked],
        "body_quat_w": bq,
        "body_lin_vel_w": finite_difference(pos[:, tracked], dt),
        "body_ang_vel_w": angular_velocity_world(bq, dt),
        "all_body_pos_w": pos,
        "all_body_quat_w": quat,
    }
