"""Test helpers: a random-weights policy artifact with the real interface and sizes,
and reference messages built from arrays.

``make_test_artifact`` writes what ``m3imic-export`` writes — the weights of
a ``DeployedPolicy`` with the real encoder / actor sizes (in → 512 → 256 →
128 → 64 latent; [z ‖ 96] → 512 → 256 → 128 → 29, ELU) and complete
metadata — so tests and the benchmark exercise the node exactly as a trained
policy would. ``action_gain`` scales the output (small = calm robot).
``modality_offset`` makes the three modalities' commands clearly different
(used to test that a modality switch blends instead of jumping) with plain
layers: each encoder's last latent component is the constant ``modality -
1``, the actor carries it, shifted by +2 to stay positive through the ELUs,
on its first hidden unit of every layer, and the output adds ``offset *``
that component to every action.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn

from m3imic_core import artifact, layout, robot
from m3imic_core import rotations as rot
from m3imic_core.numpy_policy import ENCODERS


def _linear_stack(name: str, sizes: list[int]) -> dict[str, np.ndarray]:
    """torch's default Linear initialisation, as a ``<name>.<2k>.weight/bias`` state dict."""
    out = {}
    for k, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        lin = nn.Linear(a, b)
        out[f"{name}.{2 * k}.weight"] = lin.weight.detach().numpy().copy()
        out[f"{name}.{2 * k}.bias"] = lin.bias.detach().numpy().copy()
    return out


def random_policy_weights(
    hidden: tuple[int, ...] = (512, 256, 128),
    action_gain: float = 0.1,
    modality_offset: float = 0.0,
    seed: int = 0,
    reference_root_motion: bool = False,
    anchor_position_error: bool = False,
) -> dict[str, np.ndarray]:
    """A DeployedPolicy state dict with random weights (see the module docstring)."""
    torch.manual_seed(seed)
    z = layout.LATENT_DIM
    n_p = layout.proprioception_dim(reference_root_motion, anchor_position_error)
    w: dict[str, np.ndarray] = {}
    for m, name in zip(layout.MODALITIES, ENCODERS):
        w.update(_linear_stack(name, [layout.WINDOW_DIMS[m], *hidden, z]))
    sizes = [z + n_p, *hidden, robot.NUM_JOINTS]
    w.update(_linear_stack("mlp", sizes))
    last = 2 * (len(sizes) - 2)
    w[f"mlp.{last}.weight"] *= action_gain
    w[f"mlp.{last}.bias"] *= action_gain
    if modality_offset != 0.0:
        for i, name in enumerate(
            ENCODERS
        ):  # the modality tag: latent[-1] = i - 1, whatever the window
            k = 2 * len(hidden)
            w[f"{name}.{k}.weight"][-1] = 0.0
            w[f"{name}.{k}.bias"][-1] = float(i - 1)
        for k in range(
            len(sizes) - 2
        ):  # hidden unit 0 of each layer carries tag + 2 (> 0: ELU passes it)
            wt, b = w[f"mlp.{2 * k}.weight"], w[f"mlp.{2 * k}.bias"]
            wt[0] = 0.0
            wt[0, z - 1 if k == 0 else 0] = 1.0  # the tag itself, then the unit carrying it
            b[0] = 2.0 if k == 0 else 0.0
        wt, b = w[f"mlp.{last}.weight"], w[f"mlp.{last}.bias"]
        wt[:, 0] = modality_offset
        b -= 2.0 * modality_offset
    w["normalizer._mean"] = np.zeros(z + n_p, dtype=np.float32)
    w["normalizer._std"] = np.ones(z + n_p, dtype=np.float32)
    return w


def make_test_artifact(
    path: str | Path,
    seed: int = 0,
    hidden: tuple[int, ...] = (512, 256, 128),
    action_gain: float = 0.1,
    modality_offset: float = 0.0,
    target_limits: str = "soft",
    reference_root_motion: bool = False,
    anchor_position_error: bool = False,
) -> Path:
    """Write a random-weights policy artifact to ``path`` (see module docstring)."""
    weights = random_policy_weights(
        tuple(hidden),
        action_gain,
        modality_offset,
        seed,
        reference_root_motion,
        anchor_position_error,
    )
    provenance = {
        "source": "m3imic_controller.testing.make_test_artifact",
        "seed": seed,
        "trained": False,
        "action_gain": action_gain,
        "modality_offset": modality_offset,
    }
    artifact.save_artifact(
        path,
        weights,
        provenance,
        normalizer_eps=0.0,
        target_limits=target_limits,
        reference_root_motion=reference_root_motion,
        anchor_position_error=anchor_position_error,
    )
    return Path(path)


# ------------------------------------------------------- reference messages
# (m3imic_ros.references writes them; these fill in what a test leaves out)
def _root_quats(root_quat, n: int) -> np.ndarray:
    return np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)) if root_quat is None else np.atleast_2d(root_quat)


def _message(modality: str, stamp: float, frame_index: int, names, **arrays):
    from m3imic_ros.references import encode_reference

    return encode_reference(modality, stamp, frame_index, names=names, **arrays)


def robot_reference_msg(
    stamp: float,
    joint_pos: np.ndarray,
    root_quat: np.ndarray | None = None,
    joint_names=robot.JOINT_NAMES,
    frame_index: int = 0,
    root_lin_vel: np.ndarray | None = None,
):
    """m3imic_msgs/RobotReference with frames (n, 29), root orientations (n, 4) wxyz, the pelvis
    at the default height above the origin, moving at ``root_lin_vel`` (n, 3) if given."""
    q = np.atleast_2d(joint_pos)
    p = np.tile([0.0, 0.0, robot.DEFAULT_ROOT_HEIGHT], (len(q), 1))
    rq = _root_quats(root_quat, len(q))
    vel = {} if root_lin_vel is None else {"root_lin_vel": np.atleast_2d(root_lin_vel)}
    return _message(
        "robot", stamp, frame_index, joint_names, joint_pos=q, root_pos=p, root_quat=rq, **vel
    )


def human_reference_msg(
    stamp: float,
    pose_body: np.ndarray,
    root_quat_smplx: np.ndarray | None = None,
    joint_names=layout.SMPLX_BODY_JOINTS,
    frame_index: int = 0,
):
    """m3imic_msgs/HumanPoseReference; ``root_quat_smplx`` (n, 4) wxyz in the SMPL-X convention
    (default: a person standing upright facing +x)."""
    from m3imic_ros.references import SMPLX_CANONICAL_TO_ZUP

    aa = np.asarray(pose_body, dtype=np.float64).reshape(-1, layout.NUM_SMPLX_JOINTS, 3)
    if root_quat_smplx is None:
        root_quat_smplx = np.tile(rot.matrix_to_quat(SMPLX_CANONICAL_TO_ZUP), (len(aa), 1))
    rq = np.atleast_2d(root_quat_smplx)
    return _message("human", stamp, frame_index, joint_names, pose_body=aa, root_quat=rq)


def ee_reference_msg(
    stamp: float,
    ee_pos: np.ndarray,
    ee_quat: np.ndarray,
    root_quat: np.ndarray | None = None,
    link_names=robot.END_EFFECTOR_BODIES,
    frame_index: int = 0,
):
    """m3imic_msgs/EndEffectorReference with poses (n, 5, 3) / (n, 5, 4 wxyz) in the pelvis frame."""
    k = len(robot.END_EFFECTOR_BODIES)
    p = np.asarray(ee_pos, dtype=np.float64).reshape(-1, k, 3)
    q = np.asarray(ee_quat, dtype=np.float64).reshape(-1, k, 4)
    rq = _root_quats(root_quat, len(p))
    return _message("ee", stamp, frame_index, link_names, ee_pos=p, ee_quat=q, root_quat=rq)


def default_ee_pose() -> tuple[np.ndarray, np.ndarray]:
    """(5, 3), (5, 4) end-effector poses of the default standing pose, pelvis frame."""
    from m3imic_controller.safety import RobotKinematics

    return RobotKinematics().end_effector_poses(robot.DEFAULT_JOINT_POS)
