"""MuJoCo Warp backend against the mujoco.rollout backend, on warp's CPU device.

Both environments start from the same reference states (same seed: same resets, noise,
pushes and per-instance randomisation) and get the same actions for 60 control steps; they
must agree within the tolerances below (float32 warp kernels against float64 MuJoCo). The
first run on a machine compiles MuJoCo Warp's kernels for the CPU (about 1.5 CPU-minutes on two
cores; warp caches them in ``~/.cache/warp``, later runs load them in about a second).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from training_fixtures import make_tiny_dataset

pytest.importorskip("warp", reason="warp-lang is not installed (requirements/lock.txt pins it)")
pytest.importorskip("mujoco_warp", reason="mujoco-warp is not installed (requirements/lock.txt)")

from m3imic_train import physics, train  # noqa: E402
from m3imic_train.env import M3imicEnv  # noqa: E402
from m3imic_train.env_config import EnvConfig  # noqa: E402
from m3imic_train.motion_library import MotionLibrary  # noqa: E402

STEPS = 60
#: max |rollout - warp| over all envs and steps; measured (8 envs, 60 steps) about 30x below
TOLERANCE = {
    "joint_pos": 1e-4,  # rad
    "body_pos": 1e-4,  # m, the 14 tracked bodies (base position and height included)
    "body_quat": 1e-4,  # base and tracked body orientations
    "joint_vel": 1e-2,  # rad/s
    "contact_force": 5e-2,  # N, net contact force on the penalised bodies
    "accel": 5e-2,  # m/s^2, pelvis IMU accelerometer (ground reaction / mass)
}


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    return MotionLibrary.from_folder(make_tiny_dataset(tmp_path_factory.mktemp("ds")), split=None)


def _state(env: M3imicEnv) -> dict[str, torch.Tensor]:
    rb = env._robot()
    sd = env.backend.sensordata.float()
    acc = env.backend.index.accel
    return {**rb, "accel": sd[:, acc.start : acc.stop]}


def test_warp_and_rollout_agree_for_60_control_steps(lib):
    cfg = EnvConfig(num_envs=8, nthread=1, seed=5)  # randomisation, pushes, noise: all on
    cpu = M3imicEnv(cfg, lib)
    # graph=True: each control step replays one captured graph, as on a GPU (warp replays on CPU too)
    backend = physics.MujocoWarpBackend(
        cfg.num_envs, device="cpu", randomization=physics.Randomization(), seed=cfg.seed, graph=True
    )
    gpu_path = M3imicEnv(dataclasses.replace(cfg, physics_backend="warp"), lib, backend=backend)
    try:
        assert isinstance(gpu_path.backend, physics.MujocoWarpBackend)
        assert gpu_path.backend.qpos.dtype == torch.float32  # the warp arrays themselves
        # the same robots: randomised model fields drawn from one seed
        for name in ("geom_friction", "body_mass", "body_ipos"):
            want = np.stack([getattr(m, name) for m in cpu.backend.models])
            got = gpu_path.backend.model_field(name)
            np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-7)
        assert np.ptp([m.body_mass[1] for m in cpu.backend.models]) > 0.0
        g = torch.Generator().manual_seed(0)
        worst = dict.fromkeys(TOLERANCE, 0.0)
        resets = 0
        contact_seen = 0.0
        for k in range(STEPS):
            act = 0.5 * torch.randn(
                cfg.num_envs, 29, generator=g
            )  # falls, resets and pushes follow
            _, r_cpu, d_cpu, _ = cpu.step(act)
            _, r_wp, d_wp, _ = gpu_path.step(act)
            assert torch.equal(d_cpu, d_wp), f"step {k}: episodes ended differently"
            torch.testing.assert_close(r_wp, r_cpu, atol=1e-3, rtol=1e-3)
            a, b = _state(cpu), _state(gpu_path)
            for key in TOLERANCE:
                worst[key] = max(worst[key], (a[key] - b[key]).abs().max().item())
            resets += int(d_cpu.sum())
            contact_seen = max(contact_seen, a["contact_force"].norm(dim=-1).max().item())
        assert backend._graph is not None
        assert all(worst[k] <= TOLERANCE[k] for k in TOLERANCE), worst
        assert resets > 0 and contact_seen > 1.0  # the comparison went through resets and contacts
        # standing on the floor: contacts hold the base up (it would fall ~5 m in a second)
        assert (b["body_pos"][:, 0, 2] > 0.3).all()
    finally:
        cpu.close()
        gpu_path.close()


def test_warp_contact_budget_overflow_is_an_error():
    backend = physics.MujocoWarpBackend(2, device="cpu", nconmax=1)
    with pytest.raises(physics.PhysicsOverflowError, match="nconmax 1"):
        backend.step(backend.qpos[:, backend.index.qpos_adr].clone())


def test_one_training_iteration_on_the_warp_backend(tmp_path):
    ds = make_tiny_dataset(tmp_path / "ds")
    cfg = train.TrainConfig(
        dataset=str(ds), split="train", run_dir=str(tmp_path / "run"), iterations=1
    )
    cfg.env = EnvConfig(num_envs=4, physics_backend="warp")
    cfg.ppo.num_steps_per_env = 6
    cfg.ppo.num_mini_batches = 2
    cfg.ppo.num_learning_epochs = 1
    cfg.ppo.ae_epochs = 1
    cfg.to_yaml(tmp_path / "cfg.yaml")
    assert train.main(["--config", str(tmp_path / "cfg.yaml")]) == 0
    ck = torch.load(tmp_path / "run" / "model_0.pt", weights_only=False)
    assert ck["infos"]["config"]["env"]["physics_backend"] == "warp"
    weights = ck["actor_state_dict"]
    assert all(torch.isfinite(v).all() for v in weights.values())
    fresh = train.M3imicRunner  # the update moved the weights away from a fresh start's
    env, _ = train.build(cfg)
    try:
        init = fresh(env, cfg, None).alg.actor.state_dict()
    finally:
        env.close()
    moved = [
        k for k, v in weights.items() if v.dtype.is_floating_point and not torch.equal(v, init[k])
    ]
    assert any("mlp" in k for k in moved), moved
