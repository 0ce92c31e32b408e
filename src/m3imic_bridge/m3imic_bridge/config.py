"""Parameters of ``g1_bridge_node``, with their ranges, in one ROS-free table.

The node declares one read-only ROS parameter per :class:`BridgeConfig` field (default, range and
description from the field metadata) and refuses a bad value at start with a message naming it.
"""

from __future__ import annotations

from dataclasses import dataclass

from m3imic_core import parameters, robot
from m3imic_core.g1_lowlevel import VARIANTS
from m3imic_core.parameters import param as _p


class ConfigError(ValueError):
    """One or more parameters are out of range; the message lists each."""


@dataclass
class BridgeConfig:
    """Everything the bridge can be configured with; defaults are for the real G1."""

    robot_variant: str = _p(
        "g1_29dof", "which G1: the joints it has and their motor slots", choices=tuple(VARIANTS)
    )
    command_rate: float = _p(
        500.0,
        "LowCmd rate [Hz] (the newest command resent); 0 = one LowCmd per /joint_command "
        "(the lockstep sim, which advances a period per LowCmd)",
        0.0,
        2000.0,
    )
    command_timeout: float = _p(
        0.1, "no valid /joint_command for this long -> damping [s]", 0.005, 10.0
    )
    state_timeout: float = _p(
        0.1, "no valid /lowstate for this long while enabled -> damping [s]", 0.005, 10.0
    )
    damping_kd_scale: float = _p(1.0, "damping kd = scale * nominal kd (kp = 0)", 0.01, 5.0)
    max_temperature: float = _p(
        90.0, "cut-out (latched damping) when a motor is hotter than this [deg C]", 0.0, 200.0
    )
    limit_margin: float = _p(
        0.1,
        "cut-out (latched damping) when a joint is this far past its hard limit [rad]",
        0.0,
        1.0,
    )
    check_state_crc: bool = _p(True, "drop a /lowstate whose crc does not match its contents")
    clock_relay: bool = _p(
        False,
        "lockstep sim only: stamp with LowState.tick (ms) and publish /clock after each state",
    )
    imu_frame: str = _p(robot.IMU_SITE, "frame_id of /imu")

    def validate(self) -> BridgeConfig:
        errs = parameters.value_errors(self)
        if 0.0 < self.command_rate and self.command_timeout <= 1.0 / self.command_rate:
            errs.append(
                f"command_timeout={self.command_timeout:g} s must be longer than one LowCmd period "
                f"({1.0 / self.command_rate:g} s)"
            )
        if errs:
            raise ConfigError("invalid bridge parameters:\n  " + "\n  ".join(errs))
        return self


def parameter_table() -> list[tuple[str, object, str, tuple, tuple | None]]:
    """(name, default, description, (lo, hi), choices) of every parameter, in order."""
    return parameters.parameter_table(BridgeConfig)
