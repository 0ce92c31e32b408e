"""ROS 2 node ``g1_bridge_node``: the stack's joint topics <-> the G1's own low-level messages.

A thin rclpy shell around :class:`m3imic_bridge.bridge.Bridge`: ``/joint_command``
(``m3imic_msgs/JointCommand``) in, ``/lowcmd`` (``unitree_hg/LowCmd``, CRC sealed) out at
``command_rate``; ``/lowstate`` (``unitree_hg/LowState``) in, ``/joint_states`` + ``/imu`` out,
stamped; ``/bridge/enable`` (``std_srvs/SetBool``) is the operator's switch. Nothing is sent before
the robot's state has arrived and the operator has enabled the bridge. See the package README for
topics, parameters, the network set-up and the gantry procedure.

    ros2 run m3imic_bridge g1_bridge_node
"""

from __future__ import annotations

import sys

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import SetBool

from m3imic_bridge.bridge import Bridge, Mode
from m3imic_bridge.config import BridgeConfig, ConfigError, parameter_table
from m3imic_core import g1_lowlevel as ll
from m3imic_msgs.msg import JointCommand
from m3imic_ros import convert
from m3imic_ros.node_main import run_node
from m3imic_ros.parameters import declare_table
from unitree_hg.msg import LowCmd, LowState

# The robot's streams: reliable, as Unitree's own ROS 2 examples subscribe and publish them.
QOS_LOW = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
)
QOS_LOWCMD = QoSProfile(
    depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
)
# The stack's sensor topics, as the sim publishes them (best effort, newest only).
QOS_SENSOR = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST
)


class BridgeNode(Node):
    """See the module docstring."""

    def __init__(self) -> None:
        super().__init__("g1_bridge_node")
        self.cfg = self._declare_config()
        self.core = Bridge(self.cfg)
        c = self.cfg
        self.pub_lowcmd = self.create_publisher(LowCmd, "/lowcmd", QOS_LOWCMD)
        self.pub_joint = self.create_publisher(JointState, "/joint_states", QOS_SENSOR)
        self.pub_imu = self.create_publisher(Imu, "/imu", QOS_SENSOR)
        self.pub_clock = (
            self.create_publisher(ClockMsg, "/clock", QOS_LOW) if c.clock_relay else None
        )
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        # lockstep (command_rate 0): every command is a period, none may be dropped
        cmd_qos = QOS_LOWCMD if c.command_rate == 0 else QOS_LOW
        self.create_subscription(JointCommand, "/joint_command", self._on_command, cmd_qos)
        # the robot's streams travel as CDR bytes (ll.LOWSTATE_CDR): rclpy's message objects would
        # cost ~1.5 ms per LowState and LowCmd, most of a core at 500 Hz
        self.create_subscription(LowState, "/lowstate", self._on_lowstate, QOS_LOW, raw=True)
        self.create_service(SetBool, "/bridge/enable", self._on_enable)
        if c.command_rate > 0:
            self.create_timer(1.0 / c.command_rate, self._send)
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0, self._publish_diagnostics, clock=self._wall)

        self._js = JointState(name=list(self.core.map.joint_names))
        self._imu = Imu()
        self._imu.header.frame_id = c.imu_frame
        self._tick_ns: int | None = None
        self.get_logger().info(
            f"G1 bridge ({c.robot_variant}, {len(self.core.map.joint_names)} joints): "
            f"LowCmd {'per /joint_command' if c.command_rate == 0 else f'at {c.command_rate:g} Hz'}, "
            f"watchdog {c.command_timeout:g} s; sending nothing until /lowstate arrives and "
            "/bridge/enable is called"
        )

    # --------------------------------------------------------------- params
    def _declare_config(self) -> BridgeConfig:
        values = declare_table(self, parameter_table(), ConfigError)
        return BridgeConfig(**values).validate()

    # --------------------------------------------------------------- clock
    def now(self) -> float:
        """The bridge's time: LowState.tick under clock_relay (the lockstep sim), else the node clock."""
        if self.cfg.clock_relay:
            return -np.inf if self._tick_ns is None else self._tick_ns * 1e-9
        return convert.clock_seconds(self)

    def _log_events(self) -> None:
        for ev in self.core.pop_events():
            if "-> DAMPING" in ev or "-> FAULT" in ev:
                self.get_logger().warning(ev)
            else:
                self.get_logger().info(ev)

    def _drop(self, text: str) -> None:
        c = self.core
        self.get_logger().error(
            f"{text} ({c.states_dropped} states, {c.commands_dropped} commands dropped so far)",
            throttle_duration_sec=1.0,
        )

    # -------------------------------------------------------------- callbacks
    def _on_lowstate(self, data: bytes) -> None:
        try:
            rec = ll.LOWSTATE_CDR.decode(data)
        except ValueError as e:
            self.core.states += 1
            self.core.states_dropped += 1
            self._drop(f"/lowstate dropped: {e}")
            return
        if self.cfg.clock_relay:
            self._tick_ns = int(rec["tick"]) * 1_000_000
        now = self.now()
        r = self.core.on_state(rec, now)
        if r is None:
            self._drop(self.core.last_drop)
            return
        stamp = (
            convert.time_from_ns(self._tick_ns)
            if self.cfg.clock_relay
            else self.get_clock().now().to_msg()
        )
        js = self._js
        js.header.stamp = stamp
        js.position, js.velocity, js.effort = r.q.tolist(), r.dq.tolist(), r.tau.tolist()
        self.pub_joint.publish(js)
        imu = self._imu
        imu.header.stamp = stamp
        convert.set_quat(imu.orientation, r.quat_wxyz.tolist())
        convert.set_xyz(imu.angular_velocity, r.gyro.tolist())
        convert.set_xyz(imu.linear_acceleration, r.accel.tolist())
        self.pub_imu.publish(imu)
        if (
            self.pub_clock is not None
        ):  # after the state: a policy ticking on /clock sees this state
            self.pub_clock.publish(ClockMsg(clock=stamp))
        if self.cfg.command_rate == 0:
            before = self.core.mode
            if self.core.update(now) is not before and self.core.mode is Mode.DAMPING:
                self._send()  # the watchdog fired: say so to the robot once
        self._log_events()

    def _on_command(self, msg: JointCommand) -> None:
        err = self.core.on_command(msg, self.now())
        if err:
            self._drop(err)
        elif self.cfg.command_rate == 0:
            self._send()
        self._log_events()

    def _send(self) -> None:
        rec = self.core.output(self.now())
        self._log_events()
        if rec is None:
            return
        self.pub_lowcmd.publish(ll.LOWCMD_CDR.encode(rec))

    def _on_enable(self, req: SetBool.Request, res: SetBool.Response) -> SetBool.Response:
        res.success, res.message = self.core.set_enabled(bool(req.data), self.now())
        text = f"/bridge/enable {bool(req.data)}: {res.message}"
        # (rclpy wants one severity per logging call site: two calls)
        if res.success:
            self.get_logger().info(text)
        else:
            self.get_logger().warning(text, throttle_duration_sec=1.0)
        self._log_events()
        return res

    def _publish_diagnostics(self) -> None:
        c = self.core
        d = DiagnosticStatus(name="m3imic_bridge: G1 low-level bridge", hardware_id="unitree_g1")
        if c.mode is Mode.FAULT:
            d.level, d.message = DiagnosticStatus.ERROR, f"FAULT: {c.fault}"
        elif c.mode is Mode.ACTIVE:
            d.level, d.message = DiagnosticStatus.OK, "ACTIVE"
        else:
            d.level, d.message = DiagnosticStatus.WARN, c.mode.value
        d.values = [
            KeyValue(key=k, value=str(v))
            for k, v in (
                ("mode", c.mode.value),
                ("states", c.states),
                ("states_dropped", c.states_dropped),
                ("commands", c.commands),
                ("commands_dropped", c.commands_dropped),
                ("lowcmd_sent", c.sent),
                ("last_drop", c.last_drop),
            )
        ]
        arr = DiagnosticArray(status=[d])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(arr)


def main(args: list[str] | None = None) -> int:
    return run_node(BridgeNode, "g1_bridge_node", refused=(ConfigError,), args=args)


if __name__ == "__main__":
    sys.exit(main())
