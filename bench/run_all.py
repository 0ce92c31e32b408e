#!/usr/bin/env python3
"""Run every benchmark of bench/ and write docs/benchmarks.md.

    source scripts/env.sh && python bench/run_all.py            # ~6 min on 2 shared cores
    python bench/run_all.py --policy-seconds 60 --out docs/benchmarks.md

Each number is shown as a ratio to a baseline measured in the same run on
the same machine (a shared 2-core machine drifts by tens of per cent within
minutes, so only same-run ratios mean anything):

| benchmark | script | measured | baseline |
|---|---|---|---|
| policy tick compute and jitter, per modality | bench_policy.py | the installed policy_node with the shipped artifact, tracking a replayed 200 Hz state stream | a bare 50 Hz rclpy timer node (same executor, same clock) |
| sim real-time factor | bench_sim.py | Simulator.step, the node's lockstep period, lockstep through ROS end to end | raw mj_step of the same scene |
| training env-steps/s | bench_train.py | env rollout with the policy; full PPO + autoencoder iteration | raw batched physics (mujoco.rollout) |
| dataset build time | bench_data.py | m3imic-data build of N registry clips | loading + resampling the same clips |
| G1 LowCmd / LowState per message | bench_lowlevel.py | the nodes' CDR bytes path | rclpy's message objects |

The scripts print their own tables; this runner keeps their output
verbatim in the page, below the summary. The page's hand-written ``## ``
sections (studies measured with other options) are carried over as they are.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "bench"


def run(cmd: list[str], timeout: float) -> tuple[int, str, float]:
    t = time.perf_counter()
    print(f"[run_all] $ {' '.join(cmd)}", flush=True)
    try:
        p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout)
        out, rc = p.stdout + ("\n" + p.stderr if p.returncode else ""), p.returncode
    except subprocess.TimeoutExpired as e:
        out, rc = (
            (e.stdout or b"").decode() if isinstance(e.stdout, bytes) else (e.stdout or ""),
            124,
        )
        out += f"\n[timed out after {timeout:.0f} s]"
    dt = time.perf_counter() - t
    print(out[-2500:], flush=True)
    return rc, out, dt


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = ""
    try:
        kb = int(re.search(r"MemTotal:\s+(\d+)", Path("/proc/meminfo").read_text()).group(1))
        mem = f", {kb / 2**20:.0f} GiB RAM"
    except (OSError, AttributeError):
        pass
    vers = []
    for mod in ("mujoco", "torch", "numpy"):
        try:
            vers.append(f"{mod} {__import__(mod).__version__}")
        except ImportError:
            pass
    return (
        f"{cpu}, {os.cpu_count()} logical CPUs{mem}; {platform.system()} {platform.release()}; "
        f"Python {platform.python_version()}; {', '.join(vers)}; ROS 2 Jazzy "
        f"({'native' if Path('/opt/ros/jazzy').is_dir() else 'pip wheels'}); no GPU used"
    )


def git_commit() -> str:
    try:
        return subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
        ).stdout.strip()
    except OSError:
        return "?"


RAW_OUTPUT = "## Raw output"


def kept_sections(page: str) -> list[str]:
    """The lines of the page's own ``## `` sections before its raw output, to carry into the new page.

    Studies measured by hand (a benchmark under real-time scheduling, a backend comparison) are
    written between the generated summary and the raw output; a rerun of this script keeps them.
    """
    lines = page.splitlines()
    try:
        start = next(i for i, ln in enumerate(lines) if ln.startswith("## "))
    except StopIteration:
        return []
    end = lines.index(RAW_OUTPUT) if RAW_OUTPUT in lines else len(lines)
    return lines[start:end]


def write_atomically(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a file beside it, so a failed run leaves the old page whole."""
    path.parent.mkdir(parents=True, exist_ok=True)
    part = path.with_name(path.name + ".part")
    part.write_text(text)
    part.replace(path)


def f(x, nd=2) -> str:
    return "n/a" if x is None else f"{x:.{nd}f}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "benchmarks.md")
    ap.add_argument(
        "--policy-seconds", type=float, default=20.0, help="TRACKING seconds per modality"
    )
    ap.add_argument("--baseline-seconds", type=float, default=15.0)
    ap.add_argument("--sim-seconds", type=float, default=5.0)
    ap.add_argument("--train-envs", type=int, default=64)
    ap.add_argument("--data-clips", type=int, default=6)
    ap.add_argument(
        "--policy",
        default="",
        help="artifact for bench_policy (default: the shipped default.safetensors)",
    )
    ap.add_argument(
        "--skip",
        nargs="*",
        default=[],
        choices=["policy", "sim", "train", "warp", "data", "lowlevel"],
    )
    a = ap.parse_args()
    py = sys.executable
    tmp = Path(tempfile.mkdtemp(prefix="bench_all_"))
    load0 = os.getloadavg()
    started = datetime.datetime.now(datetime.UTC)
    rows: list[str] = []
    raw: list[tuple[str, str, float, int]] = []

    if "policy" not in a.skip:
        from m3imic_core import artifact

        pol = a.policy or str(artifact.default_artifact_path())
        js = tmp / "policy.json"
        rc, out, dt = run(
            [
                py,
                str(BENCH / "bench_policy.py"),
                "--policy",
                pol,
                "--duration",
                str(a.policy_seconds),
                "--baseline-duration",
                str(a.baseline_seconds),
                "--json",
                str(js),
            ],
            timeout=600 + 4 * (a.policy_seconds + 60),
        )
        raw.append(("bench_policy.py", out, dt, rc))
        if rc == 0 and js.is_file():
            data = json.loads(js.read_text())
            base = next((r for r in data if r["name"].startswith("baseline")), None)
            for r in data:
                c, j = r["compute_ms"], r["jitter_ms"]
                if r is base:
                    rows.append(
                        f"| policy tick: bare 50 Hz rclpy timer (baseline) | compute p50 / p99 {f(c['p50'], 3)} / "
                        f"{f(c['p99'], 3)} ms; jitter p99 {f(j['p99'], 3)} ms, max {f(j['max'], 2)} ms | 1.00 | "
                        f"{r['missed_ticks']} missed ticks in {r['seconds']:.0f} s |"
                    )
                    continue
                rc_ = (
                    c["p50"] / base["compute_ms"]["p50"]
                    if base and base["compute_ms"]["p50"] > 0
                    else None
                )
                rj = (
                    j["p99"] / base["jitter_ms"]["p99"]
                    if base and base["jitter_ms"]["p99"] > 0
                    else None
                )
                rows.append(
                    f"| policy tick, {r['name'].split(':')[-1]} modality (shipped artifact) | compute p50 / p99 / max "
                    f"{f(c['p50'], 3)} / {f(c['p99'], 3)} / {f(c['max'], 2)} ms; jitter p99 {f(j['p99'], 3)} ms, "
                    f"max {f(j['max'], 2)} ms | compute p50 ×{f(rc_, 1)}, jitter p99 ×{f(rj, 2)} | "
                    f"{r['missed_ticks']} missed ticks in {r['seconds']:.0f} s (budget 20 ms) |"
                )
        else:
            rows.append(f"| policy tick | FAILED (exit {rc}), see the raw output below | | |")

    if "sim" not in a.skip:
        rc, out, dt = run(
            [py, str(BENCH / "bench_sim.py"), "--seconds", str(a.sim_seconds), "--repeats", "2"],
            timeout=900,
        )
        raw.append(("bench_sim.py", out, dt, rc))
        pat = {
            "raw mj_step (baseline)": r"raw mj_step\s+([\d.]+) us/step\s+RTF\s+([\d.]+)",
            "Simulator.step": r"Simulator\.step[^\n]*?([\d.]+) us/step\s+RTF\s+([\d.]+)",
            "sim node lockstep period, in process": r"node lockstep period, in-proc\s+([\d.]+) us/period RTF\s+([\d.]+)",
            "lockstep through ROS, end to end (sim_node process + stand-in policy)": r"end-to-end lockstep via ROS\s+([\d.]+) us/period RTF\s+([\d.]+)",
        }
        vals = {k: re.search(p, out) for k, p in pat.items()}
        base = (
            float(vals["raw mj_step (baseline)"].group(2))
            if vals["raw mj_step (baseline)"]
            else None
        )
        for k, m in vals.items():
            if m:
                rtf = float(m.group(2))
                unit = "us/step" if k.startswith(("raw", "Simulator")) else "us/period"
                rows.append(
                    f"| sim real-time factor: {k} | RTF {rtf:.1f} ({float(m.group(1)):.1f} {unit}) | "
                    f"{f(rtf / base if base else None)} | |"
                )
            else:
                rows.append(f"| sim real-time factor: {k} | not measured (exit {rc}) | | |")

    if "train" not in a.skip:
        rc, out, dt = run(
            [
                py,
                str(BENCH / "bench_train.py"),
                "--num-envs",
                str(a.train_envs),
                "--iterations",
                "2",
                "--ae-epochs",
                "2",
            ],
            timeout=1200,
        )
        raw.append(("bench_train.py", out, dt, rc))
        lines = re.findall(
            r"^\((a|b|c)\) (.+?)\s*:\s*([\d.]+)\s+([\d.]+)(?:\s+([\d.]+))?$", out, re.M
        )
        for _, label, v, ratio, share in lines:
            note = f"physics share of the loop {share}" if share else "baseline"
            rows.append(
                f"| training, {a.train_envs} envs: {label} | {float(v):.0f} env-steps/s | {ratio} | {note} |"
            )
        ceiling = re.search(r"ceiling of the full loop with the method's epochs: ([\d.]+)", out)
        if ceiling:
            rows.append(
                f"| training: ceiling the method's update sets on this CPU (FLOPs at the measured GEMM rate) "
                f"| | {ceiling.group(1)} | see bench_train.py output |"
            )
        if not lines:
            rows.append(f"| training | not measured (exit {rc}) | | |")

    if "warp" not in a.skip:
        rc, out, dt = run(
            [
                py,
                str(BENCH / "bench_train.py"),
                "--backend",
                "warp",
                "--num-envs",
                str(a.train_envs),
                "--iterations",
                "2",
            ],
            timeout=1800,
        )
        raw.append(("bench_train.py --backend warp", out, dt, rc))
        gpu = re.search(r"GPU: (.+)$", out, re.M)
        table = re.findall(
            r"^(rollout|warp)\s+(\S+)\s+(\d+)\s+([\d.]+)\s+(\d+)\s+(\d+) \(([\d.]+)\)\s+(\d+) \(([\d.]+)\)\s+([\d.]+)$",
            out,
            re.M,
        )
        for name, dev, n, _start, raw_s, roll, _rs, full, share, ratio in table:
            base = "baseline" if name == "rollout" else f"GPU: {gpu.group(1) if gpu else '?'}"
            rows.append(
                f"| training, {n} envs, physics `{name}` on {dev}: raw / env rollout / full loop "
                f"| {raw_s} / {roll} / {full} env-steps/s | {ratio} (full loop) "
                f"| {base}; physics share of the full loop {share} |"
            )
        if not table:
            rows.append(f"| training, physics backends | not measured (exit {rc}) | | |")

    if "data" not in a.skip:
        js = tmp / "data.json"
        rc, out, dt = run(
            [py, str(BENCH / "bench_data.py"), "--limit", str(a.data_clips), "--json", str(js)],
            timeout=1200,
        )
        raw.append(("bench_data.py", out, dt, rc))
        if rc == 0 and js.is_file():
            d = json.loads(js.read_text())
            rows.append(
                f"| dataset: load + resample {d['clips']} registry clips (baseline) | {d['load_s']:.2f} s | 1.00 | |"
            )
            rows.append(
                f"| dataset: m3imic-data build of the same {d['clips']} clips, {d['workers']} worker | "
                f"{d['build_s']:.2f} s ({d['clips'] / d['build_s']:.2f} clips/s) | {d['ratio']:.1f} (time) | "
                f"{d['frames_50fps']} frames at 50 fps |"
            )
        else:
            rows.append(f"| dataset build | FAILED (exit {rc}) | | |")

    if "lowlevel" not in a.skip:
        rc, out, dt = run([py, str(BENCH / "bench_lowlevel.py")], timeout=600)
        raw.append(("bench_lowlevel.py", out, dt, rc))
        steps = re.findall(
            r"^\| ((?:bridge|sim): [^|]+) \| ([\d.]+) \| ([\d.]+) \| \d+x \|$", out, re.M
        )
        for step, objects, cdr in steps:
            rows.append(
                f"| G1 low-level message, {step.strip()}: rclpy objects (baseline) / CDR bytes "
                f"| {objects} / {cdr} us | {float(cdr) / float(objects):.3f} | |"
            )
        if not steps:
            rows.append(f"| G1 low-level messages | FAILED (exit {rc}) | | |")

    load1 = os.getloadavg()
    md = [
        "# Benchmarks",
        "",
        f"Written by `python bench/run_all.py` on {started:%Y-%m-%d %H:%M} UTC at commit `{git_commit()}`.",
        "",
        f"**Machine**: {machine()}. Load average (1 min) {load0[0]:.1f} at the start, {load1[0]:.1f} at the end "
        f"on {os.cpu_count()} CPUs (a load near or above the CPU count means the machine was shared and absolute "
        "numbers are pessimistic); the ratios to the same-run baselines are what to compare.",
        "",
        "| what | measured | ratio to baseline | notes |",
        "|---|---|---|---|",
        *rows,
        "",
        "Policy: compute = the tick callback incl. observation, inference and publish (perf counter); jitter = "
        "|tick period − 20 ms| on the node clock. Baseline = a bare rclpy 50 Hz timer in its own process. Sim: RTF = "
        f"simulated / wall seconds. Training: env-steps/s of {a.train_envs} environments, physics on 2 threads. Dataset: wall "
        "seconds for the same clips.",
        "",
        RAW_OUTPUT,
    ]
    for name, out, dt, rc in raw:
        md += ["", f"### {name} (exit {rc}, {dt:.0f} s)", "", "```", out.strip()[-6000:], "```"]
    kept = kept_sections(a.out.read_text()) if a.out.is_file() else []
    at = md.index(RAW_OUTPUT)
    md[at:at] = kept
    write_atomically(a.out, "\n".join(md) + "\n")
    print(f"[run_all] wrote {a.out}")
    return 0 if all(r[3] == 0 for r in raw) else 1


if __name__ == "__main__":
    sys.exit(main())
