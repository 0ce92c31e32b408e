"""run_node: a refused configuration exits 2 with its reason; SIGINT/SIGTERM close the node, exit 0."""

import signal
import subprocess
import sys
import textwrap
import time

import pytest
import rosutil

pytest.importorskip("rclpy", reason="ROS 2 not sourced (source scripts/env.sh)")

SCRIPT = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    from rclpy.node import Node
    from m3imic_ros.node_main import run_node

    class Refused(ValueError):
        pass

    class Probe(Node):
        def __init__(self):
            super().__init__("probe")
            if self.declare_parameter("refuse", False).value:
                raise Refused("refuse is set")
            self.create_timer(0.05, lambda: print("spinning", flush=True))

        def close(self):
            Path(sys.argv[1]).write_text("closed")

    sys.exit(run_node(Probe, "probe", refused=(Refused,), args=sys.argv))
    """
)


def start(tmp_path, domain: int, *params):
    args = ["--ros-args", *(a for p in params for a in ("-p", p))] if params else []
    return subprocess.Popen(
        [sys.executable, "-c", SCRIPT, str(tmp_path / "closed"), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=rosutil.isolated_env(domain),  # a domain of its own, localhost only
    )


@pytest.mark.parametrize(
    "param, reason", [("refuse:=true", "refuse is set"), ("no_such:=1", "no_such")]
)
def test_a_refused_configuration_exits_2_with_the_reason(tmp_path, ros_domain, param, reason):
    proc = start(tmp_path, ros_domain, param)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 2, out
    assert "refusing to start" in out and reason in out, out
    assert "spinning" not in out


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_stop_signal_closes_the_node_and_exits_0(tmp_path, ros_domain, sig):
    proc = start(tmp_path, ros_domain)
    assert proc.stdout.readline().strip() == "spinning"
    proc.send_signal(sig)
    t0 = time.monotonic()
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, out
    assert time.monotonic() - t0 < 5.0
    assert (tmp_path / "closed").read_text() == "closed"


def test_make_executor_defaults_to_the_events_executor_and_names_a_bad_kind(ros_domain):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from m3imic_ros.node_main import make_executor

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        events = make_executor(context=ctx)
        assert type(events).__name__ == "EventsExecutor"
        assert isinstance(make_executor("single_threaded", context=ctx), SingleThreadedExecutor)
        with pytest.raises(ValueError, match="executor 'multi'"):
            make_executor("multi", context=ctx)
    finally:
        rclpy.shutdown(context=ctx)
