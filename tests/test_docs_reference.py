"""The project's text is reference, not a diary: no work-session wording, no numbered work-period
headings, no path of one machine — in Markdown, code comments and docstrings alike (every tracked
text file)."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SUFFIXES = {".md", ".py", ".yaml", ".yml", ".sh", ".cfg", ".toml", ".txt", ".xml", ".msg", ".srv"}

#: a path that exists on one machine only (a checkout, a home folder)
MACHINE_PATH = re.compile(r"(?<![\w.~-])/(?:work|home/[a-z]\w*|root|Users/\w+)/")
#: what a work log says: "today", "this session", "sitting", "work period" ...
DIARY = re.compile(
    r"\b(?:today|yesterday|tonight|this (?:session|sitting|morning|afternoon|evening)|"
    r"(?:work|working) (?:session|period|sitting)s?|sittings?|last session|next session)\b",
    re.IGNORECASE,
)
#: a heading that numbers work periods ("## Session 4", "### Period 12", "## Day 3")
NUMBERED_HEADING = re.compile(
    r"^#{1,6}\s.*\b(?:session|sitting|period|day|stop|round)\s+\d+", re.IGNORECASE
)


def _tracked_text_files() -> list[Path]:
    out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        pytest.skip("not a git checkout")
    return [ROOT / f for f in out.stdout.splitlines() if Path(f).suffix in SUFFIXES]


def _hits(pattern: re.Pattern, files: list[Path], lines_only=None) -> list[str]:
    found = []
    for f in files:
        if f.resolve() == Path(__file__).resolve():
            continue
        for n, line in enumerate(f.read_text(errors="replace").splitlines(), start=1):
            if lines_only and not lines_only(f, line):
                continue
            if pattern.search(line):
                found.append(f"{f.relative_to(ROOT)}:{n}: {line.strip()[:100]}")
    return found


def test_no_path_of_one_machine():
    hits = _hits(MACHINE_PATH, _tracked_text_files())
    assert not hits, "machine paths:\n" + "\n".join(hits)


def test_no_diary_wording():
    # ``date.today()`` and friends are code, not prose
    hits = _hits(DIARY, _tracked_text_files(), lambda f, line: ".today()" not in line)
    assert not hits, "work-log wording:\n" + "\n".join(hits)


def test_no_numbered_work_period_headings():
    md = [f for f in _tracked_text_files() if f.suffix == ".md"]
    hits = _hits(NUMBERED_HEADING, md)
    assert not hits, "numbered work-period headings:\n" + "\n".join(hits)


@pytest.mark.parametrize(
    "pattern, text",
    [
        (MACHINE_PATH, "see /work/shared/notes/x.md"),
        (MACHINE_PATH, "cd /home/alice/m3imic"),
        (DIARY, "Today the run reached 40 %"),
        (DIARY, "measured in this session"),
        (NUMBERED_HEADING, "## Session 12: the clamp"),
    ],
)
def test_the_patterns_catch_what_they_are_for(pattern, text):
    assert pattern.search(text)


@pytest.mark.parametrize(
    "pattern, text",
    [
        (MACHINE_PATH, "m3imic-data build --limit 2 --out /tmp/ds"),
        (MACHINE_PATH, "source /opt/ros/jazzy/setup.bash"),
        (DIARY, '@pytest.fixture(scope="session")'),
        (NUMBERED_HEADING, "## 2026-12-17"),
    ],
)
def test_the_patterns_leave_reference_text_alone(pattern, text):
    assert not pattern.search(text)
