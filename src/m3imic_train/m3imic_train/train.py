"""``m3imic-train``: train the M3imic policy with rsl-rl's on-policy runner.

Checkpoints (``model_<iteration>.pt``, written atomically) hold the actor
(with the autoencoder), critic, both optimizers, the observation
normalisers, the curriculum state and RNG, and the iteration; ``--resume``
continues from the newest one exactly. SIGINT/SIGTERM save a checkpoint
before exiting. TensorBoard logs (every loss and reward term, episode
length, curriculum, steps/s) go to the run folder, with ``config.yaml``.

Under ``torchrun --nproc_per_node N m3imic-train ...`` the N processes train
one policy (rsl-rl's multi-GPU mode): each rank steps its own
``env.num_envs`` environments with its own curriculum and seed
``env.seed + rank``, gradients (PPO's and the autoencoder's) are averaged
over the ranks, and rank 0 alone logs and writes the checkpoints.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import pickle
import signal
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
import yaml
from rsl_rl.runners import OnPolicyRunner

from m3imic_core import layout
from m3imic_train.checkpoints import latest_checkpoint, prune_checkpoints, safe_torch_load
from m3imic_train.config import TrainConfig
from m3imic_train.env import M3imicEnv
from m3imic_train.motion_library import DatasetError, MotionLibrary
from m3imic_train.widen import FIRST_LAYER, widen_actor_inputs, widen_optimizer_state


class M3imicRunner(OnPolicyRunner):
    """OnPolicyRunner that also checkpoints the environment (curriculum, RNG) and config."""

    def __init__(self, env: M3imicEnv, cfg: TrainConfig, log_dir: str | None):
        self.train_cfg = cfg
        super().__init__(env, cfg.rsl_rl_cfg(), log_dir=log_dir, device=resolve_device(cfg.device))

    def _configure_multi_gpu(self) -> None:
        """rsl-rl's torchrun set-up, with the process group's backend following the device.

        rsl-rl always asks for NCCL and a ``cuda:<LOCAL_RANK>`` device; a CPU learner gets gloo
        here (the tests run two CPU ranks), a CUDA one NCCL on its local rank's GPU as before.
        """
        rank, local_rank, world = distributed_ranks()
        if world <= 1 or torch.device(self.device).type == "cuda":
            super()._configure_multi_gpu()
            return
        self.gpu_world_size, self.is_distributed = world, True
        self.gpu_local_rank, self.gpu_global_rank = local_rank, rank
        self.cfg["multi_gpu"] = {"global_rank": rank, "local_rank": local_rank, "world_size": world}
        if not torch.distributed.is_initialized():
            torch.distributed.init_process_group(backend="gloo", rank=rank, world_size=world)

    def save(self, path: str, infos: dict | None = None) -> None:
        infos = {"env": self.env.state_dict(), "config": _asdict(self.train_cfg), **(infos or {})}
        saved = self.alg.save()
        saved["iter"] = self.current_learning_iteration
        saved["infos"] = infos
        d = os.path.dirname(path) or "."
        fd, tmp = tempfile.mkstemp(suffix=".pt.tmp", dir=d)
        os.close(fd)
        try:
            torch.save(saved, tmp)
            os.replace(tmp, path)
        finally:
            Path(tmp).unlink(missing_ok=True)
        prune_checkpoints(Path(d), self.train_cfg.keep_last, self.train_cfg.keep_every)

    #: (mean, var) of the optional proprioception inputs, in layout order; a checkpoint's or warm
    #: start's narrower actor gains the last of them (:mod:`.widen`)
    widen_stats: tuple[torch.Tensor, torch.Tensor] | None = None

    def with_action_prior(self, loaded: dict) -> dict:
        """``loaded`` with the action prior's buffers this run's actor has and it lacks (a run that
        adds the prior to weights trained without it), its weight at 0, where the ramp starts."""
        actor = getattr(self.alg, "_raw_actor", self.alg.actor)
        missing = {
            k: v
            for k, v in actor.state_dict().items()
            if k.startswith("prior_") and k not in loaded["actor_state_dict"]
        }
        if not missing:
            return loaded
        print("m3imic-train: the action prior starts at weight 0 and ramps up")
        return {**loaded, "actor_state_dict": {**loaded["actor_state_dict"], **missing}}

    def widened(self, loaded: dict) -> dict:
        """``loaded`` (a checkpoint or a warm start) with its actor, and the optimizer's moments of its
        first layer if it has them, widened to this run's actor inputs (a resume or warm start of
        fewer options for a run that adds one). Options append in layout order, so a narrower actor
        lacks the last ones: it has the root motion and lacks the anchor error, or lacks both."""
        actor = getattr(self.alg, "_raw_actor", self.alg.actor)  # the module the optimizer holds
        first = actor.state_dict()[FIRST_LAYER]
        old_in, new_in = loaded["actor_state_dict"][FIRST_LAYER].shape[1], first.shape[1]
        if old_in == new_in:
            return loaded
        mean, var = self.widen_stats
        extra = new_in - old_in
        if not 0 < extra <= mean.shape[0]:
            raise ValueError(
                f"cannot widen {old_in} actor inputs to {new_in}: the options add {mean.shape[0]}"
            )
        mean, var = mean[-extra:], var[-extra:]
        out = {
            **loaded,
            "actor_state_dict": widen_actor_inputs(loaded["actor_state_dict"], new_in, mean, var),
        }
        zero = "new weights zero"
        if "optimizer_state_dict" in loaded:
            params = [p for g in self.alg.optimizer.param_groups for p in g["params"]]
            index = next(i for i, p in enumerate(params) if p is actor.get_parameter(FIRST_LAYER))
            out["optimizer_state_dict"] = widen_optimizer_state(
                loaded["optimizer_state_dict"], index, old_in, new_in
            )
            zero = "new weights and moments zero"
        print(
            f"m3imic-train: the actor widened from {old_in} to {new_in} inputs "
            f"(the last {extra} optional inputs; {zero})"
        )
        return out

    def load(
        self,
        path: str,
        load_cfg: dict | None = None,
        strict: bool = True,
        map_location: str | None = None,
    ):
        # read as data only (rsl-rl's own load unpickles with weights_only=False)
        loaded = self.with_action_prior(safe_torch_load(path))
        if self.widen_stats is not None:
            loaded = self.widened(loaded)
        if self.alg.load(loaded, load_cfg, strict):
            self.current_learning_iteration = loaded["iter"]
        infos = loaded["infos"]
        if infos and "env" in infos:
            self.env.load_state_dict(infos["env"])
            rank = distributed_ranks()[0]
            if rank > 0:
                # the checkpoint holds rank 0's env RNG: the other ranks must not replay its draws
                seq = np.random.SeedSequence(
                    [self.train_cfg.env.seed, rank, self.current_learning_iteration]
                )
                self.env.gen.manual_seed(int(seq.generate_state(1, np.uint64)[0] >> 1))
        # the checkpoint was written after iteration `iter` completed
        self.current_learning_iteration += 1
        return infos


def distributed_ranks() -> tuple[int, int, int]:
    """(global rank, local rank, world size) as torchrun sets them (``RANK``, ``LOCAL_RANK``,
    ``WORLD_SIZE``); (0, 0, 1) outside torchrun. rsl-rl's runner reads the same variables."""
    return (
        int(os.environ.get("RANK", "0")),
        int(os.environ.get("LOCAL_RANK", "0")),
        int(os.environ.get("WORLD_SIZE", "1")),
    )


def resolve_device(name: str) -> str:
    """``cpu``, ``cuda[:k]`` or ``auto`` (cuda when there is one) -> the learner's torch device.

    With the ``rollout`` physics only the learner (policy, critic, autoencoder, PPO storage and
    update) moves and rsl-rl's runner carries observations and actions across; the ``warp``
    physics and the environment run on this device too. Under torchrun a CUDA device is the
    local rank's GPU (``cuda:<LOCAL_RANK>``), as rsl-rl requires.
    """
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(
            f"device {name!r}: this torch build / machine has no CUDA device (use cpu or auto)"
        )
    if name != "cpu" and not name.startswith("cuda"):
        raise ValueError(f"device {name!r}: choose cpu, cuda, cuda:<k> or auto")
    _, local_rank, world = distributed_ranks()
    if world > 1 and name.startswith("cuda"):
        return f"cuda:{local_rank}"
    return name


def _asdict(cfg: TrainConfig) -> dict:
    from dataclasses import asdict

    return asdict(cfg)


def build(cfg: TrainConfig, split: str | None = None) -> tuple[M3imicEnv, MotionLibrary]:
    torch.set_num_threads(cfg.torch_threads)
    torch.manual_seed(cfg.seed)
    device = resolve_device(cfg.device)
    physics_device = device if cfg.env.physics_backend == "warp" else "cpu"
    lib = MotionLibrary.from_folder(
        cfg.dataset,
        split=split or cfg.split,
        max_clips=cfg.max_clips or None,
        names=cfg.clips or None,
        device=physics_device,
    )
    rank = distributed_ranks()[0]
    env_cfg = dataclasses.replace(cfg.env, seed=cfg.env.seed + rank) if rank else cfg.env
    env = M3imicEnv(env_cfg, lib, physics_device=physics_device)
    return env, lib


def _apply_overrides(cfg_dict: dict, items: list[str]) -> dict:
    for item in items:
        if "=" not in item:
            raise SystemExit(f"--set expects key=value, got {item!r}")
        key, value = item.split("=", 1)
        node = cfg_dict
        parts = key.split(".")
        for p in parts[:-1]:
            if p not in node or not isinstance(node[p], dict):
                raise SystemExit(f"--set {key}: unknown section {p!r}")
            node = node[p]
        if parts[-1] not in node:
            raise SystemExit(f"--set {key}: unknown key {parts[-1]!r} (known: {sorted(node)})")
        node[parts[-1]] = yaml.safe_load(value)
    return cfg_dict


def parse_config(argv: list[str] | None) -> tuple[TrainConfig, argparse.Namespace]:
    ap = argparse.ArgumentParser(prog="m3imic-train", description=__doc__.split("\n")[0])
    ap.add_argument("--config", help="YAML config (defaults: the method's values)")
    ap.add_argument("--dataset", help="dataset folder (m3imic-data build output)")
    ap.add_argument("--run-dir", help="output folder for checkpoints and TensorBoard logs")
    ap.add_argument("--iterations", type=int, help="total PPO iterations of the run")
    ap.add_argument("--num-envs", type=int)
    ap.add_argument(
        "--resume", action="store_true", help="continue from the newest checkpoint in --run-dir"
    )
    ap.add_argument(
        "--init-from",
        metavar="WARM_START",
        help="start a new run from the weights of a warm-start file (m3imic-export --warm-start): "
        "actor, autoencoder, critic and normalisers; fresh optimizers, curriculum and counters",
    )
    ap.add_argument(
        "--init-actor-from",
        metavar="POLICY",
        help="with --init-from: take the actor's encoders, normaliser and MLP from this exported policy "
        "(e.g. the shipped default.safetensors), the rest from the warm start",
    )
    ap.add_argument(
        "--action-std",
        type=float,
        metavar="STD",
        help="with --init-from: start with this action noise std (rad, every joint) instead of the "
        "warm start's (lowering it 0.42 -> 0.2 made loco_v6; docs/training_log.md)",
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override any config entry, e.g. --set env.randomize=false",
    )
    a = ap.parse_args(argv)
    from dataclasses import asdict

    if a.resume and a.run_dir and (Path(a.run_dir) / "config.yaml").is_file() and not a.config:
        base = TrainConfig.from_yaml(Path(a.run_dir) / "config.yaml")
    elif a.config:
        base = TrainConfig.from_yaml(a.config)
    else:
        base = TrainConfig()
    d = asdict(base)
    if a.dataset:
        d["dataset"] = a.dataset
    if a.run_dir:
        d["run_dir"] = a.run_dir
    if a.iterations is not None:
        d["iterations"] = a.iterations
    if a.num_envs is not None:
        d["env"]["num_envs"] = a.num_envs
    d = _apply_overrides(d, a.set)
    return TrainConfig.from_dict(d), a


def read_warm_start(path: str, policy: str | None = None, action_std: float | None = None) -> dict:
    """The weights ``--init-from`` names, with the actor's from an exported ``policy`` and the action
    noise set to ``action_std`` if given; read before anything is written, so that a bad file leaves
    no run folder behind."""
    try:
        warm = safe_torch_load(path)
        if (
            not isinstance(warm, dict)
            or "actor_state_dict" not in warm
            or "critic_state_dict" not in warm
        ):
            raise ValueError(
                "not a warm-start file (m3imic-export --warm-start): no actor/critic weights"
            )
    except (OSError, RuntimeError, pickle.UnpicklingError, ValueError) as e:
        raise ValueError(f"cannot warm-start from {path}: {e}") from None
    if policy:
        from m3imic_train.export import actor_state_from_policy

        warm["actor_state_dict"] = actor_state_from_policy(policy, warm["actor_state_dict"])
    if action_std is not None:
        key = "distribution.log_std_param"
        if key not in warm["actor_state_dict"]:
            raise ValueError(
                f"cannot set the action std: {path} has no {key} (not a log-std actor)"
            )
        old = warm["actor_state_dict"][key]
        warm["actor_state_dict"][key] = torch.full_like(old, math.log(action_std))
    return warm


#: the anchor error's normaliser start: zero mean and a spread of the drift a policy keeps, well
#: inside the drift termination (1 m in the generalist's config)
ANCHOR_ERROR_START_STD = 0.2  # m


def option_stats(lib: MotionLibrary, cfg: TrainConfig) -> tuple[torch.Tensor, torch.Tensor] | None:
    """Mean and variance of the chosen optional proprioception terms (with their observation noise),
    in layout order: the normaliser's start for the inputs a widened actor gains; None for none.
    The root motion's come from the training motions; the anchor error's is a prior, since it
    depends on the policy."""

    def noise_var(name: str) -> float:  # of the uniform noise the env adds
        return layout.PROPRIOCEPTION_NOISE[name] ** 2 / 3.0 if cfg.env.observation_noise else 0.0

    means, variances = [], []
    if cfg.env.reference_root_motion:
        feat = lib.root_motion_feat.double()
        reps = layout.HORIZON  # every window frame has the per-frame statistics
        means.append(feat.mean(dim=0).repeat(reps))
        variances.append((feat.var(dim=0) + noise_var(layout.ROOT_MOTION_TERM[0])).repeat(reps))
    if cfg.env.anchor_position_error:
        n = layout.ANCHOR_ERROR_TERM[1]
        means.append(torch.zeros(n, dtype=torch.float64))
        variances.append(
            torch.full((n,), ANCHOR_ERROR_START_STD**2 + noise_var(layout.ANCHOR_ERROR_TERM[0]))
        )
    if not means:
        return None
    return torch.cat(means).float(), torch.cat(variances).float()


def main(argv: list[str] | None = None) -> int:
    try:
        cfg, args = parse_config(argv)
    except ValueError as e:
        print(f"m3imic-train: {e}", file=sys.stderr)
        return 2
    run_dir = Path(cfg.run_dir)
    ckpt = latest_checkpoint(run_dir) if args.resume else None
    if args.init_actor_from and not args.init_from:
        print(
            "m3imic-train: --init-actor-from needs --init-from (the warm start that gives critic and decoders)",
            file=sys.stderr,
        )
        return 2
    if args.action_std is not None and (not args.init_from or not 0.0 < args.action_std < 10.0):
        print(
            f"m3imic-train: --action-std {args.action_std}: needs --init-from and a std in (0, 10) rad",
            file=sys.stderr,
        )
        return 2
    if args.resume and ckpt is None:
        print(
            f"m3imic-train: --resume given but {run_dir} has no model_*.pt; starting fresh",
            file=sys.stderr,
        )
    if not args.resume and latest_checkpoint(run_dir) is not None:
        print(
            f"m3imic-train: {run_dir} already has checkpoints; pass --resume or another --run-dir",
            file=sys.stderr,
        )
        return 2
    try:
        warm = None
        if ckpt is None and args.init_from:
            warm = read_warm_start(args.init_from, args.init_actor_from, args.action_std)
        resolve_device(cfg.device)
        env, lib = build(cfg)
    except (DatasetError, ValueError) as e:
        print(f"m3imic-train: {e}", file=sys.stderr)
        return 2
    rank0 = distributed_ranks()[0] == 0
    run_dir.mkdir(parents=True, exist_ok=True)
    if rank0:
        cfg.to_yaml(run_dir / "config.yaml")
    print(
        f"m3imic-train: {lib.num_clips} clips, {lib.num_frames} frames ({lib.num_frames / 50 / 60:.1f} min), "
        f"{lib.num_segments} segments, {cfg.env.num_envs} envs -> {run_dir}"
    )
    runner = M3imicRunner(env, cfg, str(run_dir))
    runner.widen_stats = option_stats(lib, cfg)
    if ckpt is not None:
        try:
            runner.load(str(ckpt))
        except ValueError as e:
            env.close()
            print(f"m3imic-train: cannot resume: {e}", file=sys.stderr)
            return 2
        print(f"m3imic-train: resumed from {ckpt} at iteration {runner.current_learning_iteration}")
    elif warm is not None:
        try:
            warm = runner.with_action_prior(warm)
            if runner.widen_stats is not None:
                warm = runner.widened(warm)
            runner.alg.load(warm, {"actor": True, "critic": True}, strict=True)
        except (KeyError, RuntimeError) as e:
            env.close()
            print(f"m3imic-train: cannot warm-start from {args.init_from}: {e}", file=sys.stderr)
            return 2
        runner.alg.lr_warmup_updates = cfg.ppo.warm_start_lr_ramp
        print(
            f"m3imic-train: weights from {args.init_from} (trained {warm.get('iter', '?')} iterations); "
            f"learning rates ramp up over {cfg.ppo.warm_start_lr_ramp} updates"
        )
    remaining = cfg.iterations - runner.current_learning_iteration
    if remaining <= 0:
        print(
            f"m3imic-train: run already has {runner.current_learning_iteration} iterations (target {cfg.iterations})"
        )
        return 0

    def _stop(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _stop)
    t0 = time.time()
    try:
        runner.learn(remaining)
    except KeyboardInterrupt:
        if not rank0:  # torchrun signals every rank; one checkpoint, written by rank 0
            return 130
        path = run_dir / f"model_{runner.current_learning_iteration}.pt"
        runner.save(str(path))
        print(f"m3imic-train: interrupted; saved {path} (resume with --resume --run-dir {run_dir})")
        return 130
    finally:
        env.close()
    print(f"m3imic-train: done, {remaining} iterations in {time.time() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
