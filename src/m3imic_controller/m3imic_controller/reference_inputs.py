"""Reference messages -> windows the policy accepts (or a reason to drop them).

The message is decoded by the stack's one decoder
(:func:`m3imic_ros.references.decode_reference`: names, sizes, finite
values, unit quaternions, ``frame_dt``; quaternions leave in wxyz, the human
root in the G1 pelvis convention). On top of that the policy node asks, with
limits that are its parameters (docs/interfaces.md):

* stamped, not from the future (beyond a small tolerance for clock skew
  between nodes) and not from the far past;
* values plausible over every frame of the message: joint positions near the
  joint range, rotation vectors under 2π, end effectors within reach of the
  pelvis.

The accepted window has H frames (padded by repeating the last frame, frames
beyond the horizon cut). Everything here reads message attributes only, so
unit tests may pass the real messages or plain objects.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from m3imic_core import layout, robot
from m3imic_ros.convert import stamp_seconds
from m3imic_ros.references import ReferenceRejected, ReferenceWindow, decode_reference


@dataclass(frozen=True)
class Limits:
    """Acceptance limits of reference messages (node parameters)."""

    future_tolerance: float = 0.1  # s a stamp may lie ahead of the node clock
    max_age: float = 1.0  # s a stamp may lie behind the node clock on arrival
    joint_margin: float = 0.2  # rad a reference joint may lie outside the hard joint range
    max_ee_distance: float = 2.0  # m from the reference pelvis
    frame_dt_tolerance: float = 1e-3  # s
    max_frames: int = 200


def _check_stamp(stamp: float, now: float, lim: Limits) -> None:
    # A zero stamp is a forgotten stamp -- unless the node clock reads zero itself: a simulation
    # clock at its start (a paused lockstep sim at t = 0 whose reference node sends frame 0 then).
    if stamp <= 0.0 and not (stamp == 0.0 and now == 0.0):
        raise ReferenceRejected(
            "stamp", "header.stamp is zero (unstamped); stamp references with the node clock"
        )
    if stamp - now > lim.future_tolerance:
        raise ReferenceRejected(
            "stamp",
            f"header.stamp is {stamp - now:.3f} s in the future (tolerance {lim.future_tolerance} s)",
        )
    if now - stamp > lim.max_age:
        raise ReferenceRejected(
            "stamp", f"header.stamp is {now - stamp:.3f} s old (limit {lim.max_age} s)"
        )


def _first_outside(values: np.ndarray, lo, hi) -> tuple[int, int] | None:
    """(frame, entry) of the first value outside [lo, hi], or None."""
    out = np.argwhere((values < lo) | (values > hi))
    return None if out.size == 0 else (int(out[0][0]), int(out[0][1]))


def _plausible_robot(w: ReferenceWindow, lim: Limits) -> None:
    lo = robot.JOINT_LIMITS[:, 0] - lim.joint_margin
    hi = robot.JOINT_LIMITS[:, 1] + lim.joint_margin
    if (bad := _first_outside(w.joint_pos, lo, hi)) is not None:
        f, j = bad
        raise ReferenceRejected(
            "range",
            f"{robot.JOINT_NAMES[j]} = {w.joint_pos[f, j]:.3f} rad in frame {f} is outside its range "
            f"[{robot.JOINT_LIMITS[j, 0]:.3f}, {robot.JOINT_LIMITS[j, 1]:.3f}] by more than {lim.joint_margin} rad",
        )


def _plausible_human(w: ReferenceWindow, lim: Limits) -> None:
    ang = np.linalg.norm(w.pose_body, axis=-1)
    if (bad := _first_outside(ang, 0.0, 2.0 * math.pi)) is not None:
        f, j = bad
        raise ReferenceRejected(
            "range",
            f"body_pose of {layout.SMPLX_BODY_JOINTS[j]} in frame {f} has angle {ang[f, j]:.3g} rad (> 2π)",
        )


def _plausible_ee(w: ReferenceWindow, lim: Limits) -> None:
    dist = np.linalg.norm(w.ee_pos, axis=-1)
    if (bad := _first_outside(dist, 0.0, lim.max_ee_distance)) is not None:
        f, k = bad
        raise ReferenceRejected(
            "range",
            f"{robot.END_EFFECTOR_BODIES[k]} is {dist[f, k]:.2f} m from the pelvis in frame {f} "
            f"(limit {lim.max_ee_distance} m)",
        )


PLAUSIBLE: dict[str, Callable[[ReferenceWindow, Limits], None]] = {
    "robot": _plausible_robot,
    "human": _plausible_human,
    "ee": _plausible_ee,
}


def parse_reference(modality: str, msg, now: float, lim: Limits = Limits()) -> ReferenceWindow:
    """Validate a reference message of ``modality`` at node time ``now``; raises :class:`ReferenceRejected`."""
    if modality not in PLAUSIBLE:
        raise ValueError(f"unknown modality {modality!r}; one of {layout.MODALITIES}")
    try:
        stamp = stamp_seconds(msg)
    except (TypeError, ValueError, AttributeError) as e:
        raise ReferenceRejected("malformed", f"malformed message ({e})") from None
    _check_stamp(stamp, now, lim)
    frames = decode_reference(
        modality,
        msg,
        horizon=None,
        max_frames=lim.max_frames,
        frame_dt_tolerance=lim.frame_dt_tolerance,
    )
    PLAUSIBLE[modality](frames, lim)
    return frames.padded()
