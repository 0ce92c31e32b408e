#!/usr/bin/env python3
"""Which reference frames no policy can track on the G1's actuators, and whether failures sit there.

    source scripts/env.sh
    python bench/reference_feasibility.py --dataset data/m3imic_dataset
    python bench/reference_feasibility.py --dataset data/m3imic_dataset --split test \\
        --policy general.safetensors --num-envs 512

Part one reads only the data. For every frame it computes, by MuJoCo inverse dynamics
(``mj_inverse``), the torque the waist and arm joints need to follow the reference exactly, with
accelerations from a Savitzky-Golay derivative of the reference joint velocities. The feet's
contacts do not act on these joints (no foot is in their subtrees), so for them the figure is exact
whatever the contacts are. It compares that torque with what the PD actuator can give at the
reference's state: at most the effort limit, and less near a joint limit, because the target is
clamped to the joint range (``q* in [lo, hi]`` gives ``KP (hi - q) - KD dq`` at most). A frame where
a joint needs more is one no policy follows exactly.

Part two (``--policy``) runs the evaluation episodes of ``m3imic-eval`` (even starts, π^r, strict
terminations) and, for each episode that ends on the end-effector height termination, names the body
(foot or wrist, too low or too high) and asks whether the 0.3 s of reference before it held an
infeasible frame of that side's arm or the waist, against how often any 0.3 s of the visited
reference does.
"""

from __future__ import annotations

import argparse
from collections import Counter

import mujoco
import numpy as np
import torch
from scipy.signal import savgol_filter

from m3imic_core import artifact, robot, scene
from m3imic_core import torch_rotations as tr
from m3imic_train import terms
from m3imic_train.env import M3imicEnv
from m3imic_train.evaluate import (
    category_of,
    episode_steps,
    evaluation_env_config,
    even_segments,
    worst_end_effector,
)
from m3imic_train.motion_library import MotionLibrary


def _joints(side: str, parts: tuple[str, ...]) -> list[int]:
    return [
        i
        for i, n in enumerate(robot.JOINT_NAMES)
        if n.startswith(side) and any(p in n for p in parts)
    ]


#: joint groups whose torques mj_inverse gives exactly (no foot contact acts on them)
GROUPS = {
    "waist": _joints("waist", ("waist",)),
    "left arm": _joints("left_", ("shoulder", "elbow", "wrist")),
    "right arm": _joints("right_", ("shoulder", "elbow", "wrist")),
}
#: the side's arm and the waist carry a wrist; the termination bodies in their order
BODY_GROUPS = {
    "left_wrist_yaw_link": ("left arm", "waist"),
    "right_wrist_yaw_link": ("right arm", "waist"),
}
LOOKBACK = 15  # frames (0.3 s at 50 fps) before a failure
TOLERANCE = 0.02  # of the effort limit: what finite differences can be off by
AT_LIMIT = 0.01  # rad: a joint this close to its limit rests on its stop
CLAMPS = ("hard", "effort")  # target ranges compared (robot.TARGET_LIMITS)


def required_torque(lib: MotionLibrary) -> np.ndarray:
    """(F, 29) joint torques (N m) that make the robot follow every reference frame exactly."""
    model = scene.load_model(visual_meshes=False)
    idx = scene.SceneIndex(model)
    dt = 1.0 / robot.MOTION_FPS
    anchor = robot.TRACKED_BODIES.index(robot.ANCHOR_BODY)
    q = lib.joint_pos.double().numpy()
    qd = lib.joint_vel.double().numpy()
    root_pos, root_quat = lib.root_pos.double().numpy(), lib.root_quat.double().numpy()
    qvel = np.zeros((len(q), model.nv))
    qvel[:, idx.qvel_adr] = qd
    qvel[:, 0:3] = lib.body_lin_vel_w[:, anchor].double().numpy()
    # the free joint's angular velocity is in the body frame (as the training env resets it)
    qvel[:, 3:6] = (
        tr.quat_apply_inverse(lib.root_quat, lib.body_ang_vel_w[:, anchor]).double().numpy()
    )
    qacc = np.zeros_like(qvel)
    for start, length in zip(lib.clip_start.tolist(), lib.clip_len.tolist()):
        sl = slice(start, start + length)
        w = min(7, length if length % 2 else length - 1)  # an odd window that fits the clip
        if w >= 3:
            qacc[sl] = savgol_filter(qvel[sl], w, 2, deriv=1, delta=dt, axis=0)
    # no constraints: qfrc_inverse is then M qacc + bias - passive, what the joints must supply;
    # with them, a reference whose arm overlaps the body would add contact forces the robot cannot
    # have (the feet's contacts do not reach these joints either way)
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    d = mujoco.MjData(model)
    tau = np.empty((len(q), robot.NUM_JOINTS))
    for f in range(len(q)):
        d.qpos[0:3], d.qpos[3:7] = root_pos[f], root_quat[f]
        d.qpos[idx.qpos_adr] = q[f]
        d.qvel[:], d.qacc[:] = qvel[f], qacc[f]
        mujoco.mj_inverse(model, d)
        tau[f] = d.qfrc_inverse[idx.qvel_adr]
    return tau


def torque_bounds(q: np.ndarray, qd: np.ndarray, limits: str) -> tuple[np.ndarray, np.ndarray]:
    """(F, 29) least and most torque at state (q, qd) from the PD actuator with its target clamped
    to ``robot.TARGET_LIMITS[limits]``; at a joint's limit its stop adds any torque into it."""
    lo, hi = robot.TARGET_LIMITS[limits][:, 0], robot.TARGET_LIMITS[limits][:, 1]
    e = robot.EFFORT_LIMIT
    top = np.minimum(e, robot.KP * (hi - q) - robot.KD * qd)
    bottom = np.maximum(-e, robot.KP * (lo - q) - robot.KD * qd)
    top[q >= robot.JOINT_LIMITS[:, 1] - AT_LIMIT] = np.inf
    bottom[q <= robot.JOINT_LIMITS[:, 0] + AT_LIMIT] = -np.inf
    return bottom, top


def infeasible_frames(lib: MotionLibrary, tau: np.ndarray, limits: str) -> dict[str, np.ndarray]:
    """Per joint group, (F,) True where some joint of it needs more torque than it can get."""
    bottom, top = torque_bounds(
        lib.joint_pos.double().numpy(), lib.joint_vel.double().numpy(), limits
    )
    slack = TOLERANCE * robot.EFFORT_LIMIT
    bad = (tau > top + slack) | (tau < bottom - slack)
    return {g: bad[:, j].any(-1) for g, j in GROUPS.items()}


def window_any(bad: np.ndarray, lib: MotionLibrary) -> np.ndarray:
    """(F,) True where frame f or one of the LOOKBACK frames before it in its clip is ``bad``."""
    out = np.zeros_like(bad)
    for start, length in zip(lib.clip_start.tolist(), lib.clip_len.tolist()):
        c = np.concatenate([[0], np.cumsum(bad[start : start + length])])
        t = np.arange(length)
        out[start : start + length] = (c[t + 1] - c[np.maximum(t - LOOKBACK, 0)]) > 0
    return out


def print_data_table(lib: MotionLibrary, bad: dict[str, dict[str, np.ndarray]]) -> None:
    """Share of each category's frames no policy follows exactly, per joint group and clamp."""
    cats = np.array([category_of(n) for n in lib.clip_names])
    frame_cat = np.repeat(cats, lib.clip_len.numpy())
    cols = [(c, g) for c in bad for g in GROUPS]
    print("| category | frames | " + " | ".join(f"{g}, {c} clamp" for c, g in cols) + " |")
    print("|---|---|" + "---|" * len(cols))
    for cat in dict.fromkeys(cats.tolist()):
        m = frame_cat == cat
        cells = " | ".join(f"{100 * bad[c][g][m].mean():.1f} %" for c, g in cols)
        print(f"| {cat} | {int(m.sum())} | {cells} |")


def failure_anatomy(
    policy, meta: dict, lib: MotionLibrary, bad: dict[str, np.ndarray], num_envs: int, seed: int
) -> None:
    """Evaluation episodes; each end-effector failure with the body and the reference behind it."""
    env = M3imicEnv(evaluation_env_config(meta, num_envs, seed), lib)
    near = {g: window_any(b, lib) for g, b in bad.items()}
    failures: list[tuple[str, str, int]] = []  # (body, too low / too high, frame)
    visited = []
    try:
        env.reset_at_segments(even_segments(lib.num_segments, num_envs, seed))
        for active in episode_steps(env, policy):
            visited.append(env.last_frame[active])
            body, high = worst_end_effector(
                terms.end_effector_height_error(env.last_tracking_state)
            )
            hit = env.last_failures["end_effector_height"] & active
            for e in hit.nonzero().flatten().tolist():
                side = "too high" if high[e] else "too low"
                failures.append(
                    (robot.TERMINATION_BODIES[int(body[e])], side, int(env.last_frame[e]))
                )
    finally:
        env.close()
    seen = torch.cat(visited).numpy()
    print(f"\n{num_envs} episodes, {len(failures)} end on end-effector height")
    print(
        "| body | how | failures | an infeasible frame in the 0.3 s before | same, any visited frame |"
    )
    print("|---|---|---|---|---|")
    for (body, side), n in sorted(Counter((b, s) for b, s, _ in failures).items()):
        frames = np.array([f for b, s, f in failures if (b, s) == (body, side)])
        groups = BODY_GROUPS.get(body)
        if groups is None:
            print(f"| {body} | {side} | {n} | (legs: contact-dependent) | |")
            continue
        at = np.logical_or.reduce([near[g][frames] for g in groups])
        base = np.logical_or.reduce([near[g][seen] for g in groups])
        print(f"| {body} | {side} | {n} | {100 * at.mean():.0f} % | {100 * base.mean():.0f} % |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dataset", default="data/m3imic_dataset")
    ap.add_argument("--split", default="all", help="train, test or all")
    ap.add_argument("--clips", nargs="*", default=None, help="clip ids or patterns")
    ap.add_argument("--policy", help="an exported artifact: also run its failure anatomy")
    ap.add_argument("--num-envs", type=int, default=512)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument(
        "--clamp",
        choices=sorted(robot.TARGET_LIMITS),
        help="judge the frames before each failure by this target range (default: the artifact's)",
    )
    a = ap.parse_args()
    lib = MotionLibrary.from_folder(
        a.dataset, split=None if a.split == "all" else a.split, names=a.clips or None
    )
    tau = required_torque(lib)
    bad = {c: infeasible_frames(lib, tau, c) for c in CLAMPS}
    print_data_table(lib, bad)
    if a.policy:
        policy, meta = artifact.load_artifact(a.policy)
        limits = artifact.target_limits(meta)
        judged = a.clamp or limits
        by_clamp = bad[judged] if judged in bad else infeasible_frames(lib, tau, judged)
        print(f"\n{a.policy} (targets clamped to {limits!r}; frames judged by {judged!r}):")
        failure_anatomy(policy, meta, lib, by_clamp, a.num_envs, a.seed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
