"""ThreadChooser: the update's thread count follows the measured update time, on a driven clock."""

from __future__ import annotations

import pytest

from m3imic_train.config import PPOConfig
from m3imic_train.update_threads import ThreadChooser, candidate_threads


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _updates(chooser: ThreadChooser, clock: Clock, seconds: dict[int, float], n: int) -> list[int]:
    """``n`` updates whose wall time per thread count is ``seconds``; the counts used."""
    used = []

    def set_threads(k: int) -> None:
        used.append(k)

    def update() -> None:
        clock.t += seconds[used[-1]]

    for _ in range(n):
        chooser.run(update, set_threads)
    return used


def test_tries_each_then_keeps_the_fastest_and_probes_the_other():
    clock = Clock()
    ch = ThreadChooser((1, 2), probe_every=10, clock=clock)
    used = _updates(ch, clock, {1: 6.7, 2: 3.6}, 40)  # an idle two-core machine
    assert used[:2] == [1, 2]
    assert used.count(1) == 1 + 4  # the first try, then a probe every 10 updates
    assert ch.best == 2 and ch.seconds[2] == pytest.approx(3.6)


def test_switches_when_load_makes_the_current_choice_slower():
    clock = Clock()
    ch = ThreadChooser((1, 2), probe_every=5, clock=clock)
    _updates(ch, clock, {1: 6.7, 2: 3.6}, 10)
    assert ch.best == 2
    # another process takes a core: OpenMP's two threads stall (measured 8.5 s against 3.3 s)
    used = _updates(ch, clock, {1: 3.3, 2: 8.5}, 30)
    assert ch.best == 1
    assert used[-10:].count(1) >= 8  # back on one thread, with an occasional probe of two


def test_candidates_and_bad_settings():
    assert candidate_threads(1) == (1,)
    assert candidate_threads(2) == (1, 2)
    assert candidate_threads(6) == (1, 2, 4, 6)
    assert candidate_threads(16) == (1, 2, 4, 8, 16)
    with pytest.raises(ValueError, match="candidates"):
        ThreadChooser(())
    with pytest.raises(ValueError, match="probe_every"):
        ThreadChooser((1, 2), probe_every=1)
    assert PPOConfig().update_threads == "auto"
    PPOConfig(update_threads=2)
    for bad in ("fast", -1, True, 1.5):
        with pytest.raises(ValueError, match="ppo.update_threads"):
            PPOConfig(update_threads=bad)
