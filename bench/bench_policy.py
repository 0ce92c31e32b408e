#!/usr/bin/env python3
"""Benchmark of policy_node: per-tick compute time and tick-period jitter, per modality.

    source scripts/env.sh
    python bench/bench_policy.py                     # 5 min per modality + 1 min baseline
    python bench/bench_policy.py --duration 30 --baseline-duration 10   # quick look

For each modality the installed ``policy_node`` (as ``ros2 run`` starts it,
wall clock, auto-enabled) runs against a replayer process that publishes a
recorded G1 motion (a registry clip from m3imic_core.motion) as
/joint_states + /imu at 200 Hz and the matching reference of that modality
at 50 Hz, so the node tracks for the whole run. The node logs every tick
(``timing_log``); printed here over the TRACKING ticks:

* compute: observation + inference + publish inside the tick, p50/p99/max;
* period jitter: |tick period - 20 ms|, p50/p99/max, and missed ticks
  (period > 1.5 x 20 ms).

Baseline, measured in the same run: a bare rclpy node with a 50 Hz timer
that does nothing, against the same replayer — the jitter this machine's
scheduler and the Python executor give without any policy work.

Witnesses: beside every run, one process per CPU, pinned to it and at the
node's priority, sleeps 1 ms at a time and keeps its wake-up times. For a
missed tick the script prints each witness' longest gap over that period:
when every CPU's witness stalled too, the virtual machine stopped (the
host's doing), not the node. With ``realtime_priority`` the replayer runs
under SCHED_FIFO two below it, as a robot's state bridge would.
The policy is the shipped artifact (m3imic_core's ``default.safetensors``), whose
network the node runs in NumPy (``inference_backend``); ``--policy random``
takes a random-weights artifact of the real sizes (m3imic_controller.testing),
which the node runs in TorchScript (it is not a ``DeployedPolicy``), and
``--policy PATH`` any other.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
import rosutil  # noqa: E402

PERIOD = 0.02


# ---------------------------------------------------------------- replayer
def replay(modality: str, duration: float, prio: int = 0) -> None:
    """Publish a recorded motion's state stream (200 Hz) and reference windows (50 Hz).

    With ``prio`` > 0 the replayer (and the middleware threads it starts) runs under
    SCHED_FIFO, as a robot's state bridge would: at normal priority beside a training
    run it once stopped publishing for longer than the node's ``state_timeout``,
    which ended the run in DAMPING.
    """
    if prio > 0:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu, JointState

    from m3imic_controller import testing
    from m3imic_controller.safety import RobotKinematics
    from m3imic_core import layout, motion, robot
    from m3imic_core import rotations as rot
    from m3imic_ros import convert
    from m3imic_ros.references import MESSAGE_TYPES, SMPLX_CANONICAL_TO_ZUP

    clip = motion.load_clip(motion.default_clip_path()).resample(robot.MOTION_FPS)
    T = clip.num_frames
    jvel = np.gradient(clip.joint_pos, 1.0 / clip.fps, axis=0)
    # body angular velocity from consecutive root orientations
    dq = rot.quat_mul(rot.quat_conjugate(clip.root_quat[:-1]), clip.root_quat[1:])
    gyro = np.vstack([rot.quat_to_axis_angle(dq) * clip.fps, np.zeros((1, 3))])
    kin = RobotKinematics()
    poses = [kin.end_effector_poses(q) for q in clip.joint_pos]
    ee_pos, ee_quat = np.stack([p for p, _ in poses]), np.stack([q for _, q in poses])
    m_quat = rot.matrix_to_quat(SMPLX_CANONICAL_TO_ZUP)
    human_pose = 0.1 * np.random.default_rng(0).standard_normal((T, 21, 3))

    rclpy.init()
    node = rclpy.create_node("bench_replayer")
    best_effort = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    pub_js = node.create_publisher(JointState, "/joint_states", best_effort)
    pub_imu = node.create_publisher(Imu, "/imu", best_effort)
    pub_ref = node.create_publisher(MESSAGE_TYPES[modality], f"/reference/{modality}", 1)
    t0 = time.monotonic()
    k = {"n": 0}
    offs = np.asarray(layout.WINDOW_OFFSETS)

    def frame() -> int:
        return int((time.monotonic() - t0) * robot.MOTION_FPS) % T

    def on_state() -> None:
        f = frame()
        js = JointState(
            name=list(robot.JOINT_NAMES),
            position=clip.joint_pos[f].tolist(),
            velocity=jvel[f].tolist(),
        )
        js.header.stamp = node.get_clock().now().to_msg()
        pub_js.publish(js)
        imu = Imu()
        imu.header.stamp = js.header.stamp
        convert.set_quat(imu.orientation, clip.root_quat[f])
        imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z = (
            float(v) for v in gyro[f]
        )
        pub_imu.publish(imu)

    def on_ref() -> None:
        f = frame()
        idx = np.minimum(f + offs, T - 1)
        now = convert.clock_seconds(node)
        if modality == "robot":
            msg = testing.robot_reference_msg(
                now, clip.joint_pos[idx], clip.root_quat[idx], frame_index=f
            )
        elif modality == "human":
            rq = rot.quat_mul(clip.root_quat[idx], np.broadcast_to(m_quat, (len(idx), 4)))
            msg = testing.human_reference_msg(now, human_pose[idx], rq, frame_index=f)
        else:
            msg = testing.ee_reference_msg(
                now, ee_pos[idx], ee_quat[idx], clip.root_quat[idx], frame_index=f
            )
        pub_ref.publish(msg)
        k["n"] += 1

    node.create_timer(0.005, on_state)
    node.create_timer(PERIOD, on_ref)
    try:
        while rclpy.ok() and time.monotonic() - t0 < duration:
            rclpy.spin_once(node, timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    node.destroy_node()
    rclpy.try_shutdown()


# ---------------------------------------------------------------- stall witness
def witness(duration: float, out: str, prio: int, cpu: int) -> None:
    """Sleep 1 ms at a time on one CPU, under SCHED_FIFO ``prio``, and keep every wake-up time.

    One witness runs pinned to each CPU beside the node. A wake-up gap far
    over 1 ms on a CPU means nothing at this priority could run there; gaps on
    every CPU over the same span of a missed tick mean the whole virtual
    machine stopped, which no setting of the node can help.
    """
    # started from a background shell SIGINT arrives ignored, and Python then installs no handler
    # for it: the stop would wait, then kill, and the stamps be lost
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.default_int_handler)
    os.sched_setaffinity(0, {cpu})
    if prio > 0:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
    stamps = np.empty(int(duration * 1000) + 1000)
    n, t0 = 0, time.monotonic()
    try:
        while n < stamps.size:
            stamps[n] = t = time.monotonic()
            n += 1
            if t - t0 > duration:
                break
            time.sleep(0.001)
    except KeyboardInterrupt:
        pass
    np.save(out, stamps[:n])


def witness_gaps(stamps: np.ndarray, t0: np.ndarray, t1: np.ndarray) -> np.ndarray:
    """The longest wake-up gap (s) of a witness that overlaps each interval [t0, t1]; NaN if it has none."""
    if stamps.size < 2:
        return np.full(np.shape(t0), np.nan)
    gap = np.diff(stamps)
    out = []
    for a, b in zip(np.atleast_1d(t0), np.atleast_1d(t1)):
        # gaps [stamps[i], stamps[i+1]] that overlap [a, b]
        lo, hi = (
            np.searchsorted(stamps, a, side="right") - 1,
            np.searchsorted(stamps, b, side="left"),
        )
        g = gap[max(lo, 0) : max(hi, 0)]
        out.append(float(g.max()) if g.size else np.nan)
    return np.array(out)


# ---------------------------------------------------------------- baseline
def bare_timer(duration: float, out: str, prio: int = 0) -> None:
    """A node with a 50 Hz timer and nothing else, subscribed to the same state stream."""
    import rclpy

    if prio > 0:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu, JointState

    from m3imic_controller import thread_stats
    from m3imic_ros.convert import clock_seconds

    rclpy.init()
    node = rclpy.create_node("bench_bare_timer")
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    node.create_subscription(JointState, "/joint_states", lambda m: None, qos)
    node.create_subscription(Imu, "/imu", lambda m: None, qos)
    stamps: list[float] = []
    computes: list[float] = []

    walls: list[float] = []
    sched: list[tuple[int, ...]] = []
    counters = thread_stats.ThreadCounters()

    def tick() -> None:
        sched.append(counters.sample())
        t = time.perf_counter()
        walls.append(t)
        stamps.append(clock_seconds(node))
        computes.append(time.perf_counter() - t)

    node.create_timer(PERIOD, tick)
    t0 = time.monotonic()
    while time.monotonic() - t0 < duration:
        rclpy.spin_once(node, timeout_sec=0.1)
    np.savez(
        out,
        compute=np.array(computes),
        period=np.diff(np.array(stamps)),
        state=np.array(["TRACKING"] * len(stamps)),
        wall=np.array(walls),
        sched=np.array(sched, dtype=np.int64),
    )
    node.destroy_node()
    rclpy.try_shutdown()


# ---------------------------------------------------------------- hypervisor steal
class StealSampler:
    """Samples the machine's steal time (``/proc/stat``: time a virtual CPU was ready but the
    hypervisor ran something else) every 5 ms on ``time.monotonic``, the clock of the node's
    ``perf_counter`` tick stamps: a missed tick whose period saw steal was the host's, not the node's."""

    def __init__(self) -> None:
        self.t: list[float] = []
        self.steal: list[float] = []  # seconds, all CPUs together
        self._stop = threading.Event()
        self._hz = os.sysconf("SC_CLK_TCK")
        self._thread = threading.Thread(target=self._run, daemon=True)

    def read(self) -> float | None:
        try:
            with open("/proc/stat") as f:
                fields = f.readline().split()
            return int(fields[8]) / self._hz
        except (OSError, IndexError, ValueError):
            return None  # not Linux, or a kernel without the column

    def _run(self) -> None:
        while not self._stop.is_set():
            v = self.read()
            if v is None:
                return
            self.t.append(time.monotonic())
            self.steal.append(v)
            self._stop.wait(0.005)

    def __enter__(self) -> StealSampler:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()

    def steal_between(self, t0: np.ndarray, t1: np.ndarray) -> np.ndarray:
        """Steal (s) in each interval [t0, t1], from the samples around it; NaN without samples."""
        if len(self.t) < 2:
            return np.full(np.shape(t0), np.nan)
        t, v = np.asarray(self.t), np.asarray(self.steal)
        lo = np.clip(np.searchsorted(t, t0, side="right") - 1, 0, t.size - 1)
        hi = np.clip(np.searchsorted(t, t1, side="left"), 0, t.size - 1)
        return v[hi] - v[lo]


# ---------------------------------------------------------------- analysis
def summarize(
    path: str, name: str, steal: StealSampler | None = None, witnesses: list[np.ndarray] = ()
) -> dict:
    from m3imic_controller import thread_stats

    d = np.load(path)
    state = d["state"]
    comp = d["compute"]
    per = d["period"]
    track = state == "TRACKING"
    # per-tick counters, cut to the ticks that were logged whole (a stop can land inside a tick)
    sched = d["sched"][: len(track)] if "sched" in d.files else None
    sched_end = d["sched_end"][: len(track)] if "sched_end" in d.files else None
    c = comp[track] * 1e3
    # period i is the time from tick i to tick i+1: keep those that end in TRACKING
    p = per[track[1:]] if len(per) == len(track) - 1 else per
    jit = np.abs(p - PERIOD) * 1e3
    missed = int(np.sum(p > 1.5 * PERIOD))
    pct = lambda a, q: float(np.percentile(a, q)) if a.size else float("nan")  # noqa: E731
    if "wall" in d.files and track.any():  # wall-clock span of the tracking ticks
        w = d["wall"][track]
        seconds = float(w[-1] - w[0] + PERIOD)
    else:
        seconds = float(p.sum()) if p.size else 0.0
    row = {
        "name": name,
        "ticks": int(track.sum()),
        "seconds": seconds,
        "compute_ms": {
            "p50": pct(c, 50),
            "p99": pct(c, 99),
            "max": float(c.max()) if c.size else float("nan"),
        },
        "period_ms_mean": float(p.mean() * 1e3) if p.size else float("nan"),
        "jitter_ms": {
            "p50": pct(jit, 50),
            "p99": pct(jit, 99),
            "max": float(jit.max()) if jit.size else float("nan"),
        },
        "missed_ticks": missed,
    }
    if steal is not None and "wall" in d.files and len(d["wall"]) == len(track):
        # the missed ticks' periods (tick i-1 -> i, perf_counter = CLOCK_MONOTONIC) against the host's steal
        w = d["wall"]
        late = np.nonzero((np.diff(w) > 1.5 * PERIOD) & track[1:])[0]
        st = steal.steal_between(w[late], w[late + 1])
        total = (
            steal.steal_between(np.array([w[track][0]]), np.array([w[track][-1]]))[0]
            if track.any()
            else np.nan
        )
        row["steal"] = {
            "missed_with_steal": int(np.sum(st > 0)),
            "missed_wall": int(late.size),
            "seconds_total": float(total),
        }
        if sched is not None and len(sched) == len(w):
            # the executor thread's own account of each late period (m3imic_controller.thread_stats)
            row["late_periods"] = [
                {"period_ms": 1e3 * float(w[k + 1] - w[k]), "steal_ms": 1e3 * float(x), **e}
                for k, x, e in zip(late, st, thread_stats.explain_periods(sched, late, late + 1))
            ]
            gaps = [witness_gaps(ws, w[late], w[late + 1]) for ws in witnesses]
            for i, lp in enumerate(row["late_periods"]):
                lp["witness_gap_ms"] = [1e3 * float(g[i]) for g in gaps]
    if witnesses and "wall" in d.files and track.any():
        # stalls of the witnesses alone over the tracking span: how often the machine stopped at all
        a, b = d["wall"][track][0], d["wall"][track][-1]
        row["witness_stalls_over_30ms"] = [
            int(np.sum(np.diff(ws[(ws >= a) & (ws <= b)]) > 1.5 * PERIOD)) for ws in witnesses
        ]
    if (
        sched is not None
        and sched_end is not None
        and len(sched) == len(sched_end) == len(track)
        and track.any()
    ):
        # the slowest 1 % of tracking ticks: was their compute time spent running, or queued for a CPU?
        idx = np.nonzero(track)[0]
        slow = idx[comp[idx] >= np.percentile(comp[idx], 99)]
        both = np.concatenate([sched, sched_end])
        ex = thread_stats.explain_periods(both, slow, slow + len(track))
        # CPU the executor thread spent outside the ticks (state and reference callbacks, prewarm, the
        # executor's own wait / dispatch loop), per 20 ms period
        pair = idx[:-1][np.diff(idx) == 1]
        row["between_ticks_cpu_ms"] = float(
            np.median(1e-6 * (sched[pair + 1, 0] - sched_end[pair, 0]))
        )
        row["slowest_1pct"] = {
            "ticks": int(slow.size),
            "compute_ms": float(1e3 * comp[slow].mean()),
            "ran_ms": float(np.mean([e["ran_ms"] for e in ex])),
            "waited_ms": float(np.mean([e["waited_ms"] for e in ex])),
            "involuntary": int(sum(e["involuntary"] for e in ex)),
            "voluntary": int(sum(e["voluntary"] for e in ex)),
            "minor_faults": int(sum(e["minor_faults"] for e in ex)),
        }
    if "dropped_references" in d.files:
        row["dropped_references"] = int(d["dropped_references"])
    if "prewarm" in d.files and d["prewarm"].size and "wall" in d.files and track.any():
        # how long before each tracking tick its prewarm started (prewarm_lead as it happened)
        w, pw = d["wall"][track], np.sort(d["prewarm"])
        i = np.searchsorted(pw, w) - 1
        ok = i >= 0
        lead = (w[ok] - pw[i[ok]]) * 1e3
        lead = lead[lead < PERIOD * 1e3]
        row["prewarm_lead_ms"] = {"p1": pct(lead, 1), "p50": pct(lead, 50), "n": int(lead.size)}
    return row


def _start(cmd: list[str], domain: int, log: Path) -> subprocess.Popen:
    env = rosutil.isolated_env(domain)
    return subprocess.Popen(
        cmd, env=env, stdout=open(log, "wb"), stderr=subprocess.STDOUT, start_new_session=True
    )


def _stop(p: subprocess.Popen, timeout: float = 20.0) -> None:
    if p.poll() is None:
        p.send_signal(signal.SIGINT)
        try:
            p.wait(timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def run_phase(
    kind: str,
    modality: str,
    duration: float,
    policy: str,
    work: Path,
    domain: int,
    node_params: tuple[str, ...] = (),
) -> dict:
    out = work / f"{kind}_{modality}.npz"
    prios = [int(kv.split(":=")[1]) for kv in node_params if kv.startswith("realtime_priority:=")]
    prio = prios[-1] if prios else 0
    # the replayer below the node's middleware threads (prio - 1), the witnesses at the node's priority
    rep = _start(
        [
            sys.executable,
            __file__,
            "--replay",
            modality,
            "--replay-duration",
            str(duration + 240),
            "--replay-prio",
            str(max(1, prio - 2) if prio else 0),
        ],
        domain,
        work / f"replay_{kind}_{modality}.log",
    )
    wit_files = {
        c: work / f"witness_{kind}_{modality}_cpu{c}.npy" for c in sorted(os.sched_getaffinity(0))
    }
    wits = [
        _start(
            [
                sys.executable,
                __file__,
                "--witness",
                str(duration + 240),
                "--witness-out",
                str(f),
                "--witness-prio",
                str(prio),
                "--witness-cpu",
                str(c),
            ],
            domain,
            f.with_suffix(".log"),
        )
        for c, f in wit_files.items()
    ]
    load0 = os.getloadavg()[0]
    with StealSampler() as steal:
        if kind == "baseline":
            node = _start(
                [
                    sys.executable,
                    __file__,
                    "--bare-timer",
                    str(duration),
                    "--bare-out",
                    str(out),
                    "--bare-prio",
                    str(prio),
                ],
                domain,
                work / "bare.log",
            )
            node.wait(duration + 120)
        else:
            exe = rosutil.executable_path("m3imic_controller", "policy_node")
            log = work / f"policy_{modality}.log"
            node = _start(
                [
                    str(exe),
                    "--ros-args",
                    "-p",
                    f"policy:={policy}",
                    "-p",
                    f"modality:={modality}",
                    "-p",
                    "auto_enable:=true",
                    "-p",
                    "ramp_duration:=1.0",
                    "-p",
                    f"timing_log:={out}",
                    *[x for kv in node_params for x in ("-p", kv)],
                ],
                domain,
                log,
            )
            deadline = time.monotonic() + 180.0
            while "-> TRACKING" not in log.read_text(errors="replace"):
                if time.monotonic() > deadline or node.poll() is not None:
                    for p in (node, rep, *wits):
                        _stop(p)
                    raise RuntimeError(f"policy {modality}: never started TRACKING; see {log}")
                time.sleep(0.5)
            time.sleep(duration + 1.0)  # + the STANDBY -> TRACKING blend
            _stop(node)
        for p in (rep, *wits):
            _stop(p)
    if not out.is_file():
        raise RuntimeError(f"{kind} {modality}: no timing log; see {work}")
    witnesses = [np.load(f) for f in wit_files.values() if f.is_file()]
    row = summarize(str(out), f"{kind}:{modality}", steal, witnesses)
    row["loadavg_1min_start"], row["loadavg_1min_end"] = load0, os.getloadavg()[0]
    return row


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--duration",
        type=float,
        default=300.0,
        help="seconds of TRACKING per modality (default 300)",
    )
    ap.add_argument("--baseline-duration", type=float, default=60.0)
    ap.add_argument("--modalities", nargs="+", default=["robot", "human", "ee"])
    ap.add_argument(
        "--policy",
        default="",
        help="artifact (default: the shipped one; 'random': random weights, real sizes)",
    )
    ap.add_argument("--json", default="", help="also write the results here")
    ap.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME:=VALUE",
        help="extra policy_node parameter, e.g. --param realtime_priority:=50 (repeatable)",
    )
    ap.add_argument("--replay", help=argparse.SUPPRESS)
    ap.add_argument("--replay-duration", type=float, default=0.0, help=argparse.SUPPRESS)
    ap.add_argument("--bare-timer", type=float, help=argparse.SUPPRESS)
    ap.add_argument("--bare-out", help=argparse.SUPPRESS)
    ap.add_argument("--bare-prio", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--replay-prio", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--witness", type=float, help=argparse.SUPPRESS)
    ap.add_argument("--witness-out", help=argparse.SUPPRESS)
    ap.add_argument("--witness-prio", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--witness-cpu", type=int, default=0, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.replay:
        replay(a.replay, a.replay_duration, a.replay_prio)
        return 0
    if a.witness:
        witness(a.witness, a.witness_out, a.witness_prio, a.witness_cpu)
        return 0
    if a.bare_timer:
        bare_timer(a.bare_timer, a.bare_out, a.bare_prio)
        return 0

    problem = rosutil.workspace_problem(("m3imic_msgs", "m3imic_controller"))
    if problem:
        print(f"bench_policy: {problem}", file=sys.stderr)
        return 2
    work = Path(tempfile.mkdtemp(prefix="bench_policy_"))
    policy = a.policy
    if not policy:
        from m3imic_core.artifact import default_artifact_path

        policy = str(default_artifact_path()) if default_artifact_path().is_file() else "random"
    if policy == "random":
        from m3imic_controller.testing import make_test_artifact

        policy = str(
            make_test_artifact(work / "random_policy.safetensors", seed=0, action_gain=0.1)
        )
    rows = []
    with rosutil.DomainLease() as lease:
        if a.baseline_duration > 0:
            rows.append(
                run_phase(
                    "baseline",
                    "robot",
                    a.baseline_duration,
                    policy,
                    work,
                    lease.domain_id,
                    tuple(a.param),
                )
            )
        for m in a.modalities:
            rows.append(
                run_phase("policy", m, a.duration, policy, work, lease.domain_id, tuple(a.param))
            )
    print(
        f"\npolicy_node benchmark ({os.cpu_count()} CPUs, policy {Path(policy).name}, params {a.param or 'defaults'})"
    )
    print(f"logs: {work}", file=sys.stderr)  # a machine's path: not part of the report
    hdr = f"{'run':<16}{'s':>6}{'compute p50/p99/max ms':>26}{'jitter p50/p99/max ms':>26}{'missed':>8}{'load':>11}"
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        c, j = r["compute_ms"], r["jitter_ms"]
        print(
            f"{r['name']:<16}{r['seconds']:>6.0f}{c['p50']:>10.3f}{c['p99']:>8.3f}{c['max']:>8.2f}"
            f"{j['p50']:>10.3f}{j['p99']:>8.3f}{j['max']:>8.2f}{r['missed_ticks']:>8}"
            f"{r['loadavg_1min_start']:>6.1f}-{r['loadavg_1min_end']:<4.1f}"
        )
        if r.get("steal", {}).get("missed_wall"):
            st = r["steal"]
            print(
                f"{'':<16}{st['missed_with_steal']} of {st['missed_wall']} late periods saw hypervisor steal "
                f"({1e3 * st['seconds_total']:.0f} ms of steal in the run)"
            )
        for lp in r.get("late_periods", []):
            asleep = lp["period_ms"] - lp["ran_ms"] - lp["waited_ms"]
            print(
                f"{'':<16}late {lp['period_ms']:.0f} ms: ran {lp['ran_ms']:.1f}, waited for a CPU "
                f"{lp['waited_ms']:.1f}, asleep {asleep:.1f} ms; switches {lp['voluntary']} voluntary / "
                f"{lp['involuntary']} involuntary; faults {lp['minor_faults']} / {lp['major_faults']} major; "
                f"steal {lp['steal_ms']:.0f} ms"
            )
            if lp.get("witness_gap_ms"):
                print(
                    f"{'':<18}longest wake-up gap of the 1 ms witness on each CPU over it: "
                    + ", ".join(f"cpu{i} {g:.0f} ms" for i, g in enumerate(lp["witness_gap_ms"]))
                )
        if "witness_stalls_over_30ms" in r:
            print(
                f"{'':<16}witness stalls > 30 ms while tracking, per CPU: {r['witness_stalls_over_30ms']}"
            )
        if "between_ticks_cpu_ms" in r:
            print(
                f"{'':<16}executor thread CPU between ticks: {r['between_ticks_cpu_ms']:.2f} ms per period (median)"
            )
        if "slowest_1pct" in r:
            sl = r["slowest_1pct"]
            print(
                f"{'':<16}slowest 1 % ({sl['ticks']} ticks, compute {sl['compute_ms']:.2f} ms mean): ran "
                f"{sl['ran_ms']:.2f}, waited for a CPU {sl['waited_ms']:.2f} ms; switches {sl['voluntary']} "
                f"voluntary / {sl['involuntary']} involuntary; {sl['minor_faults']} minor faults"
            )
        if "prewarm_lead_ms" in r:
            pl = r["prewarm_lead_ms"]
            print(
                f"{'':<16}prewarm started {pl['p50']:.2f} ms (p50; p1 {pl['p1']:.2f}) before the tick, {pl['n']} ticks"
            )
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
