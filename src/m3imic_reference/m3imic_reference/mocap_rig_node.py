"""mocap_rig_node: a G1 clip streamed as a live mocap / VR rig (``/mocap/poses``).

Stands in for the operator when a teleoperation set-up is tried: publishes
the pelvis and the 5 end-effector links of a clip (``m3imic_reference.rig``)
as one ``geometry_msgs/PoseArray`` per sample, in the order of
``mocap_ee_node``'s default ``link_names``, stamped with the node clock when
the sample is taken — what ``mocap_ee_node source:=live
live_input:=pose_array`` expects from a rig.

    ros2 run m3imic_reference mocap_rig_node --ros-args -p lead_in:=5.0
"""

from __future__ import annotations

from geometry_msgs.msg import Pose, PoseArray
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from m3imic_core import motion, scene
from m3imic_reference.joint_replay_node import check_joint_range
from m3imic_reference.node_common import FILE_ERRORS, ConfigError, declare, stamp
from m3imic_reference.rig import LINKS, RigClip, RigReplay
from m3imic_ros.convert import clock_seconds, set_pose
from m3imic_ros.node_main import run_node

RIG_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT
)


class MocapRigNode(Node):
    """Thin ROS shell: a timer samples :class:`RigReplay` and publishes ``/mocap/poses``."""

    def __init__(self) -> None:
        super().__init__("mocap_rig_node")
        node = self
        path = declare(
            node, "clip", str(motion.default_clip_path()), "G1 clip streamed as the operator"
        )
        csv_fps = declare(
            node,
            "csv_fps",
            60.0,
            "frame rate of CSV clips",
            float_range=(motion.MIN_FPS, motion.MAX_FPS),
        )
        rate = declare(node, "rate", 50.0, "rig sample rate (Hz)", float_range=(1.0, 500.0))
        lead_in = declare(
            node,
            "lead_in",
            3.0,
            "seconds of the first frame before the clip moves (the operator stands still)",
            float_range=(0.0, 600.0),
        )
        loop = declare(node, "loop", False, "start the clip again at its end (else hold the last)")
        try:
            clip = motion.load_clip(path, fps=csv_fps)
        except (OSError, motion.MotionFormatError) as e:
            raise ConfigError(f"clip {path}: {e}") from None
        for w in check_joint_range(clip, path):
            node.get_logger().warn(f"{path}: {w}")
        self.replay = RigReplay(RigClip.from_clip(scene.load_model(), clip), lead_in, loop)
        self.msg = PoseArray(poses=[Pose() for _ in LINKS])
        self.msg.header.frame_id = "mocap"
        self.pub = node.create_publisher(PoseArray, "/mocap/poses", RIG_QOS)
        self.t0: float | None = None
        node.create_timer(1.0 / rate, self._tick)
        node.get_logger().info(
            f"rig: {path} ({self.replay.clip.duration:.2f} s) after a {lead_in:g} s lead-in, "
            f"{rate:g} Hz on /mocap/poses, links {', '.join(LINKS)}"
        )

    def _tick(self) -> None:
        now = clock_seconds(self)
        if self.t0 is None or now < self.t0:  # first sample, or the clock jumped back
            self.t0 = now
        pos, quat = self.replay.poses_at(now - self.t0)
        for pose, p, q in zip(self.msg.poses, pos, quat):
            set_pose(pose, p, q)
        self.msg.header.stamp = stamp(self)
        self.pub.publish(self.msg)


def main(args=None) -> int:
    return run_node(MocapRigNode, "mocap_rig_node", refused=FILE_ERRORS, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
