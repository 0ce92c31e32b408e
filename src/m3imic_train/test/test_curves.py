"""m3imic-curves compares runs branched from one checkpoint by the training time each spent."""

from __future__ import annotations

import math

import pytest
from torch.utils.tensorboard import SummaryWriter

from m3imic_train import curves


def _run(folder, seconds_per_iteration, iterations, first=1):
    """A run folder whose mean episode length equals its iteration, each iteration taking the given time."""
    w = SummaryWriter(str(folder))
    for it in range(first, first + iterations):
        w.add_scalar("Perf/collection_time", seconds_per_iteration * 0.4, it)
        w.add_scalar("Perf/learning_time", seconds_per_iteration * 0.6, it)
        w.add_scalar("Train/mean_episode_length", float(it), it)
    w.close()
    return folder


def test_runs_are_compared_at_equal_training_time(tmp_path):
    slow = _run(tmp_path / "slow", 10.0, 40)
    fast = _run(tmp_path / "fast", 5.0, 40)
    tag = "Train/mean_episode_length"
    hours = 100.0 / 3600.0  # the slow run's 10th iteration, the fast run's 20th
    slow_d, fast_d = curves.read_scalars(slow), curves.read_scalars(fast)
    assert curves.value_at_hours(slow_d, tag, hours, window=1) == pytest.approx(10.0)
    assert curves.value_at_hours(fast_d, tag, hours, window=1) == pytest.approx(20.0)
    assert curves.value_at_hours(fast_d, tag, hours, window=4) == pytest.approx(18.5)
    assert math.isnan(curves.value_at_hours(slow_d, tag, 1.0))  # not trained that long


def test_time_counts_from_the_branch_and_a_resume_logs_over_the_old_iterations(tmp_path):
    run = _run(tmp_path / "run", 10.0, 30)
    _run(run, 20.0, 10, first=21)  # resumed from 20: iterations 21-30 again, slower
    steps, h = curves.training_hours(curves.read_scalars(run), since=20)
    assert list(steps) == list(range(21, 31))
    assert h[-1] == pytest.approx(10 * 20.0 / 3600.0)


def test_the_table_names_each_run_and_iteration(tmp_path):
    a = _run(tmp_path / "general_a", 10.0, 40)
    b = _run(tmp_path / "general_b", 5.0, 40)
    text = curves.table([a, b], [100.0 / 3600.0], since=0, window=1)
    rows = [r for r in text.splitlines() if r.startswith("| general_")]
    assert rows[0].startswith("| general_a | 0.0277778 | 10 | 10 |")
    assert rows[1].startswith("| general_b | 0.0277778 | 20 | 20 |")


def test_the_command_writes_the_plot_and_refuses_a_folder_without_events(tmp_path, capsys):
    a = _run(tmp_path / "a", 10.0, 5)
    b = _run(tmp_path / "b", 5.0, 5)
    out = tmp_path / "cmp.png"
    assert curves.main([str(a), str(b), "-o", str(out), "--at", "0.01"]) == 0
    assert out.stat().st_size > 0
    (tmp_path / "empty").mkdir()
    assert curves.main([str(tmp_path / "empty"), "-o", str(tmp_path / "x.png")]) == 2
    assert "no TensorBoard events" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()
    assert curves.main([str(tmp_path / "nowhere"), "-o", str(tmp_path / "x.png")]) == 2
