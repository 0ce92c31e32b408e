"""``m3imic-export``: checkpoint -> the one deployment artifact the policy node loads.

The artifact (``m3imic_core.artifact``) holds the weights of
:class:`m3imic_train.models.DeployedPolicy` — the three modality encoders,
the proprioception normaliser and the actor mean — as safetensors, with the
robot facts and observation layout this code was trained with, the
interface and the provenance (checkpoint, iteration, dataset, config) as
JSON metadata: data only, nothing in it runs when it is loaded.

Checkpoints and warm starts are read with ``torch.load(weights_only=True)``
(tensors, numbers, strings, lists and dicts; a pickle that asks for anything
else is refused). ``--from-torchscript`` converts a format-1 artifact (a
TorchScript archive): loading that runs code from the file, so convert only
files you trust.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch
from tensordict import TensorDict

from m3imic_core import artifact, layout
from m3imic_train.checkpoints import latest_checkpoint, safe_torch_load
from m3imic_train.config import NETWORK_SIZES, PRIOR_JOINTS, TrainConfig
from m3imic_train.models import DeployedPolicy, M3imicActor, actor_key


def dummy_observations(
    batch: int = 1, reference_root_motion: bool = False, anchor_position_error: bool = False
) -> TensorDict:
    """Zero observations with the training groups' sizes (to build networks)."""
    return TensorDict(
        {
            "ref_robot": torch.zeros(batch, layout.WINDOW_DIMS["robot"]),
            "ref_human": torch.zeros(batch, layout.WINDOW_DIMS["human"]),
            "ref_ee": torch.zeros(batch, layout.WINDOW_DIMS["ee"]),
            "proprio": torch.zeros(
                batch, layout.proprioception_dim(reference_root_motion, anchor_position_error)
            ),
            "privileged": torch.zeros(batch, layout.PRIVILEGED_DIM),
        },
        batch_size=[batch],
    )


def load_checkpoint(path: str | Path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such checkpoint")
    ckpt = safe_torch_load(path)
    if not isinstance(ckpt, dict) or "actor_state_dict" not in ckpt:
        raise ValueError(f"{path}: not an m3imic-train checkpoint (no actor_state_dict)")
    return ckpt


def _run_and_name(path: Path) -> str:
    """``run_folder/model_<it>.pt``, as the provenance names a checkpoint (averages may mix runs)."""
    return f"{path.resolve().parent.name}/{path.name}"


def averaged_actor_state(
    actors: list[tuple[Path, dict[str, torch.Tensor]]], weights: list[float] | None = None
) -> dict[str, torch.Tensor]:
    """The average of several checkpoints' actor weights and observation-normaliser statistics,
    given as ``(path, actor_state_dict)`` pairs; the last is the one the others are checked against.
    ``weights`` (one per pair, normalised here; default uniform) make it a weighted average.

    Successive PPO checkpoints of one run scatter around the policy the run is converging to (here
    evaluated success swung by 15 points within 200 iterations); their average is a point estimate of
    it (stochastic weight averaging). Only checkpoints of the same network can be averaged: a tensor
    that is missing or of another shape is refused with the file that differs. Integer tensors (the
    normaliser's count) are taken from the last checkpoint.

    Weighted, it also interpolates between a run and its continuation: ``loco_v7`` is ``loco_v6``
    resumed with one more termination, and a tenth of ``loco_v6`` in the mix kept most of
    ``loco_v7``'s E_vel and won back most of ``loco_v6``'s success (docs/training_log.md, "Even starts,
    1024 episodes, and interpolating two runs")."""
    w = (
        torch.ones(len(actors))
        if weights is None
        else torch.as_tensor(weights, dtype=torch.float64)
    )
    if w.shape != (len(actors),) or not torch.isfinite(w).all() or (w < 0).any() or w.sum() <= 0:
        raise ValueError(
            f"weights {list(map(float, w.flatten()))}: need {len(actors)} finite, non-negative "
            "numbers, not all zero (one per checkpoint)"
        )
    w = (w / w.sum()).float()
    last, ref = actors[-1]
    states = [st for _, st in actors]
    for p, st in actors:
        if st.keys() != ref.keys():
            raise ValueError(
                f"{p}: actor tensors {sorted(st.keys() ^ ref.keys())} differ from {last}"
            )
        bad = [k for k in ref if st[k].shape != ref[k].shape]
        if bad:
            raise ValueError(
                f"{p}: actor tensor {bad[0]} is {tuple(st[bad[0]].shape)}, "
                f"{tuple(ref[bad[0]].shape)} in {last}: not the same network"
            )
    return {
        k: torch.einsum("n,n...->...", w.to(t.dtype), torch.stack([st[k] for st in states]))
        if t.is_floating_point()
        else t
        for k, t in ref.items()
    }


def actor_from_checkpoint(
    path: str | Path, average_with: list[str | Path] = (), weights: list[float] | None = None
) -> tuple[M3imicActor, dict]:
    """Rebuild the trained actor (with its autoencoder) from an ``m3imic-train`` checkpoint; with
    ``average_with``, from the average of this one's weights and those checkpoints' (its config and
    iteration are the ones recorded); ``weights``: one per checkpoint, this one first."""
    path = Path(path)
    ckpt = load_checkpoint(path)
    cfg = TrainConfig.from_dict((ckpt.get("infos") or {}).get("config", {}))
    sizes = NETWORK_SIZES[cfg.network]
    actor = M3imicActor(
        dummy_observations(
            reference_root_motion=cfg.env.reference_root_motion,
            anchor_position_error=cfg.env.anchor_position_error,
        ),
        {"actor": ["proprio"]},
        "actor",
        layout.FRAME_DIMS["robot"],
        hidden_dims=sizes["policy"],
        ae_hidden=sizes["encoder"],
        prior_joints=PRIOR_JOINTS[cfg.action_prior.joints],
        activation="elu",
        obs_normalization=True,
        distribution_cfg={"class_name": "GaussianDistribution", "init_std": 1.0, "std_type": "log"},
    )
    averaged = [Path(p) for p in average_with]
    if weights is not None and len(weights) != len(averaged) + 1:
        raise ValueError(
            f"{len(weights)} weights for {len(averaged) + 1} checkpoints ({path.name} and "
            f"{len(averaged)} to average with): give one per checkpoint, {path.name}'s first"
        )
    if averaged:  # this checkpoint is loaded already: only the others are read here
        others = [(p, load_checkpoint(p)["actor_state_dict"]) for p in averaged]
        w = None if weights is None else [*weights[1:], weights[0]]
        actor.load_state_dict(averaged_actor_state([*others, (path, ckpt["actor_state_dict"])], w))
    else:
        actor.load_state_dict(ckpt["actor_state_dict"])
    actor.eval()
    steps = ((ckpt.get("infos") or {}).get("env") or {}).get("curriculum", {}).get("env_steps")
    return actor, {
        "checkpoint": str(path),
        "iteration": int(ckpt.get("iter", -1)),
        "config": cfg,
        "env_steps": None if steps is None else int(steps),
        # run folder and file: averages may mix runs (a run and its continuation)
        "averaged": [_run_and_name(p) for p in averaged],
        "weights": None if weights is None or not averaged else [float(x) for x in weights],
    }


def _deployed(name: str) -> bool:
    """Whether a DeployedPolicy tensor goes into the artifact (the normaliser's variance and count are
    training state)."""
    return name.startswith(("enc_", "mlp.", "prior.decoder.")) or name in (
        "normalizer._mean",
        "normalizer._std",
        "prior.gain",
    )


def deployed_weights(module: torch.nn.Module) -> dict:
    """The artifact's tensors of a ``DeployedPolicy`` (or of a format-1 TorchScript one) as float32 arrays."""
    return {
        k: v.detach().cpu().float().numpy() for k, v in module.state_dict().items() if _deployed(k)
    }


def export(
    checkpoint: str | Path,
    out: str | Path,
    average_with: list[str | Path] = (),
    weights: list[float] | None = None,
) -> dict:
    actor, info = actor_from_checkpoint(checkpoint, average_with, weights)
    cfg: TrainConfig = info["config"]
    provenance = {
        "checkpoint": _run_and_name(Path(info["checkpoint"])),
        "iteration": info["iteration"],
        "dataset": cfg.dataset,
        "clips": cfg.clips,
        "network": cfg.network,
        "num_envs": cfg.env.num_envs,
        # counted by the environment (the env count can change on resume); older checkpoints: estimated
        "env_steps": info["env_steps"]
        if info["env_steps"] is not None
        else (info["iteration"] + 1) * cfg.env.num_envs * cfg.ppo.num_steps_per_env,
        "exported": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "modalities": list(layout.MODALITIES),
    }
    if info["averaged"]:
        provenance["averaged_with"] = info["averaged"]
        if info["weights"] is not None:
            provenance["average_weights"] = info["weights"]
    # a run without the clamp (the first locomotion runs) is deployed with the widest safe range
    limits = cfg.env.target_limits if cfg.env.clamp_targets else "hard"
    return artifact.save_artifact(
        out,
        deployed_weights(DeployedPolicy(actor)),
        provenance,
        float(actor.obs_normalizer.eps),
        target_limits=limits,
        reference_root_motion=cfg.env.reference_root_motion,
        anchor_position_error=cfg.env.anchor_position_error,
    )


def convert_torchscript(old: str | Path, out: str | Path) -> dict:
    """A format-1 artifact (TorchScript + ``metadata.json``) rewritten in the data-only format.

    ``torch.jit.load`` runs code the file carries: only for files you trust. The old metadata's robot
    facts and layout must match this stack's; its provenance is kept, with the file it came from.
    """
    extra = {"metadata.json": ""}
    try:
        module = torch.jit.load(str(old), map_location="cpu", _extra_files=extra)
        meta = json.loads(extra["metadata.json"])
        eps = float(module.normalizer.eps)
    except Exception as e:  # noqa: BLE001 - whatever the old file is, say which and why
        raise ValueError(f"{old}: not a format-1 m3imic TorchScript artifact ({e})") from None
    problems = artifact.fact_differences(meta)
    if problems:
        raise ValueError(f"{old}: made for another robot/layout: " + "; ".join(problems[:5]))
    provenance = {**meta.get("provenance", {}), "converted_from": Path(old).name}
    return artifact.save_artifact(out, deployed_weights(module), provenance, eps)


def write_warm_start(checkpoint: str | Path, out: str | Path) -> Path:
    """A small file to continue training elsewhere: the weights only, in float16.

    A full checkpoint (optimizers included) is ~44 MB, too big to commit;
    this is ~1/6 of it. ``m3imic-train --init-from`` starts a new run from it
    (fresh optimizers and curriculum: a warm start, not an exact resume).
    """
    ckpt = load_checkpoint(checkpoint)
    half = {
        k: {n: (t.half() if t.is_floating_point() else t) for n, t in ckpt[k].items()}
        for k in ("actor_state_dict", "critic_state_dict")
    }
    cfg = (ckpt.get("infos") or {}).get("config", {})
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.save({**half, "iter": int(ckpt.get("iter", -1)), "infos": {"config": cfg}}, out)
    return out


def actor_state_from_policy(
    policy: str | Path, template: dict[str, torch.Tensor]
) -> dict[str, torch.Tensor]:
    """An actor state dict with the weights of an exported policy, to train on from a shipped artifact.

    The artifact holds what acting needs (encoders, proprioception normaliser,
    actor MLP) but not what training also needs (action noise, decoders,
    critic): those come from ``template``, the actor part of a warm start or
    checkpoint. The artifact's metadata is validated first, so a policy made
    for other robot facts or another observation layout is refused.
    """
    try:
        weights, _ = artifact.load_weights(policy)
    except artifact.ArtifactError as e:
        raise ValueError(str(e)) from None
    out = dict(template)
    for name, arr in weights.items():
        t = torch.from_numpy(arr)
        key = actor_key(name)
        if key not in template or template[key].shape != t.shape:
            raise ValueError(
                f"{policy}: parameter {name} ({tuple(t.shape)}) has no match in the training actor"
            )
        out[key] = t.to(template[key].dtype)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="m3imic-export", description=__doc__.split("\n")[0])
    ap.add_argument(
        "checkpoint",
        nargs="?",
        help="model_<it>.pt from m3imic-train, or a run folder (newest checkpoint)",
    )
    ap.add_argument(
        "-o",
        "--out",
        default="policy.safetensors",
        help="artifact path (default: policy.safetensors)",
    )
    ap.add_argument(
        "--onnx",
        metavar="PREFIX",
        help="also write the encoders and the actor as ONNX (PREFIX.encoder_<m>.onnx, PREFIX.actor.onnx), "
        "with the artifact's metadata",
    )
    ap.add_argument(
        "--from-torchscript",
        metavar="OLD_PT",
        help="convert a format-1 (TorchScript) artifact instead; it runs the file's code: trusted files only",
    )
    ap.add_argument(
        "--warm-start",
        metavar="PATH",
        help="also write the float16 weights for `m3imic-train --init-from` here",
    )
    ap.add_argument(
        "--average-with",
        nargs="+",
        default=[],
        metavar="CKPT",
        help="export the average of these checkpoints' actor weights and CHECKPOINT's (checkpoints "
        "of the same run a few iterations apart; see docs/training_log.md)",
    )
    ap.add_argument(
        "--weights",
        nargs="+",
        type=float,
        metavar="W",
        help="with --average-with: one weight per checkpoint, CHECKPOINT's first (normalised; "
        "default: uniform)",
    )
    a = ap.parse_args(argv)
    if a.from_torchscript:
        try:
            convert_torchscript(a.from_torchscript, a.out)
        except ValueError as e:
            print(f"m3imic-export: {e}", file=sys.stderr)
            return 2
        print(f"m3imic-export: wrote {a.out} from {a.from_torchscript}")
        return 0
    if not a.checkpoint:
        print("m3imic-export: give a CHECKPOINT (or --from-torchscript OLD_PT)", file=sys.stderr)
        return 2
    if a.weights and not a.average_with:
        print(
            "m3imic-export: --weights needs --average-with (one weight per checkpoint)",
            file=sys.stderr,
        )
        return 2
    ckpt = Path(a.checkpoint)
    if ckpt.is_dir():
        found = latest_checkpoint(ckpt)
        if found is None:
            print(f"m3imic-export: {ckpt} has no model_*.pt", file=sys.stderr)
            return 2
        ckpt = found
    try:
        meta = export(ckpt, a.out, a.average_with, a.weights)
    except (FileNotFoundError, ValueError) as e:
        print(f"m3imic-export: {e}", file=sys.stderr)
        return 2
    if a.onnx:
        from m3imic_core.onnx_policy import write_onnx

        weights, meta = artifact.load_weights(a.out)
        paths = write_onnx(a.onnx, weights, meta["network"]["normalizer_eps"], meta)
        print(f"m3imic-export: wrote {', '.join(str(p) for p in paths.values())}")
    avg = f", averaged with {len(a.average_with)} more" if a.average_with else ""
    print(
        f"m3imic-export: wrote {a.out} from {ckpt} (iteration {meta['provenance']['iteration']}{avg})"
    )
    if a.warm_start:
        print(f"m3imic-export: wrote warm-start weights {write_warm_start(ckpt, a.warm_start)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
