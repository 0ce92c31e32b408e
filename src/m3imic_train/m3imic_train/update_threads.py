"""How many torch threads the PPO + autoencoder update runs on, decided by timing it.

On a CPU learner the physics threads are idle during the update, so the update can take every
core: on two cores 6.7 s became 3.6 s per update. But when other processes share the cores
(tests, an evaluation, a second run) OpenMP's spinning pool stalls and two threads have been
measured slower than one (8.5 s against 3.3 s). No flag says which case a machine is in, so
:class:`ThreadChooser` measures: it runs each candidate once, then the fastest by a moving
average of its wall time, and every ``probe_every`` updates one of the others, so that a change
of load is noticed within a few probes.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence


def candidate_threads(cpu_count: int | None = None) -> tuple[int, ...]:
    """1, 2, 4, ... up to the machine's cores, and the core count itself."""
    n = max(1, cpu_count or os.cpu_count() or 1)
    out = [1]
    while out[-1] * 2 <= n:
        out.append(out[-1] * 2)
    if out[-1] != n:
        out.append(n)
    return tuple(out)


class ThreadChooser:
    """Picks a thread count per update from measured update times (see the module docstring)."""

    def __init__(
        self,
        candidates: Sequence[int],
        probe_every: int = 20,
        smoothing: float = 0.5,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        if not candidates or any(int(c) < 1 for c in candidates):
            raise ValueError(f"thread candidates {list(candidates)}: need one or more counts >= 1")
        if probe_every < 2:
            raise ValueError(f"probe_every={probe_every}: must be >= 2")
        self.candidates = tuple(int(c) for c in candidates)
        self.probe_every = probe_every
        self.smoothing = smoothing  # weight of the newest time in the moving average
        self.clock = clock
        self.seconds: dict[int, float] = {}  # moving average of the update's wall time
        self._updates = 0
        self._probes = 0

    @property
    def best(self) -> int:
        measured = [c for c in self.candidates if c in self.seconds]
        return min(measured, key=self.seconds.__getitem__) if measured else self.candidates[0]

    def pick(self) -> int:
        self._updates += 1
        for c in self.candidates:
            if c not in self.seconds:
                return c
        others = [c for c in self.candidates if c != self.best]
        if others and self._updates % self.probe_every == 0:
            self._probes += 1
            return others[self._probes % len(others)]
        return self.best

    def record(self, threads: int, seconds: float) -> None:
        old = self.seconds.get(threads)
        self.seconds[threads] = (
            seconds if old is None else self.smoothing * seconds + (1 - self.smoothing) * old
        )

    def run(self, fn: Callable[[], object], set_threads: Callable[[int], None]) -> object:
        """``fn()`` on the picked thread count; its wall time is recorded."""
        n = self.pick()
        set_threads(n)
        t0 = self.clock()
        out = fn()
        self.record(n, self.clock() - t0)
        return out
