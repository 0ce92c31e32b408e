"""The viewer's ROS-free logic: body poses from joint states + base pose match MuJoCo's forward
kinematics; the ghost, end-effector targets, tracking error, frame dropping, panel text."""

import mujoco
import numpy as np
import pytest
from m3imic_viewer.view_state import FrameGate, ViewState, status_markdown

from m3imic_core import robot, scene
from m3imic_core.kinematic_pose import PoseError


@pytest.fixture(scope="module")
def state():
    return ViewState()


def test_robot_pose_from_joint_states_and_base_matches_mj_forward(state):
    rng = np.random.default_rng(7)
    model = scene.load_model()
    data = mujoco.MjData(model)
    for _ in range(4):
        q = rng.uniform(robot.JOINT_LIMITS[:, 0], robot.JOINT_LIMITS[:, 1])
        pos = rng.normal(size=3)
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        order = rng.permutation(robot.NUM_JOINTS)  # /joint_states may come in any order
        state.set_joints([robot.JOINT_NAMES[i] for i in order], q[order])
        state.set_base(pos, quat)  # the base pose arriving after the joints still places them
        data.qpos[:] = np.r_[pos, quat, q]
        mujoco.mj_forward(model, data)
        pose = state.robot_pose()
        ids = [model.body(b).id for b in pose.body_names]
        np.testing.assert_allclose(pose.pos, data.xpos[ids], atol=1e-10)
        np.testing.assert_allclose(pose.quat_wxyz, data.xquat[ids], atol=1e-10)


def test_ghost_and_tracking_error():
    st = ViewState()
    assert st.ghost_pose() is None and st.tracking_error_mm() is None
    st.set_joints(list(robot.JOINT_NAMES), robot.DEFAULT_JOINT_POS)
    st.set_base([0, 0, 0.76], [1, 0, 0, 0])
    st.set_robot_reference(
        [2.0, 0, 0.76], [1, 0, 0, 0], list(robot.JOINT_NAMES), robot.DEFAULT_JOINT_POS, 1.0
    )
    g = st.ghost_pose()
    assert g is not None and g.pos[0, 0] == pytest.approx(2.0)
    assert st.tracking_error_mm() == pytest.approx(
        0.0, abs=1e-6
    )  # same pose elsewhere: re-anchored
    bent = robot.DEFAULT_JOINT_POS.copy()
    bent[robot.joint_index(["right_elbow_joint"])] -= 0.8
    st.set_robot_reference([2.0, 0, 0.76], [1, 0, 0, 0], list(robot.JOINT_NAMES), bent, 1.02)
    assert st.tracking_error_mm() > 5.0
    assert "E_mpkpe" in status_markdown(st)
    with pytest.raises(PoseError, match="unknown joint"):
        st.set_robot_reference([0, 0, 1], [1, 0, 0, 0], ["left_tentacle_joint"], [0.0])


def test_ee_targets_at_the_robot_pelvis():
    st = ViewState()
    st.set_base([1.0, 2.0, 0.7], [1, 0, 0, 0])
    yaw180 = [0.0, 0, 0, 1.0]
    st.set_ee_reference([[0.3, 0.1, 0.0]] * 5, [[1, 0, 0, 0]] * 5, yaw180, 0.5)
    p, q = st.ee_targets()
    np.testing.assert_allclose(p[0], [0.7, 1.9, 0.7], atol=1e-12)
    np.testing.assert_allclose(np.abs(q[0]), [0, 0, 0, 1], atol=1e-12)
    assert st.ghost_pose() is None
    with pytest.raises(PoseError):
        st.set_ee_reference([[np.nan, 0, 0]] * 5, [[1, 0, 0, 0]] * 5, yaw180)


def test_frame_gate_draws_the_newest_at_most_at_its_rate():
    gate = FrameGate(10.0)
    assert not gate.due(0.0)  # nothing new
    for _ in range(5):
        gate.offer()
    assert gate.due(0.0)
    gate.offer()
    assert not gate.due(0.05)  # too soon: waits, and the update is kept
    gate.offer()
    assert gate.due(0.1)
    assert (gate.drawn, gate.dropped) == (2, 4 + 1)
    with pytest.raises(ValueError, match="rate"):
        FrameGate(0.0)


def test_status_panel_text():
    st = ViewState()
    assert "no /policy/status yet" in status_markdown(st)
    st.policy = {
        "state": "TRACKING",
        "modality": "ee",
        "tick_period_mean": 0.02,
        "tick_period_max": 0.03,
        "compute_time_p99": 0.004,
        "missed_ticks": 1,
        "dropped_references": 2,
        "invalid_inputs": 3,
        "message": "",
    }
    st.sim = {"mode": "PD", "fallen": True, "sim_time": 1.5, "real_time_factor": 0.9}
    text = status_markdown(st, FrameGate(30.0))
    for s in (
        "`TRACKING`",
        "`ee`",
        "20.0 ms mean",
        "30.0 ms max",
        "dropped references 2",
        "invalid inputs 3",
        "FALLEN",
        "RTF 0.90",
        "no base pose",
    ):
        assert s in text, s


def test_versions_say_what_moved():
    st = ViewState()
    r0, g0 = st.robot_version, st.reference_version
    st.set_joints(["left_knee_joint"], [0.5])
    assert (st.robot_version, st.reference_version) == (r0 + 1, g0)
    st.set_robot_reference([0, 0, 0.8], [1, 0, 0, 0], [], [])
    assert st.reference_version == g0 + 1
    st.set_base([0, 0, 0.8], [1, 0, 0, 0])  # the ghost does not follow the robot's base
    assert (st.robot_version, st.reference_version) == (r0 + 2, g0 + 1)
    st.set_ee_reference([[0.1, 0, 0]] * 5, [[1, 0, 0, 0]] * 5, [1, 0, 0, 0])
    st.set_base([1, 0, 0.8], [1, 0, 0, 0])  # end-effector targets do: they sit at the pelvis
    assert st.reference_version == g0 + 3


def test_follow_camera_keeps_the_offset_and_tracks_the_pelvis():
    from m3imic_viewer.view_state import FOLLOW_HEIGHT, follow_camera

    pos, look = follow_camera([2.0, -2.0, 1.5], [0.0, 0.0, 0.7], [3.0, 1.0, 0.75])
    np.testing.assert_allclose(look, [3.0, 1.0, FOLLOW_HEIGHT])
    np.testing.assert_allclose(pos - look, [2.0, -2.0, 0.8])


def test_human_reference_is_a_stick_figure_at_the_robot_pelvis():
    from m3imic_core import human_skeleton

    st = ViewState()
    assert st.human_skeleton() is None
    st.set_base([2.0, 1.0, 0.8], [1, 0, 0, 0])
    upright = human_skeleton.UPRIGHT_ROOT_WXYZ  # facing +x
    v0 = st.reference_version
    st.set_human_reference(np.zeros((21, 3)), upright, 1.0)
    seg = st.human_skeleton()
    assert seg.shape == (len(human_skeleton.BONES), 2, 3) and st.reference_version == v0 + 1
    np.testing.assert_allclose(seg[0, 0], [2.0, 1.0, 0.8])  # the first bone starts at the pelvis
    assert seg[:, :, 2].min() == pytest.approx(0.8 - robot.DEFAULT_ROOT_HEIGHT)  # feet on the floor
    st.set_base([3.0, 1.0, 0.8], [1, 0, 0, 0])  # it follows the robot, like the ee targets
    assert st.reference_version == v0 + 2
    np.testing.assert_allclose(st.human_skeleton()[0, 0], [3.0, 1.0, 0.8])
    with pytest.raises(PoseError, match="non-finite"):
        st.set_human_reference(np.full((21, 3), np.nan), upright)
    assert st.human is not None and np.all(np.isfinite(st.human[0]))  # the last good one is kept
    st.set_robot_reference([0, 0, 0.8], [1, 0, 0, 0], [], [])
    assert st.human_skeleton() is None  # another modality's reference replaces it
