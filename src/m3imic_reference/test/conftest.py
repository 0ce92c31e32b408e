"""Fixtures of the m3imic_reference tests (the workspace's ros_graph, start_node and shared_data
come from the repository's conftest.py)."""

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def g1_csv(shared_data) -> Path:
    files = sorted((shared_data / "g1_moves").rglob("*.csv"))
    if not files:
        pytest.skip("no G1 CSV clips in shared data")
    # the shortest karate clip keeps process tests quick
    karate = [f for f in files if "karate" in f.parts] or files
    return min(karate, key=lambda f: f.stat().st_size)
