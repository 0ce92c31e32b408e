"""Window indices, planar alignment and the playback state machine (no ROS)."""

import math

import numpy as np
import pytest

from m3imic_core import layout
from m3imic_core import rotations as rot
from m3imic_reference import alignment, windows
from m3imic_reference.playback import AlignedTimeline, Playback, PlayState


def test_window_offsets_and_clamping_match_layout():
    np.testing.assert_array_equal(windows.window_indices(0, 100), layout.WINDOW_OFFSETS)
    np.testing.assert_array_equal(
        windows.window_indices(90, 100), [90, 92, 94, 96, 98, 99, 99, 99, 99, 99]
    )
    np.testing.assert_array_equal(windows.window_indices(5, 1), [0] * 10)
    assert windows.FRAME_DT == pytest.approx(0.04)


def test_window_indices_match_training_rule():
    torch = pytest.importorskip("torch")
    from m3imic_core import observations

    t = torch.tensor([0, 37, 95, 99])
    ref = observations.window_frame_indices(t, 100).numpy()
    ours = np.stack([windows.window_indices(int(i), 100) for i in t])
    np.testing.assert_array_equal(ours, ref)


def test_frames_for_delay():
    assert windows.frames_for_delay(0.0) == 1
    assert windows.frames_for_delay(0.039) == 1
    assert windows.frames_for_delay(0.04) == 2
    assert windows.frames_for_delay(0.2) == 6
    assert windows.frames_for_delay(0.36) == 10
    assert windows.frames_for_delay(1.0) == 10
    with pytest.raises(ValueError):
        windows.frames_for_delay(-0.1)


def _yaw_quat(yaw):
    return alignment.yaw_to_quat(yaw)


def test_align_pose_puts_source_under_robot_with_its_heading():
    rng = np.random.default_rng(0)
    tilt = rot.axis_angle_to_quat(np.array([0.1, -0.05, 0.0]))
    src_q = rot.quat_mul(_yaw_quat(2.0), tilt)
    src_p = np.array([4.0, -3.0, 0.79])
    a = alignment.align_pose(src_p, src_q, target_yaw=-0.5, target_xy=np.array([1.0, 2.0]))
    p, q = a.apply(src_p, src_q)
    np.testing.assert_allclose(p, [1.0, 2.0, 0.79], atol=1e-12)
    assert float(alignment.heading(q)) == pytest.approx(-0.5)
    # roll/pitch relative to the heading frame are kept
    rel_src = rot.quat_mul(rot.quat_conjugate(_yaw_quat(alignment.heading(src_q))), src_q)
    rel_new = rot.quat_mul(rot.quat_conjugate(_yaw_quat(alignment.heading(q))), q)
    assert abs(np.dot(rel_src, rel_new)) == pytest.approx(1.0)
    # rigid: distances between points are kept
    pts = rng.normal(size=(5, 3))
    moved, _ = a.apply(pts, np.tile(src_q, (5, 1)))
    np.testing.assert_allclose(
        np.linalg.norm(moved[1:] - moved[0], axis=1), np.linalg.norm(pts[1:] - pts[0], axis=1)
    )
    # no xy target: the origin (the IMU-only case)
    a0 = alignment.align_pose(src_p, src_q, target_yaw=0.3, target_xy=None)
    np.testing.assert_allclose(a0.apply(src_p, src_q)[0][:2], [0, 0], atol=1e-12)


def test_heading_of_smplx_forward_axis():
    # an SMPL body faces +z in its frame; stood up in a Z-up world (+90 deg about x) it faces -y
    stand = rot.axis_angle_to_quat(np.array([math.pi / 2, 0, 0]))
    assert float(alignment.heading(stand, alignment.SMPLX_FORWARD)) == pytest.approx(-math.pi / 2)


def test_playback_time_pause_seek_once():
    pb = Playback([100], loop=False)
    assert pb.state is PlayState.WAITING
    assert pb.start(10.0) is True
    assert pb.position(10.0) == 0
    assert pb.position(10.5) == 25
    assert pb.stream_index(10.5) == 25
    pb.pause(10.5)
    assert pb.state is PlayState.PAUSED
    assert pb.position(11.5) == 25  # held
    assert pb.stream_index(11.5) == 75  # the stream keeps counting
    assert [c.frame for c in pb.window(11.5)] == [25] * 10  # a held frame has no future
    assert pb.start(12.0) is False  # resume, not a fresh run
    assert pb.position(12.2) == 35
    assert pb.seek(12.2, 1.5) == pytest.approx(1.5)
    assert pb.position(12.2) == 75
    assert [c.frame for c in pb.window(12.2)] == [75, 77, 79, 81, 83, 85, 87, 89, 91, 93]
    assert pb.seek(12.2, 99.0) == pytest.approx(99 / 50)  # clamped to the last frame
    assert pb.position(12.2) == 99 and pb.state is PlayState.FINISHED
    assert [c.frame for c in pb.window(13.0)] == [99] * 10
    assert pb.start(14.0) is True and pb.position(14.0) == 0  # a finished clip starts again fresh


def test_playback_once_clamps_the_window_at_the_end():
    pb = Playback([100], loop=False)
    pb.start(0.0)
    assert [c.frame for c in pb.window(1.8)] == [90, 92, 94, 96, 98, 99, 99, 99, 99, 99]
    pb.window(1.98)
    assert pb.state is PlayState.FINISHED
    assert pb.position(5.0) == 99


def test_playback_loop_and_playlist_continue_into_next_pass():
    pb = Playback([10, 5], loop=True)
    pb.start(0.0)
    w = pb.window(8 / 50)  # position 8 in clip 0
    assert [(c.clip, c.frame, c.pass_index) for c in w[:5]] == [
        (0, 8, 0),
        (1, 0, 1),
        (1, 2, 1),
        (1, 4, 1),
        (0, 1, 2),
    ]
    c = pb.locate(15 * 3 + 12)
    assert (c.clip, c.frame, c.pass_index) == (1, 2, 7)


def test_playback_stream_index_is_monotonic_over_a_clock_jump():
    pb = Playback([100], loop=True)
    pb.start(5.0)
    assert pb.stream_index(5.4) == 20
    pos = pb.position(5.4)
    pb.rebase(0.0)  # simulation reset: time 0 again
    assert pb.stream_index(0.0) == 21
    assert pb.position(0.0) == pos
    assert pb.position(0.2) == pos + 10


def test_aligned_timeline_chains_loop_passes():
    # a clip walking 1 m along +x while turning 90 deg left
    T = 51
    s = np.linspace(0, 1, T)
    pos = np.stack([s, np.zeros(T), np.full(T, 0.78)], 1)
    quat = np.stack([_yaw_quat(y) for y in s * math.pi / 2])
    tl = AlignedTimeline([(pos, quat)], loop=True)
    tl.start(0.0, alignment.RobotPose(yaw=math.pi, xy=np.array([2.0, 0.0])))
    first = tl.playback.locate(0)
    p0, q0 = tl.root_pose(first)
    np.testing.assert_allclose(p0, [2.0, 0.0, 0.78], atol=1e-12)
    assert float(alignment.heading(q0)) == pytest.approx(math.pi)
    # end of pass 0 = start of pass 1 (position and heading continue)
    end0 = tl.root_pose(tl.playback.locate(T - 1))
    start1 = tl.root_pose(tl.playback.locate(T))
    np.testing.assert_allclose(start1[0], end0[0], atol=1e-12)
    assert abs(np.dot(start1[1], end0[1])) == pytest.approx(1.0)
    # pass 1 heads 90 deg further left than pass 0
    assert math.remainder(tl.alignment(1).yaw - tl.alignment(0).yaw, 2 * math.pi) == pytest.approx(
        math.pi / 2
    )
    # far passes work and old ones are forgotten
    tl.alignment(500)
    assert len(tl._align) <= 5


def test_aligned_timeline_without_robot_pose_plays_as_recorded():
    pos = np.array([[3.0, 4.0, 0.8], [3.1, 4.0, 0.8]])
    quat = np.tile(_yaw_quat(1.0), (2, 1))
    tl = AlignedTimeline([(pos, quat)], loop=False)
    tl.start(0.0, None)
    p, q = tl.root_pose(tl.playback.locate(1))
    np.testing.assert_allclose(p, pos[1])
    np.testing.assert_allclose(q, quat[1])


def test_aligned_timeline_root_velocity_turns_with_the_alignment():
    # 1 m/s along +x while turning at pi/2 rad/s, 50 fps; the robot faces +y (yaw pi/2)
    T = 51
    s = np.arange(T) / 50.0
    pos = np.stack([s, np.zeros(T), np.full(T, 0.78)], 1)
    quat = np.stack([_yaw_quat(y) for y in s * math.pi / 2])
    tl = AlignedTimeline([(pos, quat)], loop=False)
    tl.start(0.0, alignment.RobotPose(yaw=math.pi / 2, xy=None))
    for frame in (0, 25, 50):  # one-sided at both ends, central inside: all exact for this motion
        lin, ang = tl.root_velocity(tl.playback.locate(frame))
        np.testing.assert_allclose(
            lin, [0.0, 1.0, 0.0], atol=1e-9
        )  # +x turned by the 90 deg alignment
        np.testing.assert_allclose(ang, [0.0, 0.0, math.pi / 2], atol=1e-9)
    # the velocity is the clip's root's, by the dataset's estimate (m3imic_core.velocities)
    from m3imic_core.velocities import root_twist

    lin, _ = root_twist(pos, quat, 50.0)
    np.testing.assert_allclose(lin[25], [1.0, 0.0, 0.0], atol=1e-9)
