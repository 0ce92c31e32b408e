"""The G1 joint PD law, written into the scene's actuators.

``tau = kp (q* - q) + kd (dq* - dq) + tau_ff``, clamped to the effort limit —
what the G1 motor drivers run on a low-level command. The scene's actuators
(see :mod:`m3imic_core.scene`) are affine so this is exact:
``gain = kp``, ``bias = [kd dq* + tau_ff, -kp, -kd]``, ``ctrl = q*``.
MuJoCo then applies the law at every physics step; nothing has to run in
Python at 200 Hz. Training (nominal gains, dq* = tau_ff = 0) and the sim
node use the same actuators, hence the same law.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from m3imic_core import robot

#: gains above these are refused as absurd (5x the nominal ones)
MAX_KP = 5.0 * robot.KP
MAX_KD = 5.0 * robot.KD
#: how far past the widest range targets are clamped to (``robot.TARGET_LIMITS["effort"]``: the
#: hard limits widened by effort / kp) a position target may lie (rad). A target that far past a
#: mechanical stop already asks the PD for its full effort at the stop; one further asks nothing a
#: policy needs, and is refused as absurd
POSITION_MARGIN = 0.1
POSITION_MIN = robot.TARGET_LIMITS["effort"][:, 0] - POSITION_MARGIN
POSITION_MAX = robot.TARGET_LIMITS["effort"][:, 1] + POSITION_MARGIN
#: a velocity target beyond the motors' own limit is refused
MAX_VELOCITY = robot.VELOCITY_LIMIT


@dataclass
class JointCommand:
    """A low-level command in ``robot.JOINT_NAMES`` order (SI units)."""

    position: np.ndarray  # rad
    velocity: np.ndarray  # rad/s
    effort: np.ndarray  # N m (feed-forward)
    kp: np.ndarray  # N m / rad
    kd: np.ndarray  # N m s / rad

    @classmethod
    def hold(cls, q: np.ndarray | None = None) -> JointCommand:
        """Nominal-gain position hold of ``q`` (default pose if None)."""
        q = robot.DEFAULT_JOINT_POS if q is None else np.asarray(q, dtype=np.float64)
        z = np.zeros(robot.NUM_JOINTS)
        return cls(q.copy(), z.copy(), z.copy(), robot.KP.copy(), robot.KD.copy())

    @classmethod
    def damping(cls, kd: np.ndarray | None = None) -> JointCommand:
        """Passive damping: kp = 0, only velocity damping (safe fallback). The position target
        is the default pose, inside every limit, so that a bridge that checks targets (or a
        driver that ignores kp = 0) never sees one outside them."""
        z = np.zeros(robot.NUM_JOINTS)
        kd = robot.DAMPING_KD if kd is None else kd
        return cls(
            robot.DEFAULT_JOINT_POS.copy(),
            z.copy(),
            z.copy(),
            z.copy(),
            np.asarray(kd, dtype=np.float64).copy(),
        )


class CommandError(ValueError):
    """A joint command is malformed; the message says what and where."""


def validate_command(cmd: JointCommand) -> None:
    """Raise :class:`CommandError` for wrong lengths, non-finite values, absurd gains, position targets
    past :data:`POSITION_MIN` / :data:`POSITION_MAX`, velocity targets past the motors' limits or
    feed-forward past the effort limits; the message names the field and the joint."""
    n = robot.NUM_JOINTS
    for f in ("position", "velocity", "effort", "kp", "kd"):
        a = np.asarray(getattr(cmd, f))
        if a.shape != (n,):
            raise CommandError(f"field '{f}' has {a.size} values, expected {n}")
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise CommandError(f"field '{f}' is not finite for joint {robot.JOINT_NAMES[bad[0]]}")
    for f, hi in (("kp", MAX_KP), ("kd", MAX_KD)):
        a = np.asarray(getattr(cmd, f))
        bad = np.flatnonzero((a < 0) | (a > hi))
        if bad.size:
            j = bad[0]
            raise CommandError(
                f"field '{f}' = {a[j]:.3g} for joint {robot.JOINT_NAMES[j]} is outside [0, {hi[j]:.3g}]"
            )
    for f, lo, hi, unit in (
        ("position", POSITION_MIN, POSITION_MAX, "rad"),
        ("velocity", -MAX_VELOCITY, MAX_VELOCITY, "rad/s"),
    ):
        a = np.asarray(getattr(cmd, f))
        bad = np.flatnonzero((a < lo) | (a > hi))
        if bad.size:
            j = bad[0]
            raise CommandError(
                f"field '{f}' = {a[j]:.3g} {unit} for joint {robot.JOINT_NAMES[j]} is outside "
                f"[{lo[j]:.3g}, {hi[j]:.3g}]"
                + (" (hard limits + effort / kp + margin)" if f == "position" else "")
            )
    bad = np.flatnonzero(np.abs(cmd.effort) > robot.EFFORT_LIMIT)
    if bad.size:
        j = bad[0]
        raise CommandError(
            f"field 'effort' = {cmd.effort[j]:.3g} N m for joint {robot.JOINT_NAMES[j]} "
            f"exceeds the effort limit {robot.EFFORT_LIMIT[j]:.3g} N m"
        )


def set_joint_command(
    model: mujoco.MjModel, data: mujoco.MjData, actuator_ids: np.ndarray, cmd: JointCommand
) -> None:
    """Write ``cmd`` into the affine PD actuators (gains into the model, target into ctrl)."""
    model.actuator_gainprm[actuator_ids, 0] = cmd.kp
    model.actuator_biasprm[actuator_ids, 0] = cmd.kd * cmd.velocity + cmd.effort
    model.actuator_biasprm[actuator_ids, 1] = -cmd.kp
    model.actuator_biasprm[actuator_ids, 2] = -cmd.kd
    data.ctrl[actuator_ids] = cmd.position


def pd_torque(cmd: JointCommand, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """Reference (explicit) evaluation of the law, for tests and hardware bridges."""
    tau = cmd.kp * (cmd.position - q) + cmd.kd * (cmd.velocity - dq) + cmd.effort
    return np.clip(tau, -robot.EFFORT_LIMIT, robot.EFFORT_LIMIT)
