"""Sim-to-sim parity: one artifact on one or more clips, (a) in the training environment, (b) through ROS.

    ros2 run m3imic_bringup parity --modality all --seconds 4 --out docs/parity.md \\
        --clip WalkandRun/walk_forward_loop_002__A022.npz --clip data/m3imic_dataset/clips/<dance>.npz

(a) ``m3imic_train.env.M3imicEnv`` (evaluation config: no noise, no
randomisation, no pushes; one environment) started at the clip's first
frame at rest — the state the ROS run resets the sim to — stepping the
exported artifact with the training observations;
(b) the ROS graph, reference node → policy node → sim node in lockstep
(``m3imic_bringup.stack``), metrics from the sim's ground truth.

Both sides compute the metrics with ``m3imic_core.tracking_metrics`` over
the same clip frames. The ROS side starts tracking on its first period
(the stack's start gate); should a run ever need ``k`` periods to pick up
the first reference, side (a) replays those ``k`` periods as zero actions
(= the default pose) so that both robots see the same command timeline. The check passes when E_mpkpe agrees
within ``--tolerance`` (relative, default 10 %) and success agrees; the
per-frame E_mpkpe curves are compared too (the largest difference over
the frames both sides tracked), since a weak policy's episode means hide
timing errors that the curves show.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from m3imic_core import artifact, layout
from m3imic_core import tracking_metrics as tm

from . import report
from .clips import ReferenceClip
from .stack import MODALITIES, DomainLease, StackConfig

OBS_GROUP = {"robot": "ref_robot", "human": "ref_human", "ee": "ref_ee"}


def training_env_run(
    policy_path: str, clip: ReferenceClip, modality: str, seconds: float, standby_frames: int = 0
) -> dict:
    """Side (a): the training environment from the clip's first frame at rest."""
    import torch

    from m3imic_train.env import M3imicEnv
    from m3imic_train.evaluate import evaluation_env_config
    from m3imic_train.motion_library import ClipArrays, MotionLibrary

    policy, meta = artifact.load_artifact(policy_path or artifact.default_artifact_path())
    lib = MotionLibrary([ClipArrays(clip.name, dict(clip.arrays))])
    # the artifact's target range (the node clamps to the same) and observations
    cfg = evaluation_env_config(meta, num_envs=1, seed=0)
    cfg.nthread = 1
    cfg.episode_length_s = clip.duration + 1.0
    env = M3imicEnv(cfg, lib)
    try:
        for buf in (env.clip, env.t, env.segment, env.episode_length_buf):
            buf.zero_()
        pos, quat, q = clip.start_pose()
        nv = env.backend.model.nv
        env.backend.set_state(
            np.array([0]), np.concatenate([pos, quat, q])[None], np.zeros((1, nv))
        )
        env.action.zero_()
        env.last_action.zero_()
        obs = env._observations()
        env._obs = obs
        acc = tm.EpisodeAccumulator()
        m_idx = layout.MODALITIES.index(modality)
        last = int(min(clip.num_frames - 1, round(seconds * 50)))
        frames = []
        with torch.inference_mode():
            for k in range(last):
                if k < standby_frames:
                    action = torch.zeros(1, 29)
                else:
                    action = policy(obs[OBS_GROUP[modality]], obs["proprio"], m_idx)
                obs, _, dones, _ = env.step(action)
                s = env.last_tracking_state
                acc.add(
                    tm.step_metrics(
                        s.body_pos,
                        s.body_quat,
                        s.body_lin_vel,
                        s.joint_pos,
                        s.ref_body_pos,
                        s.ref_body_quat,
                        s.ref_body_lin_vel,
                        s.ref_joint_pos,
                    )
                )
                frames.append(k + 1)
                if bool(dones[0]):  # the env resets after a termination; the episode is over
                    break
    finally:
        env.close()
    out = acc.summary()
    ff = out["failure_step"]
    # periods the policy drove, of the scored ones (the episode ends at its failure, like m3imic-eval's)
    policy_steps = max(len(frames) - standby_frames, 0)
    out.update(
        {
            "failure_time_s": None if ff is None else frames[ff] / 50.0,
            "tracking_fraction": policy_steps / max(len(frames), 1),
            "curve_frames": frames,
            "curve_mpkpe_mm": acc.curve_mpkpe_mm,
            "modality": modality,
        }
    )
    return out


def compare(a: dict, b: dict, tolerance: float) -> dict:
    """Relative gaps of the episode means and the largest per-frame E_mpkpe difference."""
    rel = {k: abs(b[k] - a[k]) / max(abs(a[k]), 1e-9) for k in ("mpkpe_mm", "mpjae_rad", "vel_mps")}
    fa = dict(zip(a["curve_frames"], a["curve_mpkpe_mm"]))
    fb = dict(zip(b["curve_frames"], b["curve_mpkpe_mm"]))
    common = sorted(set(fa) & set(fb))
    upto = min(
        a["failure_step"] if a["failure_step"] is not None else 10**9,
        b["failure_step"] if b["failure_step"] is not None else 10**9,
    )
    common = (
        [f for f in common if f <= (common[upto] if upto < len(common) else common[-1])]
        if common
        else []
    )
    curve_gap = max((abs(fa[f] - fb[f]) for f in common), default=float("nan"))
    ok = rel["mpkpe_mm"] <= tolerance and a["success"] == b["success"]
    return {
        "relative": rel,
        "curve_max_abs_mm": curve_gap,
        "curve_frames": len(common),
        "pass": bool(ok),
    }


CURVE_FRAMES = (1, 5, 10, 20, 30, 40)


def _curve_row(mod: str, v: dict) -> str:
    a = dict(zip(v["training_env"]["curve_frames"], v["training_env"]["curve_mpkpe_mm"]))
    b = dict(zip(v["ros"]["curve_frames"], v["ros"]["curve_mpkpe_mm"]))
    cells = [f"{a[f]:.1f} / {b[f]:.1f}" if f in a and f in b else "–" for f in CURVE_FRAMES]
    return f"| {mod} | " + " | ".join(cells) + " |"


def _clip_section(
    clip: ReferenceClip, a, policy_params: dict, domain_id: int
) -> tuple[list[str], dict]:
    """Both sides on one clip, every modality asked for: the clip's markdown section and raw results."""
    from .demo import run_one

    mods = list(MODALITIES) if a.modality == "all" else [a.modality]
    rows, cmp_rows, raw = [], [], {}
    for mod in mods:
        cfg = StackConfig(
            modality=mod,
            clip=str(clip.path),
            seconds=a.seconds,
            clock_mode="lockstep",
            hold_base=a.hold_base,
            policy=a.policy,
            workdir=a.workdir.resolve(),
            policy_params=policy_params,
        )
        t0 = time.monotonic()
        for attempt in (1, 2):  # a run whose policy never took over is retried once (see the notes)
            ros = run_one(cfg, clip, domain_id, a.workdir.resolve() / "logs", 900.0)
            late = ros["first_tracking_frame"] is None or ros["first_tracking_frame"] > 25
            if not late:
                break
            print(
                f"[parity] {mod}: attempt {attempt}: the policy "
                f"{'never tracked' if ros['first_tracking_frame'] is None else 'started late'} "
                f"(reference lag up to {ros['reference_lag_max_s']:.2f} s)"
                + ("; again" if attempt == 1 else "; giving up")
            )
        ros["attempts"] = attempt
        k = ros["first_tracking_frame"] or 0
        train = training_env_run(a.policy, clip, mod, a.seconds, standby_frames=k)
        c = compare(train, ros, a.tolerance)
        if late:  # no policy on side (b): nothing to compare
            c["pass"] = False
        raw[mod] = {"training_env": train, "ros": ros, "comparison": c, "standby_frames": k}
        rows += [("(a) training env", mod, train), ("(b) ROS graph, lockstep", mod, ros)]
        r = c["relative"]
        cmp_rows.append(
            f"| {mod} | {k if not late else 'never tracked'} | {100 * r['mpkpe_mm']:.1f} % | {100 * r['mpjae_rad']:.1f} % | "
            f"{100 * r['vel_mps']:.1f} % | {c['curve_max_abs_mm']:.1f} mm over {c['curve_frames']} frames | "
            f"{1000 * ros['reference_lag_max_s']:.0f} ms | "
            f"{'PASS' if c['pass'] else 'FAIL'} |"
        )
        print(f"[parity] {clip.name} {mod}: {cmp_rows[-1]}  ({time.monotonic() - t0:.0f} s)")
    md = [
        f"## {clip.name}, {min(a.seconds, clip.duration):.1f} s\n",
        report.markdown_table(rows),
        f"\n| modality | standby periods before the policy (b) | ΔE_mpkpe | ΔE_mpjae | ΔE_vel | max per-frame ΔE_mpkpe "
        f"| reference lag behind /clock, max (b) | E_mpkpe within {100 * a.tolerance:.0f} % and same success |"
        "\n|---|---|---|---|---|---|---|---|",
        *cmp_rows,
        "",
        "Per-frame E_mpkpe (mm), (a) / (b), at a few clip frames:",
        "",
        "| modality | " + " | ".join(f"frame {f}" for f in CURVE_FRAMES) + " |",
        "|---|" + "---|" * len(CURVE_FRAMES),
        *(_curve_row(m, v) for m, v in raw.items()),
        "",
    ]
    return md, raw


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="parity", description=__doc__.split("\n")[0])
    ap.add_argument("--modality", default="all", choices=[*MODALITIES, "all"])
    ap.add_argument(
        "--clip",
        action="append",
        default=[],
        help="G1 clip (repeatable: a section each; default: the registry default)",
    )
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--policy", default="")
    ap.add_argument(
        "--hold-base", action="store_true", help="(b) only: informative, breaks parity on purpose"
    )
    ap.add_argument("--tolerance", type=float, default=0.10, help="relative E_mpkpe tolerance")
    ap.add_argument("--out", type=Path, default=Path("outputs/parity/parity.md"))
    ap.add_argument("--workdir", type=Path, default=Path("outputs/parity"))
    ap.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME:=VALUE",
        help="(b) only: extra policy_node parameter, e.g. --param inference_backend:=torch (repeatable)",
    )
    a = ap.parse_args(argv)
    policy_params = {}
    for kv in a.param:
        name, sep, value = kv.partition(":=")
        if not sep or not name:
            ap.error(f"--param expects NAME:=VALUE, got {kv!r}")
        policy_params[name] = yaml.safe_load(value)
    from .demo import policy_description

    desc, prov = policy_description(a.policy)
    try:
        clips = [ReferenceClip.load(c) for c in (a.clip or [""])]
        meta = artifact.read_metadata(
            Path(a.policy) if a.policy else artifact.default_artifact_path()
        )
        limits = artifact.target_limits(meta)
    except (FileNotFoundError, ValueError) as e:
        print(f"[parity] {e}", file=sys.stderr)
        return 2
    a.workdir.mkdir(parents=True, exist_ok=True)
    lease = DomainLease()
    sections, raw = [], {}
    try:
        for clip in clips:
            md, raw[clip.name] = _clip_section(clip, a, policy_params, lease.domain_id)
            sections += md
    finally:
        lease.release()
    clip_args = "".join(f" --clip {c}" for c in a.clip)
    md = [
        "# Sim-to-sim parity\n",
        f"{desc}\n",
        *(
            [f"policy_node parameters of (b) beyond the bringup's: {', '.join(a.param)}\n"]
            if a.param
            else []
        ),
        f"Written by `ros2 run m3imic_bringup parity --modality {a.modality} --seconds {a.seconds:g}{clip_args}` "
        "(`src/m3imic_bringup/m3imic_bringup/parity.py`). "
        "(a) the training environment, (b) reference node → policy node → sim node in lockstep; both start "
        "at the clip's first frame at rest and are scored by `m3imic_core.tracking_metrics` on the same frames.\n",
        *sections,
        "Structural differences between (a) and (b), which the numbers above include:",
        "",
        "- Start: the sim is paused at the clip's first frame and resumed only once the policy holds the first "
        "reference window and has sent its command for that instant (`m3imic_bringup.stack` start gate; the sim "
        "applies a command received while paused to the first period). Each run's first tracked frame is the "
        "'standby periods' column above; (a) replays that many periods as zero actions (PD on the default pose).",
        "- The reference nodes run outside the lockstep handshake (the sim waits for the policy's command), so "
        "the policy node holds a tick whose period's window has not arrived yet (`lockstep_reference_wait`) "
        "instead of commanding with an older one; the 'reference lag' column is what was left after that hold.",
        "- Not a difference: both read body poses, velocities and the IMU at the state the period left, (a) "
        "from MuJoCo sensors refreshed by a kinematics pass after `mujoco.rollout`, (b) after `mj_forward` "
        "(`Simulator.refresh`).",
        f"- Not a difference: both clamp q* to the artifact's `commands.target_limits` ({limits}), the policy "
        "node before it commands, the training env before its PD.",
        *(
            [
                "- The anchor position error: (a) from the clip's pelvis position, (b) from the sim's "
                "ground-truth odometry and the reference pelvis dead-reckoned from the reference's "
                "`root_velocity` since tracking started (`m3imic_controller.anchor_error`)."
            ]
            if layout.anchor_position_error_of(meta)
            else []
        ),
        "",
    ]
    a.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = a.out.with_name(a.out.name + ".tmp")
    tmp.write_text("\n".join(md))
    tmp.replace(a.out)
    (a.out.with_suffix(".json")).write_text(json.dumps(raw, indent=1))
    print("\n".join(md))
    print(f"[parity] wrote {a.out} and {a.out.with_suffix('.json')}")
    return 0 if all(v["comparison"]["pass"] for c in raw.values() for v in c.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
