"""The policy node's timing statistics: tick periods and compute times, and the per-tick timing log.

The status reports means and percentiles over the last ``window`` ticks; with a timing log every
tick is kept (and the executor thread's scheduler counters at its start and end, see
:mod:`m3imic_controller.thread_stats`) and written as one npz on shutdown, which
``bench/bench_policy.py`` reads. Times are passed in, so tests drive them.
"""

from __future__ import annotations

from collections import deque
from pathlib import Path

import numpy as np

from m3imic_controller import thread_stats

#: a tick period longer than this many control periods counts as a missed tick
MISSED_FACTOR = 1.5


class TickStats:
    def __init__(self, window: int, period: float, timing_log: bool) -> None:
        self.period = period
        self.compute_times: deque[float] = deque(maxlen=window)
        self.periods: deque[float] = deque(maxlen=window)  # node clock: wall, or sim time
        self.ticks = 0
        self.missed = 0
        self._last_tick: float | None = None
        self.logging = timing_log
        self._counters = thread_stats.ThreadCounters() if timing_log else None
        self._log: dict[str, list] = {
            k: [] for k in ("compute", "period", "wall", "state", "prewarm", "sched", "sched_end")
        }

    def sample_counters(self) -> tuple[int, ...] | None:
        """The calling thread's scheduler counters when logging (else None)."""
        return self._counters.sample() if self._counters is not None else None

    def record(
        self,
        now: float,
        compute: float,
        state: str,
        wall: float,
        sched: tuple[int, ...] | None = None,
        sched_end: tuple[int, ...] | None = None,
    ) -> None:
        """One tick at node time ``now`` that took ``compute`` s and started at perf time ``wall``."""
        if self._last_tick is not None:
            dt = now - self._last_tick
            self.periods.append(dt)
            if dt > MISSED_FACTOR * self.period:
                self.missed += 1
            if self.logging:
                self._log["period"].append(dt)
        self._last_tick = now
        self.ticks += 1
        self.compute_times.append(compute)
        if self.logging:
            log = self._log
            log["compute"].append(compute)
            log["wall"].append(wall)
            log["state"].append(state)
            log["sched"].append(sched)
            log["sched_end"].append(sched_end)

    def record_prewarm(self, wall: float) -> None:
        """A prewarm that ran the network, started at perf time ``wall``."""
        if self.logging:
            self._log["prewarm"].append(wall)

    def summary(self) -> dict[str, float]:
        """Period mean / max and compute mean / p99 / max over the window (0 where empty)."""
        out = dict.fromkeys(
            (
                "tick_period_mean",
                "tick_period_max",
                "compute_time_mean",
                "compute_time_p99",
                "compute_time_max",
            ),
            0.0,
        )
        if self.periods:
            per = np.fromiter(self.periods, float)
            out["tick_period_mean"], out["tick_period_max"] = float(per.mean()), float(per.max())
        if self.compute_times:
            c = np.fromiter(self.compute_times, float)
            out["compute_time_mean"] = float(c.mean())
            out["compute_time_p99"] = float(np.percentile(c, 99))
            out["compute_time_max"] = float(c.max())
        return out

    def save(self, path: str | Path, **extra) -> None:
        """Write the timing log (and ``extra`` arrays or values) as an npz."""
        log = self._log
        n = len(thread_stats.FIELDS)
        np.savez(
            path,
            compute=np.array(log["compute"]),
            period=np.array(log["period"]),
            wall=np.array(log["wall"]),
            state=np.array(log["state"]),
            prewarm=np.array(log["prewarm"]),
            sched=np.array(log["sched"], dtype=np.int64).reshape(-1, n),
            sched_end=np.array(log["sched_end"], dtype=np.int64).reshape(-1, n),
            sched_fields=np.array(thread_stats.FIELDS),
            **extra,
        )
