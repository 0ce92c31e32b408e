"""Helpers for process-level ROS 2 tests of the M3imic workspace.

What a test gets from here (the pytest fixtures built on it live in the
repository's conftest.py, for every test folder):

* an isolated ROS graph: a ROS_DOMAIN_ID that no other test process on this
  machine holds (an flock on /tmp/m3imic-ros-domain-<id>.lock, ids 1..101),
  with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST so nothing leaves the machine;
* ``RosGraph``: an rclpy context + executor for the test's own nodes, with
  ``wait_for_topic``, ``wait_for_service``, ``collect`` and ``spin_until``;
* ``NodeProcess``: starts an installed node executable exactly as
  ``ros2 run PKG EXE`` would (``install/PKG/lib/PKG/EXE``) with ``--ros-args``,
  captures its output to a log file, and stops it with SIGINT (then SIGTERM,
  then SIGKILL), returning the exit code and the log text.

The workspace must be built (``make build``) and the environment sourced
(``source scripts/env.sh``, which ``make test`` does); otherwise
``require_workspace()`` skips when it is not built and fails with the reason
when it is built but the environment is not set up.

Note on the ROS pip wheels: their ``ros_wheels_bootstrapper`` .pth hook
re-executes every new Python process once with LD_LIBRARY_PATH set, unless
``_ROS_WHEELS_BOOTSTRAP_COMPLETE`` is in the environment (scripts/env.sh sets
it together with LD_LIBRARY_PATH). Child processes started from here inherit
the test process's environment, so they start without that re-exec; the pid
stays the same either way (the re-exec is an ``execve``).
"""

from __future__ import annotations

import itertools
import os
import time
from collections.abc import Callable, Iterable
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
INSTALL_DIR = Path(os.environ.get("M3IMIC_INSTALL", REPO_ROOT / "install"))

_counter = itertools.count()


def _load_bringup_module(name: str):
    """``m3imic_bringup.<name>`` loaded from its source file. ``ros_args`` (``-p name:=value``, the
    command line), ``ros_domain`` (domain lease, isolated environment) and ``node_process`` (the
    child process) are the one definition the stack runner uses too; all are dependency-free, so
    every package's tests can use them under ``colcon test`` without depending on m3imic_bringup
    being built or on the path."""
    import importlib.util
    import sys

    key = f"m3imic_bringup_{name}"
    if key not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            key, REPO_ROOT / "src" / "m3imic_bringup" / "m3imic_bringup" / f"{name}.py"
        )
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        sys.modules[key] = module
    return sys.modules[key]


ros_domain = _load_bringup_module("ros_domain")
DOMAIN_MIN, DOMAIN_MAX = ros_domain.DOMAIN_MIN, ros_domain.DOMAIN_MAX
DomainLease = ros_domain.DomainLease  # a ROS_DOMAIN_ID no other run on this machine holds
isolated_env = ros_domain.isolated_env  # that domain, localhost only, unbuffered node output
ros_args = _load_bringup_module("ros_args")
param_literal = ros_args.param_literal  # a value as `-p name:=value` expects it (YAML)
param_args = ros_args.param_args  # ["-p", "name:=value", ...]
node_process = _load_bringup_module("node_process")  # Popen, log file, SIGINT -> SIGKILL stop


# --------------------------------------------------------------- skipping ---
def workspace_problem(packages: Iterable[str] = ("m3imic_msgs",)) -> tuple[str, str] | None:
    """("skip"|"fail", reason) when ROS tests cannot run here, None when they can.

    Not built -> "skip". Built but the environment is not set up (rclpy or
    the packages not importable / not on AMENT_PREFIX_PATH) -> "fail": that
    is a broken set-up or an undeclared package dependency, not a reason to
    pass quietly.
    """
    if not (INSTALL_DIR / "setup.bash").is_file():
        return "skip", f"workspace not built: {INSTALL_DIR}/setup.bash missing (run `make build`)"
    for pkg in packages:
        if not (INSTALL_DIR / pkg).is_dir():
            return "skip", f"package {pkg} not built into {INSTALL_DIR} (run `make build`)"
    try:
        import rclpy  # noqa: F401
    except ImportError as exc:
        return (
            "fail",
            f"rclpy not importable ({exc}); run `source scripts/env.sh` first (make test does)",
        )
    for pkg in packages:
        prefix = str(INSTALL_DIR / pkg)
        if prefix not in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
            return "fail", (
                f"{pkg} is built but not in this environment; run `source scripts/env.sh` "
                "(make test does), or declare the dependency in package.xml"
            )
    return None


def require_workspace(packages: Iterable[str] = ("m3imic_msgs",)) -> None:
    """Skip (workspace not built) or fail (built but not sourced) with the reason.

    Usable at module level (before importing the workspace's messages) and
    inside tests/fixtures.
    """
    import pytest

    problem = workspace_problem(tuple(packages))
    if problem is None:
        return
    kind, reason = problem
    if kind == "skip":
        pytest.skip(reason, allow_module_level=True)
    pytest.fail(reason, pytrace=False)


# -------------------------------------------------------------- domain ids ---
# ---------------------------------------------------------- in-test nodes ---
class RosGraph:
    """An rclpy context on one domain, an executor and the test's own nodes."""

    def __init__(self, domain_id: int) -> None:
        import rclpy

        from m3imic_ros.node_main import make_executor

        self.domain_id = domain_id
        os.environ.update(isolated_env(domain_id))
        os.environ.pop("ROS_LOCALHOST_ONLY", None)
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.executor = make_executor(context=self.context)
        self.nodes = []

    def node(self, name: str, **kwargs):
        import rclpy

        n = rclpy.create_node(name, context=self.context, **kwargs)
        self.nodes.append(n)
        self.executor.add_node(n)
        return n

    def spin_until(
        self, predicate: Callable[[], bool], timeout: float = 10.0, step: float = 0.05
    ) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=step)
        return predicate()

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, deadline - time.monotonic())))

    def _probe(self, node=None):
        if node is not None:
            return node
        return self.nodes[0] if self.nodes else self.node("m3imic_test_probe")

    def wait_for_topic(self, topic: str, timeout: float = 10.0, node=None) -> bool:
        """True once some publisher of ``topic`` is visible in the graph."""
        n = self._probe(node)
        return self.spin_until(lambda: n.count_publishers(topic) > 0, timeout)

    def wait_for_subscriber(self, topic: str, timeout: float = 10.0, node=None) -> bool:
        """True once some subscription of ``topic`` is visible in the graph."""
        n = self._probe(node)
        return self.spin_until(lambda: n.count_subscribers(topic) > 0, timeout)

    def wait_for_service(self, client, timeout: float = 10.0) -> bool:
        return self.spin_until(client.service_is_ready, timeout)

    def collect(
        self, msg_type, topic: str, count: int = 1, timeout: float = 10.0, qos=10, node=None
    ) -> list:
        """Subscribe to ``topic`` and return the first ``count`` messages (fewer on timeout)."""
        n = node or self.node(f"m3imic_test_collector_{next(_counter)}")
        got: list = []
        sub = n.create_subscription(msg_type, topic, got.append, qos)
        try:
            self.spin_until(lambda: len(got) >= count, timeout)
        finally:
            n.destroy_subscription(sub)
        return got[:count]

    def call(self, client, request, timeout: float = 10.0):
        """Call a service and return its response (None on timeout)."""
        if not self.wait_for_service(client, timeout):
            return None
        fut = client.call_async(request)
        self.spin_until(fut.done, timeout)
        return fut.result() if fut.done() else None

    def close(self) -> None:
        import rclpy

        for n in self.nodes:
            self.executor.remove_node(n)
            n.destroy_node()
        self.nodes.clear()
        self.executor.shutdown(timeout_sec=1.0)
        if self.context.ok():
            rclpy.shutdown(context=self.context)


# ---------------------------------------------------------- node processes ---
def executable_path(package: str, executable: str) -> Path:
    """Where `ros2 run PACKAGE EXECUTABLE` finds it: <prefix>/lib/<pkg>/<exe>."""
    return INSTALL_DIR / package / "lib" / package / executable


class NodeProcess(node_process.NodeProcess):
    """An installed node executable run as a subprocess (as `ros2 run` would), on ``domain_id``."""

    def __init__(
        self,
        package: str,
        executable: str,
        *,
        domain_id: int,
        log_dir: Path,
        args: Iterable[str] = (),
        parameters: dict | None = None,
        remappings: dict | None = None,
        node_name: str | None = None,
        params_file: str | Path | None = None,
        log_level: str | None = None,
        env: dict | None = None,
        prefix: Iterable[str] = (),
    ) -> None:
        exe = executable_path(package, executable)
        if not os.access(exe, os.X_OK):
            raise FileNotFoundError(
                f"{exe} is not an executable (is {package} built? does setup.cfg set install_scripts=$base/lib/{package}?)"
            )
        cmd = ros_args.node_command(
            exe,
            args=args,
            node_name=node_name,
            remappings=remappings,
            params_file=params_file,
            parameters=parameters,
            log_level=log_level,
            prefix=prefix,
        )
        super().__init__(
            cmd,
            name=node_name or executable,
            log_dir=log_dir,
            env=isolated_env(domain_id, env),
            cwd=log_dir,  # a node writing relative paths writes beside its log
        )


#: what a stack run through the G1 bridge needs built
BRIDGE_STACK_PACKAGES = (
    "m3imic_msgs",
    "unitree_hg",
    "m3imic_sim",
    "m3imic_bridge",
    "m3imic_reference",
    "m3imic_controller",
    "m3imic_bringup",
)


def assert_tracked_in_real_time(res: dict, max_mpkpe_mm: float) -> None:
    """The real-time path's checks on a ``StackRun.result()``, direct or through the bridge.

    The policy tracks from the start (within 0.2 s: real time has no first-window hold, so the
    first ticks after the resume may come before the window and command STANDBY), and every
    period it commanded after that was TRACKING. On a loaded machine a real-time loop misses
    periods ("none": no command stamped in it), which lockstep cannot; their share is bounded
    loosely."""
    assert res["nonfinite_commands"] == 0
    assert "TRACKING" in res["policy_states"] and "DAMPING" not in res["policy_states"]
    first = res["first_tracking_frame"]
    assert first is not None and first <= 10, (first, res["untracked_frames"][:10])
    kinds = {kind for f, kind in res["untracked_frames"] if f > first}
    assert kinds <= {"none"}, res["untracked_frames"][:10]
    assert res["tracking_fraction"] > 0.25, res["tracking_fraction"]
    assert res["success"], f"{res['failure_reasons']} at {res['failure_time_s']} s"
    assert res["mpkpe_mm"] < max_mpkpe_mm, f"E_mpkpe {res['mpkpe_mm']:.1f} mm"


#: for a real-time teleop test: six real-time processes share two cores here, and a stall of the
#: robot path (0.3-0.7 s measured, on CI too) ends a run that is otherwise right: the policy
#: latches DAMPING or the sim damps a robot just released. One more run on fresh nodes
#: (pytest-rerunfailures; ``-rR`` names the test it ran again) separates that from a fault in the
#: sequence, which fails both.
RERUN_ON_ROBOT_PATH_STALL = pytest.mark.flaky(
    reruns=1, only_rerun=["AssertionError", "RuntimeError"]
)


def run_teleop(cfg, start_node, context) -> dict:
    """``TeleopRun`` start, live phase and result for ``cfg``; asserts it stood and went
    STANDBY -> TRACKING without DAMPING or a non-finite command."""
    from m3imic_bringup.teleop import TeleopRun

    run = TeleopRun(cfg, start_node, context)
    try:
        run.start(startup_timeout=240.0)
        ok = run.run_live()
        res = run.teleop_result(ok)
    finally:
        run.close()
    assert ok and not res["fell"], res["events"]
    states = res["policy_states"]
    assert states[states.index("STANDBY") :][:2] == ["STANDBY", "TRACKING"], states
    assert "DAMPING" not in states and res["nonfinite_commands"] == 0, states
    return res


def assert_teleop_latency(res: dict, live_mode: str) -> None:
    """The operator-to-robot latency shows on ``/policy/status``, and delay mode adds its preview
    delay (0.36 s) to it."""
    lat, delay = res["reference_latency_mean_s"], res["preview_delay_s"]
    assert lat is not None and 0.0 <= lat < 0.5 + delay, res
    if live_mode == "delay":
        assert abs(delay - 0.36) < 1e-6 and lat >= 0.36, res
    else:
        assert delay == 0.0, res
