"""Tables and plots of a run, in the layout of ``m3imic-eval`` (same columns, same units)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

MODALITY_NAMES = {"robot": "π^r (robot)", "human": "π^h (human)", "ee": "π^e (end-effector)"}
HEADER = (
    "| run | modality | success | E_mpkpe (mm) | E_mpjae (rad) | E_vel (m/s) | tracked (s) | "
    "policy commanding (%) |\n|---|---|---|---|---|---|---|---|"
)


def table_row(label: str, modality: str, s: dict) -> str:
    ok = (
        "yes"
        if s["success"]
        else f"no ({', '.join(s['failure_reasons']) or 'no frames'}"
        + (f" at {s['failure_time_s']:.2f} s)" if s.get("failure_time_s") is not None else ")")
    )
    return (
        f"| {label} | {MODALITY_NAMES.get(modality, modality)} | {ok} | {s['mpkpe_mm']:.1f} | "
        f"{s['mpjae_rad']:.3f} | {s['vel_mps']:.3f} | {s['episode_s']:.2f} | "
        f"{100.0 * s.get('tracking_fraction', 1.0):.0f} |"
    )


def markdown_table(rows: list[tuple[str, str, dict]]) -> str:
    return "\n".join([HEADER, *(table_row(*r) for r in rows)]) + "\n"


def plot_error(
    path: Path,
    curves: list[tuple[str, np.ndarray, np.ndarray]],
    failure_times: list[float | None],
    title: str,
) -> None:
    """E_mpkpe over time, one line per run; a dotted line where a run first failed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    for (label, t, e), tf in zip(curves, failure_times):
        (line,) = ax.plot(t, e, label=label)
        if tf is not None:
            ax.axvline(tf, color=line.get_color(), ls=":", lw=1)
    ax.set_xlabel("clip time (s)")
    ax.set_ylabel("E_mpkpe (mm)")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def side_by_side_video(
    videos: list[Path], out: Path, fps: float = 30.0, progress: bool = True
) -> int:
    """The runs' MP4s next to each other in one MP4 (``--modality all``), frame by frame from the
    start, as long as the shortest; returns the number of frames written. Written beside ``out``
    and renamed when complete, so a failure leaves no half-written video; a progress bar on stderr."""
    import imageio.v2 as imageio
    from tqdm import tqdm

    readers = [imageio.get_reader(str(v)) for v in videos]
    frames_each = [_frame_estimate(r) for r in readers]
    tmp = out.with_name(f".{out.stem}.partial{out.suffix}")
    n = 0
    try:
        writer = imageio.get_writer(
            str(tmp), fps=fps, codec="libx264", pixelformat="yuv420p", ffmpeg_log_level="error"
        )
        try:
            bar = tqdm(
                zip(*readers),
                total=min(frames_each) if all(frames_each) else None,
                desc=f"side by side -> {out.name}",
                unit="frame",
                disable=not progress,
                file=sys.stderr,
            )
            for frames in bar:
                h = min(f.shape[0] for f in frames)
                writer.append_data(np.hstack([f[:h] for f in frames]))
                n += 1
        finally:
            writer.close()
        tmp.replace(out)
    finally:
        tmp.unlink(missing_ok=True)
        for r in readers:
            r.close()
    return n


def _frame_estimate(reader) -> int | None:
    """Frames in a video from its header (duration x fps), for the progress bar's total; None if
    the header does not say."""
    meta = reader.get_meta_data()
    try:
        return int(round(float(meta["duration"]) * float(meta["fps"])))
    except (KeyError, TypeError, ValueError):
        return None
