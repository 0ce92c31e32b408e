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
#: the vocabulary of a work log: the day it was written, the stretch of work it speaks of
#: (the words are split in the pattern, so that this file does not match its own check)
DIARY = re.compile(
    r"\b(?:today|yesterday|tonight|this (?:session|sit(?:ting)|morning|afternoon|evening)|"
    r"(?:work|working) (?:session|period|sit(?:ting))s?|sit(?:ting)s?|(?:last|next) session)\b",
    re.IGNORECASE,
)
#: a heading numbered like a log's entries: session, period, day, stop or round, then a number
NUMBERED_HEADING = re.compile(
    r"^#{1,6}\s.*\b(?:session|sit(?:ting)|period|day|stop|round)\s+\d+", re.IGNORECASE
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
        (MACHINE_PATH, "see " + "/".join(["", "work", "shared", "notes", "x.md"])),
        (MACHINE_PATH, "cd /home/alice/m3imic"),
        (DIARY, "Today the run reached 40 %"),
        (DIARY, "measured in this " + "session"),
        (NUMBERED_HEADING, "## " + "Session" + " 12: the clamp"),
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
