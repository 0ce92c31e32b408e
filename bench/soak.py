"""Soak of the running stack: a reference stream, floods of malformed input and policy restarts.

    python bench/soak.py --minutes 30 --out docs/reliability.md      # the documented run
    python bench/soak.py --minutes 2 --out /tmp/soak.md               # a quick look

Starts ``sim_node`` (real time, pelvis on the gantry: this is about the graph, not balance),
``joint_replay_node`` (the registry walk, looped) and ``policy_node`` (auto-enabled, with an
E-stop latch file) on a ROS domain of its own, then repeats a one-minute cycle:

* 0-20 s steady tracking;
* 20-30 s a flood: malformed references on all three topics (NaN joints, unknown names, short
  frames, stamps in the future) at ``--flood-rate`` msg/s in total, and malformed
  ``/joint_states`` between the sim's valid ones;
* 40 s ``kill -9`` of the policy node, restarted 2 s later (it must come back to TRACKING).

Every ``/joint_command`` is checked (finite; with kp > 0 targets within the range the
``policy_node`` clamps to, the artifact's ``commands.target_limits``) and
every entry into DAMPING is recorded with its reason. A trip of a settled node (more than 5 s
after it first reported TRACKING) is *spurious*: nothing injected asks for DAMPING (a malformed
message must be dropped, not trip the robot); the report counts those during a flood and those
outside. Writes a markdown report with the figures.
Run it beside whatever load it should survive (the team runs it beside a training run).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np
import yaml

CYCLE_S = 60.0
FLOOD = (20.0, 30.0)
KILL_AT, RESTART_AFTER = 40.0, 2.0
RESTART_GRACE_S = 5.0  # after a (re)started node first reports TRACKING
FLOOD_AFTER_S = 3.0  # a trip this soon after a flood counts as the flood's


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument(
        "--flood-rate",
        type=float,
        default=1000.0,
        help="malformed references per second, all topics",
    )
    ap.add_argument(
        "--policy-param",
        action="append",
        default=[],
        metavar="NAME:=VALUE",
        help="a policy_node parameter for the run (repeatable), e.g. max_invalid_streak:=20",
    )
    ap.add_argument(
        "--realtime-priority",
        type=int,
        default=0,
        metavar="PRIO",
        help="run as on a robot: policy_node with config/realtime.yaml at SCHED_FIFO PRIO, sim_node "
        "(the robot's own computer, which shares no CPU with a training run) under chrt -f PRIO; "
        "0 = normal scheduling. Those processes then come before everything else on the machine: "
        "timing-sensitive work beside the soak (the integration tests) is starved",
    )
    ap.add_argument(
        "--sim-priority",
        type=int,
        default=0,
        metavar="PRIO",
        help="sim_node alone under chrt -f PRIO (the robot's own computer), policy_node as "
        "configured; --realtime-priority sets both",
    )
    ap.add_argument("--beside", default="", help="what runs beside the soak, for the report")
    ap.add_argument("--out", type=Path, default=Path("docs/reliability.md"))
    ap.add_argument(
        "--logs", type=Path, default=None, help="node logs (default: a temporary folder)"
    )
    a = ap.parse_args(argv)

    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from m3imic_bringup.ros_domain import DomainLease, isolated_env
    from m3imic_bringup.stack import NodeProcess
    from m3imic_controller import testing
    from m3imic_controller.policy_runner import resolve_policy_path
    from m3imic_core import artifact, motion, robot
    from m3imic_msgs.msg import (
        EndEffectorReference,
        HumanPoseReference,
        JointCommand,
        PolicyStatus,
        RobotReference,
    )

    logs = a.logs or Path(tempfile.mkdtemp(prefix="m3imic_soak_"))
    latch = logs / "estop.json"
    lease = DomainLease()
    env = isolated_env(lease.domain_id)
    os.environ.update(env)  # this process joins the same domain
    policy_params = {
        "modality": "robot",
        "auto_enable": True,
        "ramp_duration": 1.0,
        "estop_latch_file": str(latch),
    }
    for item in a.policy_param:
        name, sep, value = item.partition(":=")
        if not sep or not name:
            ap.error(f"--policy-param {item!r}: want NAME:=VALUE")
        policy_params[name] = yaml.safe_load(value)  # 10 -> int, 0.5 -> float, true -> bool
    # a command is out of range outside the range the node clamps to: the artifact's own
    meta = artifact.read_metadata(resolve_policy_path(str(policy_params.get("policy", ""))))
    limits = artifact.target_limits(meta)
    lo, hi = robot.TARGET_LIMITS[limits][:, 0], robot.TARGET_LIMITS[limits][:, 1]
    sim_prio = a.sim_priority or a.realtime_priority
    sim_prefix: tuple[str, ...] = ("chrt", "-f", str(sim_prio)) if sim_prio else ()
    if a.realtime_priority:
        overlay = Path(__file__).resolve().parents[1] / "src/m3imic_controller/config/realtime.yaml"
        policy_params = {
            **yaml.safe_load(overlay.read_text())["policy_node"]["ros__parameters"],
            **policy_params,
            "realtime_priority": a.realtime_priority,
        }
    nodes = {
        "sim_node": NodeProcess(
            "m3imic_sim",
            "sim_node",
            parameters={"clock_mode": "realtime", "hold_base": True},
            log_dir=logs,
            env=env,
            prefix=sim_prefix,
        ),
        "joint_replay_node": NodeProcess(
            "m3imic_reference",
            "joint_replay_node",
            log_dir=logs,
            env=env,
            parameters={
                "clip": str(motion.default_clip_path()),
                "mode": "loop",
                "align_source": "odom",
            },
        ),
    }
    starts = [time.monotonic()]
    tracking_since: list[float | None] = [
        None
    ]  # per policy-node start: when it first reported TRACKING

    def start_policy():
        tracking_since.append(None)
        nodes["policy_node"] = NodeProcess(
            "m3imic_controller",
            "policy_node",
            parameters=policy_params,
            log_dir=logs / f"policy_{len(starts)}",
            env=env,
        )

    start_policy()
    rclpy.init()
    node = rclpy.create_node("soak")
    stats = Counter()
    trips: list[tuple[float, str, bool]] = []
    last_state = {"state": ""}

    def on_command(msg: JointCommand) -> None:
        stats["commands"] += 1
        arrays = [
            np.asarray(getattr(msg, f)) for f in ("position", "velocity", "effort", "kp", "kd")
        ]
        ok = all(x.shape == (29,) and np.isfinite(x).all() for x in arrays)
        if ok and arrays[3].any():
            order = [list(msg.joint_names).index(n) for n in robot.JOINT_NAMES]
            q = arrays[0][order]
            ok = bool(((q >= lo - 1e-9) & (q <= hi + 1e-9)).all())
        stats["violations"] += 0 if ok else 1

    def on_status(msg: PolicyStatus) -> None:
        t = time.monotonic()
        if msg.state == "TRACKING" and tracking_since[-1] is None:
            tracking_since[-1] = t
        if msg.state == "DAMPING" and last_state["state"] != "DAMPING":
            settled = tracking_since[-1] is not None and t - tracking_since[-1] > RESTART_GRACE_S
            phase = (t - starts[0]) % CYCLE_S
            during_flood = FLOOD[0] <= phase < FLOOD[1] + FLOOD_AFTER_S
            trips.append((t - starts[0], msg.message, settled, during_flood))
        last_state["state"] = msg.state
        stats[f"status_{msg.state}"] += 1

    node.create_subscription(JointCommand, "/joint_command", on_command, 100)
    node.create_subscription(PolicyStatus, "/policy/status", on_status, 50)
    pubs = {
        "robot": node.create_publisher(RobotReference, "/reference/robot", 10),
        "human": node.create_publisher(HumanPoseReference, "/reference/human", 10),
        "ee": node.create_publisher(EndEffectorReference, "/reference/ee", 10),
    }
    js_pub = node.create_publisher(
        JointState, "/joint_states", QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    )
    ee_pos, ee_quat = testing.default_ee_pose()
    rng = np.random.default_rng(0)

    def malformed(now: float):
        kind = int(rng.integers(0, 6))
        if kind == 0:
            m = testing.robot_reference_msg(now, np.full((10, 29), np.nan))
            return "robot", m
        if kind == 1:
            return "robot", testing.robot_reference_msg(
                now, np.tile(robot.DEFAULT_JOINT_POS, (10, 1)), joint_names=["nope"] * 29
            )
        if kind == 2:
            return "robot", testing.robot_reference_msg(
                now + 30.0, np.tile(robot.DEFAULT_JOINT_POS, (10, 1))
            )
        if kind == 3:
            m = testing.human_reference_msg(now, np.zeros((10, 21, 3)))
            m.frames[3].body_pose[0].x = math.inf
            return "human", m
        if kind == 4:
            return "ee", testing.ee_reference_msg(
                now,
                np.tile(ee_pos, (10, 1, 1))[:, :4],
                np.tile(ee_quat, (10, 1, 1))[:, :4],
                link_names=robot.END_EFFECTOR_BODIES[:4],
            )
        return "ee", testing.ee_reference_msg(
            now, np.full((10, 5, 3), 1e30), np.tile(ee_quat, (10, 1, 1))
        )

    t0 = starts[0]
    end = t0 + 60.0 * a.minutes
    killed_at = None
    flood_start, sent = None, 0
    try:
        while time.monotonic() < end:
            now = time.monotonic()
            phase = (now - t0) % CYCLE_S
            rclpy.spin_once(node, timeout_sec=0.0005)
            if FLOOD[0] <= phase < FLOOD[1]:
                if flood_start is None:
                    flood_start, sent = now, 0
                for _ in range(
                    min(int((now - flood_start) * a.flood_rate) - sent, 200)
                ):  # as many as are due
                    m, msg = malformed(time.time())
                    pubs[m].publish(msg)
                    stats[f"malformed_{m}"] += 1
                    sent += 1
                    if sent % 20 == 0:  # malformed joint states among the sim's valid ones
                        js_pub.publish(
                            JointState(
                                name=list(robot.JOINT_NAMES),
                                position=[math.nan] * 29,
                                velocity=[0.0] * 29,
                            )
                        )
                        stats["malformed_joint_states"] += 1
            else:
                flood_start = None
            if (
                killed_at is None
                and KILL_AT <= phase < KILL_AT + 1.0
                and nodes["policy_node"].alive()
            ):
                nodes["policy_node"].proc.kill()
                nodes["policy_node"].proc.wait(10)
                killed_at = now
                stats["policy_kills"] += 1
            if killed_at is not None and now - killed_at >= RESTART_AFTER:
                starts.append(time.monotonic())
                start_policy()
                killed_at = None
            for name in ("sim_node", "joint_replay_node"):
                if not nodes[name].alive():
                    raise RuntimeError(f"{name} exited: see {nodes[name].log_path}")
    finally:
        for p in nodes.values():
            p.stop()
        node.destroy_node()
        rclpy.try_shutdown()
        lease.release()

    minutes = (time.monotonic() - t0) / 60.0
    settled = [t for t in trips if t[2]]
    steady = [t for t in settled if not t[3]]
    tried = {
        k.removeprefix("malformed_"): v for k, v in stats.items() if k.startswith("malformed_")
    }
    scheduling = (
        f"SCHED_FIFO {a.realtime_priority}: policy_node (config/realtime.yaml), sim_node (chrt)"
        if a.realtime_priority
        else f"sim_node SCHED_FIFO {a.sim_priority} (chrt), everything else normal"
        if a.sim_priority
        else "normal (every process)"
    )
    report = "\n".join(
        [
            "# Reliability: soak of the running stack",
            "",
            f"`python bench/soak.py --minutes {a.minutes:g} --flood-rate {a.flood_rate:g}"
            + "".join(f" --policy-param {x}" for x in a.policy_param)
            + (f" --realtime-priority {a.realtime_priority}" if a.realtime_priority else "")
            + (f" --sim-priority {a.sim_priority}" if a.sim_priority else "")
            + "` (real time, pelvis on the "
            "gantry, one-minute cycles: steady, a flood of malformed input, a `kill -9` and restart of the policy node).",
            "",
            "| figure | value |",
            "|---|---|",
            f"| duration | {minutes:.1f} min |",
            f"| machine | {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} at the end |",
            f"| beside it | {a.beside or 'nothing named'} |",
            f"| scheduling | {scheduling} |",
            *(f"| malformed messages tried, {k} | {v} |" for k, v in sorted(tried.items())),
            f"| faults injected: policy node kill -9 + restart | {stats['policy_kills']} |",
            f"| joint commands checked | {stats['commands']} |",
            f"| commands non-finite or outside the {limits} target limits with kp > 0 | {stats['violations']} |",
            f"| DAMPING entries (all) | {len(trips)} |",
            f"| spurious trips during a flood (or {FLOOD_AFTER_S:g} s after), node settled | {len(settled) - len(steady)} |",
            f"| spurious trips outside floods, node settled | {len(steady)} |",
            "",
            *(
                [
                    "Trips:",
                    "",
                    *(
                        f"- {t:.1f} s: {why}"
                        + (
                            " (node settled" + (", flood)" if fl else ")")
                            if st
                            else " (node starting)"
                        )
                        for t, why, st, fl in trips
                    ),
                    "",
                ]
                if trips
                else []
            ),
        ]
    )
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(report)
    print(report)
    print(f"logs: {logs}")
    return 0 if stats["violations"] == 0 and not settled else 1


if __name__ == "__main__":
    sys.exit(main())
