"""What the three reference nodes share: QoS, parameters, the robot pose for
alignment, the clip-player shell (timer, services, status) and the errors
that refuse a start (``FILE_ERRORS``, for :func:`m3imic_ros.node_main.run_node`).

Each node is a small subclass that says how to load and validate its
files and how to turn window cursors into its message.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu
from std_srvs.srv import Trigger

from m3imic_core import motion
from m3imic_msgs.msg import ReferenceStatus
from m3imic_msgs.srv import Seek
from m3imic_reference import windows
from m3imic_reference.alignment import G1_FORWARD, RobotPose
from m3imic_reference.amass import AmassFormatError
from m3imic_reference.playback import AlignedTimeline, Cursor, PlayState
from m3imic_ros import convert
from m3imic_ros.references import reference_status

# The reference stream: the policy wants the NEWEST window, never a backlog
# (keep-last 1), and reliable delivery because a lost window costs a whole
# control period of tracking (docs/interfaces.md).
REFERENCE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
# Status is for people and monitors: reliable, a short backlog is harmless.
STATUS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE
)
# Robot pose for alignment and mocap input are sensor streams: best effort,
# newest only (a reliable publisher, e.g. a hand-typed one, still matches).
SENSOR_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT
)
# /clock as docs/interfaces.md gives it (reliable, keep last 1).
CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE
)

ALIGN_SOURCES = ("imu", "odom", "none")
PLAY_MODES = ("loop", "once")


class ConfigError(ValueError):
    """A parameter has a value the node cannot run with."""


FILE_ERRORS = (motion.MotionFormatError, AmassFormatError, ConfigError)


def stamp(node: Node) -> Time:
    return node.get_clock().now().to_msg()


# --------------------------------------------------------------- parameters
def declare(
    node: Node,
    name: str,
    default,
    description: str,
    *,
    read_only: bool = True,
    float_range: tuple[float, float] | None = None,
    choices: Sequence[str] | None = None,
):
    """Declare a parameter with its descriptor and return its value (range/choice checked)."""
    desc = ParameterDescriptor(description=description, read_only=read_only)
    if choices:
        desc.additional_constraints = "one of: " + ", ".join(choices)
    if float_range is not None:
        desc.floating_point_range = [
            FloatingPointRange(
                from_value=float(float_range[0]), to_value=float(float_range[1]), step=0.0
            )
        ]
    if isinstance(default, Parameter.Type):
        desc.type = {Parameter.Type.STRING_ARRAY: ParameterType.PARAMETER_STRING_ARRAY}.get(
            default, desc.type
        )
    try:
        value = node.declare_parameter(name, default, desc).value
    except Exception as e:  # out of range / wrong type given on the command line
        raise ConfigError(f"parameter {name!r}: {e}") from None
    if choices and value not in choices:
        raise ConfigError(f"parameter {name!r} = {value!r}; expected one of {list(choices)}")
    return value


class RobotPoseSource:
    """The robot's heading (and xy) for alignment, from ``/imu`` or ``/sim/ground_truth/odom``.

    ``imu``: heading of the IMU orientation, xy taken as the origin -- what a
    real robot has. ``odom``: simulation ground truth, heading and xy
    (evaluation: the reference root then lies exactly under the robot).
    ``none``: no alignment, the clip plays in its recorded frame.
    """

    TOPICS = {"imu": "/imu", "odom": "/sim/ground_truth/odom"}

    def __init__(self, node: Node, source: str) -> None:
        self.source = source
        self.pose: RobotPose | None = None
        self.topic = self.TOPICS.get(source, "")
        if source == "imu":
            node.create_subscription(Imu, self.topic, self._on_imu, SENSOR_QOS)
        elif source == "odom":
            node.create_subscription(Odometry, self.topic, self._on_odom, SENSOR_QOS)

    @property
    def needed(self) -> bool:
        return self.source != "none"

    @property
    def ready(self) -> bool:
        return not self.needed or self.pose is not None

    def _on_imu(self, msg: Imu) -> None:
        q = convert.quat_wxyz(msg.orientation)
        if np.all(np.isfinite(q)) and abs(np.linalg.norm(q) - 1.0) < 0.05:
            self.pose = RobotPose.from_quat(q / np.linalg.norm(q))

    def _on_odom(self, msg: Odometry) -> None:
        p, q = convert.pose_arrays(msg.pose.pose)
        xy = p[:2]
        if (
            np.all(np.isfinite(q))
            and np.all(np.isfinite(xy))
            and abs(np.linalg.norm(q) - 1.0) < 0.05
        ):
            self.pose = RobotPose.from_quat(q / np.linalg.norm(q), xy)


# ------------------------------------------------------------- clip player
class ClipPlayerNode(Node):
    """Shell of a playback node: clip/playlist parameters, 50 Hz timer, services, status.

    Subclasses set ``source_label`` and implement :meth:`load_file` (validate,
    return an object), :meth:`root_of` (its root poses for alignment) and
    :meth:`build_message` (cursors -> message), and call :meth:`setup_player`.
    """

    source_label = "reference"
    forward_axis = G1_FORWARD

    def setup_player(self, default_clip: str, topic: str, msg_type, clip_description: str) -> None:
        self.frame_id = declare(
            self, "frame_id", "world", "header.frame_id of the published windows"
        )
        clip = declare(self, "clip", default_clip, clip_description)
        playlist = (
            declare(
                self,
                "playlist",
                Parameter.Type.STRING_ARRAY,
                "files played one after the other (overrides 'clip')",
            )
            or []
        )
        mode = declare(
            self,
            "mode",
            "loop",
            "loop: start again after the end; once: hold the last frame",
            choices=PLAY_MODES,
        )
        self.autostart = declare(
            self,
            "autostart",
            True,
            "start playing as soon as the robot pose for "
            "alignment is known (else wait for /reference/start)",
        )
        align = declare(
            self,
            "align_source",
            "imu",
            "robot pose the clip start is aligned to: imu (heading), "
            "odom (sim ground truth: heading + xy), none (as recorded)",
            choices=ALIGN_SOURCES,
        )
        status_rate = declare(
            self, "status_rate", 5.0, "ReferenceStatus rate (Hz)", float_range=(0.5, 50.0)
        )

        paths = [p for p in playlist if p] or [clip]
        if not paths or not paths[0]:
            raise ConfigError("no file to play: set 'clip' or 'playlist'")
        # Everything is loaded and validated before anything is published.
        self.items = [self.load_file(Path(p).expanduser()) for p in paths]
        self.names = [Path(p).stem for p in paths]
        self.last_frames = [self.root_of(it)[0].shape[0] - 1 for it in self.items]
        self.timeline = AlignedTimeline(
            [self.root_of(it) for it in self.items],
            loop=(mode == "loop"),
            forward_axis=self.forward_axis,
        )
        self.robot_pose = RobotPoseSource(self, align)
        self.pub = self.create_publisher(msg_type, topic, REFERENCE_QOS)
        self.status_pub = self.create_publisher(ReferenceStatus, "/reference/status", STATUS_QOS)
        self.create_service(Trigger, "/reference/start", self._on_start)
        self.create_service(Trigger, "/reference/pause", self._on_pause)
        self.create_service(Seek, "/reference/seek", self._on_seek)
        self._alignment_text = "not aligned yet"
        self._heading_offset = 0.0
        self._last_now: float | None = None
        self._last_state = PlayState.WAITING
        self._last_clip = -1
        self._message = (
            "waiting for /reference/start"
            if not self.autostart
            else (
                f"waiting for {self.robot_pose.topic} to align the clip"
                if self.robot_pose.needed
                else ""
            )
        )
        self.create_timer(
            1.0 / windows.STREAM_FPS, self._tick
        )  # node clock: follows /clock with use_sim_time
        self.create_timer(1.0 / status_rate, self._publish_status)
        # A timer on the node clock fires only when the clock moves. A lockstep sim that stands still
        # (paused, or waiting for a command) repeats /clock with the same time every 0.5 s wall: on such a
        # repeat the window for the current time goes out (playback starts then if it is due), or goes out
        # again if it already has -- so a policy that starts while the sim is paused gets its first
        # window before the sim resumes (docs/interfaces.md, "Timing and lockstep").
        self._last_clock_ns: int | None = None
        self._last_sent: tuple[int, object] | None = (
            None  # (node clock ns, message) of the newest window
        )
        if self.get_parameter("use_sim_time").value:
            self.create_subscription(ClockMsg, "/clock", self._on_clock, CLOCK_QOS)
        total = sum(n + 1 for n in self.last_frames)
        self.get_logger().info(
            f"{self.source_label}: {len(self.items)} file(s) {', '.join(self.names)} "
            f"({total} frames at 50 fps), mode {mode}, align to {align}, publishing {topic}"
        )

    #: factor on the published root linear velocity (the SMPL-X player's human-to-G1 leg ratio)
    root_velocity_scale = 1.0

    def root_velocities(self, cursors: list[Cursor]) -> dict[str, np.ndarray]:
        """``root_lin_vel`` / ``root_ang_vel`` (K, 3) of the window, world frame: the clip's own
        (aligned) while it plays, zero while a frame is held (paused, finished): the reference stands."""
        k = len(cursors)
        if self.timeline.playback.state is not PlayState.PLAYING:
            return {"root_lin_vel": np.zeros((k, 3)), "root_ang_vel": np.zeros((k, 3))}
        twists = [self.timeline.root_velocity(c) for c in cursors]
        return {
            "root_lin_vel": self.root_velocity_scale * np.stack([v for v, _ in twists]),
            "root_ang_vel": np.stack([w for _, w in twists]),
        }

    # ----- to implement
    def load_file(self, path: Path):  # pragma: no cover - abstract
        raise NotImplementedError

    def root_of(self, item) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - abstract
        raise NotImplementedError

    def build_message(
        self, cursors: list[Cursor], stamp_msg: Time, frame_index: int
    ):  # pragma: no cover
        raise NotImplementedError

    # ----- control
    def _try_start(self, now: float) -> tuple[bool, str]:
        pb = self.timeline.playback
        if pb.state is PlayState.PLAYING:
            return True, "already playing"
        fresh = pb.state in (PlayState.WAITING, PlayState.FINISHED)
        if fresh and not self.robot_pose.ready:
            return False, (
                f"no {self.robot_pose.topic} message yet: cannot align the clip to the robot "
                "(publish it, or set align_source:=none)"
            )
        self.timeline.start(now, self.robot_pose.pose)
        c, t = pb.clip_time(now)
        a = self.timeline.alignment(c.pass_index)
        what = "started" if fresh else "resumed"
        if fresh:
            self._heading_offset = a.yaw
            self._alignment_text = (
                f"aligned to {self.robot_pose.source}: yaw {math.degrees(a.yaw):+.1f} deg, "
                f"shift ({a.tx:+.2f}, {a.ty:+.2f}) m"
            )
        msg = f"{what} {self.names[c.clip]} at {t:.2f} s" + (
            f", {self._alignment_text}" if fresh else ""
        )
        self.get_logger().info(msg)
        self._message = msg
        return True, msg

    def _on_start(self, request, response):
        response.success, response.message = self._try_start(convert.clock_seconds(self))
        return response

    def _on_pause(self, request, response):
        pb = self.timeline.playback
        now = convert.clock_seconds(self)
        if pb.state is not PlayState.PLAYING:
            response.success, response.message = False, f"not playing (state {pb.state.value})"
            return response
        pb.pause(now)
        c, t = pb.clip_time(now)
        response.success, response.message = True, f"paused {self.names[c.clip]} at {t:.2f} s"
        self._message = response.message
        self.get_logger().info(response.message)
        return response

    def _on_seek(self, request, response):
        now = convert.clock_seconds(self)
        if not math.isfinite(request.time):
            response.success, response.message = False, f"time {request.time} is not a number"
            return response
        t = self.timeline.playback.seek(now, request.time)
        c, _ = self.timeline.playback.clip_time(now)
        response.success = True
        response.message = f"seek {self.names[c.clip]} to {t:.2f} s" + (
            f" (clamped from {request.time:.2f} s)"
            if abs(t - request.time) > 0.5 / windows.STREAM_FPS
            else ""
        )
        self._message = response.message
        self.get_logger().info(response.message)
        return response

    # ----- stream
    def _on_clock(self, msg: ClockMsg) -> None:
        t = convert.nanoseconds(msg.clock)
        standing = t == self._last_clock_ns and self.get_clock().now().nanoseconds == t
        self._last_clock_ns = t
        if not standing:
            return  # the clock moved: the timer publishes (at 50 Hz, whatever the /clock rate)
        if self._last_sent is not None and self._last_sent[0] == t:
            self.pub.publish(self._last_sent[1])  # the same window again (same frame_index)
        else:
            self._tick()

    def _tick(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        now = now_ns * 1e-9
        pb = self.timeline.playback
        if self._last_now is not None and now < self._last_now - 1e-9:
            pb.rebase(now)
            self.get_logger().warn(
                f"clock jumped back {self._last_now - now:.3f} s (sim reset?): continuing "
                "from the current frame"
            )
        self._last_now = now
        if pb.state is PlayState.WAITING:
            if self.autostart and self.robot_pose.ready:
                self.autostart = (
                    False  # once: a finished clip is not restarted behind the operator's back
                )
                self._try_start(now)
            else:
                if self.autostart:
                    self.get_logger().info(
                        f"waiting for {self.robot_pose.topic} to align the clip "
                        "(or set align_source:=none)",
                        throttle_duration_sec=5.0,
                    )
                return
        cursors = pb.window(now)
        if pb.state is not self._last_state or cursors[0].clip != self._last_clip:
            if pb.state is PlayState.FINISHED:
                self._message = f"finished {self.names[cursors[0].clip]}: holding its last frame"
                self.get_logger().info(self._message)
            elif cursors[0].clip != self._last_clip and self._last_clip >= 0:
                self.get_logger().info(f"now playing {self.names[cursors[0].clip]}")
            self._last_state, self._last_clip = pb.state, cursors[0].clip
        msg = self.build_message(cursors, convert.time_from_ns(now_ns), pb.stream_index(now))
        self.pub.publish(msg)
        self._last_sent = (now_ns, msg)

    def _publish_status(self) -> None:
        pb = self.timeline.playback
        now = convert.clock_seconds(self)
        c, t = pb.clip_time(now)
        self.status_pub.publish(self._status(c, t, pb.stream_index(now), pb.state.value))

    def _status(self, c: Cursor, t: float, index: int, state: str) -> ReferenceStatus:
        last = self.last_frames[c.clip]
        st = reference_status(
            stamp(self),
            f"{self.get_name()}/{self.source_label}",
            self.names[c.clip],
            t,
            last / windows.STREAM_FPS,
            index,
            state,
            f"frame {c.frame}/{last} of clip {c.clip + 1}/{len(self.items)}; {self._message} "
            f"[{self._alignment_text}]",
        )
        st.heading_offset = float(self._heading_offset)
        return st
