"""Planar (yaw + xy) alignment of a recorded motion to the robot.

A clip is recorded in its own world frame: it may start 5 m from the origin
facing west. Deployed trackers rotate it about the vertical and shift it in
the ground plane so that its first played frame lies under the robot, with
the robot's heading; height, roll, pitch and the joint angles stay as
recorded. The policy tracks the reference root *orientation* (its
proprioception holds R_robot^-1 R_ref), so a heading mismatch would make the
robot turn on the spot -- this module removes it.

Where the robot pose comes from is the caller's choice (see the nodes'
``align_source`` parameter): simulation ground truth gives heading and xy; a
real robot's IMU gives heading only, and the xy target is then the origin.

Heading is the world yaw of the body's forward axis: +x for the G1 pelvis,
+z for an SMPL-X root (the SMPL body faces +z in its own frame).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from m3imic_core import rotations as rot

G1_FORWARD = np.array([1.0, 0.0, 0.0])
SMPLX_FORWARD = np.array([0.0, 0.0, 1.0])


def heading(quat: np.ndarray, forward_axis: np.ndarray = G1_FORWARD) -> np.ndarray:
    """World yaw (rad) of ``forward_axis`` rotated by ``quat`` (wxyz), any batch shape."""
    f = rot.quat_apply(
        np.asarray(quat, dtype=np.float64),
        np.broadcast_to(forward_axis, np.shape(quat)[:-1] + (3,)),
    )
    return np.arctan2(f[..., 1], f[..., 0])


def yaw_to_quat(yaw: float) -> np.ndarray:
    """Rotation about world z by ``yaw`` rad, wxyz."""
    return np.array([math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0)])


@dataclass(frozen=True)
class PlanarAlignment:
    """``p' = Rz(yaw) p + (tx, ty, 0)`` and ``q' = qz(yaw) q``: a rigid motion of the ground plane."""

    yaw: float = 0.0
    tx: float = 0.0
    ty: float = 0.0

    def apply(self, pos: np.ndarray, quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Aligned copies of world positions (..., 3) and orientations (..., 4 wxyz)."""
        out = self.rotate_vectors(pos)
        out[..., 0] += self.tx
        out[..., 1] += self.ty
        return out, self.rotate(quat)

    def rotate_vectors(self, v: np.ndarray) -> np.ndarray:
        """Aligned world vectors (..., 3): velocities turn with the heading, no translation."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        v = np.asarray(v, dtype=np.float64)
        out = v.copy()
        out[..., 0] = c * v[..., 0] - s * v[..., 1]
        out[..., 1] = s * v[..., 0] + c * v[..., 1]
        return out

    def rotate(self, quat: np.ndarray) -> np.ndarray:
        """Aligned orientations only (..., 4 wxyz)."""
        q = np.asarray(quat, dtype=np.float64)
        return rot.quat_mul(np.broadcast_to(yaw_to_quat(self.yaw), q.shape), q)


IDENTITY = PlanarAlignment()


def align_pose(
    src_pos: np.ndarray,
    src_quat: np.ndarray,
    target_yaw: float,
    target_xy: np.ndarray | None,
    forward_axis: np.ndarray = G1_FORWARD,
) -> PlanarAlignment:
    """The alignment that puts the source root pose (``src_pos``, ``src_quat``)
    at ``target_xy`` (the origin if None) facing ``target_yaw``.

    Only heading and ground-plane position change; the source height and
    tilt are kept.
    """
    yaw = float(target_yaw - heading(src_quat, forward_axis))
    yaw = math.atan2(math.sin(yaw), math.cos(yaw))
    c, s = math.cos(yaw), math.sin(yaw)
    x, y = float(src_pos[0]), float(src_pos[1])
    tgt = np.zeros(2) if target_xy is None else np.asarray(target_xy, dtype=np.float64)
    return PlanarAlignment(
        yaw=yaw, tx=float(tgt[0] - (c * x - s * y)), ty=float(tgt[1] - (s * x + c * y))
    )


@dataclass(frozen=True)
class RobotPose:
    """Where the robot is when a clip starts: heading (rad) and, if known, pelvis xy (m)."""

    yaw: float
    xy: np.ndarray | None = None
    tilt: float = 0.0  # rad between the pelvis z axis and world up

    @staticmethod
    def from_quat(quat_wxyz: np.ndarray, xy: np.ndarray | None = None) -> RobotPose:
        w, x, y, z = np.asarray(quat_wxyz, dtype=np.float64)
        up_z = 1.0 - 2.0 * (x * x + y * y)  # world z of the body z axis
        return RobotPose(
            yaw=float(heading(quat_wxyz, G1_FORWARD)),
            xy=None if xy is None else np.asarray(xy, float)[:2],
            tilt=float(math.acos(max(-1.0, min(1.0, up_z)))),
        )


class LiveHeadingAlignment:
    """When, and by how much, a live operator's heading is turned to face the robot.

    A rig's world frame has its own heading; the operator's first complete frame is turned to the
    robot's. Aligning to a robot that lies on the floor (or is still being hoisted) gives an
    arbitrary offset, so the alignment waits until the robot stands upright (``max_tilt``), and a
    re-alignment can be asked for at any time (:meth:`request`): it is applied at the next update
    on which the robot is upright. ``needed`` False (``align_source:=none``) keeps the rig frame.
    """

    def __init__(self, needed: bool = True, max_tilt: float = math.radians(20.0)) -> None:
        self.needed = needed
        self.max_tilt = float(max_tilt)
        self.alignment: PlanarAlignment | None = None if needed else IDENTITY
        self.count = 0  # alignments applied
        self._requested = needed
        self.waiting_reason = ""

    def request(self) -> str:
        """Ask for a re-alignment at the next upright update; returns what will happen."""
        if not self.needed:
            return "align_source is none: the rig frame is used as it is"
        self._requested = True
        return (
            "re-aligning the operator's heading at the next complete frame with the robot upright"
        )

    def update(self, robot: RobotPose | None, operator_root_quat: np.ndarray) -> str:
        """Align if asked and possible; returns a log line when an alignment was applied, else ""."""
        if not self._requested:
            return ""
        if robot is None:
            self.waiting_reason = "no robot orientation yet"
            return ""
        if robot.tilt > self.max_tilt:
            self.waiting_reason = (
                f"robot tilted {math.degrees(robot.tilt):.0f} deg "
                f"(> {math.degrees(self.max_tilt):.0f}): aligning once it is upright"
            )
            return ""
        old = self.alignment
        self.alignment = align_pose(np.zeros(3), operator_root_quat, robot.yaw, None)
        self._requested, self.waiting_reason = False, ""
        self.count += 1
        change = "" if old is None else f" (was {math.degrees(old.yaw):+.1f} deg)"
        return (
            f"operator heading aligned by {math.degrees(self.alignment.yaw):+.1f} deg{change} "
            f"to the robot's heading {math.degrees(robot.yaw):+.1f} deg "
            f"(tilt {math.degrees(robot.tilt):.0f} deg)"
        )
