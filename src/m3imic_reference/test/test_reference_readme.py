"""The README's hand-typed reference messages: valid for their types, decoded, accepted by the policy."""

import re
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip(
    "m3imic_msgs.msg", reason="m3imic_msgs not built/sourced (source scripts/env.sh)"
)
yaml = pytest.importorskip("yaml")

from m3imic_core import layout, robot  # noqa: E402
from m3imic_ros.message_fields import message_type, set_message_fields  # noqa: E402
from m3imic_ros.references import decode_reference  # noqa: E402

README = Path(__file__).resolve().parents[1] / "README.md"
PUB = re.compile(r'ros2 topic pub [^"\n]*?(/\S+) (\w+/msg/\w+) "(\{.*?\})"', re.S)
MODALITY = {"/reference/robot": "robot", "/reference/human": "human", "/reference/ee": "ee"}


def readme_examples():
    return [(t, ty, yaml.safe_load(body)) for t, ty, body in PUB.findall(README.read_text())]


def test_readme_has_a_single_frame_example_per_reference_topic():
    ex = readme_examples()
    topics = {t for t, _, v in ex if len(v.get("frames", [])) == 1}
    assert set(MODALITY) <= topics
    assert "/mocap/poses" in {t for t, _, _ in ex}


@pytest.mark.parametrize("index", range(len(readme_examples())))
def test_readme_example_is_a_valid_message_and_decodes(index):
    topic, type_name, values = readme_examples()[index]
    msg = message_type(type_name)()
    set_message_fields(msg, values)
    assert msg.header.stamp.sec > 0, (
        "examples must be stamped (`stamp: now`): the policy drops unstamped references"
    )
    if topic not in MODALITY:
        return
    w = decode_reference(MODALITY[topic], msg)  # a hand-typed frame is padded to the horizon
    assert w.num_frames == 1 and w.root_quat.shape == (layout.HORIZON, 4)
    if topic == "/reference/robot":
        np.testing.assert_allclose(w.joint_pos[0], robot.DEFAULT_JOINT_POS, atol=1e-9)
    assert_policy_accepts(MODALITY[topic], msg, now=time.time())


def assert_policy_accepts(modality: str, msg, now: float) -> None:
    """The policy node's own acceptance takes the message (where m3imic_controller is installed)."""
    try:
        from m3imic_controller.reference_inputs import parse_reference
    except ImportError:
        return
    w = parse_reference(modality, msg, now)
    assert w.modality == modality
