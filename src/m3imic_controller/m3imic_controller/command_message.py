"""The one ``JointCommand`` message the policy node publishes, refilled in place every tick."""

from __future__ import annotations

import numpy as np

from m3imic_msgs.msg import JointCommand
from m3imic_ros.convert import set_time


class CommandMessage:
    """The one ``JointCommand`` message the node publishes, refilled in place every tick.

    Its float64 fields are ``array.array`` objects (what the generated message stores anyway)
    with NumPy views onto them: a command goes in by five 29-value copies instead of five
    ``tolist()`` conversions and a fresh message with a fresh name list per tick. Reusing it is
    safe because ``publish`` serialises synchronously; a view keeps its array from being resized.
    """

    FIELDS = ("position", "velocity", "effort", "kp", "kd")

    def __init__(self, joint_names) -> None:
        zeros = [0.0] * len(joint_names)
        self.msg = JointCommand(joint_names=list(joint_names), **{f: zeros for f in self.FIELDS})
        self._views = tuple(
            np.frombuffer(getattr(self.msg, f), dtype=np.float64) for f in self.FIELDS
        )

    def fill(self, cmd, now: float, mode: str) -> JointCommand:
        self.msg.mode = mode
        set_time(self.msg.header.stamp, now)
        for view, f in zip(self._views, self.FIELDS):
            view[:] = getattr(cmd, f)
        return self.msg
