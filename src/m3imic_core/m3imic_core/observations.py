"""Observation terms of the M3imic policy, batched in PyTorch.

The training environment calls these on (num_envs, ...) tensors; the policy
node calls the very same functions on a batch of one. That is how deployment
is guaranteed to feed the network what it was trained on. Sizes and order
are fixed by :mod:`m3imic_core.layout`.

Frames: ``*_w`` world, ``*_b`` robot anchor (pelvis) frame. Quaternions wxyz.
"""

from __future__ import annotations

import numpy as np
import torch

from m3imic_core import layout
from m3imic_core import rotations as npr
from m3imic_core import torch_rotations as tr


def window_frame_indices(t: torch.Tensor, num_frames: torch.Tensor | int) -> torch.Tensor:
    """(B,) current frame -> (B, H) frame indices t + 0, 2, ..., 18, clamped to the clip."""
    offs = torch.tensor(layout.WINDOW_OFFSETS, device=t.device, dtype=torch.long)
    idx = t.long()[:, None] + offs[None, :]
    last = torch.as_tensor(num_frames, device=t.device).long() - 1
    return torch.minimum(idx, last.reshape(-1, 1) if last.ndim else last)


# ----------------------------------------------------------- modality windows
def robot_window(joint_pos: torch.Tensor) -> torch.Tensor:
    """(B, H, 29) reference joint positions (rad) -> (B, 290)."""
    return joint_pos.reshape(joint_pos.shape[0], -1)


def human_window(pose_body_aa: torch.Tensor) -> torch.Tensor:
    """(B, H, 21, 3) SMPL-X axis-angle -> (B, 1260) of 6D rotations."""
    return tr.axis_angle_to_6d(pose_body_aa).reshape(pose_body_aa.shape[0], -1)


def human_window_from_6d(pose_body_6d: torch.Tensor) -> torch.Tensor:
    """(B, H, 21, 6) SMPL-X 6D (as stored in the dataset) -> (B, 1260)."""
    return pose_body_6d.reshape(pose_body_6d.shape[0], -1)


def to_root_frame(
    body_pos_w: torch.Tensor,
    body_quat_w: torch.Tensor,
    root_pos_w: torch.Tensor,
    root_quat_w: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Bodies (..., K, 3/4) in world -> in the root frame given root (..., 3/4)."""
    rq = root_quat_w.unsqueeze(-2).expand(body_quat_w.shape)
    pos = tr.quat_apply_inverse(rq, body_pos_w - root_pos_w.unsqueeze(-2))
    quat = tr.quat_mul(tr.quat_conjugate(rq), body_quat_w)
    return pos, quat


def ee_frame(ee_pos_r: torch.Tensor, ee_quat_r: torch.Tensor) -> torch.Tensor:
    """(..., 5, 3), (..., 5, 4) root-frame poses -> (..., 45): 15 positions then 30 6D values."""
    lead = ee_pos_r.shape[:-2]
    return torch.cat(
        [ee_pos_r.reshape(*lead, -1), tr.quat_to_6d(ee_quat_r).reshape(*lead, -1)], dim=-1
    )


def ee_window(ee_pos_r: torch.Tensor, ee_quat_r: torch.Tensor) -> torch.Tensor:
    """(B, H, 5, 3), (B, H, 5, 4) -> (B, 450)."""
    return ee_frame(ee_pos_r, ee_quat_r).reshape(ee_pos_r.shape[0], -1)


# ------------------------------------------------------ reference root motion
def root_motion_frame(
    root_quat_w: torch.Tensor, lin_vel_w: torch.Tensor, ang_vel_w: torch.Tensor
) -> torch.Tensor:
    """(..., 4), (..., 3), (..., 3) reference root -> (..., 4): linear velocity in its own pelvis
    frame, then the world yaw rate. Invariant to where the reference stands and which way it faces,
    so a clip, an AMASS file and a live rig give the same numbers for the same motion."""
    return torch.cat([tr.quat_apply_inverse(root_quat_w, lin_vel_w), ang_vel_w[..., 2:3]], dim=-1)


def root_motion_window(
    root_quat_w: torch.Tensor, lin_vel_w: torch.Tensor, ang_vel_w: torch.Tensor
) -> torch.Tensor:
    """(B, H, 4/3/3) -> (B, 40): :func:`root_motion_frame` of every window frame, frame-major."""
    return root_motion_frame(root_quat_w, lin_vel_w, ang_vel_w).reshape(root_quat_w.shape[0], -1)


def root_motion_window_numpy(
    root_quat_w: np.ndarray, lin_vel_w: np.ndarray, ang_vel_w: np.ndarray
) -> np.ndarray:
    """:func:`root_motion_window` for one window (H, 4/3/3) in NumPy (float64) -> (40,)."""
    v_b = npr.quat_apply_inverse(root_quat_w, lin_vel_w)
    return np.concatenate([v_b, ang_vel_w[:, 2:3]], axis=-1).reshape(-1)


# ------------------------------------------------------------ proprioception
def orientation_error_6d(robot_quat_w: torch.Tensor, ref_quat_w: torch.Tensor) -> torch.Tensor:
    """6D of R_robot^-1 R_ref."""
    return tr.quat_to_6d(tr.quat_mul(tr.quat_conjugate(robot_quat_w), ref_quat_w))


def proprioception(
    robot_quat_w: torch.Tensor,
    ref_root_quat_w: torch.Tensor,
    ang_vel_b: torch.Tensor,
    joint_pos_rel: torch.Tensor,
    joint_vel: torch.Tensor,
    last_action: torch.Tensor,
) -> torch.Tensor:
    """The actor's 96 proprioceptive values, in ``layout.PROPRIOCEPTION_TERMS`` order."""
    return torch.cat(
        [
            orientation_error_6d(robot_quat_w, ref_root_quat_w),
            ang_vel_b,
            joint_pos_rel,
            joint_vel,
            last_action,
        ],
        dim=-1,
    )


_PROPRIO_SLICES = layout.term_slices(layout.PROPRIOCEPTION_TERMS)


def proprioception_numpy(
    robot_quat_w: np.ndarray,
    ref_root_quat_w: np.ndarray,
    ang_vel_b: np.ndarray,
    joint_pos_rel: np.ndarray,
    joint_vel: np.ndarray,
    last_action: np.ndarray,
    out: np.ndarray,
) -> np.ndarray:
    """:func:`proprioception` for one robot, in NumPy, written into ``out`` (96,) (e.g. float32).

    The deployed policy's per-tick call. At batch one torch's per-operation dispatch is the cost, not
    the arithmetic: the ~15 tiny operations of ``proprioception`` took 0.60 ms p50 per 20 ms tick on
    the project's machine (traced), more than the actor network; these NumPy twins (the same rotation
    formulas of :mod:`m3imic_core.rotations`, in float64, rounded once into ``out``) take 0.26 ms there
    (0.04 ms called back to back). Terms
    and order come from ``layout.PROPRIOCEPTION_TERMS``; a test checks agreement with
    :func:`proprioception` to float32 rounding.
    """
    s = _PROPRIO_SLICES
    out[s["anchor_orientation_error_6d"]] = npr.quat_to_6d(
        npr.quat_mul(npr.quat_conjugate(robot_quat_w), ref_root_quat_w)
    )
    out[s["base_angular_velocity"]] = ang_vel_b
    out[s["joint_position_rel"]] = joint_pos_rel
    out[s["joint_velocity"]] = joint_vel
    out[s["last_action"]] = last_action
    return out


def proprioception_noise_scale(
    dtype=torch.float32, reference_root_motion: bool = False, anchor_position_error: bool = False
) -> torch.Tensor:
    """(96,) (+40 root motion, +3 anchor error) half-widths of the uniform observation noise."""
    parts = [
        torch.full((size,), layout.PROPRIOCEPTION_NOISE[name], dtype=dtype)
        for name, size in layout.proprioception_terms(reference_root_motion, anchor_position_error)
    ]
    return torch.cat(parts)


def anchor_position_error(
    robot_root_pos_w: torch.Tensor, robot_root_quat_w: torch.Tensor, ref_root_pos_w: torch.Tensor
) -> torch.Tensor:
    """(B, 3) the reference pelvis relative to the robot's, in the robot pelvis frame: how far
    behind (or beside) the reference the robot is. The critic's first term; the actor's with the
    ``anchor_position_error`` option."""
    return tr.quat_apply_inverse(robot_root_quat_w, ref_root_pos_w - robot_root_pos_w)


def privileged(
    robot_root_pos_w: torch.Tensor,
    robot_root_quat_w: torch.Tensor,
    ref_root_pos_w: torch.Tensor,
    ref_root_quat_w: torch.Tensor,
    body_pos_w: torch.Tensor,
    body_quat_w: torch.Tensor,
    lin_vel_b: torch.Tensor,
    ang_vel_b: torch.Tensor,
    joint_pos_rel: torch.Tensor,
    joint_vel: torch.Tensor,
    last_action: torch.Tensor,
) -> torch.Tensor:
    """The critic's 231 privileged values, in ``layout.PRIVILEGED_TERMS`` order."""
    B = robot_root_pos_w.shape[0]
    anchor_err = anchor_position_error(robot_root_pos_w, robot_root_quat_w, ref_root_pos_w)
    bpos, bquat = to_root_frame(body_pos_w, body_quat_w, robot_root_pos_w, robot_root_quat_w)
    return torch.cat(
        [
            anchor_err,
            orientation_error_6d(robot_root_quat_w, ref_root_quat_w),
            bpos.reshape(B, -1),
            tr.quat_to_6d(bquat).reshape(B, -1),
            lin_vel_b,
            ang_vel_b,
            tr.projected_gravity(robot_root_quat_w),
            joint_pos_rel,
            joint_vel,
            last_action,
        ],
        dim=-1,
    )
