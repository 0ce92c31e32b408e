"""Reference messages: what the encoders write is what the decoder reads, and what it refuses."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("m3imic_msgs.msg", reason="m3imic_msgs not built/sourced")

from m3imic_core import layout, robot  # noqa: E402
from m3imic_core import rotations as rot  # noqa: E402
from m3imic_ros import references as refs  # noqa: E402
from m3imic_ros.references import ReferenceRejected, decode_reference  # noqa: E402

RNG = np.random.default_rng(1)
ID = np.array([1.0, 0.0, 0.0, 0.0])


def robot_msg(n=3, stamp=1.5):
    q = RNG.uniform(-0.5, 0.5, size=(n, 29))
    rp = RNG.normal(size=(n, 3))
    rq = rot.quat_normalize(RNG.normal(size=(n, 4)))
    return refs.encode_reference("robot", stamp, 7, joint_pos=q, root_pos=rp, root_quat=rq), (
        q,
        rp,
        rq,
    )


def human_msg(n=10):
    aa = RNG.normal(scale=0.5, size=(n, 21, 3))
    rq = rot.quat_normalize(RNG.normal(size=(n, 4)))
    return refs.encode_reference("human", 2.0, 0, pose_body=aa, root_quat=rq), (aa, rq)


def ee_msg(n=4):
    pos = RNG.uniform(-0.5, 0.5, size=(n, 5, 3))
    quat = rot.quat_normalize(RNG.normal(size=(n, 5, 4)))
    rq = rot.quat_normalize(RNG.normal(size=(n, 4)))
    return refs.encode_reference("ee", 3.0, 0, ee_pos=pos, ee_quat=quat, root_quat=rq), (
        pos,
        quat,
        rq,
    )


def same_rotation(a, b):
    np.testing.assert_allclose(np.abs(np.sum(a * b, axis=-1)), 1.0, atol=1e-12)


def test_robot_round_trip_pads_with_the_last_frame():
    msg, (q, rp, rq) = robot_msg()
    assert msg.frame_dt == pytest.approx(layout.FRAME_DT) and msg.frame_index == 7
    w = decode_reference("robot", msg)
    assert (w.modality, w.num_frames, w.frame_index) == ("robot", 3, 7)
    assert w.stamp == 1.5 and w.joint_pos.shape == (layout.HORIZON, 29)
    np.testing.assert_array_equal(w.joint_pos[:3], q)
    np.testing.assert_array_equal(w.joint_pos[3:], np.tile(q[-1], (7, 1)))
    np.testing.assert_array_equal(w.root_pos[:3], rp)
    same_rotation(w.root_quat[:3], rq)
    full = decode_reference("robot", msg, horizon=None)
    assert full.joint_pos.shape == (3, 29)
    assert decode_reference("robot", robot_msg(n=15)[0]).joint_pos.shape == (layout.HORIZON, 29)


def test_human_root_is_converted_to_the_pelvis_convention():
    msg, (aa, rq) = human_msg()
    w = decode_reference("human", msg)
    np.testing.assert_array_equal(w.pose_body, aa)
    same_rotation(w.root_quat, refs.smplx_root_to_pelvis(rq))
    # an upright person facing +x has the identity pelvis
    upright = rot.matrix_to_quat(refs.SMPLX_CANONICAL_TO_ZUP)
    np.testing.assert_allclose(np.abs(refs.smplx_root_to_pelvis(upright)), ID, atol=1e-12)


def test_ee_round_trip_and_names_mapped_by_name():
    msg, (pos, quat, rq) = ee_msg()
    w = decode_reference("ee", msg)
    np.testing.assert_array_equal(w.ee_pos[:4], pos)
    same_rotation(w.ee_quat[:4], quat)
    same_rotation(w.root_quat[:4], rq)
    perm = [4, 2, 0, 1, 3]
    shuffled = refs.encode_reference(
        "ee",
        3.0,
        0,
        names=[robot.END_EFFECTOR_BODIES[i] for i in perm],
        ee_pos=pos[:, perm],
        ee_quat=quat[:, perm],
        root_quat=rq,
    )
    np.testing.assert_array_equal(decode_reference("ee", shuffled).ee_pos, w.ee_pos)


def test_robot_joints_mapped_by_name():
    q = np.arange(29, dtype=float)[None] / 100
    msg = refs.encode_reference(
        "robot",
        0.0,
        0,
        names=robot.JOINT_NAMES[::-1],
        joint_pos=q[:, ::-1],
        root_pos=np.zeros((1, 3)),
        root_quat=ID[None],
    )
    np.testing.assert_array_equal(decode_reference("robot", msg).joint_pos[0], q[0])
    with pytest.raises(TypeError, match="pose_body"):  # arrays of another modality
        refs.encode_reference("robot", 0.0, 0, pose_body=np.zeros((1, 21, 3)), root_quat=ID[None])


def _break(modality, how):
    msg = {"robot": robot_msg, "human": human_msg, "ee": ee_msg}[modality]()[0]
    names = "link_names" if modality == "ee" else "joint_names"
    if how == "frames":
        msg.frames = []
    elif how == "frame_dt":
        msg.frame_dt = 0.02
    elif how == "names":
        setattr(msg, names, list(getattr(msg, names))[:-1])
    elif how == "unknown":
        setattr(msg, names, ["nope"] + list(getattr(msg, names))[1:])
    elif how == "nan":
        f = msg.frames[1]
        if modality == "robot":
            f.positions = [math.nan] + list(f.positions)[1:]
        elif modality == "human":
            f.body_pose[3].y = math.nan
        else:
            f.poses[2].position.z = math.inf
    elif how == "quaternion":
        f = msg.frames[0]
        q = f.root_pose.orientation if modality == "robot" else f.root_orientation
        q.x = q.y = q.z = q.w = 0.0
    elif how == "source_latency":
        msg.source_latency = -1.0
    return msg


@pytest.mark.parametrize("modality", layout.MODALITIES)
@pytest.mark.parametrize(
    "how, kind",
    [
        ("frames", "frames"),
        ("frame_dt", "frame_dt"),
        ("names", "names"),
        ("unknown", "names"),
        ("nan", "nan"),
        ("quaternion", "quaternion"),
        ("source_latency", "source_latency"),
    ],
)
def test_broken_messages_are_refused_with_a_kind(modality, how, kind):
    with pytest.raises(ReferenceRejected) as e:
        decode_reference(modality, _break(modality, how))
    assert e.value.kind == kind and str(e.value)


def test_ragged_and_odd_messages_are_malformed_not_crashes():
    msg, good = robot_msg()[0], robot_msg()[0]
    msg.frames[1].positions = list(msg.frames[1].positions)[:20]
    with pytest.raises(ReferenceRejected, match="frames carry"):
        decode_reference("robot", msg)
    # anything shaped like the message decodes; a missing field is "malformed", not a crash
    plain = SimpleNamespace(**{f: getattr(good, f) for f in ("frames", "frame_dt", "joint_names")})
    plain.frame_index, plain.header = 3, SimpleNamespace(stamp=SimpleNamespace(sec=2, nanosec=0))
    assert decode_reference("robot", plain).stamp == 2.0
    del plain.header
    with pytest.raises(ReferenceRejected) as e:
        decode_reference("robot", plain)
    assert e.value.kind == "malformed"
    with pytest.raises(ValueError, match="unknown modality"):
        decode_reference("tail", msg)


def test_first_frames_for_drawing():
    msg, (q, rp, rq) = robot_msg()
    pos, quat, names, joints = refs.first_robot_frame(msg)
    np.testing.assert_array_equal(pos, rp[0])
    same_rotation(quat, rq[0])
    assert names == list(robot.JOINT_NAMES)
    np.testing.assert_array_equal(joints, q[0])
    msg, (epos, equat, erq) = ee_msg()
    p, qq, r = refs.first_ee_frame(msg)
    np.testing.assert_array_equal(p, epos[0])
    same_rotation(qq, equat[0])
    same_rotation(r, erq[0])
    msg.frames = []
    with pytest.raises(ReferenceRejected, match="no frames"):
        refs.first_ee_frame(msg)
    msg, (hpose, hroot) = human_msg()
    aa, r = refs.first_human_frame(msg)
    np.testing.assert_allclose(aa, hpose[0])
    same_rotation(r, hroot[0])
    msg.frames = []
    with pytest.raises(ReferenceRejected, match="no frames"):
        refs.first_human_frame(msg)


def test_status_of_a_clip_source():
    st = refs.reference_status(
        refs.convert.time_msg(4.0), "n/replay", "walk", 1.5, 8.0, 75, "PLAYING"
    )
    assert (st.clip, st.time, st.frame_index, st.state) == ("walk", 1.5, 75, "PLAYING")
    assert st.input_age == st.preview_delay == -1.0


@pytest.mark.parametrize("modality", layout.MODALITIES)
def test_root_velocity_round_trips_pads_and_defaults_to_standing_still(modality):
    msg, _ = {"robot": robot_msg, "human": human_msg, "ee": ee_msg}[modality]()
    w = decode_reference(modality, msg)
    assert not w.root_lin_vel.any() and not w.root_ang_vel.any()  # not given: zero, standing still
    n = len(msg.frames)
    lin, ang = RNG.normal(size=(n, 3)), RNG.normal(size=(n, 3))
    for f, v, a in zip(msg.frames, lin, ang):
        f.root_velocity.linear.x, f.root_velocity.linear.y, f.root_velocity.linear.z = v
        f.root_velocity.angular.x, f.root_velocity.angular.y, f.root_velocity.angular.z = a
    w = decode_reference(modality, msg)
    assert w.root_lin_vel.shape == w.root_ang_vel.shape == (layout.HORIZON, 3)
    np.testing.assert_array_equal(w.root_lin_vel[:n], lin)
    np.testing.assert_array_equal(w.root_ang_vel[n:], np.tile(ang[-1], (layout.HORIZON - n, 1)))
    # the encoder writes what the decoder reads
    again = refs.encode_reference(
        "robot",
        0.0,
        0,
        joint_pos=np.zeros((n, 29)),
        root_pos=np.zeros((n, 3)),
        root_quat=np.tile(ID, (n, 1)),
        root_lin_vel=lin,
        root_ang_vel=ang,
    )
    np.testing.assert_array_equal(decode_reference("robot", again).root_ang_vel[:n], ang)


@pytest.mark.parametrize(
    ("part", "value", "words"),
    [
        ("linear", math.nan, "root_velocity.linear is not finite"),
        ("linear", 40.0, "root_velocity.linear is 40 m/s at frame 1"),
        ("angular", 100.0, "root_velocity.angular is 100 rad/s at frame 1"),
    ],
)
def test_an_implausible_root_velocity_is_refused_naming_it(part, value, words):
    msg, _ = robot_msg()
    getattr(msg.frames[1].root_velocity, part).x = value
    with pytest.raises(ReferenceRejected, match=words) as e:
        decode_reference("robot", msg)
    assert e.value.kind in ("nan", "velocity")
