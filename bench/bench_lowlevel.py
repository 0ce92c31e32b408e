#!/usr/bin/env python3
"""Per-message cost of the G1's LowCmd / LowState in Python: rclpy message objects vs CDR bytes.

    source scripts/env.sh && python bench/bench_lowlevel.py

What the bridge and the sim do per message, both ways, in one run (ratios only mean anything side
by side): the object path is rclpy's (de)serializer plus the record <-> object copy the nodes used;
the bytes path is what they do now (a raw subscription's bytes -> record, record -> bytes a
publisher sends as they are, :mod:`m3imic_core.cdr`). At the robot's 500 Hz a message pair costs
the bridge ``500 x (LowState in + LowCmd out)`` of a core.
"""

from __future__ import annotations

import argparse
import timeit

import numpy as np


def per_call_us(fn, number: int) -> float:
    return min(timeit.repeat(fn, number=number, repeat=5)) / number * 1e6


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--number", type=int, default=500, help="calls per timing")
    a = ap.parse_args(argv)

    from rclpy.serialization import deserialize_message, serialize_message

    from m3imic_core import g1_lowlevel as ll
    from m3imic_core import pd
    from unitree_hg.msg import LowCmd, LowState, MotorCmd, MotorState

    cmd = ll.command_record(pd.JointCommand.hold(), ll.MotorMap.for_variant("g1_29dof"), 5)
    cmd_msg = LowCmd()
    cmd_msg.motor_cmd = [MotorCmd() for _ in range(ll.NUM_MOTORS)]
    state = np.zeros((), ll.LOWSTATE_DTYPE)
    state["motor_state"]["q"] = np.linspace(-1, 1, ll.NUM_MOTORS)
    state_msg = LowState()
    state_msg.motor_state = [MotorState() for _ in range(ll.NUM_MOTORS)]
    ll.lowstate_to_msg(state, state_msg)
    ll.lowcmd_to_msg(cmd, cmd_msg)
    state_bytes, cmd_bytes = serialize_message(state_msg), serialize_message(cmd_msg)

    def objects_state_in():
        ll.lowstate_from_msg(deserialize_message(state_bytes, LowState))

    def objects_cmd_out():
        ll.lowcmd_to_msg(cmd, cmd_msg)
        serialize_message(cmd_msg)

    def objects_state_out():
        ll.lowstate_to_msg(state, state_msg)
        serialize_message(state_msg)

    def objects_cmd_in():
        ll.lowcmd_from_msg(deserialize_message(cmd_bytes, LowCmd))

    rows = [
        ("bridge: LowState in", objects_state_in, lambda: ll.LOWSTATE_CDR.decode(state_bytes)),
        ("bridge: LowCmd out", objects_cmd_out, lambda: ll.LOWCMD_CDR.encode(cmd)),
        ("sim: LowState out", objects_state_out, lambda: ll.LOWSTATE_CDR.encode(state)),
        ("sim: LowCmd in", objects_cmd_in, lambda: ll.LOWCMD_CDR.decode(cmd_bytes)),
    ]
    print("| step | rclpy objects (us) | CDR bytes (us) | ratio |")
    print("|---|---|---|---|")
    total = [0.0, 0.0]
    for name, slow, fast in rows:
        s, f = per_call_us(slow, a.number), per_call_us(fast, a.number)
        total[0] += s
        total[1] += f
        print(f"| {name} | {s:.1f} | {f:.1f} | {s / f:.0f}x |")
    print(
        f"| all four, per 500 Hz period | {total[0]:.0f} ({total[0] / 2000:.0%} of a core) | "
        f"{total[1]:.0f} ({total[1] / 2000:.1%}) | {total[0] / total[1]:.0f}x |"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
