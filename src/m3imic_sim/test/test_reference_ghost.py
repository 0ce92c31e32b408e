"""The video's reference ghost: geoms appended, translucent, E_mpkpe, end-effector targets, caption."""

import mujoco
import numpy as np
import pytest

from m3imic_core import robot
from m3imic_core.kinematic_pose import PoseError
from m3imic_sim.config import SimConfig
from m3imic_sim.reference_ghost import GHOST_RGBA, ReferenceGhost, clip_time_of
from m3imic_sim.simulator import Simulator
from m3imic_sim.video import draw_caption, open_recorder


@pytest.fixture(scope="module")
def sim():
    return Simulator(SimConfig(hold_base=True))


def _scene(sim):
    scn = mujoco.MjvScene(sim.model, maxgeom=2000)
    mujoco.mjv_updateScene(
        sim.model,
        sim.data,
        mujoco.MjvOption(),
        None,
        mujoco.MjvCamera(),
        int(mujoco.mjtCatBit.mjCAT_ALL),
        scn,
    )
    return scn


def test_robot_reference_adds_a_translucent_g1_at_the_reference_pose(sim):
    ghost = ReferenceGhost(sim.model)
    scn = _scene(sim)
    n_robot = scn.ngeom
    ghost.decorate(scn, sim.data)
    assert scn.ngeom == n_robot, "no reference yet: nothing drawn"
    ghost.set_robot_reference(
        [1.0, 2.0, 0.8], [1, 0, 0, 0], list(robot.JOINT_NAMES), robot.DEFAULT_JOINT_POS, 1.5
    )
    ghost.decorate(scn, sim.data)
    added = [scn.geoms[i] for i in range(n_robot, scn.ngeom)]
    assert len(added) > 10
    np.testing.assert_allclose(
        [g.rgba for g in added], np.tile(GHOST_RGBA, (len(added), 1)), atol=1e-6
    )
    pelvis_geoms = [
        g for g in added if g.objid >= 0 and sim.model.geom_bodyid[g.objid] == sim.idx.root_body_id
    ]
    assert pelvis_geoms and np.linalg.norm(pelvis_geoms[0].pos[:2] - [1.0, 2.0]) < 0.2


def test_error_is_zero_on_the_robots_own_pose_and_grows_with_joint_error(sim):
    sim.reset()
    ghost = ReferenceGhost(sim.model)
    base = sim.base()
    q, _, _ = sim.joint_state()
    # another place in the room: the metric is re-anchored, so only the body's shape counts
    ghost.set_robot_reference(
        base.pos + [3.0, -1.0, 0.0], base.quat_wxyz, list(robot.JOINT_NAMES), q
    )
    assert ghost.update_error(sim.data) == pytest.approx(0.0, abs=1e-6)
    bent = q.copy()
    bent[robot.joint_index(["left_knee_joint"])] += 0.5
    ghost.set_robot_reference(base.pos, base.quat_wxyz, list(robot.JOINT_NAMES), bent)
    assert ghost.update_error(sim.data) > 5.0  # mm
    assert ghost.mean_error_mm == pytest.approx(ghost.last_error_mm / 2)
    assert "E_mpkpe" in ghost.caption()


def test_ee_targets_sit_at_the_robot_pelvis_turned_by_the_reference_root(sim):
    ghost = ReferenceGhost(sim.model)
    local = np.array([[0.2, 0.0, 0.0]] * 5)
    quats = np.tile([1.0, 0, 0, 0], (5, 1))
    yaw90 = [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]
    ghost.set_ee_reference(local, quats, yaw90, clip_time_of(25))
    pelvis = np.array([1.0, 1.0, 0.7])
    (p0, m0), *_ = ghost.ee_world(pelvis)
    np.testing.assert_allclose(p0, pelvis + [0.0, 0.2, 0.0], atol=1e-12)
    np.testing.assert_allclose(m0[:, 0], [0, 1, 0], atol=1e-12)
    scn = _scene(sim)
    n = scn.ngeom
    ghost.decorate(scn, sim.data)
    assert scn.ngeom == n + 5 * 4  # a sphere and three axes per target
    assert ghost.caption().startswith("reference: ee  |  clip t =  0.50 s")
    with pytest.raises(PoseError, match="non-finite"):
        ghost.set_ee_reference(local * np.nan, quats, yaw90)


def test_caption_band_is_drawn():
    frame = np.full((120, 160, 3), 128, np.uint8)
    out = draw_caption(frame, "reference: robot")
    assert out.shape == frame.shape
    assert out[:4].max() < 128 or out[:4].min() < 128  # the dark band
    assert out[60:].tolist() == frame[60:].tolist()  # below it, untouched


def _render_plain_and_with(tmp_path, pose_ghost):
    """Two offscreen frames of the held robot: plain, and with the ghost ``pose_ghost(ghost, sim)``
    drew; the pixels that changed and by how much (RGB)."""
    sim = Simulator(SimConfig(hold_base=True))
    rec, why = open_recorder(sim.model, tmp_path / "g.mp4", fps=10.0, width=160, height=120)
    if rec is None:
        pytest.skip(why)
    sim.refresh()
    r = rec._renderer
    r.update_scene(sim.data, camera=rec.camera)
    plain = r.render().astype(int)
    ghost = ReferenceGhost(sim.model)
    pose_ghost(ghost, sim)
    r.update_scene(sim.data, camera=rec.camera)
    ghost.decorate(r.scene, sim.data)
    drawn = r.render().astype(int)
    rec.close()
    changed = np.abs(drawn - plain).sum(-1) > 30
    return changed, (drawn - plain)[changed]


def test_rendered_frame_shows_the_ghost(tmp_path):
    def pose(ghost, sim):
        base = sim.base()
        ghost.set_robot_reference(base.pos + [0.0, 0.6, 0.0], base.quat_wxyz, [], [])

    changed, d = _render_plain_and_with(tmp_path, pose)
    assert changed.mean() > 0.01, "the ghost is not visible"
    assert (d[:, 2] - d[:, 0]).mean() > 0  # translucent and blue: where drawn, blue gains on red


def _upright_facing_x_wxyz() -> np.ndarray:
    """SMPL-X root orientation of a subject standing upright facing +x."""
    from m3imic_core import human_skeleton

    return human_skeleton.UPRIGHT_ROOT_WXYZ


def test_human_reference_draws_a_skeleton_at_the_robot_pelvis(sim):
    from m3imic_core import human_skeleton

    ghost = ReferenceGhost(sim.model)
    pose = np.zeros((21, 3))
    ghost.set_human_reference(pose, _upright_facing_x_wxyz(), clip_time_of(50))
    pelvis = sim.data.xpos[sim.idx.root_body_id]
    joints = ghost.human_world(pelvis)
    names = human_skeleton.JOINTS
    head, lw, rw = (joints[names.index(n)] for n in ("head", "left_wrist", "right_wrist"))
    lf = joints[names.index("left_foot")]
    np.testing.assert_allclose(joints[0], pelvis)
    assert head[2] > pelvis[2] + 0.3  # upright
    assert lw[1] > pelvis[1] + 0.4 > rw[1] + 0.8  # T-pose, left arm to the robot's left (+y)
    # scaled to the G1: the rest feet reach about the ground from a standing pelvis height
    assert abs((pelvis[2] - lf[2]) - robot.DEFAULT_ROOT_HEIGHT) < 1e-9
    scn = _scene(sim)
    n = scn.ngeom
    ghost.decorate(scn, sim.data)
    assert scn.ngeom == n + len(human_skeleton.BONES)
    assert ghost.caption().startswith("reference: human  |  clip t =  1.00 s")

    # the left elbow bent 90 deg about the body's up axis brings the left hand forward (+x)
    bent = pose.copy()
    bent[human_skeleton.JOINTS.index("left_elbow") - 1] = [0.0, -np.pi / 2, 0.0]
    ghost.set_human_reference(bent, _upright_facing_x_wxyz())
    lw2 = ghost.human_world(pelvis)[names.index("left_wrist")]
    le = joints[names.index("left_elbow")]
    assert lw2[0] - le[0] > 0.15 and abs(lw2[1] - le[1]) < 0.02

    with pytest.raises(PoseError, match="non-finite"):
        ghost.set_human_reference(pose * np.nan, _upright_facing_x_wxyz())
    with pytest.raises(PoseError, match="shape"):
        ghost.set_human_reference(np.zeros((20, 3)), _upright_facing_x_wxyz())
    with pytest.raises(PoseError, match="unit quaternion"):
        ghost.set_human_reference(pose, [2.0, 0, 0, 0])
    # a rejected message leaves the last good one drawn
    np.testing.assert_allclose(ghost.human_world(pelvis)[names.index("left_wrist")], lw2)


def test_rendered_frame_shows_the_human_skeleton(tmp_path):
    def pose(ghost, sim):
        ghost.set_human_reference(np.zeros((21, 3)), _upright_facing_x_wxyz())

    changed, d = _render_plain_and_with(tmp_path, pose)
    assert changed.mean() > 0.005, "the skeleton is not visible"
    assert (d[:, 0] - d[:, 2]).mean() > 0  # orange: red gains on blue
