"""leg_odometry_node: the pelvis's odometry from /joint_states and /imu (``leg_odometry``).

    ros2 run m3imic_controller leg_odometry_node
    ros2 run m3imic_controller policy_node --ros-args -p odometry_topic:=/odom

For a policy trained with the anchor position error on a robot that reports no position of its
own (a G1 in low-level mode). Each /joint_states with a valid /imu before it moves the estimate
on and publishes it; a malformed message is dropped, counted and logged (throttled).
"""

from __future__ import annotations

import sys

from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState

from m3imic_controller import qos
from m3imic_controller.leg_odometry import LegOdometry
from m3imic_controller.state_inputs import InputRejected, JointStateMapper, parse_imu
from m3imic_ros.node_main import run_node


class LegOdometryNode(Node):
    def __init__(self) -> None:
        super().__init__("leg_odometry_node")
        self.frame_id = str(self.declare_parameter("frame_id", "odom").value)
        self.child_frame_id = str(self.declare_parameter("child_frame_id", "pelvis").value)
        self.odometry = LegOdometry()
        self._mapper = JointStateMapper()
        self._quat = None  # the newest valid IMU orientation, wxyz
        self.dropped = 0
        self.pub = self.create_publisher(Odometry, "/odom", qos.SENSOR)
        self.create_subscription(Imu, "/imu", self.on_imu, qos.SENSOR)
        self.create_subscription(JointState, "/joint_states", self.on_joint_state, qos.SENSOR)
        self._msg = Odometry()
        self._msg.header.frame_id, self._msg.child_frame_id = self.frame_id, self.child_frame_id

    def _drop(self, why: str) -> None:
        self.dropped += 1
        self.get_logger().warn(f"dropped ({self.dropped}): {why}", throttle_duration_sec=1.0)

    def on_imu(self, msg: Imu) -> None:
        o, w = msg.orientation, msg.angular_velocity
        try:
            self._quat, _ = parse_imu((o.x, o.y, o.z, o.w), (w.x, w.y, w.z))
        except InputRejected as e:
            self._drop(str(e))

    def on_joint_state(self, msg: JointState) -> None:
        if self._quat is None:
            return
        try:
            q, _ = self._mapper.map(msg.name, msg.position, msg.velocity)
        except InputRejected as e:
            self._drop(str(e))
            return
        x, y, z = self.odometry.update(q, self._quat)
        m = self._msg
        m.header.stamp = msg.header.stamp
        p, o = m.pose.pose.position, m.pose.pose.orientation
        p.x, p.y, p.z = float(x), float(y), float(z)
        o.w, o.x, o.y, o.z = (float(v) for v in self._quat)
        self.pub.publish(m)


def main(args: list[str] | None = None) -> int:
    return run_node(LegOdometryNode, "leg_odometry_node", args=args)


if __name__ == "__main__":
    sys.exit(main())
