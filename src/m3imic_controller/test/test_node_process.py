"""policy_node as a process, through ROS: against a fake state publisher and the sim node.

Each test starts the installed executables exactly as ``ros2 run`` would
(tests/rosutil.py: own ROS_DOMAIN_ID, localhost only). The policy is a
random-weights artifact with the real interface (the tests check the node,
not a policy's skill); the sim holds the base (``hold_base``) so that the
untrained policy cannot make the robot fall, and runs in lockstep for speed
and determinism.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("m3imic_msgs.msg", reason="m3imic_msgs not built/sourced")

import rosutil  # noqa: E402  (tests/ on sys.path via conftest)

from m3imic_controller import testing  # noqa: E402
from m3imic_core import robot  # noqa: E402

LO, HI = robot.SOFT_JOINT_LIMITS[:, 0], robot.SOFT_JOINT_LIMITS[:, 1]
PKG, EXE = "m3imic_controller", "policy_node"


class Rig:
    """The test's side of the graph: state / reference / E-stop publishers, recorders, service clients."""

    def __init__(self, graph, sim_time: bool = False):
        from rclpy.parameter import Parameter
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import Imu, JointState
        from std_msgs.msg import Bool
        from std_srvs.srv import SetBool, Trigger

        from m3imic_msgs.msg import (
            EndEffectorReference,
            HumanPoseReference,
            JointCommand,
            PolicyStatus,
            RobotReference,
        )
        from m3imic_msgs.srv import SetModality

        self.graph = graph
        overrides = [Parameter("use_sim_time", value=True)] if sim_time else []
        self.node = n = graph.node("policy_test_rig", parameter_overrides=overrides)
        best_effort = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        latched = QoSProfile(
            depth=1,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
        self.pub_js = n.create_publisher(JointState, "/joint_states", best_effort)
        self.pub_imu = n.create_publisher(Imu, "/imu", best_effort)
        self.pub_ref = {
            "robot": n.create_publisher(RobotReference, "/reference/robot", 1),
            "human": n.create_publisher(HumanPoseReference, "/reference/human", 1),
            "ee": n.create_publisher(EndEffectorReference, "/reference/ee", 1),
        }
        self.pub_estop = n.create_publisher(Bool, "/policy/estop", latched)
        self.status, self.commands = [], []
        n.create_subscription(PolicyStatus, "/policy/status", self.status.append, 50)
        n.create_subscription(JointCommand, "/joint_command", self.commands.append, 100)
        self.cli_enable = n.create_client(Trigger, "/policy/enable")
        self.cli_estop = n.create_client(SetBool, "/policy/estop")
        self.cli_modality = n.create_client(SetModality, "/policy/set_modality")
        self.Trigger, self.SetBool, self.SetModality, self.Bool = (
            Trigger,
            SetBool,
            SetModality,
            Bool,
        )
        self.JointState, self.Imu = JointState, Imu
        self.modalities: set[str] = set()  # references published each period
        self.bad: dict[str, object] = {}  # modality -> malformed message factory
        self.ee_pose = testing.default_ee_pose()
        self.clock = None
        if sim_time:  # references follow the sim clock (as the reference nodes do)
            n.create_subscription(Clock, "/clock", self._on_clock, 10)
        else:
            n.create_timer(0.01, self._publish_state)
            n.create_timer(0.02, lambda: self._publish_refs(self._now()))

    def _now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def _on_clock(self, msg) -> None:
        self.clock = msg.clock.sec + 1e-9 * msg.clock.nanosec
        self._publish_refs(self.clock)

    def _publish_state(self) -> None:
        js = self.JointState(
            name=list(robot.JOINT_NAMES),
            position=robot.DEFAULT_JOINT_POS.tolist(),
            velocity=[0.0] * 29,
        )
        js.header.stamp = self.node.get_clock().now().to_msg()
        self.pub_js.publish(js)
        imu = self.Imu()
        imu.header.stamp = js.header.stamp
        imu.orientation.w = 1.0
        self.pub_imu.publish(imu)

    def reference(self, modality: str, t: float):
        if modality == "robot":
            return testing.robot_reference_msg(t, np.tile(robot.DEFAULT_JOINT_POS, (10, 1)))
        if modality == "human":
            return testing.human_reference_msg(t, np.zeros((10, 21, 3)))
        pos, quat = self.ee_pose
        return testing.ee_reference_msg(t, np.tile(pos, (10, 1, 1)), np.tile(quat, (10, 1, 1)))

    def _publish_refs(self, t: float) -> None:
        if t <= 0:
            return
        for m in self.modalities:
            self.pub_ref[m].publish(self.reference(m, t))
        for m, make in self.bad.items():
            self.pub_ref[m].publish(make(t))

    # ---------------------------------------------------------------- waits
    def wait_state(self, state: str, timeout: float = 30.0, seen: bool = False):
        """Until the latest status is ``state`` (``seen``: any status so far)."""
        if seen:
            ok = self.graph.spin_until(lambda: any(s.state == state for s in self.status), timeout)
        else:
            ok = self.graph.spin_until(
                lambda: bool(self.status) and self.status[-1].state == state, timeout
            )
        seen = [s.state for s in self.status]
        assert ok, (
            f"never reached {state}; states seen {sorted(set(seen))}, last: {self.status[-1].message if self.status else 'no status'}"
        )
        return self.status[-1]

    def call(self, client, request, timeout: float = 15.0):
        """The response, asking again every 10 s (a restarted server can miss the first request)."""
        import time

        deadline = time.monotonic() + timeout
        res = None
        while res is None and time.monotonic() < deadline:
            res = self.graph.call(
                client, request, timeout=min(10.0, max(0.1, deadline - time.monotonic()))
            )
        assert res is not None, "service call timed out"
        return res

    def wait_commands_through(self, t: float, timeout: float = 30.0) -> None:
        """Until a command stamped at or after ``t`` (sim seconds) has arrived. The /clock reader keeps the
        newest, the /joint_command reader a queue of 100: on a busy machine this process may still be
        draining commands from a second ago when the clock says ``t``."""

        def stamp(c) -> float:
            return c.header.stamp.sec + 1e-9 * c.header.stamp.nanosec

        ok = self.graph.spin_until(
            lambda: bool(self.commands) and stamp(self.commands[-1]) >= t - 1e-6, timeout
        )
        last = stamp(self.commands[-1]) if self.commands else None
        assert ok, f"no command stamped at or after t={t:.3f} s arrived (last at {last})"

    def check_commands(self, since: int = 0) -> np.ndarray:
        """Every command since ``since`` is finite and, when position-controlled, within the soft limits."""
        P = []
        for c in self.commands[since:]:
            assert list(c.joint_names) == list(robot.JOINT_NAMES)
            for f in ("position", "velocity", "effort", "kp", "kd"):
                a = np.asarray(getattr(c, f))
                assert a.shape == (29,) and np.all(np.isfinite(a)), f
            q = np.asarray(c.position)
            if np.any(np.asarray(c.kp) > 0):
                assert np.all(q >= LO - 1e-9) and np.all(q <= HI + 1e-9)
            P.append(q)
        return np.array(P)


def test_without_policy_parameter_the_shipped_default_is_used_or_start_fails_clearly(
    ros_graph, start_node
):
    from m3imic_core import artifact

    proc = start_node(PKG, EXE)
    if not artifact.default_artifact_path().is_file():
        assert proc.proc.wait(60) == 2  # refused: m3imic_ros.node_main.EXIT_REFUSED
        log = proc.log_text()
        assert "no default policy artifact" in log and "policy:=" in log
        return
    rig = Rig(ros_graph)  # publishes a robot state
    rig.wait_state("RAMP", 90.0, seen=True)  # runs on the default policy (validated at load)
    assert "policies/default.safetensors" in proc.log_text()


@pytest.mark.parametrize(
    "params, words",
    [
        ({"modalty": "human"}, "unknown parameter 'modalty' (did you mean 'modality'?)"),
        ({"policy_sha256": "0" * 64}, "is not the pinned"),
    ],
)
def test_unknown_parameters_and_a_wrong_pin_are_refused_at_start(
    start_node, artifact_path, params, words
):
    proc = start_node(PKG, EXE, parameters={"policy": str(artifact_path), **params})
    assert proc.proc.wait(60) == 2  # refused: m3imic_ros.node_main.EXIT_REFUSED
    assert words in proc.log_text()


def test_a_policy_that_takes_the_anchor_error_is_refused_without_an_odometry_topic(
    start_node, tmp_path
):
    path = testing.make_test_artifact(tmp_path / "ae.safetensors", anchor_position_error=True)
    proc = start_node(PKG, EXE, parameters={"policy": str(path)})
    assert proc.proc.wait(60) == 2  # refused: m3imic_ros.node_main.EXIT_REFUSED
    assert "set odometry_topic" in proc.log_text()


def test_mismatching_artifact_is_refused_at_start_naming_what_differs(
    start_node, artifact_path, tmp_path
):
    import json

    from safetensors.numpy import load_file, save_file

    from m3imic_core import artifact

    meta = artifact.read_metadata(artifact_path)
    meta["robot"]["kp"][3] = 1.0
    meta["robot"]["joint_names"][0], meta["robot"]["joint_names"][6] = (
        meta["robot"]["joint_names"][6],
        meta["robot"]["joint_names"][0],
    )
    bad = tmp_path / "other_robot.safetensors"
    save_file(
        load_file(str(artifact_path)), str(bad), metadata={artifact.METADATA_KEY: json.dumps(meta)}
    )
    proc = start_node(PKG, EXE, parameters={"policy": str(bad)})
    assert proc.proc.wait(60) == 2  # refused: m3imic_ros.node_main.EXIT_REFUSED
    log = proc.log_text()
    assert "robot.kp[3]" in log and "robot.joint_names[0]" in log and "robot.joint_names[6]" in log


@pytest.mark.parametrize("executor", ["single_threaded", "events"])
def test_states_tracking_stale_estop_and_malformed_references(
    ros_graph, start_node, artifact_path, executor
):
    """Fake /joint_states + /imu at 100 Hz (wall clock), references published by the test; under rclpy's
    Python executor and under the C++ EventsExecutor (its timers, services and latched topic alike)."""
    rig = Rig(ros_graph)
    start_node(
        PKG,
        EXE,
        parameters={
            "policy": str(artifact_path),
            "modality": "robot",
            "ramp_duration": 0.5,
            "executor": executor,
            # a loaded 2-core CI machine: generous timeouts, the logic is the same
            "reference_timeout": 0.5,
            "state_timeout": 1.0,
        },
    )
    st = rig.wait_state("RAMP", 60.0)
    rig.wait_state("STANDBY", 20.0)
    assert "RAMP" in [s.state for s in rig.status[:-1]] or st.state == "RAMP"

    # TRACKING needs enable + a fresh reference
    rig.modalities = {"robot"}
    ros_graph.spin_for(1.0)
    assert rig.status[-1].state == "STANDBY"
    assert rig.call(rig.cli_enable, rig.Trigger.Request()).success
    rig.wait_state("TRACKING", 10.0)

    # malformed references of every modality are dropped; commands stay finite and in limits
    good = {m: rig.reference(m, 1.0) for m in ("robot", "human", "ee")}

    def nan_robot(t):
        m = rig.reference("robot", t)
        m.frames[0].positions = [float("nan")] * 29
        return m

    def renamed_human(t):
        m = rig.reference("human", t)
        m.joint_names = ["pelvis"] + list(m.joint_names[1:])
        return m

    def future_ee(t):
        return rig.reference("ee", t + 30.0)

    def short_ee(t):
        m = rig.reference("ee", t)
        m.link_names = m.link_names[:4]
        return m

    assert good
    before_cmd = len(rig.commands)
    dropped0 = rig.status[-1].dropped_references
    rig.bad = {"robot": nan_robot}  # the active modality's: parsed and dropped as they come
    assert ros_graph.spin_until(lambda: rig.status[-1].dropped_references >= dropped0 + 3, 10.0)
    invalid = rig.status[-1].invalid_inputs
    assert invalid >= 3
    # the other modalities' are kept unparsed (a flood there costs no parsing) ...
    rig.bad = {"human": renamed_human, "ee": future_ee}
    ros_graph.spin_for(1.0)
    n0 = rig.status[-1].dropped_references
    rig.bad = {"human": renamed_human, "ee": short_ee}
    ros_graph.spin_for(1.0)
    assert rig.status[-1].dropped_references == n0
    # ... until a switch needs one: the newest is parsed, dropped, and the switch refused
    for m in ("human", "ee"):
        res = rig.call(rig.cli_modality, rig.SetModality.Request(modality=m))
        assert not res.success and "no fresh reference" in res.message, res.message
    rig.bad = {}
    ros_graph.spin_for(0.5)
    assert rig.status[-1].dropped_references == n0 + 2 and rig.status[-1].modality == "robot"
    assert rig.status[-1].invalid_inputs >= invalid + 2
    rig.check_commands(before_cmd)

    # good references again: tracking resumes (the NaN ones may have replaced good ones in the depth-1 queue)
    rig.wait_state("TRACKING", 5.0)

    # stale reference -> STANDBY, and the command blends back to the default pose
    rig.modalities = set()
    rig.wait_state("STANDBY", 5.0)
    ros_graph.spin_for(1.0)
    P = rig.check_commands(before_cmd)
    np.testing.assert_allclose(P[-1], robot.DEFAULT_JOINT_POS, atol=1e-9)

    # E-stop on the latched topic -> DAMPING (kp = 0); the service clear ramps again
    rig.pub_estop.publish(rig.Bool(data=True))
    rig.wait_state("DAMPING", 5.0)
    n = len(rig.commands)
    ros_graph.spin_until(lambda: len(rig.commands) > n + 3, 5.0)
    assert not np.any(np.asarray(rig.commands[-1].kp)) and np.all(
        np.asarray(rig.commands[-1].kd) > 0
    )
    res = rig.call(rig.cli_estop, rig.SetBool.Request(data=False))
    assert not res.success and "topic" in res.message  # the latched topic still holds it
    rig.pub_estop.publish(rig.Bool(data=False))
    rig.wait_state("RAMP", 5.0)


def test_prewarm_and_reference_guard_run_in_the_live_node(ros_graph, start_node, artifact_path):
    """prewarm_lead and reference_guard (wall clock) are wired to the tick timer's due time: while
    tracking, the state callback prewarms and windows that arrive just before a tick wait for it
    (counted on /diagnostics), and the node keeps tracking with commands in limits. How often each
    happens for which arrival times is tested with a driven clock (test_tick_scheduler)."""
    from diagnostic_msgs.msg import DiagnosticArray

    def counters() -> dict[str, int]:
        msgs = ros_graph.collect(DiagnosticArray, "/diagnostics", 1, 10.0)
        assert msgs, "no /diagnostics"
        kv = {kv.key: kv.value for kv in msgs[0].status[0].values}
        return {k: int(kv[k]) for k in ("prewarms", "deferred_references")}

    rig = Rig(ros_graph)
    start_node(
        PKG,
        EXE,
        parameters={
            "policy": str(artifact_path),
            "modality": "robot",
            "ramp_duration": 0.2,
            "auto_enable": True,
            "reference_timeout": 0.5,
            "state_timeout": 1.0,
            "encode_on_arrival": True,
            "prewarm_lead": 0.012,  # the rig's 100 Hz state: one message in every window
            "reference_guard": 0.019,  # of the 20 ms period: nearly every window waits
            "executor": "events",
        },
    )
    rig.wait_state("STANDBY", 60.0)
    assert counters() == {"prewarms": 0, "deferred_references": 0}  # only tracking runs the network
    rig.modalities = {"robot"}
    rig.wait_state("TRACKING", 10.0)
    n0 = len(rig.commands)
    assert ros_graph.spin_until(lambda: min(counters().values()) > 0, 20.0), counters()
    assert rig.status[-1].state == "TRACKING"
    assert len(rig.check_commands(n0)) > 0


@pytest.mark.parametrize(
    "encoding",
    [
        {},  # the default: encode + act in the tick, one executor thread
        # encoder on the reference worker, beside the tick, with the short interpreter switch interval that goes with it
        {"encode_on_arrival": True, "reference_thread": True, "gil_switch_interval": 0.0001},
        # all of config/realtime.yaml that applies on the sim clock (prewarm and the guard are wall-clock only):
        # encode on arrival on the executor thread, the C++ events executor
        {"encode_on_arrival": True, "executor": "events"},
    ],
    ids=["in_tick", "on_arrival_thread", "events_executor"],
)
def test_sim_ramp_standby_tracking_and_modality_switch(
    ros_graph, start_node, switch_artifact_path, encoding
):
    """Against the sim node in lockstep with the base held; with the encoder in the tick, and on the
    reference worker thread (whose store releases the held lockstep ticks). That both give forward's
    commands bit for bit is tested ROS-free (test_controller)."""
    rosutil.require_workspace(("m3imic_msgs", "m3imic_controller", "m3imic_sim"))
    from diagnostic_msgs.msg import DiagnosticArray

    rig = Rig(ros_graph, sim_time=True)
    # the rig's references follow /clock from this test process, outside the lockstep loop: without the
    # wait a busy machine lets them fall more than reference_timeout behind (TRACKING -> STANDBY at random).
    # The wait holds only ticks whose reference is still fresh, and in STANDBY the loop runs free: a rig
    # starved for a moment sends its first reference stamped far behind the clock, so the timeouts here are
    # generous (2 s of sim time) — else that reference is stale on arrival and TRACKING never starts.
    start_node(
        PKG,
        EXE,
        parameters={
            "policy": str(switch_artifact_path),
            "modality": "robot",
            "ramp_duration": 2.0,
            "use_sim_time": True,
            "auto_enable": True,
            "lockstep_reference_wait": 0.5,
            "reference_timeout": 2.0,
            "reference_max_age": 5.0,
            **encoding,
        },
    )
    rig.wait_state("WAIT", 90.0)  # no robot state yet: nothing commanded
    assert not rig.commands
    diag = ros_graph.collect(DiagnosticArray, "/diagnostics", 1, 10.0)
    assert diag, "no /diagnostics"
    values = {kv.key: kv.value for kv in diag[0].status[0].values}
    assert values["reference_thread"] == str(encoding.get("reference_thread", False))
    assert float(values["gil_switch_interval"]) == pytest.approx(
        encoding.get("gil_switch_interval", 0.005)
    )
    start_node(
        "m3imic_sim",
        "sim_node",
        parameters={"clock_mode": "lockstep", "hold_base": True, "publish_ground_truth": False},
    )
    rig.wait_state("RAMP", 90.0, seen=True)
    rig.wait_state("STANDBY", 60.0)
    # the sim followed the ramp to the default pose (held by the PD, settled after 1 s)
    ros_graph.spin_until(lambda: rig.clock is not None, 10.0)
    t_standby = rig.clock
    ros_graph.spin_until(lambda: rig.clock >= t_standby + 1.0, 30.0)
    js = ros_graph.collect(rig.JointState, "/joint_states", 1, 10.0, qos=rig.pub_js.qos_profile)
    assert js
    err = np.abs(np.asarray(js[0].position) - robot.DEFAULT_JOINT_POS)
    # nominal PD gains alone leave a gravity sag (the torso on waist_pitch: ~0.2 rad)
    assert np.median(err) < 0.03 and err.max() < 0.3, (
        f"{robot.JOINT_NAMES[int(err.argmax())]} is {err.max():.3f} rad off"
    )
    rig.wait_commands_through(t_standby + 1.0)
    np.testing.assert_allclose(
        rig.check_commands()[-1], robot.DEFAULT_JOINT_POS, atol=1e-12
    )  # STANDBY holds default

    # a reference arrives -> TRACKING (enabled from the start by auto_enable)
    rig.modalities = {"robot", "human", "ee"}
    rig.wait_state("TRACKING", 30.0)
    ros_graph.spin_until(lambda: rig.clock is not None and rig.status[-1].ticks > 0, 5.0)
    t_track = rig.clock
    ros_graph.spin_until(
        lambda: rig.clock >= t_track + 1.0, 30.0
    )  # past the STANDBY -> TRACKING blend

    # switch modality while tracking: the artifact's modalities differ by 1.0 action (0.55 rad),
    # the command must cross-fade rather than jump
    n0 = len(rig.commands)
    res = rig.call(rig.cli_modality, rig.SetModality.Request(modality="ee"))
    assert res.success, res.message
    t_switch = rig.clock
    ros_graph.spin_until(lambda: rig.clock >= t_switch + 1.5, 30.0)
    rig.wait_commands_through(t_switch + 1.5)
    assert rig.status[-1].modality == "ee" and rig.status[-1].state == "TRACKING"
    P = rig.check_commands(n0 - 1)
    assert len(P) > 50
    assert np.abs(np.diff(P, axis=0)).max() < 0.1
    # ... yet the command did move by the modality difference
    assert np.abs(P[-1] - P[0]).max() > 0.3

    # E-stop service -> DAMPING
    res = rig.call(rig.cli_estop, rig.SetBool.Request(data=True))
    assert res.success
    rig.wait_state("DAMPING", 10.0)


def test_estop_survives_a_restart_of_the_node(ros_graph, start_node, artifact_path, tmp_path):
    """With estop_latch_file, an E-stop given to one node process holds in the next one until released."""
    latch = tmp_path / "estop.json"
    rig = Rig(ros_graph)
    params = {
        "policy": str(artifact_path),
        "ramp_duration": 0.2,
        "auto_enable": True,
        "estop_latch_file": str(latch),
        "state_timeout": 1.0,
    }
    first = start_node(PKG, EXE, node_name="policy_node", parameters=params)
    rig.wait_state("STANDBY", 60.0)
    assert rig.call(rig.cli_estop, rig.SetBool.Request(data=True)).success
    rig.wait_state("DAMPING", 10.0)
    assert latch.is_file()
    first.proc.kill()  # kill -9: no chance to clean up
    first.proc.wait(10)
    rig.status.clear()
    start_node(PKG, EXE, node_name="policy_node", parameters=params, log_dir=tmp_path / "restarted")
    rig.wait_state("DAMPING", 60.0, seen=True)
    assert all(s.state == "DAMPING" for s in rig.status), [s.state for s in rig.status][:5]
    # (the clients find the new node's services anew: generous timeouts on a loaded machine)
    res = rig.call(rig.cli_enable, rig.Trigger.Request(), timeout=60.0)
    assert not res.success and "E-stop" in res.message
    assert rig.call(rig.cli_estop, rig.SetBool.Request(data=False), timeout=60.0).success
    assert not latch.exists()


def test_lockstep_holds_ticks_for_a_lagging_reference(ros_graph, start_node, artifact_path):
    """lockstep_reference_wait, wired: a reference that falls behind the lockstep clock holds the loop
    (no command, so the sim waits) instead of sending the policy to STANDBY; the reference releases the
    held tick, and without one the wall-clock wait does (then STANDBY once it is stale). Which ticks
    hold, and for how long, is tested with a driven clock (test_tick_scheduler)."""
    import re

    rosutil.require_workspace(("m3imic_msgs", "m3imic_controller", "m3imic_sim"))
    rig = Rig(ros_graph, sim_time=True)
    start_node(
        PKG,
        EXE,
        parameters={
            "policy": str(artifact_path),
            "modality": "robot",
            "ramp_duration": 0.2,
            "blend_duration": 0.0,
            "use_sim_time": True,
            "auto_enable": True,
            "lockstep_reference_wait": 1.0,
            "reference_timeout": 0.06,
        },
    )
    start_node(
        "m3imic_sim",
        "sim_node",
        parameters={
            "clock_mode": "lockstep",
            "hold_base": True,
            "publish_ground_truth": False,
            "lockstep_idle_timeout": 30.0,
        },
    )
    rig.wait_state("STANDBY", 90.0)
    rig.modalities = {"robot"}
    rig.wait_state("TRACKING", 30.0)
    ros_graph.spin_until(lambda: rig.clock is not None, 5.0)

    # the reference stream stops (its node lags): the loop holds, the policy stays TRACKING
    rig.modalities = set()
    t_stop = rig.clock
    ros_graph.spin_for(1.0)
    assert rig.clock - t_stop <= 0.1, (
        f"the clock ran on {rig.clock - t_stop:.2f} s without references"
    )
    assert rig.status[-1].state == "TRACKING", rig.status[-1].message
    assert "held for a lagging reference" in rig.status[-1].message
    # the reference catches up: the held tick runs, the loop goes on, still TRACKING
    rig.modalities = {"robot"}
    rig._publish_refs(rig.clock)
    t_resume = rig.clock
    assert ros_graph.spin_until(lambda: rig.clock >= t_resume + 0.5, 30.0), (
        "the loop did not resume"
    )
    assert rig.status[-1].state == "TRACKING"
    rig.check_commands()

    # a reference that never comes back: the held ticks run out on the wall-clock wait, then the
    # staleness rule -> STANDBY
    rig.modalities = set()
    rig.wait_state("STANDBY", 30.0)
    ran_out = re.search(r"(\d+) ran out", rig.status[-1].message)
    assert ran_out and int(ran_out.group(1)) >= 1, rig.status[-1].message
    n = len(rig.commands)
    assert ros_graph.spin_until(lambda: len(rig.commands) >= n + 20, 10.0), (
        "STANDBY on a stale reference still holds"
    )
