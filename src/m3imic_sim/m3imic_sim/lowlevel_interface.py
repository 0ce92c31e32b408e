"""``interface:=lowlevel``: the sim node speaks the G1's own messages, as a real robot does.

Wired by :class:`m3imic_sim.sim_node.SimNode` in place of ``/joint_command`` in and
``/joint_states`` + ``/imu`` out: ``/lowcmd`` (``unitree_hg/LowCmd``) in, CRC-checked and applied
per motor (:func:`m3imic_sim.lowlevel.command_from_lowcmd`), ``/lowstate`` (``unitree_hg/LowState``)
out at every state publication (``state_rate`` in realtime, once per period in lockstep). Lockstep
advances one control period per valid LowCmd, so the bridge in front of it runs with
``command_rate:=0`` (one LowCmd per ``/joint_command``). Both streams travel as CDR bytes
(:data:`m3imic_core.g1_lowlevel.LOWCMD_CDR`): rclpy's message objects cost ~1 ms a LowState.
"""

from __future__ import annotations

import numpy as np
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from m3imic_core import g1_lowlevel as ll
from m3imic_core.pd import CommandError
from m3imic_sim.lowlevel import command_from_lowcmd, lowstate_record

# The robot's state stream: reliable keep-last so that readers of either reliability match it
# (Unitree's examples subscribe with the rclcpp default, reliable).
QOS_LOWSTATE = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
)


class LowLevelInterface:
    """/lowcmd in, /lowstate out, for a :class:`~m3imic_sim.sim_node.SimNode`."""

    def __init__(self, node, command_qos: QoSProfile) -> None:
        from unitree_hg.msg import LowCmd, LowState

        self.node = node
        self.pub = node.create_publisher(LowState, "/lowstate", QOS_LOWSTATE)
        node.create_subscription(LowCmd, "/lowcmd", self._on_lowcmd, command_qos, raw=True)
        self._rec = np.zeros((), dtype=ll.LOWSTATE_DTYPE)
        self._last: tuple[bytes, object] | None = None  # (bytes, command) of the last valid LowCmd

    def _on_lowcmd(self, data: bytes) -> None:
        n, sim = self.node, self.node.sim
        sim.commands_received += 1
        if self._last is not None and data == self._last[0]:
            # a bridge resends each command ~10 times (500 Hz over a 50 Hz policy): the same bytes
            # are the same, already checked command
            n.accept_command(self._last[1])
            return
        try:
            cmd = command_from_lowcmd(ll.LOWCMD_CDR.decode(data))
        except (CommandError, ValueError) as e:
            n.reject_command(str(e))
            return
        self._last = (bytes(data), cmd)
        n.accept_command(cmd)

    def publish(self) -> bytes:
        """Publish the sim's current state as /lowstate; return the serialized message (for repeats)."""
        lowstate_record(self.node.sim, self._rec)
        data = ll.LOWSTATE_CDR.encode(self._rec)
        self.pub.publish(data)
        return data
