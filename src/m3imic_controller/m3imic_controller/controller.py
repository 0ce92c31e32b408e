"""The policy controller without ROS: inputs in, one joint command per tick out.

``PolicyController`` owns the state machine, the newest robot state, the
newest reference of each modality, the policy and every blend. The node
feeds it messages and the node clock and publishes what ``tick`` returns;
the benchmark and unit tests drive it directly.

What each state commands (all targets clamped to the soft joint limits):

* WAIT: nothing (no robot state to start from).
* RAMP: measured pose at RAMP entry → default pose, smoothstep over
  ``ramp_duration``.
* STANDBY: default pose; entered from TRACKING, the last effective action
  is faded to zero over ``blend_duration`` (no jump when the reference
  goes stale or tracking is disabled).
* TRACKING: the policy. Entered from STANDBY, the effective action is faded
  from where STANDBY was to the policy's over ``blend_duration``. A
  modality switch runs both modalities' policy outputs and cross-fades
  them over ``modality_blend_duration``.
* DAMPING: kp = 0, nominal kd.

A state that lasts no time is left on the tick it is entered (a RAMP of
0 s; STANDBY with an enabled, fresh, close reference): the state machine
steps until it settles, at most WAIT → RAMP → STANDBY → TRACKING.

The policy's modality encoder depends only on the reference window: with
an artifact that exports ``act`` a tick runs the proprioception and
``act(latent, proprio)`` on the window's latent ``encode(window)`` —
exactly the numbers of ``forward`` (checked at load and tested). Where the
latent is computed is ``encode_on_arrival``: False (the default), the tick
encodes the window it uses (cached per reference message, so a window is
encoded once however many ticks use it); True, the window is encoded when
the reference arrives (``on_reference``; for the modalities in use — the
active one, and the old one during a switch fade — others when a switch
makes them active), and the tick only encodes a window that was not
encoded yet. Either way the commands are the same, bit for bit (tested).

Threads: the controller itself is not thread-safe. ``on_reference`` is
``store_reference(prepare_reference(...))``; ``prepare_reference`` (parse,
window, encode) reads only the configuration and the modalities in use and
writes nothing shared, so a node may run it on a second thread beside the
tick, and call ``store_reference`` — the swap of the newest reference and
its latent, microseconds — and everything else under one lock.

"Effective action" is what the published target corresponds to,
``(q* - default) / scale``; it is fed back as the observation's
``last_action`` so that the policy sees the action the robot got.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from m3imic_controller import reference_inputs as ri
from m3imic_controller.anchor_error import AnchorErrorTracker, Odometry, parse_odometry
from m3imic_controller.observation_builder import ObservationBuilder
from m3imic_controller.policy_runner import PolicyOutputError, PolicyRunner
from m3imic_controller.safety import SafetyLimits, SafetyMonitor
from m3imic_controller.state_inputs import InputRejected, JointStateMapper, RobotState, parse_imu
from m3imic_controller.state_machine import Config as SMConfig
from m3imic_controller.state_machine import Inputs, State, StateMachine
from m3imic_core import layout, robot
from m3imic_core.pd import JointCommand

#: a tick later than this many control periods after the previous one means the node was not running
STARVED_TICK_FACTOR = 2.0


@dataclass
class ControllerConfig:
    ramp_duration: float = 3.0  # s
    blend_duration: float = 0.5  # s, STANDBY <-> TRACKING
    modality_blend_duration: float = 0.5  # s
    reference_timeout: float = 0.2  # s; an older reference is stale: tracking does not start on it
    # s; while TRACKING, a stale reference is held (the operator "freezes") up to this age before
    # STANDBY: a free-standing robot falls in STANDBY, a stream hiccup must not drop it there
    reference_hold_timeout: float = 1.0
    state_timeout: float = 0.25  # s; older robot state -> DAMPING
    max_invalid_streak: int = 10
    # s; a state stream's streak trips only once its last valid sample is this old: a burst of forged
    # messages between two valid samples (a flood on a loaded machine) must not damp a working robot
    invalid_streak_duration: float = 0.1
    auto_enable: bool = False
    reference_limits: ri.Limits = field(default_factory=ri.Limits)
    safety: SafetyLimits = field(default_factory=SafetyLimits)


@dataclass(frozen=True)
class PreparedReference:
    """A reference message after :meth:`PolicyController.prepare_reference`: the validated window
    (``ref``) and, where it was encoded on arrival, its latent; or why it was rejected (``error``)."""

    modality: str
    ref: ri.ReferenceWindow | None
    latent: object | None
    error: ri.ReferenceRejected | None
    arrival: float = math.inf  # node time the message arrived


@dataclass
class TickResult:
    command: JointCommand | None
    state: State
    compute_time: float  # s, perf_counter time of tick() itself


def smoothstep(x: float) -> float:
    x = min(1.0, max(0.0, x))
    return x * x * (3.0 - 2.0 * x)


class _Fade:
    """Linear fade from ``start`` (an action) to a moving target over ``duration``."""

    def __init__(self, t0: float, duration: float, start: np.ndarray):
        self.t0, self.duration, self.start = t0, duration, start.copy()

    def alpha(self, now: float) -> float:
        return 1.0 if self.duration <= 0 else min(1.0, max(0.0, (now - self.t0) / self.duration))

    def apply(self, now: float, target: np.ndarray) -> np.ndarray:
        a = self.alpha(now)
        return target if a >= 1.0 else (1.0 - a) * self.start + a * target


class PolicyController:
    def __init__(
        self,
        runner: PolicyRunner,
        config: ControllerConfig | None = None,
        modality: str = "robot",
        now: float = 0.0,
        safety: SafetyMonitor | None = None,
        traced_observations: bool = True,
        encode_on_arrival: bool = False,
    ):
        if modality not in layout.MODALITIES:
            raise ValueError(f"modality {modality!r}: one of {layout.MODALITIES}")
        self.cfg = config or ControllerConfig()
        self.runner = runner
        self.encode_on_arrival = bool(encode_on_arrival)
        self.modality = modality
        self.sm = StateMachine(
            SMConfig(self.cfg.ramp_duration, self.cfg.max_invalid_streak, self.cfg.auto_enable), now
        )
        self.safety = safety or SafetyMonitor(self.cfg.safety)
        self.obs = ObservationBuilder(
            traced_observations,
            reference_root_motion=runner.reference_root_motion,
            anchor_position_error=runner.anchor_position_error,
        )
        #: the policy sees how far behind the reference it is: odometry is part of the robot state
        self.needs_odometry = runner.anchor_position_error
        self._odom: Odometry | None = None
        self.odom_invalid_streak = 0
        self._anchor = AnchorErrorTracker()
        self._anchor_err: np.ndarray | None = None  # this tick's, a new array each tick
        self._anchor_time: float | None = None  # node time the tracker was last advanced to
        self._mapper = JointStateMapper()
        self._joints: tuple[np.ndarray, np.ndarray, float] | None = None
        self._imu: tuple[np.ndarray, np.ndarray, float] | None = None
        # per-state results, computed once per robot state (see precompute): the RobotState of the newest
        # inputs, its fall check, and its proprioception for one reference and last action
        self._state_cache: tuple[tuple, tuple, RobotState] | None = None
        self._fall_memo: tuple[RobotState, str] | None = None
        self._proprio_memo: tuple | None = None  # (state, ref, last action, proprio, anchor error)
        self.refs: dict[str, ri.ReferenceWindow] = {}
        self._unparsed: dict[
            str, tuple[object, float]
        ] = {}  # modality -> (newest message, arrival), not parsed
        self.stashed_references = (
            0  # messages kept unparsed (unused modality, or coalesced under a flood)
        )
        self.superseded_references = 0  # stashed messages replaced by a newer one before any parse
        #: turns a stashed payload into a message (the node stashes serialized bytes); identity by default
        self.decode: Callable[[str, object], object] = lambda modality, msg: msg
        self._latents: dict[
            str, tuple[ri.ReferenceWindow, object]
        ] = {}  # modality -> (ref, its latent)
        self.zero = np.zeros(robot.NUM_JOINTS)
        self.last_action = self.zero.copy()  # effective action of the last command
        self._ramp_start: np.ndarray | None = None
        self._fade: _Fade | None = None  # STANDBY<->TRACKING
        self._switch: tuple[str, _Fade] | None = None  # (old modality, fade old -> new)
        # consecutive invalid messages per robot-state stream: each is reset by a valid message of its
        # own kind only, so a valid /imu cannot hide a stream of broken /joint_states (or the reverse)
        self.joints_invalid_streak = 0
        self.imu_invalid_streak = 0
        self.policy_invalid_streak = 0
        # counters for /policy/status
        self.dropped_references = 0
        self.invalid_inputs = 0
        self.drop_reasons: Counter[str] = Counter()
        self.last_problem = ""
        self.last_command: JointCommand | None = None
        self._last_tick: float | None = None  # node time of the previous tick
        self._graced = (
            False  # the previous tick was a late one that repeated its command (see tick)
        )
        self.stale_grace_ticks = 0
        self.held_reference_ticks = 0  # TRACKING ticks on a stale reference within its hold timeout

    # ---------------------------------------------------------------- inputs
    def _invalid(self, what: str) -> None:
        self.invalid_inputs += 1
        self.last_problem = what

    def on_joint_state(self, names, position, velocity, now: float) -> str:
        """Store a /joint_states; returns '' or why it was rejected."""
        try:
            q, dq = self._mapper.map(names, position, velocity, now)
        except InputRejected as e:
            self.joints_invalid_streak += 1
            self._invalid(str(e))
            return str(e)
        self._joints = (q, dq, now)
        self.joints_invalid_streak = 0
        return ""

    def on_imu(self, orientation_xyzw, angular_velocity, now: float) -> str:
        try:
            quat, gyro = parse_imu(orientation_xyzw, angular_velocity)
        except InputRejected as e:
            self.imu_invalid_streak += 1
            self._invalid(str(e))
            return str(e)
        self._imu = (quat, gyro, now)
        self.imu_invalid_streak = 0
        return ""

    def on_odometry(self, position, orientation_xyzw, now: float) -> str:
        """Store the robot pelvis pose from odometry (only a policy with the anchor position error
        uses it); returns '' or why it was rejected."""
        try:
            pos, quat = parse_odometry(position, orientation_xyzw)
        except InputRejected as e:
            self.odom_invalid_streak += 1
            self._invalid(str(e))
            return str(e)
        self._odom = Odometry(pos, quat, now)
        self.odom_invalid_streak = 0
        return ""

    def on_reference(self, modality: str, msg, now: float) -> str:
        """Validate and store a reference message; returns '' or why it was dropped. A modality no tick
        uses is only kept as it came (:meth:`stash_if_inactive`) and parsed when it is needed."""
        if self.stash_if_inactive(modality, msg, now):
            return ""
        return self.store_reference(self.prepare_reference(modality, msg, now))

    def stash_if_inactive(self, modality: str, msg, now: float) -> bool:
        """Keep ``msg`` unparsed (newest only) if no tick uses ``modality`` now; True if kept.

        The node subscribes to all three modalities, since a switch needs the new one's reference
        before it happens; parsing every message of the inactive ones cost missed ticks under a
        flood (163 at 766 msg/s). Now a switch parses the one newest message it needs."""
        if modality in self._modalities_in_use():
            return False
        self.stash(modality, msg, now)
        return True

    def stash(self, modality: str, msg, now: float) -> None:
        """Keep ``msg`` (a message, or what :attr:`decode` turns into one) as the newest of its
        modality, unparsed; the first use of the modality parses it. A stashed message that a newer
        one replaces is never parsed (counted in ``superseded_references``)."""
        if modality in self._unparsed:
            self.superseded_references += 1
        self._unparsed[modality] = (msg, now)
        self.stashed_references += 1

    def _ref(self, modality: str) -> ri.ReferenceWindow | None:
        """The newest reference window of ``modality``, parsing a stashed message first."""
        stashed = self._unparsed.pop(modality, None)
        if stashed is not None:
            msg, arrival = stashed
            try:
                msg = self.decode(modality, msg)
            except Exception as e:  # noqa: BLE001 - a payload that does not decode is a dropped reference
                self.store_reference(
                    PreparedReference(
                        modality, None, None, ri.ReferenceRejected("format", f"undecodable ({e})")
                    )
                )
            else:
                self.store_reference(self.prepare_reference(modality, msg, arrival))
        return self.refs.get(modality)

    def prepare_reference(self, modality: str, msg, now: float) -> PreparedReference:
        """The work of a reference message that needs no shared state: parse and validate, its window,
        and (``encode_on_arrival``, a modality in use) its latent. Writes nothing the tick reads (the
        window cache only holds what any caller would compute), so it may run beside a tick; which
        modalities are in use is read as a hint — a window it leaves unencoded is encoded by the tick."""
        try:
            ref = ri.parse_reference(modality, msg, now, self.cfg.reference_limits)
        except ri.ReferenceRejected as e:
            return PreparedReference(modality, None, None, e)
        window = self.obs.window(ref)  # computed on arrival, not in the control tick
        latent = None
        if self.encode_on_arrival and self.runner.use_act and modality in self._modalities_in_use():
            latent = self.runner.encode(
                window, modality
            )  # the encoder runs once per window, not per tick
        return PreparedReference(modality, ref, latent, None, now)

    def store_reference(self, prep: PreparedReference) -> str:
        """Make a prepared reference the newest of its modality (with its latent, if it has one, as one
        swap); returns '' or why it was dropped. Cheap: the part a node runs under its lock."""
        modality, e = prep.modality, prep.error
        prev = self.refs.get(modality)
        if (
            e is None
            and prev is not None
            and prep.ref.frame_index < prev.frame_index
            and prep.ref.stamp <= prev.stamp <= prep.arrival
        ):
            # frame_index never decreases within a stream (docs/interfaces.md): an older index that is not
            # also newer in time is a reordered or replayed message. A restarted source has newer stamps;
            # after a clock jump back (a sim reset) the old stream lies in the future and is not compared.
            e = ri.ReferenceRejected(
                "order",
                f"frame_index {prep.ref.frame_index} after {prev.frame_index}, "
                f"stamp not newer ({prep.ref.stamp:.3f} <= {prev.stamp:.3f} s)",
            )
        if e is not None:
            self.dropped_references += 1
            self.drop_reasons[f"{modality}:{e.kind}"] += 1
            if e.kind != "stamp":
                self.invalid_inputs += 1
            self.last_problem = f"/reference/{modality}: {e}"
            return self.last_problem
        self.refs[modality] = prep.ref
        if prep.latent is not None:
            self._latents[modality] = (prep.ref, prep.latent)
        return ""

    def _modalities_in_use(self) -> tuple[str, ...]:
        """The modalities a tick runs the policy for: the active one, and the old one while a switch fades.
        Only their windows are encoded on arrival (a reference node of another modality costs no encoder
        work); a switch encodes the new modality's newest window when it is made."""
        return (self.modality,) if self._switch is None else (self.modality, self._switch[0])

    def _latent(self, ref: ri.ReferenceWindow):
        """The encoder's latent of ``ref``'s window, cached per reference (on arrival, or by the first
        tick that needs it)."""
        hit = self._latents.get(ref.modality)
        if hit is not None and hit[0] is ref:
            return hit[1]
        z = self.runner.encode(self.obs.window(ref), ref.modality)
        self._latents[ref.modality] = (ref, z)
        return z

    def robot_state(self) -> RobotState | None:
        """The newest joints and IMU as one state: the same object until either input is replaced (each
        message stores fresh arrays), so that results computed from it can be kept with it."""
        if self._joints is None or self._imu is None:
            return None
        c = self._state_cache
        if c is not None and c[0] is self._joints and c[1] is self._imu:
            return c[2]
        q, dq, tj = self._joints
        quat, gyro, ti = self._imu
        st = RobotState(q, dq, quat, gyro, tj, ti)
        self._state_cache = (self._joints, self._imu, st)
        return st

    def _fall(self, st: RobotState) -> str:
        """``safety.fall(st)``, once per state (a pure function of it)."""
        m = self._fall_memo
        if m is None or m[0] is not st:
            m = self._fall_memo = (st, self.safety.fall(st))
        return m[1]

    def _proprioception(self, st: RobotState, ref: ri.ReferenceWindow):
        """The actor's proprioception for ``st``, ``ref``'s current root and the last action, once per
        combination (a pure function of them; ``last_action`` is replaced, never written in place)."""
        m = self._proprio_memo
        if (
            m is None
            or m[0] is not st
            or m[1] is not ref
            or m[2] is not self.last_action
            or m[4] is not self._anchor_err
        ):
            m = self._proprio_memo = (
                st,
                ref,
                self.last_action,
                self.obs.actor_proprioception(st, ref, self.last_action, self._anchor_err),
                self._anchor_err,
            )
        return m[3]

    def precompute(self, now: float) -> bool:
        """Compute now, for the newest robot state, what the next tick would compute from it: the fall
        check and (TRACKING) the proprioception. Called by the node for each state that arrives shortly
        before a tick; the tick then finds them if no newer state arrived, and its commands are the same
        bit for bit (both are pure functions of their inputs). Returns whether there was a state."""
        st = self.robot_state()
        if st is None or self.sm.state not in (State.STANDBY, State.TRACKING):
            return False
        self._fall(st)
        ref = self._ref(self.modality)
        if self.sm.state is State.TRACKING and ref is not None and self.runner.use_act:
            self._proprioception(st, ref)
        return True

    def fresh_reference(self, modality: str, now: float) -> ri.ReferenceWindow | None:
        """The newest reference of ``modality`` unless stale — or from the future, which after a
        clock jump back (a simulator reset) means it belongs to the old time line."""
        ref = self._ref(modality)
        if ref is None:
            return None
        age = ref.age(now)
        if age > self.cfg.reference_timeout or age < -self.cfg.reference_limits.future_tolerance:
            return None
        return ref

    def _held_reference(self, now: float) -> ri.ReferenceWindow | None:
        """While TRACKING: the newest reference, stale but within ``reference_hold_timeout``."""
        ref = self._ref(self.modality)
        if ref is None or not 0.0 <= ref.age(now) <= self.cfg.reference_hold_timeout:
            return None
        self.held_reference_ticks += 1
        return ref

    def _joints_imu_fresh(self, st: RobotState | None, now: float) -> bool:
        if st is None:
            return False
        # a part stamped in the future (a clock jumped back) is as untrustworthy as a stale one
        newest = now - max(st.joints_time, st.imu_time)
        return st.age(now) <= self.cfg.state_timeout and newest >= -self.cfg.state_timeout

    def _state_fresh(self, st: RobotState | None, now: float) -> bool:
        return self._joints_imu_fresh(st, now) and not self._odometry_missing(now)

    def _odometry_missing(self, now: float) -> str:
        """Why the odometry a policy with the anchor position error needs is not fresh ('' if it is,
        or if the policy takes none)."""
        if not self.needs_odometry:
            return ""
        if self._odom is None:
            return "no odometry yet: the policy takes the anchor position error"
        age = self._odom.age(now)
        if abs(age) > self.cfg.state_timeout:
            return f"odometry {age:.2f} s old (state_timeout {self.cfg.state_timeout:g} s)"
        return ""

    @property
    def anchor_error(self) -> np.ndarray | None:
        """(3,) m, this tick's reference pelvis in the robot pelvis frame; None unless tracking with a
        policy that takes it."""
        return self._anchor_err

    def state_age(self, now: float) -> float:
        """now - the older stamp of the newest joints and IMU; -1 before both have arrived."""
        st = self.robot_state()
        return -1.0 if st is None else float(st.age(now))

    def reference_age(self, now: float) -> float:
        ref = self._ref(self.modality)
        return float("inf") if ref is None else ref.age(now)

    def reference_latency(self, now: float) -> float:
        """Operator (or clip) to this tick: the reference's age plus its source's latency."""
        ref = self._ref(self.modality)
        return float("inf") if ref is None else ref.latency(now)

    def why_no_reference(self, now: float) -> str:
        """Why the active modality has no fresh reference (for the status), "" when it has one."""
        topic = f"/reference/{self.modality}"
        ref = self._ref(self.modality)
        if ref is None:
            return f"no reference received on {topic}"
        age = ref.age(now)
        if age < 0:
            return f"the newest {topic} is stamped {-age:.3f} s ahead of this node's clock"
        if age > self.cfg.reference_timeout:
            return (
                f"the newest {topic} is {age:.2f} s old (reference_timeout "
                f"{self.cfg.reference_timeout:g} s; held while tracking up to "
                f"{self.cfg.reference_hold_timeout:g} s)"
            )
        return ""

    # -------------------------------------------------------------- services
    def enable(self, now: float) -> tuple[bool, str]:
        return self.sm.enable(now)

    def disable(self, now: float) -> tuple[bool, str]:
        return self.sm.disable(now)

    def set_estop(self, now: float, source: str, active: bool) -> tuple[bool, str]:
        st = self.robot_state()
        ok_state = self._state_fresh(st, now)
        self._on_transitions(now, self.sm.set_estop(now, source, active, ok_state), st)
        if not active and self.sm.estop_active:
            return False, self.sm.reason
        return True, f"{self.sm.state.value}: {self.sm.reason}"

    def set_modality(self, modality: str, now: float) -> tuple[bool, str]:
        if modality not in layout.MODALITIES:
            return False, f"unknown modality {modality!r}; one of {', '.join(layout.MODALITIES)}"
        if modality == self.modality:
            return True, f"already {modality}"
        if self.sm.state is State.TRACKING:
            if self._switch is not None and self._switch[1].alpha(now) < 1.0:
                return False, f"a switch to {self.modality} is still blending; try again shortly"
            if self.fresh_reference(modality, now) is None:
                return (
                    False,
                    f"no fresh reference on /reference/{modality}; switch refused while TRACKING",
                )
            self._switch = (self.modality, _Fade(now, self.cfg.modality_blend_duration, self.zero))
            msg = f"switching {self.modality} -> {modality}, blending over {self.cfg.modality_blend_duration} s"
        else:
            self._switch = None
            msg = f"modality {modality} (not tracking: takes effect when tracking starts)"
        self.modality = modality
        ref = self._ref(modality)
        if self.encode_on_arrival and self.runner.use_act and ref is not None:
            self._latent(ref)  # its newest window, encoded now rather than in the next tick
        return True, msg

    # ------------------------------------------------------------------ tick
    def _on_transitions(self, now: float, transitions, st: RobotState | None) -> None:
        for t in transitions:
            if t.target is State.RAMP:
                q0 = st.joint_pos if st is not None else self.runner.default
                self._ramp_start = self.runner.clamp(q0)
            if t.target in (State.STANDBY, State.TRACKING):
                # the ramp ends on the default pose already: only policy transitions fade
                fade = t.source is State.TRACKING or t.target is State.TRACKING
                self._fade = _Fade(now, self.cfg.blend_duration, self.last_action) if fade else None
            if t.target is not State.TRACKING:
                self._switch = None
            if t.target in (State.DAMPING, State.WAIT):
                self.last_action = self.zero.copy()
                self._fade = None

    def _policy_action(self, st: RobotState, modality: str, now: float) -> np.ndarray | None:
        ref = self._ref(modality)
        if ref is None:
            return None
        if self.runner.use_act:
            return self.runner.act(self._latent(ref), self._proprioception(st, ref))
        window, proprio = self.obs.build(st, ref, self.last_action, self._anchor_err)
        return self.runner.infer(window, proprio, modality)

    def _tracking_action(self, st: RobotState, now: float) -> np.ndarray:
        try:
            a = self._policy_action(st, self.modality, now)
            if self._switch is not None:
                old, fade = self._switch
                if fade.alpha(now) >= 1.0:
                    self._switch = None
                else:
                    a_old = self._policy_action(st, old, now)
                    if a_old is not None:
                        w = fade.alpha(now)  # weight of the new modality
                        a = (1.0 - w) * a_old + w * a
            self.policy_invalid_streak = 0
        except PolicyOutputError as e:
            self.policy_invalid_streak += 1
            self._invalid(str(e))
            return self.last_action  # hold the previous action
        return self._fade.apply(now, a) if self._fade is not None else a

    def prewarm(self, now: float) -> bool:
        """Run the next tick's network work now, on the newest inputs, and discard the result.

        Called a few ms before a tick (the node's ``prewarm_lead``): on a machine whose other work
        evicts the policy's weights and the interpreter's code from the caches between two ticks
        20 ms apart, the tick's forward pass then runs warm (about half the time). Nothing the tick
        decides changes: the state machine is not stepped, nothing is published, and the only state
        kept is the latent of a newly arrived reference, which the tick would compute from the same
        window (so its commands are the same bit for bit). Returns whether the network ran.
        """
        if self.sm.state is not State.TRACKING or (
            self.needs_odometry and self._anchor_err is None
        ):
            return False
        st = self.robot_state()
        if st is None or self.fresh_reference(self.modality, now) is None:
            return False
        self._fall(st)  # the tick's fall check, kept with the state (see precompute)
        try:
            return self._policy_action(st, self.modality, now) is not None
        except PolicyOutputError:
            return False  # the tick itself meets it and handles it

    def waits_for_reference(self, now: float, period: float) -> bool:
        """True when this tick's decision would use a reference that lags the clock but is still fresh.

        Enabled and not DAMPING (tracking, or about to start on this tick), with a reference of the
        active modality older than half a period — the window for ``now`` has not arrived — yet not
        stale. A lockstep node holds such a tick until the window for ``now`` arrives (bounded), so
        that which window a tick uses does not depend on process timing. No reference at all, or a
        stale one, does not wait: then the staleness rule decides (STANDBY).
        """
        if not self.sm.enabled or self.sm.state is State.DAMPING:
            return False
        return 0.5 * period < self.reference_age(now) <= self.cfg.reference_timeout

    def _state_streak(self, streak: int, last_valid: tuple | None, now: float) -> int:
        """A state stream's invalid streak as the state machine sees it: 0 while that stream's last
        valid sample is younger than ``invalid_streak_duration`` (the robot still runs on a good one)."""
        if last_valid is not None and now - last_valid[-1] < self.cfg.invalid_streak_duration:
            return 0
        return streak

    def _inputs(
        self, st: RobotState | None, state_ok: bool, ref: ri.ReferenceWindow | None, now: float
    ) -> Inputs:
        s = self.sm.state
        fallen = ""
        far = ""
        if state_ok and s in (State.STANDBY, State.TRACKING):
            fallen = self._fall(st)
        if state_ok and s is State.STANDBY and self.sm.enabled and ref is not None:
            far = self.safety.too_far(st, ref)
        return Inputs(
            state_ok=state_ok,
            # the state is whole, or lacks only odometry (joints and IMU fresh), or is lost
            state_missing=""
            if state_ok or not self._joints_imu_fresh(st, now)
            else self._odometry_missing(now),
            reference_ok=ref is not None,
            reference_missing="" if ref is not None else self.why_no_reference(now),
            reference_close=not far,
            reference_far_reason=far,
            fallen=bool(fallen),
            fall_reason=fallen,
            invalid_streak=max(
                self._state_streak(self.joints_invalid_streak, self._joints, now),
                self._state_streak(self.imu_invalid_streak, self._imu, now),
                self.policy_invalid_streak,
            ),
        )

    def tick(self, now: float) -> TickResult:
        t0 = time.perf_counter()
        st = self.robot_state()
        state_ok = self._state_fresh(st, now)
        late = (
            self._last_tick is not None
            and now - self._last_tick > STARVED_TICK_FACTOR * self.runner.control_dt
        )
        self._last_tick = now
        if (
            not state_ok
            and st is not None
            and late
            and self.last_command is not None
            and not self._graced
        ):
            # This tick comes late: the node itself was not running (a loaded machine), so state messages
            # may be waiting unprocessed behind it. Repeat the last command once and judge on the next
            # tick, after the executor has run them: measured, a 358 ms stall of the node otherwise
            # tripped a latched "robot state lost" with the robot's state stream intact.
            self._graced = True
            self.stale_grace_ticks += 1
            return TickResult(self.last_command, self.sm.state, time.perf_counter() - t0)
        self._graced = False
        ref = self.fresh_reference(self.modality, now)
        if ref is None and self.sm.state is State.TRACKING:
            ref = self._held_reference(now)
        # The state machine takes one transition per step; a state that lasts no time (a RAMP of 0 s,
        # STANDBY with an enabled, fresh, close reference) is left on the same tick, so that e.g. a robot
        # reset to a clip's first pose is tracked from the first tick rather than pulled to the default
        # pose for two. At most WAIT -> RAMP -> STANDBY -> TRACKING: three steps.
        for _ in range(3):
            transitions = self.sm.step(now, self._inputs(st, state_ok, ref, now))
            self._on_transitions(now, transitions, st)
            if not transitions or self.sm.state in (State.DAMPING, State.WAIT):
                break
        self._update_anchor_error(now)
        cmd = self._command(now, st)
        if cmd is not None:
            cmd, problem = self.runner.safe(cmd)
            if problem:
                self._invalid(f"command refused: {problem}")
        self.last_command = cmd
        return TickResult(cmd, self.sm.state, time.perf_counter() - t0)

    def _update_anchor_error(self, now: float) -> None:
        """While TRACKING, move the dead-reckoned reference pelvis on to ``now`` and take this tick's
        error (:mod:`.anchor_error`); it starts at zero on the first tracked tick and is forgotten
        when tracking ends."""
        if not self.needs_odometry:
            return
        ref = self._ref(self.modality) if self.sm.state is State.TRACKING else None
        if ref is None or self._odom is None:
            self._anchor.stop()
            self._anchor_err, self._anchor_time = None, None
            return
        if not self._anchor.active:
            self._anchor.start(self._odom, ref.root_quat[0])
        else:
            # a held (stale) reference stands where it was: its last velocity no longer applies
            moving = ref.root_lin_vel is not None and ref.age(now) <= self.cfg.reference_timeout
            vel = ref.root_lin_vel[0] if moving else np.zeros(3)
            dt = min(max(now - self._anchor_time, 0.0), self.cfg.state_timeout)
            self._anchor.advance(vel, dt)
        self._anchor_time = now
        self._anchor_err = self._anchor.error_b(self._odom)

    def _command(self, now: float, st: RobotState | None) -> JointCommand | None:
        s = self.sm.state
        r = self.runner
        if s is State.WAIT:
            return None
        if s is State.DAMPING:
            return r.damping_command()
        if s is State.RAMP:
            x = smoothstep(self.sm.ramp_progress(now))
            q = (1.0 - x) * self._ramp_start + x * r.default
            self.last_action = r.action_from_target(q)
            return r.position_command(q)
        if s is State.STANDBY:
            a = self._fade.apply(now, self.zero) if self._fade is not None else self.zero
        else:
            a = self._tracking_action(st, now)
        self.last_action = np.asarray(a, dtype=np.float64).copy()
        return r.action_command(self.last_action)
