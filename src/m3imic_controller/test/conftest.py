"""Fixtures for m3imic_controller tests.

Unit tests need no ROS graph. Process tests start the installed executables
with the workspace fixtures of the repository's conftest.py (start_node,
ros_graph: a ROS_DOMAIN_ID of their own, localhost-only discovery, `ros2 run`
paths; helpers in <repo>/tests/rosutil.py).
"""

import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]

try:  # the training package, to compare observations with (source tree if not installed)
    import m3imic_train  # noqa: F401
except ImportError:
    if (REPO / "src" / "m3imic_train" / "m3imic_train").is_dir():
        sys.path.append(str(REPO / "src" / "m3imic_train"))


@pytest.fixture(scope="session")
def artifact_path(tmp_path_factory) -> Path:
    """A random-weights policy with the real interface (tests of the node, not of a policy)."""
    from m3imic_controller.testing import make_test_artifact

    return make_test_artifact(
        tmp_path_factory.mktemp("policy") / "policy.safetensors", seed=0, action_gain=0.1
    )


@pytest.fixture(scope="session")
def switch_artifact_path(tmp_path_factory) -> Path:
    """Modalities differ by a large constant action: a modality snap would jump the command."""
    from m3imic_controller.testing import make_test_artifact

    return make_test_artifact(
        tmp_path_factory.mktemp("policy_sw") / "policy.safetensors",
        seed=1,
        action_gain=0.05,
        modality_offset=1.0,
    )


@pytest.fixture(scope="session")
def runner(artifact_path):
    from m3imic_controller.policy_runner import PolicyRunner

    return PolicyRunner.load(artifact_path)


@pytest.fixture(scope="session")
def safety_monitor():
    from m3imic_controller.safety import SafetyMonitor

    return SafetyMonitor()
