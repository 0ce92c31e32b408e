#!/usr/bin/env python3
"""Does the policy follow the reference's joints, or move its own way? Per joint group.

    source scripts/env.sh
    python bench/joint_tracking.py policy.safetensors --clips 'amp_WalkandRun_walk_forward*'
    python bench/joint_tracking.py policy.safetensors --clips 'g1moves_dance*' --num-envs 256

E_mpjae (the mean absolute joint error) says how far off the joints are, not how. This runs the
evaluation episodes of ``m3imic-eval`` (even starts, π^r, strict terminations; every step of an
episode until it ends) and reports, per joint and per group (legs, waist, arms):

* ``|err|``: mean |q - q_ref| (rad), and ``bias``: its signed mean;
* ``amplitude``: the robot's joint-angle spread over the reference's (standard deviations over the
  episode's steps, averaged over episodes): below 1, the robot swings the joint less;
* ``corr``: the correlation of q with q_ref over an episode (averaged over episodes);
* ``cadence``: the robot's knee flexion peaks per second over the reference's (legs only): 2 is
  a robot that takes two short steps for each of the reference's.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from scipy.signal import find_peaks

from m3imic_core import artifact, robot
from m3imic_train.env import M3imicEnv
from m3imic_train.evaluate import episode_steps, evaluation_env_config, even_segments
from m3imic_train.motion_library import MotionLibrary

GROUPS = robot.JOINT_GROUPS
KNEES = [robot.JOINT_NAMES.index(n) for n in ("left_knee_joint", "right_knee_joint")]
#: a knee flexion peak: at least this prominent (rad) and this far (s) from the last
PEAK_PROMINENCE, PEAK_DISTANCE_S = 0.15, 0.2
MIN_EPISODE_S = 2.0  # shorter episodes hold too few steps for an amplitude or a cadence


def rollout(policy, meta: dict, lib: MotionLibrary, num_envs: int, seed: int):
    """(T, N, 29) robot and reference joint angles and (T, N) whether each env still ran."""
    env = M3imicEnv(evaluation_env_config(meta, num_envs, seed), lib)
    q, q_ref, alive = [], [], []
    try:
        env.reset_at_segments(even_segments(lib.num_segments, num_envs, seed))
        for active in episode_steps(env, policy):
            q.append(env.last_tracking_state.joint_pos.clone())
            q_ref.append(env.last_tracking_state.ref_joint_pos.clone())
            alive.append(active)
    finally:
        env.close()
    return torch.stack(q).numpy(), torch.stack(q_ref).numpy(), torch.stack(alive).numpy(), env.dt


def knee_peaks(q: np.ndarray, dt: float) -> int:
    """Knee flexion peaks of both knees in one episode's (T, 29) joint angles: its steps."""
    return sum(
        len(find_peaks(q[:, k], prominence=PEAK_PROMINENCE, distance=PEAK_DISTANCE_S / dt)[0])
        for k in KNEES
    )


def per_episode(q: np.ndarray, q_ref: np.ndarray, alive: np.ndarray, dt: float) -> dict:
    """Per joint: |err|, bias over all steps; amplitude, corr, and the knees' cadence per episode."""
    err = np.where(alive[..., None], q - q_ref, np.nan)
    out = {"abs_err": np.nanmean(np.abs(err), axis=(0, 1)), "bias": np.nanmean(err, axis=(0, 1))}
    amp, corr, cadence = [], [], []
    for e in range(q.shape[1]):
        n = int(alive[:, e].sum())
        if n * dt < MIN_EPISODE_S:
            continue
        a, r = q[:n, e], q_ref[:n, e]
        sa, sr = a.std(0), r.std(0)
        amp.append(np.where(sr > 1e-3, sa / np.maximum(sr, 1e-3), np.nan))
        cov = ((a - a.mean(0)) * (r - r.mean(0))).mean(0)
        corr.append(np.where((sa > 1e-4) & (sr > 1e-3), cov / np.maximum(sa * sr, 1e-9), np.nan))
        robot_steps, ref_steps = knee_peaks(a, dt), knee_peaks(r, dt)
        if ref_steps >= 2:  # the reference steps
            cadence.append(robot_steps / ref_steps)
    out["amplitude"] = np.nanmean(np.array(amp), axis=0) if amp else np.full(29, np.nan)
    out["corr"] = np.nanmean(np.array(corr), axis=0) if corr else np.full(29, np.nan)
    out["cadence"] = float(np.mean(cadence)) if cadence else float("nan")
    out["episodes"] = len(amp)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy")
    ap.add_argument("--dataset", default="data/m3imic_dataset")
    ap.add_argument("--split", default="train", choices=("train", "test"))
    ap.add_argument("--clips", nargs="*", help="clip names or glob patterns")
    ap.add_argument("--num-envs", type=int, default=128)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--per-joint", action="store_true", help="a row per joint as well")
    a = ap.parse_args()

    policy, meta = artifact.load_artifact(a.policy)
    lib = MotionLibrary.from_folder(a.dataset, split=a.split, names=a.clips or None)
    r = per_episode(*rollout(policy, meta, lib, a.num_envs, a.seed))
    print(f"{a.policy}: {lib.num_clips} clips, {r['episodes']} episodes of ≥ {MIN_EPISODE_S} s")
    print(f"knee cadence, robot / reference: {r['cadence']:.2f}\n")
    print("| joints | abs err (rad) | bias (rad) | amplitude robot / ref | corr |")
    print("|---|---|---|---|---|")
    rows = list(GROUPS.items())
    if a.per_joint:
        rows += [(robot.JOINT_NAMES[i], [i]) for i in range(robot.NUM_JOINTS)]
    for name, idx in rows:
        print(
            f"| {name} | {np.mean(r['abs_err'][idx]):.3f} | {np.mean(r['bias'][idx]):+.3f} "
            f"| {np.nanmean(r['amplitude'][idx]):.2f} | {np.nanmean(r['corr'][idx]):.2f} |"
        )


if __name__ == "__main__":
    main()
