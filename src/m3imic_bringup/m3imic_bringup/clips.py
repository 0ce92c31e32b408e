"""The demo's reference clip: one G1 motion as every node and the metrics see it.

A G1 clip file (registry npz, 36-column CSV, ``m3imic_clip_v1`` npz) is
resampled to 50 fps and turned into the dataset's arrays by the data
pipeline's own functions (``m3imic_train.data.kinematics.clip_arrays`` and
``smplx.smplx_from_g1``, as ``m3imic-data build`` does), so the ROS-side
metrics compare against exactly the reference bodies training uses. For the
human modality the G1-derived SMPL-X pose is written as an AMASS-format file
that ``smplx_node`` plays.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from m3imic_core import motion, robot
from m3imic_core import rotations as rot


def resolve_clip(clip: str | Path | None) -> Path:
    """A clip file: '' / None = the registry default; a registry-relative name; or a path."""
    if not clip:
        return motion.default_clip_path()
    p = Path(clip).expanduser()
    if p.is_file():
        return p.resolve()
    reg = motion.registry_clip_dir() / str(clip)
    if reg.is_file():
        return reg
    raise FileNotFoundError(
        f"clip {clip!r}: no such file, and not a clip of the registry {motion.registry_clip_dir()} "
        f"(e.g. {motion.DEFAULT_CLIP})"
    )


@dataclass
class ReferenceClip:
    """A G1 clip at 50 fps with the dataset's arrays (``docs/interfaces.md``, training dataset)."""

    path: Path
    name: str
    arrays: dict[str, np.ndarray]

    @classmethod
    def load(
        cls, clip: str | Path | None = None, csv_fps: float = 60.0, model=None
    ) -> ReferenceClip:
        from m3imic_core import scene
        from m3imic_train.data import kinematics, smplx

        path = resolve_clip(clip)
        mc = motion.load_clip(path, fps=csv_fps if path.suffix.lower() == ".csv" else None)
        mc = mc.resample(robot.MOTION_FPS)
        model = model if model is not None else scene.load_model()
        arr = kinematics.clip_arrays(model, mc)
        arr["smplx_pose_body"], arr["smplx_root_orient"] = smplx.smplx_from_g1(
            model, arr["all_body_quat_w"]
        )
        arr = {k: v for k, v in arr.items() if not k.startswith("all_")}
        return cls(path, mc.name or path.stem, arr)

    @property
    def num_frames(self) -> int:
        return int(self.arrays["joint_pos"].shape[0])

    @property
    def duration(self) -> float:
        return (self.num_frames - 1) / robot.MOTION_FPS

    def start_pose(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Root position, root quaternion (wxyz) and joints (clamped to the joint range) of frame 0.

        The reference-state initialisation of training, without noise and at
        rest: the demo resets the simulated robot here before tracking starts.
        """
        a = self.arrays
        lim = robot.JOINT_LIMITS
        q = np.clip(a["joint_pos"][0], lim[:, 0], lim[:, 1])
        return a["root_pos"][0].copy(), rot.quat_normalize(a["root_quat"][0]), q

    def write_amass(self, path: str | Path) -> Path:
        """The G1-derived SMPL-X motion as an AMASS-format npz (for ``smplx_node``); its ``trans`` is the
        G1's pelvis, so the node plays it with ``root_velocity_scale:=1``."""
        from m3imic_reference import amass

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        a = self.arrays
        amass.save_amass(
            path, a["smplx_pose_body"], a["smplx_root_orient"], a["root_pos"], robot.MOTION_FPS
        )
        return path

    def frame(self, f: int) -> dict[str, np.ndarray]:
        """Reference quantities the metrics need at frame ``f`` (clamped to the clip, like training)."""
        f = int(np.clip(f, 0, self.num_frames - 1))
        a = self.arrays
        return {k: a[k][f] for k in ("body_pos_w", "body_quat_w", "body_lin_vel_w", "joint_pos")}
