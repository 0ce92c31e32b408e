"""mocap_ee_node: end-effector references -> /reference/ee (ee modality).

``source:=live`` (teleoperation): world poses of the root link and the 5
end-effector links from a mocap / VR rig, either one
``geometry_msgs/PoseStamped`` per link on ``/mocap/<link>/pose`` or one
``geometry_msgs/PoseArray`` on ``/mocap/poses`` (order: ``link_names``),
expressed in the root frame; ``live_mode`` hold or delay (see mocap.py).

``source:=file``: the end effectors of a G1 clip by forward kinematics,
played like joint_replay_node plays joints (same services and status).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from geometry_msgs.msg import PoseArray, PoseStamped
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from m3imic_core import layout, motion, robot
from m3imic_core import rotations as rot
from m3imic_msgs.msg import EndEffectorReference, ReferenceStatus
from m3imic_reference import alignment, mocap, windows
from m3imic_reference.ee_clip import EeTrajectory, ee_trajectory
from m3imic_reference.joint_replay_node import check_joint_range
from m3imic_reference.node_common import (
    ALIGN_SOURCES,
    FILE_ERRORS,
    REFERENCE_QOS,
    STATUS_QOS,
    ClipPlayerNode,
    ConfigError,
    RobotPoseSource,
    declare,
    stamp,
)
from m3imic_ros import convert
from m3imic_ros.node_main import run_node
from m3imic_ros.references import encode_reference, reference_status

# Mocap input: best effort (docs/interfaces.md), a few deep so that samples
# arriving between two executor passes reach the delay buffer.
MOCAP_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT
)
_Y_UP_TO_Z_UP = np.array(
    [math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0]
)  # +90 deg about x


class MocapEeNode(ClipPlayerNode):
    source_label = "ee"

    def __init__(self) -> None:
        super().__init__("mocap_ee_node")
        self.source = declare(
            self,
            "source",
            "live",
            "live: mocap/VR topics; file: FK of a G1 clip",
            choices=("live", "file"),
        )
        if self.source == "file":
            self.csv_fps = declare(
                self,
                "csv_fps",
                60.0,
                "frame rate of CSV clips",
                float_range=(motion.MIN_FPS, motion.MAX_FPS),
            )
            from m3imic_core import scene

            self._model = scene.load_model()
            self.setup_player(
                str(motion.default_clip_path()),
                "/reference/ee",
                EndEffectorReference,
                "G1 clip whose end effectors (FK) are played",
            )
        else:
            self._setup_live()

    # ------------------------------------------------------------ file mode
    def load_file(self, path: Path) -> EeTrajectory:
        clip = motion.load_clip(path, fps=self.csv_fps)
        for w in check_joint_range(clip, str(path)):
            self.get_logger().warn(f"{path}: {w}")
        return ee_trajectory(self._model, clip.resample(windows.STREAM_FPS))

    def root_of(self, traj: EeTrajectory) -> tuple[np.ndarray, np.ndarray]:
        return traj.root_pos, traj.root_quat

    def build_message(self, cursors, stamp_msg, frame_index) -> EndEffectorReference:
        pos = np.stack([self.items[c.clip].ee_pos[c.frame] for c in cursors])
        quat = np.stack([self.items[c.clip].ee_quat[c.frame] for c in cursors])
        root = np.stack([self.timeline.root_pose(c)[1] for c in cursors])
        return encode_reference(
            "ee",
            stamp_msg,
            frame_index,
            frame_id=self.frame_id,
            ee_pos=pos,
            ee_quat=quat,
            root_quat=root,
            **self.root_velocities(cursors),
        )

    # ------------------------------------------------------------ live mode
    def _setup_live(self) -> None:
        self.frame_id = declare(
            self, "frame_id", "world", "header.frame_id of the published windows"
        )
        live_input = declare(
            self,
            "live_input",
            "pose_stamped",
            "pose_stamped: /mocap/<link>/pose per link; "
            "pose_array: /mocap/poses in link_names order",
            choices=("pose_stamped", "pose_array"),
        )
        root_link = declare(
            self, "root_link", robot.ROOT_BODY, "input name of the root (pelvis) link"
        )
        ee_links = declare(
            self,
            "ee_links",
            list(robot.END_EFFECTOR_BODIES),
            "input names of the 5 end-effector links, in the order "
            + ", ".join(robot.END_EFFECTOR_BODIES),
        )
        link_names = declare(
            self,
            "link_names",
            [root_link, *ee_links],
            "PoseArray order: input link name of every pose of /mocap/poses",
        )
        mode = declare(
            self,
            "live_mode",
            "hold",
            "hold: newest frame, no future; delay: play 'delay' s late with a true future window",
            choices=mocap.MODES,
        )
        delay = declare(
            self,
            "delay",
            layout.FRAME_DT * (layout.HORIZON - 1),
            "delay mode: seconds behind the input (0.36 s fills all 10 frames)",
            float_range=(0.0, 2.0),
        )
        stale = declare(
            self,
            "stale_timeout",
            0.5,
            "stop publishing when the input is older than this (s); "
            "0: hold the last frame for ever (hand-typed input)",
            float_range=(0.0, 60.0),
        )
        self.use_stamps = declare(
            self,
            "use_message_stamps",
            False,
            "time input by header.stamp (rig clock = node clock) instead of arrival time",
        )
        self.up = declare(self, "mocap_up", "z", "up axis of the mocap world", choices=("z", "y"))
        align = declare(
            self,
            "align_source",
            "imu",
            "robot pose the operator's heading is aligned to",
            choices=ALIGN_SOURCES,
        )
        status_rate = declare(
            self, "status_rate", 5.0, "ReferenceStatus rate (Hz)", float_range=(0.5, 50.0)
        )
        try:
            self.live = mocap.LiveEndEffectors(root_link, ee_links, mode, delay, stale)
        except ValueError as e:
            raise ConfigError(str(e)) from None
        self.link_names = list(link_names)
        missing = [n for n in self.live.links if n not in self.link_names]
        if live_input == "pose_array" and missing:
            raise ConfigError(
                f"link_names {self.link_names} lacks {missing} (root_link + ee_links)"
            )
        max_tilt = declare(
            self,
            "align_max_tilt",
            20.0,
            "align the operator's heading only while the robot's tilt is below this (deg)",
            float_range=(1.0, 90.0),
        )
        self.robot_pose = RobotPoseSource(self, align)
        self.aligner = alignment.LiveHeadingAlignment(
            needed=self.robot_pose.needed, max_tilt=math.radians(max_tilt)
        )
        self.create_service(Trigger, "/reference/ee/align", self._on_align)
        self._t_first: float | None = None
        self._last_index = -1
        self._state = "WAITING"
        self._bad_logged = 0
        if live_input == "pose_stamped":
            for name in self.live.links:
                self.create_subscription(
                    PoseStamped,
                    f"/mocap/{name}/pose",
                    lambda m, n=name: self._on_pose(n, m),
                    MOCAP_QOS,
                )
        else:
            self.create_subscription(PoseArray, "/mocap/poses", self._on_pose_array, MOCAP_QOS)
        self.pub = self.create_publisher(EndEffectorReference, "/reference/ee", REFERENCE_QOS)
        self.status_pub = self.create_publisher(ReferenceStatus, "/reference/status", STATUS_QOS)
        self.create_timer(1.0 / windows.STREAM_FPS, self._live_tick)
        self.create_timer(1.0 / status_rate, self._live_status)
        topics = (
            ", ".join(f"/mocap/{n}/pose" for n in self.live.links)
            if live_input == "pose_stamped"
            else f"/mocap/poses {self.link_names}"
        )
        self.get_logger().info(
            f"ee live: {mode} mode ({self.live.num_frames} frame window, delay "
            f"{self.live.delay:.2f} s), input {topics}"
        )

    def _time_of(self, header) -> float:
        if self.use_stamps:
            return convert.seconds(header.stamp)
        return convert.clock_seconds(self)

    def _add(self, name: str, t: float, pose) -> None:
        pos, q = convert.pose_arrays(pose)
        if self.up == "y":
            pos = rot.quat_apply(_Y_UP_TO_Z_UP, pos)
            q = rot.quat_mul(_Y_UP_TO_Z_UP, q)
        if not self.live.add(name, t, pos, q):
            self._bad(
                f"rejected a pose of {name} (non-finite, not a unit quaternion, or older than the last)"
            )

    def _bad(self, text: str) -> None:
        self.get_logger().warn(
            f"{text}; {self.live.rejected} rejected so far", throttle_duration_sec=2.0
        )

    def _on_pose(self, name: str, msg: PoseStamped) -> None:
        self._add(name, self._time_of(msg.header), msg.pose)

    def _on_pose_array(self, msg: PoseArray) -> None:
        if len(msg.poses) != len(self.link_names):
            self.live.rejected += 1
            self._bad(
                f"/mocap/poses has {len(msg.poses)} poses, link_names names {len(self.link_names)}"
            )
            return
        t = self._time_of(msg.header)
        for name, pose in zip(self.link_names, msg.poses):
            if name in self.live.links:
                self._add(name, t, pose)

    def _live_tick(self) -> None:
        now = convert.clock_seconds(self)
        state = self.live.state(now)
        if state == "LIVE":
            w = self.live.window(now)
            applied = self.aligner.update(self.robot_pose.pose, w.root_quat[0])
            if applied:
                self.get_logger().info(applied)
            if self.aligner.alignment is None:
                state = "WAITING"  # never stream an operator whose heading is not aligned yet
        if state != self._state:
            why = f" ({self.aligner.waiting_reason})" if self.aligner.waiting_reason else ""
            self.get_logger().info(f"live input {self._state} -> {state}{why}")
            self._state = state
        if state != "LIVE":
            return
        if self._t_first is None:
            self._t_first = now
        # 50 fps stream time since the first frame, strictly increasing: timer jitter (two ticks
        # rounding to one index) or a clock jump back (sim reset) never repeat or lower it.
        index = int(math.floor((now - self._t_first) * windows.STREAM_FPS + 0.5))
        if index <= self._last_index:
            index = self._last_index + 1
        self._last_index = index
        msg = encode_reference(
            "ee",
            stamp(self),
            index,
            frame_id=self.frame_id,
            ee_pos=w.ee_pos,
            ee_quat=w.ee_quat,
            root_quat=self.aligner.alignment.rotate(w.root_quat),
            root_lin_vel=self.aligner.alignment.rotate_vectors(w.root_lin_vel),
            root_ang_vel=self.aligner.alignment.rotate_vectors(w.root_ang_vel),
        )
        msg.source_latency = max(0.0, now - w.sample_time)  # input age + preview delay
        self.pub.publish(msg)

    def _on_align(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        res.message = self.aligner.request()
        res.success = self.aligner.needed
        self.get_logger().info(f"/reference/ee/align: {res.message}")
        return res

    def _live_status(self) -> None:
        now = convert.clock_seconds(self)
        newest = self.live.newest_time()
        input_age = -1.0 if newest is None else now - newest
        age = "" if newest is None else f", input age {input_age:.3f} s"
        preview = f", preview delay {self.live.delay:.2f} s" if self.live.mode == "delay" else ""
        if not self.robot_pose.ready:
            waiting = f", waiting for {self.robot_pose.topic} to align"
        elif self.aligner.waiting_reason:
            waiting = f", {self.aligner.waiting_reason}"
        else:
            waiting = ""
        heading = (
            f", heading offset {math.degrees(self.aligner.alignment.yaw):+.1f} deg"
            if self.aligner.alignment is not None
            else ""
        )
        text = (
            f"{self.live.mode} mode, {self.live.received} poses received, {self.live.rejected} rejected"
            f"{age}{preview}{heading}{waiting}"
        )
        st = reference_status(
            stamp(self),
            f"{self.get_name()}/ee",
            "",
            0.0,
            0.0,
            max(self._last_index, 0),
            {"LIVE": "LIVE", "STALE": "WAITING", "WAITING": "WAITING"}[self._state],
            text,
        )
        st.input_age = float(input_age)
        st.preview_delay = float(self.live.delay)
        st.heading_offset = 0.0 if self.aligner.alignment is None else self.aligner.alignment.yaw
        self.status_pub.publish(st)


def main(args=None) -> int:
    return run_node(MocapEeNode, "mocap_ee_node", refused=FILE_ERRORS, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
