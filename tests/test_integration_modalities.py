"""The whole stack per modality: sim node + reference node + policy node as processes, in lockstep.

Each test starts the three installed executables (the ``start_node`` fixture of the
repository's ``conftest.py``: their own ROS domain, localhost only) through
``m3imic_bringup.stack.StackRun`` — the runner of ``make demo`` — resets the
robot to the first frame of the built-in registry walk clip, tracks 2 s of
it with the shipped policy (``m3imic_core/policies/default.safetensors``) and scores
the run from the sim's ground truth with ``m3imic_core.tracking_metrics``,
the training evaluation's definitions.

The robot stands free (no gantry): the test fails if it falls within the 2 s,
if a command is non-finite or a frame is missing, if the policy does not track
from the first command after the start gate on every frame, or if the
root-relative body error exceeds a bound. With the shipped policy (the
weighted mean of loco_v7 8440…8530 and a tenth of loco_v6 6560…6576) the
free-standing runs measured 57.3 / 56.7 / 57.9 mm (robot / human / ee;
loco_v6 6460: 55.1 / 56.0 / 55.8; 6170: 56.3 / 55.7 / 56.5; 6040: 58.2 / 57.5 / 57.9; 5180: 53.1 / 55.8 / 54.6; 4295: 57.7 / 56.4 / 58.1; 3762: 51.9 / 51.1 / 50.7, the
same to the last digit in three repeats beside a training run); the bound,
70 mm, leaves room for a busier machine, where a late reference window can
change a tick (``docs/parity.md``: up to 9 % apart from the training env
under load). Until 2026-12-13 these tests held the pelvis on
the sim's gantry (``hold_base``) because the shipped snapshot could not balance
(iteration 825 fell after ~1.4 s); the fault test still does, for its 60 s.
"""

from __future__ import annotations

import pytest
import rosutil

rosutil.require_workspace(
    ("m3imic_msgs", "m3imic_sim", "m3imic_reference", "m3imic_controller", "m3imic_bringup")
)

from m3imic_bringup.clips import ReferenceClip  # noqa: E402
from m3imic_bringup.stack import StackConfig, StackRun  # noqa: E402

SECONDS = 2.0
HOLD_BASE = False  # free-standing: the robot must balance and walk, not hang on the gantry
MAX_MPKPE_MM = {"robot": 70.0, "human": 70.0, "ee": 70.0}


@pytest.fixture(scope="module")
def clip():
    return ReferenceClip.load()  # registry default: no shared data needed


@pytest.mark.parametrize("modality", ["robot", "human", "ee"])
def test_stack_tracks_the_builtin_clip(modality, clip, ros_graph, start_node, tmp_path):
    cfg = StackConfig(modality=modality, seconds=SECONDS, hold_base=HOLD_BASE, workdir=tmp_path)
    run = StackRun(cfg, start_node, ros_graph.context, clip=clip)
    try:
        run.start(startup_timeout=240.0)
        assert run.run_to_end(timeout=240.0), (
            f"only {len(run.recorder.frames)} of {run.recorder.last_frame} frames"
        )
        res = run.result()
    finally:
        run.close()
    assert res["frames"] == run.recorder.last_frame == int(SECONDS * 50)
    assert res["missing_frames"] == 0
    assert not res["sim_fallen"], res
    assert res["nonfinite_commands"] == 0
    # one command per period, usually the first one (clip frame 0) included: the policy node commands the
    # paused instant once it has the robot state and the window, and the sim applies that command in the
    # first period after the resume (before 2026-12-13 that period was always an idle advance in DAMPING).
    # The policy waits for a matched /joint_command subscriber before sending it, but that may be the sim
    # alone; the start gate also waits for the monitor's reader, whose log these counts come from, to be
    # matched with the policy's writer (before that, ~1 run in 10 counted frame 0 — once frames 0 and 1 —
    # as not commanded while the run itself was bit-identical) — and were the sim the one to miss it,
    # frame 0 would be its idle advance, as before. One more idle advance is allowed for a loop stalled a
    # whole second on a loaded machine.
    assert res["commands"] >= res["frames"] - 2, (res["commands"], res["frames"])
    assert "TRACKING" in res["policy_states"] and "DAMPING" not in res["policy_states"], res[
        "policy_states"
    ]
    # The start gate (StackRun.start): the sim resumes only once the policy holds the reference window for
    # the paused instant, and every tick after waits for the window of its own period
    # (lockstep_reference_wait), and the policy's first tick waits for the first window
    # (lockstep_first_window_wait), so the policy commands TRACKING from the first frame (its command for
    # the paused instant; before the first-window hold it was sometimes STANDBY, and the run started a
    # period late) and on every frame after, whatever the load: a late reference holds the loop instead of
    # costing frames.
    # The monitor can still miss that one command: the policy sends it as soon as the sim's reader has
    # matched, and a monitor reader matched later never gets it (volatile) — frame 0 is then "none" (seen
    # once in CI). A STANDBY command at frame 0 is the failure this checks: the run started a period late.
    frame0 = dict(res["untracked_frames"]).get(0)  # None: frame 0 was TRACKING
    why = (
        res["first_tracking_frame"],
        res["policy_states"],
        res["untracked_frames"][:5],
        res["commands_lost"],
    )
    assert frame0 in (None, "none"), why
    assert res["first_tracking_frame"] == (0 if frame0 is None else 1), why
    assert res["tracking_fraction"] >= 0.99, (
        res["tracking_fraction"],
        res["reference_lag_max_s"],
        res["untracked_frames"],
        res["commands"],
        res["commands_lost"],
    )
    assert res["success"], f"{res['failure_reasons']} at {res['failure_time_s']} s"
    assert res["mpkpe_mm"] < MAX_MPKPE_MM[modality], f"E_mpkpe {res['mpkpe_mm']:.1f} mm"
    assert res["mpjae_rad"] < 0.35
