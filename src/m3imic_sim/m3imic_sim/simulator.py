"""The simulated G1: physics, motor PD law, safety and fall detection (ROS-free).

:class:`Simulator` is everything the sim node does except talking ROS, so
unit tests, the benchmark and ``demo_hold`` drive it directly:

* the shared scene (:func:`m3imic_core.scene.load_model`), stepped at
  ``physics_rate``;
* the latest command written into the affine PD actuators with
  :func:`m3imic_core.pd.set_joint_command`, so MuJoCo applies
  ``tau = kp (q* - q) + kd (dq* - dq) + tau_ff`` (clamped to the effort
  limit) at every physics step — what the G1 motor drivers do;
* a watchdog on **sim time**: no valid command for ``command_timeout`` →
  DAMPING (kp = 0, kd > 0), the mode the robot also starts and resets in;
* fall detection (pelvis height / tilt, latched until reset), reset to the
  default or a given pose, pause, IMU noise and domain randomisation.

The watchdog runs on sim time because that is the time the policy lives in
(``use_sim_time``): in realtime mode it equals wall time, in lockstep a
command arrives per control period by construction.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import mujoco
import numpy as np

from m3imic_core import pd, robot, rotations, scene
from m3imic_sim.config import SimConfig
from m3imic_sim.randomization import DomainRandomizer


class Mode(str, enum.Enum):
    """Actuation mode as reported in SimStatus.mode."""

    DAMPING = "DAMPING"
    PD = "PD"
    PAUSED = "PAUSED"


class ResetError(ValueError):
    """A reset request is malformed; the message says what and where."""


@dataclass
class ImuReading:
    quat_wxyz: np.ndarray  # orientation of the IMU site in the world
    gyro: np.ndarray  # rad/s, IMU frame
    accel: np.ndarray  # m/s^2, IMU frame (specific force: +g up at rest)


@dataclass
class BasePose:
    pos: np.ndarray  # m, world
    quat_wxyz: np.ndarray  # pelvis orientation, world
    lin_vel_b: np.ndarray  # m/s, pelvis frame
    ang_vel_b: np.ndarray  # rad/s, pelvis frame


class Simulator:
    """One simulated G1 (see module docstring)."""

    def __init__(self, cfg: SimConfig | None = None):
        self.cfg = (cfg or SimConfig()).validate()
        self.model = scene.load_model()
        self.model.opt.timestep = self.cfg.physics_dt
        self.data = mujoco.MjData(self.model)
        self.idx = scene.SceneIndex(self.model)
        self._hold_eq = self.model.equality(scene.BASE_HOLD).id
        self.rng = np.random.default_rng(self.cfg.seed)
        self.randomizer = DomainRandomizer(self.model, self.cfg, self.rng)
        self.damping_cmd = pd.JointCommand.damping(robot.DAMPING_KD * self.cfg.damping_kd_scale)
        self.commands_received = 0
        self.commands_rejected = 0
        self.total_steps = 0  # physics steps since start (never reset: /clock)
        self.events: list[str] = []  # human-readable mode changes, drained by the node
        self.paused = False
        self.base_held = self.cfg.hold_base  # the gantry; switched at run time by set_base_held
        self._stale = True
        self.reset()

    # ------------------------------------------------------------------ state
    @property
    def sim_time(self) -> float:
        """Simulated time since the last reset [s]."""
        return float(self.data.time)

    @property
    def total_time(self) -> float:
        """Simulated time since start [s], monotonic across resets (the /clock time)."""
        return self.total_steps * self.cfg.physics_dt

    @property
    def mode(self) -> Mode:
        if self.paused:
            return Mode.PAUSED
        return Mode.PD if self._pd_active else Mode.DAMPING

    # ------------------------------------------------------------------ reset
    def reset(
        self,
        root_pos: np.ndarray | None = None,
        root_quat_wxyz: np.ndarray | None = None,
        joint_names: list[str] | None = None,
        joint_positions: np.ndarray | None = None,
    ) -> None:
        """Reset physics to the default pose, or to a given root pose / joints.

        Joints not named keep their default. The robot comes back in DAMPING
        until the next valid command, exactly as at start (a reset invalidates
        whatever the last command was aiming at). Raises :class:`ResetError`
        before touching the state if the request is malformed.
        """
        qpos = scene.default_qpos()
        if root_pos is not None:
            p = np.asarray(root_pos, dtype=np.float64)
            if p.shape != (3,) or not np.all(np.isfinite(p)):
                raise ResetError(f"root position {p.tolist()} must be 3 finite numbers")
            qpos[0:3] = p
        if root_quat_wxyz is not None:
            q = np.asarray(root_quat_wxyz, dtype=np.float64)
            n = np.linalg.norm(q) if q.shape == (4,) and np.all(np.isfinite(q)) else 0.0
            if not 0.5 < n < 1.5:
                raise ResetError(f"root orientation {q.tolist()} is not a unit quaternion")
            qpos[3:7] = q / n
        if joint_names is not None or joint_positions is not None:
            names = list(joint_names or [])
            vals = np.asarray(
                joint_positions if joint_positions is not None else [], dtype=np.float64
            )
            if vals.shape != (len(names),):
                raise ResetError(f"{len(names)} joint names but {vals.size} joint positions")
            unknown = [n for n in names if n not in robot.JOINT_NAMES]
            if unknown:
                raise ResetError(f"unknown joint names {unknown[:5]}")
            if not np.all(np.isfinite(vals)):
                raise ResetError("joint positions must be finite")
            j = robot.joint_index(names)
            lo, hi = robot.JOINT_LIMITS[j, 0] - 0.05, robot.JOINT_LIMITS[j, 1] + 0.05
            bad = np.flatnonzero((vals < lo) | (vals > hi))
            if bad.size:
                k = bad[0]
                raise ResetError(
                    f"joint {names[k]} = {vals[k]:.3f} rad is outside its range "
                    f"[{robot.JOINT_LIMITS[j[k], 0]:.3f}, {robot.JOINT_LIMITS[j[k], 1]:.3f}]"
                )
            qpos[7 + j] = vals

        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        if self.randomizer.active:
            drawn = self.randomizer.apply(m)
            self.events.append(f"domain randomisation: {drawn}")
        # the gantry weld holds the pelvis where the reset puts it: its relative
        # pose is recomputed from qpos0 by mj_setConst; its anchor (relative to
        # body2 = world) goes to the pelvis origin, so the hook is at the pelvis
        # and not a lever arm away
        m.qpos0[0:7] = qpos[0:7]
        m.eq_data[self._hold_eq, 0:3] = qpos[0:3]
        mujoco.mj_setConst(m, d)
        mujoco.mj_resetData(m, d)
        scene.set_base_held(m, d, self.base_held)
        d.qpos[:] = qpos
        self._pd_active = False
        self._last_cmd_time = -np.inf
        self.command = self.damping_cmd
        pd.set_joint_command(m, d, self.idx.actuator_ids, self.damping_cmd)
        self.fallen = False
        mujoco.mj_forward(m, d)
        self._stale = False
        self._update_fall()

    # ---------------------------------------------------------------- command
    def set_command(self, cmd: pd.JointCommand) -> None:
        """Apply a command from now on (validated again: the sim never runs a bad one; a command
        resent as the same object, as the low-level path does ten times a period, was checked)."""
        if cmd is not self.command:
            pd.validate_command(cmd)
        self.command = cmd
        self._last_cmd_time = self.sim_time
        pd.set_joint_command(self.model, self.data, self.idx.actuator_ids, cmd)
        if not self._pd_active:
            self._pd_active = True
            self.events.append(f"valid command received at t={self.sim_time:.3f} s: PD")

    def enter_damping(self, reason: str) -> None:
        """Switch to DAMPING (kp = 0, kd > 0) until the next valid command."""
        if self._pd_active:
            self.events.append(f"{reason}: DAMPING")
        self._pd_active = False
        self.command = self.damping_cmd
        pd.set_joint_command(self.model, self.data, self.idx.actuator_ids, self.damping_cmd)

    def set_base_held(self, held: bool) -> str:
        """Lower (``False``) or raise (``True``) the gantry at run time; returns what was done.

        Raising it hooks the pelvis where it is now, as a crane operator takes up the slack: the
        weld's reference pose is moved to the current pelvis pose (``mj_setConst`` on ``qpos0``),
        so the robot is caught, not yanked back to the reset pose.
        """
        held = bool(held)
        if held == self.base_held:
            return f"base already {'held' if held else 'free'}"
        m, d = self.model, self.data
        if held:
            saved = (d.qpos.copy(), d.qvel.copy(), d.act.copy(), d.ctrl.copy(), float(d.time))
            m.qpos0[0:7] = d.qpos[0:7]
            m.eq_data[self._hold_eq, 0:3] = d.qpos[0:3]
            mujoco.mj_setConst(m, d)  # recomputes the weld's relative pose from qpos0; clobbers d
            d.qpos[:], d.qvel[:], d.act[:], d.ctrl[:], d.time = saved
            d.qvel[0:6] = 0.0  # the hook takes the base's momentum
            mujoco.mj_forward(m, d)
        scene.set_base_held(m, d, held)
        self.base_held = held
        what = (
            f"gantry raised: base held at z={d.qpos[2]:.3f} m"
            if held
            else f"gantry lowered: base free at t={self.sim_time:.3f} s"
        )
        self.events.append(what)
        return what

    def set_paused(self, paused: bool) -> None:
        if paused != self.paused:
            self.events.append("paused" if paused else "resumed")
        self.paused = paused

    # ------------------------------------------------------------------- step
    def step(self, n: int = 1) -> int:
        """Advance ``n`` physics steps (none while paused); return steps taken.

        The watchdog is checked before every step, so damping starts at the
        first step after the timeout, not at the end of a batch.
        """
        if self.paused:
            return 0
        m, d = self.model, self.data
        timeout = self.cfg.command_timeout
        push = self.cfg.dr_push_interval > 0
        for _ in range(n):
            if self._pd_active and d.time - self._last_cmd_time > timeout + 1e-9:
                self.enter_damping(
                    f"no valid command for {d.time - self._last_cmd_time:.3f} s (timeout {timeout:g} s)"
                )
            if push and self.randomizer.maybe_push(d, d.time):
                self.events.append(f"push #{self.randomizer.pushes} at t={d.time:.3f} s")
            mujoco.mj_step(m, d)
            self.total_steps += 1
        self._stale = self._stale or n > 0
        self._update_fall()
        return n

    def step_control_period(self) -> int:
        """Advance one control period (the lockstep unit)."""
        return self.step(self.cfg.steps_per_control)

    def refresh(self) -> None:
        """Recompute sensors, body poses and motor torques for the current state.

        After ``mj_step`` they describe the state *before* the last
        integration (one physics step old); every readout below calls this
        first so IMU, joint state and ground truth describe the same instant.
        A forward pass does not change the trajectory (MuJoCo keeps the
        solver warm-start of the last step).
        """
        if self._stale:
            mujoco.mj_forward(self.model, self.data)
            self._stale = False

    # ---------------------------------------------------------------- readout
    def joint_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q [rad], dq [rad/s], applied motor torque [N m], in JOINT_NAMES order."""
        self.refresh()
        d = self.data
        return (
            d.qpos[self.idx.qpos_adr].copy(),
            d.qvel[self.idx.qvel_adr].copy(),
            d.actuator_force[self.idx.actuator_ids].copy(),
        )

    def imu(self) -> ImuReading:
        """Pelvis IMU from the MuJoCo sensors, plus the configured noise."""
        self.refresh()
        s = self.data.sensordata
        quat = s[self.idx.imu_quat].copy()
        gyro = s[self.idx.gyro].copy()
        acc = s[self.idx.accel].copy()
        c = self.cfg
        if c.imu_gyro_noise > 0:
            gyro += self.rng.normal(0.0, c.imu_gyro_noise, 3)
        if c.imu_accel_noise > 0:
            acc += self.rng.normal(0.0, c.imu_accel_noise, 3)
        if c.imu_orientation_noise > 0:
            aa = self.rng.normal(0.0, c.imu_orientation_noise, 3)
            quat = rotations.quat_mul(quat, rotations.axis_angle_to_quat(aa))
        return ImuReading(quat, gyro, acc)

    def base(self) -> BasePose:
        """Ground-truth pelvis pose (world) and twist (pelvis frame, REP 105)."""
        d = self.data
        quat = d.qpos[3:7].copy()
        # free joint: linear velocity in world, angular velocity in the body frame
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, quat / np.linalg.norm(quat))
        lin_b = rot.reshape(3, 3).T @ d.qvel[0:3]
        return BasePose(d.qpos[0:3].copy(), quat, lin_b, d.qvel[3:6].copy())

    def body_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """(14, 3) positions and (14, 4) wxyz orientations of robot.TRACKED_BODIES."""
        self.refresh()
        d = self.data
        return d.xpos[self.idx.tracked_body_ids].copy(), d.xquat[self.idx.tracked_body_ids].copy()

    # ------------------------------------------------------------------- fall
    def _update_fall(self) -> None:
        d = self.data
        self.pelvis_height = float(d.qpos[2])
        w, x, y, z = d.qpos[3:7] / np.linalg.norm(d.qpos[3:7])
        # z axis of the pelvis in the world: third column of R, its z component
        self.tilt = float(np.arccos(np.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0)))
        if not self.fallen and (
            self.pelvis_height < self.cfg.fall_height or self.tilt > self.cfg.fall_tilt
        ):
            self.fallen = True
            self.events.append(
                f"FALL detected at t={self.sim_time:.3f} s: pelvis height {self.pelvis_height:.3f} m, "
                f"tilt {self.tilt:.3f} rad"
            )

    def pop_events(self) -> list[str]:
        ev, self.events = self.events, []
        return ev
