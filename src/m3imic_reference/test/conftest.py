"""Fixtures of the m3imic_reference tests.

Process-level tests reuse the workspace helpers of ``<repo>/tests``
(rosutil.py: isolated ROS domain, installed executables started as
``ros2 run`` would); their fixtures are imported from there so there is one
implementation.
"""

import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]
SHARED_DATA = Path(os.environ.get("M3IMIC_SHARED_DATA", REPO / ".." / "shared" / "data")).resolve()

sys.path.insert(0, str(REPO / "tests"))
import rosutil  # noqa: E402

globals().update(rosutil.workspace_fixtures())


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared motion data not found at {SHARED_DATA} (set M3IMIC_SHARED_DATA)")
    return SHARED_DATA


@pytest.fixture(scope="session")
def g1_csv(shared_data) -> Path:
    files = sorted((shared_data / "g1_moves").rglob("*.csv"))
    if not files:
        pytest.skip("no G1 CSV clips in shared data")
    # the shortest karate clip keeps process tests quick
    karate = [f for f in files if "karate" in f.parts] or files
    return min(karate, key=lambda f: f.stat().st_size)
