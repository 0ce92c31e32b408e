"""CDR (the DDS wire format) of fixed-size ROS messages, straight from and to NumPy records.

rclpy turns a ``unitree_hg/LowState`` into 35 ``MotorState`` Python objects and their arrays on every
message: 1.1 ms to deserialize, 0.3 ms to fill, at the robot's 500 Hz most of a core in the bridge
alone, which on a small machine starved the policy node. A message made only of fixed-size fields
has a fixed CDR layout, so the bytes a raw subscription (``raw=True``) hands over are one gather away
from the packed record the CRC is computed on, and a record is one scatter away from bytes a
publisher sends as they are.

The layout follows the CDR rules (XCDR1, as Fast DDS and Cyclone DDS write for ROS 2): a 4-byte
encapsulation header, then every primitive aligned to its own size (at most 8) from the start of
the payload, with no alignment or padding of nested structs. :class:`CdrLayout` derives it from a
record's structured dtype, whose fields are in the message's order.
"""

from __future__ import annotations

import numpy as np

#: encapsulation header of little-endian plain CDR (what ROS 2 publishers on x86 and ARM write)
CDR_LE_HEADER = b"\x00\x01\x00\x00"
_HEADER = len(CDR_LE_HEADER)


def _leaves(dt: np.dtype, base: int, out: list[tuple[int, int]]) -> None:
    """(record byte offset, size) of every primitive in ``dt``, in field (wire) order."""
    if dt.fields is not None:
        for name in dt.names:
            sub, off = dt.fields[name][:2]
            _leaves(sub, base + off, out)
    elif dt.subdtype is not None:
        item, shape = dt.subdtype
        for i in range(int(np.prod(shape))):
            _leaves(item, base + i * item.itemsize, out)
    else:
        out.append((base, dt.itemsize))


class CdrLayout:
    """Where each byte of a record of ``dtype`` goes in the CDR payload of the same message.

    ``dtype`` must list the message's fields in order, every one of fixed size (no strings or
    unbounded sequences); its own offsets may be any (e.g. a C struct's packing)."""

    def __init__(self, dtype: np.dtype, name: str = "") -> None:
        self.dtype = np.dtype(dtype)
        self.name = name or str(self.dtype)
        leaves: list[tuple[int, int]] = []
        _leaves(self.dtype, 0, leaves)
        rec_idx, cdr_idx = [], []
        pos = 0
        for off, size in leaves:
            pos += -pos % min(size, 8)
            rec_idx.extend(range(off, off + size))
            cdr_idx.extend(range(pos, pos + size))
            pos += size
        self.payload_size = pos
        self.size = _HEADER + pos  # bytes on the wire
        self._rec_idx = np.asarray(rec_idx, dtype=np.intp)
        self._cdr_idx = np.asarray(cdr_idx, dtype=np.intp) + _HEADER

    def encode(self, rec: np.ndarray) -> bytes:
        """The serialized message (header included) of record ``rec``; padding bytes are zero."""
        src = np.asarray(rec, dtype=self.dtype).reshape(1).view(np.uint8)
        out = np.zeros(self.size, dtype=np.uint8)
        out[:_HEADER] = np.frombuffer(CDR_LE_HEADER, dtype=np.uint8)
        out[self._cdr_idx] = src[self._rec_idx]
        return out.tobytes()

    def decode(self, data: bytes | bytearray | memoryview) -> np.ndarray:
        """The record of a serialized message; raises ValueError naming what is wrong with it."""
        buf = np.frombuffer(data, dtype=np.uint8)
        if buf.size != self.size:
            raise ValueError(
                f"{self.name}: {buf.size} bytes on the wire, expected {self.size} (another message "
                "definition?)"
            )
        if bytes(buf[:_HEADER]) != CDR_LE_HEADER:
            raise ValueError(
                f"{self.name}: encapsulation header {bytes(buf[:_HEADER]).hex()} is not "
                f"little-endian CDR ({CDR_LE_HEADER.hex()})"
            )
        rec = np.zeros((), dtype=self.dtype)
        rec.reshape(1).view(np.uint8)[self._rec_idx] = buf[self._cdr_idx]
        return rec
