"""CDR layouts of fixed-size messages, derived from a record dtype, without ROS.

The rules (XCDR1 as ROS 2's DDS implementations write it): 4-byte header ``00 01 00 00``, every
primitive aligned to its size from the payload start, nested structs unpadded. The unitree_hg
layouts are also checked against rclpy's own serializer in ``m3imic_bridge/test/test_cdr_wire.py``.
"""

import numpy as np
import pytest

from m3imic_core import g1_lowlevel as ll
from m3imic_core.cdr import CDR_LE_HEADER, CdrLayout

INNER = np.dtype([("flag", "u1"), ("value", "<f8")])
OUTER = np.dtype([("a", "u1"), ("inner", INNER), ("b", "u1"), ("c", "<u2", (3,))])


def test_each_primitive_is_aligned_to_its_size_from_the_payload_start():
    rec = np.zeros((), OUTER)
    rec["a"], rec["inner"]["flag"], rec["inner"]["value"], rec["b"] = 1, 2, 1.5, 3
    rec["c"] = [0x0405, 0x0607, 0x0809]
    data = CdrLayout(OUTER).encode(rec)
    payload = data[4:]
    # a@0, flag@1 (a nested struct is not aligned), value@8, b@16, c@18..23
    assert data[:4] == CDR_LE_HEADER and len(payload) == 24
    assert payload[0] == 1 and payload[1] == 2 and payload[16] == 3
    assert np.frombuffer(payload[8:16], "<f8")[0] == 1.5
    assert payload[18:24] == bytes([5, 4, 7, 6, 9, 8])
    assert payload[2:8] == bytes(6) and payload[17] == 0  # padding is zero


def test_lowcmd_layout_differs_from_the_packed_struct_where_cdr_does_not_pad_structs():
    """The CRC's packed struct puts motor 0's mode at byte 4; CDR puts it at payload byte 2 (right
    after mode_machine) and motor 1's at 28, as rclpy writes it."""
    lay = ll.LOWCMD_CDR
    assert lay.size == 1004 and lay.payload_size == 1000
    rec = np.zeros((), ll.LOWCMD_DTYPE)
    rec["motor_cmd"]["mode"][:2] = [0xCC, 0xDD]
    rec["crc"] = 0x11223344
    data = lay.encode(rec)
    assert data[4 + 2] == 0xCC and data[4 + 28] == 0xDD and data[-4:] == bytes.fromhex("44332211")


@pytest.mark.parametrize("lay", [ll.LOWCMD_CDR, ll.LOWSTATE_CDR], ids=lambda x: x.name)
def test_decode_inverts_encode_for_every_value_byte(lay):
    rng = np.random.default_rng(0)
    raw = np.frombuffer(rng.bytes(lay.dtype.itemsize), dtype=lay.dtype).reshape(()).copy()
    back = lay.decode(lay.encode(raw))
    assert ll.packed(back) == ll.packed(raw)  # every field's bytes, struct padding aside


def test_a_message_of_the_wrong_size_or_byte_order_is_refused_by_name():
    lay = ll.LOWSTATE_CDR
    good = lay.encode(np.zeros((), lay.dtype))
    with pytest.raises(
        ValueError, match=r"unitree_hg/LowState: 1004 bytes on the wire, expected 2092"
    ):
        lay.decode(ll.LOWCMD_CDR.encode(np.zeros((), ll.LOWCMD_DTYPE)))
    with pytest.raises(ValueError, match="header 00000000 is not little-endian CDR"):
        lay.decode(b"\x00\x00\x00\x00" + good[4:])
