"""The simulated stack as processes: sim node, one reference node, policy node — plus a monitor.

What runs (the same executables as this package's ``launch/sim_stack.launch.py``, with the
parameters a tracking run needs):

* ``m3imic_sim sim_node`` — ``clock_mode`` lockstep or realtime, optional
  gantry (``hold_base``) and MP4 (``video_path``);
* the reference node of the modality (``joint_replay_node``, ``smplx_node``
  or ``mocap_ee_node source:=file``) playing the clip **once, as recorded**
  (``align_source:=none``) on the sim clock;
* ``m3imic_controller policy_node`` with the artifact, ``auto_enable``, and
  ramp / blend of 0 s: the robot is reset to the clip's first frame (the
  training environment's reference-state initialisation, at rest), so there
  is no pose to ramp from and the policy takes over on its first tick.

Start-up order keeps the run deterministic in lockstep: the sim is paused
and reset to the clip's first frame, then the reference and policy nodes
start (the policy takes tens of seconds to load on a small machine). The
paused sim repeats ``/clock`` with the same time, on which the reference
node sends its window for that instant (frame 0); only once the policy
node reports that window (``/policy/status``: its clock at the paused time,
``reference_age`` 0 — the start gate of ``docs/interfaces.md``) is the sim
resumed. From then on the policy holds any tick whose window has not
arrived yet (``lockstep_reference_wait``), so every tick uses the window
for its own period, whatever the machine's load: the policy tracks from
clip frame 1 (frame 0 is the lockstep sim's idle advance before the first
command).

The processes are started through a ``launch(package, executable,
parameters=..., node_name=..., prefix=...)`` callable returning an object with
``alive()``, ``stop()`` and ``log_text()``: :class:`NodeProcess` here for
the demo, the ``start_node`` fixture of the repository's ``conftest.py`` in tests (its
own ROS domain per test).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from m3imic_core import robot
from m3imic_ros import convert

from . import node_process
from .clips import ReferenceClip
from .monitor import REFERENCE_TOPICS, Monitor, command_kind  # noqa: F401 - command_kind: API
from .recorder import TrackingRecorder
from .ros_args import node_command
from .ros_domain import DomainLease, isolated_env  # noqa: F401 - part of this module's API (demo, parity)

MODALITIES = ("robot", "human", "ee")
REFERENCE_NODES = {"robot": "joint_replay_node", "human": "smplx_node", "ee": "mocap_ee_node"}


@dataclass
class StackConfig:
    modality: str = "robot"
    clip: str = ""  # '' = registry default (m3imic_core.motion.default_clip_path)
    seconds: float = 8.0  # of clip time to track (capped by the clip's length)
    clock_mode: str = "lockstep"
    hold_base: bool = False
    policy: str = ""  # '' = the shipped m3imic_core/policies/default.safetensors
    video_path: str = ""
    workdir: Path = Path("outputs/demo")
    sim_params: dict = field(default_factory=dict)  # extra sim_node parameters
    policy_params: dict = field(default_factory=dict)  # extra policy_node parameters
    reference_params: dict = field(default_factory=dict)
    # the robot's own message path: sim_node interface:=lowlevel behind g1_bridge_node (lockstep:
    # one LowCmd per command; realtime: LowCmd at 500 Hz on the sim's /clock, as on the robot)
    bridge: bool = False
    bridge_params: dict = field(default_factory=dict)
    record_path: str = ""  # a rosbag2 folder (MCAP) to record every topic into ('' = off)
    # serve the browser view (m3imic_viewer viewer_node) on this port (0 = off)
    viewer_port: int = 0
    # the policy's odometry (a policy with the anchor position error) from leg_odometry_node, as on
    # a G1, instead of the sim's ground truth
    leg_odometry: bool = False

    def __post_init__(self) -> None:
        if self.modality not in MODALITIES:
            raise ValueError(f"modality {self.modality!r}: choose one of {list(MODALITIES)}")
        if self.clock_mode not in ("lockstep", "realtime"):
            raise ValueError(f"clock_mode {self.clock_mode!r}: choose lockstep or realtime")
        if not 0.1 <= self.seconds <= 600.0:
            raise ValueError(f"seconds {self.seconds}: must be in [0.1, 600]")


def node_parameters(cfg: StackConfig, clip: ReferenceClip) -> dict[str, tuple[str, str, dict]]:
    """name -> (package, executable, parameters) of the three nodes."""
    sim = {"clock_mode": cfg.clock_mode, "hold_base": cfg.hold_base, "publish_ground_truth": True}
    if cfg.video_path:
        sim["video_path"] = str(cfg.video_path)
    if cfg.bridge:
        # the sim speaks LowCmd / LowState. Lockstep: its clock goes to /sim/clock and the bridge
        # relays /clock after each state it has turned into /joint_states + /imu (so a tick never
        # sees a stale state); real time: the sim publishes /clock itself, as for the direct path
        sim["interface"] = "lowlevel"
        if cfg.clock_mode == "lockstep":
            sim["clock_topic"] = "/sim/clock"
    sim.update(cfg.sim_params)
    ref = {"use_sim_time": True, "mode": "once", "autostart": True, "align_source": "none"}
    if cfg.modality == "human":
        ref["clip"] = str(clip.write_amass(Path(cfg.workdir) / f"{clip.path.stem}_smplx.npz"))
        # the file's translation is the G1 clip's own pelvis (ReferenceClip.write_amass): no human
        # to G1 scaling of its velocity
        ref["root_velocity_scale"] = 1.0
    else:
        ref["clip"] = str(clip.path)
    if cfg.modality == "ee":
        ref["source"] = "file"
    ref.update(cfg.reference_params)
    # The robot starts in the clip's first pose, so the node's "reference too far to start" check has nothing
    # to protect here — but a reference that reaches the policy a few periods late finds the robot already
    # pulled toward the default pose by STANDBY, and the built-in walk's right shoulder yaw (0.63 rad from
    # the default) sits right at the default 0.6 rad bound. Widened, not disabled.
    pol = {
        "modality": cfg.modality,
        "auto_enable": True,
        "ramp_duration": 0.0,
        "blend_duration": 0.0,
        "use_sim_time": True,
        "start_max_joint_error": 1.0,
        # the sim's ground truth stands in for a state estimator; only a policy trained with the
        # anchor position error subscribes to it
        "odometry_topic": "/sim/ground_truth/odom",
    }
    if cfg.clock_mode == "lockstep":  # hold a tick until the window for its period has arrived
        pol["lockstep_reference_wait"] = (
            0.8  # below the sim's lockstep_idle_timeout (1 s), which would advance in DAMPING
        )
        # the sim stands paused at the clip's first frame until the start gate: the policy's first tick waits
        # there for the first window (else its clock and robot state, arriving first, get frame 0 a STANDBY)
        pol["lockstep_first_window_wait"] = 10.0
    if cfg.policy:
        pol["policy"] = str(cfg.policy)
    if cfg.leg_odometry:
        pol["odometry_topic"] = "/odom"
    pol.update(cfg.policy_params)
    specs = {"sim_node": ("m3imic_sim", "sim_node", sim)}
    if cfg.bridge:
        # lockstep: one LowCmd per /joint_command (the sim advances one period per LowCmd); real
        # time: as on the robot, the newest command resent at command_rate (500 Hz), on sim time
        bridge = (
            {"command_rate": 0.0, "clock_relay": True}
            if cfg.clock_mode == "lockstep"
            else {"use_sim_time": True}
        )
        bridge.update(cfg.bridge_params)
        specs["bridge"] = ("m3imic_bridge", "g1_bridge_node", bridge)
    if cfg.leg_odometry:
        specs["leg_odometry"] = ("m3imic_controller", "leg_odometry_node", {"use_sim_time": True})
    specs |= {
        "reference": ("m3imic_reference", REFERENCE_NODES[cfg.modality], ref),
        "policy_node": ("m3imic_controller", "policy_node", pol),
    }
    if cfg.record_path:
        specs["bag_record"] = ("m3imic_bringup", "bag_record", {"path": str(cfg.record_path)})
    if cfg.viewer_port:
        specs["viewer_node"] = ("m3imic_viewer", "viewer_node", {"port": int(cfg.viewer_port)})
    return specs


# ------------------------------------------------------------ processes ---
def executable(package: str, exe: str) -> Path:
    """Where ``ros2 run`` finds an executable: <prefix of package>/lib/<package>/<exe>."""
    from ament_index_python.packages import get_package_prefix

    return Path(get_package_prefix(package)) / "lib" / package / exe


class NodeProcess(node_process.NodeProcess):
    """An installed node run as ``ros2 run`` would, output to ``log_dir/<name>.log``, stopped with SIGINT."""

    def __init__(
        self,
        package: str,
        exe: str,
        *,
        parameters: dict | None = None,
        node_name: str | None = None,
        log_dir: Path = Path("."),
        env: dict | None = None,
        prefix: tuple[str, ...] = (),
    ) -> None:
        # prefix: a wrapper the node runs under, e.g. ("chrt", "-f", "50") for SCHED_FIFO
        cmd = node_command(
            executable(package, exe), node_name=node_name, parameters=parameters, prefix=prefix
        )
        e = dict(os.environ if env is None else env)
        e.setdefault("PYTHONUNBUFFERED", "1")
        e.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
        super().__init__(cmd, name=node_name or exe, log_dir=log_dir, env=e)

    def stop(self, timeout: float = 15.0) -> int:
        return super().stop(timeout)


# ------------------------------------------------------------------ run ---
class StackRun:
    """One tracking run of the stack: start, spin, record, stop.

    ``launch`` starts a node process (see the module docstring); ``context``
    is the rclpy context the monitor runs in (on the nodes' ROS domain).
    """

    def __init__(
        self,
        cfg: StackConfig,
        launch: Callable,
        context,
        clip: ReferenceClip | None = None,
        log: Callable[[str], None] = print,
        ground_truth: bool = True,
    ) -> None:
        from m3imic_ros.node_main import make_executor

        self.cfg = cfg
        self.launch = launch
        self.log = log
        self.clip = clip or ReferenceClip.load(cfg.clip)
        self.recorder = TrackingRecorder(self.clip, cfg.seconds)
        self.monitor = Monitor(context, self.recorder, cfg.modality, ground_truth)
        self.executor = make_executor(context=context)  # the monitor takes every state the nodes do
        self.executor.add_node(self.monitor.node)
        self.specs = node_parameters(cfg, self.clip)
        self.procs: dict[str, object] = {}
        self._stopped: set[str] = set()  # names stopped on purpose (not reported as crashes)
        self.strict = True  # a node exiting on its own raises in spin_until
        self.wall_start: float | None = None
        self.wall_tracking: float | None = None

    # --------------------------------------------------------- plumbing
    def spin_until(self, pred: Callable[[], bool], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if pred():
                return True
            self.executor.spin_once(timeout_sec=0.05)
            self._check_alive()
        return pred()

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def _check_alive(self) -> None:
        for name, p in self.procs.items():
            if not p.alive() and name not in self._stopped:
                self._stopped.add(name)
                self.log(f"[stack] {name} exited unexpectedly; its log:\n{p.log_text()[-3000:]}")
                if self.strict:
                    raise RuntimeError(f"{name} exited unexpectedly (log above)")

    def call(self, client, request, timeout: float = 30.0, attempt_timeout: float = 5.0):
        """Call a service, asking again every ``attempt_timeout`` s until ``timeout``.

        Only for idempotent requests (pause, reset to a pose, enable): right after a server appears,
        ``service_is_ready`` can be true while the server's response writer has not yet matched this
        client's reader; the server then logs "failed to send response (timeout)" and the answer is
        lost for good, so waiting longer does not help but asking again does.
        """
        deadline = time.monotonic() + timeout
        if not self.spin_until(client.service_is_ready, timeout):
            raise RuntimeError(f"service {client.srv_name} not available after {timeout:.0f} s")
        attempts = 0
        while True:
            attempts += 1
            fut = client.call_async(request)
            if self.spin_until(
                fut.done, max(0.0, min(attempt_timeout, deadline - time.monotonic()))
            ):
                return fut.result()
            client.remove_pending_request(fut)
            if time.monotonic() >= deadline:
                raise RuntimeError(
                    f"service {client.srv_name} did not answer in {timeout:.0f} s ({attempts} requests)"
                )
            self.log(
                f"[stack] {client.srv_name}: no answer in {attempt_timeout:.0f} s; asking again"
            )

    def start_node(self, name: str, prefix: tuple[str, ...] = ()):
        """Start ``specs[name]``; ``prefix`` wraps it (``("nice", "-n", "10")``)."""
        pkg, exe, params = self.specs[name]
        self._stopped.discard(name)
        self.procs[name] = self.launch(pkg, exe, parameters=params, node_name=name, prefix=prefix)
        return self.procs[name]

    def stop_node(self, name: str) -> int:
        self._stopped.add(name)
        return self.procs[name].stop()

    def reset_to_clip_start(self) -> None:
        pos, quat, q = self.clip.start_pose()
        req = self.monitor.ResetRobot.Request()
        req.to_default = False
        convert.set_pose(req.root_pose, pos, quat)
        req.joint_names = list(robot.JOINT_NAMES)
        req.joint_positions = [float(v) for v in q]
        res = self.call(self.monitor.cli_reset, req)
        if not res.success:
            raise RuntimeError(f"/sim/reset to the clip's first frame refused: {res.message}")

    def pause(self, paused: bool) -> None:
        res = self.call(self.monitor.cli_pause, self.monitor.SetBool.Request(data=paused))
        if not res.success:
            raise RuntimeError(f"/sim/pause {paused}: {res.message}")

    def enable_bridge(self, timeout: float = 60.0) -> None:
        """The operator's step: ``/bridge/enable`` until the bridge, holding the robot's state, accepts."""
        from std_srvs.srv import SetBool

        cli = self.monitor.node.create_client(SetBool, "/bridge/enable")
        deadline = time.monotonic() + timeout
        while True:
            res = self.call(
                cli, SetBool.Request(data=True), timeout=max(1.0, deadline - time.monotonic())
            )
            if res.success:
                self.log(f"[stack] bridge enabled: {res.message}")
                return
            if time.monotonic() >= deadline:
                raise RuntimeError(f"/bridge/enable refused for {timeout:.0f} s: {res.message}")
            self.spin_for(0.5)

    # ------------------------------------------------------------- run
    def start(self, startup_timeout: float = 240.0, reference_timeout: float = 30.0) -> None:
        """Sim paused at the clip's first frame, reference + policy up, the policy holding the reference
        for the paused instant (``reference_timeout`` s wall at most), then resume."""
        self.wall_start = time.monotonic()
        m = self.monitor
        # first: the bag gets every topic from its start, the view every frame
        for extra in ("bag_record", "viewer_node"):
            if extra in self.specs:
                self.log(f"[stack] starting {extra}")
                self.start_node(extra)
        self.log(
            f"[stack] starting sim_node ({self.cfg.clock_mode}{', base held' if self.cfg.hold_base else ''})"
        )
        self.start_node("sim_node")
        self.pause(True)
        self.reset_to_clip_start()
        if "bridge" in self.specs:
            self.start_node("bridge")
            self.enable_bridge()
        self.log(
            f"[stack] sim paused at the first frame of {self.clip.name}; starting "
            f"{self.specs['reference'][1]} and policy_node"
        )
        if "leg_odometry" in self.specs:
            self.start_node("leg_odometry")
        self.start_node("reference")
        self.start_node("policy_node")
        topic = REFERENCE_TOPICS[self.cfg.modality]
        n = m.node

        def up() -> bool:
            # policy running, reference publishing-ready, and the policy's reference subscription and both
            # nodes' /clock subscriptions announced: a reference that reaches the policy late leaves the
            # robot in STANDBY while the clip runs on (and a free robot sags away from the clip's pose,
            # until the policy refuses the reference as too far)
            # (and the policy's /joint_command writer matched with the monitor, which scores every command)
            return (
                m.policy_status is not None
                and n.count_publishers(topic) > 0
                and n.count_subscribers(topic) >= 2
                and n.count_subscribers("/clock") >= 3
                and m.command_writers_matched > 0
            )

        if not self.spin_until(up, startup_timeout):
            raise RuntimeError(
                f"stack not up after {startup_timeout:.0f} s (policy status seen: "
                f"{m.policy_status is not None}, {topic}: {n.count_publishers(topic)} publishers, "
                f"{n.count_subscribers(topic)} subscribers; /clock: {n.count_subscribers('/clock')} "
                f"subscribers; /joint_command writers matched: {m.command_writers_matched})"
            )
        self.spin_for(1.0)  # let DDS match the endpoints it has just announced
        self.log(
            f"[stack] all nodes up after {time.monotonic() - self.wall_start:.1f} s; waiting for the "
            "policy's first reference"
        )
        self.wait_for_policy_reference(reference_timeout)
        self.log(
            f"[stack] policy has the reference for t = {m.clock:.2f} s after "
            f"{time.monotonic() - self.wall_start:.1f} s; resuming the sim"
        )
        self.pause(False)
        self.wall_tracking = time.monotonic()

    def policy_has_reference(self) -> bool:
        """The start gate: the policy node, on the paused sim's clock, holds the window for that instant
        and has the robot's state.

        Read off ``/policy/status`` (docs/interfaces.md, "Start gate"): its stamp is the policy's
        clock, ``reference_age`` the age of its newest reference of the active modality (-1: none).
        While the sim stands still the reference node re-sends its window on every repeated
        ``/clock``, so this becomes true without the clock moving. The monitor must have the window
        too: the recorder's clip frame 0 is its stamp. (In lockstep the policy node also commands the
        paused instant once it has robot state and the window, and the sim applies that command in the
        first period after the resume. The gate does not wait for that command: one published before
        the policy's publisher has matched its subscribers is lost, and then the sim's idle advance
        moves the robot on instead — waiting would not bring it back.)
        """
        m = self.monitor
        st = m.policy_status
        if st is None or m.clock is None or m.references == 0:
            return False
        on_clock = abs(convert.stamp_seconds(st) - m.clock) < 1e-6
        # the robot's state too: the policy's state subscription can match its publisher later than
        # the reference one (the bridge's /joint_states start with the bridge); resumed then, the
        # robot stood damped for the first half second and fell
        half = 0.5 * robot.CONTROL_DT
        return on_clock and 0.0 <= st.reference_age < half and 0.0 <= st.state_age < half

    def wait_for_policy_reference(self, timeout: float) -> None:
        """Spin (sim paused) until :meth:`policy_has_reference`; raise naming what did not arrive."""
        if self.spin_until(self.policy_has_reference, timeout):
            return
        m = self.monitor
        topic = REFERENCE_TOPICS[self.cfg.modality]
        st = m.policy_status
        ref_st = m.reference_status
        policy = (
            "no /policy/status"
            if st is None
            else f"/policy/status at t = {convert.stamp_seconds(st):.3f} s, state "
            f"{st.state}, reference_age {st.reference_age:.3f} s, state_age {st.state_age:.3f} s "
            f"(-1: none), {st.dropped_references} "
            f"references dropped ({st.message})"
        )
        raise RuntimeError(
            f"the policy has no reference on {topic} for the paused sim's time after {timeout:.0f} s "
            f"(sim clock {'never received' if m.clock is None else f'{m.clock:.3f} s'}; {policy}; the monitor "
            f"received {m.references} {topic} messages; /reference/status: "
            f"{'none' if ref_st is None else f'{ref_st.state}: {ref_st.message}'})"
        )

    def run_to_end(self, timeout: float = 600.0) -> bool:
        """Spin until the recorder has every frame (or ``timeout`` s wall); True if complete."""
        t0 = last_log = time.monotonic()

        def progress() -> bool:
            nonlocal last_log
            if time.monotonic() - last_log > 10.0:
                last_log = time.monotonic()
                st = self.monitor.policy_status.state if self.monitor.policy_status else "?"
                done = self.recorder.frames[-1] if self.recorder.frames else 0
                self.log(
                    f"[stack] clip frame {done}/{self.recorder.last_frame}, policy {st}, "
                    f"{eta_text(done, self.recorder.last_frame, last_log - t0)}"
                )
            return self.recorder.done

        if not self.spin_until(progress, timeout):
            return False
        # The command of the last scored period produced the sample that ended the run, but the two come
        # on different topics, each with its own backlog in a busy monitor (seen: the commands of the last
        # 40 frames still queued when the samples were complete): take the commands too, or those frames
        # would count as not commanded. Commands really lost still show (untracked_frames: "none").
        last = self.recorder.last_frame - 1
        self.spin_until(
            lambda: any(
                (self.recorder.frame_at(t) or -1) >= last for t, _ in self.monitor.command_log[-3:]
            ),
            15.0,
        )
        return True

    def close(self) -> dict[str, int]:
        rcs = {}
        for name in reversed(list(self.procs)):
            if name not in self._stopped or self.procs[name].alive():
                self._stopped.add(name)
                rcs[name] = self.procs[name].stop()
        self.executor.remove_node(self.monitor.node)
        self.monitor.node.destroy_node()
        self.executor.shutdown(timeout_sec=1.0)
        return rcs

    def result(self) -> dict:
        s = self.recorder.summary()
        m = self.monitor
        s.update(
            {
                "modality": self.cfg.modality,
                "clip": self.clip.name,
                "clip_path": str(self.clip.path),
                "clock_mode": self.cfg.clock_mode,
                "hold_base": self.cfg.hold_base,
                "sim_fallen": m.sim_fallen,
                "policy_states": m.policy_states_seen,
                "commands": m.commands,
                "nonfinite_commands": m.nonfinite_commands,
                "first_tracking_frame": self.first_tracking_frame(),
                "tracking_fraction": self.tracking_fraction(),  # from the commands (exact), not /policy/status
                "untracked_frames": self.untracked_frames(),
                "commands_lost": m.commands_lost,  # as the middleware reports them to the monitor
                "reference_lag_max_s": m.reference_lag_max,
                "curve_frames": list(self.recorder.frames),
                "curve_mpkpe_mm": list(self.recorder.acc.curve_mpkpe_mm),
                "wall_s": None
                if self.wall_tracking is None
                else time.monotonic() - self.wall_tracking,
            }
        )
        return s

    def first_tracking_frame(self) -> int | None:
        """Clip frame of the policy's first own command: frames 0 … this − 1 were commanded STANDBY.

        From the stamps of ``/joint_command`` (sim time) rather than the 10 Hz
        wall-clock ``/policy/status``, so it is exact in lockstep.
        """
        for stamp, kind in self.monitor.command_log:
            f = self.recorder.frame_at(stamp)
            if f is not None and f >= 0 and kind == "TRACKING":
                return f
        return None

    def _command_kinds(self) -> dict[int, str]:
        """Clip frame -> kind of the first command the monitor received stamped at it."""
        kinds: dict[int, str] = {}
        for stamp, kind in self.monitor.command_log:
            f = self.recorder.frame_at(stamp)
            if f is not None:
                kinds.setdefault(f, kind)
        return kinds

    def tracking_fraction(self) -> float:
        """Share of the scored periods (frames 0 … last − 1 command frames 1 … last) driven by the policy."""
        kinds = self._command_kinds()
        n = self.recorder.last_frame
        return sum(kinds.get(f) == "TRACKING" for f in range(n)) / max(n, 1)

    def untracked_frames(self) -> list[tuple[int, str]]:
        """(frame, kind) of the scored periods not driven by the policy; kind "none" where the monitor
        received no command stamped at that frame (the diagnosis of a low ``tracking_fraction``)."""
        kinds = self._command_kinds()
        return [
            (f, kinds.get(f, "none"))
            for f in range(self.recorder.last_frame)
            if kinds.get(f) != "TRACKING"
        ]


def eta_text(done: int, total: int, elapsed_s: float) -> str:
    """``"ETA 1m05s"`` from the rate so far (``"ETA ?"`` before the first frame)."""
    if done <= 0 or elapsed_s <= 0.0:
        return "ETA ?"
    left = max(total - done, 0) * elapsed_s / done
    return f"ETA {int(left // 60)}m{int(left % 60):02d}s"
