"""bench/run_all.py rewrites docs/benchmarks.md without losing the page's hand-written studies."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def run_all():
    spec = importlib.util.spec_from_file_location("run_all", ROOT / "bench" / "run_all.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_hand_written_sections_are_kept_and_the_raw_output_is_not(run_all):
    page = "\n".join(
        [
            "# Benchmarks",
            "| what | measured |",
            "## Under real-time scheduling",
            "a study",
            "### detail",
            "## Backends",
            "b study",
            run_all.RAW_OUTPUT,
            "### bench_sim.py (exit 0, 10 s)",
            "old raw text",
        ]
    )
    kept = run_all.kept_sections(page)
    assert kept[0] == "## Under real-time scheduling"
    assert kept[-1] == "b study"
    assert "old raw text" not in kept and run_all.RAW_OUTPUT not in kept


def test_a_page_without_sections_keeps_nothing(run_all):
    assert run_all.kept_sections("# Benchmarks\n\n| a | b |\n") == []


def test_the_shipped_page_has_its_studies_before_the_raw_output(run_all):
    kept = run_all.kept_sections((ROOT / "docs" / "benchmarks.md").read_text())
    headings = [ln for ln in kept if ln.startswith("## ")]
    assert "## Policy node under real-time scheduling" in headings
    assert run_all.RAW_OUTPUT not in headings


def test_an_interrupted_write_leaves_the_old_page(run_all, tmp_path, monkeypatch):
    out = tmp_path / "benchmarks.md"
    out.write_text("old page\n")

    def fail(self, target):
        raise OSError("disk full")

    monkeypatch.setattr(Path, "replace", fail)
    with pytest.raises(OSError):
        run_all.write_atomically(out, "new page\n")
    assert out.read_text() == "old page\n"
    monkeypatch.undo()
    run_all.write_atomically(out, "new page\n")
    assert out.read_text() == "new page\n"
    assert not (tmp_path / "benchmarks.md.part").exists()
