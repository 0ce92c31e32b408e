"""Observation layout of the M3imic policy — what training and deployment share.

Reference windows: H = 10 frames spaced DELTA = 2 frames at 50 fps (offsets
0, 2, ..., 18 frames = 0 ... 0.36 s ahead, the current frame included),
clamped at the end of the clip, flattened frame-major.

========  ===================================================  =========
modality  per frame                                            window
========  ===================================================  =========
robot     29 reference joint positions (rad, SDK order)          290
human     21 SMPL-X body joints x 6D rotation (parent-relative) 1260
ee        5 bodies in the reference pelvis frame:               450
          15 positions (m) then 30 rotation values (6D)
========  ===================================================  =========

Actor input: [z (64) || proprioception (96)]; the full actor observation
(all three windows + proprioception) is 2096 values. Critic: [z || 231
privileged]. The term tables below are the single source for names, sizes
and order; tests and the exported metadata are generated from them.

Option beyond the method, ``reference_root_motion``: the actor's proprioception
gains one term, the reference root's own motion over the window (per frame its
linear velocity in its own pelvis frame and its world yaw rate, 4 x 10 = 40
values; 136 in all). The method's encoders see joints, pelvis-frame end effectors
and a root-less SMPL-X pose, so nothing the actor sees says how fast the reference
travels; this term does, for every modality alike. An artifact records which
layout it was trained with (``reference_root_motion`` in its metadata) and the
policy node builds that one.

Second option, ``anchor_position_error`` (after the root motion when both are
chosen): the reference pelvis position relative to the robot's, in the robot
pelvis frame (3 values), as BeyondMimic's actor sees it. The root motion says how
fast the reference travels, not how far behind the robot already is; this term
does. Deployed, it needs the robot pelvis's odometry: the policy node dead-reckons
the reference pelvis from its velocity since tracking started
(``m3imic_controller.anchor_error``) and takes odometry as part of the robot state.
"""

from __future__ import annotations

from m3imic_core import robot

HORIZON = 10  # H, frames per reference window
DELTA = 2  # frame spacing inside the window, in 50 fps frames
#: an action prior's reference frame, the one the next step tracks (one frame ahead), as weights of
#: the window's first two frames (DELTA frames apart)
PRIOR_FRAME_WEIGHTS = (1.0 - 1.0 / DELTA, 1.0 / DELTA)
WINDOW_OFFSETS = tuple(i * DELTA for i in range(HORIZON))  # 0..18
FRAME_DT = DELTA / robot.MOTION_FPS  # 0.04 s between window frames
LATENT_DIM = 64

MODALITIES = ("robot", "human", "ee")

#: SMPL-X body joints (no pelvis/root), in SMPL-X order — AMASS ``pose_body``.
SMPLX_BODY_JOINTS: tuple[str, ...] = (
    "left_hip",
    "right_hip",
    "spine1",
    "left_knee",
    "right_knee",
    "spine2",
    "left_ankle",
    "right_ankle",
    "spine3",
    "left_foot",
    "right_foot",
    "neck",
    "left_collar",
    "right_collar",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
)
#: parent of each SMPL-X joint (index into ("pelvis",) + SMPLX_BODY_JOINTS)
SMPLX_PARENTS: tuple[int, ...] = (
    0,
    0,
    0,
    1,
    2,
    3,
    4,
    5,
    6,
    7,
    8,
    9,
    9,
    9,
    12,
    13,
    14,
    16,
    17,
    18,
    19,
)
NUM_SMPLX_JOINTS = len(SMPLX_BODY_JOINTS)  # 21
#: SMPL-X's canonical body axes (x = the body's left, y = up, z = forward) as columns in a Z-up world
#: facing +x (the G1 pelvis convention): an upright subject's root orientation; ``R_root = R_pelvis @ M``
SMPLX_CANONICAL_TO_ZUP = ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0))

FRAME_DIMS = {
    "robot": robot.NUM_JOINTS,  # 29
    "human": NUM_SMPLX_JOINTS * 6,  # 126
    "ee": len(robot.END_EFFECTOR_BODIES) * 9,  # 45
}
WINDOW_DIMS = {m: HORIZON * d for m, d in FRAME_DIMS.items()}  # 290, 1260, 450

#: (name, size) in order — actor proprioception, 96 values
PROPRIOCEPTION_TERMS: tuple[tuple[str, int], ...] = (
    ("anchor_orientation_error_6d", 6),  # 6D of R_robot^-1 R_ref (pelvis)
    ("base_angular_velocity", 3),  # rad/s, pelvis IMU frame
    ("joint_position_rel", robot.NUM_JOINTS),  # q - q_default, rad
    ("joint_velocity", robot.NUM_JOINTS),  # rad/s
    ("last_action", robot.NUM_JOINTS),  # previous policy output (unscaled)
)
PROPRIOCEPTION_DIM = sum(s for _, s in PROPRIOCEPTION_TERMS)

#: per window frame: reference root linear velocity in its own pelvis frame (m/s, 3), world yaw rate (rad/s)
ROOT_MOTION_FRAME_DIM = 4
#: the optional proprioception term (``reference_root_motion``), appended after the method's
ROOT_MOTION_TERM = ("reference_root_motion", HORIZON * ROOT_MOTION_FRAME_DIM)
#: the second optional term (``anchor_position_error``): reference pelvis - robot pelvis, robot frame (m)
ANCHOR_ERROR_TERM = ("anchor_position_error", 3)


def proprioception_terms(
    reference_root_motion: bool = False, anchor_position_error: bool = False
) -> tuple[tuple[str, int], ...]:
    """The actor's proprioception terms: the method's, then each chosen option in this order."""
    return (
        PROPRIOCEPTION_TERMS
        + ((ROOT_MOTION_TERM,) if reference_root_motion else ())
        + ((ANCHOR_ERROR_TERM,) if anchor_position_error else ())
    )


def proprioception_dim(
    reference_root_motion: bool = False, anchor_position_error: bool = False
) -> int:
    return sum(s for _, s in proprioception_terms(reference_root_motion, anchor_position_error))


#: (name, size) in order — privileged critic observation, 231 values
PRIVILEGED_TERMS: tuple[tuple[str, int], ...] = (
    ("anchor_position_error_b", 3),  # ref anchor pos - robot anchor pos, robot frame, m
    ("anchor_orientation_error_6d", 6),
    ("body_positions_b", 3 * len(robot.TRACKED_BODIES)),  # robot bodies in robot anchor frame
    ("body_orientations_6d_b", 6 * len(robot.TRACKED_BODIES)),
    ("base_linear_velocity_b", 3),  # m/s
    ("base_angular_velocity_b", 3),  # rad/s
    ("projected_gravity", 3),
    ("joint_position_rel", robot.NUM_JOINTS),
    ("joint_velocity", robot.NUM_JOINTS),
    ("last_action", robot.NUM_JOINTS),
)
PRIVILEGED_DIM = sum(s for _, s in PRIVILEGED_TERMS)

ACTOR_OBS_DIM = sum(WINDOW_DIMS.values()) + PROPRIOCEPTION_DIM  # 2096

#: observation noise (uniform +/-) added to proprioception terms in training
PROPRIOCEPTION_NOISE = {
    "anchor_orientation_error_6d": 0.05,
    "base_angular_velocity": 0.2,
    "joint_position_rel": 0.01,
    "joint_velocity": 0.5,
    "last_action": 0.0,
    # a live source differences noisy poses; BeyondMimic's base-velocity noise is +/-0.5 m/s
    "reference_root_motion": 0.1,
    # BeyondMimic's anchor-position noise: an odometry estimate is no better than this
    "anchor_position_error": 0.25,
}


def term_slices(terms: tuple[tuple[str, int], ...]) -> dict[str, slice]:
    out, i = {}, 0
    for name, size in terms:
        out[name] = slice(i, i + size)
        i += size
    return out


def layout_metadata(
    reference_root_motion: bool = False, anchor_position_error: bool = False
) -> dict:
    """The layout as plain data, stored in and checked against exported policies.

    An option's flag appears only when chosen, so artifacts of the method's layout (all those
    written before the options existed) read the same as before.
    """
    meta = {
        "horizon": HORIZON,
        "delta": DELTA,
        "window_offsets": list(WINDOW_OFFSETS),
        "frame_dt": FRAME_DT,
        "motion_fps": robot.MOTION_FPS,
        "latent_dim": LATENT_DIM,
        "modalities": list(MODALITIES),
        "frame_dims": dict(FRAME_DIMS),
        "window_dims": dict(WINDOW_DIMS),
        "proprioception_terms": [
            list(t) for t in proprioception_terms(reference_root_motion, anchor_position_error)
        ],
        "smplx_body_joints": list(SMPLX_BODY_JOINTS),
        "end_effector_bodies": list(robot.END_EFFECTOR_BODIES),
    }
    if reference_root_motion:
        meta["reference_root_motion"] = True
    if anchor_position_error:
        meta["anchor_position_error"] = True
    return meta


def _option_of(meta: dict, name: str) -> bool:
    lay = meta.get("layout")
    return isinstance(lay, dict) and lay.get(name) is True


def reference_root_motion_of(meta: dict) -> bool:
    """Whether an artifact's metadata (the whole of it) declares the root-motion layout."""
    return _option_of(meta, "reference_root_motion")


def anchor_position_error_of(meta: dict) -> bool:
    """Whether an artifact's metadata declares the anchor-position-error term."""
    return _option_of(meta, "anchor_position_error")


def proprioception_dim_of(meta: dict) -> int:
    """The proprioception size an artifact's network takes (96; +40 root motion; +3 anchor error)."""
    return proprioception_dim(reference_root_motion_of(meta), anchor_position_error_of(meta))
