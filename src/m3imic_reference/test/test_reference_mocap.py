"""Live end-effector buffer (hold / delay), root-frame maths, FK file mode (no ROS)."""

import numpy as np
import pytest

from m3imic_core import motion, robot
from m3imic_core import rotations as rot
from m3imic_reference import alignment, mocap
from m3imic_reference.ee_clip import ee_trajectory

LINKS = (robot.ROOT_BODY, *robot.END_EFFECTOR_BODIES)
OFFSETS = np.array(
    [[0, 0, 0], [0, 0, 0.3], [0.2, 0.25, 0.1], [0.2, -0.25, 0.1], [0, 0.1, -0.7], [0, -0.1, -0.7]],
    float,
)


def rig(t: float):
    """World poses of root + 5 links at time t: the operator walks +x at 1 m/s, turning 0.5 rad/s; hands swing."""
    yaw = 0.5 * t
    root_q = alignment.yaw_to_quat(yaw)
    root_p = np.array([1.0 * t, 0.0, 0.8])
    local = OFFSETS.copy()
    local[2, 0] += 0.1 * np.sin(4 * t)
    pos = root_p + rot.quat_apply(np.tile(root_q, (6, 1)), local)
    quat = np.tile(root_q, (6, 1))
    return pos, quat


def feed(live, t0, t1, rate):
    for t in np.arange(t0, t1 + 1e-9, 1.0 / rate):
        pos, quat = rig(t)
        for name, p, q in zip(LINKS, pos, quat):
            assert live.add(name, t, p, q)


def expected_local(t):
    local = OFFSETS[1:].copy()
    local[1, 0] += 0.1 * np.sin(4 * t)
    return local


def test_to_root_frame_inverts_world_pose():
    q = rot.quat_normalize(np.array([0.9, 0.1, -0.3, 0.2]))
    p = np.array([1.0, 2.0, 0.5])
    local = np.array([[0.1, 0.2, 0.3]])
    world = p + rot.quat_apply(q[None], local)
    lp, lq = mocap.to_root_frame(p, q, world, q[None])
    np.testing.assert_allclose(lp, local, atol=1e-12)
    np.testing.assert_allclose(lq, [[1, 0, 0, 0]], atol=1e-12)


def test_hold_mode_gives_newest_frame_only():
    live = mocap.LiveEndEffectors(mode="hold", stale_timeout=0.5)
    assert live.window(0.0) is None and live.state(0.0) == "WAITING"
    feed(live, 0.0, 1.0, 100.0)
    w = live.window(1.01)
    assert w.ee_pos.shape == (1, 5, 3) and w.sample_time == pytest.approx(1.0)
    np.testing.assert_allclose(w.ee_pos[0], expected_local(1.0), atol=1e-9)
    assert float(alignment.heading(w.root_quat[0])) == pytest.approx(0.5)
    assert live.state(1.6) == "STALE" and live.window(1.6) is None


def test_delay_mode_gives_a_true_future_window():
    live = mocap.LiveEndEffectors(mode="delay", delay=0.36)
    feed(live, 0.0, 0.2, 100.0)
    assert live.window(0.2) is None  # still filling: 0.36 s of input not there yet
    feed(live, 0.21, 2.0, 100.0)
    w = live.window(2.015)  # the newest input is 15 ms old
    assert w.ee_pos.shape == (10, 5, 3)
    assert w.sample_time == pytest.approx(2.0 - 0.36)  # 0.36 s behind the newest input
    for k in range(10):
        t = 2.0 - 0.36 + 0.04 * k
        np.testing.assert_allclose(
            w.ee_pos[k], expected_local(t), atol=2e-4
        )  # interpolation between 100 Hz samples
        assert float(alignment.heading(w.root_quat[k])) == pytest.approx(0.5 * t, abs=1e-6)


def test_delay_shorter_than_the_window_truncates_it():
    live = mocap.LiveEndEffectors(mode="delay", delay=0.1)
    assert live.num_frames == 3
    feed(live, 0.0, 1.0, 50.0)
    assert live.window(1.0).ee_pos.shape[0] == 3


def test_links_on_separate_topics_are_interpolated_to_common_times():
    live = mocap.LiveEndEffectors(mode="delay", delay=0.36)
    for t in np.arange(0.0, 2.0, 0.01):
        pos, quat = rig(t)
        for i, (name, _p, _q) in enumerate(zip(LINKS, pos, quat)):
            ti = t + 0.001 * i  # links stamped slightly apart
            live.add(name, ti, *(x for x in rig(ti)[0][i : i + 1]), rig(ti)[1][i])
    w = live.window(1.995)
    assert w.sample_time == pytest.approx(
        1.99 - 0.36
    )  # the root link (stamped first) is the newest complete time
    np.testing.assert_allclose(w.ee_pos[0], expected_local(w.sample_time), atol=1e-3)


def test_single_frame_held_for_ever_with_stale_timeout_zero():
    live = mocap.LiveEndEffectors(mode="hold", stale_timeout=0.0)
    pos, quat = rig(0.0)
    for name, p, q in zip(LINKS, pos, quat):
        live.add(name, 0.0, p, q)
    assert live.window(1000.0) is not None


def test_bad_samples_are_rejected_and_counted():
    live = mocap.LiveEndEffectors()
    assert not live.add("pelvis", 0.0, [np.nan, 0, 0], [1, 0, 0, 0])
    assert not live.add("pelvis", 0.0, [0, 0, 0], [0, 0, 0, 0])
    assert not live.add("nose", 0.0, [0, 0, 0], [1, 0, 0, 0])
    assert live.add("pelvis", 1.0, [0, 0, 0], [1, 0, 0, 0])
    assert not live.add("pelvis", 0.5, [0, 0, 0], [1, 0, 0, 0])  # older than the newest
    assert live.rejected == 4 and live.received == 1
    with pytest.raises(ValueError, match="5 end-effector links"):
        mocap.LiveEndEffectors(ee_links=("a", "b"))
    with pytest.raises(ValueError, match="mode"):
        mocap.LiveEndEffectors(mode="predict")


def test_file_mode_end_effectors_by_fk_match_stored_bodies():
    from m3imic_core import scene

    model = scene.load_model()
    clip = motion.load_npz(motion.default_clip_path())
    short = motion.MotionClip(
        fps=clip.fps,
        root_pos=clip.root_pos[:40],
        root_quat=clip.root_quat[:40],
        joint_pos=clip.joint_pos[:40],
        body_pos=clip.body_pos[:40],
        body_quat=clip.body_quat[:40],
    )
    traj = ee_trajectory(model, short)
    idx = motion.body_indices(model, robot.END_EFFECTOR_BODIES)
    ref_p, ref_q = mocap.to_root_frame(
        short.body_pos[:, 0], short.body_quat[:, 0], short.body_pos[:, idx], short.body_quat[:, idx]
    )
    np.testing.assert_allclose(traj.ee_pos, ref_p, atol=2e-3)
    np.testing.assert_allclose(np.abs(np.sum(traj.ee_quat * ref_q, -1)), 1.0, atol=1e-3)
    # torso sits above the pelvis, ankles well below, wrists to the sides (left +y)
    assert (traj.ee_pos[:, 0, 2] > 0.02).all() and (traj.ee_pos[:, 3:, 2] < -0.4).all()
    assert (traj.ee_pos[:, 1, 1] > traj.ee_pos[:, 2, 1]).all()


def test_live_windows_carry_the_root_velocity_of_the_rig():
    for mode, now in (("hold", 1.01), ("delay", 2.015)):
        live = mocap.LiveEndEffectors(mode=mode, delay=0.36)
        feed(live, 0.0, 2.0 if mode == "delay" else 1.0, 100.0)
        w = live.window(now)
        assert w.root_lin_vel.shape == w.root_ang_vel.shape == (w.ee_pos.shape[0], 3)
        # the operator walks +x at 1 m/s turning at 0.5 rad/s; the newest frame (hold) is one-sided
        np.testing.assert_allclose(
            w.root_lin_vel[:, :2], np.tile([1.0, 0.0], (len(w.root_lin_vel), 1)), atol=1e-9
        )
        np.testing.assert_allclose(w.root_ang_vel[:, 2], 0.5, atol=1e-6)
    one = mocap.LiveEndEffectors(mode="hold", stale_timeout=0.0)
    feed(one, 0.0, 0.0, 100.0)  # a single sample: no velocity known, standing still
    assert not one.window(0.0).root_lin_vel.any()
