"""How far behind the reference the robot is: the ``anchor_position_error`` input, built live.

Training computes the term from the clip's pelvis position and the simulated robot's
(``m3imic_core.observations.anchor_position_error``). A live reference has no position in the
robot's world: a clip's world, an operator's mocap room and the robot's odometry frame differ.
What every source does give is the reference pelvis's velocity (``root_velocity``), so the node
integrates it from the instant tracking starts, when the robot stands at the reference (its
training resets put it within a few centimetres). The yaw between the reference's world and the
odometry's is fixed at that instant from the two pelvis headings, as training resets the robot at
the reference's heading. The robot's side comes from odometry (a state estimator on a G1, the
ground truth in simulation); its drift adds to the error the policy sees, which training covers
with ±0.25 m of observation noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from m3imic_controller.state_inputs import InputRejected, unit_quaternion_wxyz
from m3imic_core import rotations as rot

#: odometry farther than this from its origin is not a robot's pelvis in a lab [m]
MAX_ODOMETRY_RANGE = 1.0e4


def parse_odometry(position, orientation_xyzw) -> tuple[np.ndarray, np.ndarray]:
    """An odometry pose (x, y, z) and (x, y, z, w) -> ((3,) m, wxyz unit quaternion)."""
    p = np.asarray(position, dtype=np.float64)
    q = np.asarray(orientation_xyzw, dtype=np.float64)
    if p.shape != (3,) or q.shape != (4,):
        raise InputRejected(
            f"odometry: position has {p.size} values, orientation {q.size}; expected 3 and 4"
        )
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
        raise InputRejected("odometry: position or orientation is not finite")
    if np.abs(p).max() > MAX_ODOMETRY_RANGE:
        raise InputRejected(
            f"odometry: position {np.round(p, 1).tolist()} m is beyond +/-{MAX_ODOMETRY_RANGE:g} m"
        )
    return p, unit_quaternion_wxyz(q, "odometry")


@dataclass
class Odometry:
    """The robot pelvis in the odometry frame, as a state estimator reports it."""

    pos: np.ndarray  # (3,) m
    quat: np.ndarray  # (4,) wxyz
    stamp: float  # s, node clock: arrival

    def age(self, now: float) -> float:
        return now - self.stamp


class AnchorErrorTracker:
    """The reference pelvis, dead-reckoned in the odometry frame from its velocity."""

    def __init__(self) -> None:
        self._ref_pos: np.ndarray | None = None  # (3,) m, odometry frame
        self._align = np.array([1.0, 0.0, 0.0, 0.0])  # reference world -> odometry frame (yaw)

    @property
    def active(self) -> bool:
        return self._ref_pos is not None

    def start(self, odom: Odometry, ref_root_quat_w: np.ndarray) -> None:
        """Tracking starts: the reference stands where the robot stands, with the robot's heading."""
        self._ref_pos = np.array(odom.pos, dtype=np.float64)
        self._align = rot.quat_mul(
            rot.yaw_quat(odom.quat), rot.quat_conjugate(rot.yaw_quat(ref_root_quat_w))
        )

    def stop(self) -> None:
        self._ref_pos = None

    def advance(self, ref_lin_vel_w: np.ndarray, dt: float) -> None:
        """Move the reference on by its world velocity (its own world frame) over ``dt`` seconds."""
        if self._ref_pos is None:
            raise RuntimeError("AnchorErrorTracker.advance before start")
        self._ref_pos = self._ref_pos + rot.quat_apply(self._align, ref_lin_vel_w) * dt

    def error_b(self, odom: Odometry) -> np.ndarray:
        """(3,) the reference pelvis minus the robot's, in the robot pelvis frame (m)."""
        if self._ref_pos is None:
            raise RuntimeError("AnchorErrorTracker.error_b before start")
        return rot.quat_apply_inverse(odom.quat, self._ref_pos - odom.pos)
