"""Every m3imic_msgs message and service type through a real ROS 2 graph.

Two nodes (talker / listener) in one rclpy context on a private domain,
spun by an executor; each message is published over DDS (Fast DDS,
serialised and deserialised, not an intra-process shortcut) and must arrive
with every field intact. Each service type is served by one node and called
from the other.
"""

import math

import pytest
import rosutil

rosutil.require_workspace()

from builtin_interfaces.msg import Time  # noqa: E402
from geometry_msgs.msg import Point, Pose, Quaternion, Vector3  # noqa: E402
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from std_msgs.msg import Header  # noqa: E402

from m3imic_core import layout, robot  # noqa: E402
from m3imic_msgs import msg as M  # noqa: E402
from m3imic_msgs import srv as S  # noqa: E402

JOINTS = list(robot.JOINT_NAMES)
SMPLX_BODY = list(layout.SMPLX_BODY_JOINTS)
EE_LINKS = list(robot.END_EFFECTOR_BODIES)

QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)


def header(k=0):
    return Header(stamp=Time(sec=1700000000 + k, nanosec=123456789), frame_id=f"world_{k}")


def quat(angle, axis=(0.0, 0.0, 1.0)):
    s = math.sin(angle / 2)
    return Quaternion(x=axis[0] * s, y=axis[1] * s, z=axis[2] * s, w=math.cos(angle / 2))


def pose(k):
    return Pose(
        position=Point(x=0.1 * k, y=-0.25 * k, z=0.76 + 0.01 * k), orientation=quat(0.1 * k)
    )


def robot_reference():
    frames = [
        M.RobotJointFrame(
            positions=[0.01 * (i + 30 * f) - 0.3 for i in range(len(JOINTS))], root_pose=pose(f)
        )
        for f in range(10)
    ]
    return M.RobotReference(
        header=header(1), frame_index=2**40 + 7, frame_dt=0.04, joint_names=JOINTS, frames=frames
    )


def human_reference():
    frames = [
        M.HumanPoseFrame(
            body_pose=[
                Vector3(x=0.01 * j, y=-0.02 * j + f, z=1e-9 * j) for j in range(len(SMPLX_BODY))
            ],
            root_orientation=quat(math.pi / 2, (1.0, 0.0, 0.0)),
        )
        for f in range(3)
    ]
    return M.HumanPoseReference(
        header=header(2), frame_index=12345, frame_dt=0.04, joint_names=SMPLX_BODY, frames=frames
    )


def ee_reference():
    frames = [
        M.EndEffectorFrame(
            poses=[pose(j + 5 * f) for j in range(len(EE_LINKS))], root_orientation=quat(-0.3 * f)
        )
        for f in range(1)
    ]  # a single frame is a valid window
    return M.EndEffectorReference(
        header=header(3), frame_index=0, frame_dt=0.0, link_names=EE_LINKS, frames=frames
    )


def joint_command():
    n = len(JOINTS)
    return M.JointCommand(
        header=header(4),
        joint_names=JOINTS,
        position=[0.1 * i for i in range(n)],
        velocity=[-0.01 * i for i in range(n)],
        effort=[0.5 * i - 3 for i in range(n)],
        kp=[40.18 + i for i in range(n)],
        kd=[2.558 + 0.1 * i for i in range(n)],
    )


def policy_status():
    return M.PolicyStatus(
        header=header(5),
        state="TRACKING",
        modality="human",
        reference_age=0.013,
        state_age=0.004,
        tick_period_mean=0.02,
        tick_period_max=0.027,
        compute_time_mean=0.0011,
        compute_time_p99=0.0031,
        compute_time_max=0.0042,
        ticks=2**33,
        missed_ticks=3,
        dropped_references=4,
        invalid_inputs=5,
        message="ok: tracking clip 'walk' — ünïcode",
    )


def sim_status():
    return M.SimStatus(
        header=header(6),
        mode="PD",
        fallen=True,
        sim_time=12.345,
        real_time_factor=0.98,
        pelvis_height=0.7512,
        tilt=0.05,
        commands_received=600,
        commands_rejected=2,
        message="rejected: NaN in position",
    )


def reference_status():
    return M.ReferenceStatus(
        header=header(7),
        source="joint_replay_node/robot",
        clip="dance1_subject2",
        time=3.2,
        duration=10.5,
        frame_index=160,
        state="PLAYING",
        message="",
    )


def body_poses():
    names = list(robot.TRACKED_BODIES)
    return M.BodyPoses(
        header=header(8), body_names=names, poses=[pose(k) for k in range(len(names))]
    )


MESSAGES = {
    "RobotJointFrame": lambda: M.RobotJointFrame(positions=[0.5, -0.25], root_pose=pose(3)),
    "RobotReference": robot_reference,
    "HumanPoseFrame": lambda: human_reference().frames[1],
    "HumanPoseReference": human_reference,
    "EndEffectorFrame": lambda: ee_reference().frames[0],
    "EndEffectorReference": ee_reference,
    "JointCommand": joint_command,
    "PolicyStatus": policy_status,
    "SimStatus": sim_status,
    "ReferenceStatus": reference_status,
    "BodyPoses": body_poses,
}


def test_every_message_type_is_covered():
    import m3imic_msgs.msg as mod

    defined = {n for n in dir(mod) if not n.startswith("_") and isinstance(getattr(mod, n), type)}
    assert defined == set(MESSAGES), "add new message types to MESSAGES"


@pytest.fixture(scope="module")
def graph():
    with rosutil.DomainLease() as lease:
        g = rosutil.RosGraph(lease.domain_id)
        talker = g.node("m3imic_test_talker")
        listener = g.node("m3imic_test_listener")
        yield g, talker, listener
        g.close()


@pytest.mark.parametrize("name", sorted(MESSAGES))
def test_message_roundtrip(graph, name):
    g, talker, listener = graph
    sent = MESSAGES[name]()
    msg_type = type(sent)
    topic = f"/m3imic_test/{name.lower()}"
    got = []
    sub = listener.create_subscription(msg_type, topic, got.append, QOS)
    pub = talker.create_publisher(msg_type, topic, QOS)
    try:
        assert g.spin_until(lambda: pub.get_subscription_count() > 0, 10.0), (
            "subscription never matched"
        )
        deadline_hits = 0
        while not got and deadline_hits < 50:  # re-publish until the first one lands (<= ~5 s)
            pub.publish(sent)
            g.spin_until(lambda: bool(got), 0.1)
            deadline_hits += 1
        assert got, f"no {name} received"
        rec = got[0]
        assert type(rec) is msg_type
        assert rec is not sent
        assert rec == sent, f"{name} changed on the way:\nsent {sent}\ngot  {rec}"
    finally:
        talker.destroy_publisher(pub)
        listener.destroy_subscription(sub)


def test_field_values_spot_check(graph):
    """A few fields by hand, so the test doesn't rest on generated __eq__ alone."""
    g, talker, listener = graph
    sent = robot_reference()
    got = []
    sub = listener.create_subscription(M.RobotReference, "/m3imic_test/spot", got.append, QOS)
    pub = talker.create_publisher(M.RobotReference, "/m3imic_test/spot", QOS)
    try:
        assert g.spin_until(lambda: pub.get_subscription_count() > 0, 10.0)
        for _ in range(50):
            pub.publish(sent)
            if g.spin_until(lambda: bool(got), 0.1):
                break
        rec = got[0]
        assert rec.frame_index == 2**40 + 7
        assert rec.frame_dt == 0.04
        assert list(rec.joint_names) == JOINTS
        assert len(rec.frames) == 10
        assert list(rec.frames[9].positions) == [0.01 * (i + 270) - 0.3 for i in range(len(JOINTS))]
        assert rec.frames[4].root_pose.orientation.z == pytest.approx(math.sin(0.2), abs=0)
        assert rec.header.stamp.nanosec == 123456789 and rec.header.frame_id == "world_1"
    finally:
        talker.destroy_publisher(pub)
        listener.destroy_subscription(sub)


def _serve(g, server_node, client_node, srv_type, name, handler, request):
    srv = server_node.create_service(srv_type, name, handler)
    cli = client_node.create_client(srv_type, name)
    try:
        resp = g.call(cli, request, timeout=10.0)
        assert resp is not None, f"no response from {name}"
        return resp
    finally:
        client_node.destroy_client(cli)
        server_node.destroy_service(srv)


def test_set_modality_service(graph):
    g, a, b = graph

    def handle(req, resp):
        resp.success = req.modality in ("robot", "human", "ee")
        resp.message = f"modality={req.modality}"
        return resp

    r = _serve(
        g,
        a,
        b,
        S.SetModality,
        "/m3imic_test/set_modality",
        handle,
        S.SetModality.Request(modality="ee"),
    )
    assert r.success is True and r.message == "modality=ee"
    r = _serve(
        g,
        a,
        b,
        S.SetModality,
        "/m3imic_test/set_modality2",
        handle,
        S.SetModality.Request(modality="tail"),
    )
    assert r.success is False and r.message == "modality=tail"


def test_reset_robot_service(graph):
    g, a, b = graph
    seen = {}

    def handle(req, resp):
        seen["req"] = req
        resp.success = not req.to_default
        resp.message = f"{len(req.joint_names)} joints"
        return resp

    req = S.ResetRobot.Request(
        to_default=False,
        root_pose=pose(2),
        joint_names=JOINTS[:3],
        joint_positions=[0.1, -0.2, 0.3],
    )
    r = _serve(g, a, b, S.ResetRobot, "/m3imic_test/reset", handle, req)
    assert r.success is True and r.message == "3 joints"
    got = seen["req"]
    assert got.root_pose == pose(2)
    assert list(got.joint_names) == JOINTS[:3]
    assert list(got.joint_positions) == [0.1, -0.2, 0.3]


def test_seek_service(graph):
    g, a, b = graph

    def handle(req, resp):
        resp.success = req.time >= 0.0
        resp.message = repr(req.time)
        return resp

    r = _serve(g, a, b, S.Seek, "/m3imic_test/seek", handle, S.Seek.Request(time=3.25))
    assert r.success is True and r.message == "3.25"
