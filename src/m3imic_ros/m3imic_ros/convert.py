"""ROS message fields <-> NumPy in the project's conventions: stamps and poses.

Stamps: ``builtin_interfaces/Time`` <-> seconds (float) or nanoseconds (int).
Seconds round to the nearest nanosecond, so a time read from a clock as
``ns * 1e-9`` goes back to the same ``(sec, nanosec)``.

Quaternions: ``geometry_msgs/Quaternion`` stores ``(x, y, z, w)``, the
project computes in ``(w, x, y, z)`` (:mod:`m3imic_core.rotations`). The
order is swapped here, at the message boundary, and nowhere else.

Readers take any object with the message's attributes (``x``/``y``/``z``/
``w``, ``sec``/``nanosec``), so ROS-free code and its tests can pass plain
objects; writers that fill a message in place reuse it (a node that
publishes at 50-200 Hz keeps one message instead of building one per tick).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose, Quaternion, Vector3

NS_PER_S = 1_000_000_000


# ------------------------------------------------------------------ stamps
def time_from_ns(ns: int) -> Time:
    """Nanoseconds -> ``builtin_interfaces/Time``."""
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def seconds_to_ns(t: float) -> int:
    """Seconds -> integer nanoseconds, rounded to the nearest one."""
    return int(round(float(t) * NS_PER_S))


def time_msg(t: float) -> Time:
    """Seconds -> ``builtin_interfaces/Time`` (nearest nanosecond)."""
    return time_from_ns(seconds_to_ns(t))


def set_time(stamp, t: float) -> None:
    """Write ``t`` seconds into an existing ``Time`` (a reused message's header stamp)."""
    stamp.sec, stamp.nanosec = divmod(seconds_to_ns(t), NS_PER_S)


def nanoseconds(stamp) -> int:
    """``Time`` (or ``rosgraph_msgs/Clock.clock``) -> integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def seconds(stamp) -> float:
    """``Time`` -> seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def stamp_seconds(msg) -> float:
    """``msg.header.stamp`` in seconds."""
    return seconds(msg.header.stamp)


def clock_seconds(node) -> float:
    """The node clock's time in seconds (wall, or ``/clock`` under ``use_sim_time``)."""
    return node.get_clock().now().nanoseconds * 1e-9


# ------------------------------------------------------------- quaternions
def quat_wxyz(q) -> np.ndarray:
    """``geometry_msgs/Quaternion`` -> (4,) wxyz, as it is (not normalised)."""
    return np.array([q.w, q.x, q.y, q.z], dtype=np.float64)


def quats_wxyz(qs: Iterable) -> np.ndarray:
    """Quaternion messages -> (N, 4) wxyz."""
    return np.array([(q.w, q.x, q.y, q.z) for q in qs], dtype=np.float64).reshape(-1, 4)


def set_quat(q, q_wxyz: Sequence[float]) -> None:
    """Write a wxyz quaternion into an existing ``Quaternion``."""
    q.w, q.x, q.y, q.z = float(q_wxyz[0]), float(q_wxyz[1]), float(q_wxyz[2]), float(q_wxyz[3])


def quat_msg(q_wxyz: Sequence[float]) -> Quaternion:
    """(4,) wxyz -> ``geometry_msgs/Quaternion``."""
    return Quaternion(
        x=float(q_wxyz[1]), y=float(q_wxyz[2]), z=float(q_wxyz[3]), w=float(q_wxyz[0])
    )


# ------------------------------------------------------ points and poses
def xyz(p) -> np.ndarray:
    """``Point`` / ``Vector3`` -> (3,)."""
    return np.array([p.x, p.y, p.z], dtype=np.float64)


def xyzs(ps: Iterable) -> np.ndarray:
    """``Point`` / ``Vector3`` messages -> (N, 3)."""
    return np.array([(p.x, p.y, p.z) for p in ps], dtype=np.float64).reshape(-1, 3)


def set_xyz(p, v: Sequence[float]) -> None:
    """Write a 3-vector into an existing ``Point`` / ``Vector3``."""
    p.x, p.y, p.z = float(v[0]), float(v[1]), float(v[2])


def point_msg(v: Sequence[float]) -> Point:
    return Point(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def vector3_msg(v: Sequence[float]) -> Vector3:
    return Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def pose_msg(pos: Sequence[float], q_wxyz: Sequence[float]) -> Pose:
    """Position (3,) and wxyz orientation (4,) -> ``geometry_msgs/Pose``."""
    return Pose(position=point_msg(pos), orientation=quat_msg(q_wxyz))


def set_pose(pose, pos: Sequence[float], q_wxyz: Sequence[float]) -> None:
    """Write a position and a wxyz orientation into an existing ``Pose``."""
    set_xyz(pose.position, pos)
    set_quat(pose.orientation, q_wxyz)


def pose_arrays(pose) -> tuple[np.ndarray, np.ndarray]:
    """``geometry_msgs/Pose`` -> (position (3,), orientation (4,) wxyz)."""
    return xyz(pose.position), quat_wxyz(pose.orientation)


def poses_arrays(poses: Iterable) -> tuple[np.ndarray, np.ndarray]:
    """``Pose`` messages -> positions (N, 3), orientations (N, 4) wxyz."""
    poses = list(poses)
    return xyzs(p.position for p in poses), quats_wxyz(p.orientation for p in poses)
