"""The robot fact table agrees with the compiled MJCF and the method's numbers."""

import mujoco
import numpy as np
import pytest

from m3imic_core import robot


def test_joint_names_exist_in_model_in_order(model):
    hinge_names = [
        model.joint(i).name
        for i in range(model.njnt)
        if model.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE
    ]
    assert tuple(hinge_names) == robot.JOINT_NAMES
    assert model.nq == 36 and model.nv == 35 and model.nu == 29


def test_limits_match_mjcf(model):
    for i, name in enumerate(robot.JOINT_NAMES):
        np.testing.assert_allclose(
            model.joint(name).range, robot.JOINT_LIMITS[i], atol=1e-6, err_msg=name
        )
    lo, hi = robot.SOFT_JOINT_LIMITS.T
    assert np.all(lo > robot.JOINT_LIMITS[:, 0]) and np.all(hi < robot.JOINT_LIMITS[:, 1])
    np.testing.assert_allclose(hi - lo, 0.9 * np.diff(robot.JOINT_LIMITS, axis=1)[:, 0])


def test_default_pose_inside_soft_limits():
    lo, hi = robot.SOFT_JOINT_LIMITS.T
    assert np.all((robot.DEFAULT_JOINT_POS >= lo) & (robot.DEFAULT_JOINT_POS <= hi))
    q = dict(zip(robot.JOINT_NAMES, robot.DEFAULT_JOINT_POS))
    assert q["left_knee_joint"] == 0.669 and q["right_shoulder_roll_joint"] == -0.2


@pytest.mark.parametrize(
    "joint,kp,kd,scale",
    [
        ("left_hip_pitch_joint", 40.18, 2.558, 0.5475),
        ("right_knee_joint", 99.10, 6.309, 0.3507),
        ("waist_pitch_joint", 28.50, 1.814, 0.4386),
        ("left_elbow_joint", 14.25, 0.907, 0.4386),
        ("right_wrist_yaw_joint", 16.78, 1.068, 0.0745),
    ],
)
def test_gains_and_action_scale_match_method(joint, kp, kd, scale):
    i = robot.JOINT_NAMES.index(joint)
    assert robot.KP[i] == pytest.approx(kp, abs=0.01)
    assert robot.KD[i] == pytest.approx(kd, abs=0.001)
    assert robot.ACTION_SCALE[i] == pytest.approx(scale, abs=1e-4)


def test_actuators_carry_gains_and_effort_limits(model):
    for i, name in enumerate(robot.JOINT_NAMES):
        a = model.actuator(name.removesuffix("_joint"))
        assert model.jnt_qposadr[a.trnid[0]] == 7 + i
        assert a.gainprm[0] == pytest.approx(robot.KP[i])
        assert a.biasprm[2] == pytest.approx(-robot.KD[i])
        np.testing.assert_allclose(a.forcerange, [-robot.EFFORT_LIMIT[i], robot.EFFORT_LIMIT[i]])
        assert model.joint(name).armature[0] == pytest.approx(robot.ARMATURE[i])


def _actuator_force_at(model, q: np.ndarray, target: np.ndarray) -> np.ndarray:
    d = mujoco.MjData(model)
    d.qpos[7:], d.ctrl[:] = q, target
    mujoco.mj_forward(model, d)
    return d.actuator_force.copy()


def test_effort_target_range_leaves_the_whole_force_range_at_rest(model):
    """Targets clamped to the "effort" range get the actuator's full torque toward either limit from
    anywhere in the joint range; clamped to the "hard" range they get kp (q_hard - q): at a limit,
    none, and the upright waist pitch (kp 28.5, +-0.52 rad) less than a third of its 50 N m."""
    lo, hi = robot.JOINT_LIMITS.T
    eff_lo, eff_hi = robot.TARGET_LIMITS["effort"].T
    for q in (lo, hi, 0.5 * (lo + hi)):
        np.testing.assert_allclose(_actuator_force_at(model, q, eff_hi), robot.EFFORT_LIMIT)
        np.testing.assert_allclose(_actuator_force_at(model, q, eff_lo), -robot.EFFORT_LIMIT)
    np.testing.assert_allclose(_actuator_force_at(model, hi, hi), 0.0, atol=1e-9)
    w = robot.JOINT_NAMES.index("waist_pitch_joint")
    upright = np.clip(robot.DEFAULT_JOINT_POS, lo, hi)
    upright[w] = 0.0
    assert _actuator_force_at(model, upright, hi)[w] < robot.EFFORT_LIMIT[w] / 3


def test_bodies_exist(model):
    for b in robot.TRACKED_BODIES + robot.END_EFFECTOR_BODIES:
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b) > 0, b
    assert len(robot.TRACKED_BODIES) == 14 and len(robot.END_EFFECTOR_BODIES) == 5
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, robot.IMU_SITE) >= 0


def test_isaaclab_order_roundtrip():
    x = np.arange(29.0)
    isaac = x[robot.SDK_TO_ISAACLAB]
    assert robot.ISAACLAB_JOINT_NAMES[0] == "left_hip_pitch_joint"
    assert robot.ISAACLAB_JOINT_NAMES[2] == "waist_yaw_joint"
    assert isaac[1] == robot.JOINT_NAMES.index("right_hip_pitch_joint")
    np.testing.assert_array_equal(isaac[robot.ISAACLAB_TO_SDK], x)
    assert sorted(robot.ISAACLAB_JOINT_NAMES) == sorted(robot.JOINT_NAMES)


def test_joint_index_rejects_unknown_names():
    np.testing.assert_array_equal(robot.joint_index(["waist_yaw_joint"]), [12])
    with pytest.raises(ValueError, match="left_tail_joint"):
        robot.joint_index(["left_tail_joint"])


def test_action_to_joint_target_clips():
    t = robot.action_to_joint_target(np.full(29, 100.0))
    np.testing.assert_allclose(t, robot.DEFAULT_JOINT_POS + 10.0 * robot.ACTION_SCALE)
