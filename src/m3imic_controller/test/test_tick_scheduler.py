"""The policy node's scheduling without ROS: the test drives every clock (no sleeps).

A real ``PolicyController`` on the random-weights test artifact, a fake clock (node time,
monotonic time, the tick timer's time to its next call) and a recording publisher stand in for
the node; each test feeds the events a node would get and checks what the scheduler did.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("m3imic_msgs.msg", reason="m3imic_msgs not built/sourced")

from m3imic_controller import testing  # noqa: E402
from m3imic_controller.controller import ControllerConfig, PolicyController  # noqa: E402
from m3imic_controller.node_config import NodeConfig  # noqa: E402
from m3imic_controller.tick_scheduler import (  # noqa: E402
    PREWARM_MARGIN,
    SchedulerSettings,
    TickScheduler,
)
from m3imic_controller.tick_stats import TickStats  # noqa: E402
from m3imic_core import robot  # noqa: E402

DT = 0.02
MS = 1_000_000  # ns
NAMES = list(robot.JOINT_NAMES)


class FakeClock:
    def __init__(self, t: float = 1.0) -> None:
        self.t, self.mono, self.due_ns, self.perf_t = t, 100.0, 20 * MS, 0.0

    def now(self) -> float:
        return self.t

    def monotonic(self) -> float:
        return self.mono

    def until_tick_ns(self) -> int | None:
        return self.due_ns

    def perf(self) -> float:
        return self.perf_t


class FakeLog:
    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def info(self, message: str, **kw) -> None:
        self.lines.append(("info", message))

    def warn(self, message: str, **kw) -> None:
        self.lines.append(("warn", message))

    def error(self, message: str, **kw) -> None:
        self.lines.append(("error", message))


class Rig:
    """A scheduler around a controller that tracks from its first tick (no ramp, enabled)."""

    def __init__(self, runner, t: float = 1.0, timing_log: bool = False, ctl_kw=None, **settings):
        kw = {"ramp_duration": 0.0, "auto_enable": True, **(ctl_kw or {})}
        self.ctl = PolicyController(runner, ControllerConfig(**kw), "robot", t)
        self.clock = FakeClock(t)
        self.published: list[tuple[float, str, object]] = []
        self.readers = 1
        self.log = FakeLog()
        self.s = TickScheduler(
            self.ctl,
            SchedulerSettings(period=DT, **settings),
            self.clock,
            publish=lambda cmd, now, mode: self.published.append((now, mode, cmd)),
            command_readers=lambda: self.readers,
            log=self.log,
            stats=TickStats(100, DT, timing_log),
        )

    def state(self, q=None) -> None:
        q = robot.DEFAULT_JOINT_POS if q is None else q
        self.s.on_joint_state(NAMES, q, np.zeros(29))
        self.s.on_imu((0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0))

    def ref(self, stamp: float | None = None) -> None:
        t = self.clock.t if stamp is None else stamp
        self.s.on_reference(
            "robot", testing.robot_reference_msg(t, np.tile(robot.DEFAULT_JOINT_POS, (10, 1)))
        )

    def period(self, n: int = 1, state: bool = True, ref: bool = True) -> None:
        """``n`` periods of: the clock at the tick, state and reference, the tick."""
        for _ in range(n):
            self.clock.t += DT
            self.clock.mono += DT
            if state:
                self.state()
            if ref:
                self.ref()
            self.s.on_timer()

    def modes(self) -> list[str]:
        return [mode for _, mode, _ in self.published]


def tracking(rig: Rig) -> Rig:
    rig.state()
    rig.ref()
    rig.s.on_timer()
    assert rig.modes() == ["TRACKING"]
    return rig


# ------------------------------------------------------------------ prewarm
def test_prewarm_runs_once_per_period_on_the_state_nearest_before_the_tick(runner, monkeypatch):
    rig = tracking(Rig(runner, prewarm_lead=0.006))
    misses = rig.s.prewarm_misses  # (the first tick had no prewarm before it)
    calls = []
    for name in ("prewarm", "precompute"):
        orig = getattr(rig.ctl, name)
        monkeypatch.setattr(
            rig.ctl, name, lambda now, name=name, orig=orig: calls.append(name) or orig(now)
        )
    rig.clock.t += DT
    rig.ref()
    for due in (15, 10, 5, 2):  # a 200 Hz state stream; the window is (0.3 ms, 6 ms]
        rig.clock.due_ns = due * MS
        rig.state()
    # the first state message in the window (the joint state at 5 ms) ran the network; the later
    # ones (its IMU message, both at 2 ms) only precomputed their state's fall check and proprioception
    assert calls == ["prewarm", "precompute", "precompute", "precompute"]
    assert rig.s.prewarms == 1
    rig.s.on_timer()
    assert rig.s.prewarm_misses == misses and rig.modes()[-1] == "TRACKING"

    # a period without a state message in the window: the tick runs unwarmed, and is counted
    rig.clock.t += DT
    rig.clock.due_ns = 15 * MS
    rig.state()
    rig.ref()
    rig.s.on_timer()
    assert rig.s.prewarms == 1 and rig.s.prewarm_misses == misses + 1


def test_prewarm_only_while_tracking_and_not_within_the_margin(runner):
    rig = Rig(runner, prewarm_lead=0.006)
    rig.clock.due_ns = 5 * MS
    rig.state()  # WAIT: nothing to warm
    assert rig.s.prewarms == 0
    tracking(rig)
    rig.clock.t += DT
    rig.ref()
    rig.clock.due_ns = int(PREWARM_MARGIN * 1e9) - 1  # too close to the tick for a forward pass
    rig.state()
    assert rig.s.prewarms == 0


def test_a_state_just_before_the_tick_is_applied_after_it(runner):
    rig = tracking(Rig(runner, prewarm_lead=0.006))
    q_old = robot.DEFAULT_JOINT_POS.copy()
    q_new = q_old + 0.01
    rig.clock.t += DT
    rig.ref()
    rig.clock.due_ns = 2 * MS
    rig.state(q_old)
    rig.clock.due_ns = MS // 10  # 0.1 ms before the tick: later than the precompute margin
    rig.state(q_new)
    np.testing.assert_array_equal(rig.ctl.robot_state().joint_pos, q_old)  # not applied yet
    rig.s.on_timer()  # the tick samples the state whose work was done ahead ...
    assert rig.s.deferred_states == 2  # (joint state and IMU)
    np.testing.assert_array_equal(rig.ctl.robot_state().joint_pos, q_new)  # ... then the new one


def test_without_prewarm_no_state_waits(runner):
    rig = tracking(Rig(runner))
    rig.clock.due_ns = MS // 10
    rig.state(robot.DEFAULT_JOINT_POS + 0.01)
    assert rig.s.deferred_states == 0
    np.testing.assert_array_equal(rig.ctl.robot_state().joint_pos, robot.DEFAULT_JOINT_POS + 0.01)


# ---------------------------------------------------------- reference guard
def test_reference_guard_defers_a_reference_due_before_the_tick_and_loses_none(runner):
    """A guard of 19 ms in a 20 ms period: every window waits for the tick before it, and the
    node tracks on them without falling back to STANDBY."""
    rig = tracking(Rig(runner, reference_guard=0.019, ctl_kw={"reference_timeout": 0.1}))
    for _ in range(50):
        rig.clock.t += DT
        rig.clock.due_ns = 10 * MS  # the window arrives 10 ms before its tick
        stamp_before = rig.ctl.refs["robot"].stamp
        rig.ref()
        assert rig.ctl.refs["robot"].stamp == stamp_before  # not handled yet
        rig.state()
        rig.s.on_timer()
        assert rig.ctl.refs["robot"].stamp == pytest.approx(rig.clock.t)  # right after the tick
    assert rig.s.deferred_references == 50
    assert rig.modes()[1:] == ["TRACKING"] * 50
    rig.clock.t += DT
    rig.clock.due_ns = 19 * MS + MS // 2  # outside the guard: handled at once
    rig.ref()
    assert rig.s.deferred_references == 50
    assert rig.ctl.refs["robot"].stamp == pytest.approx(rig.clock.t)


# --------------------------------------------------------- flood coalescing
def test_a_reference_flood_is_parsed_at_most_once_per_half_period(runner):
    rig = tracking(Rig(runner))
    t0 = rig.clock.t
    msgs = [
        testing.robot_reference_msg(
            rig.clock.t + 0.001 * k, np.tile(robot.DEFAULT_JOINT_POS, (10, 1))
        )
        for k in range(1, 4)
    ]
    rig.clock.mono += DT
    rig.s.on_serialized_reference("robot", msgs[0])  # (ctl.decode: identity without ROS)
    assert rig.ctl.refs["robot"].stamp == pytest.approx(rig.clock.t + 0.001)
    rig.clock.mono += 0.002
    rig.s.on_serialized_reference("robot", msgs[1])
    rig.s.on_serialized_reference("robot", msgs[2])  # both within half a period: kept unparsed
    assert rig.ctl.superseded_references == 1
    rig.clock.t += 0.003
    assert rig.ctl.stashed_references == 2
    assert rig.ctl.fresh_reference("robot", rig.clock.t).stamp == pytest.approx(t0 + 0.003)


def test_on_the_sim_clock_every_reference_is_parsed(runner):
    rig = tracking(Rig(runner, sim_time=True))
    before = rig.ctl.stashed_references
    for k in range(3):
        rig.s.on_serialized_reference(
            "robot",
            testing.robot_reference_msg(
                rig.clock.t, np.tile(robot.DEFAULT_JOINT_POS, (10, 1)), frame_index=k
            ),
        )
    assert rig.ctl.stashed_references == before


# ------------------------------------------------------------------ lockstep
def lockstep(runner, wait=0.5, first=0.0, **ctl_kw) -> Rig:
    return Rig(
        runner,
        sim_time=True,
        lockstep_reference_wait=wait,
        lockstep_first_window_wait=first,
        ctl_kw=ctl_kw,
    )


def test_lockstep_holds_a_tick_until_its_window_arrives(runner):
    rig = tracking(lockstep(runner))
    rig.clock.t += DT
    rig.state()
    rig.s.on_timer()  # the reference is a period old: held, nothing published (the sim waits)
    assert len(rig.published) == 1 and rig.s.held_ticks == 1
    rig.clock.mono += 0.3
    rig.s.release_held_tick()  # within the wait
    assert len(rig.published) == 1
    rig.ref()  # the window for this tick: the held tick runs on it
    assert rig.modes() == ["TRACKING", "TRACKING"] and rig.published[-1][0] == rig.clock.t
    assert rig.s.held_timeouts == 0


def test_each_held_tick_is_bounded_and_a_stale_reference_holds_none(runner):
    """The reference stream stops: every tick while it is still fresh (ages 0.02, 0.04, 0.06 s
    against reference_timeout 0.07 s) is held for the wait and then runs; after that no tick
    waits, and the policy leaves TRACKING once the held reference is too old."""
    rig = tracking(lockstep(runner, wait=2.0, reference_timeout=0.07, reference_hold_timeout=0.2))
    for k in range(1, 4):
        rig.clock.t += DT
        rig.state()
        rig.s.on_timer()
        assert rig.s.held_ticks == k and len(rig.published) == k
        rig.clock.mono += 1.99
        rig.s.release_held_tick()  # within the wait: still held
        assert len(rig.published) == k
        rig.clock.mono += 0.02
        rig.s.release_held_tick()
        assert rig.s.held_timeouts == k and len(rig.published) == k + 1
    rig.period(10, ref=False)  # stale from now on: ticks run at once
    assert rig.s.held_ticks == 3 and len(rig.published) == 14
    assert rig.modes()[-1] == "STANDBY"


def test_first_window_wait_holds_the_first_tick_once(runner):
    rig = lockstep(runner, first=2.0)
    rig.state()
    rig.s.on_timer()  # robot state but no window yet: held for the first window
    assert rig.published == [] and rig.s.held_ticks == 1
    rig.clock.mono += 1.0
    rig.s.release_held_tick()  # the first-window bound (2 s) applies, not the reference wait
    assert rig.published == []
    rig.ref()
    assert rig.modes() == ["TRACKING"]  # the first command tracks instead of a STANDBY instant

    # without any window the hold runs out once, and later ticks do not wait
    rig = lockstep(runner, first=2.0)
    rig.state()
    rig.s.on_timer()
    rig.clock.mono += 2.01
    rig.s.release_held_tick()
    assert rig.modes() == ["STANDBY"] and rig.s.held_timeouts == 1
    rig.period(1, ref=False)
    assert rig.modes() == ["STANDBY", "STANDBY"] and rig.s.held_ticks == 1

    # and without the first-window wait the first tick commands STANDBY at once
    rig = lockstep(runner)
    rig.state()
    rig.s.on_timer()
    assert rig.modes() == ["STANDBY"]


def test_the_clock_start_is_ticked_once_its_inputs_and_a_reader_are_there(runner):
    """Lockstep: the sim stands at t = 0 until it gets a command; the timer's first call is a
    period later, so the node ticks the instant itself — with the robot state, the (enabled)
    reference, and a matched command reader."""
    rig = Rig(runner, t=0.0, sim_time=True, lockstep_reference_wait=0.5)
    rig.readers = 0
    rig.state()
    rig.ref()
    assert rig.published == []  # nobody would receive it
    rig.readers = 1
    rig.state()  # the standing sim re-sends its state
    assert rig.modes() == ["TRACKING"] and rig.published[0][0] == 0.0
    rig.state()
    assert len(rig.published) == 1  # once
    rig2 = Rig(runner, t=0.0, sim_time=True, lockstep_reference_wait=0.5)
    rig2.state()  # enabled: waits for the reference, so the instant does not depend on input order
    assert rig2.published == []


# ------------------------------------------------------- reference thread
def test_reference_thread_handles_references_in_arrival_order(runner):
    rig = Rig(runner, reference_thread=True)
    rig.s.start()
    stamps = [rig.clock.t + 0.001 * k for k in range(1, 6)]
    for k, t in enumerate(stamps):
        rig.s.on_reference(
            "robot",
            testing.robot_reference_msg(
                t, np.tile(robot.DEFAULT_JOINT_POS, (10, 1)), frame_index=k + 1
            ),
        )
    rig.s.stop(timeout=60.0)
    assert rig.ctl.refs["robot"].stamp == pytest.approx(stamps[-1])
    assert rig.ctl.dropped_references == 0  # none out of order


# ---------------------------------------------------------- settings, log
@pytest.mark.parametrize(
    "values, sim_time, words",
    [
        ({"prewarm_lead": 0.005}, True, "prewarm_lead is for the wall clock"),
        ({"prewarm_lead": 0.0005}, False, "it never runs"),
        ({"reference_guard": 0.003}, True, "reference_guard is for the wall clock"),
        ({"reference_guard": 0.003, "reference_thread": True}, False, "ignored under"),
    ],
)
def test_settings_that_do_not_apply_are_switched_off_with_a_warning(values, sim_time, words):
    s, warnings = SchedulerSettings.from_config(NodeConfig(**values), DT, sim_time)
    assert any(words in w for w in warnings), warnings
    if sim_time:
        assert s.prewarm_lead == 0.0 and s.reference_guard == 0.0
    if values.get("reference_thread"):
        assert s.reference_guard == 0.0


def test_lockstep_waits_apply_only_on_the_sim_clock():
    cfg = NodeConfig(lockstep_reference_wait=0.8, lockstep_first_window_wait=5.0)
    wall, _ = SchedulerSettings.from_config(cfg, DT, False)
    sim, _ = SchedulerSettings.from_config(cfg, DT, True)
    assert (wall.lockstep_reference_wait, wall.lockstep_first_window_wait) == (0.0, 0.0)
    assert (sim.lockstep_reference_wait, sim.lockstep_first_window_wait) == (0.8, 5.0)
    first_only, _ = SchedulerSettings.from_config(
        NodeConfig(lockstep_first_window_wait=5.0), DT, True
    )
    assert first_only.lockstep_first_window_wait == 0.0  # needs lockstep_reference_wait


def test_transitions_are_logged_damping_as_an_error(runner):
    rig = tracking(Rig(runner))
    rig.ctl.set_estop(rig.clock.t, "service", True)
    rig.period(1)
    infos = [t for lvl, t in rig.log.lines if lvl == "info"]
    errors = [t for lvl, t in rig.log.lines if lvl == "error"]
    assert "WAIT -> RAMP" in infos[0] and any("STANDBY -> TRACKING" in t for t in infos)
    assert errors and "-> DAMPING" in errors[0]


# ---------------------------------------------------- status, diagnostics
def test_status_and_diagnostics_report_the_schedulers_counters(runner):
    from m3imic_controller import status_report

    rig = tracking(lockstep(runner, wait=0.5))
    rig.clock.t += DT
    rig.state()
    rig.s.on_timer()  # held
    rig.clock.mono += 0.6
    rig.s.release_held_tick()  # ran out
    s = status_report.status_report(rig.s, rig.clock.t)
    assert (s.state, s.modality, s.ticks, s.missed_ticks) == ("TRACKING", "robot", 2, 0)
    assert s.reference_age == pytest.approx(DT)
    assert "1 ticks held for a lagging reference (lockstep_reference_wait), 1 ran out" in s.message
    assert set(s.message_fields()) == set(vars(s)) - {"stamp"}
    level, text, values = status_report.diagnostics(rig.s, s, "events", 0.005)
    assert level == "OK" and text.startswith("TRACKING")
    assert values["reference_thread"] == "False" and values["executor"] == "events"
    assert values["gil_switch_interval"] == "0.005000" and values["prewarms"] == "0"

    rig = Rig(runner)  # before any reference: -1, and WARN while waiting for the robot state
    s = status_report.status_report(rig.s, rig.clock.t)
    assert s.reference_age == -1.0 and s.reference_latency == -1.0
    assert status_report.diagnostics(rig.s, s, "single_threaded", 0.005)[0] == "WARN"
    rig.ctl.set_estop(rig.clock.t, "service", True)
    s = status_report.status_report(rig.s, rig.clock.t)
    assert status_report.diagnostics(rig.s, s, "single_threaded", 0.005)[0] == "ERROR"


def test_shutdown_leaves_the_robot_damped_and_writes_the_timing_log(runner, tmp_path):
    rig = tracking(Rig(runner, timing_log=True))
    rig.period(3)
    path = tmp_path / "timing.npz"
    rig.s.shutdown(str(path))
    t, mode, cmd = rig.published[-1]
    assert mode == "DAMPING" and not np.any(cmd.kp) and np.all(cmd.kd > 0)
    z = np.load(path)
    assert len(z["compute"]) == 4 and list(z["state"]) == ["TRACKING"] * 4
    assert str(z["modality"]) == "robot"

    rig = Rig(runner)  # nothing commanded yet (WAIT): nothing to damp
    rig.s.shutdown()
    assert rig.published == []
