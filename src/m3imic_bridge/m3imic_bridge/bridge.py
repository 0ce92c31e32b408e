"""The G1 bridge without ROS: joint commands in, sealed LowCmd records out, LowState records in,
named joint and IMU readings out — and the safety that sits below the policy.

:class:`Bridge` is a state machine driven by explicit times (``now``, seconds of whatever clock the
node uses), so unit tests run its watchdog without waiting:

==========  ==================================================================  =============
mode        when                                                                sends
==========  ==================================================================  =============
WAIT_STATE  no valid LowState received yet                                      nothing
DISABLED    state received; the operator has not enabled the bridge            nothing
DAMPING     enabled, and no valid command yet / the watchdog fired / disabled  damping
            again / the state stream went stale
ACTIVE      enabled and a valid /joint_command younger than command_timeout     that command
FAULT       a cut-out tripped (joint past its hard limit + margin, motor too    damping
            hot); latched until the operator enables again with the cause gone
==========  ==================================================================  =============

Damping is kp = 0 with the nominal kd (the sim's damping, ``pd.JointCommand.damping``). Commands go
through the same check as the sim's (:func:`m3imic_core.command_check.to_joint_command`); whatever
leaves :meth:`Bridge.output` is checked again, so no non-finite or out-of-limit target is ever sent.
Bad inputs are dropped and counted; the reason is kept for the node to log (throttled).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from m3imic_core import g1_lowlevel as ll
from m3imic_core import pd, robot
from m3imic_core.command_check import to_joint_command
from m3imic_core.pd import CommandError

from .config import BridgeConfig


class Mode(str, enum.Enum):
    WAIT_STATE = "WAIT_STATE"
    DISABLED = "DISABLED"
    DAMPING = "DAMPING"
    ACTIVE = "ACTIVE"
    FAULT = "FAULT"


#: a quaternion whose norm is outside this band is not an orientation
_QUAT_NORM = (0.9, 1.1)


@dataclass
class Reading:
    """One valid LowState, as the stack names it (present joints only, robot.JOINT_NAMES order)."""

    joint_names: tuple[str, ...]
    q: np.ndarray  # rad
    dq: np.ndarray  # rad/s
    tau: np.ndarray  # N m (tau_est)
    temperature: np.ndarray  # deg C, hotter of the motor's two sensors
    quat_wxyz: np.ndarray
    gyro: np.ndarray  # rad/s, IMU frame
    accel: np.ndarray  # m/s^2, IMU frame
    tick: int  # ms, the robot's counter
    mode_machine: int


class Bridge:
    """See the module docstring."""

    def __init__(self, cfg: BridgeConfig | None = None) -> None:
        self.cfg = (cfg or BridgeConfig()).validate()
        self.map = ll.MotorMap.for_variant(self.cfg.robot_variant)
        self.damping = pd.JointCommand.damping(robot.DAMPING_KD * self.cfg.damping_kd_scale)
        self.mode = Mode.WAIT_STATE
        self.command: pd.JointCommand | None = None
        # (command, mode_machine, sealed record): what output() resends until either changes
        self._sealed: tuple[pd.JointCommand, int, np.ndarray] | None = None
        self._cmd_time = -np.inf
        self._state_time = -np.inf
        self.reading: Reading | None = None
        self.fault = ""  # why the last cut-out tripped
        self.events: list[str] = []
        self.states = self.states_dropped = 0
        self.commands = self.commands_dropped = 0
        self.sent = 0
        self.last_drop = ""
        lo, hi = robot.JOINT_LIMITS[self.map.joint_index].T
        self._q_lo, self._q_hi = lo - self.cfg.limit_margin, hi + self.cfg.limit_margin

    # ------------------------------------------------------------------ inputs
    def on_state(self, rec: np.ndarray, now: float) -> Reading | None:
        """A LowState record: the reading to publish, or None (dropped: ``last_drop`` says why)."""
        self.states += 1
        try:
            r = self._parse_state(rec)
        except ValueError as e:
            self.states_dropped += 1
            self.last_drop = f"/lowstate dropped: {e}"
            return None
        self.reading, self._state_time = r, now
        if self.mode is Mode.WAIT_STATE:
            self._to(Mode.DISABLED, "robot state received; waiting for the operator's enable")
        cause = self._cutout(r)
        if cause and self.mode is not Mode.FAULT:
            self.fault = cause
            self._to(Mode.FAULT, f"cut-out: {cause}")
        return r

    def _parse_state(self, rec: np.ndarray) -> Reading:
        if self.cfg.check_state_crc and not ll.crc_ok(rec):
            raise ValueError(
                f"crc 0x{int(rec['crc']):08x} does not match its contents (0x{ll.struct_crc(rec):08x})"
            )
        m = rec["motor_state"][self.map.motor_index]
        q, dq, tau = (m[f].astype(np.float64) for f in ("q", "dq", "tau_est"))
        imu = rec["imu_state"]
        quat = imu["quaternion"].astype(np.float64)
        gyro, accel = imu["gyroscope"].astype(np.float64), imu["accelerometer"].astype(np.float64)
        for name, a in (("q", q), ("dq", dq), ("tau_est", tau)):
            bad = np.flatnonzero(~np.isfinite(a))
            if bad.size:
                raise ValueError(f"motor {name} is not finite for {self.map.joint_names[bad[0]]}")
        for name, a in (("quaternion", quat), ("gyroscope", gyro), ("accelerometer", accel)):
            if not np.all(np.isfinite(a)):
                raise ValueError(f"imu {name} is not finite: {a.tolist()}")
        n = float(np.linalg.norm(quat))
        if not _QUAT_NORM[0] < n < _QUAT_NORM[1]:
            raise ValueError(f"imu quaternion {quat.tolist()} is not a unit quaternion")
        temp = m["temperature"].max(axis=1).astype(np.float64)
        return Reading(
            self.map.joint_names,
            q,
            dq,
            tau,
            temp,
            quat / n,
            gyro,
            accel,
            int(rec["tick"]),
            int(rec["mode_machine"]),
        )

    def _cutout(self, r: Reading) -> str:
        """Why this reading must stop the robot ('' when it need not)."""
        bad = np.flatnonzero((r.q < self._q_lo) | (r.q > self._q_hi))
        if bad.size:
            j = bad[0]
            return (
                f"{r.joint_names[j]} at {r.q[j]:.3f} rad is past its hard limits "
                f"[{self._q_lo[j] + self.cfg.limit_margin:.3f}, "
                f"{self._q_hi[j] - self.cfg.limit_margin:.3f}] + {self.cfg.limit_margin:g} rad"
            )
        hot = np.flatnonzero(r.temperature > self.cfg.max_temperature)
        if hot.size:
            j = hot[np.argmax(r.temperature[hot])]
            return (
                f"{r.joint_names[j]} motor at {r.temperature[j]:.0f} deg C "
                f"(max_temperature {self.cfg.max_temperature:g})"
            )
        return ""

    def on_command(self, msg, now: float) -> str:
        """A /joint_command message (duck-typed): '' when taken, else why it was dropped."""
        self.commands += 1
        try:
            cmd = to_joint_command(msg)
        except CommandError as e:
            self.commands_dropped += 1
            self.last_drop = f"/joint_command dropped: {e}"
            return self.last_drop
        self.command, self._cmd_time = cmd, now
        if self.mode is Mode.DAMPING and self._state_fresh(now):
            self._to(Mode.ACTIVE, "valid /joint_command: forwarding it")
        return ""

    def set_enabled(self, on: bool, now: float) -> tuple[bool, str]:
        """The operator's switch: (accepted, what happened)."""
        if not on:
            if self.mode in (Mode.WAIT_STATE, Mode.DISABLED):
                return True, f"{self.mode.value}: nothing is being sent"
            if self.mode is not Mode.FAULT:
                self._to(Mode.DAMPING, "disabled by the operator")
            self.command = None
            return True, f"{self.mode.value}: sending damping"
        if self.mode is Mode.WAIT_STATE:
            return False, "refused: no valid /lowstate received yet (is the robot connected?)"
        if not self._state_fresh(now):
            return False, (
                f"refused: the newest valid /lowstate is older than {self.cfg.state_timeout:g} s"
            )
        if self.mode is Mode.FAULT:
            cause = self._cutout(self.reading)
            if cause:
                return False, f"refused: the cut-out still holds ({cause})"
            self.fault = ""
        if self.mode in (Mode.DISABLED, Mode.FAULT):
            self.command = None  # a command from before the enable is not a reason to move
            self._to(Mode.DAMPING, "enabled by the operator: damping until a valid /joint_command")
        return True, f"enabled ({self.mode.value})"

    # ------------------------------------------------------------------ output
    def _state_fresh(self, now: float) -> bool:
        return now - self._state_time <= self.cfg.state_timeout + 1e-9

    def update(self, now: float) -> Mode:
        """Run the watchdogs at ``now``; return the mode."""
        if self.mode is Mode.ACTIVE:
            if now - self._cmd_time > self.cfg.command_timeout + 1e-9:
                self._to(
                    Mode.DAMPING,
                    f"no valid /joint_command for {now - self._cmd_time:.3f} s "
                    f"(command_timeout {self.cfg.command_timeout:g} s)",
                )
            elif not self._state_fresh(now):
                self._to(
                    Mode.DAMPING,
                    f"no valid /lowstate for {now - self._state_time:.3f} s "
                    f"(state_timeout {self.cfg.state_timeout:g} s)",
                )
        return self.mode

    def output(self, now: float) -> np.ndarray | None:
        """The sealed LowCmd record to send at ``now``, or None (nothing may be sent)."""
        mode = self.update(now)
        if mode in (Mode.WAIT_STATE, Mode.DISABLED):
            return None
        cmd = self.command if mode is Mode.ACTIVE else self.damping
        self.sent += 1
        mm = self.reading.mode_machine
        if self._sealed is None or self._sealed[0] is not cmd or self._sealed[1] != mm:
            # a new command (50 Hz) is checked and sealed once, then resent as it is (500 Hz);
            # commands are never changed in place (on_command makes a new one)
            pd.validate_command(cmd)  # the last word: never a non-finite or out-of-limit target
            self._sealed = (cmd, mm, ll.command_record(cmd, self.map, mm))
        return self._sealed[2]

    # ------------------------------------------------------------------ events
    def _to(self, mode: Mode, why: str) -> None:
        if mode is not self.mode:
            self.events.append(f"{self.mode.value} -> {mode.value}: {why}")
            self.mode = mode

    def pop_events(self) -> list[str]:
        ev, self.events = self.events, []
        return ev
