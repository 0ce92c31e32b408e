"""The scene: PD law, holding the default pose, sensors."""

import re

import mujoco
import numpy as np
import pytest

from m3imic_core import pd, robot, scene


def test_model_facts(model):
    assert model.opt.timestep == robot.PHYSICS_DT
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.body_subtreemass[1] == pytest.approx(33.34, abs=0.05)
    np.testing.assert_allclose(model.key("default").qpos, scene.default_qpos())


def test_actuator_force_is_the_pd_law(model):
    m = scene.load_model()
    d = mujoco.MjData(m)
    idx = scene.SceneIndex(m)
    rng = np.random.default_rng(1)
    d.qpos[:] = scene.default_qpos()
    d.qpos[idx.qpos_adr] += rng.normal(0, 0.05, 29)
    d.qvel[idx.qvel_adr] = rng.normal(0, 0.5, 29)
    cmd = pd.JointCommand(
        robot.DEFAULT_JOINT_POS + rng.normal(0, 0.2, 29),
        rng.normal(0, 1, 29),
        rng.normal(0, 2, 29),
        robot.KP * rng.uniform(0.5, 1.5, 29),
        robot.KD * rng.uniform(0.5, 1.5, 29),
    )
    pd.set_joint_command(m, d, idx.actuator_ids, cmd)
    mujoco.mj_forward(m, d)
    expected = pd.pd_torque(cmd, d.qpos[idx.qpos_adr], d.qvel[idx.qvel_adr])
    np.testing.assert_allclose(d.actuator_force[idx.actuator_ids], expected, atol=1e-9)
    # a large error saturates at the effort limit
    cmd.position = cmd.position + 50.0
    pd.set_joint_command(m, d, idx.actuator_ids, cmd)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(np.abs(d.actuator_force[idx.actuator_ids]), robot.EFFORT_LIMIT)


def test_holds_default_pose_with_base_held():
    m = scene.load_model()
    d = mujoco.MjData(m)
    idx = scene.SceneIndex(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("default").id)
    scene.set_base_held(m, d, True)
    pd.set_joint_command(m, d, idx.actuator_ids, pd.JointCommand.hold())
    err = []
    for _ in range(int(3.0 / robot.PHYSICS_DT)):
        mujoco.mj_step(m, d)
        err.append(np.abs(d.qpos[idx.qpos_adr] - robot.DEFAULT_JOINT_POS))
    err = np.array(err)
    assert np.all(np.isfinite(d.qpos))
    assert abs(d.qpos[2] - robot.DEFAULT_ROOT_HEIGHT) < 0.002, "held pelvis sagged"
    assert np.linalg.norm(d.qpos[:2]) < 0.002, "held pelvis drifted"
    assert err[-200:].mean() < 0.05, f"mean joint tracking error {err[-200:].mean():.3f} rad"
    assert err[-200:].max() < 0.3, f"worst joint error {err[-200:].max():.3f} rad"
    assert np.abs(d.qvel).max() < 0.05, "not settled"


def test_free_robot_without_policy_falls():
    m = scene.load_model()
    d = mujoco.MjData(m)
    idx = scene.SceneIndex(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    pd.set_joint_command(m, d, idx.actuator_ids, pd.JointCommand.hold())
    for _ in range(int(4.0 / robot.PHYSICS_DT)):
        mujoco.mj_step(m, d)
    assert d.qpos[2] < 0.5


def test_sensors_report_body_states(model):
    d = mujoco.MjData(model)
    idx = scene.SceneIndex(model)
    mujoco.mj_resetDataKeyframe(model, d, 0)
    d.qvel[:3] = [0.3, -0.2, 0.1]
    mujoco.mj_forward(model, d)
    for k, b in enumerate(robot.TRACKED_BODIES):
        bid = model.body(b).id
        np.testing.assert_allclose(d.sensordata[idx.body_pos[k]], d.xpos[bid], atol=1e-9)
        np.testing.assert_allclose(
            np.abs(d.sensordata[idx.body_quat[k]] @ d.xquat[bid]), 1.0, atol=1e-9
        )
    np.testing.assert_allclose(d.sensordata[idx.body_linvel[0]], [0.3, -0.2, 0.1], atol=1e-9)
    np.testing.assert_allclose(d.sensordata[idx.imu_quat], [1, 0, 0, 0], atol=1e-9)


def test_command_validation_names_the_problem():
    ok = pd.JointCommand.hold()
    pd.validate_command(ok)
    bad = pd.JointCommand.hold()
    bad.position = bad.position.copy()
    bad.position[3] = np.nan
    with pytest.raises(pd.CommandError, match="position.*left_knee_joint"):
        pd.validate_command(bad)
    bad = pd.JointCommand.hold()
    bad.kp = bad.kp * 100
    with pytest.raises(pd.CommandError, match="kp"):
        pd.validate_command(bad)
    bad = pd.JointCommand.hold()
    bad.kd = bad.kd[:5]
    with pytest.raises(pd.CommandError, match="kd.*5 values"):
        pd.validate_command(bad)


@pytest.mark.parametrize(
    "field, joint, value, words",
    [
        ("position", 0, 1e30, "position' = 1e+30 rad for joint left_hip_pitch_joint is outside"),
        ("position", 3, robot.JOINT_LIMITS[3, 1] + 5.0, "hard limits + effort / kp + margin"),
        ("velocity", 5, 1e30, "velocity' = 1e+30 rad/s for joint left_ankle_roll_joint"),
        ("effort", 0, -1e4, "effort"),
    ],
)
def test_finite_but_absurd_commands_are_refused(field, joint, value, words):
    """Targets past the mechanical stops drive joints into them at full torque: bounded, not only finite."""
    bad = pd.JointCommand.hold()
    getattr(bad, field)[joint] = value
    with pytest.raises(pd.CommandError, match=re.escape(words)):
        pd.validate_command(bad)
    edge = pd.JointCommand.hold()
    edge.position[:] = (
        robot.TARGET_LIMITS["effort"][:, 1] + 0.5 * pd.POSITION_MARGIN
    )  # every range the node clamps to, and within the margin past it: accepted
    edge.velocity[:] = -robot.VELOCITY_LIMIT
    pd.validate_command(edge)


def test_damping_command_targets_lie_inside_the_soft_limits():
    cmd = pd.JointCommand.damping()
    pd.validate_command(cmd)
    assert not cmd.kp.any()
    assert (cmd.position >= robot.SOFT_JOINT_LIMITS[:, 0]).all() and (
        cmd.position <= robot.SOFT_JOINT_LIMITS[:, 1]
    ).all()


def test_missing_model_gives_clear_error(monkeypatch, tmp_path):
    monkeypatch.setenv(scene.MODEL_ENV, str(tmp_path / "nope.xml"))
    with pytest.raises(scene.ModelNotFoundError, match="nope.xml"):
        scene.g1_xml_path()


def test_contact_sensors_flag_bodies_on_the_floor():
    m = scene.load_model(visual_meshes=False)
    d = mujoco.MjData(m)
    idx = scene.SceneIndex(m)
    assert "pelvis" in idx.contact_bodies and "left_ankle_roll_link" not in idx.contact_bodies
    mujoco.mj_resetDataKeyframe(m, d, 0)
    scene.set_base_held(m, d, True)
    mujoco.mj_step(m, d, 200)
    standing = np.linalg.norm(d.sensordata[idx.contact_force], axis=-1)
    assert standing.max() < robot.UNDESIRED_CONTACT_FORCE, (
        "held robot should touch only with its feet"
    )
    scene.set_base_held(m, d, False)
    mujoco.mj_step(m, d, 800)  # falls without a policy
    fallen = np.linalg.norm(d.sensordata[idx.contact_force], axis=-1)
    assert (fallen > robot.UNDESIRED_CONTACT_FORCE).any()
