"""``m3imic-curves``: training curves of run folders as a PNG and a table (from their TensorBoard events).

One run: its curves over PPO iterations. Several runs branched from one checkpoint (``--since``
the branch's iteration): their curves over the training time each spent since then, which is how
a change to the update's cost is judged, and ``--at`` prints each curve's value at those hours.
Training time is the sum of each iteration's collection and learning time (``Perf/*``), so the
pauses of a run (a benchmark beside it, a resume) do not count.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

TAGS = (
    ("Train/mean_episode_length", "mean episode length (steps of 20 ms)"),
    ("Train/mean_reward", "mean episode return"),
    ("Episode_Reward/body_position", "body position reward (per s, max 1)"),
    ("Metrics/mpkpe_mm", "E_mpkpe during training (mm)"),
)
TIME_TAGS = ("Perf/collection_time", "Perf/learning_time")


def read_scalars(run_dir: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every scalar of a run folder's event files, by tag: (iterations, values), one per iteration.

    A resumed run logs again from its checkpoint's iteration; the later event file wins.
    """
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    by_tag: dict[str, dict[int, float]] = {}
    for ev in sorted(run_dir.glob("events.out.tfevents.*")):
        acc = EventAccumulator(str(ev), size_guidance={"scalars": 0})
        acc.Reload()
        for tag in acc.Tags().get("scalars", []):
            d = by_tag.setdefault(tag, {})
            for e in acc.Scalars(tag):
                d[e.step] = e.value
    out = {}
    for tag, d in by_tag.items():
        steps = np.array(sorted(d), dtype=np.int64)
        out[tag] = (steps, np.array([d[s] for s in steps], dtype=np.float64))
    return out


def training_hours(
    data: dict[str, tuple[np.ndarray, np.ndarray]], since: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """(iterations after ``since``, training hours spent from ``since`` to the end of each)."""
    missing = [t for t in TIME_TAGS if t not in data]
    if missing:
        raise ValueError(f"no {', '.join(missing)} in the events")
    (s_c, v_c), (s_l, v_l) = (data[t] for t in TIME_TAGS)
    steps = np.intersect1d(s_c, s_l)
    steps = steps[steps > since]
    seconds = v_c[np.isin(s_c, steps)] + v_l[np.isin(s_l, steps)]
    return steps, np.cumsum(seconds) / 3600.0


def value_at_hours(
    data: dict[str, tuple[np.ndarray, np.ndarray]],
    tag: str,
    hours: float,
    since: int = 0,
    window: int = 20,
) -> float:
    """Mean of ``tag`` over the ``window`` iterations up to the one that ends ``hours`` after ``since``.

    NaN where the run has not trained that long.
    """
    steps, h = training_hours(data, since)
    if tag not in data or not len(h) or h[-1] < hours:
        return float("nan")
    last = steps[np.searchsorted(h, hours)]
    s, v = data[tag]
    sel = (s <= last) & (s > max(since, last - window))
    return float(v[sel].mean()) if sel.any() else float("nan")


def table(runs: list[Path], hours: list[float], since: int, window: int = 20) -> str:
    """Markdown: each tag of each run at each of ``hours`` of training since ``since``."""
    data = {r: read_scalars(r) for r in runs}
    lines = [
        f"| run | hours since {since} | iteration | "
        + " | ".join(label for _, label in TAGS)
        + " |",
        "|---" * (3 + len(TAGS)) + "|",
    ]
    for r in runs:
        steps, h = training_hours(data[r], since)
        for t in hours:
            it = str(int(steps[np.searchsorted(h, t)])) if len(h) and h[-1] >= t else "–"
            vals = [value_at_hours(data[r], tag, t, since, window) for tag, _ in TAGS]
            lines.append(
                f"| {r.name} | {t:g} | {it} | "
                + " | ".join("–" if np.isnan(v) else f"{v:.4g}" for v in vals)
                + " |"
            )
    return "\n".join(lines)


def plot(runs: list[Path], out: Path, since: int = 0) -> None:
    """One run: curves over iterations; several: over training hours since ``since``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = {r: read_scalars(r) for r in runs}
    for r, d in data.items():
        if not d:
            raise ValueError(f"{r}: no TensorBoard events")
    by_time = len(runs) > 1
    fig, axes = plt.subplots(1, len(TAGS), figsize=(4 * len(TAGS), 3.2))
    for ax, (tag, label) in zip(axes, TAGS):
        for r, d in data.items():
            if tag not in d:
                continue
            s, v = d[tag]
            if by_time:
                steps, h = training_hours(d, since)
                keep = np.isin(s, steps)
                ax.plot(h[np.searchsorted(steps, s[keep])], v[keep], lw=0.8, label=r.name)
            else:
                ax.plot(s, v, lw=0.8)
        ax.set_title(label, fontsize=9)
        ax.set_xlabel(
            f"training hours since iteration {since}" if by_time else "PPO iteration", fontsize=8
        )
        ax.grid(alpha=0.3)
    if by_time:
        axes[0].legend(fontsize=7)
    fig.suptitle(", ".join(str(r) for r in runs), fontsize=9)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    part = out.with_name(out.name + ".part.png")
    fig.savefig(part, dpi=100)
    plt.close(fig)
    part.replace(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="m3imic-curves",
        description=__doc__.split("\n")[0],
        epilog="m3imic-curves runs/general_v4 runs/general_v5 --since 2156 --at 0.5 1",
    )
    ap.add_argument("run_dirs", nargs="+", help="run folders (several: compared by training time)")
    ap.add_argument("-o", "--out", default="training_curves.png")
    ap.add_argument(
        "--since",
        type=int,
        default=0,
        help="the iteration the runs branched at (their time's zero)",
    )
    ap.add_argument(
        "--at", type=float, nargs="*", default=[], help="print each curve at these training hours"
    )
    ap.add_argument("--window", type=int, default=20, help="iterations averaged for --at")
    a = ap.parse_args(argv)
    runs = [Path(r) for r in a.run_dirs]
    try:
        for r in runs:
            if not r.is_dir():
                raise ValueError(f"{r}: not a run folder")
        plot(runs, Path(a.out), a.since)
        if a.at:
            print(table(runs, a.at, a.since, a.window))
    except ValueError as e:
        print(f"m3imic-curves: {e}", file=sys.stderr)
        return 2
    print(f"m3imic-curves: wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
