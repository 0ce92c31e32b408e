"""Velocity estimates and the foot-sole model used by the quality figures."""

import mujoco
import numpy as np
import pytest

from m3imic_core import robot
from m3imic_core import rotations as rot
from m3imic_core.velocities import angular_velocity_world
from m3imic_train.data import quality


@pytest.fixture(scope="module")
def model():
    from m3imic_core import scene

    return scene.load_model()


def test_constant_rotation_rate_is_recovered_exactly():
    w = np.array([0.3, -1.2, 2.0])  # rad/s, world frame
    t = np.arange(40) * 0.02
    q = rot.quat_mul(
        rot.axis_angle_to_quat(t[:, None] * w),
        np.array([0.9, 0.1, 0.3, 0.3]) / np.linalg.norm([0.9, 0.1, 0.3, 0.3]),
    )
    np.testing.assert_allclose(
        angular_velocity_world(q, 0.02), np.broadcast_to(w, (40, 3)), atol=1e-9
    )


def test_sole_of_a_standing_robot_is_at_the_floor(model):
    d = mujoco.MjData(model)
    d.qpos[:] = 0.0
    d.qpos[3] = 1.0
    mujoco.mj_kinematics(model, d)
    soles = quality.foot_sole_points(model)
    assert set(soles) == set(robot.FOOT_BODIES) and all(len(p) == 14 for _, p, _ in soles.values())
    # lowest capsule surface point vs MuJoCo's own geom placement: the foot geoms' lowest z
    h = quality.sole_heights(model, d.xpos[None, 1:], d.xquat[None, 1:])[0]
    gz = [
        d.geom_xpos[g, 2] - model.geom_size[g, 0]
        for g in range(model.ngeom)
        if (model.geom(g).name or "").startswith("left_foot")
    ]
    assert h[0] == pytest.approx(min(gz), abs=1e-6) and h[1] == pytest.approx(h[0], abs=1e-6)
    # a pitched, rolled foot: lowest capsule end point from MuJoCo's own world geom frames
    d.qpos[7:] = 0.0
    d.qpos[7 + robot.JOINT_NAMES.index("left_ankle_pitch_joint")] = 0.45
    d.qpos[7 + robot.JOINT_NAMES.index("left_ankle_roll_joint")] = -0.2
    mujoco.mj_kinematics(model, d)
    ends = []
    for g in range(model.ngeom):
        if (model.geom(g).name or "").startswith("left_foot"):
            axis = d.geom_xmat[g].reshape(3, 3)[:, 2]
            for s_ in (-1, 1):
                ends.append(
                    d.geom_xpos[g, 2] + s_ * model.geom_size[g, 1] * axis[2] - model.geom_size[g, 0]
                )
    h = quality.sole_heights(model, d.xpos[None, 1:], d.xquat[None, 1:])[0]
    assert h[0] == pytest.approx(min(ends), abs=1e-9)
    assert h[0] < h[1] - 0.01  # toe down: the pitched foot reaches lower than the flat one
