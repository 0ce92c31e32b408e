"""Aggregate JUnit results of `colcon test` and the top-level pytest run.

Usage: test_summary.py [--extra-failures N] XML_OR_DIR...
Directories are searched recursively for *.xml files whose root element is
<testsuite>/<testsuites> (CTest's own Test.xml and other XML are ignored, so
an ament_cmake test is counted once, from its JUnit file).
Prints per-file counts, then, as the LAST line:
    tests: P passed, F failed, S skipped
Exit status: 0 only if F == 0 and P > 0 (zero tests is not a success).
A test run again by pytest-rerunfailures is counted once, by its last attempt.
"""

import sys
import xml.etree.ElementTree as ET
from pathlib import Path


def junit_files(paths):
    for p in map(Path, paths):
        if p.is_file():
            yield p
        elif p.is_dir():
            yield from sorted(p.rglob("*.xml"))


def count(path):
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError):
        return None
    if root.tag not in ("testsuite", "testsuites"):
        return None
    # A test pytest-rerunfailures ran again appears once per attempt: its last attempt counts.
    outcomes = {}
    for case in root.iter("testcase"):
        tags = {child.tag for child in case}
        if tags & {"failure", "error"}:
            outcome = "failed"
        elif "skipped" in tags:
            outcome = "skipped"
        else:
            outcome = "passed"
        outcomes[(case.get("classname"), case.get("name"))] = outcome
    passed = sum(o == "passed" for o in outcomes.values())
    failed = sum(o == "failed" for o in outcomes.values())
    skipped = sum(o == "skipped" for o in outcomes.values())
    return passed, failed, skipped


def main(argv):
    extra = 0
    if argv[:1] == ["--extra-failures"]:
        extra = int(argv[1])
        argv = argv[2:]
    tp = tf = ts = 0
    seen = set()
    for f in junit_files(argv):
        rf = f.resolve()
        if rf in seen:
            continue
        seen.add(rf)
        c = count(f)
        if c is None:
            continue
        p, fl, s = c
        tp, tf, ts = tp + p, tf + fl, ts + s
        print(f"  {f}: {p} passed, {fl} failed, {s} skipped")
    if extra:
        print(
            f"  + {extra} failed step(s) without a failing test case in the JUnit files (see above)"
        )
    tf += extra
    if tp == 0 and tf == 0:
        print("  no test ran -- that is a failure, not a success")
        tf = max(tf, 1)
    print(f"tests: {tp} passed, {tf} failed, {ts} skipped")
    return 0 if tf == 0 and tp > 0 else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
