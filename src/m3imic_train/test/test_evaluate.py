"""m3imic-eval: the shipped policy on real clips, overall and per clip."""

from __future__ import annotations

import dataclasses
import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from training_fixtures import make_tiny_dataset

from m3imic_core import artifact
from m3imic_train import evaluate


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return make_tiny_dataset(tmp_path_factory.mktemp("ds"), frames=150)


def test_eval_writes_overall_and_per_clip_results(tiny, tmp_path, capsys):
    out = tmp_path / "eval"
    rc = evaluate.main(
        [
            str(artifact.default_artifact_path()),
            "--dataset",
            str(tiny),
            "--splits",
            "train,test",
            "--modalities",
            "robot,ee",
            "--num-envs",
            "6",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    err = capsys.readouterr().err  # a progress bar per split and modality
    for row in ("train/robot (1 clips)", "train/ee", "test/robot", "test/ee"):
        assert row in err
    assert "running=" in err and "step" in err
    res = json.loads((out / "eval.json").read_text())
    for split, clip in (("train", "tiny_0"), ("test", "tiny_1")):
        per = res["splits"][split]
        for mod in ("robot", "ee"):
            overall, by_clip = per[mod], per["per_clip"][mod]
            # one clip per split here: its row is the whole split, to the episode
            assert list(by_clip) == [clip]
            assert by_clip[clip]["episodes"] == overall["episodes"] == 6
            assert by_clip[clip]["success_pct"] == pytest.approx(overall["success_pct"])
            assert by_clip[clip]["vel_mps"] == pytest.approx(overall["vel_mps"])
            # the clips are a walk and a jog: the reference moves, and so does the robot
            assert overall["ref_speed_mps"] > 0.3 and overall["speed_mps"] > 0.1
            # the shipped policy follows a walk it was trained on: it does not fall in 3 s from rest
            if clip == "tiny_0":
                assert overall["success_pct"] == 100.0 and overall["mpkpe_mm"] < 90.0
    md = (out / "eval.md").read_text()
    assert "6 starts per row, even (seed 1), success: strict" in md
    assert "### train: per clip" in md and "| tiny_0 | 6 |" in md and "success ee (%)" in md
    assert "### per category" in md and "| train | other | π^e (end-effector) | 6 |" in md
    # the walk moves the reference's pelvis: the robot's travel is measured against it, in the world frame
    walk = res["splits"]["train"]["robot"]
    assert walk["drift_m"] >= 0.0 and 0.0 < walk["travel_ratio"] < 2.0
    assert (out / "error.png").stat().st_size > 0


def test_per_clip_splits_episodes_by_their_clip():
    import numpy as np

    m = evaluate.EpisodeMetrics(
        success=np.array([True, False, True, True]),
        mpkpe_mm=np.array([10.0, 30.0, 20.0, 40.0]),
        mpjae_rad=np.zeros(4),
        vel_mps=np.array([0.1, 0.5, 0.2, 0.2]),
        speed_mps=np.array([0.3, 0.1, 0.0, 0.5]),
        ref_speed_mps=np.array([0.4, 0.4, 0.1, 0.6]),
        length_s=np.ones(4),
        error_curve_mm=np.zeros(3),
        clip=np.array([1, 1, 0, 2]),
        failure=np.array([-1, 4, -1, -1]),
        drift_m=np.array([0.1, 0.3, 0.0, 2.0]),
        travel=np.array([1.0, 0.5, np.nan, np.nan]),
        end_effector=np.full(4, -1),
        failure_at_s=np.array([np.nan, 1.5, np.nan, np.nan]),
    )
    per = m.per_clip(["a", "b", "c", "never_started"])
    assert list(per) == ["a", "b", "c"]
    assert per["b"].pop("failures") == {"orientation_45": 1}
    assert per["b"].pop("end_effector_failures") == {}
    assert per["b"] == pytest.approx(
        {
            "episodes": 2,
            "success_pct": 50.0,
            "mpkpe_mm": 20.0,
            "mpjae_rad": 0.0,
            "vel_mps": 0.3,
            "speed_mps": 0.2,
            "ref_speed_mps": 0.4,
            "episode_s": 1.0,
            "drift_m": 0.2,
            "travel_ratio": 0.75,
        }
    )
    assert np.isnan(per["a"]["travel_ratio"])  # its reference does not travel: no ratio
    assert m.summary()["episodes"] == 4 and m.summary()["success_pct"] == 75.0
    assert per["a"]["success_pct"] == 100.0 and per["c"]["mpkpe_mm"] == 40.0
    assert per["a"]["failures"] == {} and m.summary()["failures"] == {"orientation_45": 1}


def test_hot_spots_are_clip_moments_where_several_episodes_fail():
    """Three or more failures of one clip, each within 0.1 s of the one before, make a hot spot; a
    clip's scattered failures and another clip's pair do not; reasons count the end effector."""
    ee = evaluate.END_EFFECTOR_FAILURES.index("left_ankle low")
    fails = evaluate.FAILURE_REASONS.index("end_effector_height")
    orient = evaluate.FAILURE_REASONS.index("orientation_45")
    at = np.array([9.70, 9.72, 9.80, 9.95, 3.0, 9.72, 9.72, np.nan, np.nan])
    m = evaluate.EpisodeMetrics(
        success=np.isnan(at),
        mpkpe_mm=np.zeros(9),
        mpjae_rad=np.zeros(9),
        vel_mps=np.zeros(9),
        speed_mps=np.zeros(9),
        ref_speed_mps=np.zeros(9),
        length_s=np.ones(9),
        error_curve_mm=np.zeros(1),
        clip=np.array([0, 0, 0, 0, 0, 1, 1, 0, 1]),
        failure=np.array([fails, fails, orient, fails, fails, fails, fails, -1, -1]),
        drift_m=np.zeros(9),
        travel=np.full(9, np.nan),
        end_effector=np.array([ee, ee, -1, ee, ee, ee, ee, -1, -1]),
        failure_at_s=at,
    )
    spots = evaluate.hot_spots(m, ["woah", "modern"])
    assert spots == [
        {
            "clip": "woah",
            "at_s": 9.72,
            "from_s": 9.7,
            "to_s": 9.8,
            "episodes": 3,
            "reasons": {"left_ankle low": 2, "orientation_45": 1},
        }
    ]
    assert evaluate.hot_spots(m, ["woah", "modern"], min_episodes=2)[1]["clip"] == "modern"
    table = evaluate.hot_spot_table(
        {
            "splits": {
                "train": {
                    "clips": 2,
                    "robot": {"episodes": 9, "success_pct": 100 * 2 / 9},
                    "hot_spots": {"robot": spots},
                }
            }
        }
    )
    assert "3 of 7 failed episodes (43 %) end at 1 moments" in table
    assert "4.5 episodes per clip: too few" in table  # 9 episodes over 2 clips
    assert "| woah | 9.72 | 9.70 – 9.80 | 3 | left_ankle low 2, orientation_45 1 | nan |" in table


def test_hot_spots_carry_the_reference_speed_just_before_them():
    """The reference's fastest foot or wrist over the 0.3 s up to a spot: a left foot lifted at
    1 m/s from 0.8 to 1.2 s of the second clip, nothing moving elsewhere."""
    from m3imic_core import robot

    body_pos = torch.zeros(200, len(robot.TRACKED_BODIES), 3)
    foot = robot.TRACKED_BODIES.index("left_ankle_roll_link")
    body_pos[140:161, foot, 2] = torch.arange(21) / robot.MOTION_FPS  # frames 40-60 of clip 1
    body_pos[161:200, foot, 2] = 20 / robot.MOTION_FPS
    lib = SimpleNamespace(
        body_pos_w=body_pos,
        clip_names=["still", "lift"],
        clip_start=torch.tensor([0, 100]),
        clip_len=torch.tensor([100, 100]),
    )
    spots = [
        {"clip": "lift", "at_s": 1.2},
        {"clip": "lift", "at_s": 0.5},
        {"clip": "still", "at_s": 1.2},
    ]
    speeds = [h["ref_ee_vz_mps"] for h in evaluate.with_reference_speed(spots, lib)]
    assert speeds == pytest.approx([1.0, 0.0, 0.0])


def _episodes_at_the_action_limit(lib, cfg, end_at_violation=False):
    """Six episodes of a policy that throws every joint to its action limit, and each one's steps to
    its clip's end."""
    from m3imic_core import robot
    from m3imic_train.env import M3imicEnv

    env = M3imicEnv(cfg, lib)
    try:
        env.reset_at_segments(evaluate.even_segments(lib.num_segments, 6, seed=1))
        steps_to_clip_end = (env.motions.clip_len[env.clip] - 1 - env.t).numpy()
        limit = torch.full((6, robot.NUM_JOINTS), robot.ACTION_CLIP)
        m = evaluate.run_episodes(
            env, lambda ref, proprio, mod: limit, "robot", end_at_violation=end_at_violation
        )
    finally:
        env.close()
    return m, steps_to_clip_end, env.dt


def test_failed_episodes_say_why(tiny):
    """A policy that throws every joint to its action limit falls: each failed episode names its first
    reason, each successful one none, and the counts add up to the failures."""

    from m3imic_core import robot
    from m3imic_train import terms
    from m3imic_train.env_config import EnvConfig
    from m3imic_train.motion_library import MotionLibrary

    lib = MotionLibrary.from_folder(tiny, split=None)
    cfg = EnvConfig().evaluation()
    cfg.num_envs, cfg.seed = 6, 1
    m, _, _ = _episodes_at_the_action_limit(lib, cfg)
    assert not m.success.any()
    assert ((m.failure >= 0) == ~m.success).all()
    assert np.isfinite(m.failure_at_s).all()  # each failure has its clip time
    counts = m.summary()["failures"]
    assert sum(counts.values()) == 6 and set(counts) <= set(evaluate.FAILURE_REASONS)
    assert set(counts) & {
        "anchor_height",
        "orientation",
        "end_effector_height",
    }  # it fell: a training termination
    # each end-effector failure names the end effector furthest off, and the side
    ee = m.summary()["end_effector_failures"]
    assert sum(ee.values()) == counts.get("end_effector_height", 0)
    assert set(ee) <= set(evaluate.END_EFFECTOR_FAILURES)

    # the paper's criterion alone: no training terminations, the episode ends at the first 45 deg violation
    cfg.terminations = terms.TerminationConfig(
        anchor_height=math.inf, gravity_z=math.inf, end_effector_height=math.inf
    )
    p, steps_to_clip_end, dt = _episodes_at_the_action_limit(lib, cfg, end_at_violation=True)
    assert not p.success.any() and p.summary()["failures"] == {"orientation_45": 6}
    assert (
        p.length_s / dt < steps_to_clip_end
    ).all()  # ended at the violation, not at the clip's end
    # the failure's clip time is the start's plus the episode's steps (the first failure ends it)
    start_frames = lib.clip_len.numpy()[p.clip] - 1 - steps_to_clip_end
    frames = np.rint(p.failure_at_s * robot.MOTION_FPS)
    assert np.abs(frames - (start_frames + p.length_s / dt)).max() <= 1


def test_paper_success_option_is_recorded_and_checked(tiny, tmp_path):
    out = tmp_path / "eval"
    assert (
        evaluate.main(
            [
                str(artifact.default_artifact_path()),
                "--dataset",
                str(tiny),
                "--splits",
                "train",
                "--modalities",
                "robot",
                "--num-envs",
                "2",
                "--success",
                "paper",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert json.loads((out / "eval.json").read_text())["success"] == "paper"
    assert "success: paper" in (out / "eval.md").read_text()
    with pytest.raises(ValueError, match="success must be one of"):
        evaluate.evaluate(
            artifact.default_artifact_path(), tiny, ["train"], ["robot"], success="lenient"
        )


def test_even_segments_spread_starts_over_every_segment():
    import numpy as np

    # more starts than segments: every segment gets its share, to within one
    seg = evaluate.even_segments(14, 64, seed=2).numpy()
    counts = np.bincount(seg, minlength=14)
    assert counts.min() >= 4 and counts.max() <= 5 and counts.sum() == 64
    # fewer starts than segments: evenly spaced, in range, and the seed moves the offset
    a, b = (
        evaluate.even_segments(100, 8, seed=1).numpy(),
        evaluate.even_segments(100, 8, seed=3).numpy(),
    )
    assert a.min() >= 0 and a.max() < 100 and set(np.diff(a)) <= {12, 13}
    assert not np.array_equal(a, b)


def test_even_starts_put_episodes_on_every_clip_in_proportion(tiny):
    from m3imic_train.env import M3imicEnv
    from m3imic_train.env_config import EnvConfig
    from m3imic_train.motion_library import MotionLibrary

    lib = MotionLibrary.from_folder(tiny, split=None)
    cfg = EnvConfig().evaluation()
    cfg.num_envs, cfg.seed = 6, 1
    env = M3imicEnv(cfg, lib)
    try:
        seg = evaluate.even_segments(lib.num_segments, 6, seed=1)
        env.reset_at_segments(seg)
        assert env.segment.tolist() == seg.tolist()
        # two 3 s clips: three episodes each, each starting inside its segment
        assert sorted(env.clip.tolist()) == [0, 0, 0, 1, 1, 1]
        start = lib.seg_start[seg]
        assert ((env.t >= start) & (env.t < start + lib.seg_len[seg])).all()
        with pytest.raises(ValueError, match="need 6 segment ids"):
            env.reset_at_segments(seg[:5])
        with pytest.raises(ValueError, match="segment ids must lie in"):
            env.reset_at_segments(seg + lib.num_segments)
    finally:
        env.close()


def test_categories_come_from_the_clip_ids():
    assert evaluate.category_of("amp_WalkandRun_walk1") == "locomotion (registry)"
    assert evaluate.category_of("g1moves_dance_d01") == "dance (G1-moves)"
    assert evaluate.category_of("g1moves_karate_k3") == "karate (G1-moves)"
    assert evaluate.category_of("bandai_walk_normal_001") == "human capture (Bandai BVH)"
    assert evaluate.category_of("my_own_clip") == "other"


class _StandStillEnv:
    """Two environments whose robots stand at the origin while the reference pelvis walks at 1 m/s
    along x (env 0) or stands too (env 1); the episode times out after 100 steps."""

    num_envs, dt, max_episode_length = 2, 0.02, 100

    def __init__(self):
        from m3imic_train import terms

        self.clip, self.k, self._terms = torch.zeros(2, dtype=torch.long), 0, terms
        self.last_failures, self.last_orientation_violation = {}, torch.zeros(2, dtype=torch.bool)
        # one clip whose frame k each step tracks
        self.motions = SimpleNamespace(clip_start=torch.zeros(1, dtype=torch.long))

    def get_observations(self):
        return {"ref_robot": torch.zeros(2, 290), "proprio": torch.zeros(2, 96)}

    def step(self, action):
        self.k += 1
        self.last_frame = torch.full((2,), self.k)
        pos = torch.zeros(2, 14, 3)
        ref = pos.clone()
        ref[0, :, 0] = self.k * self.dt  # 1 m/s
        quat = torch.tensor([1.0, 0, 0, 0]).expand(2, 14, 4)
        z3, q = torch.zeros(2, 14, 3), torch.zeros(2, 29)
        self.last_tracking_state = self._terms.TrackingState(
            pos, quat, z3, z3, q, q, ref, quat, z3, z3, q, q, q, torch.zeros(2, 12, 3)
        ).reanchor()
        done = torch.full((2,), self.k >= self.max_episode_length)
        return self.get_observations(), torch.zeros(2), done, {"time_outs": done}

    def _mpkpe(self, s):
        return torch.zeros(2)


def test_drift_and_travel_see_a_robot_left_behind():
    """The paper's metrics are root-relative (a re-anchored reference): a robot that stays where it is
    while its reference walks 2 m scores perfectly on them; drift and travel do not."""
    m = evaluate.run_episodes(
        _StandStillEnv(), lambda ref, proprio, mod: torch.zeros(2, 29), "robot"
    )
    assert m.success.all() and (m.mpkpe_mm == 0).all()
    np.testing.assert_allclose(m.drift_m, [2.0, 0.0], atol=1e-5)  # 100 steps of 0.02 m
    assert m.travel[0] == pytest.approx(0.0) and np.isnan(
        m.travel[1]
    )  # env 1's reference does not travel


class _DroppedWristEnv(_StandStillEnv):
    """As :class:`_StandStillEnv`, but at step 3 env 0's left wrist is 0.4 m below the reference's
    and env 1's right ankle 0.3 m above it, and both end by the end-effector termination."""

    def step(self, action):
        obs, rew, done, extras = super().step(action)
        if self.k == 3:
            from m3imic_core import robot

            s = self.last_tracking_state
            body_pos = s.body_pos.clone()
            wrist = robot.TRACKED_BODIES.index("left_wrist_yaw_link")
            ankle = robot.TRACKED_BODIES.index("right_ankle_roll_link")
            body_pos[0, wrist, 2] -= 0.4
            body_pos[1, ankle, 2] += 0.3
            self.last_tracking_state = dataclasses.replace(s, body_pos=body_pos)
            self.last_failures = {"end_effector_height": torch.ones(2, dtype=torch.bool)}
            done = torch.ones(2, dtype=torch.bool)
            extras = {"time_outs": torch.zeros(2, dtype=torch.bool)}
        return obs, rew, done, extras


def test_end_effector_failures_name_the_body_and_side():
    m = evaluate.run_episodes(
        _DroppedWristEnv(), lambda ref, proprio, mod: torch.zeros(2, 29), "robot"
    )
    assert not m.success.any()
    names = [evaluate.END_EFFECTOR_FAILURES[i] for i in m.end_effector]
    assert names == ["left_wrist low", "right_ankle high"]
    assert m.failure_at_s.tolist() == [3 / 50, 3 / 50]  # the frame of step 3
    summary = m.summary()
    assert summary["failures"] == {"end_effector_height": 2}
    assert summary["end_effector_failures"] == {"right_ankle high": 1, "left_wrist low": 1}
    assert evaluate._failures(summary) == (
        "end_effector_height 2 (right_ankle high 1, left_wrist low 1)"
    )


def test_from_still_starts_every_episode_in_the_reference_pose_at_zero_velocity(tiny, tmp_path):
    out = tmp_path / "eval"
    args = [str(artifact.default_artifact_path()), "--dataset", str(tiny), "--splits", "train"]
    args += ["--modalities", "robot", "--num-envs", "4", "--quiet", "--out", str(out)]
    assert evaluate.main([*args, "--from-still"]) == 0
    res = json.loads((out / "eval.json").read_text())
    assert res["from_still"] is True and not res["from_rest"]
    assert (
        "4 starts per row, even (seed 1), from still, success: strict"
        in (out / "eval.md").read_text()
    )
    # a still start is slower off the mark than one at the reference's speed
    still = res["splits"]["train"]["robot"]
    assert evaluate.main(args) == 0
    moving = json.loads((out / "eval.json").read_text())["splits"]["train"]["robot"]
    assert still["travel_ratio"] < moving["travel_ratio"]
    with pytest.raises(ValueError, match="choose one start"):
        evaluate.evaluate(
            artifact.default_artifact_path(),
            tiny,
            ["train"],
            ["robot"],
            from_rest=True,
            from_still=True,
        )


def test_episode_steps_yield_until_every_first_episode_ended():
    """One yield per step with the environments still in their first episode; the dropped-wrist
    episodes end at step 3, the standing ones run to the time-out, or to ``max_steps``."""
    zero = lambda ref, proprio, mod: torch.zeros(2, 29)  # noqa: E731
    actives = list(evaluate.episode_steps(_DroppedWristEnv(), zero))
    assert len(actives) == 3 and all(a.all() for a in actives)
    assert len(list(evaluate.episode_steps(_StandStillEnv(), zero))) == 100
    assert len(list(evaluate.episode_steps(_StandStillEnv(), zero, max_steps=7))) == 7
