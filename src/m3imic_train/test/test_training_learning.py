"""Learning: autoencoder loss, a short real training run, resume, export round trip."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from training_fixtures import make_tiny_dataset

from m3imic_core import artifact, layout, robot
from m3imic_core.numpy_policy import NumpyPolicy
from m3imic_train import export, train
from m3imic_train.algorithm import AutoencoderLossWeights, autoencoder_losses
from m3imic_train.config import TrainConfig
from m3imic_train.env import M3imicEnv
from m3imic_train.env_config import EnvConfig
from m3imic_train.models import MultiModalAutoencoder
from m3imic_train.motion_library import MotionLibrary


def _obs_batch(folder, n=256):
    lib = MotionLibrary.from_folder(folder, split=None)
    clip = torch.randint(0, lib.num_clips, (n,), generator=torch.Generator().manual_seed(0))
    t = (
        torch.rand(n, generator=torch.Generator().manual_seed(1)) * (lib.clip_len[clip] - 1)
    ).long()
    w = lib.windows(clip, t)
    from tensordict import TensorDict

    return TensorDict(
        {"ref_robot": w["robot"], "ref_human": w["human"], "ref_ee": w["ee"]}, batch_size=[n]
    )


@pytest.mark.parametrize("bf16", [False, True], ids=["fp32", "bf16-autocast"])
def test_autoencoder_losses_decrease_on_a_fixed_batch(tmp_path, bf16):
    batch = _obs_batch(make_tiny_dataset(tmp_path), n=64)
    torch.manual_seed(0)
    ae = MultiModalAutoencoder(hidden=(128, 64, 64))  # small: the loss, not the size, is under test
    opt = torch.optim.Adam(ae.parameters(), lr=1e-3)
    w = AutoencoderLossWeights()
    first, parts0 = autoencoder_losses(ae, batch, w)
    for _ in range(60):
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            loss, parts = autoencoder_losses(ae, batch, w)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert loss.item() < 0.3 * first.item()
    for k in ("ae_rec_robot", "ae_rec_human", "ae_rec_ee", "ae_consistency"):
        assert parts[k] < parts0[k], k
    # consistency: the human and ee latents decode to the robot pose
    z_h = ae.encode("human", batch["ref_human"])
    assert (
        torch.nn.functional.mse_loss(ae.decode("robot", z_h), batch["ref_robot"])
        < parts0["ae_consistency"]
    )


def _cfg(ds, run_dir, iterations):
    env = EnvConfig(num_envs=4, nthread=1)
    cfg = TrainConfig(
        dataset=str(ds),
        split="train",
        run_dir=str(run_dir),
        iterations=iterations,
        save_interval=1,
        env=env,
    )
    cfg.ppo.num_steps_per_env = 6
    cfg.ppo.num_mini_batches = 2
    cfg.ppo.num_learning_epochs = 1
    return cfg


def test_short_run_resume_and_export(tmp_path):
    ds = make_tiny_dataset(tmp_path / "ds")
    run = tmp_path / "run"
    cfg = _cfg(ds, run, 2)
    cfg_file = tmp_path / "cfg.yaml"
    cfg.to_yaml(cfg_file)
    assert train.main(["--config", str(cfg_file)]) == 0
    ck = train.latest_checkpoint(run)
    assert ck is not None and ck.name == "model_1.pt"
    first = torch.load(ck, weights_only=False)
    assert (
        first["iter"] == 1
        and "curriculum" in first["infos"]["env"]
        and "ae_optimizer_state_dict" in first
    )
    # refuses to overwrite a run without --resume
    assert train.main(["--config", str(cfg_file)]) == 2
    # resume continues at iteration 2 with the saved optimizer/normaliser/curriculum (and may change the env count)
    assert (
        train.main(["--resume", "--run-dir", str(run), "--iterations", "3", "--num-envs", "3"]) == 0
    )
    ck2 = train.latest_checkpoint(run)
    assert ck2.name == "model_2.pt"
    second = torch.load(ck2, weights_only=False)
    assert second["iter"] == 2
    assert (
        second["infos"]["env"]["curriculum"]["env_steps"]
        > first["infos"]["env"]["curriculum"]["env_steps"]
    )

    # export -> reload gives the actor's deterministic actions, for every modality's encoder
    out = tmp_path / "policy.safetensors"
    export.export(ck2, out)
    policy, meta = artifact.load_artifact(out)
    assert meta["provenance"]["iteration"] == 2
    # env steps as counted by the environment, not re-derived from the (changeable) env count
    assert (
        meta["provenance"]["env_steps"]
        == second["infos"]["env"]["curriculum"]["env_steps"]
        == 2 * 4 * 6 + 3 * 6
    )
    actor, _ = export.actor_from_checkpoint(ck2)
    twin, _ = artifact.load_artifact(out, backend="numpy")
    assert isinstance(twin, NumpyPolicy)
    assert (
        np.abs(twin.mean).max() > 0
    )  # a trained normaliser (not the identity), so its arithmetic is checked
    lib = MotionLibrary.from_folder(ds, split="train")
    env = M3imicEnv(EnvConfig(num_envs=3, nthread=1).evaluation(), lib)
    obs = env.get_observations()
    for i, m in enumerate(layout.MODALITIES):
        actor.modality = m
        expected = actor(obs)
        window = obs[{"robot": "ref_robot", "human": "ref_human", "ee": "ref_ee"}[m]]
        got = policy(window, obs["proprio"], i)
        torch.testing.assert_close(got, expected, atol=1e-5, rtol=1e-5)
        # act() on encode()'s latent is the forward pass, bit for bit (the node encodes once per window)
        assert torch.equal(policy.act(policy.encode(window, i), obs["proprio"]), got)
        # the NumPy twin the policy node runs (m3imic_core.numpy_policy) reads the same network out of it
        for k in range(window.shape[0]):
            a = twin.act(twin.encode(window[k].numpy(), i), obs["proprio"][k].numpy())
            np.testing.assert_allclose(a[0], expected[k].detach().numpy(), atol=1e-5, rtol=1e-5)
    assert meta["interface"]["methods"] == ["forward", "encode", "act"]
    env.close()

    # --average-with: the artifact is the mean of the checkpoints' actor weights; other networks are refused
    assert (
        export.main(
            [
                str(ck2),
                "--average-with",
                str(ck),
                "-o",
                str(tmp_path / "avg.safetensors"),
                "--onnx",
                str(tmp_path / "avg"),
            ]
        )
        == 0
    )
    from m3imic_core.onnx_policy import OnnxPolicy

    onnx_net, onnx_meta = OnnxPolicy.load(tmp_path / "avg")
    torch_net, avg_meta0 = artifact.load_artifact(tmp_path / "avg.safetensors")
    assert onnx_meta == avg_meta0
    w, p = torch.randn(1, layout.WINDOW_DIMS["human"]), torch.randn(1, layout.PROPRIOCEPTION_DIM)
    np.testing.assert_allclose(
        onnx_net.forward(w.numpy(), p.numpy(), 1), torch_net(w, p, 1).detach().numpy(), atol=1e-5
    )
    _, avg_meta = artifact.load_artifact(tmp_path / "avg.safetensors")
    assert avg_meta["provenance"]["averaged_with"] == [f"{ck.parent.name}/{ck.name}"]
    assert (
        avg_meta["provenance"]["iteration"] == 2 and "average_weights" not in avg_meta["provenance"]
    )
    avg_actor, _ = export.actor_from_checkpoint(ck2, [ck])
    key = "mlp.0.weight"
    a, b = first["actor_state_dict"][key], second["actor_state_dict"][key]
    assert not torch.equal(a, b)
    torch.testing.assert_close(avg_actor.state_dict()[key], (a + b) / 2)
    # --weights: CHECKPOINT's first, normalised; recorded in the provenance
    w_actor, _ = export.actor_from_checkpoint(ck2, [ck], weights=[3.0, 1.0])
    torch.testing.assert_close(w_actor.state_dict()[key], 0.75 * b + 0.25 * a)
    assert (
        export.main(
            [
                str(ck2),
                "--average-with",
                str(ck),
                "--weights",
                "3",
                "1",
                "-o",
                str(tmp_path / "w.safetensors"),
            ]
        )
        == 0
    )
    assert artifact.load_artifact(tmp_path / "w.safetensors")[1]["provenance"][
        "average_weights"
    ] == [3.0, 1.0]
    with pytest.raises(ValueError, match="1 weights for 2 checkpoints"):
        export.actor_from_checkpoint(ck2, [ck], weights=[1.0])
    with pytest.raises(ValueError, match="non-negative"):
        export.actor_from_checkpoint(ck2, [ck], weights=[1.0, -1.0])
    assert export.main([str(ck2), "--weights", "1", "-o", str(tmp_path / "y.safetensors")]) == 2
    assert not (tmp_path / "y.safetensors").exists()
    other = tmp_path / "other.pt"
    first["actor_state_dict"][key] = torch.zeros(3, 3)
    torch.save(first, other)
    with pytest.raises(ValueError, match=r"other\.pt: actor tensor mlp\.0\.weight is \(3, 3\)"):
        export.actor_from_checkpoint(ck2, [other])
    assert (
        export.main(
            [
                str(ck2),
                "--average-with",
                str(tmp_path / "nope.pt"),
                "-o",
                str(tmp_path / "x.safetensors"),
            ]
        )
        == 2
    )
    assert not (tmp_path / "x.safetensors").exists()


def test_checkpoint_retention(tmp_path):
    for it in (0, 25, 50, 75, 100, 500, 525):
        (tmp_path / f"model_{it}.pt").write_bytes(b"x")
    train.prune_checkpoints(tmp_path, keep_last=2, keep_every=500)
    assert sorted(p.name for p in tmp_path.glob("model_*.pt")) == [
        "model_0.pt",
        "model_500.pt",
        "model_525.pt",
    ]
    assert train.latest_checkpoint(tmp_path).name == "model_525.pt"


def test_warm_start_from_half_precision_weights(tmp_path):
    ds = make_tiny_dataset(tmp_path / "ds")
    cfg = _cfg(ds, tmp_path / "a", 1)
    cfg_file = tmp_path / "a.yaml"
    cfg.to_yaml(cfg_file)
    # the source run has another seed, so its weights differ from a fresh run's initial ones
    assert train.main(["--config", str(cfg_file), "--set", "seed=5"]) == 0
    warm = export.write_warm_start(train.latest_checkpoint(tmp_path / "a"), tmp_path / "warm.pt")
    w = torch.load(warm, weights_only=False)
    assert all(
        t.dtype == torch.float16 for t in w["actor_state_dict"].values() if t.is_floating_point()
    )
    # a new run starts from those weights (one update later they are still close, unlike a fresh init)
    assert (
        train.main(
            ["--config", str(cfg_file), "--run-dir", str(tmp_path / "b"), "--init-from", str(warm)]
        )
        == 0
    )
    assert train.main(["--config", str(cfg_file), "--run-dir", str(tmp_path / "c")]) == 0
    key = "mlp.0.weight"
    ref = w["actor_state_dict"][key].float()
    warm_run = torch.load(train.latest_checkpoint(tmp_path / "b"), weights_only=False)[
        "actor_state_dict"
    ][key]
    fresh_run = torch.load(train.latest_checkpoint(tmp_path / "c"), weights_only=False)[
        "actor_state_dict"
    ][key]
    assert (warm_run - ref).abs().max() < 0.02
    assert (fresh_run - ref).abs().max() > 0.05
    # the fresh optimizers' rates ramp up: one update moves the warm-started weights far less than
    # without the ramp (a fresh Adam steps every weight by about ±lr)
    b = torch.load(train.latest_checkpoint(tmp_path / "b"), weights_only=False)
    ppo_lr = b["optimizer_state_dict"]["param_groups"][0]["lr"]
    assert (
        ppo_lr <= cfg.ppo.learning_rate / 50 * 1.5 + 1e-12
    )  # ramped (the adaptive rule may raise it once)
    assert b["ae_optimizer_state_dict"]["param_groups"][0]["lr"] == pytest.approx(
        ppo_lr
    )  # follows PPO's rate
    assert (
        train.main(
            [
                "--config",
                str(cfg_file),
                "--run-dir",
                str(tmp_path / "b0"),
                "--init-from",
                str(warm),
                "--set",
                "ppo.warm_start_lr_ramp=0",
            ]
        )
        == 0
    )
    no_ramp = torch.load(train.latest_checkpoint(tmp_path / "b0"), weights_only=False)[
        "actor_state_dict"
    ][key]
    assert (warm_run - ref).norm() < 0.2 * (no_ramp - ref).norm()
    assert (
        train.main(
            [
                "--config",
                str(cfg_file),
                "--run-dir",
                str(tmp_path / "d"),
                "--init-from",
                str(tmp_path / "nope.pt"),
            ]
        )
        == 2
    )

    # training on from a shipped artifact: actor from run a's exported policy, critic from run c's warm start
    policy = tmp_path / "a.safetensors"
    export.export(train.latest_checkpoint(tmp_path / "a"), policy)
    warm_c = export.write_warm_start(
        train.latest_checkpoint(tmp_path / "c"), tmp_path / "warm_c.pt"
    )
    assert (
        train.main(
            [
                "--config",
                str(cfg_file),
                "--run-dir",
                str(tmp_path / "e"),
                "--init-from",
                str(warm_c),
                "--init-actor-from",
                str(policy),
            ]
        )
        == 0
    )
    e = torch.load(train.latest_checkpoint(tmp_path / "e"), weights_only=False)
    a = torch.load(train.latest_checkpoint(tmp_path / "a"), weights_only=False)
    c = torch.load(train.latest_checkpoint(tmp_path / "c"), weights_only=False)
    for part, key, source, other in (
        ("actor_state_dict", "mlp.0.weight", a, c),
        ("actor_state_dict", "autoencoder.encoders.human.0.weight", a, c),
        ("critic_state_dict", "mlp.0.weight", c, a),
    ):
        assert (e[part][key] - source[part][key]).abs().max() < 0.02, (part, key)
        assert (e[part][key] - other[part][key]).abs().max() > 0.05, (part, key)
    # a new action noise on top of the warm start
    assert (
        train.main(
            [
                "--config",
                str(cfg_file),
                "--run-dir",
                str(tmp_path / "g"),
                "--init-from",
                str(warm_c),
                "--action-std",
                "0.1",
            ]
        )
        == 0
    )
    g = torch.load(train.latest_checkpoint(tmp_path / "g"), weights_only=False)["actor_state_dict"]
    assert torch.allclose(g["distribution.log_std_param"].exp(), torch.tensor(0.1), atol=0.01)
    assert (
        train.main(
            ["--config", str(cfg_file), "--run-dir", str(tmp_path / "f"), "--action-std", "0.1"]
        )
        == 2
    )
    assert (
        train.main(
            [
                "--config",
                str(cfg_file),
                "--run-dir",
                str(tmp_path / "f"),
                "--init-from",
                str(warm_c),
                "--action-std",
                "-1",
            ]
        )
        == 2
    )
    # refused: no warm start to give critic and decoders; a file that is not a policy
    assert (
        train.main(
            [
                "--config",
                str(cfg_file),
                "--run-dir",
                str(tmp_path / "f"),
                "--init-actor-from",
                str(policy),
            ]
        )
        == 2
    )
    assert (
        train.main(
            [
                "--config",
                str(cfg_file),
                "--run-dir",
                str(tmp_path / "f"),
                "--init-from",
                str(warm_c),
                "--init-actor-from",
                str(warm_c),
            ]
        )
        == 2
    )
    assert not (tmp_path / "f").exists()


def test_rollout_latent_cache_is_exact(tmp_path):
    """The robot latent stored at act time is what the encoder gives at update time, so reusing it is exact."""
    from m3imic_train.models import LATENT_KEY

    ds = make_tiny_dataset(tmp_path / "ds")
    cfg = _cfg(ds, tmp_path / "run", 1)
    env, _ = train.build(cfg)
    runner = train.M3imicRunner(env, cfg, None)
    alg = runner.alg
    obs = env.get_observations()
    with torch.inference_mode():
        for _ in range(cfg.ppo.num_steps_per_env):
            obs, rew, dones, extras = env.step(alg.act(obs))
            alg.process_env_step(obs, rew, dones, extras)
    assert LATENT_KEY not in obs.keys()  # the env's observations are left alone
    stored = alg.storage.observations.flatten(0, 1)
    with torch.no_grad():
        z = alg.ae.encode("robot", stored["ref_robot"])
        torch.testing.assert_close(stored[LATENT_KEY], z)
        # and the actor/critic give the same outputs with the cached latent as without it
        plain = stored.exclude(LATENT_KEY)
        torch.testing.assert_close(alg.actor(stored), alg.actor(plain))
        torch.testing.assert_close(alg.critic(stored), alg.critic(plain))
        # a non-robot modality never reads the robot latent
        alg.actor.modality = "human"
        torch.testing.assert_close(alg.actor(stored), alg.actor(plain))
    # the update runs with the cache (PPO epochs + autoencoder) and returns finite losses
    alg.actor.modality = "robot"
    with torch.inference_mode():
        alg.compute_returns(obs)
    losses = alg.update()
    assert all(torch.isfinite(torch.tensor(v)) for v in losses.values()), losses
    env.close()


def test_learner_device_choice(tmp_path, capsys):
    assert train.resolve_device("cpu") == "cpu"
    assert train.resolve_device("auto") == ("cuda" if torch.cuda.is_available() else "cpu")
    with pytest.raises(ValueError, match="'tpu'"):
        train.resolve_device("tpu")
    if not torch.cuda.is_available():
        cfg = _cfg(tmp_path / "ds-not-needed", tmp_path / "run", 1)
        cfg.device = "cuda"
        cfg_file = tmp_path / "cfg.yaml"
        cfg.to_yaml(cfg_file)
        assert train.main(["--config", str(cfg_file)]) == 2
        assert "no CUDA device" in capsys.readouterr().err
        assert not (tmp_path / "run").exists()  # nothing half-written


@pytest.mark.parametrize("schedule", ["follow_ppo", "fixed"])
def test_autoencoder_rate_follows_ppo_or_stays_fixed(tmp_path, schedule):
    """The method trains PPO and the autoencoder with one optimizer, so the autoencoder follows PPO's
    adaptive rate (scaled by ae_learning_rate / learning_rate); at a fixed 1e-3 it moved the policy
    more than PPO did (docs/training_log.md, `loco_v9`–`loco_v12`)."""
    ds = make_tiny_dataset(tmp_path / "ds")
    cfg = _cfg(ds, tmp_path / "run", 2)
    cfg.ppo.ae_lr_schedule = schedule
    cfg.ppo.ae_learning_rate = 5e-4  # half of PPO's 1e-3
    cfg.ppo.desired_kl = (
        1e-6  # any step is "too far": the adaptive rule lowers PPO's rate every mini-batch
    )
    cfg_file = tmp_path / "cfg.yaml"
    cfg.to_yaml(cfg_file)
    assert train.main(["--config", str(cfg_file)]) == 0
    ck = torch.load(train.latest_checkpoint(tmp_path / "run"), weights_only=False)
    ppo_lr = ck["optimizer_state_dict"]["param_groups"][0]["lr"]
    ae_lr = ck["ae_optimizer_state_dict"]["param_groups"][0]["lr"]
    assert ppo_lr < cfg.ppo.learning_rate / 2
    assert ae_lr == pytest.approx(ppo_lr / 2 if schedule == "follow_ppo" else 5e-4)


@pytest.mark.parametrize(
    "setting, message",
    [
        ("ppo.ae_lr_schedule=cosine", "ppo.ae_lr_schedule: 'cosine'"),
        ("action_prior.joints=legs", "action_prior.joints: 'legs' is not one of"),
        ("action_prior.ramp_updates=0", "action_prior.ramp_updates: 0 is not a count >= 1"),
    ],
)
def test_unknown_settings_are_refused_by_name(tmp_path, capsys, setting, message):
    ds = make_tiny_dataset(tmp_path / "ds")
    cfg_file = tmp_path / "cfg.yaml"
    _cfg(ds, tmp_path / "run", 1).to_yaml(cfg_file)
    assert train.main(["--config", str(cfg_file), "--set", setting]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def _one_update(cfg):
    """The env and algorithm of ``cfg`` after one rollout and one update."""
    env, _ = train.build(cfg)
    alg = train.M3imicRunner(env, cfg, None).alg
    obs = env.get_observations()
    with torch.inference_mode():
        for _ in range(cfg.ppo.num_steps_per_env):
            obs, rew, dones, extras = env.step(alg.act(obs))
            alg.process_env_step(obs, rew, dones, extras)
        alg.compute_returns(obs)
    alg.update()
    return env, alg


def test_autoencoder_gradients_do_not_reach_the_next_ppo_clip(tmp_path):
    """The encoders are actor submodules and PPO's optimizer never zeroes them: gradients left by the
    autoencoder update would count in rsl-rl's norm clip over actor.parameters() and shrink PPO's step."""
    ds = make_tiny_dataset(tmp_path / "ds")
    cfg = _cfg(ds, tmp_path / "run", 1)
    env, alg = _one_update(cfg)
    ae_ids = {id(p) for p in alg.ae.parameters()}
    assert ae_ids <= {
        id(p) for p in alg.actor.parameters()
    }  # why it matters: they are in the clipped set
    assert all(p.grad is None for p in alg.ae.parameters())
    env.close()


@pytest.mark.parametrize("ae_mini_batches, steps", [(0, 2), (1, 1)])
def test_autoencoder_trains_on_the_asked_share_of_the_rollout(tmp_path, ae_mini_batches, steps):
    """``ppo.ae_mini_batches`` of PPO's mini-batches per epoch: 0 (the method) is all of them."""
    ds = make_tiny_dataset(tmp_path / "ds")
    cfg = _cfg(ds, tmp_path / "run", 1)  # PPO: 1 epoch of 2 mini-batches
    cfg.ppo.ae_epochs = 1
    cfg.ppo.ae_mini_batches = ae_mini_batches
    env, alg = _one_update(cfg)
    adam_steps = {float(s["step"]) for s in alg.ae_optimizer.state.values()}
    assert adam_steps == {float(steps)}
    env.close()


def test_more_autoencoder_mini_batches_than_ppo_has_are_refused(tmp_path, capsys):
    ds = make_tiny_dataset(tmp_path / "ds")
    cfg_file = tmp_path / "cfg.yaml"
    _cfg(ds, tmp_path / "run", 1).to_yaml(cfg_file)
    assert train.main(["--config", str(cfg_file), "--set", "ppo.ae_mini_batches=3"]) == 2
    assert "ppo.ae_mini_batches: 3 is not a count from 0 to ppo.num_mini_batches (2)" in (
        capsys.readouterr().err
    )
    assert not (tmp_path / "run").exists()


def test_bf16_is_used_only_where_it_measures_faster():
    from m3imic_train.algorithm import bf16_is_fast

    emulated = {
        torch.float32: 1.0,
        torch.bfloat16: 5.0,
    }  # seconds per GEMM: bf16 emulated, 5x slower
    native = {torch.float32: 1.0, torch.bfloat16: 0.5}
    assert not bf16_is_fast("cpu", timer=emulated.__getitem__)
    assert bf16_is_fast("cpu", timer=native.__getitem__)


class _Marker:
    """Unpickling this creates ``path``: the witness that a loader ran code from a file."""

    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        import pathlib

        return (pathlib.Path.touch, (pathlib.Path(self.path),))


def test_crafted_checkpoints_are_refused_and_run_nothing(tmp_path, capsys):
    """m3imic-export, --init-from and --resume read checkpoints as data only (weights_only)."""
    ds = make_tiny_dataset(tmp_path / "ds")
    marker = tmp_path / "ran"
    evil = tmp_path / "evil.pt"
    torch.save({"actor_state_dict": {}, "critic_state_dict": {}, "x": _Marker(marker)}, evil)
    assert export.main([str(evil), "-o", str(tmp_path / "p.safetensors")]) == 2
    assert "refused" in capsys.readouterr().err and not (tmp_path / "p.safetensors").exists()
    cfg_file = tmp_path / "cfg.yaml"
    _cfg(ds, tmp_path / "run", 1).to_yaml(cfg_file)
    assert train.main(["--config", str(cfg_file), "--init-from", str(evil)]) == 2
    assert "refused" in capsys.readouterr().err and not (tmp_path / "run").exists()
    assert train.main(["--config", str(cfg_file)]) == 0
    (tmp_path / "run" / "model_5.pt").write_bytes(
        evil.read_bytes()
    )  # the newest checkpoint, crafted
    assert train.main(["--config", str(cfg_file), "--resume", "--iterations", "7"]) == 2
    assert "cannot resume" in capsys.readouterr().err and not marker.exists()


def test_format_1_artifact_converts_with_the_same_numbers(tmp_path):
    """--from-torchscript: the old artifact's weights and provenance, in the data-only format."""
    import json
    import warnings

    from m3imic_train.models import DeployedPolicy

    ds = make_tiny_dataset(tmp_path / "ds")
    cfg_file = tmp_path / "cfg.yaml"
    _cfg(ds, tmp_path / "run", 1).to_yaml(cfg_file)
    assert train.main(["--config", str(cfg_file)]) == 0
    actor, _ = export.actor_from_checkpoint(train.latest_checkpoint(tmp_path / "run"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        module = torch.jit.script(DeployedPolicy(actor).eval())
        meta = {
            "artifact_version": 1,
            **artifact.expected_metadata(),
            "provenance": {"iteration": 7},
        }
        old = tmp_path / "old.pt"
        torch.jit.save(module, str(old), _extra_files={"metadata.json": json.dumps(meta)})
    new = tmp_path / "new.safetensors"
    assert export.main(["--from-torchscript", str(old), "-o", str(new)]) == 0
    net, meta2 = artifact.load_artifact(new)
    assert meta2["provenance"] == {"iteration": 7, "converted_from": "old.pt"}
    for i, m in enumerate(layout.MODALITIES):
        w, p = torch.randn(4, layout.WINDOW_DIMS[m]), torch.randn(4, layout.PROPRIOCEPTION_DIM)
        torch.testing.assert_close(net(w, p, i), module(w, p, i), atol=1e-5, rtol=1e-5)
    meta["robot"]["kp"][0] = 1.0  # made for other gains: refused, nothing written
    torch.jit.save(module, str(old), _extra_files={"metadata.json": json.dumps(meta)})
    assert (
        export.main(["--from-torchscript", str(old), "-o", str(tmp_path / "other.safetensors")])
        == 2
    )
    assert not (tmp_path / "other.safetensors").exists()


def test_a_run_resumed_with_the_reference_root_motion_acts_as_before_then_learns_to_use_it(
    tmp_path,
):
    ds = make_tiny_dataset(tmp_path / "ds")
    run = tmp_path / "run"
    cfg_file = tmp_path / "cfg.yaml"
    _cfg(ds, run, 2).to_yaml(cfg_file)
    assert train.main(["--config", str(cfg_file)]) == 0
    narrow = export.actor_from_checkpoint(train.latest_checkpoint(run))[0]
    # resume with the option: the checkpoint's actor (and optimizer moments) widened, same iteration
    args = ["--resume", "--run-dir", str(run), "--set", "env.reference_root_motion=true"]
    assert train.main([*args, "--iterations", "2"]) == 0  # nothing to train: loads and stops
    assert train.main([*args, "--iterations", "4"]) == 0
    ck = torch.load(train.latest_checkpoint(run), weights_only=True)
    assert ck["iter"] == 3 and ck["infos"]["config"]["env"]["reference_root_motion"] is True
    w = ck["actor_state_dict"]["mlp.0.weight"]
    assert w.shape[1] == layout.LATENT_DIM + 136 and w[:, -40:].abs().max() > 0  # PPO used them
    # the widened actor, before training, is the narrow one on the method's inputs
    lib = MotionLibrary.from_folder(ds, split="train")
    cfg = EnvConfig(num_envs=3, nthread=1, reference_root_motion=True).evaluation()
    env = M3imicEnv(cfg, lib)
    o = env.get_observations()
    state = train.widen_actor_inputs(
        narrow.state_dict(), w.shape[1], torch.zeros(40), torch.ones(40)
    )
    wide = export.actor_from_checkpoint(train.latest_checkpoint(run))[0]
    wide.load_state_dict(state)
    narrow_obs = o.clone()
    narrow_obs["proprio"] = o["proprio"][:, :96]
    torch.testing.assert_close(wide(o), narrow(narrow_obs))
    # a warm start of the method's observations (float16 weights) widens the same way
    narrow_run = train.latest_checkpoint(run).with_name("model_1.pt")
    warm = export.write_warm_start(narrow_run, tmp_path / "warm.pt")
    opts = ["--set", "env.reference_root_motion=true", "--run-dir", str(tmp_path / "b")]
    assert train.main(["--config", str(cfg_file), "--init-from", str(warm), *opts]) == 0
    b = torch.load(train.latest_checkpoint(tmp_path / "b"), weights_only=True)["actor_state_dict"]
    assert b["mlp.0.weight"].shape == w.shape and b["mlp.0.weight"][:, -40:].abs().max() < 0.02
    # the export declares the layout, and the node-side twin takes 136 values
    out = tmp_path / "rm.safetensors"
    export.export(train.latest_checkpoint(run), out)
    policy, meta = artifact.load_artifact(out, backend="numpy")
    assert layout.reference_root_motion_of(meta) and policy.proprio_dim == 136
    env.close()
    # and on to the anchor error (the generalist's next option): 136 -> 139, zero new columns,
    # the same iteration; its normaliser starts at zero mean
    args = ["--resume", "--run-dir", str(run), "--set", "env.reference_root_motion=true"]
    args += ["--set", "env.anchor_position_error=true"]
    assert train.main([*args, "--iterations", "3"]) == 0  # loads, widens, trains nothing
    assert train.main([*args, "--iterations", "5"]) == 0
    ck = torch.load(train.latest_checkpoint(run), weights_only=True)
    assert ck["iter"] == 4 and ck["infos"]["config"]["env"]["anchor_position_error"] is True
    a = ck["actor_state_dict"]
    assert a["mlp.0.weight"].shape[1] == layout.LATENT_DIM + 139
    assert a["mlp.0.weight"][:, -3:].abs().max() < 0.02  # started at zero, one update since
    assert a["obs_normalizer._mean"].shape[-1] == layout.LATENT_DIM + 139
    out = tmp_path / "ae.safetensors"
    export.export(train.latest_checkpoint(run), out)
    policy, meta = artifact.load_artifact(out, backend="numpy")
    assert layout.anchor_position_error_of(meta) and policy.proprio_dim == 139


def test_the_action_prior_is_cached_exactly_ramps_in_and_ships_as_trained(tmp_path, capsys):
    """``action_prior``: the rollout's stored prior is what the actor computes, the weight steps
    1/ramp per update up to 1, a run that adds it to weights trained without it starts at weight
    0 (acting as before), and the artifact acts as the training actor's mean does."""
    import warnings

    from m3imic_train.models import PRIOR_KEY, DeployedPolicy

    ds = make_tiny_dataset(tmp_path / "ds")
    cfg = _cfg(ds, tmp_path / "run", 2)
    cfg_file = tmp_path / "plain.yaml"
    cfg.to_yaml(cfg_file)
    assert train.main(["--config", str(cfg_file)]) == 0
    plain, _ = export.actor_from_checkpoint(train.latest_checkpoint(tmp_path / "run"))
    args = ["--resume", "--run-dir", str(tmp_path / "run"), "--set", "action_prior.joints=upper"]
    args += ["--set", "action_prior.ramp_updates=4"]
    assert train.main([*args, "--iterations", "2"]) == 0  # loads, adds the prior, trains nothing
    assert "action prior starts at weight 0" in capsys.readouterr().out
    assert train.main([*args, "--iterations", "4"]) == 0  # two updates with it
    ckpt = train.latest_checkpoint(tmp_path / "run")
    actor, _ = export.actor_from_checkpoint(ckpt)
    assert float(actor.prior_weight) == pytest.approx(0.5)  # 2 of 4 ramp steps
    upper = [*robot.JOINT_GROUPS["waist"], *robot.JOINT_GROUPS["arms"]]
    assert (actor.prior_gain[upper] > 0).all() and (
        actor.prior_gain[robot.JOINT_GROUPS["legs"]] == 0
    ).all()

    obs = _obs_batch(ds, 32)
    obs["proprio"] = torch.randn(
        32, layout.PROPRIOCEPTION_DIM, generator=torch.Generator().manual_seed(2)
    )
    with torch.no_grad():
        # at weight 0 the actor with the prior is the actor without it
        actor.prior_weight.zero_()
        plain.load_state_dict(
            {k: v for k, v in actor.state_dict().items() if not k.startswith("prior_")}
        )
        torch.testing.assert_close(actor(obs), plain(obs))
        actor.prior_weight.fill_(1.0)
        prior = actor.action_prior(actor.autoencoder.encode("robot", obs["ref_robot"]))
        assert prior[:, robot.JOINT_GROUPS["legs"]].abs().max() == 0 and prior.abs().max() > 0
        torch.testing.assert_close(actor(obs), plain(obs) + prior)
        # the cached prior (as M3imicPPO.act stores it) gives the same mean
        cached = obs.clone()
        cached[PRIOR_KEY] = prior
        torch.testing.assert_close(actor(cached), actor(obs))
        # shipped: every backend acts as the training actor's mean
        out = tmp_path / "p.safetensors"
        assert export.main([str(ckpt), "-o", str(out), "--onnx", str(tmp_path / "p")]) == 0
        actor_05, _ = export.actor_from_checkpoint(ckpt)
        expected = actor_05(obs)
        w, p = obs["ref_robot"][:4], obs["proprio"][:4]
        net, _ = artifact.load_artifact(out)
        torch.testing.assert_close(net(w, p, 0), expected[:4], atol=1e-5, rtol=1e-5)
        twin, _ = artifact.load_artifact(out, backend="numpy")
        got = np.concatenate([twin(w[i].numpy(), p[i].numpy(), 0) for i in range(4)])
        np.testing.assert_allclose(got, expected[:4].numpy(), atol=1e-5, rtol=1e-5)
        with warnings.catch_warnings():  # TorchScript's deprecation notice
            warnings.simplefilter("ignore", DeprecationWarning)
            module = torch.jit.script(DeployedPolicy(actor_05).eval())
        torch.testing.assert_close(module(obs["ref_robot"], obs["proprio"], 0), expected)
