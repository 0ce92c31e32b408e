"""The nodes' byte-level LowCmd / LowState against rclpy's own serializer (needs the built
unitree_hg messages): what the bridge and the sim send is what a Unitree subscriber decodes, and
what they decode is what a Unitree publisher sent."""

import numpy as np
import pytest

pytest.importorskip("unitree_hg.msg", reason="unitree_hg not built/sourced")
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from m3imic_core import g1_lowlevel as ll  # noqa: E402
from unitree_hg.msg import LowCmd, LowState, MotorCmd, MotorState  # noqa: E402

CASES = [
    (ll.LOWCMD_CDR, LowCmd, MotorCmd, "motor_cmd", ll.lowcmd_to_msg, ll.lowcmd_from_msg),
    (
        ll.LOWSTATE_CDR,
        LowState,
        MotorState,
        "motor_state",
        ll.lowstate_to_msg,
        ll.lowstate_from_msg,
    ),
]


def random_record(dtype, seed):
    """Every field random, floats finite (a float32 NaN's payload need not survive Python floats)."""
    rng = np.random.default_rng(seed)
    rec = np.frombuffer(rng.bytes(dtype.itemsize), dtype=dtype).reshape(()).copy()
    for path in _float_fields(dtype):
        sub = rec
        for p in path[:-1]:
            sub = sub[p]
        sub[path[-1]] = rng.uniform(-100, 100, np.shape(sub[path[-1]]))
    return rec


def _float_fields(dt, path=()):
    for name in dt.names:
        sub = dt.fields[name][0]
        base = sub.subdtype[0] if sub.subdtype else sub
        if base.names:
            yield from _float_fields(base, path + (name,))
        elif base.kind == "f":
            yield path + (name,)


def empty(Msg, Motor, field):
    msg = Msg()
    setattr(msg, field, [Motor() for _ in range(ll.NUM_MOTORS)])
    return msg


@pytest.mark.parametrize(
    "lay, Msg, Motor, field, to_msg, from_msg", CASES, ids=["LowCmd", "LowState"]
)
@pytest.mark.parametrize("seed", [0, 1])
def test_bytes_we_send_deserialize_to_the_record(lay, Msg, Motor, field, to_msg, from_msg, seed):
    rec = random_record(lay.dtype, seed)
    msg = deserialize_message(lay.encode(rec), Msg)
    assert ll.packed(from_msg(msg)) == ll.packed(rec)


@pytest.mark.parametrize(
    "lay, Msg, Motor, field, to_msg, from_msg", CASES, ids=["LowCmd", "LowState"]
)
@pytest.mark.parametrize("seed", [0, 1])
def test_bytes_rclpy_serializes_decode_to_the_message(
    lay, Msg, Motor, field, to_msg, from_msg, seed
):
    msg = empty(Msg, Motor, field)
    to_msg(random_record(lay.dtype, seed), msg)
    data = serialize_message(msg)
    assert len(data) == lay.size
    assert ll.packed(lay.decode(data)) == ll.packed(from_msg(msg))


def test_a_sealed_command_keeps_its_crc_through_the_wire():
    from m3imic_core import pd

    rec = ll.command_record(pd.JointCommand.hold(), ll.MotorMap.for_variant("g1_29dof"), 5)
    back = ll.lowcmd_from_msg(deserialize_message(ll.LOWCMD_CDR.encode(rec), LowCmd))
    assert ll.crc_ok(back) and int(back["crc"]) == int(rec["crc"])
