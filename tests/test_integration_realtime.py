"""The stack on the real-time sim: per modality as the demo runs it, and the live teleop start.

``make demo ARGS="--realtime"`` starts the sim paced to the wall clock. The sim stands paused at
the clip's first frame while the nodes start; a paused realtime sim repeats its state and
``/clock`` (unchanged) so that nodes on sim time see the paused instant — without that the
reference node waited for a clock that never came and the start gate timed out. Here each
modality tracks 2 s of the built-in walk free-standing, in real time.

The teleop test runs :class:`m3imic_bringup.teleop.TeleopRun`: gantry, STANDBY, a live rig
stream (stamped now, wall clock) through ``mocap_ee_node``, enable, TRACKING, the gantry lowered,
then 3 s on the free base: the robot must not fall, and the latency must show on the status.
"""

from __future__ import annotations

import pytest
import rosutil

rosutil.require_workspace(
    ("m3imic_msgs", "m3imic_sim", "m3imic_reference", "m3imic_controller", "m3imic_bringup")
)

from m3imic_bringup.clips import ReferenceClip  # noqa: E402
from m3imic_bringup.stack import StackConfig, StackRun  # noqa: E402
from m3imic_bringup.teleop import TeleopConfig  # noqa: E402

SECONDS = 2.0
# real time on a loaded 2-core machine: missed periods hold the last command, so the bound is
# looser than lockstep's 70 mm
MAX_MPKPE_MM = 90.0


@pytest.mark.parametrize("modality", ["robot", "human", "ee"])
def test_stack_tracks_in_real_time(modality, ros_graph, start_node, tmp_path):
    cfg = StackConfig(modality=modality, seconds=SECONDS, clock_mode="realtime", workdir=tmp_path)
    run = StackRun(cfg, start_node, ros_graph.context, clip=ReferenceClip.load())
    try:
        run.start(startup_timeout=240.0)
        assert run.run_to_end(timeout=120.0), (
            f"only {len(run.recorder.frames)} of {run.recorder.last_frame} frames"
        )
        res = run.result()
    finally:
        run.close()
    rosutil.assert_tracked_in_real_time(res, MAX_MPKPE_MM)


@rosutil.RERUN_ON_ROBOT_PATH_STALL
@pytest.mark.parametrize("live_mode", ["hold", "delay"])
def test_teleop_starts_on_the_gantry_and_stands_after_release(
    live_mode, ros_graph, start_node, tmp_path
):
    cfg = TeleopConfig(seconds=3.0, live_mode=live_mode, lead_in=30.0, ramp_duration=1.0)
    res = rosutil.run_teleop(cfg, start_node, ros_graph.context)
    rosutil.assert_teleop_latency(res, live_mode)
