"""The robot's own message path: reference -> policy -> g1_bridge_node -> sim_node interface:=lowlevel.

``sim_node interface:=lowlevel`` speaks what a real G1 speaks (``/lowcmd`` in, CRC checked and applied
per motor; ``/lowstate`` out); ``g1_bridge_node`` turns ``/joint_command`` into sealed LowCmds and
LowState into ``/joint_states`` + ``/imu``. In lockstep the bridge sends one LowCmd per command
(``command_rate:=0``) and relays ``/clock`` after each state (``clock_relay``), so a run is as
deterministic as the direct path.

* start-up: nothing reaches the robot before the operator's ``/bridge/enable``, which is refused
  until the robot's state has arrived; after it, a command goes through sealed and the sim obeys;
* tracking: the built-in walk, 2 s, each modality, free-standing, once directly and once through the
  bridge; the bridge run must pass the direct-path checks and stay within ``docs/parity.md``'s
  tolerance of the direct run (E_mpkpe within 10 %, the same success). 2 s, not parity's 4 s: two
  stack runs in one test on a 2-core CI machine.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
import rosutil

rosutil.require_workspace(rosutil.BRIDGE_STACK_PACKAGES)

from m3imic_bringup.clips import ReferenceClip  # noqa: E402
from m3imic_bringup.stack import StackConfig, StackRun  # noqa: E402
from m3imic_core import g1_lowlevel as ll  # noqa: E402
from m3imic_core import robot  # noqa: E402

SECONDS = 2.0
PARITY_TOLERANCE = 0.10  # docs/parity.md: E_mpkpe within 10 % and the same success


def _hold_command():
    from m3imic_msgs.msg import JointCommand

    m = JointCommand(joint_names=list(robot.JOINT_NAMES))
    m.position = robot.DEFAULT_JOINT_POS.tolist()
    m.velocity = [0.0] * 29
    m.effort = [0.0] * 29
    m.kp, m.kd = robot.KP.tolist(), robot.KD.tolist()
    return m


def test_bridge_sends_nothing_until_enabled(ros_graph, start_node):
    from std_srvs.srv import SetBool

    from m3imic_msgs.msg import JointCommand, SimStatus
    from unitree_hg.msg import LowCmd

    sim = start_node(
        "m3imic_sim",
        "sim_node",
        parameters={"clock_mode": "lockstep", "interface": "lowlevel", "hold_base": True},
    )
    bridge = start_node(
        "m3imic_bridge", "g1_bridge_node", parameters={"command_rate": 0.0, "clock_relay": True}
    )
    node = ros_graph.node("bridge_startup_test")
    lowcmds = []
    node.create_subscription(LowCmd, "/lowcmd", lowcmds.append, 10)
    statuses = []
    node.create_subscription(SimStatus, "/sim/status", statuses.append, 10)
    pub = node.create_publisher(JointCommand, "/joint_command", 10)
    cli = node.create_client(SetBool, "/bridge/enable")
    assert ros_graph.spin_until(lambda: pub.get_subscription_count() > 0, 60), bridge.log_text()
    assert ros_graph.spin_until(lambda: len(statuses) > 0, 60), sim.log_text()

    for _ in range(5):  # commands before the enable: the bridge forwards none of them
        pub.publish(_hold_command())
        ros_graph.spin_until(lambda: False, 0.2)
    assert lowcmds == [], "the bridge sent a LowCmd before the operator's enable"
    assert statuses[-1].commands_received == 0 and statuses[-1].mode == "DAMPING"

    res = ros_graph.call(cli, SetBool.Request(data=True), timeout=30)
    assert res.success, res.message  # the sim published its state: the enable is accepted
    pub.publish(_hold_command())
    assert ros_graph.spin_until(lambda: len(lowcmds) >= 1, 20), bridge.log_text()
    rec = ll.lowcmd_from_msg(lowcmds[-1])
    assert ll.crc_ok(rec)
    np.testing.assert_allclose(rec["motor_cmd"]["kp"][:29], robot.KP, rtol=1e-6)
    n0 = len(statuses)
    assert ros_graph.spin_until(
        lambda: (
            len(statuses) > n0 and statuses[-1].mode == "PD" and statuses[-1].commands_rejected == 0
        ),
        20,
    ), (statuses[-1] if statuses else None, sim.log_text())
    assert sim.alive() and bridge.alive()


@pytest.fixture(scope="module")
def clip():
    return ReferenceClip.load()


def _run(ros_graph, start_node, clip, workdir, bridge: bool, modality: str) -> dict:
    cfg = StackConfig(modality=modality, seconds=SECONDS, workdir=workdir, bridge=bridge)
    run = StackRun(cfg, start_node, ros_graph.context, clip=clip)
    try:
        run.start(startup_timeout=240.0)
        assert run.run_to_end(timeout=240.0), (
            f"only {len(run.recorder.frames)} of {run.recorder.last_frame} frames"
        )
        return run.result()
    finally:
        run.close()


@pytest.mark.parametrize("modality", ["robot", "human", "ee"])
def test_bridge_path_tracks_like_the_direct_path(ros_graph, start_node, clip, tmp_path, modality):
    t0 = time.monotonic()
    direct = _run(ros_graph, start_node, clip, tmp_path / "direct", False, modality)
    t1 = time.monotonic()
    via = _run(ros_graph, start_node, clip, tmp_path / "bridge", True, modality)
    print(
        f"direct: E_mpkpe {direct['mpkpe_mm']:.1f} mm ({t1 - t0:.0f} s); bridge: "
        f"{via['mpkpe_mm']:.1f} mm ({time.monotonic() - t1:.0f} s)"
    )
    for res in (direct, via):
        assert res["frames"] == int(SECONDS * 50) and res["missing_frames"] == 0
        assert not res["sim_fallen"] and res["nonfinite_commands"] == 0
        assert res["tracking_fraction"] >= 0.99, res["untracked_frames"]
        assert "DAMPING" not in res["policy_states"], res["policy_states"]
    assert via["success"] == direct["success"], (via["failure_reasons"], direct["failure_reasons"])
    rel = abs(via["mpkpe_mm"] - direct["mpkpe_mm"]) / direct["mpkpe_mm"]
    assert rel <= PARITY_TOLERANCE, (via["mpkpe_mm"], direct["mpkpe_mm"])
