"""The workspace infrastructure itself: the lock file, the test summary, the
ROS domain leases. None of this needs ROS."""

import os
import re
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import rosutil

ROOT = Path(__file__).resolve().parents[1]
REQ = ROOT / "requirements"


def _pins(path):
    pins = {}
    for line in path.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        m = re.match(r"^([A-Za-z0-9_.\-]+)(\[[^\]]*\])?\s*(==\s*(\S+))?", line)
        assert m, f"unparsable requirement line {line!r} in {path.name}"
        pins[m.group(1).lower().replace("_", "-")] = m.group(4)
    return pins


def test_lock_pins_everything_and_no_cuda():
    lock = _pins(REQ / "lock.txt")
    assert len(lock) > 150
    unpinned = [n for n, v in lock.items() if not v]
    assert not unpinned, f"unpinned in lock.txt: {unpinned}"
    cuda = [n for n in lock if n.startswith("nvidia-") or n == "triton"]
    assert not cuda, f"CUDA packages in the lock: {cuda}"
    assert lock["torch"].endswith("+cpu")
    assert lock["ros-jazzy-rclpy"] == "7.1.6"
    assert lock["ros-jazzy-common-interfaces"] == "5.3.6"
    assert lock["mujoco"] == "4.0.1"
    assert lock["rsl-rl-lib"] == "5.5.1"


def test_lock_covers_requirements_and_data_packages():
    lock = _pins(REQ / "lock.txt")
    for name, ver in _pins(REQ / "requirements.in").items():
        assert name in lock, f"{name} from requirements.in missing in lock.txt (run make lock)"
        if ver:
            assert lock[name] == ver, f"{name}: requirements.in asks {ver}, lock has {lock[name]}"
    for name, ver in _pins(REQ / "data-nodeps.txt").items():
        assert lock.get(name) == ver, f"data-only package {name}=={ver} must be in lock.txt"
    # their heavy dependencies must not have crept in (unless the stack itself asks for one)
    wanted = _pins(REQ / "requirements.in")
    for heavy in ("mujoco-warp", "warp-lang", "unilab", "unilab-rl", "onnxruntime", "numba"):
        assert heavy not in lock or heavy in wanted, (
            f"{heavy} is a dependency of a data-only package; keep it out"
        )


def _summary(tmp_path, files, *extra):
    for name, body in files.items():
        (tmp_path / name).write_text(textwrap.dedent(body))
    r = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "test_summary.py"), *extra, str(tmp_path)],
        capture_output=True,
        text=True,
    )
    return r.returncode, r.stdout.strip().splitlines()[-1]


def test_summary_counts_and_last_line(tmp_path):
    rc, last = _summary(
        tmp_path,
        {
            "a.xml": """<testsuites><testsuite name="a">
              <testcase name="p1"/><testcase name="p2"/>
              <testcase name="s"><skipped/></testcase>
              <testcase name="f"><failure message="x"/></testcase></testsuite></testsuites>""",
            "b.xml": """<testsuite name="b"><testcase name="e"><error/></testcase><testcase name="p3"/></testsuite>""",
            "Test.xml": """<Site><Testing/></Site>""",
        },
    )
    assert last == "tests: 3 passed, 2 failed, 1 skipped"
    assert rc == 1


def test_summary_counts_a_rerun_test_once_by_its_last_attempt(tmp_path):
    # pytest-rerunfailures writes one <testcase> per attempt under the same classname and name
    rc, last = _summary(
        tmp_path,
        {
            "a.xml": """<testsuite name="a">
              <testcase classname="m" name="t[hold]"/><testcase classname="m" name="t[hold]"/>
              <testcase classname="m" name="t[delay]"/>
              <testcase classname="m" name="t[delay]"><failure message="x"/></testcase>
              <testcase classname="n" name="t[hold]"/></testsuite>""",
        },
    )
    assert (rc, last) == (1, "tests: 2 passed, 1 failed, 0 skipped")


def test_summary_zero_tests_is_a_failure(tmp_path):
    rc, last = _summary(tmp_path, {"empty.xml": "<testsuite name='x'/>"})
    assert rc == 1 and last == "tests: 0 passed, 1 failed, 0 skipped"


def test_summary_all_green_and_extra_failures(tmp_path):
    files = {"a.xml": "<testsuite><testcase name='p'/></testsuite>"}
    assert _summary(tmp_path, files) == (0, "tests: 1 passed, 0 failed, 0 skipped")
    assert _summary(tmp_path, files, "--extra-failures", "1") == (
        1,
        "tests: 1 passed, 1 failed, 0 skipped",
    )


def test_domain_leases_are_exclusive(tmp_path):
    with rosutil.DomainLease() as a, rosutil.DomainLease() as b:
        assert a.domain_id != b.domain_id
        assert rosutil.DOMAIN_MIN <= a.domain_id <= rosutil.DOMAIN_MAX
        # another process cannot take a held id
        code = textwrap.dedent(f"""
            import fcntl, os, sys
            fd = os.open('/tmp/m3imic-ros-domain-{a.domain_id}.lock', os.O_RDWR)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                sys.exit(7)
            sys.exit(0)
        """)
        assert subprocess.run([sys.executable, "-c", code]).returncode == 7
    # released on exit: now another process can take it
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_domain_helpers_are_the_stack_runners():
    """tests/rosutil.py and the stack runner (m3imic-demo, m3imic-parity) share m3imic_bringup.ros_domain:
    one definition, the same lock files, so a demo and a test never take the same domain."""
    import inspect

    src = rosutil.REPO_ROOT / "src/m3imic_bringup/m3imic_bringup/ros_domain.py"
    assert Path(rosutil.ros_domain.__file__) == src
    assert (
        rosutil.DomainLease is rosutil.ros_domain.DomainLease
        and rosutil.isolated_env is rosutil.ros_domain.isolated_env
    )
    stack = pytest.importorskip("m3imic_bringup.stack", reason="m3imic_bringup not built/sourced")
    assert Path(inspect.getfile(stack.DomainLease)).resolve() == src.resolve()
    assert Path(inspect.getfile(stack.isolated_env)).resolve() == src.resolve()
    with stack.DomainLease() as a, rosutil.DomainLease() as b:  # two loaded copies, the same locks
        assert a.domain_id != b.domain_id
        assert rosutil.ros_domain.lock_path(a.domain_id).read_text().strip() == str(os.getpid())


def test_isolated_env_is_localhost_only():
    env = rosutil.isolated_env(42, {"ROS_LOCALHOST_ONLY": "1", "ROS_STATIC_PEERS": "10.0.0.1"})
    assert env["ROS_DOMAIN_ID"] == "42"
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert "ROS_LOCALHOST_ONLY" not in env and "ROS_STATIC_PEERS" not in env


def test_param_literals():
    """tests/rosutil.py and the stack runner share m3imic_bringup.ros_args (one definition)."""
    import numpy as np

    assert (
        Path(rosutil.ros_args.__file__)
        == rosutil.REPO_ROOT / "src/m3imic_bringup/m3imic_bringup/ros_args.py"
    )
    lit = rosutil.param_literal
    assert lit(True) == "true" and lit(np.bool_(False)) == "false"
    assert lit(0.5) == "0.5" and lit(np.float64(0.5)) == "0.5" and lit(np.int64(3)) == "3"
    assert lit([1, 2]) == "[1,2]" and lit(("a", "b c")) == "[a,'b c']"
    assert lit("lockstep") == "lockstep"
    assert lit("a b:c") == "'a b:c'" and lit("it's") == "'it''s'"
    assert lit("") == "''"
    # strings YAML would read as another type stay strings
    assert lit("true") == "'true'" and lit("1.0") == "'1.0'" and lit("off") == "'off'"
    with pytest.raises(TypeError):
        lit({"a": 1})
    assert rosutil.param_args({"clock_mode": "lockstep", "hold_base": True}) == [
        "-p",
        "clock_mode:=lockstep",
        "-p",
        "hold_base:=true",
    ]
    assert lit("/tmp/a_b.npz") == "/tmp/a_b.npz"


def test_executable_path_is_ros2_run_layout():
    p = rosutil.executable_path("m3imic_sim", "sim_node")
    assert p.parts[-4:] == ("m3imic_sim", "lib", "m3imic_sim", "sim_node")


def test_node_command_is_ros2_runs():
    cmd = rosutil.ros_args.node_command(
        "/x/lib/p/node",
        args=("--flag",),
        node_name="n",
        remappings={"/a": "/b"},
        params_file="p.yaml",
        parameters={"rate": 50.0},
        log_level="debug",
        prefix=("nice", "-n", "15"),
    )
    assert cmd == [
        *("nice", "-n", "15", "/x/lib/p/node", "--flag", "--ros-args"),
        *("-r", "__node:=n", "-r", "/a:=/b", "--params-file", "p.yaml"),
        *("-p", "rate:=50.0", "--log-level", "debug"),
    ]


def test_node_process_is_shared_and_stops_with_sigint(tmp_path):
    """One child-process definition for tests/rosutil.py and the stack runner: the log holds the
    command and the output, SIGINT is what a node gets first, and a prefix keeps the pid."""
    assert (
        Path(rosutil.node_process.__file__)
        == rosutil.REPO_ROOT / "src/m3imic_bringup/m3imic_bringup/node_process.py"
    )
    assert issubclass(rosutil.NodeProcess, rosutil.node_process.NodeProcess)
    code = (
        "import os, signal, sys, time\n"
        "signal.signal(signal.SIGINT, lambda *a: (print('sigint', os.getpid()), sys.exit(3)))\n"
        "print('up', os.nice(0), flush=True)\n"
        "time.sleep(30)\n"
    )
    p = rosutil.node_process.NodeProcess(
        ["nice", "-n", "5", sys.executable, "-c", code],
        name="child",
        log_dir=tmp_path,
        env=dict(os.environ),
    )
    deadline = time.monotonic() + 20
    while "\nup " not in p.log_text() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert p.alive()
    assert p.stop(timeout=5.0) == 3 and not p.alive() and p.returncode == 3
    log = p.log_text()
    assert log.startswith("$ nice -n 5 ")
    assert f"up {os.nice(0) + 5}" in log and f"sigint {p.pid}" in log  # niced, the same pid
