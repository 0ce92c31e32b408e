"""Leg odometry: dead reckoning on the stance sole, against clips whose pelvis path is known, and
as a node."""

import numpy as np
import pytest

from m3imic_controller.leg_odometry import LegOdometry
from m3imic_core import motion, robot


@pytest.fixture(scope="module")
def odometry() -> LegOdometry:
    return LegOdometry()


def _replay(od: LegOdometry, clip: motion.MotionClip) -> np.ndarray:
    od.reset(clip.root_pos[0])
    return np.array([od.update(q, r) for q, r in zip(clip.joint_pos, clip.root_quat)])


def test_a_robot_standing_still_stays_where_it_is_at_its_height(odometry):
    odometry.reset(np.array([2.0, -1.0, 0.76]))
    level = np.array([1.0, 0.0, 0.0, 0.0])
    for _ in range(50):
        p = odometry.update(robot.DEFAULT_JOINT_POS, level)
    np.testing.assert_allclose(p, [2.0, -1.0, robot.DEFAULT_ROOT_HEIGHT], atol=1e-9)


@pytest.mark.parametrize(
    ("clip", "share"),
    [
        ("walk_backward_loop_001__A022", 0.10),
        ("walk_sideway_left_loop_002__A021", 0.10),
        ("arc_walk_left_loop_001__A029", 0.10),
        ("idle_turn_360_001__A047", 0.10),
    ],
)
def test_on_registry_clips_the_estimate_ends_within_a_tenth_of_the_path(odometry, clip, share):
    """The clips' own pelvis paths (retargeted capture: their feet slide a little, so the bound
    holds the estimator and the data's slip together)."""
    c = motion.load_clip(motion.registry_clip_dir() / "WalkandRun" / f"{clip}.npz")
    est = _replay(odometry, c)
    path = np.linalg.norm(np.diff(c.root_pos[:, :2], axis=0), axis=1).sum()
    end = np.linalg.norm(est[-1, :2] - c.root_pos[-1, :2])
    assert end < share * max(path, 0.5), (end, path)
    assert np.abs(est[:, 2] - c.root_pos[:, 2]).max() < 0.05  # the height from the lowest sole


def test_the_node_publishes_odometry_from_joint_states_and_imu(ros_graph, start_node):
    import rosutil
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu, JointState

    rosutil.require_workspace(("m3imic_controller",))
    proc = start_node("m3imic_controller", "leg_odometry_node")
    node = ros_graph.node("leg_odometry_test")
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    pub_js = node.create_publisher(JointState, "/joint_states", qos)
    pub_imu = node.create_publisher(Imu, "/imu", qos)
    got: list[Odometry] = []
    node.create_subscription(Odometry, "/odom", got.append, qos)
    js = JointState(name=list(robot.JOINT_NAMES), position=robot.DEFAULT_JOINT_POS.tolist())
    imu = Imu()
    imu.orientation.w = 1.0

    def publish() -> bool:
        pub_imu.publish(imu)
        pub_js.publish(js)
        return len(got) >= 3

    assert ros_graph.spin_until(publish, 30.0), proc.log_text()
    p = got[-1].pose.pose.position
    assert (p.x, p.y) == (0.0, 0.0) and p.z == pytest.approx(robot.DEFAULT_ROOT_HEIGHT, abs=1e-6)
    assert got[-1].header.frame_id == "odom" and got[-1].child_frame_id == "pelvis"
    # a joint state with a NaN is dropped and logged; the node keeps publishing on good ones
    bad = JointState(name=list(robot.JOINT_NAMES), position=[float("nan")] * 29)

    def dropped() -> bool:
        pub_js.publish(bad)
        return "dropped (" in proc.log_text()

    assert ros_graph.spin_until(dropped, 30.0, step=0.2), proc.log_text()
    assert "not finite" in proc.log_text()
    n = len(got)
    assert ros_graph.spin_until(lambda: publish() and len(got) > n + 2, 30.0)
    assert np.isfinite(got[-1].pose.pose.position.z)
