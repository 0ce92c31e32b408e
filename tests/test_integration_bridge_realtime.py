"""The robot's message path in real time, as on the G1: the bridge streams LowCmd at 500 Hz.

``sim_node interface:=lowlevel`` paced to the wall clock publishes LowState at its state rate and
``/clock``; ``g1_bridge_node`` (on sim time, ``command_rate`` 500 Hz, the rate of Unitree's own
low-level examples) resends the newest command sealed with its CRC, turns LowState into
``/joint_states`` + ``/imu``, and its watchdog damps the robot when the commands stop.

* tracking: the built-in walk, 2 s, free-standing, each modality, through the bridge in real time
  — the direct real-time path's checks (tests/test_integration_realtime.py);
* faults: the policy node killed (SIGKILL, the robot modality's run) — the bridge's watchdog sends
  damping LowCmds (kp = 0 on every motor) within its timeout; the E-stop (the human modality's
  run) — the policy's damping reaches every motor as kp = 0 and stays; the robot is never commanded
  a non-finite value.
* the teleop gantry start through the bridge, hold and delay mode: six real-time processes (sim,
  bridge, policy, mocap_ee_node, the rig, the test's monitor); the run is judged by
  ``/sim/status`` and ``/policy/status`` (no ground truth), which leaves the two cores a third of
  their time free.

The test's own LowCmd reader takes the bytes (``raw=True``) as the sim does: 500 rclpy message
objects a second would cost it a sixth of a core. Every process spins on rclpy's EventsExecutor
(``m3imic_ros.node_main.make_executor``): under the Python executor six processes on two cores
missed periods here and the robot fell 0.9-2.5 s into the walk.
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
MAX_MPKPE_MM = 90.0  # as the direct real-time path on a loaded 2-core machine


@pytest.mark.parametrize("modality", ["robot", "human", "ee"])
def test_bridge_path_tracks_in_real_time(modality, ros_graph, start_node, tmp_path):
    from unitree_hg.msg import LowCmd

    cfg = StackConfig(
        modality=modality, seconds=SECONDS, clock_mode="realtime", workdir=tmp_path, bridge=True
    )
    run = StackRun(cfg, start_node, ros_graph.context, clip=ReferenceClip.load())
    lowcmds: list[tuple[float, np.ndarray]] = []
    try:
        run.start(startup_timeout=240.0)
        node = run.monitor.node
        node.create_subscription(
            LowCmd,
            "/lowcmd",
            lambda data: lowcmds.append((time.monotonic(), ll.LOWCMD_CDR.decode(data))),
            50,
            raw=True,
        )
        assert run.run_to_end(timeout=120.0), (
            f"only {len(run.recorder.frames)} of {run.recorder.last_frame} frames"
        )
        rosutil.assert_tracked_in_real_time(run.result(), MAX_MPKPE_MM)

        # the bridge streams: many LowCmds per 50 Hz command, each sealed, none non-finite
        run.spin_for(1.0)
        t = np.array([s for s, _ in lowcmds])
        assert len(t) > 100, f"{len(t)} LowCmds in the last second and a half"
        rate = (len(t) - 1) / (t[-1] - t[0])
        assert rate > 100.0, f"LowCmd at {rate:.0f} Hz (command_rate 500)"
        _assert_sealed_and_finite(lowcmds[-50:])
        if modality == "robot":
            _kill_policy_expect_damping(run, lowcmds)
        elif modality == "human":
            _estop_expect_damping(run, lowcmds)
    finally:
        run.close()


def _damping(rec: np.ndarray) -> bool:
    return bool(np.all(rec["motor_cmd"]["kp"][: robot.NUM_JOINTS] == 0.0))


def _assert_sealed_and_finite(lowcmds: list[tuple[float, np.ndarray]]) -> None:
    for _, rec in lowcmds:
        assert ll.crc_ok(rec) and np.all(np.isfinite(rec["motor_cmd"]["q"][: robot.NUM_JOINTS]))


def _first_damping(run: StackRun, lowcmds: list, since: int, after_what: str) -> int:
    """Index of the first damping LowCmd from ``since`` on, spinning up to 10 s for it."""
    assert run.spin_until(lambda: any(_damping(r) for _, r in lowcmds[since:]), 10.0), (
        f"no damping LowCmd after {after_what}"
    )
    return next(i for i, (_, r) in enumerate(lowcmds[since:], since) if _damping(r))


def _estop_expect_damping(run: StackRun, lowcmds: list[tuple[float, np.ndarray]]) -> None:
    """The E-stop on the latched topic: the policy commands DAMPING, the bridge forwards kp = 0
    to every motor and keeps it so, sealed and finite."""
    from std_msgs.msg import Bool

    from m3imic_controller.qos import LATCHED  # the QoS the policy node takes the E-stop with

    pub = run.monitor.node.create_publisher(Bool, "/policy/estop", LATCHED)
    n0 = len(lowcmds)
    pub.publish(Bool(data=True))
    first = _first_damping(run, lowcmds, n0, "the E-stop")
    run.spin_for(0.5)
    after = lowcmds[first:]
    assert len(after) > 50 and all(_damping(r) for _, r in after), "damping must hold"
    _assert_sealed_and_finite(after)
    assert run.monitor.policy_status.state == "DAMPING", run.monitor.policy_status.message


def _kill_policy_expect_damping(run: StackRun, lowcmds: list[tuple[float, np.ndarray]]) -> None:
    """The policy dies: the watchdog damps within its timeout (0.1 s default) plus scheduling."""
    n0 = len(lowcmds)
    run._stopped.add("policy_node")  # killed on purpose: not an unexpected exit
    t_kill = time.monotonic()
    run.procs["policy_node"].proc.kill()

    t_damp = lowcmds[_first_damping(run, lowcmds, n0, "the policy was killed")][0]
    print(f"damping LowCmd {1000 * (t_damp - t_kill):.0f} ms after the kill")
    assert t_damp - t_kill < 2.0
    _assert_sealed_and_finite(lowcmds[n0:])


@rosutil.RERUN_ON_ROBOT_PATH_STALL
@pytest.mark.parametrize("live_mode", ["hold", "delay"])
def test_teleop_gantry_start_through_the_bridge(live_mode, ros_graph, start_node, tmp_path):
    """The real-robot start: the robot hangs damped behind the bridge, the operator enables the
    bridge, the policy ramps to STANDBY, the rig streams, enable, TRACKING, the gantry is lowered,
    and the robot stands — every command through LowCmd / LowState; the latency checks of the
    direct path's teleop test."""
    from m3imic_bringup.teleop import TeleopConfig

    cfg = TeleopConfig(
        seconds=3.0, live_mode=live_mode, lead_in=30.0, ramp_duration=1.0, bridge=True
    )
    res = rosutil.run_teleop(cfg, start_node, ros_graph.context)
    assert any("bridge enabled" in e for _, e in res["events"]), res["events"]
    rosutil.assert_teleop_latency(res, live_mode)
