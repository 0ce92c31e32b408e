"""ROS 2 node: the MuJoCo G1 as the policy sees a real robot.

A thin rclpy shell around :class:`m3imic_sim.simulator.Simulator`: it
declares the parameters (:mod:`m3imic_sim.config`), turns /joint_command
messages into validated commands (:mod:`m3imic_core.command_check`), runs the
clock (realtime or lockstep) and publishes what a G1 behind a ROS bridge
publishes — /joint_states and /imu (or, ``interface:=lowlevel``, the robot's own /lowcmd in and
/lowstate out: :mod:`m3imic_sim.lowlevel_interface`) — plus /clock, /sim/status, /diagnostics
and the evaluation-only ground truth. Topic names, types and QoS follow
docs/interfaces.md; see the package README for the full table.

    ros2 run m3imic_sim sim_node --ros-args -p clock_mode:=lockstep -p hold_base:=true
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Pose
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import SetBool

import m3imic_sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
from m3imic_core import robot
from m3imic_core.command_check import to_joint_command
from m3imic_core.pd import CommandError
from m3imic_msgs.msg import BodyPoses, JointCommand, SimStatus
from m3imic_msgs.srv import ResetRobot
from m3imic_ros import convert
from m3imic_ros.node_main import run_node
from m3imic_ros.parameters import declare_table
from m3imic_sim.config import ConfigError, SimConfig, parameter_table
from m3imic_sim.lowlevel_interface import LowLevelInterface
from m3imic_sim.simulator import ResetError, Simulator
from m3imic_sim.video import open_recorder

# Sensor streams: a late state is worthless, the newest one is all that counts
# (as on the robot's DDS bridge) -> best effort, keep last 1.
QOS_SENSOR = QoSProfile(
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    history=HistoryPolicy.KEEP_LAST,
    durability=DurabilityPolicy.VOLATILE,
)
# /clock and /sim/status: every node must see each tick / the latest status.
QOS_RELIABLE_LAST = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
)
# Commands, realtime: only the newest matters (a motor driver keeps the last one).
QOS_COMMAND_REALTIME = QOS_RELIABLE_LAST
# Commands, lockstep: each command is one control period, none may be dropped.
QOS_COMMAND_LOCKSTEP = QoSProfile(
    depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
)

#: longest single wait, so a stop request (SIGINT/SIGTERM) is seen promptly
_WAIT_CHUNK_S = 0.1
#: lockstep: while waiting for a command, repeat the current state (same stamp,
#: no advance) this often, so a policy that joins late still gets one
_LOCKSTEP_REPEAT_S = 0.5
# Paused realtime sim: state and /clock again every this many wall seconds (the policy's
# state_timeout is on the same frozen clock, so the rate only bounds start-up latency).
_PAUSED_REPEAT_S = 0.05


class SimNode(Node):
    """Publishes the simulated G1's state; applies /joint_command (see module docstring)."""

    def __init__(self) -> None:
        super().__init__("sim_node")
        self.cfg = self._declare_config()
        self.sim = Simulator(self.cfg)
        c = self.cfg
        self.joint_names = list(robot.JOINT_NAMES)

        command_qos = QOS_COMMAND_LOCKSTEP if c.lockstep else QOS_COMMAND_REALTIME
        self.lowlevel = None
        if (
            c.interface == "lowlevel"
        ):  # the robot's own LowCmd / LowState instead of the joint topics
            self.lowlevel = LowLevelInterface(self, command_qos)
        else:
            self.pub_joint = self.create_publisher(JointState, "/joint_states", QOS_SENSOR)
            self.pub_imu = self.create_publisher(Imu, "/imu", QOS_SENSOR)
        self.pub_clock = self.create_publisher(ClockMsg, c.clock_topic, QOS_RELIABLE_LAST)
        self.pub_status = self.create_publisher(SimStatus, "/sim/status", QOS_RELIABLE_LAST)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        if c.publish_ground_truth:
            # EVALUATION ONLY: ground truth a real robot does not have.
            self.pub_odom = self.create_publisher(Odometry, "/sim/ground_truth/odom", QOS_SENSOR)
            self.pub_bodies = self.create_publisher(
                BodyPoses, "/sim/ground_truth/body_poses", QOS_SENSOR
            )
            self._body_msg = BodyPoses(
                body_names=list(robot.TRACKED_BODIES), poses=[Pose() for _ in robot.TRACKED_BODIES]
            )
            self._body_msg.header.frame_id = c.world_frame
        if self.lowlevel is None:
            self.create_subscription(JointCommand, "/joint_command", self._on_command, command_qos)
        self.create_service(ResetRobot, "/sim/reset", self._on_reset)
        self.create_service(SetBool, "/sim/pause", self._on_pause)
        self.create_service(SetBool, "/sim/hold_base", self._on_hold_base)

        self._commands_in_period = 0
        self._reset_pending_publish = False
        self._last_reject = ""
        self._idle_advances = 0
        self._late_cycles = 0
        self._status_count = 0
        self._rtf = 0.0
        self._rtf_mark = (time.monotonic(), self.sim.total_time)
        # status/diagnostics run on the wall clock whatever the sim does
        self._wall_clock = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0 / c.status_rate, self._publish_status, clock=self._wall_clock)

        self.recorder = None
        if c.video_path:
            self.recorder, why = open_recorder(
                self.sim.model, c.video_path, c.video_fps, c.video_width, c.video_height
            )
            if self.recorder is None:
                self.get_logger().warning(why)
            else:
                self.get_logger().info(why)
                if c.video_reference:
                    self._attach_video_reference()
        self.viewer = None
        if c.viewer:
            self.viewer = self._open_viewer()
        self._viewer_next = 0.0
        self.get_logger().info(
            f"G1 sim: {c.clock_mode}, physics {c.physics_rate:g} Hz, control {c.control_rate:g} Hz, "
            f"state {'per command' if c.lockstep else f'{c.state_rate:g} Hz'}, hold_base={c.hold_base}, "
            f"command_timeout {c.command_timeout:g} s; DAMPING until the first valid /joint_command"
        )

    # ---------------------------------------------------------------- params
    def _declare_config(self) -> SimConfig:
        values = declare_table(self, parameter_table(), ConfigError)
        values["dr_friction_scale"] = list(values["dr_friction_scale"])
        values["dr_mass_scale"] = list(values["dr_mass_scale"])
        return SimConfig(**values).validate()

    # -------------------------------------------------------------- commands
    def _on_command(self, msg: JointCommand) -> None:
        self.sim.commands_received += 1
        try:
            cmd = to_joint_command(msg)
        except CommandError as e:
            self.reject_command(str(e))
            return
        self.accept_command(cmd)

    def reject_command(self, reason: str) -> None:
        """Count and log (throttled) a refused command; the last valid one stays in force."""
        self.sim.commands_rejected += 1
        self._last_reject = reason
        topic = "/joint_command" if self.lowlevel is None else "/lowcmd"
        self.get_logger().error(
            f"rejected {topic} #{self.sim.commands_received}: {reason} "
            f"(keeping the last valid command; {self.sim.commands_rejected} rejected so far)",
            throttle_duration_sec=1.0,
        )

    def accept_command(self, cmd) -> None:
        """Apply a validated command; in lockstep it counts for the next period."""
        self.sim.set_command(cmd)
        self._commands_in_period += 1

    # -------------------------------------------------------------- services
    def _on_reset(self, req: ResetRobot.Request, res: ResetRobot.Response) -> ResetRobot.Response:
        try:
            if req.to_default:
                self.sim.reset()
            else:
                pos, quat = convert.pose_arrays(req.root_pose)
                self.sim.reset(
                    root_pos=pos,
                    root_quat_wxyz=quat,
                    joint_names=list(req.joint_names),
                    joint_positions=np.asarray(req.joint_positions, dtype=np.float64),
                )
        except ResetError as e:
            res.success, res.message = False, f"reset refused: {e}"
            self.get_logger().error(res.message)
            return res
        self._reset_pending_publish = True
        # a command counted before the reset aimed at the old state (the sim dropped it: DAMPING until
        # the next one); it must not advance the reset state in lockstep
        self._commands_in_period = 0
        res.success = True
        res.message = "reset to the default pose" if req.to_default else "reset to the given pose"
        res.message += "; DAMPING until the next valid command"
        self.get_logger().info(res.message)
        return res

    def _on_pause(self, req: SetBool.Request, res: SetBool.Response) -> SetBool.Response:
        self.sim.set_paused(bool(req.data))
        res.success, res.message = True, "paused" if req.data else "running"
        self._log_events()  # when it happens, not at the next physics step
        return res

    def _on_hold_base(self, req: SetBool.Request, res: SetBool.Response) -> SetBool.Response:
        """The gantry: ``data`` true hooks the pelvis where it is, false lowers the robot."""
        res.message = self.sim.set_base_held(bool(req.data))
        res.success = True
        self._reset_pending_publish = True  # lockstep: show the new state at once
        self._log_events()
        return res

    # ------------------------------------------------------------ publishing
    def publish_state(self) -> None:
        """/joint_states, /imu, ground truth — all stamped with sim time; /clock goes after."""
        stamp = convert.time_msg(self.sim.total_time)
        if self.lowlevel is not None:
            last = [(self.lowlevel.pub, self.lowlevel.publish())]
        else:
            last = self._publish_joint_topics(stamp)
        self._publish_ground_truth(stamp, last)
        self._last_state = last

    def _publish_joint_topics(self, stamp: Time) -> list:
        """/joint_states and /imu (interface:=joint)."""
        sim = self.sim
        q, dq, tau = sim.joint_state()
        js = JointState()
        js.header.stamp = stamp
        js.name = self.joint_names
        js.position, js.velocity, js.effort = q.tolist(), dq.tolist(), tau.tolist()
        self.pub_joint.publish(js)
        last = [(self.pub_joint, js)]

        r = sim.imu()
        imu = Imu()
        imu.header.stamp, imu.header.frame_id = stamp, self.cfg.imu_frame
        convert.set_quat(imu.orientation, r.quat_wxyz)
        convert.set_xyz(imu.angular_velocity, r.gyro)
        convert.set_xyz(imu.linear_acceleration, r.accel)
        for cov, std in (
            (imu.orientation_covariance, self.cfg.imu_orientation_noise),
            (imu.angular_velocity_covariance, self.cfg.imu_gyro_noise),
            (imu.linear_acceleration_covariance, self.cfg.imu_accel_noise),
        ):
            cov[0] = cov[4] = cov[8] = std * std
        self.pub_imu.publish(imu)
        last.append((self.pub_imu, imu))
        return last

    def _publish_ground_truth(self, stamp: Time, last: list) -> None:
        """EVALUATION ONLY: odometry and body poses (publish_ground_truth)."""
        sim = self.sim
        if self.cfg.publish_ground_truth:
            b = sim.base()
            od = Odometry()
            od.header.stamp, od.header.frame_id = stamp, self.cfg.world_frame
            od.child_frame_id = self.cfg.base_frame
            convert.set_pose(od.pose.pose, b.pos, b.quat_wxyz)
            convert.set_xyz(od.twist.twist.linear, b.lin_vel_b)
            convert.set_xyz(od.twist.twist.angular, b.ang_vel_b)
            self.pub_odom.publish(od)
            last.append((self.pub_odom, od))
            pos, quat = sim.body_poses()
            # one message reused: building 14 Poses anew costs more than the physics
            # (publish serialises synchronously, so updating it in place is safe)
            bp = self._body_msg
            bp.header.stamp = stamp
            for pose, p, q in zip(bp.poses, pos.tolist(), quat.tolist()):
                convert.set_pose(pose, p, q)
            self.pub_bodies.publish(bp)
            last.append((self.pub_bodies, bp))

    def repeat_state(self) -> None:
        """Publish the last state messages again, unchanged (same stamp, same noise draw)."""
        for pub, msg in getattr(self, "_last_state", []):
            pub.publish(msg)

    def publish_clock(self) -> None:
        self.pub_clock.publish(ClockMsg(clock=convert.time_msg(self.sim.total_time)))

    def _publish_status(self) -> None:
        now = time.monotonic()
        w0, s0 = self._rtf_mark
        if now - w0 > 1e-6:
            self._rtf = (self.sim.total_time - s0) / (now - w0)
        self._rtf_mark = (now, self.sim.total_time)
        sim = self.sim
        st = SimStatus()
        st.header.stamp = convert.time_msg(sim.total_time)
        st.mode = sim.mode.value
        st.fallen = bool(sim.fallen)
        st.base_held = bool(sim.base_held)
        st.sim_time = sim.sim_time
        st.real_time_factor = float(self._rtf)
        st.pelvis_height = sim.pelvis_height
        st.tilt = sim.tilt
        st.commands_received = sim.commands_received
        st.commands_rejected = sim.commands_rejected
        parts = [f"{self.cfg.clock_mode}"]
        if self.cfg.lockstep:
            parts.append(f"idle advances {self._idle_advances}")
        elif self._late_cycles:
            parts.append(f"late cycles {self._late_cycles}")
        if self._last_reject:
            parts.append(f"last rejected command: {self._last_reject}")
        st.message = "; ".join(parts)
        self.pub_status.publish(st)
        self._status_count += 1
        if self._status_count % max(1, round(self.cfg.status_rate)) == 0:
            self._publish_diagnostics(st)

    def _publish_diagnostics(self, st: SimStatus) -> None:
        d = DiagnosticStatus(name="m3imic_sim: simulated G1", hardware_id="mujoco_g1")
        if st.fallen:
            d.level, d.message = DiagnosticStatus.ERROR, "robot has fallen"
        elif st.mode != "PD":
            d.level, d.message = DiagnosticStatus.WARN, f"mode {st.mode}"
        else:
            d.level, d.message = DiagnosticStatus.OK, "PD"
        d.values = [
            KeyValue(key=k, value=str(v))
            for k, v in (
                ("mode", st.mode),
                ("sim_time", f"{st.sim_time:.3f}"),
                ("real_time_factor", f"{st.real_time_factor:.2f}"),
                ("commands_received", st.commands_received),
                ("commands_rejected", st.commands_rejected),
            )
        ]
        arr = DiagnosticArray(status=[d])
        arr.header.stamp = st.header.stamp
        self.pub_diag.publish(arr)

    # ----------------------------------------------------------------- loops
    def _log_events(self) -> None:
        for ev in self.sim.pop_events():
            # (rclpy wants one severity per call site, hence two calls)
            if "DAMPING" in ev or "FALL" in ev:
                self.get_logger().warning(ev)
            else:
                self.get_logger().info(ev)

    def _after_advance(self) -> None:
        """Log mode changes; video and viewer."""
        self._log_events()
        if self.recorder is not None:
            self.sim.refresh()
            self.recorder.capture(self.sim.data, self.sim.total_time)
        if self.viewer is not None:
            now = time.monotonic()
            if now >= self._viewer_next:
                self._viewer_next = now + 1.0 / 30.0
                if self.viewer.is_running():
                    self.viewer.sync()

    def spin(self, executor: Executor, running: Callable[[], bool]) -> None:
        """The clock loop, until ``running()`` turns false (SIGINT/SIGTERM: see run_node)."""
        if self.cfg.lockstep:
            self._run_lockstep(executor, running)
        else:
            self._run_realtime(executor, running)

    def _run_realtime(self, ex: Executor, alive: Callable[[], bool]) -> None:
        c, sim = self.cfg, self.sim
        period = c.steps_per_state * c.physics_dt / c.realtime_speed  # wall seconds per cycle
        # Behind by more than a control period (the process did not get the CPU): slip, do not burst.
        # A burst would advance the robot through periods in which the policy cannot answer, so a
        # stall of the sim alone would look to the command watchdog like a stall of the policy.
        max_lag = 1.0 / (c.control_rate * c.realtime_speed)
        deadline = time.monotonic()
        repeat_at = deadline
        while alive():
            if not sim.paused:
                sim.step(c.steps_per_state)
                self.publish_state()
                self.publish_clock()
                self._after_advance()
            elif self._reset_pending_publish or time.monotonic() >= repeat_at:
                # Paused, the robot still has a state and nodes on sim time a clock: publish both,
                # unchanged, as the lockstep loop does, so that a stack can start on a paused sim.
                if self._reset_pending_publish or not hasattr(self, "_last_state"):
                    self.publish_state()
                else:
                    self.repeat_state()
                self.publish_clock()
                repeat_at = time.monotonic() + _PAUSED_REPEAT_S
            self._reset_pending_publish = False
            deadline += period
            now = time.monotonic()
            if now > deadline + max_lag:
                self._late_cycles += 1
                deadline = now
            ex.spin_once(timeout_sec=0.0)
            while (remaining := deadline - time.monotonic()) > 0 and alive():
                ex.spin_once(timeout_sec=min(remaining, _WAIT_CHUNK_S))

    def _run_lockstep(self, ex: Executor, alive: Callable[[], bool]) -> None:
        """One control period per command. A command received while paused is kept (the sim already
        applies it, validated, as its latest command) and counts for the first period after the resume:
        the policy sent it for the paused instant and sends nothing more until the clock moves, so
        forgetting it would cost a damped idle advance at the start of every run."""
        c, sim = self.cfg, self.sim
        self.publish_state()  # the initial state, so a policy can start
        self.publish_clock()
        self._commands_in_period = 0
        while alive():
            idle_deadline = time.monotonic() + c.lockstep_idle_timeout
            repeat_at = time.monotonic() + _LOCKSTEP_REPEAT_S
            while (
                (self._commands_in_period == 0 or sim.paused)
                and not self._reset_pending_publish
                and (remaining := idle_deadline - time.monotonic()) > 0
                and alive()
            ):
                ex.spin_once(timeout_sec=min(remaining, _WAIT_CHUNK_S))
                if time.monotonic() >= repeat_at and (self._commands_in_period == 0 or sim.paused):
                    repeat_at += _LOCKSTEP_REPEAT_S
                    self.repeat_state()  # best-effort sensor topics keep no history
                    self.publish_clock()
            if not alive():
                break
            if self._reset_pending_publish:  # show the reset state at once
                self._reset_pending_publish = False
                if self._commands_in_period == 0 or sim.paused:
                    self.publish_state()
                    self.publish_clock()
                    continue
            if sim.paused:
                continue  # a command received while paused stays counted for the first period after
            if self._commands_in_period == 0:
                sim.enter_damping(
                    f"lockstep: no command for {c.lockstep_idle_timeout:g} s wall clock"
                )
                self._idle_advances += 1
            self._commands_in_period = (
                0  # (before publishing: a command for the next period counts)
            )
            sim.step_control_period()
            self.publish_state()
            self.publish_clock()
            self._after_advance()

    def _attach_video_reference(self) -> None:
        """The reference as a ghost + caption in the video (m3imic_sim.reference_overlay)."""
        from m3imic_sim import reference_overlay
        from m3imic_sim.reference_ghost import ReferenceGhost

        self.recorder.overlay = ReferenceGhost(self.sim.model)
        reference_overlay.attach(self, self.recorder.overlay)

    def _open_viewer(self):
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            self.get_logger().warning(
                "viewer requested but there is no display (DISPLAY unset): running headless"
            )
            return None
        try:
            import mujoco.viewer

            return mujoco.viewer.launch_passive(self.sim.model, self.sim.data)
        except Exception as e:  # noqa: BLE001 - a viewer must never stop the sim
            self.get_logger().warning(f"viewer unavailable: {e}; running headless")
            return None

    def close(self) -> None:
        if self.recorder is not None:
            self.recorder.close()
            self.get_logger().info(
                f"video written: {self.recorder.path} ({self.recorder.frames} frames)"
            )
            self.recorder = None
        if self.viewer is not None:
            self.viewer.close()
            self.viewer = None


def main(args: list[str] | None = None) -> int:
    # run_node's own SIGINT/SIGTERM handling ends the loop; close() then finishes the video (a
    # killed ffmpeg leaves no MP4) before rclpy shuts down.
    return run_node(SimNode, "sim_node", refused=(ConfigError,), args=args, spin=SimNode.spin)


if __name__ == "__main__":
    sys.exit(main())
