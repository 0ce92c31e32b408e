"""The rollout backend: its sensors describe the state it leaves, and its trajectory is MuJoCo's.

MuJoCo computes sensors at the start of ``mj_step``; the backend must not hand the environment
the body poses, IMU orientation and gyro of the state one physics step before ``qpos``/``qvel``
(the sim node's readouts are of the current state, so the policy would see its IMU 5 ms late in
training only). The acceleration-stage sensors (contact forces, accelerometer) stay those of the
last physics step's start.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from m3imic_core import robot
from m3imic_train import physics

N = 3


@pytest.fixture
def backend():
    b = physics.MujocoRolloutBackend(N, nthread=1)
    yield b
    b.close()


def _forward_sensors(b: physics.MujocoRolloutBackend, e: int, ctrl: np.ndarray) -> np.ndarray:
    d = mujoco.MjData(b.models[e])
    mujoco.mj_setState(b.models[e], d, b.state[e], b._spec)
    d.ctrl[:] = ctrl
    mujoco.mj_forward(b.models[e], d)
    return d.sensordata.copy()


def _ctrl(k: int) -> np.ndarray:
    """Targets that swing the legs and arms: bodies move fast, so a 5 ms lag is visible."""
    q = np.tile(robot.DEFAULT_JOINT_POS, (N, 1))
    return q + 0.4 * np.sin(0.3 * k + np.arange(29))[None, :] * np.array([[1.0], [0.5], [-1.0]])


def test_sensors_are_of_the_state_after_the_step(backend):
    b = backend
    kin = physics.kinematic_sensor_columns(b.model)
    acc = np.setdiff1d(np.arange(b.model.nsensordata), kin)
    idx = b.index
    assert set(np.r_[idx.gyro, idx.imu_quat, idx.body_pos.ravel(), idx.body_linvel.ravel()]) <= set(
        kin
    )
    lag_seen = 0.0
    for k in range(15):
        ctrl = _ctrl(k)
        before = b.state.copy()
        b.step(ctrl)
        for e in range(N):
            want = _forward_sensors(b, e, ctrl[e])
            got = b.sensordata[e].numpy()
            np.testing.assert_allclose(got[kin], want[kin], atol=1e-9, rtol=1e-9)
            # not those of the state one physics step earlier, which mj_step leaves
            d = mujoco.MjData(b.models[e])
            mujoco.mj_setState(b.models[e], d, before[e], b._spec)
            d.ctrl[:] = ctrl[e]
            for _ in range(b.decimation):
                mujoco.mj_step(b.models[e], d)
            np.testing.assert_allclose(got[acc], d.sensordata[acc], atol=1e-6)
            lag_seen = max(lag_seen, float(np.abs(d.sensordata[idx.gyro] - got[idx.gyro]).max()))
    assert lag_seen > 1e-3, "the test's motion should make a one-step lag visible"


def test_the_trajectory_is_mujocos_decimation_steps(backend):
    """The extra step that yields the sensors is discarded: the state is that of ``decimation``
    mj_steps with the control held."""
    b = backend
    ref = [mujoco.MjData(m) for m in b.models]
    for e, d in enumerate(ref):
        mujoco.mj_setState(b.models[e], d, b.state[e], b._spec)
    for k in range(10):
        ctrl = _ctrl(k)
        b.step(ctrl)
        for e, d in enumerate(ref):
            d.ctrl[:] = ctrl[e]
            for _ in range(b.decimation):
                mujoco.mj_step(b.models[e], d)
            np.testing.assert_allclose(b.qpos[e].numpy(), d.qpos, atol=1e-6)
            np.testing.assert_allclose(b.qvel[e].numpy(), d.qvel, atol=1e-4)


def test_a_push_shows_in_the_sensors_at_once(backend):
    b = backend
    b.step(_ctrl(0))
    lin = b.index.body_linvel[0]  # the pelvis
    v0 = b.sensordata[1, lin].numpy().copy()
    dq = np.zeros((1, b.model.nv))
    dq[0, 0] = 0.8  # +0.8 m/s along world x on env 1's free joint
    b.add_velocity(np.array([1]), dq)
    v1 = b.sensordata[1, lin].numpy()
    assert v1[0] - v0[0] == pytest.approx(0.8, abs=1e-6)
    kin = physics.kinematic_sensor_columns(b.model)
    np.testing.assert_allclose(
        b.sensordata[1].numpy()[kin], _forward_sensors(b, 1, b._ctrl[1, 0])[kin], atol=1e-9
    )
