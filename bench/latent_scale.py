"""The robot encoder's latent against the actor's latent normaliser, per training checkpoint.

The actor normalises ``[z || proprio]`` with rsl-rl's cumulative ``EmpiricalNormalization``; once
its count is large its statistics stop moving while the encoder keeps training. This prints, for
each checkpoint, the normaliser's count and latent standard deviation and what the actor sees of
the encoder's latent on the dataset's reset windows: the normalised latent's mean offset and
spread (1.0 and 0.0 when the statistics fit).

    python bench/latent_scale.py runs/general_v2/model_700.pt src/m3imic_train/warm_start/loco_v6.pt
"""

from __future__ import annotations

import argparse

import torch

from m3imic_core import layout
from m3imic_train.checkpoints import safe_torch_load
from m3imic_train.env import M3imicEnv
from m3imic_train.env_config import EnvConfig
from m3imic_train.models import MultiModalAutoencoder
from m3imic_train.motion_library import MotionLibrary


def reset_windows(dataset: str, split: str, n: int, seed: int) -> torch.Tensor:
    """The robot reference windows of ``n`` environments just reset on the dataset's clips."""
    cfg = EnvConfig()
    cfg.num_envs, cfg.seed, cfg.nthread = n, seed, 1
    env = M3imicEnv(cfg, MotionLibrary.from_folder(dataset, split=split))
    return env.get_observations()["ref_robot"].clone()


def latent_report(path: str, windows: torch.Tensor) -> str:
    ck = safe_torch_load(path)
    sd = ck["actor_state_dict"]
    ae = MultiModalAutoencoder()
    prefix = "autoencoder."
    ae.load_state_dict({k[len(prefix) :]: v for k, v in sd.items() if k.startswith(prefix)})
    with torch.no_grad():
        z = ae.encode("robot", windows)
    n = layout.LATENT_DIM
    mean, std = sd["obs_normalizer._mean"][0, :n], sd["obs_normalizer._std"][0, :n]
    zn = (z - mean) / (std + 1e-2)  # EmpiricalNormalization's eps
    offset, spread = zn.mean(0).abs(), zn.std(0)
    return (
        f"{path}: iteration {ck['iter']}, normaliser count {int(sd['obs_normalizer.count']):,}, "
        f"its latent std {std.mean():.3f}; raw latent std {z.std(0).mean():.3f}; normalised: "
        f"offset {offset.mean():.2f} (max {offset.max():.2f}), spread {spread.mean():.2f} "
        f"({spread.min():.2f}-{spread.max():.2f})"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoints", nargs="+", help="training checkpoints (model_*.pt, warm starts)")
    ap.add_argument("--dataset", default="data/m3imic_dataset")
    ap.add_argument("--split", default="train")
    ap.add_argument("--num-envs", type=int, default=256)
    ap.add_argument("--seed", type=int, default=3)
    a = ap.parse_args()
    torch.set_num_threads(1)
    windows = reset_windows(a.dataset, a.split, a.num_envs, a.seed)
    for path in a.checkpoints:
        print(latent_report(path, windows))


if __name__ == "__main__":
    main()
