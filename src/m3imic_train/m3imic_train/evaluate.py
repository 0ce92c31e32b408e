"""``m3imic-eval``: the paper's metrics for an exported policy, per modality.

For each modality (pi^r robot, pi^h human, pi^e end-effector) and split,
every environment starts one episode in the clips (curriculum,
randomisation, pushes and noise off) and runs it until a termination, the
end of its clip or 10 s. By default the starts are spread evenly over the
split's 1 s segments (one random offset, then every S/N-th segment, a random
frame within each), so each clip gets episodes in proportion to its length
and two seeds differ only by where in a segment they start; ``--starts
random`` draws the segments with replacement, as before 2026-12-14 (with 256
starts, two seeds of one policy were 5 points apart). Per episode:

* success — the root (pelvis) orientation stayed within 45 deg of the
  reference for the whole episode and no termination fired (``--success
  strict``, the default); ``--success paper`` applies the paper's criterion
  alone: the training terminations are off and an episode ends at its first
  45 deg violation (the `loco_v7`/`loco_v6` blend: 89.6 % strict, 91.8 % paper, the
  difference being feet kept lower than a jog's; docs/training_log.md,
  `loco_v9`–`loco_v12`);
* E_mpkpe — root-relative mean per-keypoint position error of the 14 tracked
  bodies (mm), averaged over the episode's steps;
* E_mpjae — mean absolute joint angle error (rad);
* E_vel — root linear velocity error (m/s);
* failure reason — the first thing that went wrong in a failed episode: a
  training termination (``anchor_height``, ``orientation`` (projected
  gravity), ``end_effector_height``, ``anchor_drift`` where configured) or
  ``orientation_45`` (the success criterion alone), and the clip time it
  happened at: moments where several episodes fail are listed as hot spots
  (:func:`hot_spots`).

* drift — the world-frame horizontal distance between the robot's pelvis and
  the reference's at the episode's end, and the travel ratio: the robot's
  pelvis displacement over the reference's (episodes whose reference moves
  at least 0.5 m). The paper's metrics are root-relative, so a robot that
  marches in place while its reference walks away scores well on them.

The policy is the exported artifact, the network the policy node runs; the
observations are built by the training environment. ``--dataset`` is any
folder built by ``m3imic-data`` (a user's own motion too). Writes markdown
tables (overall, per motion category — registry locomotion, G1-moves dance
and karate, Bandai human capture —, the moments where episodes fail, and per
clip: an overall success figure hides which motions fail), a JSON file and a
plot to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from m3imic_core import artifact, layout, robot, tracking_metrics
from m3imic_train import terms
from m3imic_train.env import M3imicEnv
from m3imic_train.env_config import EnvConfig
from m3imic_train.motion_library import MotionLibrary

ANCHOR = tracking_metrics.ANCHOR
OBS_GROUP = {"robot": "ref_robot", "human": "ref_human", "ee": "ref_ee"}
#: why an episode failed, first reason first (the training terminations, then the 45 deg success test)
FAILURE_REASONS = (
    "anchor_height",
    "orientation",
    "end_effector_height",
    "anchor_drift",
    "orientation_45",
)
#: which end effector ended an ``end_effector_height`` failure, and how: "<body> low" (the robot's
#: below the reference's) or "<body> high"; index ``2 * body + (1 if high)`` over TERMINATION_BODIES
END_EFFECTOR_FAILURES = tuple(
    f"{name.removesuffix('_link').replace('_roll', '').replace('_yaw', '')} {side}"
    for name in robot.TERMINATION_BODIES
    for side in ("low", "high")
)
#: episodes whose reference pelvis moves less than this (m) have no travel ratio
MIN_TRAVEL_M = 0.5
#: motion categories by clip-id prefix (the dataset's sources, dance and karate apart), first match wins
CATEGORIES = (
    ("amp_", "locomotion (registry)"),
    ("g1moves_dance", "dance (G1-moves)"),
    ("g1moves_karate", "karate (G1-moves)"),
    ("bandai_", "human capture (Bandai BVH)"),
    ("user_", "user motion (m3imic-data build --from)"),
)


def category_of(clip_name: str) -> str:
    """The motion category of a dataset clip (``other`` for a folder of a user's own motion)."""
    return next((c for prefix, c in CATEGORIES if clip_name.startswith(prefix)), "other")


@dataclass
class EpisodeMetrics:
    success: np.ndarray  # (E,) bool
    mpkpe_mm: np.ndarray
    mpjae_rad: np.ndarray
    vel_mps: np.ndarray
    speed_mps: np.ndarray  # (E,) mean horizontal pelvis speed of the robot
    ref_speed_mps: np.ndarray  # (E,) and of the reference over the same steps
    length_s: np.ndarray
    error_curve_mm: np.ndarray  # (T,) mean mpkpe over running episodes per step
    clip: np.ndarray  # (E,) index of the clip the episode ran on
    failure: (
        np.ndarray
    )  # (E,) index into FAILURE_REASONS of a failed episode's first reason, -1 if it succeeded
    drift_m: (
        np.ndarray
    )  # (E,) world-frame horizontal pelvis distance robot - reference at the episode's end
    travel: (
        np.ndarray
    )  # (E,) robot / reference horizontal pelvis displacement over the episode (NaN: < 0.5 m)
    end_effector: (
        np.ndarray
    )  # (E,) index into END_EFFECTOR_FAILURES of an end_effector_height first failure, else -1
    failure_at_s: np.ndarray  # (E,) clip time (s) of a failed episode's first failure, NaN if none

    def summary(self, mask: np.ndarray | None = None) -> dict[str, float]:
        """Means over the episodes (those where ``mask`` is true, if given)."""
        m = np.ones(self.success.shape, dtype=bool) if mask is None else mask
        return {
            "episodes": int(m.sum()),
            "success_pct": 100.0 * float(self.success[m].mean()),
            "mpkpe_mm": float(self.mpkpe_mm[m].mean()),
            "mpjae_rad": float(self.mpjae_rad[m].mean()),
            "vel_mps": float(self.vel_mps[m].mean()),
            "speed_mps": float(self.speed_mps[m].mean()),
            "ref_speed_mps": float(self.ref_speed_mps[m].mean()),
            "episode_s": float(self.length_s[m].mean()),
            "drift_m": float(self.drift_m[m].mean()),
            "travel_ratio": float(np.nanmean(self.travel[m]))
            if np.isfinite(self.travel[m]).any()
            else float("nan"),
            "failures": {
                r: int((self.failure[m] == i).sum())
                for i, r in enumerate(FAILURE_REASONS)
                if (self.failure[m] == i).any()
            },
            "end_effector_failures": {
                r: int((self.end_effector[m] == i).sum())
                for i, r in enumerate(END_EFFECTOR_FAILURES)
                if (self.end_effector[m] == i).any()
            },
        }

    def per_clip(self, clip_names: list[str]) -> dict[str, dict[str, float]]:
        """The summary of each clip's episodes (clips no episode started on are left out)."""
        return {
            name: self.summary(self.clip == c)
            for c, name in enumerate(clip_names)
            if (self.clip == c).any()
        }


#: a hot spot: HOT_SPOT_EPISODES or more failures of one clip, each within HOT_SPOT_GAP_S of the
#: clip time of the one before
HOT_SPOT_GAP_S = 0.1
HOT_SPOT_EPISODES = 3


def first_reason_labels(m: EpisodeMetrics) -> list[str]:
    """Each episode's first failure reason, the end effector and side for an end-effector one
    ("left_wrist low"); "" for a success."""
    return [
        END_EFFECTOR_FAILURES[e] if e >= 0 else (FAILURE_REASONS[f] if f >= 0 else "")
        for f, e in zip(m.failure.tolist(), m.end_effector.tolist())
    ]


def hot_spots(
    m: EpisodeMetrics,
    clip_names: list[str],
    gap_s: float = HOT_SPOT_GAP_S,
    min_episodes: int = HOT_SPOT_EPISODES,
) -> list[dict]:
    """The moments of a clip where several episodes fail, most failures first: ``{"clip", "at_s"
    (median failure time), "from_s", "to_s", "episodes", "reasons": {label: count}}``.

    With starts spread over a clip, every episode that starts before a moment the policy cannot
    follow ends there, so a handful of such moments (a foot lifted fast, an arm thrown up) can
    hold most of a category's failures: these are what to look at, or to train on, first.
    """
    labels = first_reason_labels(m)
    spots = []
    for c in np.unique(m.clip[np.isfinite(m.failure_at_s)]):
        eps = np.flatnonzero((m.clip == c) & np.isfinite(m.failure_at_s))
        eps = eps[np.argsort(m.failure_at_s[eps], kind="stable")]
        t = m.failure_at_s[eps]
        for group in np.split(eps, np.flatnonzero(np.diff(t) > gap_s) + 1):
            if group.size < min_episodes:
                continue
            reasons: dict[str, int] = {}
            for e in group:
                reasons[labels[e]] = reasons.get(labels[e], 0) + 1
            times = m.failure_at_s[group]
            spots.append(
                {
                    "clip": clip_names[int(c)],
                    "at_s": round(float(np.median(times)), 2),
                    "from_s": round(float(times.min()), 2),
                    "to_s": round(float(times.max()), 2),
                    "episodes": int(group.size),
                    "reasons": dict(sorted(reasons.items(), key=lambda kv: -kv[1])),
                }
            )
    return sorted(spots, key=lambda h: (-h["episodes"], h["clip"], h["at_s"]))


def with_reference_speed(
    spots: list[dict], lib: MotionLibrary, before_s: float = 0.3
) -> list[dict]:
    """Each hot spot with ``ref_ee_vz_mps``: the fastest vertical speed of a foot or wrist of the
    reference over the ``before_s`` seconds up to it (the end effectors of the termination)."""
    idx = [robot.TRACKED_BODIES.index(b) for b in robot.TERMINATION_BODIES]
    z = lib.body_pos_w[:, idx, 2].cpu().numpy()
    names = list(lib.clip_names)
    speeds: dict[int, np.ndarray] = {}  # per clip with a spot, (frames, 4) vertical speeds
    for h in spots:
        c = names.index(h["clip"])
        start, n = int(lib.clip_start[c]), int(lib.clip_len[c])
        if c not in speeds:
            speeds[c] = np.abs(np.gradient(z[start : start + n], axis=0)) * robot.MOTION_FPS
        vz = speeds[c]
        hi = min(n, int(round(h["at_s"] * robot.MOTION_FPS)) + 1)
        lo = max(0, hi - 1 - int(round(before_s * robot.MOTION_FPS)))
        h["ref_ee_vz_mps"] = round(float(vz[lo:hi].max()), 2) if hi > lo else float("nan")
    return spots


def episode_steps(
    env: M3imicEnv, policy, modality: str = "robot", max_steps: int | None = None
) -> Iterator[torch.Tensor]:
    """Step one episode per environment from where it stands, yielding after each step which
    environments were still in their first episode before it (``env.last_tracking_state`` holds
    that step's state); ends when every episode has, or after ``max_steps``. For studies that
    record more than :func:`run_episodes` does."""
    m_idx = layout.MODALITIES.index(modality)
    active = torch.ones(env.num_envs, dtype=torch.bool)
    obs = env.get_observations()
    for _ in range(max_steps or env.max_episode_length):
        with torch.inference_mode():  # not held across the yield: the caller's code is its own
            obs, _, dones, _ = env.step(policy(obs[OBS_GROUP[modality]], obs["proprio"], m_idx))
        yield active.clone()
        active &= ~dones
        if not active.any():
            return


def worst_end_effector(err: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """From (N, 4) end-effector height errors (reference minus robot, ``terms.
    end_effector_height_error``): the index into TERMINATION_BODIES of the one furthest off, and
    whether the robot's is above the reference's."""
    body = err.abs().argmax(-1)
    return body, err.gather(-1, body[:, None])[:, 0] < 0


def run_episodes(
    env: M3imicEnv,
    policy,
    modality: str,
    end_at_violation: bool = False,
    progress: str | None = None,
) -> EpisodeMetrics:
    """One episode per environment from its reset point; returns per-episode metrics.

    ``end_at_violation``: an episode also ends at its first 45 deg orientation violation (else it runs
    on to a termination, counted failed, so that its errors include what followed). ``progress``: a
    label for a progress bar on stderr (control steps, episodes still running, ETA); None for none."""
    N = env.num_envs
    m_idx = layout.MODALITIES.index(modality)
    active = torch.ones(N, dtype=torch.bool)
    failed = torch.zeros(N, dtype=torch.bool)
    reason = torch.full((N,), -1, dtype=torch.long)
    end_effector = torch.full((N,), -1, dtype=torch.long)
    failure_frame = torch.full((N,), -1, dtype=torch.long)  # local clip frame of the first failure
    ee_reason = FAILURE_REASONS.index("end_effector_height")
    sums = {k: torch.zeros(N) for k in ("mpkpe", "mpjae", "vel", "speed", "ref_speed")}
    steps = torch.zeros(N)
    curve = []
    clip = env.clip.clone()  # episodes start at their reset points; one episode per env
    start = last = (
        None  # (robot, reference) world pelvis xy at the first step / at each env's last active step
    )
    obs = env.get_observations()
    bar = tqdm(
        total=env.max_episode_length,
        desc=progress,
        unit="step",
        disable=progress is None,
        file=sys.stderr,
        dynamic_ncols=True,
    )
    with bar, torch.inference_mode():
        for _ in range(env.max_episode_length):
            action = policy(obs[OBS_GROUP[modality]], obs["proprio"], m_idx)
            obs, _, dones, extras = env.step(action)
            s = env.last_tracking_state
            mpkpe = env._mpkpe(s)
            mpjae = tracking_metrics.mpjae(s.joint_pos, s.ref_joint_pos)
            vel = tracking_metrics.anchor_velocity_error(s.body_lin_vel, s.ref_body_lin_vel)
            speed = torch.linalg.norm(s.body_lin_vel[:, ANCHOR, :2], dim=-1)
            ref_speed = torch.linalg.norm(s.ref_body_lin_vel[:, ANCHOR, :2], dim=-1)
            for k, v in (
                ("mpkpe", mpkpe),
                ("mpjae", mpjae),
                ("vel", vel),
                ("speed", speed),
                ("ref_speed", ref_speed),
            ):
                sums[k] += torch.where(active, v, torch.zeros_like(v))
            xy = (s.body_pos[:, ANCHOR, :2].clone(), s.ref_body_pos[:, ANCHOR, :2].clone())
            if start is None:
                start, last = xy, (xy[0].clone(), xy[1].clone())
            for held, now in zip(last, xy):
                held[active] = now[active]
            steps += active.float()
            curve.append(float(1000.0 * mpkpe[active].mean()) if active.any() else np.nan)
            ended = dones & active
            first = active & ~failed
            for i, r in reversed(list(enumerate(FAILURE_REASONS))):  # the first listed reason wins
                hit = (
                    env.last_orientation_violation
                    if r == "orientation_45"
                    else env.last_failures.get(r)
                )
                if hit is not None:
                    reason = torch.where(first & hit, i, reason)
            newly = first & (reason >= 0) & (failure_frame < 0)
            if newly.any():
                local = env.last_frame - env.motions.clip_start[clip]
                failure_frame = torch.where(newly, local, failure_frame)
            ee_first = first & (reason == ee_reason)
            if ee_first.any():  # the end effector furthest off, and whether it was below or above
                body, high = worst_end_effector(terms.end_effector_height_error(s))
                end_effector = torch.where(ee_first, 2 * body + high.long(), end_effector)
            failed |= ended & ~extras["time_outs"]
            failed |= active & env.last_orientation_violation
            active &= ~dones
            if end_at_violation:
                active &= ~env.last_orientation_violation
            bar.update()
            bar.set_postfix(running=int(active.sum()), refresh=False)
            if not active.any():
                break
    n = steps.clamp_min(1)
    robot_travel = torch.linalg.norm(last[0] - start[0], dim=-1)
    ref_travel = torch.linalg.norm(last[1] - start[1], dim=-1)
    travel = torch.where(
        ref_travel >= MIN_TRAVEL_M, robot_travel / ref_travel.clamp_min(1e-9), torch.nan
    )
    return EpisodeMetrics(
        success=(~failed).numpy(),
        mpkpe_mm=(1000.0 * sums["mpkpe"] / n).numpy(),
        mpjae_rad=(sums["mpjae"] / n).numpy(),
        vel_mps=(sums["vel"] / n).numpy(),
        speed_mps=(sums["speed"] / n).numpy(),
        ref_speed_mps=(sums["ref_speed"] / n).numpy(),
        length_s=(steps * env.dt).numpy(),
        error_curve_mm=np.array(curve),
        clip=clip.numpy(),
        failure=reason.numpy(),
        end_effector=end_effector.numpy(),
        failure_at_s=np.where(
            failure_frame.numpy() >= 0, failure_frame.numpy() / robot.MOTION_FPS, np.nan
        ),
        drift_m=torch.linalg.norm(last[0] - last[1], dim=-1).numpy(),
        travel=travel.numpy(),
    )


STARTS = ("even", "random")
SUCCESS = ("strict", "paper")


def random_segments(num_segments: int, n: int, seed: int) -> torch.Tensor:
    """``n`` segment ids drawn uniformly with replacement."""
    return torch.randint(0, num_segments, (n,), generator=torch.Generator().manual_seed(seed))


def even_segments(num_segments: int, n: int, seed: int) -> torch.Tensor:
    """``n`` segment ids spread evenly over ``num_segments`` (systematic sampling, one random offset)."""
    u = float(torch.rand(1, generator=torch.Generator().manual_seed(seed)))
    return (
        ((torch.arange(n, dtype=torch.float64) + u) * (num_segments / n))
        .long()
        .clamp_max(num_segments - 1)
    )


def evaluation_env_config(
    meta: dict, num_envs: int, seed: int, base_cfg: EnvConfig | None = None
) -> EnvConfig:
    """The evaluation env (curriculum, randomisation and noise off) for an artifact: its target
    clamp and observations come from the artifact's metadata, so a policy is never run on inputs it
    was not trained with."""
    cfg = (base_cfg or EnvConfig()).evaluation()
    cfg.num_envs, cfg.seed = num_envs, seed
    cfg.target_limits = artifact.target_limits(meta)
    cfg.reference_root_motion = layout.reference_root_motion_of(meta)
    cfg.anchor_position_error = layout.anchor_position_error_of(meta)
    return cfg


def evaluate(
    policy_path: str | Path,
    dataset: str | Path,
    splits: list[str],
    modalities: list[str],
    num_envs: int = 64,
    clips: list[str] | None = None,
    seed: int = 1,
    base_cfg: EnvConfig | None = None,
    starts: str = "even",
    success: str = "strict",
    from_rest: bool = False,
    progress: bool = False,
    from_still: bool = False,
) -> dict:
    """Metrics[split][modality] for an artifact; artifact metadata is validated first.
    ``from_still``: every episode starts in the reference's pose at zero velocity (as ``make demo``
    starts a clip); ``from_rest``: in the default pose. ``progress``: a bar per split and modality
    on stderr."""
    if from_rest and from_still:
        raise ValueError("from_rest and from_still: choose one start")
    if starts not in STARTS:
        raise ValueError(f"starts must be one of {STARTS}, got {starts!r}")
    if success not in SUCCESS:
        raise ValueError(f"success must be one of {SUCCESS}, got {success!r}")
    policy, meta = artifact.load_artifact(policy_path)
    results: dict = {
        "policy": str(policy_path),
        "provenance": meta.get("provenance", {}),
        "starts": starts,
        "success": success,
        "seed": seed,
        "from_rest": from_rest,
        "from_still": from_still,
        "splits": {},
    }
    for split in splits:
        lib = MotionLibrary.from_folder(
            dataset, split=None if split == "all" else split, names=clips or None
        )
        results["splits"][split] = {"clips": lib.num_clips, "per_clip": {}}
        for modality in modalities:
            cfg = evaluation_env_config(meta, num_envs, seed, base_cfg)
            cfg.reset_noise.still = 1.0 if from_still else 0.0
            if success == "paper":  # the 45 deg criterion alone
                cfg.terminations = terms.TerminationConfig(
                    anchor_height=math.inf,
                    gravity_z=math.inf,
                    end_effector_height=math.inf,
                    anchor_drift=0.0,
                )
            env = M3imicEnv(cfg, lib)
            try:
                if starts == "even" or from_rest:
                    seg = (
                        even_segments(lib.num_segments, num_envs, seed)
                        if starts == "even"
                        else random_segments(lib.num_segments, num_envs, seed)
                    )
                    env.reset_at_segments(seg, from_rest=from_rest)
                m = run_episodes(
                    env,
                    policy,
                    modality,
                    end_at_violation=success == "paper",
                    progress=f"{split}/{modality} ({lib.num_clips} clips)" if progress else None,
                )
            finally:
                env.close()
            results["splits"][split][modality] = {
                **m.summary(),
                "error_curve_mm": m.error_curve_mm.tolist(),
            }
            results["splits"][split]["per_clip"][modality] = m.per_clip(list(lib.clip_names))
            results["splits"][split].setdefault("hot_spots", {})[modality] = with_reference_speed(
                hot_spots(m, list(lib.clip_names)), lib
            )
            cats = np.array([category_of(n) for n in lib.clip_names])[m.clip]
            results["splits"][split].setdefault("per_category", {})[modality] = {
                c: m.summary(cats == c) for c in dict.fromkeys(cats.tolist())
            }
    return results


MODALITY_NAMES = {"robot": "π^r (robot)", "human": "π^h (human)", "ee": "π^e (end-effector)"}
_HEADER = (
    "| episodes | success (%) | E_mpkpe (mm) | E_mpjae (rad) | E_vel (m/s) | mean episode (s) "
    "| drift at end (m) | travel robot / ref |"
)


def _row(r: dict) -> str:
    travel = "" if math.isnan(r["travel_ratio"]) else f"{r['travel_ratio']:.2f}"
    return (
        f"{r['episodes']} | {r['success_pct']:.1f} | {r['mpkpe_mm']:.1f} | {r['mpjae_rad']:.3f} | "
        f"{r['vel_mps']:.3f} | {r['episode_s']:.2f} | {r['drift_m']:.2f} | {travel} |"
    )


def markdown_table(results: dict) -> str:
    """The paper's metrics per split and modality, beside the world-frame pelvis drift and travel ratio
    (the paper's metrics are root-relative: a robot that marches in place can score well on them)."""
    lines = ["| split | modality " + _HEADER, "|---|---|" + "---|" * 8]
    for split, per in results["splits"].items():
        for mod in layout.MODALITIES:
            if mod in per:
                lines.append(
                    f"| {split} ({per['clips']} clips) | {MODALITY_NAMES[mod]} | {_row(per[mod])}"
                )
    return "\n".join(lines) + "\n"


def _failures(r: dict) -> str:
    """'reason count, ...', the end-effector failures broken down by body: 'end_effector_height 12
    (left_wrist low 7, right_ankle high 5)'."""
    parts = []
    for k, v in r.get("failures", {}).items():
        ee = r.get("end_effector_failures", {})
        if k == "end_effector_height" and ee:
            v = f"{v} ({', '.join(f'{b} {n}' for b, n in ee.items())})"
        parts.append(f"{k} {v}")
    return ", ".join(parts)


def category_table(results: dict) -> str:
    """The same metrics per motion category (:data:`CATEGORIES`), split and modality, with the
    failures' first reasons: where a policy that walks still falls."""
    lines = [
        "\n### per category\n",
        "| split | category | modality " + _HEADER + " failures: first reason |",
        "|---|---|---|" + "---|" * 9,
    ]
    for split, per in results["splits"].items():
        cats = per.get("per_category", {})
        names = list(dict.fromkeys(c for m in cats.values() for c in m))
        for c in sorted(names):
            for mod in layout.MODALITIES:
                r = cats.get(mod, {}).get(c)
                if r:
                    why = _failures(r)
                    lines.append(f"| {split} | {c} | {MODALITY_NAMES[mod]} | {_row(r)} {why} |")
    return "\n".join(lines) + "\n"


def per_clip_table(results: dict) -> str:
    """Success and E_vel per clip and modality, and the pelvis speed beside the reference's: where an
    overall figure loses its points, and whether a velocity error is a robot that does not keep up."""
    lines = []
    for split, per in results["splits"].items():
        mods = [m for m in layout.MODALITIES if m in per.get("per_clip", {})]
        if not mods:
            continue
        lines += [
            f"\n### {split}: per clip\n",
            "| clip | episodes | "
            + " | ".join(f"success {m} (%)" for m in mods)
            + " | "
            + " | ".join(f"E_vel {m} (m/s)" for m in mods)
            + f" | pelvis speed {mods[0]} / reference (m/s) |"
            + f" failures {mods[0]}: first reason |",
            "|---|---|" + "---|" * (2 * len(mods) + 2),
        ]
        clips = per["per_clip"][mods[0]]
        for name in clips:
            rows = [per["per_clip"][m].get(name) for m in mods]
            succ = " | ".join(f"{r['success_pct']:.0f}" if r else "" for r in rows)
            vel = " | ".join(f"{r['vel_mps']:.2f}" if r else "" for r in rows)
            sp = f"{clips[name]['speed_mps']:.2f} / {clips[name]['ref_speed_mps']:.2f}"
            why = _failures(clips[name])
            lines.append(f"| {name} | {clips[name]['episodes']} | {succ} | {vel} | {sp} | {why} |")
    return "\n".join(lines) + "\n"


def hot_spot_table(results: dict, top: int = 10) -> str:
    """The clip moments where most episodes fail (:func:`hot_spots`), per split and modality, with
    the share of all the row's failures they hold."""
    lines = []
    for split, per in results["splits"].items():
        for mod in layout.MODALITIES:
            spots = per.get("hot_spots", {}).get(mod)
            if mod not in per or spots is None:
                continue
            failed = round(per[mod]["episodes"] * (1 - per[mod]["success_pct"] / 100))
            held = sum(h["episodes"] for h in spots)
            share = f"{100 * held / failed:.0f} %" if failed else "–"
            per_clip = per[mod]["episodes"] / max(1, per["clips"])
            sparse = (
                f" ({per_clip:.1f} episodes per clip: too few for such moments to show; raise "
                "--num-envs or narrow --clips)"
                if per_clip < 2 * HOT_SPOT_EPISODES
                else ""
            )
            lines += [
                f"\n### {split}, {MODALITY_NAMES[mod]}: where episodes fail\n",
                f"{held} of {failed} failed episodes ({share}) end at {len(spots)} moments where "
                f"{HOT_SPOT_EPISODES} or more fail, each within {HOT_SPOT_GAP_S} s of the last"
                + sparse
                + (f"; the {top} with most:" if len(spots) > top else ":"),
            ]
            if spots:
                lines += [
                    "",
                    "| clip | at (s) | from – to (s) | episodes failing there | first reason "
                    "| reference's fastest foot or wrist, 0.3 s before (vertical, m/s) |",
                    "|---|---|---|---|---|---|",
                ]
                for h in spots[:top]:
                    why = ", ".join(f"{r} {n}" for r, n in h["reasons"].items())
                    span = f"{h['from_s']:.2f} – {h['to_s']:.2f}"
                    vz = h.get("ref_ee_vz_mps", float("nan"))
                    lines.append(
                        f"| {h['clip']} | {h['at_s']:.2f} | {span} | {h['episodes']} | {why} "
                        f"| {vz:.2f} |"
                    )
    return "\n".join(lines) + "\n"


def plot(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    for split, per in results["splits"].items():
        for mod in layout.MODALITIES:
            if mod in per:
                c = np.asarray(per[mod]["error_curve_mm"], dtype=float)
                ax.plot(np.arange(c.size) * 0.02, c, label=f"{split} / {mod}")
    ax.set_xlabel("time in episode (s)")
    ax.set_ylabel("E_mpkpe of running episodes (mm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="m3imic-eval", description=__doc__.split("\n")[0])
    ap.add_argument("policy", help="exported artifact (m3imic-export)")
    ap.add_argument("--dataset", default="data/m3imic_dataset")
    ap.add_argument(
        "--splits",
        default="train,test",
        help="comma-separated: train, test, all (every clip, e.g. a folder built with "
        "`m3imic-data build --from`)",
    )
    ap.add_argument("--modalities", default=",".join(layout.MODALITIES))
    ap.add_argument(
        "--clips",
        action="append",
        default=[],
        help="clip ids or patterns (default: all of the split)",
    )
    ap.add_argument("--num-envs", type=int, default=64, help="episodes per split and modality")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument(
        "--starts",
        choices=STARTS,
        default="even",
        help="even: starts spread evenly over the clips' segments (default); random: drawn with replacement",
    )
    ap.add_argument(
        "--success",
        choices=SUCCESS,
        default="strict",
        help="strict: 45 deg test and no training termination (default); paper: the 45 deg test alone",
    )
    ap.add_argument(
        "--from-rest",
        action="store_true",
        help="start every episode with the robot standing still in the default pose under the reference's "
        "pelvis (default: in the reference's state, with its velocity)",
    )
    ap.add_argument(
        "--from-still",
        action="store_true",
        help="start every episode in the reference's pose at zero velocity, as `make demo` starts a clip "
        "under a standing robot",
    )
    ap.add_argument(
        "--out", default="outputs/eval", help="folder for eval.md, eval.json, error.png"
    )
    ap.add_argument("--quiet", action="store_true", help="no progress bars on stderr")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    mods = [m for m in a.modalities.split(",") if m]
    bad = [m for m in mods if m not in layout.MODALITIES]
    if bad:
        print(
            f"m3imic-eval: unknown modalities {bad}; choose from {list(layout.MODALITIES)}",
            file=sys.stderr,
        )
        return 2
    try:
        res = evaluate(
            a.policy,
            a.dataset,
            a.splits.split(","),
            mods,
            a.num_envs,
            a.clips,
            a.seed,
            starts=a.starts,
            success=a.success,
            from_rest=a.from_rest,
            progress=not a.quiet,
            from_still=a.from_still,
        )
    except (artifact.ArtifactError, ValueError, FileNotFoundError) as e:
        print(f"m3imic-eval: {e}", file=sys.stderr)
        return 2
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    table = markdown_table(res)
    start = ", from rest" if a.from_rest else (", from still" if a.from_still else "")
    starts = f"{a.num_envs} starts per row, {a.starts} (seed {a.seed}){start}, success: {a.success}"
    cats = category_table(res)
    (out / "eval.md").write_text(
        f"# m3imic-eval of {a.policy}\n\n{starts}\n\n{table}{cats}{hot_spot_table(res)}"
        f"{per_clip_table(res)}"
    )
    (out / "eval.json").write_text(json.dumps(res, indent=1))
    plot(res, out / "error.png")
    print(table)
    print(cats)
    print(hot_spot_table(res))
    print(per_clip_table(res))
    print(f"m3imic-eval: wrote {out}/eval.md, eval.json, error.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
