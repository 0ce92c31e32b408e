"""The sim node's subscriptions for the video's reference ghost (see :mod:`m3imic_sim.reference_ghost`).

Kept out of ``sim_node.py``: the node calls :func:`attach` once when it
records a video with ``video_reference`` on. It listens to the reference
topics the policy listens to (frame 0 of each window) and to
``/policy/status`` (state and modality for the caption). A reference that
cannot pose the ghost is dropped, counted and logged (throttled); the
simulation never depends on any of this.
"""

from __future__ import annotations

from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from m3imic_core.kinematic_pose import PoseError
from m3imic_msgs.msg import EndEffectorReference, HumanPoseReference, PolicyStatus, RobotReference
from m3imic_ros.references import (
    ReferenceRejected,
    first_ee_frame,
    first_human_frame,
    first_robot_frame,
)
from m3imic_sim.reference_ghost import ReferenceGhost, clip_time_of

# as the reference publishers (reliable, keep last 1): only the newest frame is drawn
_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)


def attach(node: Node, ghost: ReferenceGhost) -> None:
    """Subscribe ``node`` to the reference topics and ``/policy/status``, feeding ``ghost``."""
    log = node.get_logger()

    def drop(topic: str, why: str) -> None:
        ghost.rejected += 1
        log.warning(
            f"video ghost: dropped a {topic} message ({why}); {ghost.rejected} dropped so far",
            throttle_duration_sec=5.0,
        )

    def on_robot(msg: RobotReference) -> None:
        try:
            ghost.set_robot_reference(*first_robot_frame(msg), clip_time_of(msg.frame_index))
        except (PoseError, ReferenceRejected) as e:
            drop("/reference/robot", str(e))

    def on_ee(msg: EndEffectorReference) -> None:
        try:
            ghost.set_ee_reference(*first_ee_frame(msg), clip_time_of(msg.frame_index))
        except (PoseError, ReferenceRejected) as e:
            drop("/reference/ee", str(e))

    def on_human(msg: HumanPoseReference) -> None:
        try:
            ghost.set_human_reference(*first_human_frame(msg), clip_time_of(msg.frame_index))
        except (ReferenceRejected, PoseError) as e:
            drop("/reference/human", str(e))

    def on_status(msg: PolicyStatus) -> None:
        ghost.set_policy_status(msg.state, msg.modality)

    node.create_subscription(RobotReference, "/reference/robot", on_robot, _QOS)
    node.create_subscription(EndEffectorReference, "/reference/ee", on_ee, _QOS)
    node.create_subscription(HumanPoseReference, "/reference/human", on_human, _QOS)
    node.create_subscription(PolicyStatus, "/policy/status", on_status, 10)
