#!/usr/bin/env python3
"""What E_vel (root linear velocity error, m/s) is made of, for an exported policy.

    source scripts/env.sh
    python bench/velocity_error_breakdown.py src/m3imic_core/m3imic_core/policies/default.safetensors \\
        --dataset data/m3imic_dataset --clips 'amp_WalkandRun_*'

Runs the evaluation env of ``m3imic-eval`` (curriculum and randomisation off, π^r) and splits the
per-step error ``|v_ref - v_robot|`` of the pelvis (world frame, as the metric and the velocity
rewards define it) into: horizontal and vertical parts; the error of 0.1 s averages of both
velocities (what is left once step-to-step jitter is averaged out); the error over time since the
reset (the reference-state initialisation sets the robot's velocity to the reference's); and the
angle between the robot's and the reference's horizontal velocity where both move (heading drift:
body targets are re-anchored to the robot's yaw, world-frame velocities are not).

Then the gait, robot beside reference over the same steps: the swing amplitude (standard deviation
over time) of the hip-pitch and knee joints, the foot clearance (95th percentile of the ankle
height) and the stance-foot slip (horizontal speed of the lower ankle). A robot that walks slower
than its reference either takes shorter steps (amplitude, clearance) or slides (slip).
"""

from __future__ import annotations

import argparse

import torch

from m3imic_core import artifact, robot
from m3imic_core import tracking_metrics as tm
from m3imic_train.env import M3imicEnv
from m3imic_train.evaluate import episode_steps, evaluation_env_config
from m3imic_train.motion_library import MotionLibrary

#: hip pitch and knee of both legs: the joints whose swing sets the step length
LEG_JOINTS = [
    robot.JOINT_NAMES.index(f"{side}_{j}_joint")
    for side in ("left", "right")
    for j in ("hip_pitch", "knee")
]
#: the ankles among the tracked bodies
FEET = [robot.TRACKED_BODIES.index(f"{side}_ankle_roll_link") for side in ("left", "right")]


def moving_average(x: torch.Tensor, k: int) -> torch.Tensor:
    c = torch.cumsum(torch.cat([torch.zeros_like(x[:1]), x]), 0)
    return (c[k:] - c[:-k]) / k


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("policy")
    ap.add_argument("--dataset", default="data/m3imic_dataset")
    ap.add_argument("--split", default="train")
    ap.add_argument(
        "--clips", nargs="*", default=None, help="clip ids or patterns (default: the whole split)"
    )
    ap.add_argument("--num-envs", type=int, default=64)
    ap.add_argument("--steps", type=int, default=250)
    a = ap.parse_args()

    policy, meta = artifact.load_artifact(a.policy)
    lib = MotionLibrary.from_folder(a.dataset, split=a.split, names=a.clips or None)
    cfg = evaluation_env_config(meta, a.num_envs, seed=1)
    env = M3imicEnv(cfg, lib)
    v, r, alive, gait = [], [], [], []
    try:
        for active in episode_steps(env, policy, max_steps=a.steps):
            s = env.last_tracking_state
            v.append(s.body_lin_vel[:, tm.ANCHOR].clone())
            r.append(s.ref_body_lin_vel[:, tm.ANCHOR].clone())
            gait.append(
                (
                    s.joint_pos[:, LEG_JOINTS],
                    s.ref_joint_pos[:, LEG_JOINTS],
                    s.body_pos[:, FEET],
                    s.ref_body_pos[:, FEET],
                )
            )
            alive.append(active)
    finally:
        env.close()
    V, R, M = torch.stack(v), torch.stack(r), torch.stack(alive)  # (T, N, 3), (T, N, 3), (T, N)
    e = V - R
    en = e.norm(dim=-1)
    mean = lambda x, m: float(x[m].mean())  # noqa: E731
    print(
        f"{a.policy}: {lib.num_clips} clips of {a.split}, {a.num_envs} episodes, {int(M.sum())} steps tracked"
    )
    print(f"E_vel                               {mean(en, M):.3f} m/s")
    print(f"  horizontal part                   {mean(e[..., :2].norm(dim=-1), M):.3f}")
    print(f"  vertical part                     {mean(e[..., 2].abs(), M):.3f}")
    k = 5
    es = moving_average(V, k) - moving_average(R, k)
    ms = torch.stack([M[i : i + k].all(0) for i in range(M.shape[0] - k + 1)])
    print(f"  of 0.1 s averages                 {mean(es.norm(dim=-1), ms):.3f}")
    print(
        f"speed robot / reference             {mean(V.norm(dim=-1), M):.3f} / {mean(R.norm(dim=-1), M):.3f} m/s"
    )
    print("after the reset, steps: E_vel")
    for t0, t1 in ((0, 1), (1, 2), (2, 5), (5, 25), (25, 75), (75, 150), (150, a.steps)):
        if t0 < M.shape[0]:
            print(f"  {t0:3d}-{t1 - 1:3d}                          {mean(en[t0:t1], M[t0:t1]):.3f}")
    vh, rh = V[..., :2], R[..., :2]
    moving = M & (rh.norm(dim=-1) > 0.3) & (vh.norm(dim=-1) > 0.3)
    ang = torch.atan2(vh[..., 0] * rh[..., 1] - vh[..., 1] * rh[..., 0], (vh * rh).sum(-1)).abs()
    print(
        f"heading of the horizontal velocity, robot vs reference, where both > 0.3 m/s: "
        f"median {float(ang[moving].median()):.2f} rad, mean {float(ang[moving].mean()):.2f} rad"
    )
    print_gait([torch.stack(x) for x in zip(*gait)], M)
    return 0


def stance_slip(feet: torch.Tensor) -> torch.Tensor:
    """(T-2, N) horizontal speed (m/s) of the lower of the two ankles, central differences."""
    v = (feet[2:, ..., :2] - feet[:-2, ..., :2]).norm(dim=-1) / (
        2 * robot.CONTROL_DT
    )  # (T-2, N, 2)
    lower = feet[1:-1, ..., 2].argmin(-1, keepdim=True)
    return v.gather(-1, lower)[..., 0]


def print_gait(x: list[torch.Tensor], alive: torch.Tensor) -> None:
    q, q_ref, feet, feet_ref = x
    # amplitude per episode over its tracked steps, then averaged over episodes
    n = alive.sum(0).clamp(min=1)[:, None]

    def amplitude(a: torch.Tensor) -> torch.Tensor:  # noqa: E306
        m = alive[..., None]
        mu = (a * m).sum(0) / n
        return (((a - mu) ** 2 * m).sum(0) / n).sqrt().mean(0)  # (J,)

    amp, amp_ref = amplitude(q), amplitude(q_ref)
    print("gait                                   robot / reference")
    for j, name in enumerate(robot.JOINT_NAMES[i] for i in LEG_JOINTS):
        print(f"  swing amplitude {name:22s}{amp[j]:.3f} / {amp_ref[j]:.3f} rad (std over time)")
    z, z_ref = feet[..., 2][alive], feet_ref[..., 2][alive]
    print(
        f"  foot clearance (ankle z, p95)        {torch.quantile(z, 0.95):.3f} / {torch.quantile(z_ref, 0.95):.3f} m"
    )
    inner = alive[1:-1] & alive[2:] & alive[:-2]
    slip, slip_ref = stance_slip(feet)[inner], stance_slip(feet_ref)[inner]
    print(
        f"  stance-foot slip, median / mean      {slip.median():.3f} / {slip.mean():.3f}  "
        f"(reference {slip_ref.median():.3f} / {slip_ref.mean():.3f}) m/s"
    )


if __name__ == "__main__":
    raise SystemExit(main())
