"""The stack runner's monitor: an rclpy node in the calling process that records a run.

It subscribes to the sim's ground truth, the reference, the commands and every status topic of
one run, feeds a :class:`~m3imic_bringup.recorder.TrackingRecorder`, and keeps what the runner
scores (states seen, command kinds per period, non-finite commands, the reference lag).
"""

from __future__ import annotations

import numpy as np

from m3imic_core import robot
from m3imic_ros import convert

from .recorder import RobotSample, TrackingRecorder

REFERENCE_TOPICS = {"robot": "/reference/robot", "human": "/reference/human", "ee": "/reference/ee"}


def command_kind(msg) -> str:
    """What the policy node was doing when it sent a JointCommand.

    The node labels every command with its state (``mode``): exact in lockstep, unlike the 10 Hz
    wall-clock ``/policy/status``. A command without a label (another publisher) is classified by
    its content: DAMPING commands kp = 0, STANDBY the default pose exactly, anything else TRACKING.
    """
    mode = getattr(msg, "mode", "")  # a recorded or hand-made command may predate the field
    if mode:
        return mode
    if len(msg.kp) and max(msg.kp) == 0.0:
        return "DAMPING"
    pos = dict(zip(msg.joint_names, msg.position))
    if len(pos) == robot.NUM_JOINTS and all(
        abs(pos.get(j, np.nan) - d) < 1e-9
        for j, d in zip(robot.JOINT_NAMES, robot.DEFAULT_JOINT_POS)
    ):
        return "STANDBY"
    return "TRACKING"


class Monitor:
    """An rclpy node in the calling process: records ground truth into a :class:`TrackingRecorder`.

    Sensor topics are best effort; the monitor keeps a deep queue (1000) where
    the policy keeps 1, so that a lockstep run outpacing a starved monitor
    loses no period; frames lost anyway are reported (``missing_frames``).
    It also keeps the newest ``/policy/status``, ``/sim/status`` and counts
    ``/joint_command`` messages with a non-finite entry (there must be none).

    ``ground_truth=False`` leaves out the three 200 Hz state streams (nothing is recorded): a run
    scored by the sim's status alone, as the teleoperation start, then costs the monitor a small
    part of the half core that parsing every body pose as message objects takes.
    """

    def __init__(
        self, context, recorder: TrackingRecorder, modality: str, ground_truth: bool = True
    ) -> None:
        import rclpy
        from nav_msgs.msg import Odometry
        from rclpy.parameter import Parameter
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_srvs.srv import SetBool

        from m3imic_msgs.msg import (
            BodyPoses,
            JointCommand,
            PolicyStatus,
            ReferenceStatus,
            SimStatus,
        )
        from m3imic_msgs.srv import ResetRobot
        from m3imic_ros.references import MESSAGE_TYPES

        self.rec = recorder
        self.node = n = rclpy.create_node(
            "m3imic_monitor",
            context=context,
            parameter_overrides=[Parameter("use_sim_time", value=True)],
        )
        # 1000 periods = 20 s of sim time of backlog before a busy monitor loses samples
        be = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
        self._pending: dict[int, dict] = {}
        self._names = None
        if ground_truth:
            n.create_subscription(
                BodyPoses, "/sim/ground_truth/body_poses", lambda m: self._part(m, "bodies"), be
            )
            n.create_subscription(
                Odometry, "/sim/ground_truth/odom", lambda m: self._part(m, "odom"), be
            )
            n.create_subscription(
                JointState, "/joint_states", lambda m: self._part(m, "joints"), be
            )
        ref_type = MESSAGE_TYPES[modality]
        # commands and references are scored per period too (tracking fraction, first tracking frame, the
        # reference start): the same backlog. A monitor slower than the lockstep loop (it parses every body
        # pose) queues them; a keep-last queue of 100 drops the oldest of a longer backlog (with the late
        # match at the start and the scoring before the last commands were drained — see start and
        # run_to_end — that made a tracking fraction of 0.57-0.92 in ~1 of 5 loaded runs whose physics was
        # bit-identical)
        deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        n.create_subscription(ref_type, REFERENCE_TOPICS[modality], self._on_reference, deep)
        n.create_subscription(PolicyStatus, "/policy/status", self._on_policy, 10)
        n.create_subscription(SimStatus, "/sim/status", self._on_sim, 10)
        n.create_subscription(ReferenceStatus, "/reference/status", self._on_ref_status, 10)
        # matched: the start gate waits for the policy's command writer to be matched with this reader
        # (announced in the graph is not matched: a command sent in between is never delivered here);
        # message_lost: commands the middleware reports lost, for the run's result
        from rclpy.event_handler import SubscriptionEventCallbacks

        self.command_writers_matched = 0
        self.commands_lost = 0
        events = SubscriptionEventCallbacks(
            matched=self._on_command_matched, message_lost=self._on_command_lost
        )
        n.create_subscription(
            JointCommand, "/joint_command", self._on_command, deep, event_callbacks=events
        )
        n.create_subscription(Clock, "/clock", self._on_clock, 10)
        self.cli_reset = n.create_client(ResetRobot, "/sim/reset")
        self.cli_pause = n.create_client(SetBool, "/sim/pause")
        self.ResetRobot, self.SetBool = ResetRobot, SetBool
        self.policy_status = None
        self.sim_status = None
        self.reference_status = None
        self.policy_states_seen: list[str] = []
        self.clock: float | None = None
        self.commands = 0
        self.nonfinite_commands = 0
        self.references = 0
        self.sim_fallen = False
        self.reference_lag_max = 0.0  # s of sim time
        self.command_log: list[
            tuple[float, str]
        ] = []  # (stamp, command_kind) of every /joint_command

    def _part(self, msg, kind: str) -> None:
        key = convert.nanoseconds(msg.header.stamp)
        d = self._pending.setdefault(key, {})
        d[kind] = msg
        if len(d) == 3:
            del self._pending[key]
            for k in [
                k for k in self._pending if k < key
            ]:  # older incomplete stamps never complete
                del self._pending[k]
            self.rec.add(self._sample(key * 1e-9, d))

    def _sample(self, stamp: float, d: dict) -> RobotSample:
        b = d["bodies"]
        pos, quat = convert.poses_arrays(b.poses)
        order = [list(b.body_names).index(name) for name in robot.TRACKED_BODIES]
        js = d["joints"]
        jpos = dict(zip(js.name, js.position))
        q = np.array([jpos[j] for j in robot.JOINT_NAMES])
        odom = d["odom"]
        return RobotSample.from_odom_twist(
            stamp,
            pos[order],
            quat[order],
            convert.quat_wxyz(odom.pose.pose.orientation),
            convert.xyz(odom.twist.twist.linear),
            q,
        )

    def _on_reference(self, msg) -> None:
        self.references += 1
        stamp = convert.stamp_seconds(msg)
        self.rec.on_reference(stamp, msg.frame_index)
        if self.clock is not None:  # how far behind the sim clock the reference stream runs
            self.reference_lag_max = max(self.reference_lag_max, self.clock - stamp)

    def _on_policy(self, msg) -> None:
        self.policy_status = msg
        self.rec.policy_state = msg.state
        if not self.policy_states_seen or self.policy_states_seen[-1] != msg.state:
            self.policy_states_seen.append(msg.state)

    def _on_sim(self, msg) -> None:
        self.sim_status = msg
        self.sim_fallen |= bool(msg.fallen)

    def _on_ref_status(self, msg) -> None:
        self.reference_status = msg

    def _on_command_matched(self, status) -> None:
        self.command_writers_matched = status.current_count

    def _on_command_lost(self, status) -> None:
        self.commands_lost = status.total_count

    def _on_command(self, msg) -> None:
        self.commands += 1
        self.command_log.append((convert.stamp_seconds(msg), command_kind(msg)))
        arrays = (msg.position, msg.velocity, msg.effort, msg.kp, msg.kd)
        if not all(np.all(np.isfinite(np.asarray(a, dtype=float))) for a in arrays):
            self.nonfinite_commands += 1

    def _on_clock(self, msg) -> None:
        self.clock = convert.seconds(msg.clock)
