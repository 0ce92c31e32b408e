"""policy_node: the 50 Hz M3imic policy, a thin rclpy shell around PolicyController.

    ros2 run m3imic_controller policy_node --ros-args -p modality:=ee -p policy:=/path/policy.safetensors

It declares the parameters, wires topics, services and timers, converts messages, and hands every
event to the ROS-free ``tick_scheduler.TickScheduler``, which decides when to tick (README.md).
"""

from __future__ import annotations

import gc
import sys

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Bool
from std_srvs.srv import SetBool, Trigger

from m3imic_controller import node_parameters, qos, realtime, status_report
from m3imic_controller import tick_scheduler as ts
from m3imic_controller.command_message import CommandMessage
from m3imic_controller.controller import PolicyController
from m3imic_controller.estop_latch import EstopLatch
from m3imic_controller.policy_runner import PolicyRunner, resolve_policy_path
from m3imic_controller.tick_stats import TickStats
from m3imic_core import artifact, robot
from m3imic_msgs.msg import JointCommand, PolicyStatus
from m3imic_msgs.srv import SetModality
from m3imic_ros import convert
from m3imic_ros.node_main import make_executor, run_node
from m3imic_ros.references import MESSAGE_TYPES as REFERENCE_TYPES

LEVELS = {"OK": DiagnosticStatus.OK, "WARN": DiagnosticStatus.WARN, "ERROR": DiagnosticStatus.ERROR}


class PolicyNode(Node):
    def __init__(self) -> None:
        super().__init__("policy_node")
        log = self.get_logger()
        self.cfg = cfg = node_parameters.declare(self)  # read once
        sim_time = bool(self.get_parameter("use_sim_time").value)
        if cfg.realtime_priority > 0:
            ok, text = realtime.set_process_realtime(cfg.realtime_priority)
            if ok:  # (rclpy wants one severity per logging call site)
                log.info(text)
            else:
                log.warn(text)
        if cfg.gil_switch_interval > 0:
            sys.setswitchinterval(cfg.gil_switch_interval)
        path = resolve_policy_path(cfg.policy)  # ArtifactError with how-to when no default exists
        self.runner = PolicyRunner.load(
            path,
            num_threads=cfg.torch_threads,
            backend=cfg.inference_backend,
            sha256=cfg.policy_sha256,
        )
        if self.runner.backend != cfg.inference_backend:
            log.warning(f"inference_backend {cfg.inference_backend}: {self.runner.backend_note}")
        self.ctl = PolicyController(
            self.runner,
            cfg.controller_config(),
            cfg.modality,
            self.now(),
            traced_observations=cfg.trace_observations,
            encode_on_arrival=cfg.encode_on_arrival,
        )
        self.ctl.decode = lambda m, data: deserialize_message(data, REFERENCE_TYPES[m])
        self.estop_latch = EstopLatch(cfg.estop_latch_file) if cfg.estop_latch_file else None
        if self.estop_latch is not None:
            sources, note = self.estop_latch.load()
            for source in sources:  # before any subscription or service exists: nothing races it
                self.ctl.set_estop(self.now(), source, True)
            if note:
                log.error(note)
        period = float(self.runner.metadata["robot"]["control_dt"])  # the rate it was trained at
        settings, warnings = ts.SchedulerSettings.from_config(cfg, period, sim_time)
        for text in warnings:
            log.warn(text)
        self._cmd_msg = CommandMessage(self.runner.joint_names)
        self.pub_cmd = self.create_publisher(JointCommand, "/joint_command", qos.COMMAND)
        self.sched = ts.TickScheduler(
            self.ctl,
            settings,
            ts.Clock(self.now, lambda: self.timer.time_until_next_call()),
            publish=lambda cmd, now, mode: self.pub_cmd.publish(self._cmd_msg.fill(cmd, now, mode)),
            command_readers=self.pub_cmd.get_subscription_count,
            log=log,
            stats=TickStats(cfg.stats_window, period, bool(cfg.timing_log)),
        )
        self.lock = self.sched.lock  # every callback that touches the controller holds it
        self._syncing = False  # the modality parameter follows a service switch (no 2nd switch)

        self.create_subscription(JointState, "/joint_states", self.on_joint_state, qos.SENSOR)
        self.create_subscription(Imu, "/imu", self.on_imu, qos.SENSOR)
        if self.runner.anchor_position_error:
            if not cfg.odometry_topic:
                raise artifact.ArtifactError(
                    f"{path}: the policy takes the anchor position error, which needs the robot "
                    "pelvis's odometry: set odometry_topic (a state estimator's nav_msgs/Odometry; "
                    "the sim publishes /sim/ground_truth/odom)"
                )
            self.create_subscription(Odometry, cfg.odometry_topic, self.on_odometry, qos.SENSOR)
        # all three (a switch needs the new modality's reference before it happens), as serialized
        # bytes: deserialized only when used, so a flood costs a copy per message, not a parse
        for m, t in REFERENCE_TYPES.items():
            self.create_subscription(
                t,
                f"/reference/{m}",
                lambda data, m=m: self.sched.on_serialized_reference(m, data),
                qos.LATEST_RELIABLE,
                raw=True,
            )
        self.create_subscription(Bool, "/policy/estop", self.on_estop_topic, qos.LATCHED)
        self.pub_status = self.create_publisher(PolicyStatus, "/policy/status", qos.STATUS)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", qos.STATUS)
        self.create_service(Trigger, "/policy/enable", lambda q, r: self._call(self.ctl.enable, r))
        self.create_service(
            Trigger, "/policy/disable", lambda q, r: self._call(self.ctl.disable, r)
        )
        self.create_service(SetBool, "/policy/estop", self.srv_estop)
        self.create_service(SetModality, "/policy/set_modality", self.srv_set_modality)
        self.add_on_set_parameters_callback(self.on_set_parameters)

        self.timer = self.create_timer(period, self.sched.on_timer)  # node clock: wall or /clock
        # status, diagnostics and the bound of a held tick are wall-clock, even under sim time
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0 / cfg.status_rate, self.publish_status, clock=steady)
        self.create_timer(1.0 / cfg.diagnostics_rate, self.publish_diagnostics, clock=steady)
        if settings.lockstep_reference_wait > 0:
            self.create_timer(ts.RELEASE_CHECK_PERIOD, self.sched.release_held_tick, clock=steady)
        self.sched.start()
        log.info(
            f"policy {path} ({self.runner.metadata.get('provenance', {})}), modality "
            f"{self.ctl.modality}, {1.0 / period:.0f} Hz on the {'sim' if sim_time else 'wall'} "
            f"clock, network in {self.runner.backend}; state {self.ctl.sm.state.value}"
        )

    def now(self) -> float:
        return convert.clock_seconds(self)

    # --------------------------------------------------------------- inputs
    def on_joint_state(self, msg: JointState) -> None:
        self.sched.on_joint_state(msg.name, msg.position, msg.velocity)

    def on_imu(self, msg: Imu) -> None:
        o, w = msg.orientation, msg.angular_velocity
        self.sched.on_imu((o.x, o.y, o.z, o.w), (w.x, w.y, w.z))

    def on_odometry(self, msg: Odometry) -> None:
        p, o = msg.pose.pose.position, msg.pose.pose.orientation
        self.sched.on_odometry((p.x, p.y, p.z), (o.x, o.y, o.z, o.w))

    def on_estop_topic(self, msg: Bool) -> None:
        with self.lock:
            _, text = self.ctl.set_estop(self.now(), "topic", bool(msg.data))
            self._save_estop()
        # (rclpy wants one severity per logging call site: two calls, not a chosen function)
        if msg.data:
            self.get_logger().error(f"/policy/estop topic true: {text}")
        else:
            self.get_logger().info(f"/policy/estop topic false: {text}")

    def _save_estop(self) -> None:
        if self.estop_latch is None:
            return
        try:
            self.estop_latch.save(self.ctl.sm.estop_sources())
        except OSError as e:  # the E-stop itself is in force; only its persistence failed
            self.get_logger().error(f"E-stop latch {self.estop_latch.path} not written: {e}")

    # ------------------------------------------------------------- services
    def _call(self, method, res):
        with self.lock:
            res.success, res.message = method(self.now())
        return res

    def srv_estop(self, req, res):
        with self.lock:
            res.success, res.message = self.ctl.set_estop(self.now(), "service", bool(req.data))
            self._save_estop()
        self.get_logger().warn(f"/policy/estop service {req.data}: {res.message}")
        return res

    def srv_set_modality(self, req, res):
        with self.lock:
            res.success, res.message = self.ctl.set_modality(req.modality, self.now())
            if res.success:
                self._syncing = True
                try:
                    self.set_parameters(
                        [rclpy.parameter.Parameter("modality", value=self.ctl.modality)]
                    )
                finally:
                    self._syncing = False
        self.get_logger().info(f"set_modality {req.modality!r}: {res.message}")
        return res

    def on_set_parameters(self, params) -> SetParametersResult:
        with self.lock:
            for prm in params:
                if prm.name == "modality" and not self._syncing:
                    ok, text = self.ctl.set_modality(str(prm.value), self.now())
                    if not ok:
                        return SetParametersResult(successful=False, reason=text)
        return SetParametersResult(successful=True)

    # --------------------------------------------------------------- status
    def publish_status(self) -> None:
        with self.lock:
            s = status_report.status_report(self.sched, self.now())
        msg = PolicyStatus(**s.message_fields())
        msg.header.stamp = convert.time_msg(s.stamp)
        self.pub_status.publish(msg)

    def publish_diagnostics(self) -> None:
        with self.lock:
            s = status_report.status_report(self.sched, self.now())
            level, text, values = status_report.diagnostics(
                self.sched, s, self.cfg.executor, sys.getswitchinterval()
            )
        d = DiagnosticStatus(
            name="m3imic_controller: policy",
            hardware_id=robot.robot_facts()["robot"],
            level=LEVELS[level],
            message=text,
            values=[KeyValue(key=k, value=v) for k, v in values.items()],
        )
        arr = DiagnosticArray(status=[d])
        arr.header.stamp = convert.time_msg(s.stamp)
        self.pub_diag.publish(arr)

    def close(self) -> None:
        """Leave the robot damped rather than holding the last target, and save timings."""
        self.sched.shutdown(self.cfg.timing_log)


def _spin(node: PolicyNode, executor, running) -> None:
    # Everything allocated so far (torch, numpy, the model) lives as long as the process: out of the
    # cyclic garbage collector's scans, whose full passes would now and then stall a tick.
    gc.collect()
    gc.freeze()
    # spin_once in a loop, not spin(): rclpy 7.1's EventsExecutor.spin() stopped dispatching this
    # node's timers within a second (its spin_once does not); the same loop for both executors (the
    # EventsExecutor starts its timer thread on its first spin, from this thread: under
    # realtime_priority it inherits this thread's SCHED_FIFO priority)
    while running():
        executor.spin_once(timeout_sec=0.1)


def main(args: list[str] | None = None) -> int:
    return run_node(
        PolicyNode,
        "policy_node",
        refused=(artifact.ArtifactError, ValueError, ParameterException),
        args=args,
        spin=_spin,
        executor=lambda n: make_executor(n.cfg.executor),
    )


if __name__ == "__main__":
    sys.exit(main())
