"""The ROS-free simulator: PD hold, watchdog, fall, reset, determinism, sensors, randomisation."""

import numpy as np
import pytest

from m3imic_core import pd, robot
from m3imic_sim.config import SimConfig
from m3imic_sim.simulator import Mode, ResetError, Simulator


@pytest.fixture(scope="module")
def held():
    return Simulator(SimConfig(hold_base=True))


def run_hold(sim, seconds, cmd=None):
    cmd = cmd or pd.JointCommand.hold()
    for _ in range(int(round(seconds * sim.cfg.control_rate))):
        sim.set_command(cmd)
        sim.step_control_period()


def test_starts_in_damping_with_zero_stiffness(held):
    held.reset()
    assert held.mode is Mode.DAMPING
    a = held.idx.actuator_ids
    np.testing.assert_array_equal(held.model.actuator_gainprm[a, 0], 0.0)
    np.testing.assert_allclose(-held.model.actuator_biasprm[a, 2], robot.DAMPING_KD)


def test_default_pose_held_for_10_s_with_base_held(held):
    held.reset()
    run_hold(held, 10.0)
    q, dq, tau = held.joint_state()
    err = np.abs(q - robot.DEFAULT_JOINT_POS)
    assert held.mode is Mode.PD and not held.fallen
    assert held.sim_time == pytest.approx(10.0)
    assert abs(held.pelvis_height - robot.DEFAULT_ROOT_HEIGHT) < 0.03
    assert err.mean() < 0.05 and err.max() < 0.3, err
    assert np.abs(dq).max() < 0.05
    assert np.all(np.abs(tau) <= robot.EFFORT_LIMIT + 1e-9)


def test_watchdog_damps_at_the_first_step_after_the_timeout():
    sim = Simulator(SimConfig(hold_base=True, command_timeout=0.1))
    sim.set_command(pd.JointCommand.hold())
    t_cmd = sim.sim_time
    while sim.mode is Mode.PD:
        sim.step(1)
        assert sim.sim_time < 1.0
    # the step that ran in damping started after the timeout had passed
    assert 0.1 < sim.sim_time - t_cmd <= 0.1 + 2 * sim.cfg.physics_dt + 1e-9
    assert any("DAMPING" in e for e in sim.pop_events())
    np.testing.assert_array_equal(sim.model.actuator_gainprm[sim.idx.actuator_ids, 0], 0.0)
    sim.set_command(pd.JointCommand.hold())
    assert sim.mode is Mode.PD


def test_invalid_command_raises_and_keeps_the_last_valid_one(held):
    held.reset()
    good = pd.JointCommand.hold()
    held.set_command(good)
    bad = pd.JointCommand.hold()
    bad.kp = bad.kp * 1e3
    with pytest.raises(pd.CommandError):
        held.set_command(bad)
    assert held.command is good
    np.testing.assert_allclose(held.model.actuator_gainprm[held.idx.actuator_ids, 0], robot.KP)


def test_free_robot_in_damping_falls_and_reset_clears_it():
    sim = Simulator(SimConfig())
    sim.step(int(2.0 * sim.cfg.physics_rate))
    assert sim.fallen and sim.pelvis_height < sim.cfg.fall_height
    assert any("FALL" in e for e in sim.pop_events())
    sim.reset()
    assert not sim.fallen and sim.sim_time == 0.0
    assert sim.total_time == pytest.approx(2.0), "the /clock time must keep running across resets"


def test_reset_to_a_given_pose_and_hold_it_there():
    sim = Simulator(SimConfig(hold_base=True))
    yaw = np.pi / 2
    quat = np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
    names = ["left_knee_joint", "right_elbow_joint"]
    sim.reset(
        root_pos=[1.0, 2.0, 0.8], root_quat_wxyz=quat, joint_names=names, joint_positions=[1.0, 0.3]
    )
    q, _, _ = sim.joint_state()
    assert q[robot.JOINT_NAMES.index("left_knee_joint")] == 1.0
    assert (
        q[robot.JOINT_NAMES.index("right_knee_joint")]
        == robot.DEFAULT_JOINT_POS[robot.JOINT_NAMES.index("right_knee_joint")]
    )
    target = q.copy()
    run_hold(sim, 1.0, pd.JointCommand.hold(target))
    b = sim.base()
    np.testing.assert_allclose(b.pos, [1.0, 2.0, 0.8], atol=0.03)
    assert abs(abs(b.quat_wxyz @ quat) - 1.0) < 1e-3


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"joint_names": ["nose_joint"], "joint_positions": [0.0]}, "unknown joint names"),
        ({"joint_names": ["left_knee_joint"], "joint_positions": [3.5]}, "outside its range"),
        ({"joint_names": ["left_knee_joint"], "joint_positions": []}, "1 joint names but 0"),
        ({"root_quat_wxyz": [0.0, 0.0, 0.0, 0.0]}, "not a unit quaternion"),
        ({"root_pos": [0.0, float("nan"), 1.0]}, "3 finite numbers"),
    ],
)
def test_malformed_reset_is_refused_without_touching_the_state(held, kwargs, words):
    held.reset()
    run_hold(held, 0.1)
    before = held.data.qpos.copy()
    with pytest.raises(ResetError, match=words):
        held.reset(**kwargs)
    np.testing.assert_array_equal(held.data.qpos, before)


def test_same_commands_same_states_and_readouts_do_not_perturb():
    rng = np.random.default_rng(3)
    cmds = []
    for _ in range(50):
        c = pd.JointCommand.hold(robot.DEFAULT_JOINT_POS + rng.normal(0, 0.1, robot.NUM_JOINTS))
        cmds.append(c)
    traj = []
    for readout in (False, True):
        sim = Simulator(SimConfig())
        out = []
        for c in cmds:
            sim.set_command(c)
            sim.step_control_period()
            if readout:
                sim.joint_state(), sim.imu(), sim.body_poses()
            out.append(sim.data.qpos.copy())
        traj.append(np.array(out))
    np.testing.assert_array_equal(traj[0], traj[1])
    assert np.abs(traj[0][-1] - traj[0][0]).max() > 0.01, "the robot should have moved"


def test_imu_at_rest_and_its_noise_is_seeded(held):
    held.reset()
    run_hold(held, 1.0)
    r = held.imu()
    np.testing.assert_allclose(r.accel, [0, 0, 9.81], atol=0.2)  # specific force: up at rest
    np.testing.assert_allclose(r.gyro, 0.0, atol=0.02)
    np.testing.assert_allclose(np.abs(r.quat_wxyz[0]), 1.0, atol=1e-3)
    noisy = [Simulator(SimConfig(imu_gyro_noise=0.1, seed=7)).imu().gyro for _ in range(2)]
    np.testing.assert_array_equal(noisy[0], noisy[1])
    assert np.abs(noisy[0]).max() > 1e-3


def test_odometry_twist_is_in_the_body_frame():
    sim = Simulator(SimConfig())
    yaw = np.pi / 2
    sim.data.qpos[3:7] = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
    sim.data.qvel[0:3] = [1.0, 0.0, 0.0]  # world +x, the robot faces +y
    np.testing.assert_allclose(sim.base().lin_vel_b, [0.0, -1.0, 0.0], atol=1e-12)


def test_body_poses_are_the_tracked_bodies(held):
    held.reset()
    pos, quat = held.body_poses()
    assert pos.shape == (14, 3) and quat.shape == (14, 4)
    np.testing.assert_allclose(pos[0], [0, 0, robot.DEFAULT_ROOT_HEIGHT], atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0)


def test_pause_stops_time(held):
    held.reset()
    held.set_paused(True)
    assert held.step(10) == 0 and held.sim_time == 0.0 and held.mode is Mode.PAUSED
    held.set_paused(False)
    assert held.step(10) == 10


def test_physics_rate_is_configurable():
    sim = Simulator(SimConfig(physics_rate=500.0, state_rate=250.0))
    assert sim.model.opt.timestep == pytest.approx(0.002) and sim.cfg.steps_per_control == 10
    sim.step_control_period()
    assert sim.sim_time == pytest.approx(0.02)


def test_domain_randomisation_is_seeded_and_resampled_from_nominal():
    nominal = Simulator(SimConfig()).model.body_mass.sum()
    cfg = dict(dr_mass_scale=[0.8, 1.2], dr_friction_scale=[0.5, 0.5], dr_com_offset=0.02, seed=11)
    a, b = Simulator(SimConfig(**cfg)), Simulator(SimConfig(**cfg))
    np.testing.assert_array_equal(a.model.body_mass, b.model.body_mass)
    assert a.model.body_mass.sum() != pytest.approx(nominal, rel=1e-6)
    floor = a.model.geom("floor").id
    assert a.model.geom_friction[floor, 0] == pytest.approx(0.5 * 0.6)
    for _ in range(20):  # never compounding: always within the range of the nominal masses
        a.reset()
    assert 0.8 * nominal < a.model.body_mass.sum() < 1.2 * nominal
    assert a.model.geom_friction[floor, 0] == pytest.approx(0.5 * 0.6)


def test_pushes_change_the_base_velocity_at_the_interval():
    sim = Simulator(SimConfig(hold_base=False, dr_push_interval=0.1, dr_push_velocity=1.0, seed=2))
    sim.step(int(0.25 * sim.cfg.physics_rate))
    assert sim.randomizer.pushes == 2
    assert any("push #2" in e for e in sim.pop_events())


def test_gantry_lowered_and_raised_at_run_time():
    sim = Simulator(SimConfig(hold_base=True))
    sim.step(int(1.0 * sim.cfg.physics_rate))  # damped, hanging: the weld holds the pelvis
    assert abs(sim.pelvis_height - robot.DEFAULT_ROOT_HEIGHT) < 0.01 and not sim.fallen
    assert "lowered" in sim.set_base_held(False) and not sim.base_held
    sim.step(int(0.3 * sim.cfg.physics_rate))  # damped and free: it sags
    z_caught = sim.pelvis_height
    assert z_caught < robot.DEFAULT_ROOT_HEIGHT - 0.02
    assert "raised" in sim.set_base_held(True) and sim.base_held
    sim.step(int(1.0 * sim.cfg.physics_rate))
    # caught where it was, not pulled back up to the reset pose
    assert abs(sim.pelvis_height - z_caught) < 0.01
    gantry = [e for e in sim.pop_events() if "gantry" in e]
    assert len(gantry) == 2 and "lowered" in gantry[0] and "raised" in gantry[1], gantry
    assert "already" in sim.set_base_held(True)
    sim.reset()  # a reset keeps the gantry as the operator left it
    assert sim.base_held and abs(sim.pelvis_height - robot.DEFAULT_ROOT_HEIGHT) < 0.01
