"""Velocities of sampled motion: the one estimate the dataset, the clip players and the rig share.

Central finite differences at the sample rate, one-sided at both ends. The dataset's
``body_lin_vel_w`` / ``body_ang_vel_w`` (``m3imic-data``), hence the reference root motion the
policy is trained on, are computed with these; so are the root velocities a reference node
publishes, so that a clip played through ROS carries the numbers training saw.
"""

from __future__ import annotations

import numpy as np

from m3imic_core import rotations as rot


def finite_difference(x: np.ndarray, dt: float) -> np.ndarray:
    """d/dt along axis 0: central inside, one-sided at both ends (zeros for a single sample)."""
    x = np.asarray(x, dtype=np.float64)
    if x.shape[0] < 2:
        return np.zeros_like(x)
    return np.gradient(x, dt, axis=0)


def angular_velocity_world(quat: np.ndarray, dt: float) -> np.ndarray:
    """World-frame angular velocity (T, ..., 3) from orientations (T, ..., 4 wxyz).

    Uses ``log(q[t+1] q[t-1]^-1) / (2 dt)`` inside and one-sided differences
    at the ends, so a constant rotation rate is recovered exactly.
    """
    quat = np.asarray(quat, dtype=np.float64)
    T = quat.shape[0]
    if T < 2:
        return np.zeros(quat.shape[:-1] + (3,))
    nxt = np.concatenate([quat[1:], quat[-1:]], axis=0)
    prv = np.concatenate([quat[:1], quat[:-1]], axis=0)
    span = np.full(T, 2.0 * dt)
    span[0] = span[-1] = dt
    dq = rot.quat_mul(nxt, rot.quat_conjugate(prv))
    w = rot.quat_to_axis_angle(dq)
    return w / span.reshape((-1,) + (1,) * (w.ndim - 1))


def root_twist(pos: np.ndarray, quat: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """World linear (T, 3) and angular (T, 3) velocity of a root trajectory sampled at ``fps``."""
    dt = 1.0 / float(fps)
    return finite_difference(pos, dt), angular_velocity_world(quat, dt)
