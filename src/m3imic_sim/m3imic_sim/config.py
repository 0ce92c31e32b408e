"""Parameters of the simulator, with their ranges, in one ROS-free table.

The node declares one ROS parameter per :class:`SimConfig` field (name,
default, description and range come from the field metadata), then builds a
``SimConfig`` and calls :meth:`SimConfig.validate`, which also checks the
rules that tie fields together (rates that divide each other, a watchdog
longer than a control period, ...). A bad value is refused at start with a
message naming the parameter, its value and the allowed range, so a typo in
a launch file never turns into a robot that silently does something else.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from m3imic_core import parameters, robot
from m3imic_core.parameters import param as _p

CLOCK_MODES = ("realtime", "lockstep")
INTERFACES = ("joint", "lowlevel")


class ConfigError(ValueError):
    """One or more parameters are out of range; the message lists each."""


@dataclass
class SimConfig:
    """Everything that can be configured; defaults are the G1 deployment values."""

    # --- timing --------------------------------------------------------------
    physics_rate: float = _p(
        1.0 / robot.PHYSICS_DT, "physics steps per simulated second [Hz]", 50.0, 5000.0
    )
    control_rate: float = _p(
        robot.CONTROL_HZ,
        "policy command rate [Hz]; lockstep advances 1/control_rate per command",
        1.0,
        1000.0,
    )
    state_rate: float = _p(
        200.0,
        "/joint_states, /imu, ground-truth rate in realtime mode [Hz] (lockstep: once per command)",
        1.0,
        5000.0,
    )
    status_rate: float = _p(10.0, "/sim/status rate [Hz] (wall clock)", 0.1, 100.0)
    clock_mode: str = _p(
        "realtime",
        "realtime (paced to wall clock) or lockstep (one control period per command)",
        choices=CLOCK_MODES,
    )
    realtime_speed: float = _p(
        1.0, "realtime mode: target sim seconds per wall second", 0.01, 100.0
    )
    lockstep_idle_timeout: float = _p(
        1.0,
        "lockstep: advance one period in DAMPING after this long without a command [s, wall]",
        0.01,
        600.0,
    )
    interface: str = _p(
        "joint",
        "joint: /joint_command in, /joint_states + /imu out; lowlevel: the robot's own unitree_hg "
        "/lowcmd in (CRC checked), /lowstate out, as a real G1 behind g1_bridge_node",
        choices=INTERFACES,
    )
    clock_topic: str = _p(
        "/clock",
        "topic of the sim clock (lowlevel + lockstep: /sim/clock, and g1_bridge_node relays /clock "
        "after each state)",
    )
    # --- safety ----------------------------------------------------------------
    command_timeout: float = _p(
        0.1, "switch to DAMPING when no valid command for this long [s, sim time]", 0.001, 60.0
    )
    damping_kd_scale: float = _p(1.0, "damping mode kd = scale * nominal kd (kp = 0)", 0.01, 5.0)
    fall_height: float = _p(0.35, "fallen when the pelvis is below this height [m]", 0.0, 2.0)
    fall_tilt: float = _p(
        1.0, "fallen when the pelvis z axis is tilted more than this [rad]", 0.0, math.pi
    )
    # --- robot -----------------------------------------------------------------
    hold_base: bool = _p(False, "weld the pelvis to the world (a gantry) at the reset pose")
    seed: int = _p(
        0, "seed of IMU noise and domain randomisation (same seed, same run)", 0, 2**31 - 1
    )
    # --- sensors ---------------------------------------------------------------
    imu_gyro_noise: float = _p(0.0, "IMU angular velocity noise std [rad/s]", 0.0, 10.0)
    imu_accel_noise: float = _p(0.0, "IMU linear acceleration noise std [m/s^2]", 0.0, 50.0)
    imu_orientation_noise: float = _p(
        0.0, "IMU orientation noise std (random rotation angle) [rad]", 0.0, 1.0
    )
    publish_ground_truth: bool = _p(True, "publish /sim/ground_truth/* (evaluation only)")
    world_frame: str = _p("world", "frame_id of world-frame data (IMU orientation, ground truth)")
    base_frame: str = _p("pelvis", "child_frame_id of the ground-truth odometry")
    imu_frame: str = _p(robot.IMU_SITE, "frame_id of /imu")
    # --- domain randomisation (off by default) --------------------------------
    dr_friction_scale: list = _p(
        [1.0, 1.0], "floor/foot friction scale sampled from [lo, hi] at each reset", 0.01, 10.0
    )
    dr_mass_scale: list = _p(
        [1.0, 1.0], "per-body mass scale sampled from [lo, hi] at each reset", 0.1, 10.0
    )
    dr_com_offset: float = _p(
        0.0, "pelvis and torso CoM offset, uniform in +/- this per axis [m]", 0.0, 0.2
    )
    dr_push_interval: float = _p(
        0.0, "push the base every this many sim seconds (0 = never) [s]", 0.0, 600.0
    )
    dr_push_velocity: float = _p(0.5, "max horizontal velocity change of a push [m/s]", 0.0, 5.0)
    # --- visualisation ---------------------------------------------------------
    viewer: bool = _p(False, "open the interactive MuJoCo viewer (needs a display)")
    video_path: str = _p("", "record an MP4 here (offscreen rendering; empty = off)")
    video_fps: float = _p(30.0, "video frames per simulated second", 1.0, 120.0)
    video_width: int = _p(640, "video width [px]", 16, 3840)
    video_height: int = _p(480, "video height [px]", 16, 2160)
    video_reference: bool = _p(
        True,
        "draw the reference (/reference/robot ghost, /reference/ee targets) and a caption in the video",
    )

    # ---------------------------------------------------------------------------
    @property
    def physics_dt(self) -> float:
        return 1.0 / self.physics_rate

    @property
    def steps_per_control(self) -> int:
        """Physics steps per control period (lockstep advance)."""
        return round(self.physics_rate / self.control_rate)

    @property
    def steps_per_state(self) -> int:
        """Physics steps between two state messages in realtime mode."""
        return round(self.physics_rate / self.state_rate)

    @property
    def lockstep(self) -> bool:
        return self.clock_mode == "lockstep"

    def validate(self) -> SimConfig:
        """Raise :class:`ConfigError` listing every bad parameter; return self."""
        errs = parameters.value_errors(self)
        for name in ("dr_friction_scale", "dr_mass_scale"):
            v = getattr(self, name)
            if len(v) != 2 or v[0] > v[1]:
                errs.append(f"{name}={v!r} must be [lo, hi] with lo <= hi")
        if not (self.clock_topic.startswith("/") and len(self.clock_topic) > 1):
            errs.append(f"clock_topic={self.clock_topic!r} must be an absolute topic name")
        if errs:  # the ratio rules below need sane numbers
            raise ConfigError("invalid sim parameters:\n  " + "\n  ".join(errs))
        for name, rate in (("control_rate", self.control_rate), ("state_rate", self.state_rate)):
            ratio = self.physics_rate / rate
            if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
                errs.append(
                    f"{name}={rate:g} Hz must divide physics_rate={self.physics_rate:g} Hz "
                    f"(a whole number of physics steps per message)"
                )
        if self.state_rate < self.control_rate:
            errs.append(
                f"state_rate={self.state_rate:g} Hz is below control_rate={self.control_rate:g} Hz: "
                "the policy would see stale states"
            )
        if self.command_timeout <= 1.0 / self.control_rate:
            errs.append(
                f"command_timeout={self.command_timeout:g} s must be longer than one control period "
                f"({1.0 / self.control_rate:g} s), else every command would time out"
            )
        if errs:
            raise ConfigError("invalid sim parameters:\n  " + "\n  ".join(errs))
        return self


def parameter_table() -> list[tuple[str, object, str, tuple, tuple | None]]:
    """(name, default, description, (lo, hi), choices) of every parameter, in order."""
    return parameters.parameter_table(SimConfig)
