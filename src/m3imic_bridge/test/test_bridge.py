"""The bridge's logic without ROS: start-up refusal, mapping, watchdog, cut-outs, bad input.

Times are passed explicitly (``now``), so the watchdog is driven to the step, without waiting.
"""

from types import SimpleNamespace

import numpy as np
import pytest

from m3imic_bridge.bridge import Bridge, Mode
from m3imic_bridge.config import BridgeConfig, ConfigError
from m3imic_core import g1_lowlevel as ll
from m3imic_core import robot


def state(q=None, temperature=40, quat=(1.0, 0.0, 0.0, 0.0), tick=1000, seal=True, mode_machine=5):
    rec = np.zeros((), ll.LOWSTATE_DTYPE)
    rec["mode_machine"], rec["tick"] = mode_machine, tick
    rec["imu_state"]["quaternion"] = quat
    rec["imu_state"]["accelerometer"] = [0.0, 0.0, 9.81]
    m = rec["motor_state"]
    m["q"][:29] = robot.DEFAULT_JOINT_POS if q is None else q
    m["dq"][:29] = np.linspace(-1, 1, 29)
    m["tau_est"][:29] = np.arange(29)
    m["temperature"][:29] = temperature
    return ll.seal(rec) if seal else rec


def command(names=None, **over):
    names = list(robot.JOINT_NAMES) if names is None else list(names)
    idx = [robot.JOINT_NAMES.index(n) if n in robot.JOINT_NAMES else 0 for n in names]
    f = {
        "position": (robot.DEFAULT_JOINT_POS[idx] + 0.05).tolist(),
        "velocity": [0.1] * len(names),
        "effort": [0.5] * len(names),
        "kp": robot.KP[idx].tolist(),
        "kd": robot.KD[idx].tolist(),
    }
    f.update(over)
    return SimpleNamespace(joint_names=names, **f)


def enabled(cfg=None, t=0.0):
    b = Bridge(cfg)
    b.on_state(state(), t)
    assert b.set_enabled(True, t) == (True, "enabled (DAMPING)")
    return b


def test_sends_nothing_before_state_and_enable():
    b = Bridge()
    assert b.mode is Mode.WAIT_STATE and b.output(0.0) is None
    b.on_command(command(), 0.0)  # a valid command is no reason to send either
    assert b.output(0.0) is None
    ok, why = b.set_enabled(True, 0.0)
    assert not ok and "no valid /lowstate" in why
    assert b.on_state(state(), 0.01) is not None
    assert b.mode is Mode.DISABLED and b.output(0.01) is None
    ok, why = b.set_enabled(True, 0.5)  # the state is 0.49 s old
    assert not ok and "older than" in why
    assert b.set_enabled(True, 0.02)[0]
    # the command received before the enable is not forwarded: damping until a new one
    rec = b.output(0.03)
    assert b.mode is Mode.DAMPING
    mc = rec["motor_cmd"]
    assert (mc["kp"] == 0).all() and np.allclose(mc["kd"][:29], robot.DAMPING_KD)
    assert (mc["mode"][:29] == 1).all() and (mc["mode"][29:] == 0).all()
    assert int(rec["mode_machine"]) == 5 and ll.crc_ok(rec)


def test_forwards_a_command_by_name_into_its_motor_slots():
    b = enabled()
    rng = np.random.default_rng(0)
    names = list(rng.permutation(robot.JOINT_NAMES))  # any order: mapped by name
    msg = command(names)
    assert b.on_command(msg, 0.01) == ""
    rec = b.output(0.012)
    assert b.mode is Mode.ACTIVE
    mc = rec["motor_cmd"]
    for k, n in enumerate(names):
        slot = robot.JOINT_NAMES.index(n)
        assert mc["q"][slot] == np.float32(msg.position[k])
        assert mc["kp"][slot] == np.float32(msg.kp[k])
        assert mc["dq"][slot] == np.float32(0.1) and mc["tau"][slot] == np.float32(0.5)
    assert ll.crc_ok(rec)


def test_state_readings_are_named_and_round_trip_the_motor_slots():
    b = Bridge(BridgeConfig(robot_variant="g1_23dof"))
    q = robot.DEFAULT_JOINT_POS + 0.01 * np.arange(29)
    r = b.on_state(state(q=q), 0.0)
    assert len(r.joint_names) == 23 and "waist_roll_joint" not in r.joint_names
    for n, v in zip(r.joint_names, r.q):
        assert v == pytest.approx(q[robot.JOINT_NAMES.index(n)], abs=1e-6)
    # a 23-DoF robot's absent motors are never enabled
    b.set_enabled(True, 0.0)
    b.on_command(command(), 0.0)
    mc = b.output(0.0)["motor_cmd"]
    assert mc["mode"][[13, 14, 20, 21, 27, 28]].tolist() == [0] * 6
    assert mc["mode"].sum() == 23


def test_watchdog_damps_when_commands_stop_and_recovers():
    b = enabled(BridgeConfig(command_timeout=0.1, state_timeout=10.0))
    b.on_command(command(), 1.0)
    assert b.output(1.0) is not None and b.mode is Mode.ACTIVE
    assert b.update(1.1) is Mode.ACTIVE  # exactly the timeout: still in force
    rec = b.output(1.1 + 1e-6)
    assert b.mode is Mode.DAMPING and (rec["motor_cmd"]["kp"] == 0).all()
    assert any("no valid /joint_command for 0.100 s" in e for e in b.pop_events())
    b.on_command(command(), 1.2)
    assert b.update(1.2) is Mode.ACTIVE


def test_stale_state_stream_damps():
    b = enabled(BridgeConfig(command_timeout=10.0, state_timeout=0.05))
    b.on_command(command(), 0.0)
    assert b.update(0.05) is Mode.ACTIVE
    assert b.update(0.051) is Mode.DAMPING
    b.on_command(command(), 0.06)  # commands alone do not re-activate a robot that reports nothing
    assert b.mode is Mode.DAMPING
    b.on_state(state(), 0.07)
    b.on_command(command(), 0.07)
    assert b.mode is Mode.ACTIVE


def test_joint_limit_cutout_latches_damping_until_cleared_and_enabled():
    b = enabled()
    b.on_command(command(), 0.0)
    b.output(0.0)
    q = robot.DEFAULT_JOINT_POS.copy()
    knee = robot.JOINT_NAMES.index("left_knee_joint")
    q[knee] = robot.JOINT_LIMITS[knee, 1] + 0.11
    b.on_state(state(q=q), 0.01)
    assert b.mode is Mode.FAULT and "left_knee_joint" in b.fault
    rec = b.output(0.01)
    assert (rec["motor_cmd"]["kp"] == 0).all()
    b.on_command(command(), 0.02)
    assert b.mode is Mode.FAULT  # commands do not clear it
    ok, why = b.set_enabled(True, 0.02)
    assert not ok and "still holds" in why
    b.on_state(state(), 0.03)  # back within the limits: the operator may enable again
    assert b.mode is Mode.FAULT
    assert b.set_enabled(True, 0.03)[0] and b.mode is Mode.DAMPING


def test_within_margin_is_not_a_cutout():
    b = enabled()
    q = robot.DEFAULT_JOINT_POS.copy()
    q[3] = robot.JOINT_LIMITS[3, 1] + 0.09
    b.on_state(state(q=q), 0.0)
    assert b.mode is Mode.DAMPING


def test_temperature_cutout():
    b = enabled(BridgeConfig(max_temperature=80.0))
    b.on_state(state(temperature=80), 0.0)
    assert b.mode is Mode.DAMPING
    b.on_state(state(temperature=81), 0.01)
    assert b.mode is Mode.FAULT and "81 deg C" in b.fault
    assert not b.set_enabled(True, 0.01)[0]


@pytest.mark.parametrize(
    "over, why",
    [
        ({"position": [float("nan")] * 29}, "not finite"),
        ({"kp": (robot.KP * 6).tolist()}, "outside"),
        ({"position": (robot.TARGET_LIMITS["effort"][:, 1] + 0.2).tolist()}, "hard limits"),
        ({"velocity": [0.0] * 28}, "has 28 values"),
    ],
)
def test_bad_commands_are_dropped_and_the_last_valid_one_kept(over, why):
    b = enabled()
    b.on_command(command(), 0.0)
    good = b.output(0.0).copy()
    err = b.on_command(command(**over), 0.01)
    assert why in err and b.commands_dropped == 1
    out = b.output(0.01)
    assert ll.packed(out) == ll.packed(good)
    for f in ("q", "dq", "tau", "kp", "kd"):
        assert np.all(np.isfinite(out["motor_cmd"][f]))


def test_unknown_or_missing_joint_names_are_dropped():
    b = enabled()
    names = list(robot.JOINT_NAMES)
    assert "missing" in b.on_command(command(names[:-1]), 0.0)
    assert "unknown" in b.on_command(command(names[:-1] + ["tail_joint"]), 0.0)
    assert b.mode is Mode.DAMPING


def test_bad_states_are_dropped():
    b = Bridge()
    assert b.on_state(state(seal=False), 0.0) is None and "crc" in b.last_drop
    rec = state(seal=False)
    rec["motor_state"]["dq"][4] = np.nan
    assert b.on_state(ll.seal(rec), 0.0) is None and "left_ankle_pitch_joint" in b.last_drop
    assert b.on_state(state(quat=(0.0, 0.0, 0.0, 0.0)), 0.0) is None
    assert b.states_dropped == 3 and b.mode is Mode.WAIT_STATE
    assert Bridge(BridgeConfig(check_state_crc=False)).on_state(state(seal=False), 0.0) is not None


def test_disable_goes_to_damping_and_enable_again_waits_for_a_new_command():
    b = enabled()
    b.on_command(command(), 0.0)
    assert b.update(0.0) is Mode.ACTIVE
    assert b.set_enabled(False, 0.01)[0] and b.mode is Mode.DAMPING
    assert b.output(0.01) is not None  # damping keeps going out
    assert b.set_enabled(True, 0.02)[0] and b.mode is Mode.DAMPING


def test_config_is_checked():
    with pytest.raises(ConfigError, match="robot_variant"):
        BridgeConfig(robot_variant="h1").validate()
    with pytest.raises(ConfigError, match="command_timeout"):
        BridgeConfig(command_rate=5.0, command_timeout=0.1).validate()
    with pytest.raises(ConfigError, match="max_temperature"):
        BridgeConfig(max_temperature=-1.0).validate()


def test_a_resent_command_is_sealed_once_and_every_change_reseals():
    """At 500 Hz over a 50 Hz policy each command goes out ~10 times: it is checked and sealed once.
    A new command, the watchdog's damping or a new mode_machine each give a new sealed record."""
    b = enabled()
    b.on_command(command(), 0.0)
    first = b.output(0.002)
    assert b.output(0.004) is first  # the same record, not sealed again
    b.on_command(command(kp=(robot.KP * 0.5).tolist()), 0.006)
    second = b.output(0.008)
    assert second is not first and np.allclose(second["motor_cmd"]["kp"][:29], robot.KP * 0.5)
    assert ll.crc_ok(second)
    b.on_state(state(mode_machine=6), 0.009)
    third = b.output(0.01)
    assert int(third["mode_machine"]) == 6 and ll.crc_ok(third)
    damped = b.output(0.2)  # no command for > command_timeout
    assert b.mode is Mode.DAMPING and (damped["motor_cmd"]["kp"] == 0).all()
