"""AMASS-format loading, validation and slerp resampling to 50 fps (no ROS)."""

import amass_fixtures as fx
import numpy as np
import pytest

from m3imic_core import rotations as rot
from m3imic_reference import amass


def _rot_dist(a, b):
    """Angle (rad) between rotations given as axis-angle."""
    d = rot.quat_mul(rot.quat_conjugate(rot.axis_angle_to_quat(a)), rot.axis_angle_to_quat(b))
    return 2 * np.arctan2(np.linalg.norm(d[..., 1:], axis=-1), np.abs(d[..., 0]))


def test_load_and_resample_matches_the_analytic_motion(tmp_path):
    path = fx.write(tmp_path / "walk.npz", fps=120.0, seconds=2.0)
    m = amass.load_amass(path)
    assert m.fps == 120.0 and m.num_frames == 241
    r = m.resample(50.0)
    assert r.fps == 50.0 and r.num_frames == 101
    t = np.arange(101) / 50.0
    # slerp between samples of a constant-axis rotation is exact where the angle grows linearly (joint 0,
    # through pi), and within the sampling error of a 120 fps sinusoid (3e-4 rad) elsewhere
    err = _rot_dist(r.pose_body(), fx.pose_body(t))
    assert err[:, 0].max() < 1e-9
    assert err.max() < 5e-4
    assert _rot_dist(rot.quat_to_axis_angle(r.root_quat), fx.root_orient(t)).max() < 1e-6
    np.testing.assert_allclose(
        r.trans, fx.trans(t), atol=2e-4
    )  # linear between samples of a smooth path


def test_linear_axis_angle_would_have_been_wrong(tmp_path):
    """The flip at pi: averaging axis-angle vectors is off by radians there, slerp is not."""
    path = fx.write(tmp_path / "m.npz", fps=30.0, seconds=2.0)
    m = amass.load_amass(path)
    aa = m.pose_body()
    t_src = np.arange(m.num_frames) / 30.0
    i = int(np.argmax(fx.joint_angles(t_src)[:, 0] > np.pi))  # first sample past pi
    mid = 0.5 * (aa[i - 1, 0] + aa[i, 0])
    t_mid = (t_src[i - 1] + t_src[i]) / 2
    assert _rot_dist(mid, fx.pose_body(np.array([t_mid]))[0, 0]) > 1.0
    r = m.resample(60.0)  # t_mid is a 60 fps frame
    k = int(round(t_mid * 60))
    assert _rot_dist(r.pose_body()[k, 0], fx.pose_body(np.array([t_mid]))[0, 0]) < 1e-6


def test_variants_accepted(tmp_path):
    t = np.arange(11) / 30.0
    # (N, 21, 3) pose_body, SMPL+H spelling of the frame rate, no betas
    p = fx.write(
        tmp_path / "a.npz",
        fps=30.0,
        seconds=1 / 3,
        pose_body=fx.pose_body(t),
        betas=None,
        mocap_frame_rate=None,
        mocap_framerate=np.array(30.0),
    )
    assert amass.load_amass(p).num_frames == 11
    # full 'poses' (N, 165) only
    poses = np.zeros((11, 165))
    poses[:, :3] = fx.root_orient(t)
    poses[:, 3:66] = fx.pose_body(t).reshape(11, 63)
    p = fx.write(
        tmp_path / "b.npz", fps=30.0, seconds=1 / 3, pose_body=None, root_orient=None, poses=poses
    )
    m = amass.load_amass(p)
    assert _rot_dist(m.pose_body(), fx.pose_body(t)).max() < 1e-9
    # a single frame is a valid (static) motion
    p = fx.write(tmp_path / "c.npz", fps=30.0, seconds=0.0)
    assert amass.load_resampled(p).num_frames == 1


def test_y_up_files_are_turned_z_up(tmp_path):
    p = fx.write(
        tmp_path / "y.npz",
        fps=50.0,
        seconds=0.2,
        root_orient=np.zeros((11, 3)),
        trans=np.tile([0, 1.0, 0], (11, 1)),
    )
    m = amass.load_amass(p, up_axis="y")
    np.testing.assert_allclose(m.trans[0], [0, 0, 1.0], atol=1e-12)  # y up became z up
    # the SMPL body's own up axis (+y) points up in the Z-up world
    np.testing.assert_allclose(
        rot.quat_apply(m.root_quat[0], np.array([0, 1.0, 0])), [0, 0, 1], atol=1e-12
    )


BROKEN = {
    "missing_trans": (dict(trans=None), "missing field 'trans'"),
    "missing_rate": (dict(mocap_frame_rate=None), "missing field 'mocap_frame_rate'"),
    "pose_shape": (dict(pose_body=np.zeros((25, 60))), "pose_body has shape (25, 60)"),
    "frames_mismatch": (
        dict(root_orient=np.zeros((7, 3))),
        "root_orient has shape (7, 3), expected (25, 3)",
    ),
    "nan": (
        dict(trans=np.where(np.arange(75).reshape(25, 3) == 31, np.nan, 0.0)),
        "trans has a NaN or infinite value at frame 10",
    ),
    "rate_zero": (dict(mocap_frame_rate=np.array(0.0)), "mocap_frame_rate = 0.0 is outside"),
    "rate_huge": (dict(mocap_frame_rate=np.array(1e6)), "is outside [1.0, 1000.0] fps"),
    "degrees": (dict(pose_body=np.full((25, 63), 45.0)), "radians (degrees stored?)"),
}


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_broken_files_name_file_and_problem(tmp_path, case):
    overrides, expected = BROKEN[case]
    p = fx.write(tmp_path / f"{case}.npz", fps=60.0, seconds=0.4, **overrides)
    with pytest.raises(amass.AmassFormatError) as e:
        amass.load_amass(p)
    assert str(p) in str(e.value) and expected in str(e.value)


def test_not_an_npz(tmp_path):
    p = tmp_path / "x.npz"
    p.write_text("hello")
    with pytest.raises(amass.AmassFormatError, match="not an npz archive"):
        amass.load_amass(p)
    with pytest.raises(amass.AmassFormatError, match="no such file"):
        amass.load_amass(tmp_path / "missing.npz")


def test_the_g1_leg_length_behind_the_velocity_scale_is_the_models():
    import mujoco

    from m3imic_core import scene

    m = scene.load_model()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)

    def p(name):
        return d.xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)]

    leg = np.linalg.norm(p("left_knee_link") - p("left_hip_roll_link")) + np.linalg.norm(
        p("left_ankle_roll_link") - p("left_knee_link")
    )
    assert amass.G1_LEG_LENGTH == pytest.approx(leg, abs=1e-3)
    assert 0.6 < amass.G1_TO_HUMAN_LEG_RATIO < 0.9  # a G1 is a smaller walker than an adult
