#!/usr/bin/env bash
# make test: set up + build, then `colcon test` over src/ and pytest over the
# top-level tests/ folder; prints an aggregated last line
#     tests: P passed, F failed, S skipped
# (also written to log/test-summary.txt) and exits non-zero if anything failed
# or if no test ran at all. Extra arguments go to the top-level pytest run.
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
mkdir -p log
SUMMARY="$ROOT/log/test-summary.txt"
rm -f "$SUMMARY"
T0=$SECONDS

step_failures=0
bash scripts/setup.sh
rc_setup=$?
if [[ $rc_setup -eq 3 ]]; then
  echo "[test] colcon build failed for some package(s); testing what was built (counted as 1 failure)"
  step_failures=1
elif [[ $rc_setup -ne 0 ]]; then
  echo "[test] environment set-up failed; no tests were run"
  echo "tests: 0 passed, 1 failed, 0 skipped" | tee "$SUMMARY"
  exit 1
fi
set +u
# shellcheck disable=SC1091
source scripts/env.sh
set -u

echo "[test] ===== colcon test (package tests under src/) ====="
python -m colcon test-result --delete-yes >/dev/null 2>&1 || true   # drop stale results
# --python-testing pytest: setuptools >= 72 drops `tests_require`, so colcon
# would otherwise fall back to unittest for ament_python packages whose
# setup.py declares pytest only there (and silently run 0 tests).
# --executor sequential: one package's tests at a time; the process-level
# tests run real-time nodes, and two such suites on 2 cores disturb each other.
python -m colcon test \
  --base-paths src \
  --python-testing pytest \
  --executor sequential \
  --event-handlers console_direct+ status- desktop_notification- \
  --return-code-on-test-failure
rc_colcon=$?
echo "[test] ===== colcon test-result --verbose ====="
python -m colcon test-result --verbose
rc_result=$?

echo "[test] ===== pytest tests/ (workspace-level tests) ====="
TOP_XML="$ROOT/log/toplevel-tests.xml"
rm -f "$TOP_XML"
python -m pytest tests -p no:cacheprovider -q -rsR --junitxml="$TOP_XML" "$@"
rc_pytest=$?

# A failed step whose failure is not in any JUnit file (crash, build error,
# collection error) still has to show in the counts.
junit_failed() { python - "$@" <<'PYEOF'
import sys, xml.etree.ElementTree as ET
from pathlib import Path
n = 0
for root in sys.argv[1:]:
    for f in (Path(root).rglob("*.xml") if Path(root).is_dir() else [Path(root)]):
        try:
            r = ET.parse(f).getroot()
        except Exception:
            continue
        if r.tag in ("testsuite", "testsuites"):
            n += sum(1 for c in r.iter("testcase") if {x.tag for x in c} & {"failure", "error"})
print(n)
PYEOF
}
# Every package with test files must have produced JUnit results.
for d in src/*/; do
  pkg="$(basename "$d")"
  [[ -f "$d/package.xml" ]] || continue
  if compgen -G "$d/test/test_*.py" >/dev/null || compgen -G "$d/test/*_test.py" >/dev/null; then
    if ! compgen -G "build/$pkg/pytest.xml" >/dev/null && ! compgen -G "build/$pkg/test_results/*/*.xml" >/dev/null; then
      echo "[test] $pkg has test files but produced no JUnit results (counted as 1 failure)"
      step_failures=$((step_failures + 1))
    fi
  fi
done
if [[ $rc_colcon -ne 0 || $rc_result -ne 0 ]] && [[ "$(junit_failed build)" == 0 ]]; then
  echo "[test] colcon test failed (rc $rc_colcon / test-result rc $rc_result) without a failing JUnit test case"
  step_failures=$((step_failures + 1))
fi
if [[ $rc_pytest -ne 0 && $rc_pytest -ne 5 ]] && [[ ! -f "$TOP_XML" || "$(junit_failed "$TOP_XML")" == 0 ]]; then
  echo "[test] pytest tests/ exited $rc_pytest without a failing test case"
  step_failures=$((step_failures + 1))
fi

echo "[test] ===== summary ($((SECONDS - T0)) s) ====="
python scripts/test_summary.py --extra-failures "$step_failures" build "$TOP_XML" | tee "$SUMMARY.tmp"
rc_sum=${PIPESTATUS[0]}
tail -1 "$SUMMARY.tmp" > "$SUMMARY" && rm -f "$SUMMARY.tmp"
exit "$rc_sum"
