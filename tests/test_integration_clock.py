"""Clock faults under ``use_sim_time``: a stalled ``/clock``, a jump forward, a jump back (a sim reset,
a bag played in a loop) — the policy node as a process, this test as the sim.

The test publishes ``/clock``, ``/joint_states``, ``/imu`` and a ``/reference/robot`` stamped on the
sim clock it drives, one 20 ms period at a time, as a lockstep sim and a reference node on sim time
would. Through every fault: no command is non-finite or outside the soft limits, the node stays
alive, no burst of commands follows a jump, and tracking comes back once the clock runs again.
"""

from __future__ import annotations

import time

import numpy as np
import rosutil

rosutil.require_workspace(("m3imic_msgs", "m3imic_controller"))

from m3imic_controller import testing  # noqa: E402
from m3imic_core import robot  # noqa: E402

LO, HI = robot.SOFT_JOINT_LIMITS[:, 0], robot.SOFT_JOINT_LIMITS[:, 1]
PERIOD = 0.02


class FakeSim:
    """The sim's side of the graph, on a clock this test moves."""

    def __init__(self, graph) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import Imu, JointState

        from m3imic_msgs.msg import JointCommand, PolicyStatus, RobotReference

        self.graph = graph
        self.node = n = graph.node("clock_fault_sim")
        best_effort = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.pub_clock = n.create_publisher(Clock, "/clock", 10)
        self.pub_js = n.create_publisher(JointState, "/joint_states", best_effort)
        self.pub_imu = n.create_publisher(Imu, "/imu", best_effort)
        self.pub_ref = n.create_publisher(RobotReference, "/reference/robot", 1)
        self.commands: list = []
        self.status: list = []
        n.create_subscription(JointCommand, "/joint_command", self.commands.append, 200)
        n.create_subscription(PolicyStatus, "/policy/status", self.status.append, 50)
        self.Clock, self.JointState, self.Imu = Clock, JointState, Imu
        self.t = 1.0
        self.frame = 0

    def step(self, n: int = 1) -> None:
        """``n`` periods: clock, state and reference at the new time, about real time."""
        for _ in range(n):
            self.t += PERIOD
            self.frame += 1
            self.publish()
            self.graph.spin_for(PERIOD)

    def publish(self) -> None:
        from m3imic_ros import convert

        stamp = convert.time_msg(self.t)
        self.pub_clock.publish(self.Clock(clock=stamp))
        js = self.JointState(
            name=list(robot.JOINT_NAMES),
            position=robot.DEFAULT_JOINT_POS.tolist(),
            velocity=[0.0] * robot.NUM_JOINTS,
        )
        js.header.stamp = stamp
        self.pub_js.publish(js)
        imu = self.Imu()
        imu.header.stamp = stamp
        imu.orientation.w = 1.0
        self.pub_imu.publish(imu)
        self.pub_ref.publish(
            testing.robot_reference_msg(
                self.t, np.tile(robot.DEFAULT_JOINT_POS, (10, 1)), frame_index=self.frame
            )
        )

    def state(self) -> str:
        return self.status[-1].state if self.status else "?"

    def run_until_state(self, want: str, max_periods: int) -> bool:
        for _ in range(max_periods):
            self.step()
            if self.state() == want:
                return True
        return False

    def check_commands(self, since: int = 0) -> np.ndarray:
        """Every command since ``since``: finite, and within the soft limits when position-controlled."""
        out = []
        for c in self.commands[since:]:
            for f in ("position", "velocity", "effort", "kp", "kd"):
                a = np.asarray(getattr(c, f))
                assert a.shape == (robot.NUM_JOINTS,) and np.all(np.isfinite(a)), f
            q = np.asarray(c.position)
            if np.any(np.asarray(c.kp) > 0):
                assert np.all(q >= LO - 1e-9) and np.all(q <= HI + 1e-9)
            out.append(c.header.stamp.sec + 1e-9 * c.header.stamp.nanosec)
        return np.array(out)


def test_stalled_clock_and_jumps_forward_and_back(ros_graph, start_node):
    sim = FakeSim(ros_graph)
    policy = start_node(
        "m3imic_controller",
        "policy_node",
        parameters={
            "use_sim_time": True,
            "modality": "robot",
            "auto_enable": True,
            "ramp_duration": 0.0,
        },
    )
    assert ros_graph.wait_for_subscriber("/clock", timeout=120, node=sim.node), policy.log_text()
    deadline = time.monotonic() + 120  # the policy loads (tens of seconds on a busy 2-core machine)
    while sim.state() != "TRACKING" and time.monotonic() < deadline:
        sim.step(5)
    assert sim.state() == "TRACKING", (sim.state(), policy.log_text()[-2000:])
    sim.step(50)

    # 1. stalled /clock (the sim hangs for 2 s of wall time): no tick, no command, nothing trips
    n0 = len(sim.commands)
    ros_graph.spin_for(1.0)  # what was in flight (a loaded machine delivers late)
    n1 = len(sim.commands)
    ros_graph.spin_for(2.0)
    assert len(sim.commands) == n1, "commands while the clock stood still"
    # a quiet point (no tick for 2 s, the 10 Hz wall-clock status current) to count ticks from: the
    # first ticks may go out before the command writer has matched this reader, and are not resent
    ticks_stalled = sim.status[-1].ticks
    assert policy.alive()
    sim.step(50)
    assert sim.state() == "TRACKING", sim.status[-1].message
    stamps = sim.check_commands(n0)
    assert np.all(np.diff(stamps) > 0)

    # 2. the clock leaps 30 s ahead (state and reference with it): one tick, not 1500 missed ones
    n0 = len(sim.commands)
    sim.t += 30.0
    sim.step(50)
    stamps = sim.check_commands(n0)
    assert len(stamps) <= 60, f"{len(stamps)} commands for 50 periods after the jump"
    assert policy.alive()
    assert sim.run_until_state("TRACKING", 100), sim.status[-1].message

    # 3. the clock goes back 20 s (a sim reset; a bag played in a loop): the node goes on, on the new time
    n0 = len(sim.commands)
    t_back = sim.t - 20.0
    sim.t = t_back
    sim.step(100)
    assert policy.alive(), policy.log_text()[-2000:]
    stamps = sim.check_commands(n0)
    late = stamps[stamps < t_back + 0.5 * PERIOD * 100]
    assert len(late) > 20, (
        f"only {len(late)} commands on the new time line; states {[s.state for s in sim.status[-5:]]}, "
        f"{sim.status[-1].message}"
    )
    assert sim.run_until_state("TRACKING", 150), sim.status[-1].message
    assert "Traceback" not in policy.log_text()
    ros_graph.spin_for(1.5)  # the newest status (10 Hz, wall clock)
    st = sim.status[-1]
    # counters that add up: one command a tick since the stall, no robot state refused, the forward leap the only
    # late tick; a reference stamped on the other side of a jump may arrive after it and is dropped
    # as from the future (counted, named in the message) — a handful at most
    assert st.ticks - ticks_stalled == len(sim.commands) - n1, (st.ticks, ticks_stalled, n1)
    assert st.invalid_inputs == 0, st.message
    assert st.dropped_references <= 5, st.message
    assert st.missed_ticks <= 2, st.missed_ticks
