"""Training environment: observation layout, reward terms, terminations, curriculum."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from training_fixtures import make_tiny_dataset

from m3imic_core import layout, robot
from m3imic_core import observations as obs
from m3imic_train import terms
from m3imic_train.curriculum import CurriculumConfig, FailureCurriculum
from m3imic_train.env import M3imicEnv
from m3imic_train.env_config import EnvConfig, ResetNoise
from m3imic_train.motion_library import DatasetError, MotionLibrary


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_tiny_dataset(tmp_path_factory.mktemp("ds"))


@pytest.fixture(scope="module")
def env(dataset):
    lib = MotionLibrary.from_folder(dataset, split=None)
    e = M3imicEnv(EnvConfig(num_envs=8, seed=3), lib)
    yield e
    e.close()


def test_observation_groups_match_the_method(env):
    o = env.get_observations()
    sizes = {k: v.shape[1] for k, v in o.items()}
    assert sizes == {
        "ref_robot": 290,
        "ref_human": 1260,
        "ref_ee": 450,
        "proprio": 96,
        "privileged": 231,
    }
    assert (
        sum(sizes[k] for k in ("ref_robot", "ref_human", "ref_ee", "proprio"))
        == layout.ACTOR_OBS_DIM
        == 2096
    )
    assert [n for n, _ in layout.PRIVILEGED_TERMS][:3] == [
        "anchor_position_error_b",
        "anchor_orientation_error_6d",
        "body_positions_b",
    ]
    assert all(torch.isfinite(v).all() for v in o.values())


def test_the_root_motion_option_appends_the_reference_root_velocity_window(dataset):
    lib = MotionLibrary.from_folder(dataset, split=None)
    cfg = EnvConfig(num_envs=4, seed=3, reference_root_motion=True, observation_noise=False)
    e = M3imicEnv(cfg, lib)
    try:
        o = e.get_observations()
        assert o["proprio"].shape == (4, layout.proprioception_dim(True)) == (4, 136)
        idx = lib.window_index(e.clip, e.t)
        anchor = robot.TRACKED_BODIES.index(robot.ANCHOR_BODY)
        want = obs.root_motion_window(
            lib.root_quat[idx], lib.body_lin_vel_w[idx, anchor], lib.body_ang_vel_w[idx, anchor]
        )
        torch.testing.assert_close(o["proprio"][:, 96:], want)
        # the reference's speed, seen by the actor: |v| of frame 0 equals the clip's pelvis speed
        torch.testing.assert_close(
            o["proprio"][:, 96:99].norm(dim=-1), lib.body_lin_vel_w[idx[:, 0], anchor].norm(dim=-1)
        )
    finally:
        e.close()


def test_the_anchor_error_option_shows_the_actor_how_far_behind_the_reference_it_is(dataset):
    lib = MotionLibrary.from_folder(dataset, split=None)
    cfg = EnvConfig(
        num_envs=4,
        seed=3,
        reference_root_motion=True,
        anchor_position_error=True,
        observation_noise=False,
    )
    cfg.reset_noise = ResetNoise.off()
    e = M3imicEnv(cfg, lib)
    try:
        o = e.get_observations()
        assert o["proprio"].shape == (4, 139)
        # reset onto the reference: no error, and the critic's first term is the same quantity
        torch.testing.assert_close(o["proprio"][:, 136:], torch.zeros(4, 3), atol=1e-4, rtol=0)
        torch.testing.assert_close(o["proprio"][:, 136:], o["privileged"][:, :3])
        for _ in range(10):  # zero actions: the reference moves on, the robot does not follow it
            o, *_ = e.step(torch.zeros(4, robot.NUM_JOINTS))
        torch.testing.assert_close(o["proprio"][:, 136:], o["privileged"][:, :3])
        assert o["proprio"][:, 136:].norm(dim=-1).max() > 0.01
        assert e.noise_scale.shape == (139,) and e.noise_scale[-3:].eq(0.25).all()
    finally:
        e.close()


def test_reference_window_is_the_clip_at_offsets(env):
    o = env.get_observations()
    e = 0
    g = env.motions.frame_index(env.clip[e : e + 1], env.t[e : e + 1])[0]
    win = o["ref_robot"][e].reshape(10, 29)
    last = int(env.motions.clip_start[env.clip[e]] + env.motions.clip_len[env.clip[e]] - 1)
    for k, off in enumerate(layout.WINDOW_OFFSETS):
        torch.testing.assert_close(win[k], env.motions.joint_pos[min(int(g) + off, last)])


def test_reset_state_is_the_reference(dataset):
    lib = MotionLibrary.from_folder(dataset, split=None)
    cfg = EnvConfig(num_envs=4).evaluation()
    e = M3imicEnv(cfg, lib)
    rb, ref = e._robot(), e._reference()
    torch.testing.assert_close(rb["body_pos"], ref["body_pos"], atol=2e-3, rtol=0)
    torch.testing.assert_close(rb["joint_pos"], ref["joint_pos"], atol=1e-5, rtol=0)
    e.close()


def _perfect_state(n=3):
    g = torch.Generator().manual_seed(0)
    pos = torch.randn(n, 14, 3, generator=g)
    quat = torch.nn.functional.normalize(torch.randn(n, 14, 4, generator=g), dim=-1)
    lin, ang = torch.randn(n, 14, 3, generator=g), torch.randn(n, 14, 3, generator=g)
    q = torch.as_tensor(robot.DEFAULT_JOINT_POS, dtype=torch.float32).expand(n, 29)
    z = torch.zeros(n, 29)
    return terms.TrackingState(
        pos,
        quat,
        lin,
        ang,
        q,
        z,
        pos.clone(),
        quat.clone(),
        lin.clone(),
        ang.clone(),
        q,
        z,
        z,
        torch.zeros(n, 12, 3),
    ).reanchor()


def test_rewards_perfect_tracking_is_max():
    s = _perfect_state()
    total, parts = terms.compute_rewards(s, {}, dt=1.0)
    for name in (
        "anchor_lin_vel",
        "anchor_orientation",
        "body_position",
        "body_orientation",
        "body_lin_vel",
        "body_ang_vel",
    ):
        torch.testing.assert_close(parts[name], torch.full((3,), terms.REWARD_TERMS[name][1]))
    for name in ("action_rate", "joint_limit", "undesired_contacts"):
        assert torch.all(parts[name] == 0)
    assert torch.allclose(total, torch.full((3,), 5.0))


def test_rewards_on_hand_built_errors():
    s = _perfect_state(1)
    s.body_pos = s.body_pos + torch.tensor(
        [0.1, 0.0, 0.0]
    )  # every body 10 cm off -> anchor xy re-anchors
    s.reanchor()
    r = terms.body_position(s, 0.3)
    # xy follows the robot anchor, so only the z of nothing differs -> perfect
    torch.testing.assert_close(r, torch.ones(1))
    s = _perfect_state(1)
    s.body_pos = s.body_pos.clone()
    s.body_pos[:, 3] += torch.tensor([0.0, 0.0, 0.14])  # one body 14 cm high
    s.reanchor()
    torch.testing.assert_close(
        terms.body_position(s, 0.3), torch.exp(torch.tensor([-(0.14**2) / 14 / 0.09]))
    )
    s = _perfect_state(1)
    s.action = torch.ones(1, 29)
    assert terms.action_rate(s).item() == pytest.approx(29.0)
    s.joint_pos = torch.as_tensor(robot.SOFT_JOINT_LIMITS[:, 1] + 0.1, dtype=torch.float32)[None]
    assert terms.joint_limit(s).item() == pytest.approx(2.9, rel=1e-4)
    s.contact_force = torch.zeros(1, 12, 3)
    s.contact_force[0, 0, 2] = 5.0
    assert terms.undesired_contacts(s).item() == 1.0
    # the global anchor term sees what re-anchoring hides: the whole robot 0.3 m behind the reference
    s = _perfect_state(1)
    s.body_pos = s.body_pos + torch.tensor([-0.3, 0.0, 0.0])
    s.reanchor()
    torch.testing.assert_close(terms.body_position(s, 0.3), torch.ones(1))
    torch.testing.assert_close(terms.anchor_position(s, 0.3), torch.exp(torch.tensor([-1.0])))
    # off by default; a weight turns it on
    assert "anchor_position" not in terms.compute_rewards(s, {}, dt=1.0)[1]
    _, parts = terms.compute_rewards(s, {"anchor_position": 0.5}, dt=1.0)
    torch.testing.assert_close(parts["anchor_position"], 0.5 * torch.exp(torch.tensor([-1.0])))
    # a foot 0.2 m below the reference's: body_position hardly minds, the end-effector term does
    s = _perfect_state(1)
    s.body_pos = s.body_pos.clone()
    s.body_pos[:, robot.TRACKED_BODIES.index("left_ankle_roll_link"), 2] -= 0.2
    s.reanchor()
    assert terms.body_position(s, 0.3).item() > 0.96
    torch.testing.assert_close(
        terms.end_effector_height(s, 0.1), torch.exp(torch.tensor([-(0.2**2) / 4 / 0.01]))
    )
    s.body_pos[:, robot.TRACKED_BODIES.index("torso_link"), 2] += 0.2  # not an end effector
    s.reanchor()
    torch.testing.assert_close(
        terms.end_effector_height(s, 0.1), torch.exp(torch.tensor([-(0.2**2) / 4 / 0.01]))
    )
    assert "end_effector_height" not in terms.compute_rewards(s, {}, dt=1.0)[1]
    # a knee 0.58 rad short of the reference's: the joint term sees it as a 29th of the error
    s = _perfect_state(1)
    torch.testing.assert_close(terms.joint_position(s, 0.5), torch.ones(1))
    s.joint_pos = s.joint_pos.clone()
    s.joint_pos[0, robot.JOINT_NAMES.index("left_knee_joint")] -= 0.58
    expected = torch.exp(torch.tensor([-(0.58**2) / 29 / 0.25]))
    torch.testing.assert_close(terms.joint_position(s, 0.5), expected)
    assert "joint_position" not in terms.compute_rewards(s, {}, dt=1.0)[1]
    _, parts = terms.compute_rewards(s, {"joint_position": 1.0}, dt=0.02)
    torch.testing.assert_close(parts["joint_position"], 0.02 * expected)


def test_reward_sigmas_override_the_table():
    s = _perfect_state(1)
    s.body_lin_vel = s.body_lin_vel.clone()
    s.body_lin_vel[:, 0] += torch.tensor([0.5, 0.0, 0.0])  # the anchor 0.5 m/s slow
    _, parts = terms.compute_rewards(s, {}, dt=1.0)
    torch.testing.assert_close(
        parts["anchor_lin_vel"], 0.5 * torch.exp(torch.tensor([-0.25]))
    )  # σ 1.0
    _, parts = terms.compute_rewards(
        s, {"anchor_lin_vel": 1.0}, dt=1.0, sigmas={"anchor_lin_vel": 0.5}
    )
    torch.testing.assert_close(parts["anchor_lin_vel"], torch.exp(torch.tensor([-1.0])))
    with pytest.raises(KeyError, match="anchor_lin_velocity"):
        terms.compute_rewards(s, {}, dt=1.0, sigmas={"anchor_lin_velocity": 0.5})
    cfg = EnvConfig()
    assert cfg.reward_sigmas["anchor_lin_vel"] == 1.0 and "action_rate" not in cfg.reward_sigmas


def test_terminations():
    s = _perfect_state(2)
    assert not any(v.any() for v in terms.terminations(s, terms.TerminationConfig()).values())
    s.body_pos = s.body_pos.clone()
    s.body_pos[0, :, 2] -= 0.3  # robot 30 cm lower than the reference
    out = terms.terminations(s.reanchor(), terms.TerminationConfig())
    assert out["anchor_height"].tolist() == [True, False]


def test_anchor_drift_termination_sees_a_robot_left_behind():
    s = _perfect_state(3)
    s.body_pos = s.body_pos.clone()
    s.body_pos[0, :, 0] -= 0.6  # 0.6 m behind: re-anchoring hides it from every other test
    s.body_pos[1, :, 1] += 0.3  # 0.3 m aside: within the limit
    s.reanchor()
    assert "anchor_drift" not in terms.terminations(s, terms.TerminationConfig())  # off by default
    out = terms.terminations(s, terms.TerminationConfig(anchor_drift=0.5))
    assert out["anchor_drift"].tolist() == [True, False, False]
    assert not out["anchor_height"].any() and not out["end_effector_height"].any()


def test_curriculum_probabilities():
    c = FailureCurriculum(100, CurriculumConfig(anneal_steps=1000))
    torch.testing.assert_close(c.probabilities(), torch.full((100,), 0.01))
    c.update(1000, torch.tensor([7] * 50))  # alpha annealed to alpha_min, segment 7 failed a lot
    assert c.alpha == pytest.approx(0.2)
    p = c.probabilities()
    assert p.sum().item() == pytest.approx(1.0)
    # all failure mass on one segment, but its failure share is capped at P_max
    expected = (0.2 * 0.01 + 0.8 * 0.05) / (0.2 + 0.8 * 0.05)
    assert p[7].item() == pytest.approx(expected)
    assert p[0].item() == pytest.approx(0.2 * 0.01 / (0.2 + 0.8 * 0.05))
    c.update(1, torch.tensor([3] * 10))
    p = c.probabilities()
    assert p[7] >= p[3] > p[0]  # both are over the cap now: equal shares, above the rest
    off = FailureCurriculum(10, CurriculumConfig(enabled=False))
    off.update(5, torch.tensor([1]))
    torch.testing.assert_close(off.probabilities(), torch.full((10,), 0.1))


def test_curriculum_failure_counts_against_segment(env):
    before = env.curriculum.fail_ema.clone()
    for _ in range(30):
        env.step(torch.full((env.num_envs, 29), 10.0))  # flailing: falls
    assert (env.curriculum.fail_ema > before).any()


def test_last_frame_is_the_reference_frame_the_step_tracked_even_where_it_reset(env):
    moved_by_reset = 0
    for _ in range(30):
        _, _, dones, _ = env.step(torch.full((env.num_envs, 29), 10.0))  # flailing: falls
        s, lib = env.last_tracking_state, env.motions
        assert torch.equal(s.ref_joint_pos, lib.joint_pos[env.last_frame])
        # where an episode ended, the reset has moved clip and t on: last_frame still says
        now = lib.frame_index(env.clip, env.t)
        moved_by_reset += int((dones & (now != env.last_frame)).sum())
        assert torch.equal(now[~dones], env.last_frame[~dones])
    assert moved_by_reset > 0


def test_dataset_errors(tmp_path):
    with pytest.raises(DatasetError, match="no manifest.json"):
        MotionLibrary.from_folder(tmp_path)
    (tmp_path / "manifest.json").write_text('{"clips": [{"id": "x", "split": "train"}]}')
    with pytest.raises(DatasetError, match="x.npz"):
        MotionLibrary.from_folder(tmp_path)
    np.savez(tmp_path / "x.npz")
    with pytest.raises(DatasetError, match="no usable clips in split 'test'"):
        MotionLibrary.from_folder(tmp_path, split="test")


@pytest.mark.parametrize(
    "clamp, limits", [(True, "soft"), (True, "hard"), (True, "effort"), (False, "soft")]
)
def test_targets_are_clamped_to_the_configured_limits_as_the_node_does(tmp_path, clamp, limits):
    lib = MotionLibrary.from_folder(make_tiny_dataset(tmp_path / "ds"), split=None)
    cfg = EnvConfig(num_envs=2, nthread=1).evaluation()
    cfg.clamp_targets, cfg.target_limits = clamp, limits
    env = M3imicEnv(cfg, lib)
    sent = []
    step = env.backend.step
    env.backend.step = lambda target: (sent.append(target.numpy().copy()), step(target))[1]
    try:
        env.step(torch.full((2, 29), 100.0))  # far past every limit (the action clip is 10)
    finally:
        env.close()
    hi = robot.TARGET_LIMITS[limits][:, 1]
    unclamped = robot.DEFAULT_JOINT_POS + robot.ACTION_SCALE * robot.ACTION_CLIP
    want = np.minimum(unclamped, hi) if clamp else unclamped
    np.testing.assert_allclose(sent[0], np.broadcast_to(want, (2, 29)), rtol=1e-6, atol=1e-6)
    assert (sent[0] > hi + 0.1).any() != clamp


def test_unknown_target_limits_are_refused(tmp_path):
    lib = MotionLibrary.from_folder(make_tiny_dataset(tmp_path / "ds"), split=None)
    with pytest.raises(ValueError, match="target_limits 'loose'"):
        M3imicEnv(EnvConfig(num_envs=1, nthread=1, target_limits="loose"), lib)


def test_reset_root_velocity_noise(dataset):
    """Resets draw the root velocity around the reference's (BeyondMimic's ranges), so the policy sees
    being slower or faster than its reference; the evaluation turns it off."""
    from m3imic_train.env_config import ResetNoise

    lib = MotionLibrary.from_folder(dataset, split=None)
    noise = ResetNoise(**{**vars(ResetNoise.off()), "lin_xy": 0.5, "lin_z": 0.2})
    e = M3imicEnv(EnvConfig(num_envs=64, randomize=False, reset_noise=noise), lib)
    f = lib.frame_index(e.clip, e.t)
    dv = e.backend.qvel[:, :3].float() - lib.body_lin_vel_w[f, terms.ANCHOR]
    assert dv[:, :2].abs().max() <= 0.5 + 1e-5 and dv[:, :2].abs().max() > 0.3
    assert dv[:, 2].abs().max() <= 0.2 + 1e-5 and dv[:, 2].abs().max() > 0.1
    e.close()
    assert all(v == 0.0 for v in vars(EnvConfig().evaluation().reset_noise).values())


def test_reset_from_rest_stands_still_in_the_default_pose_under_the_reference(dataset):
    lib = MotionLibrary.from_folder(dataset, split=None)
    e = M3imicEnv(EnvConfig(num_envs=4).evaluation(), lib)
    e.reset_at_segments(torch.arange(4) % lib.num_segments, from_rest=True)
    rb, ref = e._robot(), e._reference()
    torch.testing.assert_close(rb["joint_pos"], e.default_q.expand(4, -1), atol=1e-6, rtol=0)
    assert e.backend.qvel.abs().max() == 0.0
    torch.testing.assert_close(
        rb["body_pos"][:, 0, :2], ref["body_pos"][:, 0, :2], atol=2e-3, rtol=0
    )
    assert (
        lib.body_lin_vel_w[lib.frame_index(e.clip, e.t), 0, :2].norm(dim=-1) > 0.1
    ).any()  # the reference moves
    e.close()


def test_still_resets_start_a_share_of_robots_at_zero_velocity_in_the_reference_pose(dataset):
    from m3imic_train.env_config import ResetNoise

    lib = MotionLibrary.from_folder(dataset, split=None)
    noise = ResetNoise(**{**vars(ResetNoise.off()), "lin_xy": 0.5, "still": 0.25})
    e = M3imicEnv(EnvConfig(num_envs=256, randomize=False, reset_noise=noise), lib)
    still = (e.backend.qvel.abs().amax(dim=1) == 0.0).float().mean().item()
    assert 0.15 < still < 0.35  # about a quarter, drawn per reset
    f = lib.frame_index(e.clip, e.t)  # every robot in its reference's pose (no pose noise here)
    torch.testing.assert_close(
        e.backend.qpos[:, 7:].float(),
        lib.joint_pos[f].clamp(e.joint_lo, e.joint_hi),
        atol=1e-5,
        rtol=0,
    )
    e.close()
    assert EnvConfig().reset_noise.still == 0.0  # off by default
