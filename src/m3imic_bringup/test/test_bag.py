"""rosbag2/MCAP bags: written from raw CDR, read back (topics, counts, a decoded JointCommand);
bad or truncated files refused naming the file."""

from pathlib import Path

import numpy as np
import pytest

from m3imic_bringup.bag import BagError, BagWriter, read_messages, summarize, typestore
from m3imic_core import robot

MSGS = Path(__file__).resolve().parents[2] / "m3imic_msgs"


@pytest.fixture(scope="module")
def store():
    return typestore({"m3imic_msgs": MSGS})


def _command(store, i: int) -> bytes:
    JointCommand = store.types["m3imic_msgs/msg/JointCommand"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    n = robot.NUM_JOINTS
    msg = JointCommand(
        header=Header(stamp=Time(sec=i, nanosec=500), frame_id=""),
        joint_names=list(robot.JOINT_NAMES),
        position=robot.DEFAULT_JOINT_POS + 0.01 * i,
        velocity=np.zeros(n),
        effort=np.zeros(n),
        kp=robot.KP.copy(),
        kd=robot.KD.copy(),
        mode="TRACKING",
    )
    return bytes(store.serialize_cdr(msg, "m3imic_msgs/msg/JointCommand"))


def _write(path, store, n_cmd=7, n_clock=3):
    w = BagWriter(path, store)
    assert w.add_topic("/joint_command", "m3imic_msgs/msg/JointCommand")
    assert w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    assert not w.add_topic("/odd", "no_such_pkg/msg/Thing")
    Clock = store.types["rosgraph_msgs/msg/Clock"]
    Time = store.types["builtin_interfaces/msg/Time"]
    for i in range(n_cmd):
        w.write("/joint_command", 1_000_000_000 + i * 20_000_000, _command(store, i))
    for i in range(n_clock):
        raw = store.serialize_cdr(Clock(clock=Time(sec=i, nanosec=0)), "rosgraph_msgs/msg/Clock")
        w.write("/clock", 1_000_000_000 + i, bytes(raw))
    w.close()
    return w


def test_bag_round_trip_topics_counts_and_a_decoded_command(tmp_path, store):
    bag = tmp_path / "run"
    w = _write(bag, store)
    assert w.unknown_types == {"no_such_pkg/msg/Thing"}
    assert (bag / "metadata.yaml").is_file() and list(bag.glob("*.mcap"))
    s = summarize(bag)
    assert s.topics == {
        "/joint_command": ("m3imic_msgs/msg/JointCommand", 7),
        "/clock": ("rosgraph_msgs/msg/Clock", 3),
    }
    assert "/joint_command" in s.table()
    cmds = [m for t, _, m in read_messages(bag, ["/joint_command"], store) if t == "/joint_command"]
    assert len(cmds) == 7
    assert list(cmds[3].joint_names) == list(robot.JOINT_NAMES)
    np.testing.assert_allclose(cmds[3].position, robot.DEFAULT_JOINT_POS + 0.03)
    np.testing.assert_allclose(cmds[3].kp, robot.KP)
    assert cmds[3].header.stamp.sec == 3
    # the .mcap file itself opens too (what Foxglove is given)
    assert summarize(next(bag.glob("*.mcap"))).topics["/clock"][1] == 3


def test_truncated_bag_is_refused_naming_the_file(tmp_path, store):
    bag = tmp_path / "cut"
    _write(bag, store, n_cmd=50)
    mcap = next(bag.glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    with pytest.raises(BagError, match=str(bag.name)):
        summarize(bag)


def test_not_a_bag_and_missing_bag_are_refused(tmp_path, store):
    with pytest.raises(BagError, match="no such bag"):
        summarize(tmp_path / "nothing")
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "metadata.yaml").write_text("rosbag2_bagfile_information: [not, a, bag")
    with pytest.raises(BagError, match="junk"):
        summarize(junk)
    (tmp_path / "taken").mkdir()
    with pytest.raises(BagError, match="already exists"):
        BagWriter(tmp_path / "taken", store)


def test_a_bag_of_an_older_message_definition_decodes_as_it_was_recorded(tmp_path, store):
    # m3imic_msgs as it was before the reference frames gained root_velocity
    old = tmp_path / "old_msgs"
    (old / "msg").mkdir(parents=True)
    for p in (MSGS / "msg").glob("*.msg"):
        text = p.read_text()
        if p.name == "RobotJointFrame.msg":
            text = text.replace("geometry_msgs/Twist root_velocity", "")
        (old / "msg" / p.name).write_text(text)
    old_store = typestore({"m3imic_msgs": old})
    assert "root_velocity" not in dict(old_store.fielddefs["m3imic_msgs/msg/RobotJointFrame"][1])
    T = old_store.types
    frame = T["m3imic_msgs/msg/RobotJointFrame"](
        positions=np.full(29, 0.25),
        root_pose=T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=1.0, y=2.0, z=0.8),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        ),
    )
    msg = T["m3imic_msgs/msg/RobotReference"](
        header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="world"
        ),
        frame_index=4,
        frame_dt=0.04,
        joint_names=list(robot.JOINT_NAMES),
        frames=[frame, frame],
        source_latency=0.0,
    )
    bag = tmp_path / "old_bag"
    w = BagWriter(bag, old_store)
    assert w.add_topic("/reference/robot", "m3imic_msgs/msg/RobotReference")
    w.write(
        "/reference/robot", 1, bytes(old_store.serialize_cdr(msg, "m3imic_msgs/msg/RobotReference"))
    )
    w.close()
    ((_, _, got),) = read_messages(bag)  # the bag's own schema, not this install's newer one
    assert got.frame_index == 4 and len(got.frames) == 2
    np.testing.assert_allclose(got.frames[1].positions, 0.25)
    assert got.frames[0].root_pose.position.y == 2.0
    with pytest.raises(BagError, match="damaged or truncated"):  # read with the new definition
        list(read_messages(bag, store=store))
