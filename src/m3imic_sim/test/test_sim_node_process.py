"""The installed sim_node, run as `ros2 run m3imic_sim sim_node` would, driven through ROS.

Each test starts the node on a private ROS domain (tests/rosutil.py), plays
the policy's role by publishing /joint_command, and checks what the node
publishes. Lockstep mode makes the sim advance exactly one control period per
command, so these tests are independent of how loaded the machine is.
"""

import math
import time

import numpy as np
import pytest

rosutil = pytest.importorskip(
    "rosutil", reason="workspace test helpers (tests/rosutil.py) not found"
)
rosutil.require_workspace(("m3imic_msgs", "m3imic_sim"))

from sim_driver import STARTUP_S, Policy, hold_command  # noqa: E402
from std_srvs.srv import SetBool  # noqa: E402

from m3imic_core import robot  # noqa: E402
from m3imic_msgs.msg import JointCommand  # noqa: E402
from m3imic_msgs.srv import ResetRobot  # noqa: E402
from m3imic_ros.convert import seconds  # noqa: E402

LOCKSTEP = {"clock_mode": "lockstep", "lockstep_idle_timeout": 30.0}


def test_default_pose_keeps_the_held_robot_standing_for_10_s(ros_graph, start_node):
    node = start_node("m3imic_sim", "sim_node", parameters={**LOCKSTEP, "hold_base": True})
    pol = Policy(ros_graph)
    pol.wait_ready()
    assert pol.now() == 0.0, "lockstep publishes the initial state at t = 0 before any command"
    assert pol.latest_status().mode == "DAMPING", "the robot must start in damping"
    cmd = hold_command()
    errs = []
    for _ in range(int(round(10.0 / robot.CONTROL_DT))):
        js = pol.step(cmd)
        errs.append(np.abs(np.array(js.position) - robot.DEFAULT_JOINT_POS))
    assert list(js.name) == list(robot.JOINT_NAMES)
    assert pol.now() == pytest.approx(10.0, abs=1e-6)
    st = pol.latest_status()
    assert st.mode == "PD" and not st.fallen
    assert abs(st.pelvis_height - robot.DEFAULT_ROOT_HEIGHT) < 0.03
    settled = np.array(errs[-100:])
    assert settled.mean() < 0.05 and settled.max() < 0.3, (
        f"tracking error mean {settled.mean():.3f}"
    )
    assert np.abs(js.velocity).max() < 0.05
    assert np.all(np.abs(js.effort) <= robot.EFFORT_LIMIT + 1e-6)
    assert math.isclose(pol.imu.linear_acceleration.z, 9.81, abs_tol=0.2)
    assert st.commands_received == 500 and st.commands_rejected == 0

    # reset to a given pose (a clip's first frame): applied, then DAMPING until the next command
    reset = pol.node.create_client(ResetRobot, "/sim/reset")
    req = ResetRobot.Request(
        to_default=False, joint_names=["left_knee_joint"], joint_positions=[1.2]
    )
    req.root_pose.position.x, req.root_pose.position.z = 0.5, 0.9
    req.root_pose.orientation.w = 1.0
    pol.joint = None
    res = ros_graph.call(reset, req)
    assert res is not None and res.success, res
    js = pol.state_at(
        pol.now()
    )  # the reset state is published at once (same clock: it never runs back)
    assert js.position[robot.JOINT_NAMES.index("left_knee_joint")] == pytest.approx(1.2)
    assert pol.latest_status().mode == "DAMPING"
    bad = ResetRobot.Request(to_default=False, joint_names=["tail_joint"], joint_positions=[0.0])
    bad.root_pose.orientation.w = 1.0
    res = ros_graph.call(reset, bad)
    assert res is not None and not res.success and "tail_joint" in res.message
    assert node.alive()


def test_dropped_command_stream_leads_to_damping_within_the_timeout(ros_graph, start_node):
    timeout = 0.2
    node = start_node(
        "m3imic_sim",
        "sim_node",
        parameters={"clock_mode": "realtime", "hold_base": True, "command_timeout": timeout},
    )
    pol = Policy(ros_graph)
    pol.wait_ready()
    assert pol.latest_status().mode == "DAMPING"
    # stream commands for a while (realtime: at about the policy rate, paced on wall time)
    cmd = hold_command()
    deadline = time.monotonic() + 1.5
    while time.monotonic() < deadline:
        pol.pub.publish(cmd)
        ros_graph.spin_for(robot.CONTROL_DT)
    assert pol.latest_status().mode == "PD"
    pol.pub.publish(cmd)
    ros_graph.spin_for(0.05)
    t_last = pol.now()  # the sim has the last command by this sim time at the latest
    ok = ros_graph.spin_until(lambda: pol.status and pol.status[-1].mode == "DAMPING", 10.0)
    assert ok, "no switch to DAMPING after the command stream stopped"
    first = next(
        s for s in pol.status if s.mode == "DAMPING" and seconds(s.header.stamp) > t_last - 0.5
    )
    # status is published at 10 Hz: it shows the switch at most one status period later
    assert seconds(first.header.stamp) <= t_last + timeout + 0.1 + 0.1, (
        seconds(first.header.stamp),
        t_last,
    )
    assert "DAMPING" in node.log_text()

    # pause: the clock stops
    pause = pol.node.create_client(SetBool, "/sim/pause")
    assert ros_graph.call(pause, SetBool.Request(data=True)).success
    ros_graph.spin_for(0.3)
    t_paused = pol.now()
    ros_graph.spin_for(0.5)
    assert pol.now() == t_paused and pol.latest_status().mode == "PAUSED"
    assert ros_graph.call(pause, SetBool.Request(data=False)).success
    assert ros_graph.spin_until(lambda: pol.now() > t_paused + 0.1, 5.0)


def test_malformed_commands_are_rejected_and_the_node_survives(ros_graph, start_node):
    node = start_node("m3imic_sim", "sim_node", parameters={**LOCKSTEP, "hold_base": True})
    pol = Policy(ros_graph)
    pol.wait_ready()
    good = hold_command()
    bad = []
    c = hold_command()
    c.joint_names[3] = "left_tentacle_joint"
    bad.append(c)  # noqa: E702
    c = hold_command()
    c.joint_names.pop()
    c.position.pop()
    c.velocity.pop()
    c.effort.pop()
    c.kp.pop()
    c.kd.pop()
    bad.append(c)  # noqa: E501,E702
    c = hold_command()
    c.position = c.position[:10]
    bad.append(c)  # noqa: E702
    c = hold_command()
    c.position[5] = float("nan")
    bad.append(c)  # noqa: E702
    c = hold_command()
    c.effort[0] = float("inf")
    bad.append(c)  # noqa: E702
    c = hold_command()
    c.kp = [1e6] * 29
    bad.append(c)  # noqa: E702
    c = hold_command()
    c.kd[2] = -1.0
    bad.append(c)  # noqa: E702
    bad.append(JointCommand())  # empty
    for b in bad:
        pol.pub.publish(b)
    ros_graph.spin_until(lambda: pol.status and pol.status[-1].commands_rejected == len(bad), 10.0)
    st = pol.status[-1]
    assert st.commands_rejected == len(bad) and st.commands_received == len(bad)
    assert st.mode == "DAMPING", "rejected commands must not leave damping"
    assert pol.now() == 0.0, "a rejected command must not advance the lockstep clock"
    assert "last rejected command" in st.message
    # a valid command works, and later bad ones keep it
    js = pol.step(good)
    for b in bad[:3]:
        pol.pub.publish(b)
    js = pol.step(good)
    assert pol.latest_status().mode == "PD"
    assert node.alive(), "sim_node died on a malformed command"
    log = node.log_text()
    assert "rejected /joint_command" in log and "left_tentacle_joint" in log
    assert len(js.position) == 29


def run_lockstep(ros_graph, start_node, name, commands):
    # seeded IMU noise on: the noise draws must repeat too
    node = start_node(
        "m3imic_sim",
        "sim_node",
        node_name=name,
        parameters={**LOCKSTEP, "imu_gyro_noise": 0.01, "seed": 3},
    )
    pol = Policy(ros_graph)
    pol.wait_ready()
    states = [np.concatenate([pol.joint.position, pol.joint.velocity, pol.joint.effort])]
    imu = []
    for c in commands:
        js = pol.step(c)
        states.append(np.concatenate([js.position, js.velocity, js.effort]))
        ros_graph.spin_until(
            lambda: (
                pol.imu is not None and seconds(pol.imu.header.stamp) == seconds(js.header.stamp)
            ),
            5.0,
        )
        imu.append(
            [pol.imu.angular_velocity.x, pol.imu.angular_velocity.y, pol.imu.linear_acceleration.z]
        )
    node.stop()
    ros_graph.executor.remove_node(pol.node)
    pol.node.destroy_node()
    ros_graph.nodes.remove(pol.node)
    return np.array(states), np.array(imu)


def test_lockstep_is_deterministic(ros_graph, start_node):
    rng = np.random.default_rng(5)
    lo, hi = (
        robot.JOINT_LIMITS[:, 0],
        robot.JOINT_LIMITS[:, 1],
    )  # the command check refuses targets past them
    commands = [
        hold_command(np.clip(robot.DEFAULT_JOINT_POS + rng.normal(0.0, 0.15, 29), lo, hi))
        for _ in range(60)
    ]
    a, ia = run_lockstep(ros_graph, start_node, "sim_a", commands)
    b, ib = run_lockstep(ros_graph, start_node, "sim_b", commands)
    assert a.shape == (61, 87)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ia, ib)
    assert np.abs(a[-1] - a[0]).max() > 0.05, (
        "the free robot should have moved (the test would be vacuous)"
    )


def test_lockstep_without_commands_advances_in_damping(ros_graph, start_node):
    """A lost message must not deadlock the graph: the sim advances (damped) when idle."""
    start_node(
        "m3imic_sim",
        "sim_node",
        parameters={"clock_mode": "lockstep", "lockstep_idle_timeout": 0.3},
    )
    pol = Policy(ros_graph)
    pol.wait_ready()
    pol.step(hold_command())
    t1 = pol.now()
    assert ros_graph.spin_until(lambda: pol.now() >= t1 + 2 * robot.CONTROL_DT - 1e-9, 10.0)
    assert ros_graph.spin_until(lambda: pol.status[-1].mode == "DAMPING", 5.0)
    assert "idle advances" in pol.status[-1].message
    pol.pub.publish(hold_command())  # a command brings it back to PD
    assert ros_graph.spin_until(lambda: pol.status[-1].mode == "PD", 5.0)


def test_lockstep_command_received_while_paused_drives_the_first_period_after_resume(
    ros_graph, start_node
):
    """A policy sends its command for the paused instant (the start gate) and nothing more until the
    clock moves: that command must drive the first period after the resume, in PD, at once — not be
    forgotten until the idle timeout advances the robot one period damped."""
    idle = 20.0
    start_node(
        "m3imic_sim",
        "sim_node",
        parameters={"clock_mode": "lockstep", "lockstep_idle_timeout": idle, "hold_base": True},
    )
    pol = Policy(ros_graph)
    pol.wait_ready()
    knee0 = pol.step(hold_command()).position[robot.JOINT_NAMES.index("left_knee_joint")]
    pause = pol.node.create_client(SetBool, "/sim/pause")
    assert ros_graph.call(pause, SetBool.Request(data=True)).success
    t0 = pol.now()
    n = pol.latest_status().commands_received
    knee = robot.JOINT_NAMES.index("left_knee_joint")
    q = robot.DEFAULT_JOINT_POS.copy()
    q[knee] += (
        0.5  # a target far from the pose: the knee's motion shows which command drove the period
    )
    pol.pub.publish(hold_command(q))
    assert ros_graph.spin_until(
        lambda: pol.status[-1].commands_received == n + 1 and pol.status[-1].mode == "PAUSED", 10.0
    )
    ros_graph.spin_for(0.3)
    assert pol.now() == t0, "a paused sim must not advance on a command"
    assert ros_graph.call(pause, SetBool.Request(data=False)).success
    assert ros_graph.spin_until(lambda: pol.now() > t0 + 1e-9, idle / 2), (
        "the command sent while paused was dropped"
    )
    assert pol.now() == pytest.approx(t0 + robot.CONTROL_DT, abs=1e-6)
    js = pol.state_at(pol.now())
    # (one period toward +0.5 rad moves the held robot's knee ~0.07 rad; holding or damping: ~0)
    assert js.position[knee] - knee0 > 0.03, (
        "the period was not driven by the command sent while paused"
    )
    assert ros_graph.spin_until(
        lambda: pol.status[-1].mode == "PD" and "idle advances 0" in pol.status[-1].message, 5.0
    )
    ros_graph.spin_for(0.5)
    assert pol.now() == pytest.approx(t0 + robot.CONTROL_DT, abs=1e-6), "one command is one period"
    assert pol.status[-1].commands_received == n + 1


@pytest.mark.parametrize(
    "params, words",
    [
        ({"physics_rate": 7000.0}, "physics_rate"),
        ({"state_rate": 30.0}, "state_rate=30 Hz must divide physics_rate=200 Hz"),
        ({"clock_mode": "warp"}, "clock_mode='warp' is not one of"),
        ({"physics_rat": 100.0}, "unknown parameter 'physics_rat' (did you mean 'physics_rate'?)"),
    ],
)
def test_bad_parameters_are_refused_at_start(ros_domain, start_node, params, words):
    node = start_node("m3imic_sim", "sim_node", parameters=params)
    try:
        rc = node.proc.wait(STARTUP_S)
    except Exception:  # noqa: BLE001
        pytest.fail(f"sim_node kept running with bad parameters {params}")
    log = node.log_text()
    assert rc == 2, log
    assert "FATAL" in log and words in log, log
    assert "Traceback" not in log, "a clear message, not a stack trace"
