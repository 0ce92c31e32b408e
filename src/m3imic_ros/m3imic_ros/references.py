"""The reference messages (``m3imic_msgs``) <-> windows of NumPy arrays.

:func:`encode_reference` builds ``RobotReference`` / ``HumanPoseReference`` /
``EndEffectorReference`` from arrays, :func:`reference_status` the
``ReferenceStatus`` of a clip (the reference nodes, the tests).
:func:`decode_reference` is the one decoder: it checks
what makes a message structurally usable (docs/interfaces.md) and returns a
:class:`ReferenceWindow` in the stack's conventions; the policy node adds its
own acceptance limits on top (:mod:`m3imic_controller.reference_inputs`).

A structurally valid reference has at least one frame (at most
``max_frames``); with more than one, ``frame_dt`` is the window spacing
(0.04 s); names are exactly the expected joints / links in any order (mapped
by name); every frame carries one entry per name; every number is finite;
quaternions are of (nearly) unit norm; ``source_latency`` lies in [0, 10] s; root
velocities stay below 15 m/s and 40 rad/s.
A shorter window is padded by repeating its last frame, as training clamps at
the end of a clip, and frames beyond the horizon are cut.

The decoder reads attributes only, so tests may pass plain objects shaped
like the messages.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time

from m3imic_core import layout, robot
from m3imic_core import rotations as rot
from m3imic_msgs.msg import (
    EndEffectorFrame,
    EndEffectorReference,
    HumanPoseFrame,
    HumanPoseReference,
    ReferenceStatus,
    RobotJointFrame,
    RobotReference,
)
from m3imic_ros import convert

H = layout.HORIZON
MAX_FRAMES = 200  # a longer message is refused before it is decoded
FRAME_DT_TOLERANCE = 1e-3  # s
QUAT_NORM_TOLERANCE = 0.1  # |norm - 1| a quaternion may be off before it is refused
MAX_SOURCE_LATENCY = 10.0  # s; a source claiming more is broken (its input would be stale anyway)
#: a root velocity beyond these is not a person or a G1 (a unit or differencing error)
MAX_ROOT_SPEED = 15.0  # m/s
MAX_ROOT_RATE = 40.0  # rad/s

#: the message's name field and the names it must hold, per modality
NAMES = {
    "robot": ("joint_names", robot.JOINT_NAMES, "joint"),
    "human": ("joint_names", layout.SMPLX_BODY_JOINTS, "SMPL-X joint"),
    "ee": ("link_names", robot.END_EFFECTOR_BODIES, "link"),
}
MESSAGE_TYPES = {"robot": RobotReference, "human": HumanPoseReference, "ee": EndEffectorReference}

# SMPL-X canonical body axes (x left, y up, z forward) as columns in a Z-up
# world facing +x: R_smplx_root = R_pelvis @ M (m3imic_train.data.smplx).
SMPLX_CANONICAL_TO_ZUP = np.array(layout.SMPLX_CANONICAL_TO_ZUP)
_Q_M_CONJ = rot.quat_conjugate(rot.matrix_to_quat(SMPLX_CANONICAL_TO_ZUP))


class ReferenceRejected(ValueError):
    """A reference message is unusable. ``kind`` is a short key for counting."""

    def __init__(self, kind: str, message: str):
        super().__init__(message)
        self.kind = kind


@dataclass(frozen=True)
class ReferenceWindow:
    """A decoded reference window, in the stack's conventions.

    ``root_quat`` (N, 4) wxyz is the reference pelvis orientation in world
    in the **G1 pelvis** convention (x forward, z up) for every modality:
    the human modality's SMPL-X root orientation is converted on decoding.
    N is the horizon H once :meth:`padded`.
    """

    modality: str
    stamp: float  # s, header.stamp: the node clock time at which frames[0] is to be tracked
    frame_index: int
    num_frames: int  # frames in the message (before padding / truncation)
    root_quat: np.ndarray  # (N, 4)
    joint_pos: np.ndarray | None = None  # robot: (N, 29) rad, SDK order
    pose_body: np.ndarray | None = None  # human: (N, 21, 3) axis-angle, SMPL-X order
    ee_pos: np.ndarray | None = None  # ee: (N, 5, 3) m, pelvis frame, END_EFFECTOR_BODIES order
    ee_quat: np.ndarray | None = None  # ee: (N, 5, 4) wxyz, pelvis frame
    source_latency: float = 0.0  # s, the source's input age + preview delay at publishing
    root_pos: np.ndarray | None = None  # robot: (N, 3) m, reference pelvis in world
    root_lin_vel: np.ndarray | None = None  # (N, 3) m/s, reference pelvis, world (zeros: unknown)
    root_ang_vel: np.ndarray | None = None  # (N, 3) rad/s, world

    def age(self, now: float) -> float:
        return now - self.stamp

    def latency(self, now: float) -> float:
        """End to end: how old the input behind frames[0] is at ``now`` (operator -> this tick)."""
        return self.age(now) + self.source_latency

    def padded(self, horizon: int = H) -> ReferenceWindow:
        """The first ``horizon`` frames; a shorter window repeats its last frame."""
        d = dict(self.__dict__)
        for k in _FRAME_ARRAYS:
            if d[k] is not None:
                d[k] = _pad(d[k], horizon)
        return ReferenceWindow(**d)


#: the fields of a ReferenceWindow that hold one entry per frame
_FRAME_ARRAYS = (
    "root_quat",
    "joint_pos",
    "pose_body",
    "ee_pos",
    "ee_quat",
    "root_pos",
    "root_lin_vel",
    "root_ang_vel",
)


def smplx_root_to_pelvis(q_root_wxyz: np.ndarray) -> np.ndarray:
    """SMPL-X root orientation (its canonical axes) -> G1-convention pelvis orientation."""
    q = np.asarray(q_root_wxyz, dtype=np.float64)
    return rot.quat_mul(q, np.broadcast_to(_Q_M_CONJ, q.shape))


# ----------------------------------------------------------------- encode
def _robot_frames(joint_pos, root_pos, root_quat) -> list[RobotJointFrame]:
    return [
        RobotJointFrame(positions=[float(v) for v in q], root_pose=convert.pose_msg(p, r))
        for q, p, r in zip(joint_pos, root_pos, root_quat)
    ]


def _human_frames(pose_body, root_quat) -> list[HumanPoseFrame]:
    return [
        HumanPoseFrame(
            body_pose=[convert.vector3_msg(a) for a in pb], root_orientation=convert.quat_msg(r)
        )
        for pb, r in zip(pose_body, root_quat)
    ]


def _ee_frames(ee_pos, ee_quat, root_quat) -> list[EndEffectorFrame]:
    return [
        EndEffectorFrame(
            poses=[convert.pose_msg(p, q) for p, q in zip(fp, fq)],
            root_orientation=convert.quat_msg(r),
        )
        for fp, fq, r in zip(ee_pos, ee_quat, root_quat)
    ]


def _set_root_velocity(frames, root_lin_vel, root_ang_vel) -> None:
    for f, v, w in zip(frames, root_lin_vel, root_ang_vel):
        convert.set_xyz(f.root_velocity.linear, v)
        convert.set_xyz(f.root_velocity.angular, w)


_FRAMES = {"robot": _robot_frames, "human": _human_frames, "ee": _ee_frames}


def encode_reference(
    modality: str,
    stamp: Time | float,
    frame_index: int,
    *,
    frame_id: str = "world",
    names: Sequence[str] | None = None,
    **arrays: np.ndarray,
):
    """Frames as arrays -> the modality's reference message (the inverse of :func:`decode_reference`).

    ``arrays`` are named as the :class:`ReferenceWindow` fields, K frames each,
    quaternions wxyz: robot ``joint_pos`` (K, 29), ``root_pos`` (K, 3),
    ``root_quat`` (K, 4); human ``pose_body`` (K, 21, 3) axis-angle and the
    SMPL-X ``root_quat`` (K, 4); ee ``ee_pos`` (K, 5, 3), ``ee_quat`` (K, 5, 4)
    in the root frame and the world ``root_quat`` (K, 4); any modality
    ``root_lin_vel`` / ``root_ang_vel`` (K, 3), world (zero if not given).
    ``names`` defaults to the stack's joint / link names in their order.
    """
    field, expected, _ = NAMES[modality]
    lin, ang = arrays.pop("root_lin_vel", None), arrays.pop("root_ang_vel", None)
    frames = _FRAMES[modality](**arrays)
    if lin is not None or ang is not None:
        zero = np.zeros((len(frames), 3))
        _set_root_velocity(
            frames,
            zero if lin is None else np.asarray(lin),
            zero if ang is None else np.asarray(ang),
        )
    msg = MESSAGE_TYPES[modality](frames=frames)
    msg.header.stamp = stamp if isinstance(stamp, Time) else convert.time_msg(stamp)
    msg.header.frame_id = frame_id
    msg.frame_index = int(frame_index)
    msg.frame_dt = layout.FRAME_DT
    setattr(msg, field, list(expected if names is None else names))
    return msg


def reference_status(
    stamp: Time,
    source: str,
    clip: str,
    time: float,
    duration: float,
    frame_index: int,
    state: str,
    message: str = "",
) -> ReferenceStatus:
    """ReferenceStatus of a clip source (``input_age`` / ``preview_delay`` -1: not a live source)."""
    msg = ReferenceStatus()
    msg.header.stamp = stamp
    msg.source = source
    msg.clip = clip
    msg.time = float(time)
    msg.duration = float(duration)
    msg.frame_index = int(frame_index)
    msg.state = state
    msg.message = message
    msg.input_age = msg.preview_delay = -1.0  # the live node sets both
    return msg


# ----------------------------------------------------------------- decode
def _pad(a: np.ndarray, horizon: int) -> np.ndarray:
    """First ``horizon`` frames; a shorter array is padded by repeating its last frame."""
    if a.shape[0] >= horizon:
        return a[:horizon]
    return np.concatenate([a, np.repeat(a[-1:], horizon - a.shape[0], axis=0)], axis=0)


def _finite(a: np.ndarray, what: str) -> None:
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0]
        raise ReferenceRejected("nan", f"{what} is not finite (frame {bad[0]})")


def _unit_quats(q_wxyz: np.ndarray, what: str) -> np.ndarray:
    """(..., 4) -> normalised; rejects non-finite and far-from-unit quaternions."""
    _finite(q_wxyz, what)
    norm = np.linalg.norm(q_wxyz, axis=-1)
    bad = np.flatnonzero(np.abs(norm.reshape(-1) - 1.0) > QUAT_NORM_TOLERANCE)
    if bad.size:
        raise ReferenceRejected(
            "quaternion",
            f"{what} has norm {norm.reshape(-1)[bad[0]]:.3g} (must be a unit quaternion)",
        )
    return q_wxyz / norm[..., None]


def _check_frames(msg, max_frames: int, frame_dt_tolerance: float) -> int:
    n = len(msg.frames)
    if n == 0:
        raise ReferenceRejected("frames", "no frames")
    if n > max_frames:
        raise ReferenceRejected("frames", f"{n} frames (at most {max_frames})")
    if n > 1 and not (
        math.isfinite(msg.frame_dt) and abs(msg.frame_dt - layout.FRAME_DT) <= frame_dt_tolerance
    ):
        raise ReferenceRejected(
            "frame_dt",
            f"frame_dt {msg.frame_dt!r} s, the policy window needs {layout.FRAME_DT} s between frames",
        )
    return n


def _name_order(msg, modality: str, frame_field: str) -> np.ndarray | None:
    """Permutation taking message order to the expected order (None = identity)."""
    field, expected, what = NAMES[modality]
    names = list(getattr(msg, field))
    if names != list(expected):
        if len(names) != len(expected):
            raise ReferenceRejected("names", f"{len(names)} {what} names, expected {len(expected)}")
        unknown = [n for n in names if n not in expected]
        if unknown:
            raise ReferenceRejected("names", f"unknown {what} names {unknown[:3]}")
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise ReferenceRejected("names", f"duplicate {what} names {dup[:3]}")
    lens = {len(getattr(f, frame_field)) for f in msg.frames}
    if lens != {len(names)}:
        raise ReferenceRejected(
            "names",
            f"frames carry {sorted(lens)} {frame_field} entries, the message names {len(names)}",
        )
    if names == list(expected):
        return None
    return np.array([names.index(n) for n in expected], dtype=np.int64)


def _robot(msg) -> dict[str, np.ndarray]:
    perm = _name_order(msg, "robot", "positions")
    q = np.array([np.asarray(f.positions, dtype=np.float64) for f in msg.frames])
    _finite(q, "positions")
    pos, quat = convert.poses_arrays(f.root_pose for f in msg.frames)
    _finite(pos, "root_pose.position")
    return {
        "joint_pos": q if perm is None else q[:, perm],
        "root_pos": pos,
        "root_quat": _unit_quats(quat, "root_pose.orientation"),
    }


def _human(msg) -> dict[str, np.ndarray]:
    perm = _name_order(msg, "human", "body_pose")
    aa = convert.xyzs(v for f in msg.frames for v in f.body_pose).reshape(len(msg.frames), -1, 3)
    _finite(aa, "body_pose")
    rq = _unit_quats(convert.quats_wxyz(f.root_orientation for f in msg.frames), "root_orientation")
    return {
        "pose_body": aa if perm is None else aa[:, perm],
        "root_quat": smplx_root_to_pelvis(rq),
    }


def _ee(msg) -> dict[str, np.ndarray]:
    perm = _name_order(msg, "ee", "poses")
    k = len(robot.END_EFFECTOR_BODIES)
    pos, quat = convert.poses_arrays(p for f in msg.frames for p in f.poses)
    pos, quat = pos.reshape(-1, k, 3), quat.reshape(-1, k, 4)
    _finite(pos, "poses.position")
    quat = _unit_quats(quat, "poses.orientation")
    if perm is not None:
        pos, quat = pos[:, perm], quat[:, perm]
    rq = _unit_quats(convert.quats_wxyz(f.root_orientation for f in msg.frames), "root_orientation")
    return {"ee_pos": pos, "ee_quat": quat, "root_quat": rq}


_DECODERS = {"robot": _robot, "human": _human, "ee": _ee}


def _root_velocity(msg) -> dict[str, np.ndarray]:
    """Every frame's ``root_velocity`` (zeros for a frame object without the field: test doubles)."""
    lin, ang = [], []
    for f in msg.frames:
        tw = getattr(f, "root_velocity", None)
        lin.append(np.zeros(3) if tw is None else convert.xyz(tw.linear))
        ang.append(np.zeros(3) if tw is None else convert.xyz(tw.angular))
    out = {"root_lin_vel": np.array(lin), "root_ang_vel": np.array(ang)}
    checks = (
        ("root_lin_vel", "linear", MAX_ROOT_SPEED, "m/s"),
        ("root_ang_vel", "angular", MAX_ROOT_RATE, "rad/s"),
    )
    for key, part, limit, unit in checks:
        _finite(out[key], f"root_velocity.{part}")
        norm = np.linalg.norm(out[key], axis=-1)
        if norm.max() > limit:
            raise ReferenceRejected(
                "velocity",
                f"root_velocity.{part} is {norm.max():.3g} {unit} at frame {int(norm.argmax())} "
                f"(at most {limit:g} {unit})",
            )
    return out


def decode_reference(
    modality: str,
    msg,
    *,
    horizon: int | None = H,
    max_frames: int = MAX_FRAMES,
    frame_dt_tolerance: float = FRAME_DT_TOLERANCE,
) -> ReferenceWindow:
    """A reference message of ``modality`` -> its window; raises :class:`ReferenceRejected`.

    ``horizon=None`` keeps every frame of the message (for checks over all of
    them); otherwise the window is padded / cut to ``horizon`` frames. The
    stamp is converted, not judged: how old a reference may be is the
    receiver's decision.
    """
    try:
        decode = _DECODERS[modality]
    except KeyError:
        raise ValueError(f"unknown modality {modality!r}; one of {layout.MODALITIES}") from None
    try:
        n = _check_frames(msg, max_frames, frame_dt_tolerance)
        arrays = decode(msg) | _root_velocity(msg)
        stamp, frame_index = convert.stamp_seconds(msg), int(msg.frame_index)
        latency = float(getattr(msg, "source_latency", 0.0))
    except ReferenceRejected:
        raise
    except (TypeError, ValueError, AttributeError) as e:  # ragged or odd content
        raise ReferenceRejected("malformed", f"malformed message ({e})") from None
    if not (math.isfinite(latency) and 0.0 <= latency <= MAX_SOURCE_LATENCY):
        raise ReferenceRejected(
            "source_latency",
            f"source_latency {latency!r} s is not in [0, {MAX_SOURCE_LATENCY:g}]",
        )
    if horizon is not None:
        arrays = {k: _pad(a, horizon) for k, a in arrays.items()}
    return ReferenceWindow(modality, stamp, frame_index, n, source_latency=latency, **arrays)


# ------------------------------------------------------------- frame 0
def first_robot_frame(msg) -> tuple[np.ndarray, np.ndarray, list[str], np.ndarray]:
    """Frame 0 of a RobotReference as sent: root position, root wxyz, joint names, positions.

    For drawing the reference (the viewer's and the video's ghost), which
    poses whatever joints are named; the ghost checks the values.
    """
    if not msg.frames:
        raise ReferenceRejected("frames", "no frames")
    f = msg.frames[0]
    pos, quat = convert.pose_arrays(f.root_pose)
    return pos, quat, list(msg.joint_names), np.asarray(f.positions, dtype=np.float64)


def first_ee_frame(msg) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frame 0 of an EndEffectorReference as sent: positions (K, 3), wxyz (K, 4), root wxyz (4,)."""
    if not msg.frames:
        raise ReferenceRejected("frames", "no frames")
    f = msg.frames[0]
    pos, quat = convert.poses_arrays(f.poses)
    return pos, quat, convert.quat_wxyz(f.root_orientation)


def first_human_frame(msg) -> tuple[np.ndarray, np.ndarray]:
    """Frame 0 of a HumanPoseReference as sent: body pose (J, 3) axis-angles, root wxyz (4,)."""
    if not msg.frames:
        raise ReferenceRejected("frames", "no frames")
    f = msg.frames[0]
    return convert.xyzs(f.body_pose).reshape(-1, 3), convert.quat_wxyz(f.root_orientation)
