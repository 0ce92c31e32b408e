"""Reward and termination terms of the M3imic tracking task.

Each term is a small function of a :class:`TrackingState` (batched robot and
reference quantities at the current step). The weights and sigmas are those
of the method (``shared/notes/m3imic-method.md``); rewards are
``exp(-err / sigma^2)`` with errors averaged over the 14 tracked bodies, and
body targets are re-anchored to the robot: the reference is moved to the
robot anchor's xy, keeps its own anchor height, and is turned by the yaw
difference of the anchors — the policy is judged on the motion, not on
where in the room it happens.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from m3imic_core import robot, tracking_metrics
from m3imic_core import torch_rotations as tr

ANCHOR = robot.TRACKED_BODIES.index(robot.ANCHOR_BODY)
TERMINATION_IDX = [robot.TRACKED_BODIES.index(b) for b in robot.TERMINATION_BODIES]


@dataclass
class TrackingState:
    """Robot and reference at one step; tensors are (N, ...), world frame unless noted."""

    body_pos: torch.Tensor  # (N, 14, 3)
    body_quat: torch.Tensor  # (N, 14, 4)
    body_lin_vel: torch.Tensor  # (N, 14, 3)
    body_ang_vel: torch.Tensor  # (N, 14, 3)
    joint_pos: torch.Tensor  # (N, 29)
    joint_vel: torch.Tensor  # (N, 29)
    ref_body_pos: torch.Tensor
    ref_body_quat: torch.Tensor
    ref_body_lin_vel: torch.Tensor
    ref_body_ang_vel: torch.Tensor
    ref_joint_pos: torch.Tensor
    action: torch.Tensor  # (N, 29) this step's policy output
    last_action: torch.Tensor  # (N, 29) previous step's
    contact_force: torch.Tensor  # (N, K, 3) net force on bodies that must not touch
    # re-anchored reference bodies (filled by reanchor())
    ref_body_pos_rel: torch.Tensor = field(default=None)  # type: ignore[assignment]
    ref_body_quat_rel: torch.Tensor = field(default=None)  # type: ignore[assignment]

    def reanchor(self) -> TrackingState:
        # one definition with the deployment-side metrics (m3imic_core.tracking_metrics)
        self.ref_body_pos_rel, self.ref_body_quat_rel = tracking_metrics.reanchor(
            self.ref_body_pos, self.ref_body_quat, self.body_pos, self.body_quat
        )
        return self


# ------------------------------------------------------------------ rewards
def _exp(err: torch.Tensor, sigma: float) -> torch.Tensor:
    return torch.exp(-err / sigma**2)


def anchor_lin_vel(s: TrackingState, sigma: float) -> torch.Tensor:
    err = (s.ref_body_lin_vel[:, ANCHOR] - s.body_lin_vel[:, ANCHOR]).square().sum(-1)
    return _exp(err, sigma)


def anchor_position(s: TrackingState, sigma: float) -> torch.Tensor:
    """Global anchor (pelvis) position, world frame, not re-anchored: the one term that sees a robot
    falling behind (or drifting off) the reference — body positions are re-anchored to the robot's
    xy, and the velocity terms (σ 1.0) barely mind 0.3 m/s. Off by default (not in the method's
    table; the BeyondMimic lineage has it at weight 0.5, σ 0.3, docs/training_log.md "E_vel")."""
    err = (s.ref_body_pos[:, ANCHOR] - s.body_pos[:, ANCHOR]).square().sum(-1)
    return _exp(err, sigma)


def end_effector_height_error(s: TrackingState) -> torch.Tensor:
    """(N, 4) reference minus robot height (m) of the feet and wrists, reference re-anchored."""
    return s.ref_body_pos_rel[:, TERMINATION_IDX, 2] - s.body_pos[:, TERMINATION_IDX, 2]


def end_effector_height(s: TrackingState, sigma: float) -> torch.Tensor:
    """Height of the feet and wrists against the re-anchored reference's (the bodies and the error
    of the ``end_effector_height`` termination). Off by default (not in the method's table). Why it
    is there: in ``body_position`` (σ 0.3, error averaged over 14 bodies) a foot 0.25 m too low costs
    5 % of the term, and the loco policies keep their feet 0.03-0.15 m up where a jog lifts them to
    0.3-0.4 m: that termination, not a fall, is the first reason in 87 % of the `loco_v7`/`loco_v6` blend's
    failed episodes (docs/training_log.md, `loco_v9`–`loco_v12`)."""
    return _exp(end_effector_height_error(s).square().mean(-1), sigma)


def anchor_orientation(s: TrackingState, sigma: float) -> torch.Tensor:
    err = tr.quat_error_angle(s.ref_body_quat[:, ANCHOR], s.body_quat[:, ANCHOR]).square()
    return _exp(err, sigma)


def body_position(s: TrackingState, sigma: float) -> torch.Tensor:
    err = (s.ref_body_pos_rel - s.body_pos).square().sum(-1).mean(-1)
    return _exp(err, sigma)


def body_orientation(s: TrackingState, sigma: float) -> torch.Tensor:
    err = tr.quat_error_angle(s.ref_body_quat_rel, s.body_quat).square().mean(-1)
    return _exp(err, sigma)


def body_lin_vel(s: TrackingState, sigma: float) -> torch.Tensor:
    err = (s.ref_body_lin_vel - s.body_lin_vel).square().sum(-1).mean(-1)
    return _exp(err, sigma)


def body_ang_vel(s: TrackingState, sigma: float) -> torch.Tensor:
    err = (s.ref_body_ang_vel - s.body_ang_vel).square().sum(-1).mean(-1)
    return _exp(err, sigma)


def joint_position(s: TrackingState, sigma: float) -> torch.Tensor:
    """Joint angles against the reference's, squared error averaged over the 29 joints. Off by
    default (not in the method's table, where only bodies are tracked). Why it is there: with the
    body terms alone (σ 0.3 m, averaged over 14 bodies) the policies walked with their own short,
    quick steps (knee swing half the reference's) and let the arms do what balance asked, 0.4-0.8
    rad off the reference's on dance (docs/training_log.md, `general_v13`)."""
    return _exp((s.ref_joint_pos - s.joint_pos).square().mean(-1), sigma)


def action_rate(s: TrackingState, sigma: float = 0.0) -> torch.Tensor:
    return (s.action - s.last_action).square().sum(-1)


_SOFT = torch.as_tensor(robot.SOFT_JOINT_LIMITS, dtype=torch.float32)


def joint_limit(s: TrackingState, sigma: float = 0.0) -> torch.Tensor:
    """Sum of how far (rad) joints are outside their soft limits."""
    lim = _SOFT.to(s.joint_pos.device)
    below = (lim[:, 0] - s.joint_pos).clamp_min(0.0)
    above = (s.joint_pos - lim[:, 1]).clamp_min(0.0)
    return (below + above).sum(-1)


def undesired_contacts(s: TrackingState, sigma: float = 0.0) -> torch.Tensor:
    """Number of bodies other than feet/hands pushed on by more than 1 N."""
    return (
        (torch.linalg.norm(s.contact_force, dim=-1) > robot.UNDESIRED_CONTACT_FORCE).float().sum(-1)
    )


#: name -> (function, weight, sigma); weights as in the method (action rate: paper value)
REWARD_TERMS: dict[str, tuple] = {
    "anchor_lin_vel": (anchor_lin_vel, 0.5, 1.0),
    "anchor_orientation": (anchor_orientation, 0.5, 0.4),
    "body_position": (body_position, 1.0, 0.3),
    "body_orientation": (body_orientation, 1.0, 0.4),
    "body_lin_vel": (body_lin_vel, 1.0, 1.0),
    "body_ang_vel": (body_ang_vel, 1.0, 3.14),
    "action_rate": (action_rate, -0.1, 0.0),
    "joint_limit": (joint_limit, -10.0, 0.0),
    "undesired_contacts": (undesired_contacts, -0.1, 0.0),
    "anchor_position": (anchor_position, 0.0, 0.3),  # off: an option, see anchor_position
    "end_effector_height": (
        end_effector_height,
        0.0,
        0.1,
    ),  # off: an option, see end_effector_height
    "joint_position": (joint_position, 0.0, 0.5),  # off: an option, see joint_position
}


def compute_rewards(
    s: TrackingState, weights: dict[str, float], dt: float, sigmas: dict[str, float] | None = None
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Total reward (scaled by the step dt, as in IsaacLab/mjlab) and each weighted term.

    ``weights`` / ``sigmas`` override the table's values by term name (missing names keep them)."""
    sigmas = sigmas or {}
    unknown = sorted(set(weights) - set(REWARD_TERMS)) + sorted(set(sigmas) - set(REWARD_TERMS))
    if unknown:
        raise KeyError(f"unknown reward term(s) {unknown}; terms are {sorted(REWARD_TERMS)}")
    total = torch.zeros(s.joint_pos.shape[0], device=s.joint_pos.device)
    parts = {}
    for name, (fn, default_w, default_sigma) in REWARD_TERMS.items():
        w = weights.get(name, default_w)
        if w == 0.0:
            continue
        r = w * fn(s, sigmas.get(name, default_sigma)) * dt
        parts[name] = r
        total = total + r
    return total, parts


# ------------------------------------------------------------- terminations
@dataclass
class TerminationConfig:
    anchor_height: float = 0.25  # m
    gravity_z: float = 0.8  # error of projected-gravity z
    end_effector_height: float = 0.25  # m, feet and wrists
    #: horizontal distance (m) of the robot's pelvis from the reference's, world frame; 0 = off.
    #: Not in the method's list: a robot that shuffles in place while the reference walks away
    #: loses nothing else (body targets are re-anchored to its own xy). ASAP's HumanoidVerse has
    #: the same kind of test ("motion far"); docs/training_log.md "The drift termination".
    anchor_drift: float = 0.0


def terminations(s: TrackingState, cfg: TerminationConfig) -> dict[str, torch.Tensor]:
    """Boolean (N,) per failure reason (not including time-outs)."""
    anchor_h = (s.ref_body_pos[:, ANCHOR, 2] - s.body_pos[:, ANCHOR, 2]).abs() > cfg.anchor_height
    g_ref = tr.projected_gravity(s.ref_body_quat[:, ANCHOR])[:, 2]
    g_rob = tr.projected_gravity(s.body_quat[:, ANCHOR])[:, 2]
    tilt = (g_ref - g_rob).abs() > cfg.gravity_z
    ee = (end_effector_height_error(s).abs() > cfg.end_effector_height).any(-1)
    out = {"anchor_height": anchor_h, "orientation": tilt, "end_effector_height": ee}
    if cfg.anchor_drift > 0.0:
        drift = torch.linalg.norm(s.ref_body_pos[:, ANCHOR, :2] - s.body_pos[:, ANCHOR, :2], dim=-1)
        out["anchor_drift"] = drift > cfg.anchor_drift
    return out
