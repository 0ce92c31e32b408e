"""``make demo``: a G1 in MuJoCo follows a motion through ROS 2, driven by one modality.

    ros2 run m3imic_bringup demo                       # robot modality, built-in walk clip, lockstep
    ros2 run m3imic_bringup demo --modality all        # the three modalities one after the other
    ros2 run m3imic_bringup demo --modality ee --clip WalkandRun/idle_turn_360_001__A047.npz --realtime
    ros2 run m3imic_bringup demo --teleop              # live rig stream, gantry start, real time

Starts sim node, reference node and policy node as processes (their own ROS
domain, localhost only), resets the robot to the clip's first frame, tracks
``--seconds`` of the clip, and writes to ``--out``:

* ``metrics.md`` / ``results.json`` — success, E_mpkpe, E_mpjae, E_vel per run,
  computed like ``m3imic-eval`` (``m3imic_core.tracking_metrics``) from
  ``/sim/ground_truth/body_poses`` + ``/joint_states`` against the clip;
* ``tracking_error.png`` — E_mpkpe over clip time;
* ``<modality>.mp4`` — the run, rendered offscreen by the sim node;
* ``logs/`` — every node's output.

``--teleop`` runs the live teleoperation start instead (``m3imic_bringup.teleop``): the
robot on the gantry, STANDBY, a rig stand-in streaming, enable, TRACKING, the gantry
lowered, then ``--seconds`` on the free base; it writes ``teleop.json`` (events, states,
latency). ``--no-rig`` leaves ``/mocap/poses`` to a real rig on your ``ROS_DOMAIN_ID``.

It prints what the shipped policy is (training iteration, env steps) and
says plainly whether the robot tracked, fell, or was held by the gantry.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from m3imic_core import artifact

from . import report
from .bag import BagError, summarize
from .clips import ReferenceClip
from .recorder import STAYED_BEHIND_RATIO
from .ros_domain import UserDomain, domain_for_run
from .stack import MODALITIES, NodeProcess, StackConfig, StackRun, isolated_env


def policy_description(path: str) -> tuple[str, dict]:
    p = Path(path) if path else artifact.default_artifact_path()
    try:
        meta = artifact.read_metadata(p)
    except Exception as e:  # noqa: BLE001 - reported, the policy node refuses it with the details
        return f"policy {p}: unreadable metadata ({e})", {}
    prov = meta.get("provenance", {})
    it, steps = prov.get("iteration"), prov.get("env_steps")
    shown = (
        "m3imic_core/policies/" + p.name if not path else str(p)
    )  # reports name no machine's install path
    desc = (
        f"policy {shown}{' (the shipped default)' if not path else ''}: {prov.get('checkpoint', '?')}, training "
        f"iteration {it}, {steps if steps is not None else '?'} env steps, clips {prov.get('clips', '?')}, "
        f"exported {prov.get('exported', '?')}"
    )
    return desc, prov


def honest_verdict(s: dict, prov: dict) -> str:
    """One paragraph saying what the run shows — and what it does not."""
    it = prov.get("iteration")
    early = it is not None and int(it) < 2000
    lines = []
    if early:
        lines.append(
            f"NOTE: the policy's checkpoint is at iteration {it} of its run, an EARLY snapshot unless that "
            "run was warm-started (m3imic-train --init-from counts from 0 again; the shipped default's "
            "lineage, ~85 M env steps over several runs, is in docs/training_log.md); the paper's policies train "
            "for tens of thousands of iterations on GPUs. Do not read these numbers as the method's."
        )
    if s["hold_base"]:
        lines.append(
            "The pelvis was held by the sim's gantry (--hold-base): the robot cannot fall, so 'success' "
            "only says the root orientation stayed within 45 deg; balance is not shown."
        )
    if s["frames"] and s.get("first_tracking_frame") is None:
        lines.append(
            "The policy NEVER TRACKED in this run: it stayed in STANDBY (see logs/*/policy_node.log). "
            f"The reference stream lagged the sim clock by up to {s.get('reference_lag_max_s', 0):.2f} s: "
            "the reference node runs outside the lockstep loop and falls behind on an overloaded "
            "machine; run again, or with --realtime."
        )
    if s["frames"] == 0:
        lines.append("No frame was tracked: the stack did not get going (see logs/).")
    elif s["success"]:
        ratio = s.get("travel_ratio")
        if ratio is not None and ratio < STAYED_BEHIND_RATIO:
            lines.append(
                f"The robot stayed up for {s['episode_s']:.1f} s but STAYED BEHIND: its pelvis moved "
                f"{s['robot_travel_m']:.2f} m while the reference's moved {s['reference_travel_m']:.2f} m "
                f"({100 * ratio:.0f} %), ending {s['drift_m']:.2f} m from it; E_mpkpe "
                f"{s['mpkpe_mm']:.0f} mm is root-relative and does not see that."
            )
        else:
            lines.append(
                f"The robot followed {s['episode_s']:.1f} s of the clip without a failure "
                f"(E_mpkpe {s['mpkpe_mm']:.0f} mm; the paper reports tens of mm for trained policies; "
                f"pelvis travel {s.get('robot_travel_m', 0):.2f} m of the reference's "
                f"{s.get('reference_travel_m', 0):.2f} m, {s.get('drift_m', 0):.2f} m apart at the end)."
            )
    else:
        lines.append(
            f"The run FAILED at {s['failure_time_s']:.2f} s of clip time "
            f"({', '.join(s['failure_reasons'])}); the metrics are means over the "
            f"{s['episode_s']:.2f} s before that, as m3imic-eval counts an episode."
            + (" The robot fell (sim fall detector)." if s["sim_fallen"] else "")
        )
    if s.get("nonfinite_commands"):
        lines.append(f"BUG: {s['nonfinite_commands']} joint commands had non-finite values.")
    return "\n".join(lines)


def launcher(domain: int, log_dir: Path, user_domain: bool) -> Callable:
    """Starts a node process on ``domain`` as ``ros2 run`` would, its output in ``log_dir``."""
    env = isolated_env(domain, keep_discovery=user_domain)

    def launch(pkg, exe, parameters=None, node_name=None, prefix=()):
        return NodeProcess(
            pkg,
            exe,
            parameters=parameters,
            node_name=node_name,
            log_dir=log_dir,
            env=env,
            prefix=prefix,
        )

    return launch


def run_one(
    cfg: StackConfig,
    clip: ReferenceClip,
    domain: int,
    log_dir: Path,
    timeout: float,
    user_domain: bool = False,
) -> dict:
    import rclpy

    launch = launcher(domain, log_dir / cfg.modality, user_domain)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    run = None
    try:
        run = StackRun(cfg, launch, context, clip=clip)
        run.start()
        complete = run.run_to_end(timeout)
        res = run.result()
        res["complete"] = complete
        return res
    finally:
        if run is not None:
            run.close()
        rclpy.shutdown(context=context)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="demo",
        description=__doc__.split("\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=__doc__.split("\n", 2)[2],
    )
    ap.add_argument("--modality", default="robot", choices=[*MODALITIES, "all"])
    ap.add_argument(
        "--clip",
        default="",
        help="G1 clip file (.npz / .csv) or registry name (default: the "
        "registry's m3imic_core.motion.DEFAULT_CLIP)",
    )
    ap.add_argument(
        "--seconds", type=float, default=8.0, help="clip time to track [s] (capped by the clip)"
    )
    ap.add_argument(
        "--realtime", action="store_true", help="sim paced to the wall clock (default: lockstep)"
    )
    ap.add_argument("--hold-base", action="store_true", help="hold the pelvis on the sim's gantry")
    ap.add_argument(
        "--bridge",
        action="store_true",
        help="the real robot's message path: g1_bridge_node in front of a sim speaking LowCmd/LowState",
    )
    ap.add_argument(
        "--leg-odometry",
        action="store_true",
        help="a policy with the anchor position error gets its odometry from leg_odometry_node "
        "(joint angles and the IMU, as on a G1) instead of the sim's ground truth",
    )
    ap.add_argument(
        "--policy", default="", help="policy artifact (default: the shipped default.safetensors)"
    )
    ap.add_argument("--out", type=Path, default=Path("outputs/demo"), help="output folder")
    ap.add_argument("--no-video", action="store_true")
    ap.add_argument(
        "--record",
        action="store_true",
        help="record every topic of each run as a ROS 2 bag (MCAP storage) in <out>/bag_<modality>/",
    )
    ap.add_argument(
        "--view",
        nargs="?",
        type=int,
        const=8080,
        default=0,
        metavar="PORT",
        help="serve the live 3D view in the browser (m3imic_viewer) on PORT (default 8080)",
    )
    ap.add_argument("--timeout", type=float, default=900.0, help="wall-clock limit per run [s]")
    ap.add_argument(
        "--teleop",
        action="store_true",
        help="live teleoperation: gantry start, rig stream, enable, release (real time, ee)",
    )
    ap.add_argument("--live-mode", default="hold", choices=("hold", "delay"), help="--teleop")
    ap.add_argument(
        "--no-rig", action="store_true", help="--teleop: a real rig publishes /mocap/poses"
    )
    a = ap.parse_args(argv)
    if a.teleop:
        return teleop_main(a)
    out = a.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    desc, prov = policy_description(a.policy)
    print(f"[demo] {desc}")
    try:
        clip = ReferenceClip.load(a.clip)
    except (FileNotFoundError, ValueError) as e:
        print(f"[demo] {e}", file=sys.stderr)
        return 2
    print(
        f"[demo] clip {clip.path} ({clip.num_frames} frames at 50 fps, {clip.duration:.2f} s); tracking "
        f"{min(a.seconds, clip.duration):.2f} s, {'realtime' if a.realtime else 'lockstep'}"
        f"{', base held' if a.hold_base else ', free base'}"
        f"{', through g1_bridge_node' if a.bridge else ''}; output {out}"
    )
    try:
        lease = domain_for_run()
    except ValueError as e:
        print(f"[demo] {e}", file=sys.stderr)
        return 2
    user_domain = isinstance(lease, UserDomain)
    print(
        f"[demo] ROS_DOMAIN_ID {lease.domain_id} "
        + ("(yours, from the environment)" if user_domain else "(leased, localhost only)")
    )
    mods = list(MODALITIES) if a.modality == "all" else [a.modality]
    results, rows, curves, fails = [], [], [], []
    try:
        for mod in mods:
            bag = bag_folder(out, mod) if a.record else ""
            cfg = StackConfig(
                modality=mod,
                clip=str(clip.path),
                seconds=a.seconds,
                clock_mode="realtime" if a.realtime else "lockstep",
                hold_base=a.hold_base,
                policy=a.policy,
                video_path="" if a.no_video else str(out / f"{mod}.mp4"),
                workdir=out,
                record_path=str(bag),
                viewer_port=a.view,
                bridge=a.bridge,
                leg_odometry=a.leg_odometry,
            )
            if a.view:
                print(f"[demo] live view: http://localhost:{a.view} (open it in a browser)")
            t0 = time.monotonic()
            print(f"[demo] ===== modality {mod} =====")
            res = run_one(cfg, clip, lease.domain_id, out / "logs", a.timeout, user_domain)
            res["wall_total_s"] = time.monotonic() - t0
            res["video"] = "" if a.no_video else str(out / f"{mod}.mp4")
            res["bag"] = str(bag)
            results.append(res)
            rows.append(("ROS graph, " + ("lockstep" if not a.realtime else "realtime"), mod, res))
            c = np.asarray(res_curve(res), float)
            curves.append((mod, np.asarray(res["curve_frames"]) / 50.0, c))
            fails.append(res["failure_time_s"])
            print(report.table_row(*rows[-1]))
    finally:
        lease.release()
    table = report.markdown_table(rows)
    verdicts = {r["modality"]: honest_verdict(r, prov) for r in results}
    (out / "results.json").write_text(
        json.dumps({"policy": desc, "provenance": prov, "runs": results}, indent=1)
    )
    md = [f"# M3imic demo — {clip.name}\n", f"{desc}\n", table]
    for mod, v in verdicts.items():
        md.append(f"\n**{mod}**: {v}\n")
    (out / "metrics.md").write_text("\n".join(md))
    report.plot_error(
        out / "tracking_error.png",
        curves,
        fails,
        f"{clip.name} — {'hold base' if a.hold_base else 'free'}; policy iteration {prov.get('iteration')}",
    )
    print()
    print(table)
    for mod, v in verdicts.items():
        print(f"[{mod}] {v}")
    for r in results:
        if r["video"] and not Path(r["video"]).is_file():
            print(
                f"[demo] no video for {r['modality']} (the sim logged why: {out}/logs/{r['modality']}/sim_node.log)"
            )
    print(
        f"[demo] wrote {out}/metrics.md, results.json, tracking_error.png"
        + ("" if a.no_video else ", " + ", ".join(f"{m}.mp4" for m in mods))
        + ", logs/"
    )
    videos = [Path(r["video"]) for r in results if r["video"] and Path(r["video"]).is_file()]
    if len(mods) > 1 and len(videos) == len(mods):
        n = report.side_by_side_video(videos, out / "all.mp4")
        print(f"[demo] wrote {out}/all.mp4 ({' | '.join(mods)} side by side, {n} frames)")
    for r in results:
        if r["bag"]:
            try:
                print(summarize(r["bag"]).table())
            except BagError as e:
                print(
                    f"[demo] {e} (the recorder logged why: {out}/logs/{r['modality']}/bag_record.log)"
                )
    ok = all(r["complete"] and r["frames"] > 0 and not r["nonfinite_commands"] for r in results)
    return 0 if ok else 1


def teleop_main(a) -> int:
    """``demo --teleop``: the gantry sequence of :mod:`m3imic_bringup.teleop`, then a verdict."""
    import rclpy

    from .teleop import BRIDGE_STEP, STEPS, TeleopConfig, TeleopRun

    out = a.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    try:
        lease = domain_for_run()
    except ValueError as e:
        print(f"[demo] {e}", file=sys.stderr)
        return 2
    user_domain = isinstance(lease, UserDomain)
    print(f"[demo] teleop on ROS_DOMAIN_ID {lease.domain_id}; the sequence, as a person types it:")
    for what, cmd in (BRIDGE_STEP, *STEPS) if a.bridge else STEPS:
        print(f"[demo]   {what}\n[demo]     $ {cmd}")
    cfg = TeleopConfig(
        clip=a.clip,
        seconds=a.seconds,
        live_mode=a.live_mode,
        policy=a.policy,
        rig=not a.no_rig,
        video_path="" if a.no_video else str(out / "teleop.mp4"),
        bridge=a.bridge,
        leg_odometry=a.leg_odometry,
    )
    launch = launcher(lease.domain_id, out / "logs", user_domain)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=lease.domain_id)
    run = None
    try:
        run = TeleopRun(cfg, launch, context)
        run.start()
        ok = run.run_live()
        res = run.teleop_result(ok)
    finally:
        if run is not None:
            run.close()
        rclpy.shutdown(context=context)
        lease.release()
    (out / "teleop.json").write_text(json.dumps(res, indent=1))
    lat = res["reference_latency_mean_s"]
    print(
        f"[demo] teleop {'OK' if ok else 'FAILED'}: fell {res['fell']}, states "
        f"{' -> '.join(res['policy_states'])}, operator-to-robot latency "
        + ("n/a" if lat is None else f"{lat * 1000:.0f} ms mean ({cfg.live_mode} mode)")
        + f"; wrote {out}/teleop.json"
    )
    return 0 if ok else 1


def bag_folder(out: Path, modality: str) -> Path:
    """Where ``--record`` puts a modality's bag; a bag left there by an earlier run is replaced."""
    folder = out / f"bag_{modality}"
    if folder.exists():
        if not (folder / "metadata.yaml").is_file() and any(folder.iterdir()):
            raise SystemExit(f"[demo] {folder} exists and is not a bag: move it away or use --out")
        shutil.rmtree(folder)
    return folder


def res_curve(res: dict) -> list[float]:
    return res["curve_mpkpe_mm"]


if __name__ == "__main__":
    sys.exit(main())
