"""Faults on the running stack (sim + joint_replay_node + policy_node, lockstep, processes).

One stack, one fault after the other (a stack costs ~20 s of start-up on a
2-core machine, so the faults share it):

1. the reference node is killed (SIGKILL) mid-run → the policy falls back to
   STANDBY; restarted → TRACKING again;
2. ``/reference/robot`` is flooded with malformed messages (NaN, unknown
   joints, short arrays, zero stamps) → counted and dropped, the policy keeps
   going (never DAMPING), no command is non-finite or outside the soft limits;
3. the hand-typed examples of the READMEs (``ros2 topic pub`` YAML, sent as
   the same messages through rclpy) are accepted: the controller README's
   single-frame end-effector reference, the sim README's default-pose
   JointCommand;
4. E-stop on the latched ``/policy/estop`` topic → DAMPING (kp = 0 commanded);
   cleared → STANDBY, ``/policy/enable`` → back to TRACKING;
5. the policy node is stopped → the sim falls back to DAMPING (lockstep idle
   timeout).

The pelvis is held (``hold_base``): these tests are about the graph's behaviour
under faults, not balance (a DAMPING robot would fall and end the run; the
free-standing runs are test_integration_modalities.py's).
"""

from __future__ import annotations

import math
import re
import time
from pathlib import Path

import numpy as np
import rosutil
import yaml

rosutil.require_workspace(
    ("m3imic_msgs", "m3imic_sim", "m3imic_reference", "m3imic_controller", "m3imic_bringup")
)


from m3imic_bringup.stack import StackConfig, StackRun  # noqa: E402
from m3imic_core import robot  # noqa: E402
from m3imic_ros.convert import set_time  # noqa: E402
from m3imic_ros.message_fields import set_message_fields  # noqa: E402  (`ros2 topic pub` YAML)

REPO = Path(__file__).resolve().parents[1]
LO, HI = robot.SOFT_JOINT_LIMITS[:, 0], robot.SOFT_JOINT_LIMITS[:, 1]


def _state(run) -> str:
    s = run.monitor.policy_status
    return s.state if s is not None else "?"


def _wait_state(run, want: str, timeout: float) -> None:
    ok = run.spin_until(lambda: _state(run) == want, timeout)
    assert ok, (
        f"policy state {_state(run)!r}, expected {want!r} (seen {run.monitor.policy_states_seen})"
    )


def _fresh_status(run, attr: str = "policy_status", n: int = 3, timeout: float = 10.0):
    """Wait for n more status messages (they come at 10 Hz wall) and return the newest."""
    box = {"k": 0, "last": getattr(run.monitor, attr)}

    def got() -> bool:
        cur = getattr(run.monitor, attr)
        if cur is not box["last"]:
            box["k"] += 1
            box["last"] = cur
        return box["k"] >= n

    assert run.spin_until(got, timeout), f"no fresh {attr}"
    return box["last"]


def _readme_yaml_block(path: Path, marker: str) -> dict:
    """The first ```yaml block after `marker` in a README."""
    text = path.read_text()
    m = re.search(re.escape(marker) + r".*?```yaml\n(.*?)```", text, re.S)
    assert m, f"no yaml block after {marker!r} in {path}"
    return yaml.safe_load(m.group(1))


def _readme_pub(path: Path, topic: str) -> dict:
    m = re.search(
        r'ros2 topic pub [^"\n]*?' + re.escape(topic) + r' (\w+/msg/\w+) "(\{.*?\})"',
        path.read_text(),
        re.S,
    )
    assert m, f"no `ros2 topic pub {topic}` example in {path}"
    return yaml.safe_load(m.group(2))


def test_faults_reference_restart_flood_readme_examples_estop_policy_stop(
    ros_graph, start_node, tmp_path
):
    from std_msgs.msg import Bool
    from std_srvs.srv import Trigger

    from m3imic_controller.qos import LATCHED
    from m3imic_msgs.msg import EndEffectorReference, JointCommand, RobotJointFrame, RobotReference

    # the walk clip's right shoulder yaw stays ~0.65 rad from the default pose, beyond the node's default
    # start_max_joint_error (0.6 rad): re-entering TRACKING from STANDBY on the default pose would be refused
    # (correctly) for the whole clip. These tests are about the transitions, so the bound is widened.
    cfg = StackConfig(
        modality="robot",
        seconds=60.0,
        hold_base=True,
        workdir=tmp_path,
        policy_params={"start_max_joint_error": 1.0},
    )
    run = StackRun(cfg, start_node, ros_graph.context)
    node = run.monitor.node
    cmds: list = []
    node.create_subscription(
        JointCommand, "/joint_command", cmds.append, 1000
    )  # a deep backlog loses nothing
    pub_ref = node.create_publisher(RobotReference, "/reference/robot", 10)
    pub_ee = node.create_publisher(EndEffectorReference, "/reference/ee", 10)
    pub_estop = node.create_publisher(Bool, "/policy/estop", LATCHED)  # the policy node's QoS
    pub_cmd = node.create_publisher(JointCommand, "/joint_command", 10)
    cli_enable = node.create_client(Trigger, "/policy/enable")

    def check_commands(since: int) -> None:
        assert len(cmds) > since
        for c in cmds[since:]:
            q = np.asarray(c.position)
            assert (
                np.all(np.isfinite(q)) and np.all(np.isfinite(c.kp)) and np.all(np.isfinite(c.kd))
            )
            qmap = dict(zip(c.joint_names, q))
            qq = np.array([qmap[j] for j in robot.JOINT_NAMES])
            assert np.all(qq >= LO - 1e-9) and np.all(qq <= HI + 1e-9)

    try:
        run.start(startup_timeout=240.0)
        _wait_state(run, "TRACKING", 60.0)

        # 1. kill the reference node mid-run -> STANDBY; restart -> TRACKING
        run._stopped.add("reference")
        run.procs["reference"].proc.kill()
        run.procs["reference"].stop()
        _wait_state(run, "STANDBY", 60.0)
        run.start_node("reference")
        _wait_state(run, "TRACKING", 120.0)

        # 2. flood /reference/robot with malformed messages
        before = _fresh_status(run)
        n0 = len(cmds)
        now = node.get_clock().now().to_msg()

        def bad(i: int) -> RobotReference:
            m = RobotReference(
                frame_index=10**6 + i, frame_dt=0.04, joint_names=list(robot.JOINT_NAMES)
            )
            m.header.stamp = now
            fr = RobotJointFrame(positions=robot.DEFAULT_JOINT_POS.tolist())
            fr.root_pose.orientation.w = 1.0
            kind = i % 4
            if kind == 0:
                fr.positions = [math.nan] * 29
            elif kind == 1:
                m.joint_names = ["left_tentacle_joint", *robot.JOINT_NAMES[1:]]
            elif kind == 2:
                fr.positions = robot.DEFAULT_JOINT_POS[:28].tolist()
            else:
                set_time(m.header.stamp, 0.0)  # unstamped
            m.frames = [fr]
            return m

        # 3 s at ~200 Hz wall (4x the reference rate, interleaved with the valid stream): the policy's
        # keep-last-1 subscription sees a share of them, each one counted and dropped
        sent, t_end = 0, time.monotonic() + 3.0
        while time.monotonic() < t_end:
            pub_ref.publish(bad(sent))
            sent += 1
            run.executor.spin_once(timeout_sec=0.005)
        run.spin_for(1.0)
        after = _fresh_status(run)
        rejected = (after.dropped_references + after.invalid_inputs) - (
            before.dropped_references + before.invalid_inputs
        )
        assert rejected >= 30, f"only {rejected} of {sent} malformed references were counted"
        assert "DAMPING" not in run.monitor.policy_states_seen, run.monitor.policy_states_seen
        assert after.state in ("TRACKING", "STANDBY")
        check_commands(n0)
        assert run.monitor.nonfinite_commands == 0
        assert not run.monitor.sim_fallen

        # 3a. the controller README's hand-typed end-effector reference is accepted
        ee = _readme_yaml_block(
            REPO / "src/m3imic_controller/README.md", "A hand-typed single-frame end-effector"
        )
        ee["header"].pop("stamp")  # `stamp: now` = the publisher's clock
        before = _fresh_status(run)
        for _ in range(5):
            m = EndEffectorReference()
            set_message_fields(m, ee)
            m.header.stamp = node.get_clock().now().to_msg()
            pub_ee.publish(m)
            run.spin_for(0.1)
        after = _fresh_status(run)
        assert after.invalid_inputs == before.invalid_inputs, after.message
        assert after.dropped_references == before.dropped_references, after.message

        # 4. E-stop on the latched topic -> DAMPING with kp = 0; cleared -> TRACKING
        n0 = len(cmds)
        pub_estop.publish(Bool(data=True))
        _wait_state(run, "DAMPING", 30.0)

        # /policy/status and /joint_command come through separate queues of this process: on a busy
        # machine the commands may still be draining a backlog from before the E-stop when the status
        # already says DAMPING. Wait for five commands after the first damped one.
        def damped_commands() -> list[bool]:
            return [max(c.kp) == 0.0 for c in cmds[n0:]]

        run.spin_until(
            lambda: (
                True in damped_commands()
                and len(damped_commands()) - damped_commands().index(True) > 5
            ),
            30.0,
        )
        kp_zero = damped_commands()
        assert any(kp_zero), "DAMPING must command kp = 0"
        first = kp_zero.index(
            True
        )  # commands still in flight when the E-stop landed come before it
        assert all(kp_zero[first:]), "once damping, every command must have kp = 0"
        pub_estop.publish(Bool(data=False))
        _wait_state(run, "STANDBY", 30.0)  # cleared: RAMP -> STANDBY; DAMPING disabled tracking ...
        res = run.call(cli_enable, Trigger.Request())  # ... until the operator enables it again
        assert res.success, res.message
        _wait_state(run, "TRACKING", 60.0)

        # 5. stop the policy node -> the sim falls back to DAMPING (lockstep idle timeout 1 s)
        run.stop_node("policy_node")
        assert run.spin_until(
            lambda: run.monitor.sim_status is not None and run.monitor.sim_status.mode == "DAMPING",
            30.0,
        ), run.monitor.sim_status

        # 3b. the sim README's default-pose JointCommand is accepted (and counted) by the sim
        s0 = _fresh_status(run, "sim_status")
        msg = JointCommand()
        set_message_fields(msg, _readme_pub(REPO / "src/m3imic_sim/README.md", "/joint_command"))
        pub_cmd.publish(msg)
        run.spin_for(1.0)
        s1 = _fresh_status(run, "sim_status")
        assert s1.commands_received > s0.commands_received
        assert s1.commands_rejected == s0.commands_rejected, s1.message
        assert not run.monitor.sim_fallen
    finally:
        run.close()
