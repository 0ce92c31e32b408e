"""pytest fixtures of every test folder: ``tests/`` and each package's ``src/<pkg>/test/``.

The repository root is the rootdir of every pytest run here (pyproject.toml
declares ``[tool.pytest.ini_options]``; colcon runs pytest inside each
package), so this file is loaded for all of them: one implementation.

Fixtures
--------
ros_domain      a ROS_DOMAIN_ID held by this test alone (1..101, flock-ed)
ros_graph       rosutil.RosGraph on that domain (rclpy context + executor);
                skips if the workspace is not built, fails if it is built
                but not sourced (see rosutil.require_workspace)
start_node      factory: start_node(pkg, exe, parameters=..., remappings=...)
                -> rosutil.NodeProcess on the same domain, logs in tmp_path;
                all are stopped at teardown and their logs printed on failure
shared_data     the real motion data beside the project ($M3IMIC_SHARED_DATA,
                default ../shared/data; never copied into it), or a skip

See tests/rosutil.py and the "Writing tests" section of README.md.
"""

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT / "tests"))
import rosutil  # noqa: E402

#: real motion data beside the project (never copied into it)
SHARED_DATA = Path(os.environ.get("M3IMIC_SHARED_DATA", ROOT / ".." / "shared" / "data")).resolve()


@pytest.hookimpl(tryfirst=True, hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    setattr(item, "rep_" + rep.when, rep)


@pytest.fixture
def ros_domain():
    with rosutil.DomainLease() as lease:
        yield lease.domain_id


@pytest.fixture
def ros_graph(ros_domain):
    rosutil.require_workspace()
    graph = rosutil.RosGraph(ros_domain)
    try:
        yield graph
    finally:
        graph.close()


@pytest.fixture
def start_node(request, ros_domain, tmp_path):
    rosutil.require_workspace()
    procs = []

    def _start(package, executable, **kwargs):
        kwargs.setdefault("log_dir", tmp_path / "nodes")
        proc = rosutil.NodeProcess(package, executable, domain_id=ros_domain, **kwargs)
        procs.append(proc)
        return proc

    yield _start
    failed = getattr(request.node, "rep_call", None) is not None and request.node.rep_call.failed
    for proc in reversed(procs):
        rc = proc.stop()
        if failed:
            sys.stdout.write(f"\n----- log of {proc.name} (exit {rc}) -----\n{proc.log_text()}\n")


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared motion data not found at {SHARED_DATA} (set M3IMIC_SHARED_DATA)")
    return SHARED_DATA
