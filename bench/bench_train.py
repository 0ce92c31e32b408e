#!/usr/bin/env python3
"""Training throughput: full loop (rollout + PPO/autoencoder update) beside raw physics.

Both are measured in the same run on the same scene and number of
instances: (a) raw ``mujoco.rollout`` stepping (4 physics steps per control
step, no policy, no Python per-step work), (b) the environment's rollout
phase with the policy, (c) the whole training iteration under five update
settings (the method's fp32 update on one thread; bf16 autocast for the
autoencoder; two update threads; fewer autoencoder epochs; the autoencoder on
one of PPO's mini-batches per epoch, ``ppo.ae_mini_batches``). Prints
env-steps/s and the ratios, then the ceiling the networks themselves set:
multiply-adds per sample of one update at the GEMM rate measured on this
CPU, against physics core-time per sample. Besides the ratio to (a), each
loop prints the share of its wall time spent inside the physics backend
(the robots there walk, fall and reset, which costs more per step than the
standing robots of (a)). The README records them.

    python bench/bench_train.py [--num-envs 64] [--iterations 3] [--dataset data/m3imic_dataset]

``--backend warp`` instead measures the MuJoCo Warp physics (``env.physics_backend=warp``, on
``--device``: cuda when there is one, else warp's CPU device) beside the CPU backend in one run:
raw physics, env rollout with the policy and the full loop (the training defaults' update) for
each ``--num-envs`` on warp and for ``--cpu-num-envs`` on ``mujoco.rollout``:

    python bench/bench_train.py --backend warp --num-envs 1024 4096 8192 --cpu-num-envs 256
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
import torch


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--num-envs", type=int, nargs="+", default=[64])
    ap.add_argument("--backend", choices=("rollout", "warp"), default="rollout")
    ap.add_argument(
        "--device", default="auto", help="--backend warp: where warp runs (auto/cuda/cpu)"
    )
    ap.add_argument(
        "--cpu-num-envs",
        type=int,
        default=0,
        help="--backend warp: envs of the CPU backend's columns (0: the first --num-envs, at most 256)",
    )
    ap.add_argument("--iterations", type=int, default=3)
    ap.add_argument("--dataset", default="data/m3imic_dataset")
    ap.add_argument("--clips", default="amp_WalkandRun_*")
    ap.add_argument(
        "--ae-epochs", type=int, default=2, help="autoencoder epochs of the last, reduced setting"
    )
    a = ap.parse_args()
    torch.set_num_threads(1)
    if a.backend == "warp":
        compare_backends(a)
        return
    if len(a.num_envs) != 1:
        ap.error("--backend rollout takes one --num-envs")
    a.num_envs = a.num_envs[0]

    from m3imic_core import robot
    from m3imic_train.algorithm import bf16_is_fast
    from m3imic_train.config import TrainConfig
    from m3imic_train.physics import MujocoRolloutBackend
    from m3imic_train.train import M3imicRunner, build

    N = a.num_envs
    # (a) raw physics
    backend = MujocoRolloutBackend(N, nthread=2)
    ctrl = np.tile(robot.DEFAULT_JOINT_POS, (N, 1))
    backend.step(ctrl)
    steps = 100
    t = time.perf_counter()
    for _ in range(steps):
        backend.step(ctrl)
    raw = N * steps / (time.perf_counter() - t)
    backend.close()

    # (b, c) the training loop
    cfg = TrainConfig(dataset=a.dataset, clips=[a.clips], run_dir="/tmp/bench_train_run")
    cfg.env.num_envs = N
    env, lib = build(cfg)
    runner = M3imicRunner(env, cfg, None)
    alg = runner.alg
    runner.learn(1)  # warm-up
    # time spent inside the physics backend during the loop: the robots walk, fall and get reset there,
    # which costs more per step than the standing robots of (a)
    physics_s = [0.0]
    backend_step = env.backend.step

    def timed_step(*args, **kw):
        t0 = time.perf_counter()
        out = backend_step(*args, **kw)
        physics_s[0] += time.perf_counter() - t0
        return out

    env.backend.step = timed_step
    T = cfg.ppo.num_steps_per_env
    obs = env.get_observations()
    physics_s[0] = 0.0
    t = time.perf_counter()
    with torch.inference_mode():
        for _ in range(T):
            obs, *_ = env.step(alg.act(obs))
    el = time.perf_counter() - t
    rollout, rollout_physics_share = N * T / el, physics_s[0] / el
    alg.storage.clear()
    alg.transition.clear()

    # the same loop under each update setting, side by side (same env, same weights)
    settings = [  # label, autoencoder epochs, autoencoder mini-batches, bf16 autoencoder, update threads
        ("method: AE 5 epochs, fp32, 1 thread", 5, 0, False, 1),
        ("AE 5 epochs, bf16 AE, 1 thread", 5, 0, True, 1),
        ("AE 5 epochs, bf16 AE, 2 threads", 5, 0, True, 2),
        (f"AE {a.ae_epochs} epochs, bf16 AE, 2 threads", a.ae_epochs, 0, True, 2),
        (
            f"AE {a.ae_epochs} epochs of 1 of {cfg.ppo.num_mini_batches} mini-batches, 2 threads",
            a.ae_epochs,
            1,
            True,
            2,
        ),
    ]
    full, share = {}, {}
    for label, epochs, mini_batches, bf16, threads in settings:
        alg.ae_epochs, alg.ae_mixed_precision, alg.update_threads = (
            epochs,
            bf16 and bf16_is_fast("cpu"),
            threads,
        )
        alg.ae_mini_batches = mini_batches or cfg.ppo.num_mini_batches
        physics_s[0] = 0.0
        t = time.perf_counter()
        runner.learn(a.iterations)
        el = time.perf_counter() - t
        full[label], share[label] = N * T * a.iterations / el, physics_s[0] / el
    env.close()

    # the floor the networks set: multiply-adds per sample of one update, at the GEMM rate measured here
    macs_ppo, macs_ae = update_macs(alg, cfg.ppo.num_learning_epochs, 5)
    gflops = {dt: gemm_gflops(dt) for dt in (torch.float32, torch.bfloat16)}
    core_ms_physics = 2 * 1e3 / raw  # physics ran on 2 threads
    core_ms_update = (
        2 * macs_ppo / gflops[torch.float32] / 1e6 + 2 * macs_ae / gflops[torch.bfloat16] / 1e6
    )
    ceiling = core_ms_physics / (core_ms_physics + core_ms_update)

    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}"
    )
    print(
        f"envs: {N}, steps/iteration: {N * T}, PPO {cfg.ppo.num_learning_epochs} epochs x {cfg.ppo.num_mini_batches} mini-batches"
    )
    print(
        "                                                   env-steps/s  ratio to (a)  physics share of the loop"
    )
    print(f"(a) raw physics (mujoco.rollout, 2 threads, standing) : {raw:8.0f}   1.00")
    print(
        f"(b) env rollout with policy                           : {rollout:8.0f}   {rollout / raw:.2f}"
        f"          {rollout_physics_share:.2f}"
    )
    for label, v in full.items():
        print(f"(c) full loop, {label:38s}: {v:8.0f}   {v / raw:.2f}          {share[label]:.2f}")
    print(
        f"GEMM rate (384x1260 @ 1260x512, 1 thread): fp32 {gflops[torch.float32]:.0f} GFLOP/s, "
        f"bf16 {gflops[torch.bfloat16]:.0f} GFLOP/s"
    )
    print(
        f"update work per sample: PPO {macs_ppo / 1e6:.1f} M multiply-adds, autoencoder (5 epochs) {macs_ae / 1e6:.1f} M"
    )
    print(
        f"core-ms per sample: physics {core_ms_physics:.3f}, update at the GEMM rate {core_ms_update:.3f} "
        f"-> ceiling of the full loop with the method's epochs: {ceiling:.2f} of raw physics"
    )


def measure(backend: str, n: int, device: str, a) -> dict[str, float]:
    """Env-steps/s of raw physics (standing robots), the env rollout with the policy and the full
    training loop (the training defaults), and each loop's share of time inside the backend."""
    from m3imic_core import robot
    from m3imic_train.config import TrainConfig
    from m3imic_train.physics import make_backend
    from m3imic_train.train import M3imicRunner, build

    dev = device if backend == "warp" else "cpu"
    sync = torch.cuda.synchronize if dev.startswith("cuda") else (lambda: None)
    t0 = time.perf_counter()
    b = make_backend(backend, n, device=dev, nthread=2)
    ctrl = torch.as_tensor(np.tile(robot.DEFAULT_JOINT_POS, (n, 1)), device=b.device)
    b.step(ctrl)  # warp: loads (or compiles) its kernels, captures the CUDA graph
    sync()
    start_s = time.perf_counter() - t0
    steps = 100
    t = time.perf_counter()
    for _ in range(steps):
        b.step(ctrl)
    sync()
    raw = n * steps / (time.perf_counter() - t)
    b.close()

    cfg = TrainConfig(
        dataset=a.dataset, clips=[a.clips], run_dir="/tmp/bench_train_run", device=dev
    )
    cfg.env.num_envs, cfg.env.physics_backend = n, backend
    env, _ = build(cfg)
    runner = M3imicRunner(env, cfg, None)
    runner.learn(1)  # warm-up
    physics_s = [0.0]
    backend_step = env.backend.step

    def timed_step(*args, **kw):
        t0 = time.perf_counter()
        out = backend_step(*args, **kw)
        sync()
        physics_s[0] += time.perf_counter() - t0
        return out

    env.backend.step = timed_step
    T = cfg.ppo.num_steps_per_env
    obs = env.get_observations()
    t = time.perf_counter()
    with torch.inference_mode():
        for _ in range(T):
            obs, *_ = env.step(runner.alg.act(obs.to(runner.device)).to(env.device))
    sync()
    el = time.perf_counter() - t
    rollout, rollout_share = n * T / el, physics_s[0] / el
    runner.alg.storage.clear()
    runner.alg.transition.clear()
    physics_s[0] = 0.0
    t = time.perf_counter()
    runner.learn(a.iterations)
    sync()
    el = time.perf_counter() - t
    full, full_share = n * T * a.iterations / el, physics_s[0] / el
    env.close()
    return {
        "start_s": start_s,
        "raw": raw,
        "rollout": rollout,
        "rollout_share": rollout_share,
        "full": full,
        "full_share": full_share,
    }


def compare_backends(a) -> None:
    device = a.device
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    cpu_n = a.cpu_num_envs or min(a.num_envs[0], 256)
    cols = [("rollout", cpu_n, "cpu")] + [("warp", n, device) for n in a.num_envs]
    res = {c: measure(c[0], c[1], c[2], a) for c in cols}
    base = res[cols[0]]["full"]
    gpu = (
        torch.cuda.get_device_name()
        if device.startswith("cuda")
        else "none (warp on its CPU device)"
    )
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"torch {torch.__version__}, GPU: {gpu}"
    )
    print(
        "backend   device  envs   start s  raw physics  env rollout (share)  full loop (share)  full / CPU full"
    )
    for (name, n, dev), r in res.items():
        print(
            f"{name:8s}  {dev:6s} {n:5d}  {r['start_s']:7.1f}  {r['raw']:11.0f}  "
            f"{r['rollout']:11.0f} ({r['rollout_share']:.2f})  {r['full']:9.0f} ({r['full_share']:.2f})"
            f"  {r['full'] / base:14.2f}"
        )


def linear_macs(module: torch.nn.Module) -> int:
    return sum(
        m.in_features * m.out_features for m in module.modules() if isinstance(m, torch.nn.Linear)
    )


def update_macs(alg, ppo_epochs: int, ae_epochs: int) -> tuple[float, float]:
    """Multiply-adds per sample: PPO (actor + critic forward and backward = 3x forward, every epoch) and
    the autoencoder loss (3 encoders, 3 decoders, 2 more robot decodes for consistency; x3 for backward)."""
    ae = alg.ae
    ppo = 3 * (linear_macs(alg.actor.mlp) + linear_macs(alg.critic.mlp)) * ppo_epochs
    enc = sum(linear_macs(e) for e in ae.encoders.values())
    dec = sum(linear_macs(d) for d in ae.decoders.values()) + 2 * linear_macs(ae.decoders["robot"])
    return float(ppo), float(3 * (enc + dec) * ae_epochs)


def gemm_gflops(dtype: torch.dtype, reps: int = 200) -> float:
    x, w = torch.randn(384, 1260, dtype=dtype), torch.randn(512, 1260, dtype=dtype)
    for _ in range(5):
        x @ w.T
    t = time.perf_counter()
    for _ in range(reps):
        x @ w.T
    return 2 * 384 * 1260 * 512 * reps / (time.perf_counter() - t) / 1e9


if __name__ == "__main__":
    main()
