"""Unitree G1 (29 DoF, rev 1.0) facts shared by training and deployment.

This module is the single source of truth for everything the policy, the
simulator and a hardware bridge must agree on: joint names and their order,
the default pose, PD gains, effort/velocity limits, action scales and the
bodies the method tracks. Numbers come from the M3imic reference
implementation (see ``shared/notes/m3imic-method.md``); tests check every
name and limit against the compiled MJCF.

Joint order
-----------
The whole stack uses the Unitree SDK / MJCF order (``JOINT_NAMES``): it is
the order of ``g1.xml``, of the G1 low-level command and of the CSV clips.
The IsaacLab breadth-first order used by the authors' policy I/O is
available as ``ISAACLAB_JOINT_NAMES`` with index maps to convert arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# --------------------------------------------------------------------------
# Timing (policy 50 Hz on 200 Hz physics, episodes of 10 s).
# --------------------------------------------------------------------------
PHYSICS_DT = 0.005  # s
DECIMATION = 4  # physics steps per policy step
CONTROL_DT = PHYSICS_DT * DECIMATION  # 0.02 s -> 50 Hz
CONTROL_HZ = 1.0 / CONTROL_DT
MOTION_FPS = 50.0  # reference motions are resampled to the policy rate
EPISODE_LENGTH_S = 10.0

# --------------------------------------------------------------------------
# Joints, in the Unitree SDK / MJCF order used everywhere in this stack.
# --------------------------------------------------------------------------
_LEG = ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll")
_ARM = (
    "shoulder_pitch",
    "shoulder_roll",
    "shoulder_yaw",
    "elbow",
    "wrist_roll",
    "wrist_pitch",
    "wrist_yaw",
)
JOINT_NAMES: tuple[str, ...] = (
    *(f"left_{j}_joint" for j in _LEG),
    *(f"right_{j}_joint" for j in _LEG),
    "waist_yaw_joint",
    "waist_roll_joint",
    "waist_pitch_joint",
    *(f"left_{j}_joint" for j in _ARM),
    *(f"right_{j}_joint" for j in _ARM),
)
NUM_JOINTS = len(JOINT_NAMES)  # 29

_PARTS = {
    "legs": ("hip", "knee", "ankle"),
    "waist": ("waist",),
    "arms": ("shoulder", "elbow", "wrist"),
}
#: joint indices by body part (lists: they index arrays and tensors), for per-part figures
#: (bench/joint_tracking.py, bench/latent_content.py) and the action prior's joints
JOINT_GROUPS: dict[str, list[int]] = {
    group: [
        i
        for i, n in enumerate(JOINT_NAMES)
        if n.removeprefix("left_").removeprefix("right_").split("_")[0] in parts
    ]
    for group, parts in _PARTS.items()
}

# IsaacLab breadth-first order (policy inputs/outputs of the reference code).
ISAACLAB_JOINT_NAMES: tuple[str, ...] = tuple(
    f"{n}_joint"
    for n in (
        "left_hip_pitch",
        "right_hip_pitch",
        "waist_yaw",
        "left_hip_roll",
        "right_hip_roll",
        "waist_roll",
        "left_hip_yaw",
        "right_hip_yaw",
        "waist_pitch",
        "left_knee",
        "right_knee",
        "left_shoulder_pitch",
        "right_shoulder_pitch",
        "left_ankle_pitch",
        "right_ankle_pitch",
        "left_shoulder_roll",
        "right_shoulder_roll",
        "left_ankle_roll",
        "right_ankle_roll",
        "left_shoulder_yaw",
        "right_shoulder_yaw",
        "left_elbow",
        "right_elbow",
        "left_wrist_roll",
        "right_wrist_roll",
        "left_wrist_pitch",
        "right_wrist_pitch",
        "left_wrist_yaw",
        "right_wrist_yaw",
    )
)
#: ``x_isaac = x_sdk[SDK_TO_ISAACLAB]``
SDK_TO_ISAACLAB = np.array([JOINT_NAMES.index(n) for n in ISAACLAB_JOINT_NAMES])
#: ``x_sdk = x_isaac[ISAACLAB_TO_SDK]``
ISAACLAB_TO_SDK = np.array([ISAACLAB_JOINT_NAMES.index(n) for n in JOINT_NAMES])


# --------------------------------------------------------------------------
# Actuators: PD gains from the reflected rotor inertia (armature), 10 Hz
# natural frequency, damping ratio 2: K = a w^2, D = 2 * 2 * a * w.
# --------------------------------------------------------------------------
NATURAL_FREQUENCY = 2.0 * math.pi * 10.0  # rad/s
DAMPING_RATIO = 2.0


@dataclass(frozen=True)
class ActuatorGroup:
    """One motor type of the G1 and the joints it drives."""

    name: str
    armature: float  # kg m^2, reflected rotor inertia at the joint
    effort_limit: float  # N m
    velocity_limit: float  # rad/s
    joint_suffixes: tuple[str, ...]

    @property
    def kp(self) -> float:
        """Stiffness in N m / rad."""
        return self.armature * NATURAL_FREQUENCY**2

    @property
    def kd(self) -> float:
        """Damping in N m s / rad."""
        return 2.0 * DAMPING_RATIO * self.armature * NATURAL_FREQUENCY


ACTUATOR_GROUPS: tuple[ActuatorGroup, ...] = (
    ActuatorGroup("7520-14", 0.0101775, 88.0, 32.0, ("hip_pitch", "hip_yaw", "waist_yaw")),
    ActuatorGroup("7520-22", 0.0251019, 139.0, 20.0, ("hip_roll", "knee")),
    ActuatorGroup(
        "2x5020", 0.0072195, 50.0, 37.0, ("ankle_pitch", "ankle_roll", "waist_roll", "waist_pitch")
    ),
    ActuatorGroup(
        "5020",
        0.0036097,
        25.0,
        37.0,
        ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_roll"),
    ),
    ActuatorGroup("4010", 0.00425, 5.0, 22.0, ("wrist_pitch", "wrist_yaw")),
)


def _group_of(joint: str) -> ActuatorGroup:
    stem = joint.removesuffix("_joint").removeprefix("left_").removeprefix("right_")
    for g in ACTUATOR_GROUPS:
        if stem in g.joint_suffixes:
            return g
    raise KeyError(f"no actuator group for joint {joint!r}")


_GROUPS = [_group_of(j) for j in JOINT_NAMES]
ARMATURE = np.array([g.armature for g in _GROUPS])  # kg m^2
KP = np.array([g.kp for g in _GROUPS])  # N m / rad
KD = np.array([g.kd for g in _GROUPS])  # N m s / rad
EFFORT_LIMIT = np.array([g.effort_limit for g in _GROUPS])  # N m
VELOCITY_LIMIT = np.array([g.velocity_limit for g in _GROUPS])  # rad/s
#: target q = default + ACTION_SCALE * action (rad per unit action)
ACTION_SCALE = 0.25 * EFFORT_LIMIT / KP
ACTION_CLIP = 10.0
#: damping used when the robot is put in passive/damping mode (kp = 0)
DAMPING_KD = KD.copy()

# --------------------------------------------------------------------------
# Joint limits (rad), as in g1.xml; soft limits at 90 % of the range.
# --------------------------------------------------------------------------
_LIMITS = {
    "hip_pitch": (-2.5307, 2.8798),
    "left_hip_roll": (-0.5236, 2.9671),
    "right_hip_roll": (-2.9671, 0.5236),
    "hip_yaw": (-2.7576, 2.7576),
    "knee": (-0.087267, 2.8798),
    "ankle_pitch": (-0.87267, 0.5236),
    "ankle_roll": (-0.2618, 0.2618),
    "waist_yaw": (-2.618, 2.618),
    "waist_roll": (-0.52, 0.52),
    "waist_pitch": (-0.52, 0.52),
    "shoulder_pitch": (-3.0892, 2.6704),
    "left_shoulder_roll": (-1.5882, 2.2515),
    "right_shoulder_roll": (-2.2515, 1.5882),
    "shoulder_yaw": (-2.618, 2.618),
    "elbow": (-1.0472, 2.0944),
    "wrist_roll": (-1.97222, 1.97222),
    "wrist_pitch": (-1.61443, 1.61443),
    "wrist_yaw": (-1.61443, 1.61443),
}


def _limit(joint: str) -> tuple[float, float]:
    stem = joint.removesuffix("_joint")
    if stem in _LIMITS:
        return _LIMITS[stem]
    return _LIMITS[stem.removeprefix("left_").removeprefix("right_")]


JOINT_LIMITS = np.array([_limit(j) for j in JOINT_NAMES])  # (29, 2) rad
SOFT_LIMIT_FACTOR = 0.9
_mid = JOINT_LIMITS.mean(axis=1)
_half = 0.5 * (JOINT_LIMITS[:, 1] - JOINT_LIMITS[:, 0]) * SOFT_LIMIT_FACTOR
SOFT_JOINT_LIMITS = np.stack([_mid - _half, _mid + _half], axis=1)  # (29, 2) rad
#: The joint range widened on each side by effort / kp: a target that far past a limit asks the PD
#: for its full effort at the limit, so anywhere in the range a robot at rest can get the whole
#: actuator torque either way, as with no clamp (the method's and BeyondMimic's choice), while the
#: target stays bounded.
EFFORT_TARGET_LIMITS = JOINT_LIMITS + np.stack([-EFFORT_LIMIT / KP, EFFORT_LIMIT / KP], axis=1)
#: Ranges position targets are clamped to, by name: training clamps to one (``env.target_limits``)
#: and writes its name into the artifact (``commands.target_limits``); the policy node clamps to the
#: same. "soft" caps the PD torque toward a limit at kp·(q_soft − q) (about 18 N·m of the ankle
#: pitch's 50 near its limit); "hard" at kp·(q_hard − q) (the waist pitch, kp 28.5 and ±0.52 rad,
#: gets at most 15 of its 50 N·m upright, where a leaning dance needs up to 40); "effort" leaves
#: the actuator's force range as the only bound (``bench/reference_feasibility.py``).
TARGET_LIMITS = {"soft": SOFT_JOINT_LIMITS, "hard": JOINT_LIMITS, "effort": EFFORT_TARGET_LIMITS}

# --------------------------------------------------------------------------
# Default (knees bent) pose.
# --------------------------------------------------------------------------
DEFAULT_ROOT_HEIGHT = 0.76  # m
_DEFAULT = {
    "hip_pitch": -0.312,
    "knee": 0.669,
    "ankle_pitch": -0.363,
    "elbow": 0.6,
    "shoulder_pitch": 0.2,
    "left_shoulder_roll": 0.2,
    "right_shoulder_roll": -0.2,
}


def _default(joint: str) -> float:
    stem = joint.removesuffix("_joint")
    if stem in _DEFAULT:
        return _DEFAULT[stem]
    return _DEFAULT.get(stem.removeprefix("left_").removeprefix("right_"), 0.0)


DEFAULT_JOINT_POS = np.array([_default(j) for j in JOINT_NAMES])  # rad

# --------------------------------------------------------------------------
# Bodies.
# --------------------------------------------------------------------------
ROOT_BODY = "pelvis"
ANCHOR_BODY = "pelvis"
IMU_SITE = "imu_in_pelvis"
TRACKED_BODIES: tuple[str, ...] = (
    "pelvis",
    "left_hip_roll_link",
    "right_hip_roll_link",
    "left_knee_link",
    "right_knee_link",
    "left_ankle_roll_link",
    "right_ankle_roll_link",
    "torso_link",
    "left_shoulder_roll_link",
    "right_shoulder_roll_link",
    "left_elbow_link",
    "right_elbow_link",
    "left_wrist_yaw_link",
    "right_wrist_yaw_link",
)
#: bodies of the end-effector modality, in message / observation order
END_EFFECTOR_BODIES: tuple[str, ...] = (
    "torso_link",
    "left_wrist_roll_link",
    "right_wrist_roll_link",
    "left_ankle_pitch_link",
    "right_ankle_pitch_link",
)
#: tracked bodies whose height error terminates an episode (feet and wrists)
TERMINATION_BODIES: tuple[str, ...] = (
    "left_ankle_roll_link",
    "right_ankle_roll_link",
    "left_wrist_yaw_link",
    "right_wrist_yaw_link",
)
FOOT_BODIES: tuple[str, ...] = ("left_ankle_roll_link", "right_ankle_roll_link")
#: bodies allowed to touch things without penalty (feet and hands); contacts
#: of every other body with a collision geom count as "undesired contacts"
ALLOWED_CONTACT_BODIES: tuple[str, ...] = (
    "left_ankle_roll_link",
    "right_ankle_roll_link",
    "left_wrist_roll_link",
    "right_wrist_roll_link",
    "left_wrist_pitch_link",
    "right_wrist_pitch_link",
    "left_wrist_yaw_link",
    "right_wrist_yaw_link",
)
UNDESIRED_CONTACT_FORCE = 1.0  # N


def joint_index(names: list[str] | tuple[str, ...]) -> np.ndarray:
    """Indices into ``JOINT_NAMES`` for ``names``; raises naming unknown joints."""
    unknown = [n for n in names if n not in JOINT_NAMES]
    if unknown:
        raise ValueError(f"unknown G1 joint names: {unknown}")
    return np.array([JOINT_NAMES.index(n) for n in names], dtype=np.int64)


def action_to_joint_target(action: np.ndarray) -> np.ndarray:
    """Position target (rad) for a policy action (clipped to ``ACTION_CLIP``)."""
    a = np.clip(action, -ACTION_CLIP, ACTION_CLIP)
    return DEFAULT_JOINT_POS + ACTION_SCALE * a


def robot_facts() -> dict:
    """The facts a deployed policy must agree with, as plain data.

    Written into the exported policy's metadata and compared field by field
    at load time (see ``m3imic_core.artifact``).
    """
    return {
        "robot": "unitree_g1_29dof_rev_1_0",
        "joint_names": list(JOINT_NAMES),
        "default_joint_pos": DEFAULT_JOINT_POS.tolist(),
        "kp": KP.tolist(),
        "kd": KD.tolist(),
        "effort_limit": EFFORT_LIMIT.tolist(),
        "action_scale": ACTION_SCALE.tolist(),
        "action_clip": ACTION_CLIP,
        "soft_joint_limits": SOFT_JOINT_LIMITS.tolist(),
        "physics_dt": PHYSICS_DT,
        "decimation": DECIMATION,
        "control_dt": CONTROL_DT,
        "tracked_bodies": list(TRACKED_BODIES),
        "end_effector_bodies": list(END_EFFECTOR_BODIES),
        "anchor_body": ANCHOR_BODY,
    }
