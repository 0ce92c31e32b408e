"""Live teleoperation, started the way a real G1 is started: on a gantry.

The sequence (each step is what a person types; :data:`STEPS` holds the
commands the README shows):

1. the robot hangs on the gantry (sim ``hold_base``), the policy ramps it to
   the default pose and holds it (STANDBY);
2. the rig streams (``/mocap/poses`` → ``mocap_ee_node`` → ``/reference/ee``),
   its heading aligned to the robot's once the robot is upright;
3. ``/policy/enable``: the policy enters TRACKING on the fresh window and
   balances the robot while it still hangs;
4. ``/sim/hold_base false``: the gantry is lowered and the robot stands on
   its own, tracking the operator.

STANDBY alone cannot balance a free G1 (PD on the default pose falls within
a second), hence the order: the gantry comes off only once the policy tracks.
:class:`TeleopRun` runs the sequence on the simulated robot in real time with
a rig stand-in (``mocap_rig_node``) and reports what a person would watch:
the states, whether the robot fell, and the latency from the operator to the
robot (``/policy/status`` ``reference_latency``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .clips import ReferenceClip
from .stack import StackConfig, StackRun

#: (what happens, the command a person types) — the README's teleoperation section.
STEPS = (
    (
        "robot on the gantry; policy ramps to the default pose and holds it (STANDBY)",
        "ros2 run m3imic_controller policy_node --ros-args -p modality:=ee",
    ),
    (
        "stream the rig; mocap_ee_node aligns the heading once the robot is upright (LIVE)",
        "ros2 run m3imic_reference mocap_ee_node --ros-args -p live_input:=pose_array",
    ),
    (
        "enable: TRACKING on the fresh window, still on the gantry",
        "ros2 service call /policy/enable std_srvs/srv/Trigger",
    ),
    (
        "lower the gantry: the robot stands on its own, tracking the operator",
        'ros2 service call /sim/hold_base std_srvs/srv/SetBool "{data: false}"',
    ),
)


#: the rig stand-in runs at a low CPU priority (it stands for another machine)
RIG_PREFIX = ("nice", "-n", "15")

#: the step a real G1 adds before the first of STEPS (bridge README, gantry procedure)
BRIDGE_STEP = (
    "the hanging robot's low-level link: g1_bridge_node, enabled by the operator (damping)",
    "ros2 run m3imic_bridge g1_bridge_node && "
    'ros2 service call /bridge/enable std_srvs/srv/SetBool "{data: true}"',
)


@dataclass
class TeleopConfig:
    clip: str = ""  # the rig stand-in's clip ('' = registry default)
    seconds: float = 8.0  # tracked after the gantry is lowered [s]
    live_mode: str = "hold"  # mocap_ee_node live_mode: hold | delay
    lead_in: float = 12.0  # the rig stands still this long after it starts (nodes start ~10 s) [s]
    settle: float = 1.0  # TRACKING on the gantry before it is lowered [s]
    ramp_duration: float = 3.0  # policy_node ramp to the default pose [s]
    policy: str = ""
    video_path: str = ""
    rig: bool = True  # False: a real rig publishes /mocap/poses
    extra_policy_params: dict = field(default_factory=dict)
    # policy_node state_timeout [s]. On a G1 the operator's nodes run on another computer; here they
    # start on the robot's cores, and on two cores the start-up of mocap_ee_node and the rig held up
    # the sim -> bridge -> policy path for 0.2-0.4 s (measured), past the node's 0.25 s default,
    # which latches DAMPING on the gantry. The real robot keeps the default.
    state_timeout: float = 1.0
    # the robot's message path: the sim speaks LowCmd / LowState behind g1_bridge_node, which the
    # operator enables while the robot hangs damped, as on a real G1 (bridge README, gantry procedure)
    bridge: bool = False
    # a policy with the anchor position error takes its odometry from leg_odometry_node (joint
    # angles and the IMU), as on a G1: this stand-in publishes no ground truth
    leg_odometry: bool = False


def teleop_specs(cfg: TeleopConfig) -> dict[str, tuple[str, str, dict]]:
    """name -> (package, executable, parameters) of the teleoperation stack."""
    # no ground truth: the run is judged by /sim/status (fallen) and /policy/status, as a person
    # at a real robot judges it, and six real-time processes on two cores need the CPU
    sim = {"clock_mode": "realtime", "hold_base": True, "publish_ground_truth": False}
    if cfg.video_path:
        sim["video_path"] = cfg.video_path
    pol = {
        "modality": "ee",
        "auto_enable": False,
        "ramp_duration": cfg.ramp_duration,
        "use_sim_time": True,
        "state_timeout": cfg.state_timeout,
    }
    if cfg.policy:
        pol["policy"] = cfg.policy
    if cfg.leg_odometry:
        pol["odometry_topic"] = "/odom"
    pol.update(cfg.extra_policy_params)
    ref = {
        "source": "live",
        "live_input": "pose_array",
        "live_mode": cfg.live_mode,
        "use_sim_time": True,
        "align_source": "imu",
    }
    specs = {"sim_node": ("m3imic_sim", "sim_node", sim)}
    if cfg.bridge:
        sim["interface"] = "lowlevel"
        specs["bridge"] = ("m3imic_bridge", "g1_bridge_node", {"use_sim_time": True})
    if cfg.leg_odometry:
        specs["leg_odometry"] = ("m3imic_controller", "leg_odometry_node", {"use_sim_time": True})
    specs |= {
        "policy_node": ("m3imic_controller", "policy_node", pol),
        "reference": ("m3imic_reference", "mocap_ee_node", ref),
    }
    if cfg.rig:
        rig = {"lead_in": cfg.lead_in}
        if cfg.clip:
            rig["clip"] = cfg.clip
        specs["rig"] = ("m3imic_reference", "mocap_rig_node", rig)
    return specs


class TeleopRun(StackRun):
    """The gantry sequence on the realtime sim (see the module docstring)."""

    def __init__(
        self, cfg: TeleopConfig, launch: Callable, context, log: Callable[[str], None] = print
    ) -> None:
        clip = ReferenceClip.load(cfg.clip)
        super().__init__(
            StackConfig(modality="ee", clip=str(clip.path), clock_mode="realtime", hold_base=True),
            launch,
            context,
            clip=clip,
            log=log,
            ground_truth=False,
        )
        self.tcfg = cfg
        self.specs = teleop_specs(cfg)
        self.events: list[tuple[float, str]] = []  # (wall s since start, what happened)
        self.latency: list[float] = []  # /policy/status reference_latency while TRACKING, free base
        self.input_age: list[float] = []
        self.released_at: float | None = None

    def _event(self, text: str) -> None:
        t = time.monotonic() - (self.wall_start or time.monotonic())
        self.events.append((round(t, 2), text))
        self.log(f"[teleop] {t:6.1f} s  {text}")

    def _policy(self) -> str:
        st = self.monitor.policy_status
        return st.state if st is not None else "?"

    def _wait(self, pred: Callable[[], bool], timeout: float, what: str) -> None:
        if not self.spin_until(pred, timeout):
            st = self.monitor.policy_status
            raise RuntimeError(
                f"teleop: {what} not reached in {timeout:.0f} s (policy "
                f"{self._policy()}: {st.message if st else 'no status'})"
            )

    def _call_enable(self) -> str:
        from std_srvs.srv import Trigger

        cli = self.monitor.node.create_client(Trigger, "/policy/enable")
        res = self.call(cli, Trigger.Request())
        if not res.success:
            raise RuntimeError(f"/policy/enable refused: {res.message}")
        return res.message

    def _set_gantry(self, held: bool) -> str:
        from std_srvs.srv import SetBool

        cli = self.monitor.node.create_client(SetBool, "/sim/hold_base")
        return self.call(cli, SetBool.Request(data=held)).message

    def start(self, startup_timeout: float = 240.0, reference_timeout: float = 60.0) -> None:
        self.wall_start = time.monotonic()
        m = self.monitor
        self._event(STEPS[0][0])
        self.start_node("sim_node")
        if "bridge" in self.specs:
            self.start_node("bridge")
            self.enable_bridge()
            self._event("bridge enabled: the hanging robot is damped")
        if "leg_odometry" in self.specs:
            self.start_node("leg_odometry")
        self.start_node("policy_node")
        self._wait(lambda: self._policy() == "STANDBY", startup_timeout, "STANDBY")
        self._event("STANDBY on the gantry")
        self._event(STEPS[1][0])
        self.start_node("reference")
        if "rig" in self.specs:
            # the stand-in for the operator's rig, which is not the robot's computer: its start-up
            # (a core for 1.5 s: imports, the model, the clip's links) must not take the periods
            # of the sim, bridge and policy, which it did on two cores
            self.start_node("rig", prefix=RIG_PREFIX)

        def live() -> bool:
            r = m.reference_status
            return r is not None and r.state == "LIVE"

        self._wait(live, reference_timeout, "a LIVE rig stream")
        r = m.reference_status
        self._event(f"stream LIVE: {r.message}")
        self._event(STEPS[2][0])
        self._event(f"/policy/enable: {self._call_enable()}")
        self._wait(lambda: self._policy() == "TRACKING", 10.0, "TRACKING")
        self._event("TRACKING on the gantry")
        self.spin_for(self.tcfg.settle)
        self._event(STEPS[3][0])
        self._event(f"/sim/hold_base false: {self._set_gantry(False)}")
        self.released_at = time.monotonic()

    def run_live(self) -> bool:
        """Track ``seconds`` on the free base; False when the robot fell or tracking stopped."""
        m = self.monitor
        end = time.monotonic() + self.tcfg.seconds
        last_seen = None
        ok = True
        while time.monotonic() < end:
            self.spin_for(0.1)
            st = m.policy_status
            if st is not None and st is not last_seen:
                last_seen = st
                if st.state == "TRACKING" and st.reference_latency >= 0:
                    self.latency.append(st.reference_latency)
            r = m.reference_status
            if r is not None and r.input_age >= 0:
                self.input_age.append(r.input_age)
            if m.sim_fallen:
                self._event("the robot FELL")
                ok = False
                break
            if self._policy() != "TRACKING":
                self._event(f"tracking stopped: {self._policy()} ({st.message if st else ''})")
                ok = False
                break
        if ok:
            self._event(f"stood and tracked {self.tcfg.seconds:g} s on the free base")
        return ok

    def teleop_result(self, ok: bool) -> dict:
        lat = np.asarray(self.latency, float)
        age = np.asarray(self.input_age, float)
        r = self.monitor.reference_status
        return {
            "ok": ok,
            "live_mode": self.tcfg.live_mode,
            "fell": bool(self.monitor.sim_fallen),
            "policy_states": self.monitor.policy_states_seen,
            "events": self.events,
            "reference_latency_mean_s": float(lat.mean()) if lat.size else None,
            "reference_latency_max_s": float(lat.max()) if lat.size else None,
            "input_age_mean_s": float(age.mean()) if age.size else None,
            "preview_delay_s": float(r.preview_delay) if r is not None else None,
            "heading_offset_rad": float(r.heading_offset) if r is not None else None,
            "nonfinite_commands": self.monitor.nonfinite_commands,
        }
