"""Reference messages -> validated windows, and the reason each bad one is dropped."""

import copy
import math

import numpy as np
import pytest

pytest.importorskip("m3imic_msgs.msg", reason="m3imic_msgs not built/sourced")

from m3imic_controller import testing  # noqa: E402
from m3imic_controller.reference_inputs import ReferenceRejected, parse_reference  # noqa: E402
from m3imic_core import layout, robot  # noqa: E402
from m3imic_core import rotations as rot  # noqa: E402
from m3imic_ros.references import SMPLX_CANONICAL_TO_ZUP, smplx_root_to_pelvis  # noqa: E402

NOW = 100.0
Q0 = robot.DEFAULT_JOINT_POS


def good(modality, n=10, stamp=NOW):
    rng = np.random.default_rng(0)
    if modality == "robot":
        return testing.robot_reference_msg(stamp, Q0 + 0.05 * rng.standard_normal((n, 29)))
    if modality == "human":
        return testing.human_reference_msg(stamp, 0.2 * rng.standard_normal((n, 21, 3)))
    pos, quat = testing.default_ee_pose()
    return testing.ee_reference_msg(stamp, np.tile(pos, (n, 1, 1)), np.tile(quat, (n, 1, 1)))


def rejected(modality, msg, now=NOW) -> ReferenceRejected:
    with pytest.raises(ReferenceRejected) as e:
        parse_reference(modality, msg, now)
    return e.value


@pytest.mark.parametrize("modality", layout.MODALITIES)
def test_valid_windows_are_padded_by_repeating_the_last_frame(modality):
    full = parse_reference(modality, good(modality), NOW)
    assert full.num_frames == 10 and full.stamp == pytest.approx(NOW)
    one = parse_reference(modality, good(modality, n=3), NOW)
    assert one.num_frames == 3
    arr = {"robot": one.joint_pos, "human": one.pose_body, "ee": one.ee_pos}[modality]
    assert arr.shape[0] == layout.HORIZON
    np.testing.assert_array_equal(arr[3:], np.repeat(arr[2:3], 7, axis=0))
    np.testing.assert_array_equal(
        arr[:3], {"robot": full.joint_pos, "human": full.pose_body, "ee": full.ee_pos}[modality][:3]
    )
    # longer messages are cut to the horizon
    assert parse_reference(modality, good(modality, n=15), NOW).root_quat.shape == (
        layout.HORIZON,
        4,
    )


def test_names_are_mapped_by_name():
    msg = good("robot")
    ref = parse_reference("robot", msg, NOW)
    perm = np.random.default_rng(1).permutation(29)
    shuffled = copy.deepcopy(msg)
    shuffled.joint_names = [robot.JOINT_NAMES[i] for i in perm]
    for f, f0 in zip(shuffled.frames, msg.frames):
        f.positions = [f0.positions[i] for i in perm]
    np.testing.assert_array_equal(parse_reference("robot", shuffled, NOW).joint_pos, ref.joint_pos)


def _mutations(modality):
    """(what, mutate(msg)) pairs that each must be dropped."""
    name_field = {"robot": "joint_names", "human": "joint_names", "ee": "link_names"}[modality]

    def set_stamp(t):
        def f(m):
            m.header = testing.robot_reference_msg(t, Q0).header if t > 0 else type(m.header)()

        return f

    def wrong_name(m):
        names = list(getattr(m, name_field))
        names[0] = "no_such_link"
        setattr(m, name_field, names)

    def drop_name(m):
        setattr(m, name_field, list(getattr(m, name_field))[:-1])

    def nan(m):
        if modality == "robot":
            p = list(m.frames[2].positions)
            p[4] = math.nan
            m.frames[2].positions = p
        elif modality == "human":
            m.frames[2].body_pose[4].x = math.nan
        else:
            m.frames[2].poses[1].position.y = math.nan

    def bad_quat(m):
        q = (
            m.frames[0].root_pose.orientation
            if modality == "robot"
            else m.frames[0].root_orientation
        )
        q.x = q.y = q.z = q.w = 0.0

    def empty(m):
        m.frames = []

    def frame_dt(m):
        m.frame_dt = 0.02

    def short_frame(m):  # a frame with fewer entries than names
        if modality == "robot":
            m.frames[1].positions = list(m.frames[1].positions)[:20]
        elif modality == "human":
            m.frames[1].body_pose = m.frames[1].body_pose[:20]
        else:
            m.frames[1].poses = m.frames[1].poses[:4]

    return [
        ("future stamp", set_stamp(NOW + 5.0)),
        ("far past stamp", set_stamp(NOW - 30.0)),
        ("zero stamp", set_stamp(0)),
        ("unknown name", wrong_name),
        ("missing name", drop_name),
        ("NaN", nan),
        ("zero quaternion", bad_quat),
        ("no frames", empty),
        ("frame_dt", frame_dt),
        ("ragged frame", short_frame),
    ]


@pytest.mark.parametrize("modality", layout.MODALITIES)
def test_malformed_references_are_rejected_with_a_reason(modality):
    for what, mutate in _mutations(modality):
        msg = copy.deepcopy(good(modality))
        mutate(msg)
        e = rejected(modality, msg)
        assert str(e), what


def test_implausible_values_are_rejected():
    msg = good("robot")
    msg.frames[0].positions = list(Q0 + np.eye(29)[3] * 4.0)  # knee 4.6 rad
    assert "left_knee_joint" in str(rejected("robot", msg))
    msg = good("human")
    msg.frames[0].body_pose[0].x = 10.0
    assert "left_hip" in str(rejected("human", msg))
    msg = good("ee")
    msg.frames[0].poses[2].position.x = 5.0
    assert "right_wrist_roll_link" in str(rejected("ee", msg))


def test_smplx_root_of_an_upright_person_facing_x_is_the_identity_pelvis():
    msg = testing.human_reference_msg(
        NOW, np.zeros((1, 21, 3))
    )  # default root: standing, facing +x
    ref = parse_reference("human", msg, NOW)
    np.testing.assert_allclose(np.abs(ref.root_quat[0]), [1, 0, 0, 0], atol=1e-12)
    yaw = np.array([np.cos(0.4), 0, 0, np.sin(0.4)])  # turned 0.8 rad
    root = rot.quat_mul(yaw, rot.matrix_to_quat(np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])))
    np.testing.assert_allclose(smplx_root_to_pelvis(root), yaw, atol=1e-12)


def test_canonical_axes_agree_with_the_training_data_convention():
    smplx = pytest.importorskip("m3imic_train.data.smplx")
    np.testing.assert_array_equal(SMPLX_CANONICAL_TO_ZUP, smplx.CANONICAL_TO_ZUP)


def test_zero_stamp_is_accepted_only_on_a_clock_at_zero():
    """A lockstep sim paused at t = 0: its reference node stamps frame 0 with 0, the node clock reads 0."""
    for modality in ("robot", "human", "ee"):
        assert parse_reference(modality, good(modality, stamp=0.0), 0.0).stamp == 0.0
        assert "unstamped" in str(rejected(modality, good(modality, stamp=0.0), now=0.02))
