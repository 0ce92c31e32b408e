"""``bag_record``: every topic of the graph into a rosbag2 folder with MCAP storage (``--record``).

    install/m3imic_bringup/lib/m3imic_bringup/bag_record --ros-args -p path:=outputs/run_bag

What ``ros2 bag record -a -s mcap`` does, for the pip-wheel install that has
no rosbag2: it looks at the graph every ``discovery_period`` s, subscribes to
each new topic (hidden ``/_…`` topics aside) with the QoS its publishers
offer (reliable only if all of them are, transient-local likewise — as
rosbag2 adapts), takes the messages as raw CDR bytes (no decoding, so the
recorder costs the stack little) and appends them with their receive time
(wall clock, as rosbag2). SIGINT/SIGTERM close the bag cleanly. A topic whose
type is not known to the type store (:mod:`m3imic_bringup.bag`) is logged
once and skipped. Run it in its own process: a busy recorder never holds up
the control loop (its subscriptions keep 1000 messages per topic).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from m3imic_core.parameters import unknown_parameters_error
from m3imic_ros.message_fields import message_type
from m3imic_ros.node_main import run_node

from .bag import BagError, BagWriter, typestore

PARAMETERS = {
    "path": ("", "the bag folder to create (rosbag2, MCAP storage); must not exist"),
    "discovery_period": (0.5, "look for new topics this often [s, wall clock]"),
}


def qos_for(publisher_qos: list) -> QoSProfile:
    """Reliable / transient-local only where every publisher offers it (what rosbag2 does)."""
    reliable = bool(publisher_qos) and all(
        q.reliability == ReliabilityPolicy.RELIABLE for q in publisher_qos
    )
    latched = bool(publisher_qos) and all(
        q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in publisher_qos
    )
    return QoSProfile(
        depth=1000,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


class BagRecorder(Node):
    def __init__(self) -> None:
        super().__init__("bag_record")
        values = {
            n: self.declare_parameter(n, d, descriptor=None).value
            for n, (d, _) in PARAMETERS.items()
        }
        unknown = unknown_parameters_error(getattr(self, "_parameter_overrides", {}) or {}, values)
        if unknown:
            raise BagError(unknown)
        if not values["path"]:
            raise BagError("parameter 'path' is required (the bag folder to create)")
        if not 0.05 <= values["discovery_period"] <= 60.0:
            raise BagError(f"discovery_period={values['discovery_period']} is outside [0.05, 60] s")
        self.bag = BagWriter(Path(values["path"]), typestore())
        self._subs: dict[str, object] = {}
        self._skipped: set[str] = set()
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(values["discovery_period"], self.discover, clock=wall)
        self.discover()
        self.get_logger().info(f"recording every topic to {self.bag.path} (MCAP)")

    def discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or topic in self._skipped or topic.startswith("/_"):
                continue
            if len(types) != 1 or not self.bag.add_topic(topic, types[0]):
                self._skipped.add(topic)
                self.get_logger().warning(
                    f"not recording {topic}: type {types} unknown or ambiguous"
                )
                continue
            qos = qos_for([i.qos_profile for i in self.get_publishers_info_by_topic(topic)])
            self._subs[topic] = self.create_subscription(
                message_type(types[0]),
                topic,
                lambda raw, t=topic: self.bag.write(t, time.time_ns(), raw),
                qos,
                raw=True,
            )

    def close(self) -> None:
        self.bag.close()
        total = sum(self.bag.counts.values())
        self.get_logger().info(
            f"bag written: {self.bag.path} ({total} messages on {len(self.bag.counts)} topics)"
        )


def main(args: list[str] | None = None) -> int:
    # after the stop request, 0.5 s more: what already arrived is written before the bag closes
    return run_node(BagRecorder, "bag_record", refused=(BagError,), args=args, drain_s=0.5)


if __name__ == "__main__":
    sys.exit(main())
