#!/usr/bin/env python3
"""How far the PD servo alone leaves the feet and wrists from a reference, with its pelvis held.

    source scripts/env.sh
    python bench/servo_lag.py --clip g1moves_karate_M_Move1 --at 22.64
    python bench/servo_lag.py --clip g1moves_dance_J_Dance3_Woah --at 9.66 --leads 0 2 4

A hot spot of `m3imic-eval` ("where episodes fail") is a moment where a foot or wrist ends 0.25 m
off the reference's height. This asks whether the actuators could follow it at all: the G1 without
a floor, its pelvis placed on the reference's pelvis at every physics step (and moving with it),
each joint's PD target on the reference's joint angles ``lead`` control steps ahead (clamped to the
joint range, as in training), from the reference's state ``--before`` seconds earlier. Without a
lead the target is the next frame, what a policy that only copied the reference would command; a
lead is the anticipation a policy has to learn. A largest error near 0.25 m with no lead says the
moment is beyond PD tracking without anticipation; a small one says the failures come from the
policy's own posture and balance.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import mujoco
import numpy as np

from m3imic_core import robot, scene
from m3imic_core.rotations import quat_apply_inverse
from m3imic_train.motion_library import DatasetError, load_clip_arrays


def held_pelvis_errors(
    clip: dict, f0: int, f1: int, lead: int, model: mujoco.MjModel
) -> np.ndarray:
    """(f1 - f0, 4) reference minus robot height (m) of the termination bodies, frames f0+1..f1."""
    data = mujoco.MjData(model)
    bodies = [
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in robot.TERMINATION_BODIES
    ]
    tracked = [robot.TRACKED_BODIES.index(b) for b in robot.TERMINATION_BODIES]
    pelvis = robot.TRACKED_BODIES.index("pelvis")
    lo, hi = robot.JOINT_LIMITS[:, 0], robot.JOINT_LIMITS[:, 1]
    q, n = clip["joint_pos"], len(clip["joint_pos"])
    data.qpos[:3], data.qpos[3:7], data.qpos[7:] = (
        clip["root_pos"][f0],
        clip["root_quat"][f0],
        q[f0],
    )
    data.qvel[6:] = clip["joint_vel"][f0]
    errors = []
    for f in range(f0, f1):
        data.ctrl[:] = np.clip(q[min(f + 1 + lead, n - 1)], lo, hi)
        lin = clip["body_lin_vel_w"][f + 1, pelvis]
        ang = quat_apply_inverse(clip["root_quat"][f + 1], clip["body_ang_vel_w"][f + 1, pelvis])
        for k in range(robot.DECIMATION):
            a = (k + 1) / robot.DECIMATION
            data.qpos[:3] = (1 - a) * clip["root_pos"][f] + a * clip["root_pos"][f + 1]
            data.qpos[3:7] = clip["root_quat"][f + 1]
            data.qvel[:3], data.qvel[3:6] = lin, ang
            mujoco.mj_step(model, data)
        data.qpos[:3], data.qpos[3:7] = clip["root_pos"][f + 1], clip["root_quat"][f + 1]
        mujoco.mj_kinematics(model, data)
        errors.append(clip["body_pos_w"][f + 1, tracked, 2] - data.xpos[bodies, 2])
    return np.array(errors)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", default="data/m3imic_dataset")
    ap.add_argument("--clip", required=True, help="clip id, as in m3imic-eval's tables")
    ap.add_argument("--at", type=float, required=True, help="clip time of the moment (s)")
    ap.add_argument("--before", type=float, default=0.8, help="start this long before it (s)")
    ap.add_argument("--after", type=float, default=0.2, help="and run on this long after it (s)")
    ap.add_argument("--leads", type=int, nargs="+", default=[0, 1, 2, 3, 4, 6])
    a = ap.parse_args()
    path = Path(a.dataset) / "clips" / f"{a.clip}.npz"
    try:
        clip = load_clip_arrays(path, a.clip).arrays
    except DatasetError as e:
        raise SystemExit(f"servo_lag: {e}") from None
    n = len(clip["joint_pos"])
    f0 = max(0, int(round((a.at - a.before) * robot.MOTION_FPS)))
    f1 = min(n - 1, int(round((a.at + a.after) * robot.MOTION_FPS)))
    if f1 <= f0:
        raise SystemExit(f"servo_lag: {a.clip} has {n} frames; --at {a.at} is outside it")
    model = scene.load_model(floor=False, visual_meshes=False)
    names = [b.removesuffix("_link") for b in robot.TERMINATION_BODIES]
    print(
        f"{a.clip}, {f0 / robot.MOTION_FPS:.2f}-{f1 / robot.MOTION_FPS:.2f} s, pelvis held on the reference's"
    )
    print("largest |reference - robot| height (m) per body, and when (s)\n")
    print("| lead (ms) | " + " | ".join(names) + " |")
    print("|---|" + "---|" * len(names))
    for lead in a.leads:
        err = np.abs(held_pelvis_errors(clip, f0, f1, lead, model))
        at = (f0 + 1 + err.argmax(0)) / robot.MOTION_FPS
        cells = " | ".join(f"{e:.3f} ({t:.2f})" for e, t in zip(err.max(0), at))
        print(f"| {lead * 1000 * robot.CONTROL_DT:.0f} | {cells} |")


if __name__ == "__main__":
    main()
