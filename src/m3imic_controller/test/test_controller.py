"""The whole controller without ROS: what it commands in each state and across transitions."""

import numpy as np
import pytest
import torch

pytest.importorskip("m3imic_msgs.msg", reason="m3imic_msgs not built/sourced")

from m3imic_controller import testing  # noqa: E402
from m3imic_controller.controller import ControllerConfig, PolicyController  # noqa: E402
from m3imic_controller.policy_runner import PolicyRunner  # noqa: E402
from m3imic_controller.state_machine import State  # noqa: E402
from m3imic_core import robot  # noqa: E402

DT = 0.02
NAMES = list(robot.JOINT_NAMES)
LO, HI = robot.SOFT_JOINT_LIMITS[:, 0], robot.SOFT_JOINT_LIMITS[:, 1]
EE_POS, EE_QUAT = None, None


def ref_msg(modality, t, q=None):
    global EE_POS, EE_QUAT
    if modality == "robot":
        return testing.robot_reference_msg(
            t, np.tile(robot.DEFAULT_JOINT_POS if q is None else q, (10, 1))
        )
    if modality == "human":
        return testing.human_reference_msg(t, np.zeros((10, 21, 3)))
    if EE_POS is None:
        EE_POS, EE_QUAT = testing.default_ee_pose()
    return testing.ee_reference_msg(t, np.tile(EE_POS, (10, 1, 1)), np.tile(EE_QUAT, (10, 1, 1)))


class Loop:
    """Feeds a controller a robot state (held where it is told) and references, one tick at a time."""

    def __init__(self, ctl: PolicyController, q=None, quat=(0.0, 0.0, 0.0, 1.0)):
        self.ctl, self.t, self.commands, self.states = ctl, 0.0, [], []
        self.q = robot.DEFAULT_JOINT_POS.copy() if q is None else np.asarray(q, float)
        self.quat = quat
        self.refs: set[str] = set()

    def step(self, n=1):
        for _ in range(n):
            self.ctl.on_joint_state(NAMES, self.q, np.zeros(29), self.t)
            self.ctl.on_imu(self.quat, (0.0, 0.0, 0.0), self.t)
            for m in self.refs:
                assert self.ctl.on_reference(m, ref_msg(m, self.t), self.t) == ""
            res = self.ctl.tick(self.t)
            self.commands.append(res.command)
            self.states.append(res.state)
            if res.command is not None:
                c = res.command
                assert all(
                    np.all(np.isfinite(getattr(c, f)))
                    for f in ("position", "velocity", "effort", "kp", "kd")
                )
                if c.kp.any():
                    assert np.all(c.position >= LO - 1e-12) and np.all(c.position <= HI + 1e-12)
            self.t += DT
        return self

    def positions(self):
        return np.array([c.position for c in self.commands if c is not None])


def make(runner, modality="robot", **kw):
    kw.setdefault("ramp_duration", 1.0)
    kw.setdefault("auto_enable", True)
    return PolicyController(runner, ControllerConfig(**kw), modality=modality)


def test_ramp_interpolates_from_the_measured_pose_to_default(runner):
    q0 = robot.DEFAULT_JOINT_POS + 0.4 * np.sign(np.sin(np.arange(29)))
    loop = Loop(make(runner), q=np.clip(q0, LO, HI))
    loop.step(60)
    P = loop.positions()
    np.testing.assert_allclose(P[0], np.clip(q0, LO, HI), atol=1e-12)  # starts where the robot is
    np.testing.assert_allclose(P[-1], robot.DEFAULT_JOINT_POS, atol=1e-12)
    assert loop.states[0] is State.RAMP and loop.states[-1] is State.STANDBY
    assert np.abs(np.diff(P, axis=0)).max() < 0.4 * 1.5 / 50 + 1e-9  # smoothstep over 50 ticks


def test_tracking_blends_in_and_stale_reference_blends_back_to_standby(runner):
    ctl = make(runner, blend_duration=0.5)
    loop = Loop(ctl).step(60)
    assert ctl.sm.state is State.STANDBY
    loop.refs = {"robot"}
    loop.step(60)
    assert ctl.sm.state is State.TRACKING
    loop.refs = set()
    loop.step(1)
    n_track = len(loop.commands)
    loop.step(15)  # older than reference_timeout (0.2 s): held while tracking ...
    assert ctl.sm.state is State.TRACKING and ctl.held_reference_ticks > 0
    loop.step(45)  # ... up to reference_hold_timeout (1 s), then STANDBY
    last = ctl.sm.history[-1]
    assert ctl.sm.state is State.STANDBY and last.source is State.TRACKING
    assert last.reason.startswith("reference stale: the newest /reference/robot is 1.0"), (
        last.reason
    )
    loop.step(40)
    P = loop.positions()
    np.testing.assert_allclose(P[-1], robot.DEFAULT_JOINT_POS, atol=1e-12)
    assert np.abs(np.diff(P, axis=0)).max() < 0.05
    assert n_track > 0


def test_zero_length_ramp_tracks_from_the_first_tick(runner):
    """ramp_duration 0 (a robot reset to the clip's first pose): WAIT -> RAMP -> STANDBY -> TRACKING on
    the first tick with state and a fresh reference, not one transition per tick towards the default pose."""
    ctl = make(runner, ramp_duration=0.0, blend_duration=0.0)
    loop = Loop(ctl)
    loop.t = 1.0  # (a zero stamp is "unstamped")
    loop.refs = {"robot"}
    loop.step(1)
    assert loop.states == [State.TRACKING]
    assert [(t.source, t.target) for t in ctl.sm.history] == [
        (State.WAIT, State.RAMP),
        (State.RAMP, State.STANDBY),
        (State.STANDBY, State.TRACKING),
    ]
    # ... while a ramp that takes time still ramps first
    ctl = make(runner, ramp_duration=1.0)
    loop = Loop(ctl)
    loop.t = 1.0
    loop.refs = {"robot"}
    loop.step(1)
    assert loop.states == [State.RAMP]


def test_waits_for_reference_only_when_enabled_and_the_reference_lags_but_is_fresh(runner):
    ctl = make(runner, ramp_duration=0.0)
    assert not ctl.waits_for_reference(0.0, DT)  # no reference at all: nothing to wait for
    loop = Loop(ctl)
    loop.t = 1.0
    loop.refs = {"robot"}
    loop.step(5)
    t_ref = loop.t - DT  # the newest reference's stamp
    assert not ctl.waits_for_reference(t_ref, DT)  # the window for this tick is there
    assert ctl.waits_for_reference(t_ref + DT, DT)  # one period behind
    assert ctl.waits_for_reference(t_ref + 0.2, DT)  # still fresh (reference_timeout 0.2 s)
    assert not ctl.waits_for_reference(t_ref + 0.25, DT)  # stale: STANDBY decides, nobody waits
    ctl.disable(loop.t)
    assert not ctl.waits_for_reference(t_ref + DT, DT)
    ctl.enable(loop.t)
    ctl.set_estop(loop.t, "service", True)
    assert not ctl.waits_for_reference(t_ref + DT, DT)


def test_far_reference_is_refused_not_snapped_to(runner):
    ctl = make(runner)
    loop = Loop(ctl).step(60)
    q = robot.DEFAULT_JOINT_POS.copy()
    q[3] += 1.0  # left knee 1 rad away
    for _ in range(10):
        ctl.on_reference("robot", ref_msg("robot", loop.t, q), loop.t)
        loop.step()
    assert ctl.sm.state is State.STANDBY and "left_knee_joint" in ctl.sm.reason
    np.testing.assert_allclose(loop.positions()[-1], robot.DEFAULT_JOINT_POS)


def test_modality_switch_blends_instead_of_jumping(switch_artifact_path):
    """The switch artifact's modalities differ by 1.0 in every action (0.55 rad at the hips)."""

    def max_step_across_switch(blend):
        r = PolicyRunner.load(switch_artifact_path)
        ctl = make(r, modality="robot", modality_blend_duration=blend)
        loop = Loop(ctl).step(60)
        loop.refs = {"robot", "human", "ee"}
        loop.step(60)
        assert ctl.sm.state is State.TRACKING
        before = len(loop.commands)
        ok, msg = ctl.set_modality("human", loop.t)
        assert ok, msg
        loop.step(60)
        assert ctl.modality == "human" and ctl.sm.state is State.TRACKING
        P = np.array([c.position for c in loop.commands[before - 1 :]])
        return np.abs(np.diff(P, axis=0)).max()

    assert max_step_across_switch(0.0) > 0.3  # a snap jumps (the test can fail)
    assert max_step_across_switch(0.5) < 0.05  # 0.55 rad spread over 25 ticks


def test_switch_without_a_fresh_reference_is_refused_while_tracking(runner):
    ctl = make(runner)
    loop = Loop(ctl).step(60)
    loop.refs = {"robot"}
    loop.step(5)
    ok, msg = ctl.set_modality("ee", loop.t)
    assert not ok and "/reference/ee" in msg and ctl.modality == "robot"
    assert not ctl.set_modality("dance", loop.t)[0]


def test_estop_commands_damping(runner):
    ctl = make(runner)
    loop = Loop(ctl).step(60)
    ctl.set_estop(loop.t, "service", True)
    loop.step(2)
    c = loop.commands[-1]
    assert ctl.sm.state is State.DAMPING and not c.kp.any() and np.all(c.kd > 0)
    ok, _ = ctl.set_estop(loop.t, "service", False)
    assert ok and ctl.sm.state is State.RAMP


def test_fall_from_imu_tilt_and_estimated_height_damps(runner):
    ctl = make(runner)
    loop = Loop(ctl).step(60)
    assert ctl.sm.state is State.STANDBY
    s = np.sin(0.6)
    loop.quat = (s, 0.0, 0.0, np.cos(0.6))  # rolled 1.2 rad
    loop.step()
    assert ctl.sm.state is State.DAMPING and "tilted" in ctl.sm.reason
    # a pose whose legs are folded (pelvis near the feet) counts as fallen too
    st = ctl.robot_state()
    q = robot.DEFAULT_JOINT_POS.copy()
    for side in (0, 6):
        q[side + 0], q[side + 3], q[side + 4] = -2.4, 2.8, -0.8  # hip pitch, knee, ankle
    st.joint_pos, st.root_quat = q, np.array([1.0, 0, 0, 0])
    assert "height" in ctl.safety.fall(st)
    st.joint_pos = robot.DEFAULT_JOINT_POS
    assert ctl.safety.fall(st) == ""
    assert ctl.safety.kin.pelvis_height(st) == pytest.approx(robot.DEFAULT_ROOT_HEIGHT)


def test_a_precomputed_fall_check_belongs_to_its_state(runner):
    """precompute keeps the fall check with the state it was computed for: a tilted state replaced by an
    upright one before the tick does not damp, and an upright one replaced by a tilted one does."""
    ctl = make(runner)
    loop = Loop(ctl).step(60)
    assert ctl.sm.state is State.STANDBY
    s = np.sin(0.6)
    ctl.on_imu((s, 0.0, 0.0, np.cos(0.6)), (0.0, 0.0, 0.0), loop.t)  # rolled 1.2 rad
    assert ctl.precompute(loop.t) and "tilted" in ctl._fall(ctl.robot_state())
    loop.step()  # upright again before the tick
    assert ctl.sm.state is State.STANDBY
    assert ctl.precompute(loop.t)
    loop.quat = (s, 0.0, 0.0, np.cos(0.6))
    loop.step()
    assert ctl.sm.state is State.DAMPING and "tilted" in ctl.sm.reason


def test_non_finite_policy_output_holds_then_damps(runner):
    bad = PolicyRunner.load(runner.source, backend="torch")
    with torch.no_grad():
        bad.net.mlp[-1].bias[0] = float("nan")  # every action NaN from the first tick
    ctl = make(bad, max_invalid_streak=5)
    loop = Loop(ctl).step(60)
    loop.refs = {"robot"}
    loop.step(3)
    assert ctl.sm.state is State.TRACKING and ctl.invalid_inputs >= 2
    np.testing.assert_allclose(
        loop.positions()[-1], robot.DEFAULT_JOINT_POS
    )  # held the last valid action
    loop.step(5)
    assert ctl.sm.state is State.DAMPING and "invalid" in ctl.sm.reason


def test_invalid_joint_states_are_counted_and_damp_when_repeated(runner):
    ctl = make(runner, max_invalid_streak=3)
    Loop(ctl).step(60)
    names = NAMES[:-1]
    for i in range(3):
        assert "missing joints" in ctl.on_joint_state(
            names, np.zeros(28), np.zeros(28), 1.2 + i * DT
        )
    assert ctl.on_joint_state(NAMES, np.full(29, np.nan), np.zeros(29), 1.3).endswith("not finite")
    ctl.on_imu((0, 0, 0, 1), (0, 0, 0), 1.3)
    ctl.tick(1.3)
    assert ctl.sm.state is State.DAMPING and ctl.invalid_inputs == 4


@pytest.mark.parametrize(
    "field, value, words",
    [
        (
            "joint_vel",
            1e30,
            "velocity of left_hip_pitch_joint = 1e+30 rad/s is outside the plausible",
        ),
        (
            "joint_pos",
            1e30,
            "position of left_hip_pitch_joint = 1e+30 rad is outside the plausible",
        ),
        ("gyro", 1e30, "angular_velocity.x = 1e+30 rad/s is beyond the gyro's"),
    ],
)
def test_finite_but_absurd_robot_state_is_rejected_naming_the_field(runner, field, value, words):
    """1e30 joint velocities or gyro were taken as valid and gave ~1 s of saturated commands."""
    ctl = make(runner, max_invalid_streak=3)
    Loop(ctl).step(60)
    q, dq, gyro = robot.DEFAULT_JOINT_POS.copy(), np.zeros(29), np.zeros(3)
    {"joint_pos": q, "joint_vel": dq, "gyro": gyro}[field][0] = value
    why = ctl.on_joint_state(NAMES, q, dq, 1.2) + ctl.on_imu((0, 0, 0, 1), gyro, 1.2)
    assert words in why and ctl.invalid_inputs == 1
    st = ctl.robot_state()
    assert np.all(np.abs(st.joint_vel) < 100) and np.all(
        np.abs(st.ang_vel) < 100
    )  # the last valid state is kept


def test_each_state_stream_resets_only_its_own_invalid_streak(runner):
    """Valid /imu between broken /joint_states does not reset their streak (a broken joint stream still
    trips DAMPING); valid /joint_states between an attacker's broken ones keep the robot running."""
    ctl = make(runner, max_invalid_streak=3)
    loop = Loop(ctl).step(60)
    for i in range(5):  # a real publisher beside broken messages: never a trip
        t = 1.2 + i * DT
        ctl.on_joint_state(NAMES, np.full(29, np.nan), np.zeros(29), t)
        ctl.on_joint_state(NAMES, robot.DEFAULT_JOINT_POS, np.zeros(29), t)
        ctl.on_imu((0, 0, 0, 1), (0, 0, 0), t)
        ctl.tick(t)
    assert ctl.sm.state is not State.DAMPING and ctl.invalid_inputs == 5
    for i in range(3):  # only broken joint states, valid IMU: trips
        t = 1.4 + i * DT
        ctl.on_joint_state(NAMES, np.full(29, np.nan), np.zeros(29), t)
        ctl.on_imu((0, 0, 0, 1), (0, 0, 0), t)
        ctl.tick(t)
    assert ctl.sm.state is State.DAMPING and "3 invalid inputs" in ctl.sm.reason
    assert loop  # (the loop only brought it to STANDBY)


def test_a_burst_of_broken_joint_states_between_valid_ones_does_not_damp(runner):
    """A flood put ten forged /joint_states between two valid samples of a CPU-starved sim and the
    streak alone latched DAMPING on a working robot. The streak now also needs the stream's last valid
    sample to be ``invalid_streak_duration`` old; a stream that stays broken still trips."""
    ctl = make(runner, max_invalid_streak=3)
    Loop(ctl).step(60)
    t = 1.2
    ctl.on_joint_state(NAMES, robot.DEFAULT_JOINT_POS, np.zeros(29), t)
    ctl.on_imu((0, 0, 0, 1), (0, 0, 0), t)
    for i in range(50):  # 50 forged in 5 ms
        ctl.on_joint_state(NAMES, np.full(29, np.nan), np.zeros(29), t + 1e-4 * i)
    ctl.on_imu((0, 0, 0, 1), (0, 0, 0), t + 0.005)
    ctl.tick(t + 0.005)
    assert ctl.sm.state is not State.DAMPING and ctl.joints_invalid_streak == 50
    t2 = t + ctl.cfg.invalid_streak_duration + 0.001  # still broken, and no valid sample since
    ctl.on_joint_state(NAMES, np.full(29, np.nan), np.zeros(29), t2)
    ctl.on_imu((0, 0, 0, 1), (0, 0, 0), t2)
    ctl.tick(t2)
    assert ctl.sm.state is State.DAMPING and "51 invalid inputs" in ctl.sm.reason


def test_joint_states_without_velocities_are_differenced():
    """sensor_msgs/JointState allows an empty velocity array: velocities then come from positions."""
    from m3imic_controller.state_inputs import JointStateMapper

    m = JointStateMapper()
    q0 = robot.DEFAULT_JOINT_POS.copy()
    assert np.array_equal(m.map(NAMES, q0, [], 1.0)[1], np.zeros(29))  # nothing to difference yet
    q1 = q0 + 0.01
    np.testing.assert_allclose(m.map(NAMES, q1, [], 1.02)[1], np.full(29, 0.5))
    assert np.array_equal(m.map(NAMES, q1, [], 2.0)[1], np.zeros(29))  # too far apart to difference


def test_clock_jump_back_does_not_keep_an_old_reference_fresh(runner):
    """A simulator reset moves the clock back: the old time line's reference must not count as fresh."""
    ctl = make(runner)
    loop = Loop(ctl).step(60)
    loop.refs = {"robot"}
    loop.step(5)
    assert ctl.sm.state is State.TRACKING
    loop.refs, loop.t = (
        set(),
        0.1,
    )  # clock jumped back; the stored reference is stamped ~1.3 s "ahead"
    loop.step(1)
    assert ctl.fresh_reference("robot", loop.t) is None
    assert ctl.sm.state is State.STANDBY


def test_encode_in_tick_on_arrival_and_beside_the_tick_give_the_commands_of_forward(
    switch_artifact_path,
):
    """The same artifact run five ways — forward per tick (the path of artifacts without act), encode + act
    in the tick (encode_on_arrival False, the default), the same with a prewarm before every tick (the
    node's prewarm_lead), the same with the per-state work computed ahead (precompute), encode on arrival + act per tick, and encode on arrival on a second thread
    *while the tick runs* (the node's reference_thread: prepare_reference beside the tick,
    store_reference after it) — fed the same moving robot state and moving references of all three
    modalities through ramp, tracking and two blended modality switches: every command is bit-identical
    to forward's with the references fed in the same order."""
    import threading

    ee_pos, ee_quat = testing.default_ee_pose()

    def refs(t):
        s = 0.05 * np.sin(7.0 * t)  # every window differs from the last one
        return {
            "robot": testing.robot_reference_msg(t, np.tile(robot.DEFAULT_JOINT_POS + s, (10, 1))),
            "human": testing.human_reference_msg(t, np.full((10, 21, 3), s)),
            "ee": testing.ee_reference_msg(
                t, np.tile(ee_pos + s, (10, 1, 1)), np.tile(ee_quat, (10, 1, 1))
            ),
        }

    def run(mode, refs_first=True):
        use_act = mode != "forward"
        r = PolicyRunner.load(switch_artifact_path, use_act=use_act)
        assert r.use_act is use_act
        ctl = make(
            r, modality="robot", ramp_duration=0.2, blend_duration=0.2, modality_blend_duration=0.2
        )
        ctl.encode_on_arrival = mode in ("arrival", "beside")
        out, t, prewarmed, precomputed = [], 0.0, [], []
        for k in range(120):
            q = robot.DEFAULT_JOINT_POS + 0.03 * np.sin(0.3 * k + np.arange(29))
            dq = 0.1 * np.cos(0.2 * k + np.arange(29))
            imu = (0.01 * np.sin(0.1 * k), 0.0, 0.0, 1.0), (0.02, -0.01, 0.03 * np.cos(0.1 * k))
            ctl.on_joint_state(NAMES, q, dq, t)
            ctl.on_imu(*imu, t)
            msgs = refs(t) if k >= 10 else {}
            if refs_first:
                for m, msg in msgs.items():
                    assert ctl.on_reference(m, msg, t) == ""
            if mode == "precompute" and k % 3 == 0:
                # computed for a state that a newer one replaces before the tick (same reference, same last
                # action): the tick must compute its own, although the values are back to what they were
                ctl.on_joint_state(NAMES, q + 0.05, dq, t)
                ctl.on_imu((0.05, 0.0, 0.0, 1.0), imu[1], t)
                precomputed.append(ctl.precompute(t))
                ctl.on_joint_state(NAMES, q, dq, t)
                ctl.on_imu(*imu, t)
            if k in (40, 80):
                ok, msg = ctl.set_modality("human" if k == 40 else "ee", t)
                assert ok, msg
            if (
                mode == "prewarm"
            ):  # the node's prewarm_lead: the network run on these inputs just before
                prewarmed.append(ctl.prewarm(t))
            if mode == "precompute" and k % 3:  # the node, on a state message just before the tick
                precomputed.append(ctl.precompute(t))
            prepared = []
            worker = threading.Thread(
                target=lambda: prepared.extend(
                    ctl.prepare_reference(m, msg, t) for m, msg in msgs.items()
                )
            )
            if mode == "beside":
                worker.start()  # parse, window, encode on another thread while this one ticks
            res = ctl.tick(t)
            out.append((res.state, None if res.command is None else res.command.position.copy()))
            if mode == "beside":
                worker.join()
                assert all(ctl.store_reference(prep) == "" for prep in prepared)
            elif not refs_first:
                for m, msg in msgs.items():
                    assert ctl.on_reference(m, msg, t) == ""
            t += DT
        if mode == "prewarm":
            assert sum(prewarmed) > 80, (
                "prewarm ran the network on too few ticks for the comparison to mean much"
            )
        if mode == "precompute":
            assert sum(precomputed) > 100
        return ctl, out

    def same(a, b):
        assert [s for s, _ in a] == [s for s, _ in b]
        for (_, x), (_, y) in zip(a, b):
            assert (x is None and y is None) or np.array_equal(x, y)

    ctl_old, old = run("forward")
    ctl_tick, in_tick = run("tick")
    ctl_new, new = run("arrival")
    assert (
        ctl_new._latents and ctl_tick._latents and not ctl_old._latents
    )  # act ran on both act paths only
    same(new, old)
    same(in_tick, old)
    same(run("prewarm")[1], old)
    same(
        run("precompute")[1], old
    )  # fall check and proprioception computed ahead, for the same or a newer state
    states = [s for s, _ in new]
    assert states[-1] is State.TRACKING and ctl_new.modality == "ee"
    assert states.count(State.TRACKING) > 80
    P = np.array([c for s, c in new if s is State.TRACKING])
    assert (
        np.abs(np.diff(P, axis=0)).max() > 1e-3
    )  # the commands move: the comparison is not of constants
    # the references stored after each tick (what a tick sees when the encoder runs beside it)
    _, old_after = run("forward", refs_first=False)
    ctl_beside, beside = run("beside", refs_first=False)
    same(beside, old_after)
    assert ctl_beside.modality == "ee" and [s for s, _ in beside].count(State.TRACKING) > 80


def test_only_the_windows_in_use_are_encoded_on_arrival(artifact_path):
    """A reference node of another modality costs no encoder work; a switch encodes the new window."""
    r = PolicyRunner.load(artifact_path)
    calls = []
    encode = r.encode
    r.encode = lambda window, modality: calls.append(modality) or encode(window, modality)
    ctl = make(r, modality="robot")
    ctl.encode_on_arrival = True
    for m in ("robot", "human", "ee"):
        assert ctl.on_reference(m, ref_msg(m, 0.0), 0.0) == ""
    assert calls == ["robot"]
    assert ctl.set_modality("ee", 0.0)[0]  # not tracking: at once
    assert calls == ["robot", "ee"]
    assert ctl.on_reference("robot", ref_msg("robot", 0.02), 0.02) == "" and calls == [
        "robot",
        "ee",
    ]


def test_without_encode_on_arrival_the_tick_encodes_each_window_once(artifact_path):
    """encode_on_arrival False: no encoder work in the reference path (nor at a switch); the tick that
    first uses a window encodes it, a second tick on the same window reuses the latent."""
    r = PolicyRunner.load(artifact_path)
    calls = []
    encode = r.encode
    r.encode = lambda window, modality: calls.append(modality) or encode(window, modality)
    ctl = make(r, modality="robot", ramp_duration=0.0)
    assert not ctl.encode_on_arrival  # the default
    loop = Loop(ctl)
    loop.refs = {"robot", "human", "ee"}
    loop.step(3)
    assert ctl.sm.state is State.TRACKING
    n = len(calls)
    assert calls == ["robot"] * n and n >= 1  # only the tick encodes, only the active modality
    ctl.on_reference("robot", ref_msg("robot", loop.t), loop.t)
    assert (
        ctl.set_modality("ee", loop.t)[0] and len(calls) == n
    )  # neither arrival nor switch encodes
    ctl.tick(loop.t)
    assert calls[n:] == ["ee", "robot"]  # the switch's two modalities, each encoded by the tick
    ctl.tick(loop.t)
    assert len(calls) == n + 2  # the same windows: latents reused


def test_inactive_modalities_are_parsed_only_when_a_switch_needs_them(runner, monkeypatch):
    """A flood on an unused modality's topic costs a dict store per message, not a parse."""
    from m3imic_controller import reference_inputs as ri

    parsed = []
    real = ri.parse_reference
    monkeypatch.setattr(
        ri, "parse_reference", lambda m, *a, **k: parsed.append(m) or real(m, *a, **k)
    )
    ctl = make(runner, modality_blend_duration=0.2)
    loop = Loop(ctl).step(60)
    loop.refs = {"robot"}
    loop.step(20)
    assert ctl.sm.state is State.TRACKING
    parsed.clear()
    for _i in range(200):  # the human topic floods while robot is tracked
        assert ctl.on_reference("human", ref_msg("human", loop.t), loop.t) == ""
    assert parsed == [] and ctl.stashed_references == 200
    ok, why = ctl.set_modality(
        "human", loop.t
    )  # the newest stashed message is parsed for the switch
    assert ok, why
    assert parsed == ["human"]
    loop.refs = {"human", "robot"}
    loop.step(20)
    assert ctl.modality == "human" and ctl.sm.state is State.TRACKING
    assert all(np.isfinite(p).all() for p in loop.positions())


def test_a_late_tick_waits_one_tick_for_state_that_may_be_queued_behind_it(runner):
    """A node starved for longer than state_timeout sees its robot state as stale even when the stream
    is intact (the messages wait in the queue): the late tick repeats its command once, and only a
    state still stale on the next tick trips DAMPING."""
    ctl = make(runner, state_timeout=0.25)
    loop = Loop(ctl).step(60)
    assert ctl.sm.state is State.STANDBY
    last = ctl.last_command
    t = loop.t + 0.36  # the node did not run for 360 ms
    res = ctl.tick(t)
    assert res.command is last and ctl.sm.state is State.STANDBY and ctl.stale_grace_ticks == 1
    ctl.on_joint_state(
        NAMES, robot.DEFAULT_JOINT_POS, np.zeros(29), t
    )  # the queued messages, now processed
    ctl.on_imu((0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0), t)
    assert ctl.tick(t + DT).state is State.STANDBY
    # a stream that is really gone: one grace tick, then DAMPING
    t += 0.5
    ctl.tick(t)
    assert ctl.sm.state is State.STANDBY
    assert ctl.tick(t + DT).state is State.DAMPING and "robot state lost" in ctl.sm.reason
    # ticks on time with a stale state trip at once
    ctl2 = make(runner, state_timeout=0.25)
    loop2 = Loop(ctl2).step(60)
    for k in range(16):
        ctl2.tick(loop2.t + k * DT)
    assert ctl2.sm.state is State.DAMPING and ctl2.stale_grace_ticks == 0


def test_stashed_payloads_are_decoded_once_when_used_and_superseded_ones_never(runner):
    """The node stashes serialized bytes (inactive modalities, and a flood coalesced to one message per
    half period): only the newest is decoded and parsed, by the tick that needs it."""
    ctl = make(runner)
    loop = Loop(ctl).step(60)
    decoded = []

    def decode(modality, payload):
        decoded.append(payload)
        if payload == "garbage":
            raise ValueError("not a RobotReference")
        return ref_msg(modality, loop.t)

    ctl.decode = decode
    for k in range(50):
        ctl.stash("robot", f"payload {k}", loop.t)
    assert ctl.superseded_references == 49 and decoded == []
    assert ctl.fresh_reference("robot", loop.t) is not None and decoded == ["payload 49"]
    n = ctl.dropped_references
    ctl.stash("robot", "garbage", loop.t)
    ctl.fresh_reference("robot", loop.t)
    assert ctl.dropped_references == n + 1 and "undecodable" in ctl.last_problem


def test_a_reference_whose_frame_index_goes_back_is_dropped_unless_its_stamp_is_newer(runner):
    """frame_index never decreases within a stream: an older index with an older or equal stamp is a
    reordered or replayed message (dropped, counted); a restarted reference node (index 0 again, newer
    stamps) is a new stream and accepted."""
    ctl = make(runner)
    Loop(ctl).step(60)
    q = np.tile(robot.DEFAULT_JOINT_POS, (10, 1))
    assert ctl.on_reference("robot", testing.robot_reference_msg(1.2, q, frame_index=60), 1.2) == ""
    why = ctl.on_reference("robot", testing.robot_reference_msg(1.18, q, frame_index=59), 1.2)
    assert "frame_index 59 after 60" in why and ctl.drop_reasons["robot:order"] == 1
    assert (
        ctl.on_reference("robot", testing.robot_reference_msg(1.2, q, frame_index=60), 1.2) == ""
    )  # sent again
    assert (
        ctl.on_reference("robot", testing.robot_reference_msg(1.24, q, frame_index=0), 1.24) == ""
    )  # a restart
    assert ctl.refs["robot"].frame_index == 0
    # after a clock jump back (a sim reset) the old stream lies in the future: a new one is accepted
    assert (
        ctl.on_reference("robot", testing.robot_reference_msg(5.0, q, frame_index=300), 5.0) == ""
    )
    assert ctl.on_reference("robot", testing.robot_reference_msg(0.5, q, frame_index=3), 0.5) == ""


def test_status_says_which_reference_is_missing_and_the_end_to_end_latency(runner):
    ctl = make(runner, modality="ee")
    loop = Loop(ctl).step(60)  # STANDBY, enabled, nothing on /reference/ee
    assert (
        ctl.sm.reason
        == "enabled; waiting for a fresh reference (no reference received on /reference/ee)"
    )
    assert ctl.reference_latency(loop.t) == float("inf")
    msg = ref_msg("ee", loop.t)
    msg.source_latency = 0.36  # a delay-mode rig: input age + preview delay at publishing
    assert ctl.on_reference("ee", msg, loop.t) == ""
    t_pub = loop.t
    loop.step(1)
    assert ctl.sm.state is State.TRACKING
    assert ctl.reference_latency(loop.t) == pytest.approx(loop.t - t_pub + 0.36)
    loop.step(60)  # the stream stopped: held for 1 s, then STANDBY; the reason names the age
    assert (
        ctl.sm.state is State.STANDBY
        and "s old (reference_timeout 0.2 s; held while tracking up to 1 s)" in ctl.sm.reason
    )
    for bad in (float("nan"), -0.1, 1e6):
        msg = ref_msg("ee", loop.t)
        msg.source_latency = bad
        assert "source_latency" in ctl.on_reference("ee", msg, loop.t)


def test_state_age_is_the_older_of_the_newest_joints_and_imu(runner):
    """The start gate waits on it: -1 until both streams have arrived, then now - the older stamp."""
    ctl = make(runner)
    assert ctl.state_age(1.0) == -1.0
    ctl.on_joint_state(NAMES, robot.DEFAULT_JOINT_POS, np.zeros(29), 1.0)
    assert ctl.state_age(1.0) == -1.0  # joints without an IMU are no robot state
    ctl.on_imu((0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0), 0.99)
    assert ctl.state_age(1.02) == pytest.approx(0.03)
    ctl.on_imu((0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0), 1.01)
    assert ctl.state_age(1.02) == pytest.approx(0.02)  # the joints are now the older


def test_a_policy_with_the_anchor_error_waits_for_odometry_and_sees_how_far_behind_it_is(tmp_path):
    """Odometry is part of such a policy's robot state: none, no ramp; fresh, it tracks and its
    input is the reference's dead-reckoned lead (zero on the first tracked tick); stale, DAMPING."""
    path = testing.make_test_artifact(
        tmp_path / "p.safetensors", action_gain=0.5, anchor_position_error=True
    )
    runner = PolicyRunner.load(path)
    assert runner.anchor_position_error and runner.proprio_dim == 99

    def run(speed: float, ticks: int = 6, odometry: bool = True):
        ctl = make(runner, ramp_duration=0.0, blend_duration=0.0)
        loop = Loop(ctl)
        errors = []
        for _ in range(ticks):
            if odometry:
                assert ctl.on_odometry((0.5, -1.0, 0.78), (0.0, 0.0, 0.0, 1.0), loop.t) == ""
            vel = np.tile([speed, 0.0, 0.0], (10, 1))
            msg = testing.robot_reference_msg(
                loop.t, np.tile(robot.DEFAULT_JOINT_POS, (10, 1)), root_lin_vel=vel
            )
            assert ctl.on_reference("robot", msg, loop.t) == ""
            loop.step(1)
            errors.append(None if ctl.anchor_error is None else ctl.anchor_error.copy())
        return ctl, loop, errors

    ctl, _, errors = run(1.0, odometry=False)
    assert ctl.sm.state is State.WAIT and errors[-1] is None
    assert "no odometry yet" in ctl._odometry_missing(1.0)
    ctl, loop, errors = run(1.0)
    assert ctl.sm.state is State.TRACKING
    np.testing.assert_allclose(errors[0], 0.0)  # tracking starts on the reference
    np.testing.assert_allclose(errors[-1], [5 * DT * 1.0, 0.0, 0.0], atol=1e-9)  # 1 m/s ahead
    _, still, _ = run(0.0)
    assert np.abs(loop.positions()[-1] - still.positions()[-1]).max() > 1e-4  # the actor sees it

    # the reference stops coming: held, it stands where it was (its last velocity no longer moves it)
    def step_without_reference(n: int) -> None:
        for _ in range(n):
            assert ctl.on_odometry((0.5, -1.0, 0.78), (0.0, 0.0, 0.0, 1.0), loop.t) == ""
            loop.step(1)

    step_without_reference(20)
    assert ctl.sm.state is State.TRACKING
    held = ctl.anchor_error.copy()
    step_without_reference(5)
    np.testing.assert_allclose(ctl.anchor_error, held, atol=1e-12)
    # it moved on while the last window was fresh (reference_timeout 0.2 s at 1 m/s), then stopped
    assert held[0] == pytest.approx(5 * DT + 0.2, abs=DT + 1e-9)
    # the odometry stops: once it is older than state_timeout the robot is damped, and why is said
    t = loop.t
    for _ in range(20):
        ctl.on_joint_state(NAMES, robot.DEFAULT_JOINT_POS, np.zeros(29), t)
        ctl.on_imu((0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0), t)
        ctl.tick(t)
        t += DT
    assert ctl.sm.state is State.DAMPING and "odometry" in ctl.sm.reason
    assert ctl.anchor_error is None
    # a malformed pose is dropped and counted, naming what is wrong
    assert "not finite" in ctl.on_odometry((np.nan, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), t)
    assert "norm" in ctl.on_odometry((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 3.0), t)
    assert ctl.odom_invalid_streak == 2


@pytest.mark.parametrize("root_motion", [False, True])
def test_the_reference_root_velocity_reaches_the_actor_only_if_the_artifact_was_trained_with_it(
    tmp_path, root_motion
):
    path = testing.make_test_artifact(
        tmp_path / "p.safetensors", action_gain=0.5, reference_root_motion=root_motion
    )
    runner = PolicyRunner.load(path)
    assert runner.reference_root_motion is root_motion
    assert runner.proprio_dim == (136 if root_motion else 96)

    def tracked(speed: float) -> np.ndarray:
        ctl = make(runner, ramp_duration=0.0, blend_duration=0.0)
        loop = Loop(ctl).step(5)
        vel = np.tile([speed, 0.0, 0.0], (10, 1))
        for _ in range(5):
            msg = testing.robot_reference_msg(
                loop.t, np.tile(robot.DEFAULT_JOINT_POS, (10, 1)), root_lin_vel=vel
            )
            assert ctl.on_reference("robot", msg, loop.t) == ""
            loop.step(1)
        assert ctl.sm.state is State.TRACKING
        return loop.positions()[-1]

    standing, walking = tracked(0.0), tracked(1.2)
    assert np.all(np.isfinite(walking))
    if root_motion:
        assert np.abs(walking - standing).max() > 1e-4  # the actor sees how fast the reference goes
    else:
        np.testing.assert_array_equal(walking, standing)  # the method's actor has no such input
