"""The QoS profiles of the controller package's nodes, chosen once so that every node that reads
or writes a stream agrees with the others (a best-effort reader of a reliable writer works, the
reverse does not)."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def profile(depth: int, best_effort: bool = False, latched: bool = False) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


#: sensor streams (/joint_states, /imu, odometry): the newest sample only, never wait
SENSOR = profile(1, best_effort=True)
#: references: reliable, but a queued old window is worse than none
LATEST_RELIABLE = profile(1)
#: commands: the writer keeps the last few, so that a slower extra reader (a logger, rosbag, the
#: bringup monitor) is not robbed of one the next replaced; each reader picks its own depth
COMMAND = profile(10)
#: E-stop: one asserted before a node started still applies
LATCHED = profile(1, latched=True)
STATUS = profile(10)
