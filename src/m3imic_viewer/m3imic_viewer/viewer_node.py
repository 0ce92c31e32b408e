"""ROS 2 node: the stack in a browser — the G1, the reference ghost, the policy's status, buttons.

    ros2 run m3imic_viewer viewer_node                      # then open http://localhost:8080
    ros2 run m3imic_viewer viewer_node --ros-args -p host:=0.0.0.0 -p port:=8081

A thin shell around :mod:`m3imic_viewer.view_state` (ROS-free poses and
text) and :mod:`m3imic_viewer.viser_scene` (the web scene; viser serves its
own page, no internet needed). Its own process: subscriptions keep only the
newest message (best effort for the sensor streams), a wall-clock timer draws
at most ``rate`` Hz, and viser sends in its own thread — the control loop
never waits for it. Buttons queue service requests that the node's thread
sends (rclpy is used from one thread only).
"""

from __future__ import annotations

import queue
import sys
import time

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger

from m3imic_core import robot
from m3imic_core.kinematic_pose import PoseError
from m3imic_core.parameters import unknown_parameters_error
from m3imic_msgs.msg import (
    EndEffectorReference,
    HumanPoseReference,
    PolicyStatus,
    RobotReference,
    SimStatus,
)
from m3imic_msgs.srv import SetModality
from m3imic_ros.convert import pose_arrays
from m3imic_ros.node_main import run_node
from m3imic_ros.references import (
    ReferenceRejected,
    first_ee_frame,
    first_human_frame,
    first_robot_frame,
)

from .view_state import FrameGate, ViewState, follow_camera, status_markdown

PARAMETERS = {
    "host": ("127.0.0.1", "address to serve on (0.0.0.0: every interface; the page can E-stop)"),
    "port": (8080, "HTTP port of the page"),
    "rate": (30.0, "most frames drawn per second [Hz, wall clock]; newer input supersedes older"),
    "base_topic": ("/sim/ground_truth/odom", "nav_msgs/Odometry of the pelvis in the world"),
}
MODALITIES = ("robot", "human", "ee")
_SENSOR = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
_LATEST = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)


class ParameterError(ValueError):
    pass


def _fields(msg, names: tuple[str, ...]) -> dict:
    return {n: getattr(msg, n) for n in names}


class ViewerNode(Node):
    def __init__(self) -> None:
        super().__init__("viewer_node")
        v = {n: self.declare_parameter(n, d).value for n, (d, _) in PARAMETERS.items()}
        unknown = unknown_parameters_error(getattr(self, "_parameter_overrides", {}) or {}, v)
        if unknown:
            raise ParameterError(unknown)
        if not 1 <= v["port"] <= 65535:
            raise ParameterError(f"port={v['port']} is outside [1, 65535]")
        try:
            self.gate = FrameGate(v["rate"])
        except ValueError as e:
            raise ParameterError(str(e)) from e
        self.state = ViewState()
        import viser  # after the parameters: a bad one is refused without starting a server

        from .viser_scene import RobotScene

        self.server = viser.ViserServer(host=v["host"], port=v["port"], verbose=False)
        cam = self.server.initial_camera  # beside and above a standing G1 at the origin
        cam.position, cam.look_at = (2.4, -2.4, 1.6), (0.0, 0.0, 0.7)
        self.scene = RobotScene(
            self.server, self.state.robot_kin.visual_meshes(), self.state.robot_kin.body_names
        )
        # the default pose until a joint state arrives
        self.scene.set_pose("robot", self.state.robot_pose())
        self._drawn = (self.state.robot_version, self.state.reference_version)
        self._requests: queue.SimpleQueue = queue.SimpleQueue()
        self._build_gui()

        self.create_subscription(JointState, "/joint_states", self._on_joints, _SENSOR)
        self.create_subscription(Odometry, v["base_topic"], self._on_base, _SENSOR)
        self.create_subscription(RobotReference, "/reference/robot", self._on_robot_ref, _LATEST)
        self.create_subscription(EndEffectorReference, "/reference/ee", self._on_ee_ref, _LATEST)
        self.create_subscription(
            HumanPoseReference, "/reference/human", self._on_human_ref, _LATEST
        )
        self.create_subscription(PolicyStatus, "/policy/status", self._on_policy, 10)
        self.create_subscription(SimStatus, "/sim/status", self._on_sim, 10)
        self.cli = {
            "enable": self.create_client(Trigger, "/policy/enable"),
            "disable": self.create_client(Trigger, "/policy/disable"),
            "estop": self.create_client(SetBool, "/policy/estop"),
            "modality": self.create_client(SetModality, "/policy/set_modality"),
        }
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(self.gate.period, self._draw, clock=wall)
        self.create_timer(0.5, self._panel, clock=wall)
        port = self.server.get_port()  # viser moves on to the next free port when this one is taken
        if port != v["port"]:
            self.get_logger().warning(f"port {v['port']} is taken: serving on {port}")
        shown = "localhost" if v["host"] in ("127.0.0.1", "0.0.0.0") else v["host"]
        self.url = f"http://{shown}:{port}"
        self.get_logger().info(f"viewer serving {self.url} (open it in a browser)")

    # ------------------------------------------------------------------ gui
    def _build_gui(self) -> None:
        gui = self.server.gui
        self.md = gui.add_markdown("waiting for the stack …")
        self.follow = gui.add_checkbox("Camera follows the robot", False)
        b_enable = gui.add_button("Enable policy")
        b_disable = gui.add_button("Disable (STANDBY)")
        b_estop = gui.add_button("E-STOP", color="red")
        b_release = gui.add_button("Release E-stop")
        mod = gui.add_dropdown("Modality", MODALITIES, initial_value="robot")
        b_mod = gui.add_button("Switch modality")
        self.reply = gui.add_markdown("")
        b_enable.on_click(lambda _: self._requests.put(("enable", Trigger.Request())))
        b_disable.on_click(lambda _: self._requests.put(("disable", Trigger.Request())))
        b_estop.on_click(lambda _: self._requests.put(("estop", SetBool.Request(data=True))))
        b_release.on_click(lambda _: self._requests.put(("estop", SetBool.Request(data=False))))
        b_mod.on_click(
            lambda _: self._requests.put(("modality", SetModality.Request(modality=mod.value)))
        )

    def _send_requests(self) -> None:
        while True:
            try:
                name, req = self._requests.get_nowait()
            except queue.Empty:
                return
            cli = self.cli[name]
            if not cli.service_is_ready():
                self.reply.content = f"`{cli.srv_name}` is not available"
                continue
            fut = cli.call_async(req)
            fut.add_done_callback(lambda f, s=cli.srv_name: self._on_reply(s, f))

    def _on_reply(self, srv: str, fut) -> None:
        r = fut.result()
        self.reply.content = f"`{srv}`: {'ok' if r.success else 'refused'} — {r.message}"

    # --------------------------------------------------------------- inputs
    def _drop(self, topic: str, why: str) -> None:
        self.state.rejected += 1
        self.get_logger().warning(
            f"dropped a {topic} message ({why}); {self.state.rejected} dropped so far",
            throttle_duration_sec=5.0,
        )

    def _on_joints(self, msg: JointState) -> None:
        try:
            self.state.set_joints(list(msg.name), np.asarray(msg.position, dtype=np.float64))
        except (PoseError, ValueError) as e:
            return self._drop("/joint_states", str(e))
        self.gate.offer()

    def _on_base(self, msg: Odometry) -> None:
        try:
            self.state.set_base(*pose_arrays(msg.pose.pose))
        except PoseError as e:
            return self._drop("base pose", str(e))
        self.gate.offer()

    def _on_robot_ref(self, msg: RobotReference) -> None:
        try:
            self.state.set_robot_reference(
                *first_robot_frame(msg), msg.frame_index / robot.MOTION_FPS
            )
        except (PoseError, ReferenceRejected, ValueError) as e:
            return self._drop("/reference/robot", str(e))
        self.gate.offer()

    def _on_ee_ref(self, msg: EndEffectorReference) -> None:
        try:
            self.state.set_ee_reference(*first_ee_frame(msg), msg.frame_index / robot.MOTION_FPS)
        except (PoseError, ReferenceRejected, ValueError) as e:
            return self._drop("/reference/ee", str(e))
        self.gate.offer()

    def _on_human_ref(self, msg: HumanPoseReference) -> None:
        try:
            self.state.set_human_reference(
                *first_human_frame(msg), msg.frame_index / robot.MOTION_FPS
            )
        except (PoseError, ReferenceRejected, ValueError) as e:
            return self._drop("/reference/human", str(e))
        self.gate.offer()

    def _on_policy(self, msg: PolicyStatus) -> None:
        self.state.policy = _fields(
            msg,
            (
                "state",
                "modality",
                "tick_period_mean",
                "tick_period_max",
                "compute_time_p99",
                "missed_ticks",
                "dropped_references",
                "invalid_inputs",
                "message",
            ),
        )

    def _on_sim(self, msg: SimStatus) -> None:
        self.state.sim = _fields(msg, ("mode", "fallen", "sim_time", "real_time_factor"))

    # ---------------------------------------------------------------- output
    def _draw(self) -> None:
        self._send_requests()
        if not self.gate.due(time.monotonic()):
            return
        st = self.state
        robot_moved = st.robot_version != self._drawn[0]
        reference_moved = st.reference_version != self._drawn[1]
        self._drawn = (st.robot_version, st.reference_version)
        with self.server.atomic():  # only what moved since the last frame is sent
            if robot_moved:
                self.scene.set_pose("robot", st.robot_pose())
                if self.follow.value:
                    self._follow(st.base[0])
            if reference_moved:
                ghost = st.ghost_pose()
                self.scene.set_ghost_visible(ghost is not None)
                if ghost is not None:
                    self.scene.set_pose("ghost", ghost)
                self.scene.set_targets(st.ee_targets())
                self.scene.set_skeleton(st.human_skeleton())

    def _follow(self, pelvis: np.ndarray) -> None:
        """Every browser's camera moves with the robot (at most 10 times a second)."""
        now = time.monotonic()
        if now < getattr(self, "_next_follow", 0.0):
            return
        self._next_follow = now + 0.1
        for client in self.server.get_clients().values():
            cam = client.camera
            cam.position, cam.look_at = follow_camera(cam.position, cam.look_at, pelvis)

    def _panel(self) -> None:
        self.state.tracking_error_mm()
        self.md.content = status_markdown(self.state, self.gate)

    def close(self) -> None:
        self.server.stop()


def main(args: list[str] | None = None) -> int:
    return run_node(ViewerNode, "viewer_node", refused=(ParameterError, OSError), args=args)


if __name__ == "__main__":
    sys.exit(main())
