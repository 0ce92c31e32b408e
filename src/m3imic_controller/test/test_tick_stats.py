"""TickStats: periods, missed ticks, compute percentiles and the timing log, from given times."""

from __future__ import annotations

import numpy as np
import pytest

from m3imic_controller import thread_stats
from m3imic_controller.tick_stats import TickStats


def test_periods_missed_ticks_and_compute_summary():
    st = TickStats(window=10, period=0.02, timing_log=False)
    assert st.summary() == dict.fromkeys(st.summary(), 0.0)  # nothing yet
    times = [0.0, 0.02, 0.04, 0.069, 0.09]  # one 29 ms period: late, not missed (< 1.5 periods)
    times += [0.1301]  # 40.1 ms: missed
    for k, t in enumerate(times):
        st.record(t, compute=0.001 * (k + 1), state="TRACKING", wall=100.0 + t)
    assert st.ticks == 6 and st.missed == 1
    s = st.summary()
    assert s["tick_period_max"] == pytest.approx(0.0401)
    assert s["tick_period_mean"] == pytest.approx(0.1301 / 5)
    assert s["compute_time_max"] == pytest.approx(0.006)
    assert s["compute_time_mean"] == pytest.approx(0.0035)
    assert s["compute_time_p99"] == pytest.approx(np.percentile(np.arange(1, 7) * 1e-3, 99))


def test_the_window_keeps_the_newest_ticks_only():
    st = TickStats(window=10, period=0.02, timing_log=False)
    for k in range(30):
        st.record(0.02 * k, compute=1.0 if k < 20 else 0.001, state="STANDBY", wall=0.0)
    assert st.ticks == 30 and st.summary()["compute_time_max"] == pytest.approx(0.001)


def test_timing_log_keeps_every_tick_with_its_thread_counters(tmp_path):
    st = TickStats(window=10, period=0.02, timing_log=True)
    for k in range(15):
        st.record(0.02 * k, 0.001, "TRACKING", 5.0 + k, st.sample_counters(), st.sample_counters())
    st.record_prewarm(4.5)
    path = tmp_path / "timing.npz"
    st.save(path, modality="ee", dropped_references=3)
    z = np.load(path)
    assert len(z["compute"]) == 15 and len(z["period"]) == 14  # all of them, not the window
    np.testing.assert_allclose(z["wall"], 5.0 + np.arange(15))
    assert list(z["state"]) == ["TRACKING"] * 15 and list(z["prewarm"]) == [4.5]
    assert z["sched"].shape == z["sched_end"].shape == (15, len(thread_stats.FIELDS))
    assert list(z["sched_fields"]) == list(thread_stats.FIELDS)
    assert np.all(z["sched_end"][:, 0] >= z["sched"][:, 0])  # CPU time only grows
    assert str(z["modality"]) == "ee" and int(z["dropped_references"]) == 3


def test_without_a_timing_log_nothing_is_kept_per_tick():
    st = TickStats(window=10, period=0.02, timing_log=False)
    assert st.sample_counters() is None
    st.record(0.0, 0.001, "TRACKING", 0.0)
    st.record_prewarm(0.0)
    assert all(not v for v in st._log.values())
