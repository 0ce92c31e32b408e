"""The policy node's configuration: every parameter once, with its type, default, range and meaning.

``NodeConfig`` is the one declaration. The node declares a ROS parameter for each of its fields
(``node_parameters.PARAMETERS``, built from it), reads them all once at start-up into one
``NodeConfig`` and hands the parts on (``controller_config``, ``tick_scheduler.SchedulerSettings``).
ROS-free, so that tests, ``scripts/params_table.py`` and readers see every knob without a ROS graph.
Only ``modality`` is switched at run time (blended); the other parameters are declared read-only, so
that ``ros2 param set`` is refused rather than accepted and ignored.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields

from m3imic_controller import reference_inputs as ri
from m3imic_controller.controller import ControllerConfig
from m3imic_controller.policy_runner import BACKENDS
from m3imic_controller.safety import SafetyLimits
from m3imic_core import layout, parameters
from m3imic_core.parameters import Spec
from m3imic_core.parameters import param as _p

#: values of the executor parameter: the names of m3imic_ros.node_main.EXECUTORS (this module is
#: ROS-free; test_node_config checks that the two agree)
EXECUTORS = ("events", "single_threaded")


@dataclass(frozen=True)
class NodeConfig:
    policy: str = _p(
        "", "policy artifact (.safetensors from m3imic-export); '' = m3imic_core default"
    )
    estop_latch_file: str = _p(
        "",
        "file that records the active E-stop sources, re-engaged at start-up so that an E-stop "
        "survives a restart of this node (e.g. ~/.ros/m3imic/estop.json); '' = in memory only",
    )
    policy_sha256: str = _p(
        "", "hex SHA-256 the policy file must have ('' = not pinned); checked before it is read"
    )
    modality: str = _p(
        "robot",
        "active reference modality: robot, human or ee (switch: /policy/set_modality)",
        read_only=False,
        choices=tuple(layout.MODALITIES),
    )
    auto_enable: bool = _p(False, "enabled from the start (else call /policy/enable)")
    ramp_duration: float = _p(3.0, "RAMP: measured pose -> default pose [s]", 0.0, 60.0)
    blend_duration: float = _p(0.5, "STANDBY <-> TRACKING blend [s]", 0.0, 10.0)
    modality_blend_duration: float = _p(0.5, "modality switch cross-fade [s]", 0.0, 10.0)
    reference_timeout: float = _p(
        0.2, "tracking starts only on a younger reference; older is stale [s]", 0.01, 10.0
    )
    reference_hold_timeout: float = _p(
        1.0,
        "while TRACKING, a stale reference is held (operator frozen) up to this age before "
        "STANDBY; a free-standing robot falls in STANDBY [s]",
        0.0,
        10.0,
    )
    state_timeout: float = _p(0.25, "robot state older than this -> DAMPING [s]", 0.01, 10.0)
    odometry_topic: str = _p(
        "",
        "nav_msgs/Odometry of the pelvis, for a policy trained with the anchor position error "
        "(part of its robot state); '' = none (the sim: /sim/ground_truth/odom)",
    )
    reference_future_tolerance: float = _p(
        0.1, "drop references stamped further in the future [s]", 0.0, 10.0
    )
    reference_max_age: float = _p(
        1.0, "drop references older than this on arrival [s]", 0.01, 100.0
    )
    reference_joint_margin: float = _p(
        0.2, "drop robot references beyond the joint range by more [rad]", 0.0, 3.2
    )
    reference_max_ee_distance: float = _p(
        2.0, "drop ee references farther from the pelvis [m]", 0.1, 10.0
    )
    fall_max_tilt: float = _p(1.0, "DAMPING when the pelvis tilts more [rad]; 0 = off", 0.0, 3.2)
    fall_min_height: float = _p(
        0.3, "DAMPING when the estimated pelvis height is lower [m]; 0 = off", 0.0, 2.0
    )
    start_max_orientation_error: float = _p(
        0.8, "refuse to start on a reference whose root differs more [rad]", 0.0, 3.2
    )
    start_max_joint_error: float = _p(
        0.6, "refuse to start on a robot reference whose joints differ more [rad]", 0.0, 6.3
    )
    start_max_ee_error: float = _p(
        0.3, "refuse to start on an ee reference whose links are farther [m]", 0.0, 5.0
    )
    max_invalid_streak: int = _p(10, "consecutive invalid inputs before DAMPING", 1, 100000)
    invalid_streak_duration: float = _p(
        0.1,
        "a robot-state stream's invalid streak trips only once its last valid sample is this old [s]",
        0.0,
        10.0,
    )
    lockstep_reference_wait: float = _p(
        0.0,
        "use_sim_time only: while enabled, hold a tick whose reference is fresh but older than half "
        "a period (publish nothing, so a lockstep sim waits) until the window for this tick "
        "arrives, at most this long per tick [s, wall]; 0 = off",
        0.0,
        5.0,
    )
    lockstep_first_window_wait: float = _p(
        0.0,
        "use_sim_time with lockstep_reference_wait only: while enabled, hold the first tick that "
        "has robot state until the first window of the active modality arrives, at most this "
        "long, once [s, wall]; for a sim paused at a clip's first frame (the bringup sets it), so "
        "that the first instant is commanded with the window, not STANDBY; 0 = off (a running "
        "lockstep sim would advance damped while it waits)",
        0.0,
        60.0,
    )
    status_rate: float = _p(10.0, "/policy/status rate [Hz]", 0.1, 100.0)
    diagnostics_rate: float = _p(1.0, "/diagnostics rate [Hz]", 0.1, 10.0)
    stats_window: int = _p(500, "ticks over which status statistics are computed", 10, 100000)
    inference_backend: str = _p(
        "numpy",
        "run the network in NumPy (m3imic_core.numpy_policy), 'onnx' (onnxruntime on the graphs "
        "m3imic_core.onnx_policy writes) or 'torch' (m3imic_core.torch_policy); numpy and onnx "
        "are checked against torch at load and fall back to it, with a warning, if they differ",
        choices=BACKENDS,
    )
    torch_threads: int = _p(
        1,
        "threads of the network: torch intra-op and NumPy's BLAS (1: steadiest latency at batch 1)",
        1,
        64,
    )
    realtime_priority: int = _p(
        0,
        "SCHED_FIFO priority of the executor thread (1-99; 0 = normal scheduling), as deployed "
        "controllers run; needs CAP_SYS_NICE / rtprio, else a warning",
        0,
        99,
    )
    encode_on_arrival: bool = _p(
        False,
        "artifacts with act(): encode each reference window in the reference callback (true) "
        "instead of in the tick that uses it (false; same commands bit for bit). On the executor "
        "thread the encoder then runs before a due tick and delays it",
    )
    reference_thread: bool = _p(
        False,
        "handle reference messages (parse, window, with encode_on_arrival the encoder) on a "
        "worker thread, beside the tick instead of before it on the executor thread; a window is "
        "stored with its latent, and a tick that finds a window not encoded encodes it itself",
    )
    gil_switch_interval: float = _p(
        0.0,
        "Python's thread switch interval (sys.setswitchinterval) [s]; 0 = Python's 5 ms. With "
        "reference_thread, a tick that wakes while the worker holds the interpreter waits up to "
        "this long for it",
        0.0,
        0.01,
    )
    prewarm_lead: float = _p(
        0.0,
        "wall clock only: the first robot-state message that arrives at most this long (and at "
        "least PREWARM_MARGIN = 1 ms) before a tick runs the tick's network work on the newest "
        "inputs and discards it, so that the tick runs with warm caches (same commands; costs one "
        "more forward pass per period); later ones compute their state's fall check and "
        "proprioception for the tick, and one within 0.3 ms of the tick is applied after it. At "
        "least the state stream's period + 1 ms catches every period [s]; 0 = off",
        0.0,
        0.015,
    )
    reference_guard: float = _p(
        0.0,
        "wall clock, references on the executor thread (no reference_thread): a reference message "
        "that arrives less than this before a tick is due is handled right after that tick "
        "instead, so that parsing and (encode_on_arrival) encoding it do not delay the tick, "
        "which uses the window before it [s]; 0 = off",
        0.0,
        0.02,
    )
    executor: str = _p(
        "events",
        "the executor that runs the node: 'events' (rclpy.experimental.EventsExecutor: its wait "
        "and dispatch loop in C++, for the 400 state messages a second that arrive between ticks; "
        "every node's default) or 'single_threaded' (rclpy's, in Python)",
        choices=EXECUTORS,
    )
    trace_observations: bool = _p(
        True, "run traced recordings of the observation functions (same numbers, faster)"
    )
    timing_log: str = _p("", "write per-tick timings (npz) here on exit; '' = off (benchmark)")

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if type(value) is not type(f.default):
                raise ValueError(
                    f"parameter {f.name}={value!r}: a {type(f.default).__name__}, "
                    f"not a {type(value).__name__}"
                )
        errs = parameters.value_errors(self)
        if errs:
            raise ValueError("invalid policy_node parameters:\n  " + "\n  ".join(errs))

    @classmethod
    def from_values(cls, values: Mapping[str, object]) -> NodeConfig:
        """The configuration of these parameter values (missing ones at their defaults); a name
        that is no parameter is refused, since it would otherwise be ignored."""
        unknown = sorted(set(values) - set(specs()))
        if unknown:
            raise ValueError(f"not a policy_node parameter: {', '.join(unknown)}")
        return cls(**values)

    def controller_config(self) -> ControllerConfig:
        """The part of the configuration that :class:`PolicyController` takes."""
        return ControllerConfig(
            ramp_duration=self.ramp_duration,
            blend_duration=self.blend_duration,
            modality_blend_duration=self.modality_blend_duration,
            reference_timeout=self.reference_timeout,
            reference_hold_timeout=self.reference_hold_timeout,
            state_timeout=self.state_timeout,
            max_invalid_streak=self.max_invalid_streak,
            invalid_streak_duration=self.invalid_streak_duration,
            auto_enable=self.auto_enable,
            reference_limits=ri.Limits(
                future_tolerance=self.reference_future_tolerance,
                max_age=self.reference_max_age,
                joint_margin=self.reference_joint_margin,
                max_ee_distance=self.reference_max_ee_distance,
            ),
            safety=SafetyLimits(
                fall_max_tilt=self.fall_max_tilt,
                fall_min_height=self.fall_min_height,
                start_max_orientation_error=self.start_max_orientation_error,
                start_max_joint_error=self.start_max_joint_error,
                start_max_ee_error=self.start_max_ee_error,
            ),
        )


def specs() -> dict[str, tuple[object, Spec]]:
    """name -> (default, spec) of every parameter, in declaration order."""
    return parameters.specs(NodeConfig)
