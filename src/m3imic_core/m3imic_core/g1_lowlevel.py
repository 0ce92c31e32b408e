"""The G1's own low-level interface (``unitree_hg`` LowCmd / LowState) as packed structs, its CRC32,
and the joint-to-motor map — what the hardware bridge and the sim's ``lowlevel`` interface agree on.

Messages are handled as NumPy structured records laid out byte for byte like the C structs the robot
checksums (little-endian, 4-byte aligned: ``LowCmd`` 1004 bytes, ``LowState`` 2092 bytes; the
layouts and where they were checked are in ``src/unitree_hg/README.md``). Converting a ROS message
to a record and back is duck-typed (anything with the message's attributes), so the tests need no
ROS.

The CRC is Unitree's ``crc32_core``: over the struct as 32-bit little-endian words, without the
final ``crc`` word, each word fed most significant bit first into a CRC-32 with polynomial
0x04C11DB7, initial value 0xFFFFFFFF, no reflection and no final XOR. That is CRC-32/MPEG-2 of the
words' big-endian bytes, which :func:`crc32_mpeg2` computes with :func:`zlib.crc32` (the reflected
CRC-32) on bit-reversed bytes: C speed, no per-bit Python loop.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from m3imic_core import pd, robot
from m3imic_core.cdr import CdrLayout

NUM_MOTORS = 35  # motor slots in unitree_hg LowCmd / LowState
MODE_PR = 0  # LowCmd.mode_pr: ankles and waist commanded as pitch / roll joints (AB = 1: motors)
MOTOR_ENABLE = 1  # MotorCmd.mode
MOTOR_DISABLE = 0

MOTOR_CMD_DTYPE = np.dtype(
    {
        "names": ["mode", "q", "dq", "tau", "kp", "kd", "reserve"],
        "formats": ["u1", "<f4", "<f4", "<f4", "<f4", "<f4", "<u4"],
        "offsets": [0, 4, 8, 12, 16, 20, 24],
        "itemsize": 28,
    }
)
LOWCMD_DTYPE = np.dtype(
    {
        "names": ["mode_pr", "mode_machine", "motor_cmd", "reserve", "crc"],
        "formats": ["u1", "u1", (MOTOR_CMD_DTYPE, NUM_MOTORS), ("<u4", 4), "<u4"],
        "offsets": [0, 1, 4, 984, 1000],
        "itemsize": 1004,
    }
)
IMU_STATE_DTYPE = np.dtype(
    {
        "names": ["quaternion", "gyroscope", "accelerometer", "rpy", "temperature"],
        "formats": [("<f4", 4), ("<f4", 3), ("<f4", 3), ("<f4", 3), "<i2"],
        "offsets": [0, 16, 28, 40, 52],
        "itemsize": 56,
    }
)
MOTOR_STATE_DTYPE = np.dtype(
    {
        "names": [
            "mode",
            "q",
            "dq",
            "ddq",
            "tau_est",
            "temperature",
            "vol",
            "sensor",
            "motorstate",
            "reserve",
        ],
        "formats": [
            "u1",
            "<f4",
            "<f4",
            "<f4",
            "<f4",
            ("<i2", 2),
            "<f4",
            ("<u4", 2),
            "<u4",
            ("<u4", 4),
        ],
        "offsets": [0, 4, 8, 12, 16, 20, 24, 28, 36, 40],
        "itemsize": 56,
    }
)
LOWSTATE_DTYPE = np.dtype(
    {
        "names": [
            "version",
            "mode_pr",
            "mode_machine",
            "tick",
            "imu_state",
            "motor_state",
            "wireless_remote",
            "reserve",
            "crc",
        ],
        "formats": [
            ("<u4", 2),
            "u1",
            "u1",
            "<u4",
            IMU_STATE_DTYPE,
            (MOTOR_STATE_DTYPE, NUM_MOTORS),
            ("u1", 40),
            ("<u4", 4),
            "<u4",
        ],
        "offsets": [0, 8, 9, 12, 16, 72, 2032, 2072, 2088],
        "itemsize": 2092,
    }
)

#: the messages' wire layouts: the nodes subscribe and publish them as bytes (see m3imic_core.cdr)
LOWCMD_CDR = CdrLayout(LOWCMD_DTYPE, "unitree_hg/LowCmd")
LOWSTATE_CDR = CdrLayout(LOWSTATE_DTYPE, "unitree_hg/LowState")

# ----------------------------------------------------------------------------------------- CRC ---
_BITREV8 = np.array([int(f"{i:08b}"[::-1], 2) for i in range(256)], dtype=np.uint8)


def _bitrev32(x: int) -> int:
    return int(f"{x & 0xFFFFFFFF:032b}"[::-1], 2)


def crc32_mpeg2(data: bytes | np.ndarray) -> int:
    """CRC-32/MPEG-2 (poly 0x04C11DB7, init 0xFFFFFFFF, MSB first, no final XOR) of ``data``.

    Reflecting every input byte turns it into the reflected CRC-32 that :func:`zlib.crc32` computes
    (the same polynomial reversed, init 0xFFFFFFFF, final XOR 0xFFFFFFFF); undoing the final XOR and
    reflecting the register back gives the MSB-first result.
    """
    b = np.frombuffer(bytes(data), dtype=np.uint8) if not isinstance(data, np.ndarray) else data
    return _bitrev32(zlib.crc32(_BITREV8[b.view(np.uint8).ravel()].tobytes()) ^ 0xFFFFFFFF)


def crc32_words(words: np.ndarray) -> int:
    """Unitree's ``crc32_core`` over 32-bit ``words`` (each word MSB first)."""
    return crc32_mpeg2(np.asarray(words, dtype=np.uint32).astype(">u4").view(np.uint8))


def packed(rec: np.ndarray) -> bytes:
    """The record's bytes with zero padding (as the zero-initialised C struct and the SDK's
    ``struct.pack`` have them; a NumPy copy of a record does not keep its padding bytes)."""
    canon = np.zeros((), dtype=rec.dtype)
    canon[...] = rec
    return canon.tobytes()


def struct_crc(rec: np.ndarray) -> int:
    """CRC of a packed LowCmd / LowState record: its little-endian words without the last (``crc``)."""
    return crc32_words(np.frombuffer(packed(rec), dtype="<u4")[:-1])


def seal(rec: np.ndarray) -> np.ndarray:
    """Write the record's CRC into its ``crc`` field; return it."""
    rec["crc"] = struct_crc(rec)
    return rec


def crc_ok(rec: np.ndarray) -> bool:
    return int(rec["crc"]) == struct_crc(rec)


# ----------------------------------------------------------------------------- joint <-> motor ---
_ABSENT_23DOF = (
    "waist_roll_joint",
    "waist_pitch_joint",
    "left_wrist_pitch_joint",
    "left_wrist_yaw_joint",
    "right_wrist_pitch_joint",
    "right_wrist_yaw_joint",
)
#: the joints each G1 variant has; motor index = position in ``robot.JOINT_NAMES`` (the SDK order:
#: the 23-DoF G1 keeps the 29-DoF motor indices and leaves 13, 14, 20, 21, 27, 28 unused)
VARIANTS: dict[str, tuple[str, ...]] = {
    "g1_29dof": tuple(robot.JOINT_NAMES),
    "g1_23dof": tuple(j for j in robot.JOINT_NAMES if j not in _ABSENT_23DOF),
}


@dataclass(frozen=True)
class MotorMap:
    """Which G1 joints a robot variant has and the motor slot of each (by name, never by position)."""

    variant: str
    joint_names: tuple[str, ...]  # present joints, robot.JOINT_NAMES order
    joint_index: np.ndarray  # index of each present joint in robot.JOINT_NAMES
    motor_index: np.ndarray  # its motor slot in LowCmd / LowState (0..34)

    @classmethod
    def for_variant(cls, variant: str) -> MotorMap:
        if variant not in VARIANTS:
            raise ValueError(f"unknown robot variant {variant!r}: choose one of {list(VARIANTS)}")
        names = VARIANTS[variant]
        idx = robot.joint_index(names)
        # the motor slot of a joint is its index in the SDK order, which robot.JOINT_NAMES is
        return cls(variant, names, idx, idx.copy())

    @property
    def present(self) -> np.ndarray:
        """(29,) bool: which of robot.JOINT_NAMES this variant has."""
        m = np.zeros(robot.NUM_JOINTS, dtype=bool)
        m[self.joint_index] = True
        return m


def command_record(
    cmd: pd.JointCommand, motor_map: MotorMap, mode_machine: int, mode_pr: int = MODE_PR
) -> np.ndarray:
    """A sealed LowCmd record for ``cmd`` (robot.JOINT_NAMES order): present motors enabled with the
    command's q, dq, tau, kp, kd; every other slot disabled with zeros."""
    rec = np.zeros((), dtype=LOWCMD_DTYPE)
    rec["mode_pr"] = mode_pr
    rec["mode_machine"] = mode_machine
    m = rec["motor_cmd"]
    j, k = motor_map.joint_index, motor_map.motor_index
    m["mode"][k] = MOTOR_ENABLE
    m["q"][k] = cmd.position[j]
    m["dq"][k] = cmd.velocity[j]
    m["tau"][k] = cmd.effort[j]
    m["kp"][k] = cmd.kp[j]
    m["kd"][k] = cmd.kd[j]
    return seal(rec)


# ------------------------------------------------------------ ROS message <-> record (duck-typed) ---
# The nodes use the wire layouts above; these serve code that holds message objects (a test's
# subscriber, a bag reader) and check the layouts against rclpy's own serializer.
_MOTOR_CMD_FIELDS = ("mode", "q", "dq", "tau", "kp", "kd", "reserve")
_MOTOR_STATE_SCALARS = ("mode", "q", "dq", "ddq", "tau_est", "vol", "motorstate")
_MOTOR_STATE_ARRAYS = ("temperature", "sensor", "reserve")
_IMU_FIELDS = ("quaternion", "gyroscope", "accelerometer", "rpy")


def lowcmd_from_msg(msg) -> np.ndarray:
    """LowCmd message -> record (raises ValueError naming a field of the wrong size)."""
    if len(msg.motor_cmd) != NUM_MOTORS:
        raise ValueError(f"motor_cmd has {len(msg.motor_cmd)} entries, expected {NUM_MOTORS}")
    rec = np.zeros((), dtype=LOWCMD_DTYPE)
    rec["mode_pr"], rec["mode_machine"] = msg.mode_pr, msg.mode_machine
    m = rec["motor_cmd"]
    for f in _MOTOR_CMD_FIELDS:
        m[f] = [getattr(c, f) for c in msg.motor_cmd]
    rec["reserve"] = np.asarray(msg.reserve, dtype=np.uint32)
    rec["crc"] = msg.crc
    return rec


def lowcmd_to_msg(rec: np.ndarray, msg) -> None:
    """Write a record into a LowCmd message (35 ``motor_cmd`` entries already there)."""
    msg.mode_pr, msg.mode_machine = int(rec["mode_pr"]), int(rec["mode_machine"])
    m = rec["motor_cmd"]
    cols = {f: m[f].tolist() for f in _MOTOR_CMD_FIELDS}
    for i, c in enumerate(msg.motor_cmd):
        for f in _MOTOR_CMD_FIELDS:
            setattr(c, f, cols[f][i])
    msg.reserve = rec["reserve"].copy()
    msg.crc = int(rec["crc"])


def lowstate_from_msg(msg) -> np.ndarray:
    """LowState message -> record."""
    if len(msg.motor_state) != NUM_MOTORS:
        raise ValueError(f"motor_state has {len(msg.motor_state)} entries, expected {NUM_MOTORS}")
    rec = np.zeros((), dtype=LOWSTATE_DTYPE)
    rec["version"] = np.asarray(msg.version, dtype=np.uint32)
    rec["mode_pr"], rec["mode_machine"], rec["tick"] = msg.mode_pr, msg.mode_machine, msg.tick
    imu = rec["imu_state"]
    for f in _IMU_FIELDS:
        imu[f] = np.asarray(getattr(msg.imu_state, f), dtype=np.float32)
    imu["temperature"] = msg.imu_state.temperature
    m = rec["motor_state"]
    for f in _MOTOR_STATE_SCALARS:
        m[f] = [getattr(s, f) for s in msg.motor_state]
    for f in _MOTOR_STATE_ARRAYS:
        m[f] = np.array([np.asarray(getattr(s, f)) for s in msg.motor_state])
    rec["wireless_remote"] = np.asarray(msg.wireless_remote, dtype=np.uint8)
    rec["reserve"] = np.asarray(msg.reserve, dtype=np.uint32)
    rec["crc"] = msg.crc
    return rec


def lowstate_to_msg(rec: np.ndarray, msg) -> None:
    """Write a record into a LowState message (35 ``motor_state`` entries already there)."""
    msg.version = rec["version"].copy()
    msg.mode_pr, msg.mode_machine, msg.tick = (
        int(rec["mode_pr"]),
        int(rec["mode_machine"]),
        int(rec["tick"]),
    )
    imu = rec["imu_state"]
    for f in _IMU_FIELDS:
        setattr(msg.imu_state, f, imu[f].copy())
    msg.imu_state.temperature = int(imu["temperature"])
    m = rec["motor_state"]
    scal = {f: m[f].tolist() for f in _MOTOR_STATE_SCALARS}
    for i, s in enumerate(msg.motor_state):
        for f in _MOTOR_STATE_SCALARS:
            setattr(s, f, scal[f][i])
        for f in _MOTOR_STATE_ARRAYS:
            setattr(s, f, m[f][i].copy())
    msg.wireless_remote = rec["wireless_remote"].copy()
    msg.reserve = rec["reserve"].copy()
    msg.crc = int(rec["crc"])
