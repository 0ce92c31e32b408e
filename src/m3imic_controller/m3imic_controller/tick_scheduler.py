"""When the policy node ticks, and what runs around a tick: the node's event logic without ROS.

The node turns each ROS event into one call here (the tick timer, a robot-state or reference
message, the wall-clock check of a held tick) and supplies a clock, a command publisher and a
logger; this module decides what happens:

* **Lockstep holds** (``use_sim_time`` with ``lockstep_reference_wait``): a tick whose reference
  lags the clock but is still fresh is held — nothing is published, so the lockstep sim waits —
  until the window for its period arrives or the wall-clock wait runs out. With
  ``lockstep_first_window_wait``, the first tick with robot state also waits (once, bounded) for
  the first window of the active modality. A sim-clock instant that got no command (no robot state
  yet) is ticked once its inputs are there.
* **Prewarm** (wall clock, ``prewarm_lead``): the robot-state message nearest before a tick runs
  the tick's network work early (warm caches); later ones precompute their state's fall check and
  proprioception; one that arrives within ``PRECOMPUTE_MARGIN_NS`` of the tick is applied after it.
  Driven by the state stream rather than a timer of its own: a second timer re-phases against the
  tick timer (under the events executor it bunched the tick timer's calls).
* **Reference guard** (wall clock, ``reference_guard``): a reference that arrives just before a
  tick is handled right after it, so that parsing and encoding it do not delay the tick.
* **Flood coalescing** (wall clock): a reference of the same modality handled less than half a
  period ago is stashed unparsed; the tick that needs it parses the newest.
* **Reference thread** (``reference_thread``): references are parsed, windowed and encoded on a
  worker thread. Every call that touches the controller or the counters holds :attr:`lock`, so
  the controller sees one caller at a time; only a reference's parse / window / encode runs
  outside it.

Every time comes from the injected clock, so unit tests drive it (``test_tick_scheduler.py``).
"""

from __future__ import annotations

import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from m3imic_controller import realtime
from m3imic_controller.controller import PolicyController
from m3imic_controller.node_config import NodeConfig
from m3imic_controller.state_machine import State
from m3imic_controller.tick_stats import TickStats
from m3imic_core import layout
from m3imic_core.pd import JointCommand

PREWARM_MARGIN = 0.001
"""[s] a prewarm starts no later than this before the tick's due time: it runs about a millisecond
on cold caches, and one started later would delay the tick it warms."""
PRECOMPUTE_MARGIN_NS = 300_000
"""[ns] nor a precompute (fall check + proprioception, ~0.2 ms) later than this."""
RELEASE_CHECK_PERIOD = 0.005
"""[s, wall] how often the node calls :meth:`TickScheduler.release_held_tick` in lockstep."""


@dataclass(frozen=True)
class Clock:
    """The scheduler's clocks, as functions (tests pass their own)."""

    now: Callable[[], float]  # node time [s]: wall, or /clock under use_sim_time
    until_tick_ns: Callable[[], int | None]  # [ns] to the tick timer's next call; None: cancelled
    monotonic: Callable[[], float] = time.monotonic  # wall [s]: held-tick bounds, flood rate
    perf: Callable[[], float] = time.perf_counter  # [s] compute times


class Logger(Protocol):
    """rclpy's logger (one severity per call site; ``throttle_duration_sec`` accepted)."""

    def info(self, message: str, **kwargs) -> None: ...

    def warn(self, message: str, **kwargs) -> None: ...

    def error(self, message: str, **kwargs) -> None: ...


@dataclass(frozen=True)
class SchedulerSettings:
    """The scheduling part of :class:`NodeConfig`, with the settings that do not apply switched off."""

    period: float  # s, the artifact's control_dt
    sim_time: bool = False
    prewarm_lead: float = 0.0  # s; 0 = off
    reference_guard: float = 0.0  # s; 0 = off
    lockstep_reference_wait: float = 0.0  # s, wall; 0 = off
    lockstep_first_window_wait: float = 0.0  # s, wall; 0 = off
    reference_thread: bool = False
    realtime_priority: int = 0

    @classmethod
    def from_config(
        cls, cfg: NodeConfig, period: float, sim_time: bool
    ) -> tuple[SchedulerSettings, list[str]]:
        """The settings for ``cfg`` on the sim or wall clock, and a warning for each parameter
        that is set but does not apply."""
        warnings = []
        lead = cfg.prewarm_lead
        if lead > 0 and sim_time:
            warnings.append("prewarm_lead is for the wall clock; ignored under use_sim_time")
            lead = 0.0
        if 0 < lead <= PREWARM_MARGIN:
            warnings.append(
                f"prewarm_lead {lead} s is within the {PREWARM_MARGIN} s margin before a tick in "
                "which no prewarm starts: it never runs"
            )
        guard = cfg.reference_guard
        if guard > 0 and (sim_time or cfg.reference_thread):
            warnings.append(
                "reference_guard is for the wall clock with references on the executor thread; "
                "ignored under use_sim_time or reference_thread"
            )
            guard = 0.0
        wait = cfg.lockstep_reference_wait if sim_time else 0.0
        settings = cls(
            period=period,
            sim_time=sim_time,
            prewarm_lead=lead,
            reference_guard=guard,
            lockstep_reference_wait=wait,
            lockstep_first_window_wait=cfg.lockstep_first_window_wait if wait > 0 else 0.0,
            reference_thread=cfg.reference_thread,
            realtime_priority=cfg.realtime_priority,
        )
        return settings, warnings


class TickScheduler:
    """The tick and everything timed around it, for one :class:`PolicyController`.

    ``publish(command, now, mode)`` sends a command; ``command_readers()`` is the number of matched
    ``/joint_command`` readers (a lockstep instant is not commanded into the void).
    """

    def __init__(
        self,
        ctl: PolicyController,
        settings: SchedulerSettings,
        clock: Clock,
        publish: Callable[[JointCommand, float, str], None],
        command_readers: Callable[[], int],
        log: Logger,
        stats: TickStats,
    ) -> None:
        self.ctl, self.s, self.clock, self.log, self.stats = ctl, settings, clock, log, stats
        self.publish, self.command_readers = publish, command_readers
        self.lock = threading.RLock()  # re-entered: a held tick runs from a reference's store
        self._lockstep = settings.lockstep_reference_wait > 0
        self._guard_ns = int(settings.reference_guard * 1e9)
        self._prewarm_window_ns = (int(PREWARM_MARGIN * 1e9), int(settings.prewarm_lead * 1e9))
        self._prewarmed_tick = -1  # stats.ticks when the last prewarm ran: one per period
        self.prewarms = 0
        self.prewarm_misses = 0  # tracking ticks that no prewarm preceded
        self._deferred_states: deque = deque()  # (apply, args, arrival) just before a tick
        self.deferred_states = 0
        self._deferred_refs: deque = deque()  # (modality, msg, arrival) within the guard
        self.deferred_references = 0
        self._held_since: float | None = None  # monotonic s when the held tick was first held
        self.held_ticks = 0
        self.held_timeouts = 0
        self._first_window_pending = settings.lockstep_first_window_wait > 0
        # the sim-clock instant that has no command yet: the sim-time timer's first tick is a period
        # after the clock's start, so a lockstep sim standing at that instant (its start, or paused for
        # a run's start gate) would advance its first period damped
        self._unticked: float | None = 0.0 if self._lockstep else None
        self._last_ref_handled = dict.fromkeys(layout.MODALITIES, -1.0)  # monotonic s
        self._seen_transitions = 0
        self._ref_queue: queue.SimpleQueue | None = (
            queue.SimpleQueue() if settings.reference_thread else None
        )
        self._ref_worker: threading.Thread | None = None

    # ------------------------------------------------------------ the tick
    def on_timer(self) -> None:
        """The tick timer fired: tick, or in lockstep hold the tick for its window."""
        with self.lock:
            if self._lockstep and self._holds_tick(self.clock.now()):
                if self._held_since is None:
                    self._held_since = self.clock.monotonic()
                    self.held_ticks += 1
                return
            self._tick()

    def release_held_tick(self) -> None:
        """Wall-clock bound of a held tick: past it the tick runs on the reference there is. The
        first-window hold is bounded once, so that a lockstep run without references still runs;
        once a reference is stale no tick waits and the staleness rule decides (STANDBY)."""
        with self.lock:
            if self._held_since is None:
                return
            s = self.s
            bound = (
                s.lockstep_first_window_wait
                if self._awaits_first_window()
                else s.lockstep_reference_wait
            )
            if self.clock.monotonic() - self._held_since > bound:
                self.held_timeouts += 1
                self._first_window_pending = False
                self._run_held_tick()

    def _holds_tick(self, now: float) -> bool:
        """Lockstep: hold for the window of this period (a fresh reference that lags), or for the
        very first window of the active modality. Without the second, a sim paused at a clip's first
        frame gets a STANDBY command for that instant whenever its clock and robot state arrive
        before the reference node's first window, and the run starts a period late."""
        ctl = self.ctl
        if ctl.waits_for_reference(now, self.s.period):
            return True
        return (
            self._awaits_first_window()
            and ctl.sm.enabled
            and ctl.sm.state is not State.DAMPING
            and ctl.robot_state() is not None
        )

    def _awaits_first_window(self) -> bool:
        return self._first_window_pending and self.ctl.refs.get(self.ctl.modality) is None

    def _run_held_tick(self) -> None:
        self._held_since = None
        self._tick()

    def _tick(self) -> None:
        stats, ctl = self.stats, self.ctl
        c0 = stats.sample_counters()  # before t0: not in the compute time
        t0 = self.clock.perf()
        now = self.clock.now()
        res = ctl.tick(now)
        if res.command is not None:
            self.publish(res.command, now, res.state.value)
        if self._lockstep:  # an instant without a command is ticked again when inputs arrive
            self._unticked = now if res.command is None else None
        compute = self.clock.perf() - t0
        if (
            self.s.prewarm_lead > 0
            and res.state is State.TRACKING
            and self._prewarmed_tick != stats.ticks
        ):
            self.prewarm_misses += 1
        stats.record(now, compute, res.state.value, t0, c0, stats.sample_counters())
        self._log_transitions()
        sm = ctl.sm
        if sm.refusals and sm.state is State.STANDBY and "refused" in sm.reason:
            self.log.warn(sm.reason, throttle_duration_sec=1.0)
        while self._deferred_states:  # the states that arrived just before this tick
            apply, args, arrived = self._deferred_states.popleft()
            self.deferred_states += 1
            apply(args, arrived)
        while self._deferred_refs:  # what arrived within the guard, in arrival order
            self._handle_reference(*self._deferred_refs.popleft())

    def _log_transitions(self) -> None:
        sm = self.ctl.sm
        fresh = min(sm.transitions - self._seen_transitions, len(sm.history))
        for tr in list(sm.history)[len(sm.history) - fresh :] if fresh > 0 else []:
            text = f"{tr.source.value} -> {tr.target.value}: {tr.reason}"
            if tr.target is State.DAMPING:
                self.log.error(text)
            else:
                self.log.info(text)
        self._seen_transitions = sm.transitions

    def _tick_due_within(self, ns: int) -> bool:
        due = self.clock.until_tick_ns()
        return due is not None and due < ns

    def _tick_unticked_instant(self) -> None:
        """Lockstep: tick the instant that has no command yet once the robot state is there and —
        enabled — the fresh reference of the active modality too (so which command it gets does not
        depend on which input came first), and ``/joint_command`` has a reader (a command published
        before the sim's reader matched would be lost). A standing lockstep sim re-sends its state
        every 0.5 s, so this is retried."""
        now = self.clock.now()
        if self._unticked is None or now != self._unticked or self._held_since is not None:
            return
        ctl = self.ctl
        if ctl.robot_state() is None:
            return
        if ctl.sm.enabled and ctl.fresh_reference(ctl.modality, now) is None:
            return
        if self.command_readers() == 0:
            return
        self._unticked = None
        self.on_timer()

    # ---------------------------------------------------------- robot state
    def on_joint_state(self, names, position, velocity) -> None:
        with self.lock:
            self._apply_or_defer(self._apply_joint_state, (names, position, velocity))

    def on_imu(self, orientation_xyzw, angular_velocity) -> None:
        with self.lock:
            self._apply_or_defer(self._apply_imu, (orientation_xyzw, angular_velocity))

    def on_odometry(self, position, orientation_xyzw) -> None:
        """The robot pelvis pose from odometry (a policy with the anchor position error reads it at
        its next tick; it does not trigger one)."""
        with self.lock:
            err = self.ctl.on_odometry(position, orientation_xyzw, self.clock.now())
        if err:
            self.log.warn(f"dropped: {err}", throttle_duration_sec=1.0)

    def _apply_or_defer(self, apply, args) -> None:
        """Apply a robot-state message now, or (prewarm) right after the tick when it arrives less
        than PRECOMPUTE_MARGIN_NS before it, so that the tick always finds its state's work done."""
        now = self.clock.now()
        if self.s.prewarm_lead > 0 and self._tick_due_within(PRECOMPUTE_MARGIN_NS):
            self._deferred_states.append((apply, args, now))
            return
        apply(args, now)

    def _apply_joint_state(self, args, now: float) -> None:
        self._state_applied(self.ctl.on_joint_state(*args, now))

    def _apply_imu(self, args, now: float) -> None:
        self._state_applied(self.ctl.on_imu(*args, now))

    def _state_applied(self, err: str) -> None:
        if err:
            self.log.warn(f"dropped: {err}", throttle_duration_sec=1.0)
        self._tick_unticked_instant()
        if self.s.prewarm_lead > 0:
            self._ahead_of_tick()

    def _ahead_of_tick(self) -> None:
        """On a state message within ``prewarm_lead`` before the tick's due time: the first one (at
        least PREWARM_MARGIN before) prewarms, once per period; later ones (at least
        PRECOMPUTE_MARGIN_NS before) precompute their state's fall check and proprioception, which
        the tick uses if no newer state arrives (PolicyController.precompute)."""
        due = self.clock.until_tick_ns()
        lo, hi = self._prewarm_window_ns
        if due is None or not PRECOMPUTE_MARGIN_NS < due <= hi:
            return
        if self._prewarmed_tick != self.stats.ticks and due > lo:
            t0 = self.clock.perf()
            if self.ctl.prewarm(self.clock.now()):
                self._prewarmed_tick = self.stats.ticks
                self.prewarms += 1
                self.stats.record_prewarm(t0)
                return
        self.ctl.precompute(self.clock.now())

    # ----------------------------------------------------------- references
    def on_serialized_reference(self, modality: str, data: bytes) -> None:
        """A serialized reference: stashed as it is when no tick uses its modality, or (wall clock)
        when one of the same modality was handled less than half a period ago, so that a flood is
        parsed at most once per half period; else decoded (``ctl.decode``) and handled."""
        now = self.clock.now()
        with self.lock:
            if self.ctl.stash_if_inactive(modality, data, now):
                return
            t = self.clock.monotonic()
            if not self.s.sim_time and t - self._last_ref_handled[modality] < 0.5 * self.s.period:
                self.ctl.stash(modality, data, now)
                return
            self._last_ref_handled[modality] = t
        self.on_reference(modality, self.ctl.decode(modality, data))

    def on_reference(self, modality: str, msg) -> None:
        """A reference message: to the worker thread, deferred past a tick due within the guard, or
        handled now."""
        now = self.clock.now()
        if self._ref_queue is not None:
            self._ref_queue.put((modality, msg, now))  # the executor thread is free at once
        elif self._guard_ns and self._tick_due_within(self._guard_ns):
            self._deferred_refs.append(
                (modality, msg, now)
            )  # handled once the tick's command is out
            self.deferred_references += 1
        else:
            self._handle_reference(modality, msg, now)

    def _handle_reference(self, modality: str, msg, now: float) -> None:
        with self.lock:
            if self.ctl.stash_if_inactive(modality, msg, now):  # parsed only when a tick uses it
                return
        # parse, window and (encode_on_arrival) latent outside the lock: beside a tick on the worker
        prep = self.ctl.prepare_reference(modality, msg, now)
        with self.lock:  # the swap, and what the new reference unblocks
            err = self.ctl.store_reference(prep)
            if err:
                self.log.warn(f"dropped: {err}", throttle_duration_sec=1.0)
            if self._held_since is not None and not self._holds_tick(self.clock.now()):
                self._run_held_tick()
            self._tick_unticked_instant()

    # ------------------------------------------------------- worker thread
    def start(self) -> None:
        """Start the reference worker thread (``reference_thread``)."""
        if self._ref_queue is not None and self._ref_worker is None:
            self._ref_worker = threading.Thread(
                target=self._reference_worker, name="policy_references", daemon=True
            )
            self._ref_worker.start()

    def _reference_worker(self) -> None:
        """Handle references in arrival order; under realtime_priority one level below the executor
        thread (a tick due on a shared core preempts the encoder), like the middleware's threads."""
        prio = self.s.realtime_priority
        if prio > 0:
            err = realtime.set_thread_realtime(max(1, prio - 1))
            if err:
                self.log.warn(f"reference thread: {err}")
        while (item := self._ref_queue.get()) is not None:
            try:
                self._handle_reference(*item)
            except Exception as e:  # noqa: BLE001 - a bad message must not end the thread; it is logged
                self.log.error(
                    f"reference thread: {type(e).__name__}: {e}", throttle_duration_sec=1.0
                )

    def stop(self, timeout: float = 1.0) -> None:
        """Stop the reference worker once it has handled what is queued (at most ``timeout`` s)."""
        if self._ref_worker is not None:
            self._ref_queue.put(None)
            self._ref_worker.join(timeout=timeout)
            self._ref_worker = None

    def shutdown(self, timing_log: str = "") -> None:
        """Stop the worker, leave the robot damped rather than holding the last target, and write
        the timing log."""
        self.stop()
        ctl = self.ctl
        if ctl.sm.state is not State.WAIT:
            try:
                self.publish(ctl.runner.damping_command(), self.clock.now(), "DAMPING")
            except Exception:  # noqa: BLE001 - the context may already be shutting down
                pass
        if timing_log:
            self.stats.save(
                timing_log,
                modality=ctl.modality,
                dropped_references=ctl.dropped_references,
                invalid_inputs=ctl.invalid_inputs,
            )
