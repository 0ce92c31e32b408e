"""Test helpers: a random-weights policy artifact with the real interface and sizes,
and reference messages built from arrays.

``make_test_artifact`` writes what ``m3imic-export`` writes — a TorchScript
module ``forward(window (1, D_m), proprio (1, 96), modality) -> (1, 29)``,
``encode(window, modality) -> (1, 64)`` and ``act(latent, proprio) -> (1, 29)``
(``forward == act(encode(...))``) with the real encoder / actor sizes
(in → 512 → 256 → 128 → 64 latent; [z ‖ 96] → 512 → 256 → 128 → 29, ELU)
and complete metadata — so tests and the benchmark exercise the node
exactly as a trained policy would, without one existing yet.
``action_gain`` scales the output (small = calm robot); ``modality_offset``
adds ``offset * (modality - 1)`` to every action, which makes the three
modalities' commands clearly different (used to test that a modality switch
blends instead of jumping): as ``act`` has no modality argument, the
encoder then writes ``modality - 1`` into the last latent component and
``act`` adds ``offset *`` that component. ``legacy=True`` writes an
artifact as exported before ``act`` existed (``forward`` and ``encode``
only, no ``interface`` entry in the metadata), to test the fallback.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from torch import nn

from m3imic_core import artifact, layout, robot
from m3imic_core import rotations as rot


def _mlp(sizes: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(nn.ELU())
    return nn.Sequential(*layers)


class RandomPolicy(nn.Module):
    """Encoders per modality + actor, random weights, the artifact's interface."""

    def __init__(self, hidden: tuple[int, ...], action_gain: float, modality_offset: float):
        super().__init__()
        z = layout.LATENT_DIM
        self.enc_robot = _mlp([layout.WINDOW_DIMS["robot"], *hidden, z])
        self.enc_human = _mlp([layout.WINDOW_DIMS["human"], *hidden, z])
        self.enc_ee = _mlp([layout.WINDOW_DIMS["ee"], *hidden, z])
        self.actor = _mlp([z + layout.PROPRIOCEPTION_DIM, *hidden, robot.NUM_JOINTS])
        self.register_buffer("obs_mean", torch.zeros(layout.PROPRIOCEPTION_DIM))
        self.register_buffer("obs_std", torch.ones(layout.PROPRIOCEPTION_DIM))
        self.action_gain = float(action_gain)
        self.modality_offset = float(modality_offset)

    @torch.jit.export
    def encode(self, window: torch.Tensor, modality: int) -> torch.Tensor:
        if modality == 0:
            z = self.enc_robot(window)
        elif modality == 1:
            z = self.enc_human(window)
        else:
            z = self.enc_ee(window)
        if self.modality_offset != 0.0:  # the modality tag act() turns into the offset (module docstring)
            z = torch.cat([z[:, :-1], torch.full_like(z[:, -1:], float(modality - 1))], dim=-1)
        return z

    @torch.jit.export
    def act(self, latent: torch.Tensor, proprio: torch.Tensor) -> torch.Tensor:
        p = (proprio - self.obs_mean) / self.obs_std
        a = self.action_gain * self.actor(torch.cat([latent, p], dim=-1))
        if self.modality_offset != 0.0:
            a = a + self.modality_offset * latent[:, -1:]
        return a

    def forward(self, window: torch.Tensor, proprio: torch.Tensor, modality: int) -> torch.Tensor:
        return self.act(self.encode(window, modality), proprio)


class LegacyPolicy(nn.Module):
    """``RandomPolicy`` behind the interface of artifacts exported before ``act``: forward and encode only."""

    def __init__(self, policy: RandomPolicy):
        super().__init__()
        self.policy = policy

    @torch.jit.export
    def encode(self, window: torch.Tensor, modality: int) -> torch.Tensor:
        return self.policy.encode(window, modality)

    def forward(self, window: torch.Tensor, proprio: torch.Tensor, modality: int) -> torch.Tensor:
        return self.policy(window, proprio, modality)


def make_test_artifact(
    path: str | Path,
    seed: int = 0,
    hidden: tuple[int, ...] = (512, 256, 128),
    action_gain: float = 0.1,
    modality_offset: float = 0.0,
    legacy: bool = False,
) -> Path:
    """Write a random-weights policy artifact to ``path`` (see module docstring).

    The same ``seed`` gives the same weights with and without ``legacy``, so the two compute the same.
    """
    torch.manual_seed(seed)
    policy = RandomPolicy(tuple(hidden), action_gain, modality_offset).eval()
    module = torch.jit.script(LegacyPolicy(policy).eval() if legacy else policy)
    provenance = {"source": "m3imic_controller.testing.make_test_artifact", "seed": seed, "trained": False,
                  "action_gain": action_gain, "modality_offset": modality_offset}  # fmt: skip
    meta = artifact.save_artifact(path, module, provenance)
    if legacy:  # rewrite the metadata as the exporter did before it recorded the interface
        del meta["interface"]
        torch.jit.save(module, str(path), _extra_files={artifact.METADATA_FILE: json.dumps(meta, indent=1)})
    return Path(path)


# ------------------------------------------------------- reference messages
def _quat_msg(q_wxyz):
    from geometry_msgs.msg import Quaternion

    x, y, z, w = (float(v) for v in rot.wxyz_to_xyzw(np.asarray(q_wxyz, dtype=np.float64)))
    return Quaternion(x=x, y=y, z=z, w=w)


def _header(stamp: float):
    from std_msgs.msg import Header
    from builtin_interfaces.msg import Time

    sec = int(np.floor(stamp))
    return Header(stamp=Time(sec=sec, nanosec=int(round((stamp - sec) * 1e9)) % 1_000_000_000), frame_id="world")


def robot_reference_msg(stamp: float, joint_pos: np.ndarray, root_quat: np.ndarray | None = None,
                        joint_names=robot.JOINT_NAMES, frame_index: int = 0):  # fmt: skip
    """m3imic_msgs/RobotReference with frames (n, 29) and root orientations (n, 4) wxyz."""
    from geometry_msgs.msg import Point, Pose
    from m3imic_msgs.msg import RobotJointFrame, RobotReference

    joint_pos = np.atleast_2d(joint_pos)
    rq = np.tile([1.0, 0, 0, 0], (len(joint_pos), 1)) if root_quat is None else np.atleast_2d(root_quat)
    frames = [
        RobotJointFrame(positions=[float(v) for v in q], root_pose=Pose(position=Point(z=robot.DEFAULT_ROOT_HEIGHT), orientation=_quat_msg(r)))
        for q, r in zip(joint_pos, rq)
    ]
    return RobotReference(header=_header(stamp), frame_index=frame_index, frame_dt=layout.FRAME_DT,
                          joint_names=list(joint_names), frames=frames)  # fmt: skip


def human_reference_msg(stamp: float, pose_body: np.ndarray, root_quat_smplx: np.ndarray | None = None,
                        joint_names=layout.SMPLX_BODY_JOINTS, frame_index: int = 0):  # fmt: skip
    """m3imic_msgs/HumanPoseReference; ``root_quat_smplx`` (n, 4) wxyz in the SMPL-X convention
    (default: a person standing upright facing +x)."""
    from geometry_msgs.msg import Vector3
    from m3imic_msgs.msg import HumanPoseFrame, HumanPoseReference

    from m3imic_controller.reference_inputs import SMPLX_CANONICAL_TO_ZUP

    pose_body = np.asarray(pose_body, dtype=np.float64).reshape(-1, layout.NUM_SMPLX_JOINTS, 3)
    if root_quat_smplx is None:
        root_quat_smplx = np.tile(rot.matrix_to_quat(SMPLX_CANONICAL_TO_ZUP), (len(pose_body), 1))
    frames = [
        HumanPoseFrame(body_pose=[Vector3(x=float(a[0]), y=float(a[1]), z=float(a[2])) for a in f], root_orientation=_quat_msg(r))
        for f, r in zip(pose_body, np.atleast_2d(root_quat_smplx))
    ]
    return HumanPoseReference(header=_header(stamp), frame_index=frame_index, frame_dt=layout.FRAME_DT,
                              joint_names=list(joint_names), frames=frames)  # fmt: skip


def ee_reference_msg(stamp: float, ee_pos: np.ndarray, ee_quat: np.ndarray, root_quat: np.ndarray | None = None,
                     link_names=robot.END_EFFECTOR_BODIES, frame_index: int = 0):  # fmt: skip
    """m3imic_msgs/EndEffectorReference with poses (n, 5, 3) / (n, 5, 4 wxyz) in the pelvis frame."""
    from geometry_msgs.msg import Point, Pose
    from m3imic_msgs.msg import EndEffectorFrame, EndEffectorReference

    ee_pos = np.asarray(ee_pos, dtype=np.float64).reshape(-1, len(robot.END_EFFECTOR_BODIES), 3)
    ee_quat = np.asarray(ee_quat, dtype=np.float64).reshape(-1, len(robot.END_EFFECTOR_BODIES), 4)
    rq = np.tile([1.0, 0, 0, 0], (len(ee_pos), 1)) if root_quat is None else np.atleast_2d(root_quat)
    frames = [
        EndEffectorFrame(
            poses=[Pose(position=Point(x=float(p[0]), y=float(p[1]), z=float(p[2])), orientation=_quat_msg(q)) for p, q in zip(fp, fq)],
            root_orientation=_quat_msg(r),
        )
        for fp, fq, r in zip(ee_pos, ee_quat, rq)
    ]
    return EndEffectorReference(header=_header(stamp), frame_index=frame_index, frame_dt=layout.FRAME_DT,
                                link_names=list(link_names), frames=frames)  # fmt: skip


def default_ee_pose() -> tuple[np.ndarray, np.ndarray]:
    """(5, 3), (5, 4) end-effector poses of the default standing pose, pelvis frame."""
    from m3imic_controller.safety import RobotKinematics

    return RobotKinematics().end_effector_poses(robot.DEFAULT_JOINT_POS)
