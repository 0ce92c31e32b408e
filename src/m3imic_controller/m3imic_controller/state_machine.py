"""The controller's safety state machine, without ROS and without a clock.

Modelled on deployed whole-body controllers (zero-torque / damping on any
doubt, a slow ramp into a known pose before a learned policy is trusted):

    WAIT ──state──▶ RAMP ──ramp done──▶ STANDBY ──enabled ∧ fresh ∧ close ref──▶ TRACKING
                                           ▲                                      │
                                           └──── reference stale / disabled ──────┘
    any of RAMP/STANDBY/TRACKING ──E-stop, fall, state lost, repeated invalid input──▶ DAMPING
    DAMPING ──clear (no E-stop source active)──▶ RAMP (or WAIT without state)

Time is passed in by the caller (node clock: wall or ``use_sim_time``), so
every transition is reproducible in a unit test. The machine decides *which*
mode the robot is in; what is commanded in each mode (ramp pose, blends,
policy output) is :mod:`m3imic_controller.controller`'s job.
"""

from __future__ import annotations

import enum
from collections import deque
from dataclasses import dataclass


class State(str, enum.Enum):
    WAIT = "WAIT"  # no robot state yet: nothing is commanded
    RAMP = "RAMP"  # interpolating from the measured pose to the default pose
    STANDBY = "STANDBY"  # holding the default pose
    TRACKING = "TRACKING"  # the policy drives the robot
    DAMPING = "DAMPING"  # kp = 0, joint damping only (E-stop, fall, input failure)


@dataclass(frozen=True)
class Inputs:
    """What the machine needs to know at one tick (all booleans already decided)."""

    state_ok: bool  # a fresh, valid robot state (joints and IMU; odometry if the policy takes it)
    state_missing: str = ""  # what of it is missing, if not the joints or the IMU
    reference_ok: bool = False  # a fresh, valid reference of the active modality
    reference_missing: str = ""  # why there is none (shown in the status message)
    reference_close: bool = True  # that reference is near enough to the robot to start on
    reference_far_reason: str = ""  # why it is not (shown in the status message)
    fallen: bool = False
    fall_reason: str = ""
    invalid_streak: int = 0  # consecutive invalid inputs (robot state or policy output)


@dataclass(frozen=True)
class Transition:
    time: float
    source: State
    target: State
    reason: str


@dataclass
class Config:
    ramp_duration: float = 3.0  # s, measured pose -> default pose
    max_invalid_streak: int = 10  # consecutive invalid inputs before DAMPING
    auto_enable: bool = False  # enabled from the start (demo launch); else /policy/enable


class StateMachine:
    """WAIT → RAMP → STANDBY ⇄ TRACKING, DAMPING on any safety event (see module doc)."""

    def __init__(self, config: Config | None = None, now: float = 0.0):
        self.config = config or Config()
        self.state = State.WAIT
        self.since = now
        self.enabled = self.config.auto_enable
        self.reason = "waiting for /joint_states and /imu"
        self._estop: dict[str, bool] = {}
        self.history: deque[Transition] = deque(maxlen=64)
        self.transitions = 0  # total taken (the history keeps the last 64)
        self.refusals = 0  # ticks on which a far reference was refused

    # ------------------------------------------------------------ queries
    @property
    def estop_active(self) -> bool:
        return any(self._estop.values())

    def estop_sources(self) -> list[str]:
        return sorted(k for k, v in self._estop.items() if v)

    def elapsed(self, now: float) -> float:
        return max(0.0, now - self.since)

    def ramp_progress(self, now: float) -> float:
        """Fraction of the ramp done, in [0, 1] (1 outside RAMP)."""
        if self.state is not State.RAMP:
            return 1.0
        d = self.config.ramp_duration
        return 1.0 if d <= 0 else min(1.0, self.elapsed(now) / d)

    # ------------------------------------------------------------- events
    def _go(self, now: float, target: State, reason: str) -> Transition:
        t = Transition(now, self.state, target, reason)
        self.history.append(t)
        self.transitions += 1
        self.state, self.since, self.reason = target, now, reason
        if target is State.DAMPING:
            self.enabled = False  # after a safety stop the operator must re-enable on purpose
        return t

    def enable(self, now: float) -> tuple[bool, str]:
        if self.state is State.DAMPING:
            return (
                False,
                f"in DAMPING ({self.reason}); clear the E-stop first (/policy/estop false)",
            )
        self.enabled = True
        return (
            True,
            f"enabled in {self.state.value}; tracking starts from STANDBY on a fresh reference",
        )

    def disable(self, now: float) -> tuple[bool, str]:
        self.enabled = False
        return True, f"disabled in {self.state.value}"

    def set_estop(
        self, now: float, source: str, active: bool, state_ok: bool = True
    ) -> list[Transition]:
        """Assert (``active``) or release one E-stop source (topic, service, ...).

        Asserting goes to DAMPING at once. Releasing the last active source is
        also the operator's "clear": DAMPING is left towards RAMP (or WAIT).
        """
        self._estop[source] = bool(active)
        if active:
            if self.state is not State.DAMPING:
                return [self._go(now, State.DAMPING, f"E-stop ({source})")]
            self.reason = f"E-stop ({source})"
            return []
        return self.clear(now, state_ok)

    def clear(self, now: float, state_ok: bool = True) -> list[Transition]:
        """Leave DAMPING if no E-stop source is active (no-op otherwise).

        Goes straight to RAMP when the robot state is fresh, so that no tick
        goes without a command (a lockstep simulator advances on commands).
        """
        if self.state is not State.DAMPING or self.estop_active:
            if self.estop_active:
                self.reason = f"E-stop still active from {', '.join(self.estop_sources())}"
            return []
        if state_ok:
            return [self._go(now, State.RAMP, "cleared; ramping to the default pose")]
        return [self._go(now, State.WAIT, "cleared; waiting for robot state")]

    # --------------------------------------------------------------- tick
    def step(self, now: float, inp: Inputs) -> list[Transition]:
        """Advance one tick; returns the transitions taken (usually none)."""
        out: list[Transition] = []
        s = self.state
        if s is State.DAMPING:
            return out
        if self.estop_active:
            return [self._go(now, State.DAMPING, f"E-stop ({', '.join(self.estop_sources())})")]
        if s is State.WAIT:
            if inp.state_ok:
                out.append(
                    self._go(now, State.RAMP, "robot state received; ramping to the default pose")
                )
            return out
        # RAMP / STANDBY / TRACKING: safety first
        if not inp.state_ok:
            missing = inp.state_missing or "no fresh /joint_states or /imu"
            return [self._go(now, State.DAMPING, f"robot state lost ({missing})")]
        if inp.invalid_streak >= self.config.max_invalid_streak:
            return [self._go(now, State.DAMPING, f"{inp.invalid_streak} invalid inputs in a row")]
        if inp.fallen and s is not State.RAMP:  # a ramp may start from any pose
            return [self._go(now, State.DAMPING, f"fall detected: {inp.fall_reason}")]
        if s is State.RAMP:
            if self.ramp_progress(now) >= 1.0:
                out.append(self._go(now, State.STANDBY, "default pose reached"))
            return out
        if s is State.STANDBY:
            if self.enabled and inp.reference_ok:
                if inp.reference_close:
                    out.append(self._go(now, State.TRACKING, "enabled with a fresh reference"))
                else:
                    self.refusals += 1
                    self.reason = f"reference refused: {inp.reference_far_reason}"
            elif self.enabled:
                why = f" ({inp.reference_missing})" if inp.reference_missing else ""
                self.reason = f"enabled; waiting for a fresh reference{why}"
            return out
        # TRACKING
        if not self.enabled:
            out.append(self._go(now, State.STANDBY, "disabled"))
        elif not inp.reference_ok:
            why = f": {inp.reference_missing}" if inp.reference_missing else ""
            out.append(self._go(now, State.STANDBY, f"reference stale{why}"))
        return out
