"""bag_record as a process: every topic of a small graph lands in the bag, counted and decodable (with\nrosbags, and from the file's own schemas with the reader Foxglove's team maintains)."""

import time

import numpy as np

from m3imic_core import robot


def _read(path):
    from m3imic_bringup.bag import read_messages, summarize

    return summarize(path), list(read_messages(path, ["/joint_command"]))


def test_bag_record_writes_every_topic_and_closes_on_sigint(ros_graph, start_node, tmp_path):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from m3imic_msgs.msg import JointCommand

    bag = tmp_path / "bag"
    rec = start_node("m3imic_bringup", "bag_record", parameters={"path": str(bag)})
    node = ros_graph.node("bag_test_pub")
    pub_cmd = node.create_publisher(JointCommand, "/joint_command", 10)
    pub_js = node.create_publisher(
        JointState, "/joint_states", QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    )
    assert ros_graph.wait_for_subscriber("/joint_command", timeout=30, node=node), rec.log_text()
    assert ros_graph.wait_for_subscriber("/joint_states", timeout=10, node=node), rec.log_text()
    ros_graph.spin_for(1.0)  # let the recorder's readers match
    n = robot.NUM_JOINTS
    for i in range(20):
        msg = JointCommand(joint_names=list(robot.JOINT_NAMES))
        msg.header.stamp.sec = i
        msg.position = (robot.DEFAULT_JOINT_POS + 0.001 * i).tolist()
        msg.velocity, msg.effort = [0.0] * n, [0.0] * n
        msg.kp, msg.kd = robot.KP.tolist(), robot.KD.tolist()
        pub_cmd.publish(msg)
        pub_js.publish(JointState(name=["a"], position=[float(i)]))
        ros_graph.spin_for(0.02)
    time.sleep(0.5)
    assert rec.stop() == 0, rec.log_text()
    summary, cmds = _read(bag)
    assert summary.topics["/joint_command"] == ("m3imic_msgs/msg/JointCommand", 20), summary.table()
    assert summary.topics["/joint_states"][0] == "sensor_msgs/msg/JointState"
    assert 15 <= summary.topics["/joint_states"][1] <= 20  # best effort: the middleware may drop
    assert "/rosout" in summary.topics
    _, _, first = cmds[0]
    assert first.header.stamp.sec == 0 and list(first.joint_names) == list(robot.JOINT_NAMES)
    np.testing.assert_allclose(cmds[7][2].position, robot.DEFAULT_JOINT_POS + 0.007)
    assert "bag written" in rec.log_text()

    # What Foxglove does with the file: decode every message from the schemas inside it alone, with the
    # Foxglove team's own reader (mcap + mcap-ros2-support), independent of rosbags and of the workspace.
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    counts: dict[str, int] = {}
    with open(bag / "bag.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, _, decoded in reader.iter_decoded_messages():
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/joint_command" and decoded.header.stamp.sec == 7:
                np.testing.assert_allclose(decoded.position, robot.DEFAULT_JOINT_POS + 0.007)
                assert list(decoded.joint_names) == list(robot.JOINT_NAMES)
    assert counts == {t: c for t, (_, c) in summary.topics.items() if c}


def test_bag_record_refuses_an_existing_folder(start_node, tmp_path):
    rec = start_node("m3imic_bringup", "bag_record", parameters={"path": str(tmp_path)})
    deadline = time.monotonic() + 30
    while rec.alive() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert rec.stop() == 2
    assert "already exists" in rec.log_text()
