"""A stand-in policy for driving sim_node through ROS (tests and bench/bench_sim.py).

Not a test module: the process tests and the benchmark import it. Needs a
sourced, built workspace and tests/rosutil.py (for the graph it runs in).
"""

import time

import pytest
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState

from m3imic_core import robot
from m3imic_msgs.msg import JointCommand, SimStatus
from m3imic_ros.convert import seconds

SENSOR = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST
)
RELIABLE = QoSProfile(
    depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
)
STARTUP_S = 30.0  # a loaded 2-core machine needs a while to import torch-free mujoco + rclpy


def hold_command(q=None) -> JointCommand:
    q = robot.DEFAULT_JOINT_POS if q is None else q
    return JointCommand(
        joint_names=list(robot.JOINT_NAMES),
        position=list(map(float, q)),
        velocity=[0.0] * 29,
        effort=[0.0] * 29,
        kp=robot.KP.tolist(),
        kd=robot.KD.tolist(),
    )


class Policy:
    """The test's stand-in for the policy node: commands out, state in."""

    def __init__(self, graph):
        self.graph = graph
        self.node = graph.node(f"fake_policy_{int(time.monotonic() * 1e6) % 10**9}")
        self.pub = self.node.create_publisher(JointCommand, "/joint_command", RELIABLE)
        self.joint = self.imu = self.clock = None
        self.status: list[SimStatus] = []
        self.node.create_subscription(
            JointState, "/joint_states", lambda m: setattr(self, "joint", m), SENSOR
        )
        self.node.create_subscription(Imu, "/imu", lambda m: setattr(self, "imu", m), SENSOR)
        self.node.create_subscription(
            Clock, "/clock", lambda m: setattr(self, "clock", m), RELIABLE
        )
        self.node.create_subscription(SimStatus, "/sim/status", self.status.append, RELIABLE)

    def now(self) -> float:
        return seconds(self.clock.clock) if self.clock else -1.0

    def wait_ready(self):
        ok = self.graph.spin_until(
            lambda: (
                self.clock is not None
                and self.joint is not None
                and self.pub.get_subscription_count() > 0
                and bool(self.status)
            ),
            STARTUP_S,
        )
        assert ok, "sim_node did not come up (no /clock, /joint_states or /sim/status)"

    def state_at(self, t: float, timeout: float = 10.0) -> JointState:
        ok = self.graph.spin_until(
            lambda: self.joint is not None and abs(seconds(self.joint.header.stamp) - t) < 1e-6,
            timeout,
        )
        assert ok, (
            f"no /joint_states stamped {t:.3f} (last {self.joint and seconds(self.joint.header.stamp)})"
        )
        return self.joint

    def step(self, cmd: JointCommand, timeout: float = 10.0) -> JointState:
        """Lockstep: send one command, wait for the clock to advance one period, return the new state."""
        t0 = self.now()
        self.pub.publish(cmd)
        ok = self.graph.spin_until(lambda: self.now() > t0 + 1e-9, timeout)
        assert ok, f"the clock did not advance after a command (stuck at {t0:.3f} s)"
        assert self.now() == pytest.approx(t0 + robot.CONTROL_DT, abs=1e-6), (
            "one command must be one period"
        )
        return self.state_at(self.now())

    def latest_status(self, timeout: float = 5.0) -> SimStatus:
        n = len(self.status)
        assert self.graph.spin_until(lambda: len(self.status) > n, timeout), "no /sim/status"
        return self.status[-1]
