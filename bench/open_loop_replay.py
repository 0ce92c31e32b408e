#!/usr/bin/env python3
"""Open-loop baseline: how long the G1 survives replaying a clip's joints as PD targets.

No policy: each step's action puts the PD target on the reference joint
angles of the next frame, in the training environment's evaluation setting.
Prints the step at which each episode ended and the feet/wrist height errors
— the level a learned policy has to beat by balancing.

    python bench/open_loop_replay.py [--dataset data/m3imic_dataset] [--clips 'amp_WalkandRun_*']
"""

from __future__ import annotations

import argparse

import numpy as np
import torch


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--dataset", default="data/m3imic_dataset")
    ap.add_argument("--clips", default="amp_WalkandRun_*")
    ap.add_argument("--num-envs", type=int, default=32)
    a = ap.parse_args()
    torch.set_num_threads(1)
    from m3imic_core import robot
    from m3imic_train import terms
    from m3imic_train.env import M3imicEnv
    from m3imic_train.env_config import EnvConfig
    from m3imic_train.motion_library import MotionLibrary

    lib = MotionLibrary.from_folder(a.dataset, names=[a.clips])
    env = M3imicEnv(EnvConfig(num_envs=a.num_envs).evaluation(), lib)
    scale = torch.as_tensor(robot.ACTION_SCALE, dtype=torch.float32)
    q0 = torch.as_tensor(robot.DEFAULT_JOINT_POS, dtype=torch.float32)
    ended = torch.full((a.num_envs,), -1)
    for k in range(env.max_episode_length):
        f = lib.frame_index(env.clip, env.t + 1)
        _, _, done, _ = env.step((lib.joint_pos[f] - q0) / scale)
        s = env.last_tracking_state
        if k in (5, 20):
            idx = terms.TERMINATION_IDX
            err = (s.ref_body_pos_rel[:, idx, 2] - s.body_pos[:, idx, 2]).abs().mean(0)
            print(
                f"step {k}: height error (m) of {list(robot.TERMINATION_BODIES)}: {np.round(err.numpy(), 3)}"
            )
        ended[done & (ended < 0)] = k + 1
        if (ended >= 0).all():
            break
    e = ended[ended >= 0].numpy()
    print(
        f"episode length (steps of 20 ms): median {np.median(e):.0f}, min {e.min()}, max {e.max()}"
    )
    env.close()


if __name__ == "__main__":
    main()
