"""All training motions in flat PyTorch tensors, with window look-ups.

Clips of the paired dataset (``docs/interfaces.md``, "Training dataset")
are concatenated frame-wise so that gathering the reference of N
environments is one indexing operation: global frame = ``clip_start[c] +
clamp(t, 0, len - 1)``. Per-frame modality features are precomputed:

* ``robot``: joint positions (29)
* ``human``: SMPL-X body pose as 6D (21 x 6 = 126)
* ``ee``: 5 end-effector poses in the clip's root frame (15 + 30 = 45)
* ``root_motion``: the root's velocity in its pelvis frame and yaw rate (4), the optional
  proprioception term (``layout.ROOT_MOTION_TERM``)

Segments of 1 s (50 frames) index the curriculum.
"""

from __future__ import annotations

import fnmatch
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from m3imic_core import layout, robot
from m3imic_core import observations as obs
from m3imic_core.motion import open_npz

SEGMENT_FRAMES = 50  # 1 s at 50 fps

_REQUIRED = {
    "joint_pos": (robot.NUM_JOINTS,),
    "joint_vel": (robot.NUM_JOINTS,),
    "root_pos": (3,),
    "root_quat": (4,),
    "smplx_pose_body": (layout.NUM_SMPLX_JOINTS, 3),
    "ee_pos": (len(robot.END_EFFECTOR_BODIES), 3),
    "ee_quat": (len(robot.END_EFFECTOR_BODIES), 4),
    "body_pos_w": (len(robot.TRACKED_BODIES), 3),
    "body_quat_w": (len(robot.TRACKED_BODIES), 4),
    "body_lin_vel_w": (len(robot.TRACKED_BODIES), 3),
    "body_ang_vel_w": (len(robot.TRACKED_BODIES), 3),
}


class DatasetError(ValueError):
    """The dataset folder or one of its clips is unusable."""


@dataclass
class ClipArrays:
    """One clip's per-frame arrays (NumPy, the dataset's fields)."""

    name: str
    arrays: dict[str, np.ndarray]

    @property
    def num_frames(self) -> int:
        return int(self.arrays["joint_pos"].shape[0])


def load_clip_arrays(path: Path, name: str | None = None) -> ClipArrays:
    """Read and check one dataset clip (.npz)."""
    try:
        with open_npz(path, DatasetError) as d:
            arrays = {k: np.asarray(d[k], dtype=np.float64) for k in _REQUIRED if k in d.files}
    except DatasetError:
        raise
    except Exception as e:
        raise DatasetError(f"{path}: unreadable ({e})") from None
    missing = [k for k in _REQUIRED if k not in arrays]
    if missing:
        raise DatasetError(f"{path}: missing fields {missing}")
    T = arrays["joint_pos"].shape[0]
    for k, shape in _REQUIRED.items():
        if arrays[k].shape != (T, *shape):
            raise DatasetError(
                f"{path}: field {k} has shape {arrays[k].shape}, expected {(T, *shape)}"
            )
        if not np.all(np.isfinite(arrays[k])):
            raise DatasetError(f"{path}: field {k} has non-finite values")
    if T < 2:
        raise DatasetError(f"{path}: {T} frames")
    return ClipArrays(name or path.stem, arrays)


def read_manifest(folder: Path) -> dict:
    p = Path(folder) / "manifest.json"
    if not p.is_file():
        raise DatasetError(
            f"{folder}: no manifest.json — build the dataset with `m3imic-data build`"
        )
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise DatasetError(f"{p}: invalid JSON ({e})") from None


class MotionLibrary:
    """Reference motions of one split, on one device."""

    def __init__(self, clips: list[ClipArrays], device: str = "cpu"):
        if not clips:
            raise DatasetError("no clips to train on")
        self.device = device
        self.clip_names = [c.name for c in clips]
        lengths = np.array([c.num_frames for c in clips])
        starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])

        def cat(key: str) -> torch.Tensor:
            a = np.concatenate([c.arrays[key] for c in clips], axis=0)
            return torch.as_tensor(a, dtype=torch.float32, device=device)

        self.clip_start = torch.as_tensor(starts, device=device)
        self.clip_len = torch.as_tensor(lengths, device=device)
        self.joint_pos = cat("joint_pos")
        self.joint_vel = cat("joint_vel")
        self.root_pos = cat("root_pos")
        self.root_quat = cat("root_quat")
        self.body_pos_w = cat("body_pos_w")
        self.body_quat_w = cat("body_quat_w")
        self.body_lin_vel_w = cat("body_lin_vel_w")
        self.body_ang_vel_w = cat("body_ang_vel_w")
        human_aa = cat("smplx_pose_body")
        # per-frame modality features, computed once with the deployment code
        self.human_feat = obs.human_window(human_aa.reshape(-1, 1, layout.NUM_SMPLX_JOINTS, 3))
        self.ee_feat = obs.ee_frame(cat("ee_pos"), cat("ee_quat"))
        self.robot_feat = self.joint_pos
        anchor = robot.TRACKED_BODIES.index(robot.ANCHOR_BODY)
        self.root_motion_feat = obs.root_motion_frame(
            self.root_quat, self.body_lin_vel_w[:, anchor], self.body_ang_vel_w[:, anchor]
        )
        # 1 s segments for the curriculum
        seg_clip, seg_start = [], []
        for c, n in enumerate(lengths):
            for s in range(0, max(int(n) - 1, 1), SEGMENT_FRAMES):
                seg_clip.append(c)
                seg_start.append(s)
        self.seg_clip = torch.as_tensor(seg_clip, device=device)
        self.seg_start = torch.as_tensor(seg_start, device=device)
        self.seg_len = torch.minimum(
            torch.full_like(self.seg_start, SEGMENT_FRAMES),
            self.clip_len[self.seg_clip] - 1 - self.seg_start,
        ).clamp_min(1)

    # ---------------------------------------------------------------- build
    @classmethod
    def from_folder(
        cls,
        folder: str | Path,
        split: str | None = "train",
        device: str = "cpu",
        max_clips: int | None = None,
        names: list[str] | None = None,
    ) -> MotionLibrary:
        """Load the clips of ``split`` ("train", "test" or None for all) from a dataset folder."""
        folder = Path(folder)
        manifest = read_manifest(folder)
        entries = [e for e in manifest.get("clips", []) if split is None or e.get("split") == split]
        if names:  # ids, names or shell-style patterns ("amp_WalkandRun_*")
            entries = [
                e
                for e in entries
                if any(fnmatch.fnmatch(e["id"], n) or e.get("name") == n for n in names)
            ]
        entries = [e for e in entries if "failed" not in e.get("flags", [])]
        if max_clips:
            entries = entries[:max_clips]
        if not entries:
            raise DatasetError(f"{folder}: no usable clips in split {split!r}")
        clips = [load_clip_arrays(folder / "clips" / f"{e['id']}.npz", e["id"]) for e in entries]
        return cls(clips, device)

    # --------------------------------------------------------------- lookup
    @property
    def num_clips(self) -> int:
        return len(self.clip_names)

    @property
    def num_segments(self) -> int:
        return int(self.seg_clip.numel())

    @property
    def num_frames(self) -> int:
        return int(self.joint_pos.shape[0])

    def frame_index(self, clip: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """Global frame index of local frame ``t`` (clamped) of ``clip``."""
        last = self.clip_len[clip] - 1
        return self.clip_start[clip] + torch.minimum(t.clamp_min(0), last)

    def window_index(self, clip: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """(B, H) global frame indices of the reference window at ``t``."""
        local = obs.window_frame_indices(t, self.clip_len[clip])
        return self.clip_start[clip][:, None] + local

    def windows(self, clip: torch.Tensor, t: torch.Tensor) -> dict[str, torch.Tensor]:
        """Flattened reference windows of all three modalities, (B, D_m) each, and of the root
        motion, (B, 40)."""
        idx = self.window_index(clip, t)
        B = idx.shape[0]
        return {
            "robot": self.robot_feat[idx].reshape(B, -1),
            "human": self.human_feat[idx].reshape(B, -1),
            "ee": self.ee_feat[idx].reshape(B, -1),
            "root_motion": self.root_motion_feat[idx].reshape(B, -1),
        }
