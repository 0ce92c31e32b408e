"""SMPL-X body motion from AMASS-format ``.npz`` files, validated and at 50 fps.

Fields read (AMASS SMPL-X release; SMPL+H spellings accepted where noted):

* ``pose_body`` (N, 63) or (N, 21, 3): the 21 body joints of
  ``m3imic_core.layout.SMPLX_BODY_JOINTS``, parent-relative axis-angle, rad.
  If absent, ``poses`` (N, >= 66) is used: columns 0:3 root, 3:66 body.
* ``root_orient`` (N, 3): global root orientation, axis-angle (else ``poses[:, :3]``).
* ``trans`` (N, 3): root translation, m.
* ``mocap_frame_rate`` (scalar; ``mocap_framerate`` in SMPL+H files), fps.
* ``betas`` (optional, (B,)): body shape, checked for finite values only
  (the policy encodes pose, not shape).

AMASS worlds are Z-up; a Y-up file is converted with ``up_axis="y"``
(a +90 deg rotation about x takes +y to +z).

Resampling to 50 fps interpolates every joint rotation with slerp on
quaternions: linear interpolation of axis-angle vectors is wrong whenever a
rotation crosses the pi boundary (the vector flips) and shortens every
other interpolated rotation.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from m3imic_core import human_skeleton, layout, motion, robot
from m3imic_core import rotations as rot

NUM_BODY_JOINTS = layout.NUM_SMPLX_JOINTS  # 21
#: axis-angle norms above this are not a rotation anybody meant (degrees stored as radians?)
MAX_ROTATION_ANGLE = 2.0 * np.pi + 1e-3
#: translations above this (m) are not a human in a capture volume (millimetres?)
MAX_TRANSLATION = 1000.0
#: the G1's hip roll to knee to ankle roll [m] in its MJCF, as the retargeting measures it (a test
#: checks it on the model)
G1_LEG_LENGTH = 0.624
#: human pelvis velocity -> the G1's: the leg-length ratio the retargeting scales paths by, with the
#: mean adult's legs (m3imic_core.human_skeleton) for a subject of unknown size
G1_TO_HUMAN_LEG_RATIO = G1_LEG_LENGTH / human_skeleton.LEG_LENGTH
_Y_UP_TO_Z_UP = np.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0])  # +90 deg about x, wxyz


class AmassFormatError(ValueError):
    """An AMASS-format file is malformed; the message names the file and the problem."""


@dataclass
class SmplxMotion:
    """SMPL-X body motion at a fixed rate; rotations stored as unit quaternions (wxyz).

    Attributes:
        fps: frames per second.
        body_quat: (T, 21, 4) parent-relative joint rotations, SMPLX_BODY_JOINTS order.
        root_quat: (T, 4) root (pelvis) orientation in the Z-up world.
        trans: (T, 3) root translation in the Z-up world, m.
        betas: body shape (unused by the policy), or None.
    """

    fps: float
    body_quat: np.ndarray
    root_quat: np.ndarray
    trans: np.ndarray
    betas: np.ndarray | None = None
    name: str = "motion"
    source: str = ""

    @property
    def num_frames(self) -> int:
        return int(self.root_quat.shape[0])

    @property
    def duration(self) -> float:
        return (self.num_frames - 1) / self.fps

    def pose_body(self) -> np.ndarray:
        """(T, 21, 3) axis-angle, rad, angles in [0, pi] (as the message carries them)."""
        return rot.quat_to_axis_angle(self.body_quat)

    def resample(self, fps: float = robot.MOTION_FPS) -> SmplxMotion:
        """The motion at ``fps``: slerp on every rotation, linear on translation."""
        if abs(fps - self.fps) < 1e-9 or self.num_frames == 1:
            return replace(self, fps=float(fps))
        n = int(np.floor(self.duration * fps + 1e-9)) + 1
        src = np.arange(n) * (self.fps / fps)  # fractional source frame of every output frame
        i0 = np.clip(np.floor(src).astype(int), 0, self.num_frames - 1)
        i1 = np.minimum(i0 + 1, self.num_frames - 1)
        a = np.where(i1 > i0, src - i0, 0.0)
        return replace(
            self,
            fps=float(fps),
            body_quat=rot.quat_slerp(self.body_quat[i0], self.body_quat[i1], a[:, None]),
            root_quat=rot.quat_slerp(self.root_quat[i0], self.root_quat[i1], a),
            trans=(1 - a[:, None]) * self.trans[i0] + a[:, None] * self.trans[i1],
        )


def _fail(path: Path, problem: str) -> None:
    raise AmassFormatError(f"{path}: {problem}")


def _finite(path: Path, name: str, a: np.ndarray) -> None:
    bad = np.argwhere(~np.isfinite(a))
    if bad.size:
        _fail(path, f"{name} has a NaN or infinite value at frame {bad[0][0]}")


def load_amass(path: str | os.PathLike, up_axis: str = "z") -> SmplxMotion:
    """Read and validate an AMASS-format SMPL-X file (at its own frame rate)."""
    path = Path(path)
    if up_axis not in ("z", "y"):
        raise ValueError(f"up_axis must be 'z' or 'y', got {up_axis!r}")
    if not path.is_file():
        _fail(path, "no such file")
    if path.suffix.lower() != ".npz":
        _fail(path, f"unsupported extension {path.suffix!r} (expected an AMASS-format .npz)")
    d = motion.open_npz(path, AmassFormatError)
    with d:
        files = set(d.files)
        try:
            arrays = {k: np.asarray(d[k]) for k in files}
        except Exception as e:  # an object array needs pickle: not an AMASS numeric field
            raise AmassFormatError(f"{path}: unreadable field ({e})") from None

    def need(name: str) -> np.ndarray:
        if name not in arrays:
            _fail(path, f"missing field {name!r} (has {sorted(files)})")
        return arrays[name]

    # --- frame rate
    rate_key = (
        "mocap_framerate"
        if "mocap_framerate" in arrays and "mocap_frame_rate" not in arrays
        else "mocap_frame_rate"
    )
    rate = need(rate_key)
    if rate.size != 1 or not np.issubdtype(rate.dtype, np.number):
        _fail(path, f"{rate_key} must be one number, got shape {rate.shape} dtype {rate.dtype}")
    fps = float(rate.reshape(-1)[0])
    if not (motion.MIN_FPS <= fps <= motion.MAX_FPS):
        _fail(path, f"{rate_key} = {fps} is outside [{motion.MIN_FPS}, {motion.MAX_FPS}] fps")

    # --- poses
    poses = arrays.get("poses")
    if "pose_body" in arrays:
        body = arrays["pose_body"]
    elif poses is not None:
        if poses.ndim != 2 or poses.shape[1] < 66:
            _fail(path, f"no 'pose_body', and 'poses' has shape {poses.shape}, expected (N, >=66)")
        body = poses[:, 3:66]
    else:
        body = need("pose_body")
    body = np.asarray(body, dtype=np.float64)
    if body.ndim == 2 and body.shape[1] == 3 * NUM_BODY_JOINTS:
        body = body.reshape(-1, NUM_BODY_JOINTS, 3)
    if body.ndim != 3 or body.shape[1:] != (NUM_BODY_JOINTS, 3):
        _fail(
            path,
            f"pose_body has shape {body.shape}, expected (N, {3 * NUM_BODY_JOINTS}) or "
            f"(N, {NUM_BODY_JOINTS}, 3): {NUM_BODY_JOINTS} SMPL-X body joints "
            f"({', '.join(layout.SMPLX_BODY_JOINTS[:3])}, ...)",
        )
    n = body.shape[0]
    if n < 1:
        _fail(path, "pose_body has no frames")

    if "root_orient" in arrays:
        root = arrays["root_orient"]
    elif poses is not None and poses.ndim == 2 and poses.shape[1] >= 3:
        root = poses[:, 0:3]
    else:
        root = need("root_orient")
    root = np.asarray(root, dtype=np.float64)
    trans = np.asarray(need("trans"), dtype=np.float64)
    for name, a in (("root_orient", root), ("trans", trans)):
        if a.shape != (n, 3):
            _fail(
                path,
                f"{name} has shape {a.shape}, expected ({n}, 3) to match pose_body's {n} frames",
            )

    for name, a in (("pose_body", body), ("root_orient", root), ("trans", trans)):
        _finite(path, name, a)
    for name, a in (("pose_body", body), ("root_orient", root)):
        ang = np.linalg.norm(a, axis=-1)
        if ang.max() > MAX_ROTATION_ANGLE:
            f = int(np.argwhere(ang > MAX_ROTATION_ANGLE)[0][0])
            _fail(
                path,
                f"{name} has a rotation of {ang.max():.1f} rad at frame {f}; axis-angle must be "
                "radians (degrees stored?)",
            )
    if np.abs(trans).max() > MAX_TRANSLATION:
        _fail(
            path,
            f"trans reaches {np.abs(trans).max():.0f} m; expected metres (millimetres stored?)",
        )

    betas = None
    if "betas" in arrays:
        betas = np.asarray(arrays["betas"], dtype=np.float64).reshape(-1)
        _finite(path, "betas", betas[None])

    root_quat = rot.axis_angle_to_quat(root)
    body_quat = rot.axis_angle_to_quat(body)
    if up_axis == "y":
        root_quat = rot.quat_mul(np.broadcast_to(_Y_UP_TO_Z_UP, root_quat.shape), root_quat)
        trans = rot.quat_apply(np.broadcast_to(_Y_UP_TO_Z_UP, (n, 4)), trans)
    return SmplxMotion(
        fps=fps,
        body_quat=body_quat,
        root_quat=root_quat,
        trans=trans,
        betas=betas,
        name=path.stem,
        source=str(path),
    )


def load_resampled(
    path: str | os.PathLike, fps: float = robot.MOTION_FPS, up_axis: str = "z"
) -> SmplxMotion:
    """:func:`load_amass` then :meth:`SmplxMotion.resample` to the policy rate."""
    return load_amass(path, up_axis=up_axis).resample(fps)


def save_amass(
    path: str | os.PathLike,
    pose_body: np.ndarray,
    root_orient: np.ndarray,
    trans: np.ndarray,
    fps: float,
    betas: np.ndarray | None = None,
) -> None:
    """Write an AMASS-format SMPL-X file (the fields :func:`load_amass` reads).

    For tests and for tools that produce SMPL-X motion; AMASS's own files
    carry more fields (gender, hand poses, ...), which the loader ignores.
    """
    fields = dict(
        pose_body=np.asarray(pose_body, np.float64).reshape(len(pose_body), -1),
        root_orient=np.asarray(root_orient, np.float64),
        trans=np.asarray(trans, np.float64),
        mocap_frame_rate=np.array(float(fps)),
        gender=np.array("neutral"),
        surface_model_type=np.array("smplx"),
    )
    if betas is not None:
        fields["betas"] = np.asarray(betas, np.float64)
    np.savez(path, **fields)
