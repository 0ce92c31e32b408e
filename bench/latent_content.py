#!/usr/bin/env python3
"""Does the latent the actor sees still hold the reference's joints? Per modality and body part.

    source scripts/env.sh
    python bench/latent_content.py src/m3imic_train/warm_start/general_v17.pt \
        --clips 'g1moves_dance*' 'amp_WalkandRun*'

The actor knows the reference's joints only through the 64-dimensional latent of a modality's
encoder. For frames of the clips this encodes each modality's window, decodes the result with the
robot decoder, and prints the mean absolute error (rad) of the decoded first frame against the
reference's joints, beside how far those joints stray from their mean over the clips (the error a
latent that holds nothing would give). A decoded error well below the policy's own joint error
(bench/joint_tracking.py) says the information is there and the actor does not use it.
"""

from __future__ import annotations

import argparse

import torch

from m3imic_core import layout, robot
from m3imic_train.checkpoints import safe_torch_load
from m3imic_train.models import MultiModalAutoencoder
from m3imic_train.motion_library import MotionLibrary


def load_autoencoder(path: str) -> MultiModalAutoencoder:
    """The autoencoder of a training checkpoint or warm start (weights only, no code run)."""
    sd = safe_torch_load(path)["actor_state_dict"]
    prefix = "autoencoder."
    ae = MultiModalAutoencoder()
    ae.load_state_dict({k[len(prefix) :]: v.float() for k, v in sd.items() if k.startswith(prefix)})
    return ae.eval()


def sample_frames(lib: MotionLibrary, n: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """(clip, local frame) of ``n`` frames drawn uniformly from every frame of the library."""
    clip = torch.repeat_interleave(torch.arange(lib.num_clips), lib.clip_len)
    t = torch.cat([torch.arange(int(n_f)) for n_f in lib.clip_len])
    pick = torch.randperm(len(t), generator=torch.Generator().manual_seed(seed))[:n]
    return clip[pick], t[pick]


def decoded_joint_error(
    ae: MultiModalAutoencoder, windows: dict[str, torch.Tensor]
) -> dict[str, torch.Tensor]:
    """Per modality, (29,) mean |D_robot(E_m(window)) - q_ref| over the windows' first frame."""
    q_ref = windows["robot"].view(-1, layout.HORIZON, robot.NUM_JOINTS)[:, 0]
    out = {}
    with torch.no_grad():
        for m in layout.MODALITIES:
            q = ae.decode("robot", ae.encode(m, windows[m]))
            q = q.view(-1, layout.HORIZON, robot.NUM_JOINTS)[:, 0]
            out[m] = (q - q_ref).abs().mean(0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoint", help="a training checkpoint (model_*.pt) or a warm start")
    ap.add_argument("--dataset", default="data/m3imic_dataset")
    ap.add_argument("--split", default="train")
    ap.add_argument("--clips", nargs="+", default=["*"], help="clip patterns, one row each")
    ap.add_argument("--frames", type=int, default=4000, help="frames drawn per row")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    torch.set_num_threads(1)
    ae = load_autoencoder(a.checkpoint)
    parts = list(robot.JOINT_GROUPS.items())
    head = " | ".join(f"{m}: " + " / ".join(g for g, _ in parts) for m in layout.MODALITIES)
    print(f"| clips | {head} | spread: {' / '.join(g for g, _ in parts)} |")
    print("|---|" + "---|" * (len(layout.MODALITIES) + 1))
    for pattern in a.clips:
        lib = MotionLibrary.from_folder(a.dataset, split=a.split, names=[pattern])
        windows = lib.windows(*sample_frames(lib, a.frames, a.seed))
        err = decoded_joint_error(ae, windows)
        q_ref = windows["robot"].view(-1, layout.HORIZON, robot.NUM_JOINTS)[:, 0]
        spread = (q_ref - q_ref.mean(0)).abs().mean(0)
        cells = [" / ".join(f"{e[j].mean():.3f}" for _, j in parts) for e in err.values()]
        cells.append(" / ".join(f"{spread[j].mean():.3f}" for _, j in parts))
        print(f"| {pattern} ({lib.num_clips}) | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
