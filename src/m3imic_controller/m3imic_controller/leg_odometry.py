"""Pelvis odometry from what a G1 measures: joint angles and the IMU.

A policy trained with the anchor position error needs the pelvis's position
(``odometry_topic``), which the G1's low-level interface does not report. This
estimate takes it from the legs: the lower foot stands on the ground, so between
two samples the pelvis moves by the opposite of the motion, relative to the
pelvis and in world axes (the IMU's orientation turns the pelvis-frame forward
kinematics into them), of the sole point that stood through the interval: a
heel or a toe, so that rolling over the foot is counted. The height is the
lowest sole point's clearance. It drifts with foot slip and the IMU's yaw drift; the policy
sees its anchor error with ±0.25 m of training noise, and the error starts at
zero each time tracking starts, so what matters is the drift over one session
of tracking: on the simulated G1 walking 4.7 m at 50 Hz it counts 0.5 m short
(``bench/leg_odometry.py``).
"""

from __future__ import annotations

import numpy as np

from m3imic_controller.safety import RobotKinematics
from m3imic_core import robot
from m3imic_core import rotations as rot


class LegOdometry:
    """Dead reckoning on the lowest point of the soles."""

    def __init__(self, kinematics: RobotKinematics | None = None) -> None:
        self.kin = kinematics or RobotKinematics()
        # pelvis height over the lowest sole point in the default pose, matched to the robot's
        self._height_offset = robot.DEFAULT_ROOT_HEIGHT + float(
            self.kin.sole_points(robot.DEFAULT_JOINT_POS)[:, 2].min()
        )
        self.pos = np.array([0.0, 0.0, robot.DEFAULT_ROOT_HEIGHT])
        self._last: np.ndarray | None = (
            None  # (4, 3) sole points, world axes, relative to the pelvis
        )

    def reset(self, pos: np.ndarray | None = None) -> None:
        """Start again at ``pos`` (the origin at the default height if None)."""
        self.pos = (
            np.array([0.0, 0.0, robot.DEFAULT_ROOT_HEIGHT]) if pos is None else np.array(pos, float)
        )
        self._last = None

    def update(self, joint_pos: np.ndarray, root_quat: np.ndarray) -> np.ndarray:
        """The pelvis position after this sample (joint angles in SDK order, IMU orientation wxyz)."""
        pts = rot.quat_apply(np.asarray(root_quat, float), self.kin.sole_points(joint_pos))
        if self._last is not None:
            # the point that stood through the interval: the lowest at both samples (the lowest now
            # alone picks a foot that has just landed and counts its swing backwards: a third of
            # a walk lost at 50 Hz, against a tenth)
            k = int(np.argmin(np.maximum(self._last[:, 2], pts[:, 2])))
            self.pos[:2] -= pts[k, :2] - self._last[k, :2]
        self.pos[2] = self._height_offset - pts[:, 2].min()
        self._last = pts
        return self.pos.copy()
