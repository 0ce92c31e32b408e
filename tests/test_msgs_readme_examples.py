"""The hand-typed `ros2 topic pub` / `ros2 service call` examples of
src/m3imic_msgs/README.md are valid YAML for their types and survive a real
publish/receive. The YAML is applied field by field the way `ros2 topic pub`
does (m3imic_ros.message_fields: unknown fields fail, numbers are converted
to the field's type).
"""

import re
from pathlib import Path

import pytest
import rosutil
import yaml

rosutil.require_workspace()

from m3imic_ros.message_fields import message_type, set_message_fields  # noqa: E402

README = Path(__file__).resolve().parents[1] / "src" / "m3imic_msgs" / "README.md"
PUB = re.compile(r'ros2 topic pub [^"\n]*?(/\S+) (\w+/msg/\w+) "(\{.*?\})"', re.S)
CALL = re.compile(r'ros2 service call (/\S+) (\w+/srv/\w+) "(\{.*?\})"', re.S)


def examples():
    text = README.read_text()
    pubs = [(t, ty, yaml.safe_load(body)) for t, ty, body in PUB.findall(text)]
    calls = [(s, ty, yaml.safe_load(body)) for s, ty, body in CALL.findall(text)]
    return pubs, calls


def test_readme_has_examples_for_each_reference_type():
    pubs, calls = examples()
    types = {ty for _, ty, _ in pubs}
    assert {
        "m3imic_msgs/msg/RobotReference",
        "m3imic_msgs/msg/HumanPoseReference",
        "m3imic_msgs/msg/EndEffectorReference",
    } <= types
    assert {ty for _, ty, _ in calls} == {
        "m3imic_msgs/srv/SetModality",
        "m3imic_msgs/srv/ResetRobot",
        "m3imic_msgs/srv/Seek",
    }
    singles = [v for _, ty, v in pubs if len(v.get("frames", [])) == 1]
    assert len(singles) >= 3, "each reference modality needs a single-frame example"


@pytest.mark.parametrize("index", range(len(examples()[0])))
def test_readme_pub_example(ros_graph, index):
    topic, type_name, values = examples()[0][index]
    msg_type = message_type(type_name)
    sent = msg_type()
    set_message_fields(sent, values)
    for frame in getattr(sent, "frames", []):
        names = getattr(sent, "joint_names", None) or getattr(sent, "link_names", None)
        per_frame = (
            getattr(frame, "positions", None)
            or getattr(frame, "body_pose", None)
            or getattr(frame, "poses", None)
        )
        assert len(per_frame) == len(names), "one value per named joint/link"
    talker, listener = ros_graph.node("readme_talker"), ros_graph.node("readme_listener")
    got = []
    listener.create_subscription(msg_type, topic, got.append, 10)
    pub = talker.create_publisher(msg_type, topic, 10)
    assert ros_graph.spin_until(lambda: pub.get_subscription_count() > 0, 10.0)
    for _ in range(50):
        pub.publish(sent)
        if ros_graph.spin_until(lambda: bool(got), 0.1):
            break
    assert got and got[0] == sent


def test_readme_robot_default_pose_matches_core():
    robot = pytest.importorskip("m3imic_core.robot")
    pubs, _ = examples()
    single = next(
        v for _, ty, v in pubs if ty.endswith("RobotReference") and len(v["joint_names"]) == 29
    )
    assert single["joint_names"] == list(robot.JOINT_NAMES)
    assert single["frames"][0]["positions"] == pytest.approx(
        list(robot.DEFAULT_JOINT_POS), abs=1e-9
    )
    assert single["frames"][0]["root_pose"]["position"]["z"] == pytest.approx(
        robot.DEFAULT_ROOT_HEIGHT
    )


@pytest.mark.parametrize("index", range(len(examples()[1])))
def test_readme_service_example(index):
    _, type_name, values = examples()[1][index]
    req = message_type(type_name).Request()
    set_message_fields(req, values)
