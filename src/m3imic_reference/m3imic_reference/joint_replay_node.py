"""joint_replay_node: G1 motion clips -> /reference/robot (robot modality).

Plays the 36-column G1 CSV, mjlab-style npz and the project's own npz
(``m3imic_core.motion`` loaders), resampled to 50 fps, as windows of 10
frames 0.04 s apart: the 29 joint angles, the aligned root pose and its velocity.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from m3imic_core import motion, robot
from m3imic_msgs.msg import RobotReference
from m3imic_reference import windows
from m3imic_reference.node_common import FILE_ERRORS, ClipPlayerNode, declare
from m3imic_ros.node_main import run_node
from m3imic_ros.references import encode_reference

#: joint angles further than this outside the G1 joint range are not a G1 clip (degrees? wrong order?)
LIMIT_SLACK = 0.5  # rad


def check_joint_range(clip: motion.MotionClip, where: str) -> list[str]:
    """Raise for angles far outside the joint limits; return warnings for slightly outside ones."""
    lo, hi = robot.JOINT_LIMITS[:, 0], robot.JOINT_LIMITS[:, 1]
    excess = np.maximum(lo - clip.joint_pos, clip.joint_pos - hi)  # (T, 29), > 0 outside
    worst = np.unravel_index(np.argmax(excess), excess.shape)
    if excess[worst] > LIMIT_SLACK:
        j = robot.JOINT_NAMES[worst[1]]
        raise motion.MotionFormatError(
            f"{where}: {j} = {clip.joint_pos[worst]:.3f} rad at frame {worst[0]} is {excess[worst]:.2f} rad outside "
            f"its range [{robot.JOINT_LIMITS[worst[1], 0]:.3f}, {robot.JOINT_LIMITS[worst[1], 1]:.3f}] "
            "(degrees instead of radians, or columns in another joint order?)"
        )
    out = np.flatnonzero((excess > 1e-3).any(axis=0))
    return [
        f"{robot.JOINT_NAMES[j]} leaves its range by up to {excess[:, j].max():.3f} rad"
        for j in out
    ]


class JointReplayNode(ClipPlayerNode):
    source_label = "robot"

    def __init__(self) -> None:
        super().__init__("joint_replay_node")
        self.csv_fps = declare(
            self,
            "csv_fps",
            60.0,
            "frame rate of CSV clips (not stored in the file; 60 for G1 Moves)",
            float_range=(motion.MIN_FPS, motion.MAX_FPS),
        )
        self.setup_player(
            str(motion.default_clip_path()),
            "/reference/robot",
            RobotReference,
            "G1 clip: .csv (36 columns, root quat xyzw), mjlab .npz or m3imic_clip_v1 .npz",
        )

    def load_file(self, path: Path) -> motion.MotionClip:
        clip = motion.load_clip(path, fps=self.csv_fps)
        for w in check_joint_range(clip, str(path)):
            self.get_logger().warn(f"{path}: {w}")
        clip = clip.resample(windows.STREAM_FPS)
        return clip

    def root_of(self, clip: motion.MotionClip) -> tuple[np.ndarray, np.ndarray]:
        return clip.root_pos, clip.root_quat

    def build_message(self, cursors, stamp_msg, frame_index) -> RobotReference:
        q = np.stack([self.items[c.clip].joint_pos[c.frame] for c in cursors])
        roots = [self.timeline.root_pose(c) for c in cursors]
        return encode_reference(
            "robot",
            stamp_msg,
            frame_index,
            frame_id=self.frame_id,
            joint_pos=q,
            root_pos=np.stack([p for p, _ in roots]),
            root_quat=np.stack([r for _, r in roots]),
            **self.root_velocities(cursors),
        )


def main(args=None) -> int:
    return run_node(JointReplayNode, "joint_replay_node", refused=FILE_ERRORS, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
