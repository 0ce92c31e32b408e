"""Robot state messages (/joint_states, /imu) → validated arrays in the stack's order.

Joints are mapped by NAME (a JointState may list them in any order, and may
carry extra joints, e.g. of hands); the index map is cached per name list
because the publisher normally never changes it. The IMU is the pelvis IMU
site, which has no rotation offset to the pelvis body, so its orientation
is the root orientation of the observation and its angular velocity the
body-frame base angular velocity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from m3imic_core import robot
from m3imic_core import rotations as rot


class InputRejected(ValueError):
    """A robot state message is unusable; the message says what and where."""


#: a measured joint may lie this far past its hard limit (encoder offsets, compliance) and still be believed (rad)
STATE_POSITION_MARGIN = 0.3
#: measured joint speeds above this multiple of the motor's velocity limit are not physical
STATE_VELOCITY_FACTOR = 3.0
#: the pelvis IMU's gyro range (a common +/-2000 deg/s part): a larger rate is not a measurement (rad/s)
MAX_GYRO = 35.0
#: with an empty ``velocity`` (allowed by sensor_msgs/JointState) velocities are differenced from
#: positions of messages at most this far apart (s); farther, or on the first message, they are 0
MAX_DIFFERENCE_DT = 0.1
_POS_LO = robot.JOINT_LIMITS[:, 0] - STATE_POSITION_MARGIN
_POS_HI = robot.JOINT_LIMITS[:, 1] + STATE_POSITION_MARGIN
_VEL_MAX = STATE_VELOCITY_FACTOR * robot.VELOCITY_LIMIT


class JointStateMapper:
    """JointState (names, position, velocity) → (q, dq) in ``robot.JOINT_NAMES`` order."""

    def __init__(self) -> None:
        self._names: tuple[str, ...] | None = None
        self._index: np.ndarray | None = None
        self._last: tuple[np.ndarray, float | None] | None = None  # last valid (q, arrival)

    def _index_for(self, names) -> np.ndarray:
        names = tuple(names)
        if names != self._names:
            pos = {n: i for i, n in enumerate(names)}
            if len(pos) != len(names):
                raise InputRejected("/joint_states: duplicate joint names")
            missing = [n for n in robot.JOINT_NAMES if n not in pos]
            if missing:
                raise InputRejected(
                    f"/joint_states: missing joints {missing[:3]}{'...' if len(missing) > 3 else ''}"
                )
            self._index = np.array([pos[n] for n in robot.JOINT_NAMES], dtype=np.int64)
            self._names = names
        return self._index

    def map(
        self, names, position, velocity, now: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(q, dq)``; raises :class:`InputRejected` naming the field and joint of a value that is not
        finite or not physical (positions past the hard limits + margin, speeds past 3x the motors').
        An empty ``velocity`` is differenced from the positions of the last message (arrival ``now``)."""
        idx = self._index_for(names)
        q = np.asarray(position, dtype=np.float64)
        dq = np.asarray(velocity, dtype=np.float64)
        n = len(names)
        derived = dq.size == 0
        if q.shape != (n,) or (dq.shape != (n,) and not derived):
            raise InputRejected(
                f"/joint_states: {n} names but {q.size} positions and {dq.size} velocities"
            )
        q = q[idx]
        checks = [("position", q, _POS_LO, _POS_HI, "rad")]
        if not derived:
            dq = dq[idx]
            checks.append(("velocity", dq, -_VEL_MAX, _VEL_MAX, "rad/s"))
        for what, a, lo, hi, unit in checks:
            bad = np.flatnonzero(~np.isfinite(a))
            if bad.size:
                raise InputRejected(
                    f"/joint_states: {what} of {robot.JOINT_NAMES[bad[0]]} is not finite"
                )
            bad = np.flatnonzero((a < lo) | (a > hi))
            if bad.size:
                j = bad[0]
                raise InputRejected(
                    f"/joint_states: {what} of {robot.JOINT_NAMES[j]} = {a[j]:.3g} {unit} "
                    f"is outside the plausible [{lo[j]:.3g}, {hi[j]:.3g}]"
                )
        if derived:
            dq = self._difference(q, now)
        self._last = (q, now)
        return q, dq

    def _difference(self, q: np.ndarray, now: float | None) -> np.ndarray:
        last = self._last
        if (
            last is None
            or now is None
            or last[1] is None
            or not 0.0 < now - last[1] <= MAX_DIFFERENCE_DT
        ):
            return np.zeros(robot.NUM_JOINTS)
        return np.clip((q - last[0]) / (now - last[1]), -_VEL_MAX, _VEL_MAX)


def parse_imu(orientation_xyzw, angular_velocity) -> tuple[np.ndarray, np.ndarray]:
    """(x, y, z, w) orientation and body angular velocity → (wxyz unit quaternion, (3,))."""
    q = np.asarray(orientation_xyzw, dtype=np.float64)
    w = np.asarray(angular_velocity, dtype=np.float64)
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(w))):
        raise InputRejected("/imu: orientation or angular_velocity is not finite")
    if q.shape != (4,) or w.shape != (3,):
        raise InputRejected(
            f"/imu: orientation has {q.size} values, angular_velocity {w.size}; expected 4 and 3"
        )
    big = np.flatnonzero(np.abs(w) > MAX_GYRO)
    if big.size:
        raise InputRejected(
            f"/imu: angular_velocity.{'xyz'[big[0]]} = {w[big[0]]:.3g} rad/s is beyond the "
            f"gyro's +/-{MAX_GYRO:g} rad/s"
        )
    return unit_quaternion_wxyz(q, "/imu"), w


def unit_quaternion_wxyz(q_xyzw: np.ndarray, source: str) -> np.ndarray:
    """A finite (x, y, z, w) orientation of ``source`` -> the wxyz unit quaternion; one whose norm is
    more than 10 % off 1 is no rounding error and is rejected."""
    n = float(np.linalg.norm(q_xyzw))
    if abs(n - 1.0) > 0.1:
        raise InputRejected(f"{source}: orientation has norm {n:.3g}, not a unit quaternion")
    return rot.xyzw_to_wxyz(q_xyzw / n)


@dataclass
class RobotState:
    """The newest valid robot state and when it arrived (node clock)."""

    joint_pos: np.ndarray  # (29,) rad
    joint_vel: np.ndarray  # (29,) rad/s
    root_quat: np.ndarray  # (4,) wxyz, pelvis in world
    ang_vel: np.ndarray  # (3,) rad/s, pelvis frame
    joints_time: float  # s, arrival of the joint part
    imu_time: float  # s, arrival of the IMU part

    def age(self, now: float) -> float:
        return now - min(self.joints_time, self.imu_time)
