"""Property-based fuzzing of the file loaders: a broken or hostile file gets the loader's own error
naming the file, never another exception, and loading never runs code from it."""

from __future__ import annotations

import io
import json
import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from m3imic_core import artifact, motion

FUZZ = settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
FIELDS = (
    "fps",
    "joint_pos",
    "joint_vel",
    "body_pos_w",
    "body_quat_w",
    "root_pos",
    "root_quat",
    "format",
    "joint_names",
    "body_lin_vel_w",
    "body_ang_vel_w",
)


def _load(loader, path, content, error) -> None:
    """Write ``content`` to ``path`` and load it: fine, or ``error`` naming the file, nothing else."""
    if isinstance(content, str):
        path.write_text(content)
    else:
        path.write_bytes(content)
    try:
        loader(path)
    except error as e:
        assert str(path) in str(e), e


@st.composite
def npz_bytes(draw):
    """An npz with some of the motion fields, of random shapes, dtypes and values."""
    arrays = {}
    for name in draw(st.lists(st.sampled_from(FIELDS), unique=True, max_size=len(FIELDS))):
        shape = tuple(draw(st.lists(st.integers(0, 30), min_size=0, max_size=3)))
        kind = draw(st.sampled_from(["f", "i", "U", "nan"]))
        size = int(np.prod(shape)) if shape else 1
        if kind == "U":
            arrays[name] = np.array(["x"] * size).reshape(shape)
        elif kind == "i":
            arrays[name] = np.arange(size).reshape(shape)
        else:
            rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
            a = rng.normal(0.0, draw(st.sampled_from([0.1, 1.0, 1e3, 1e30])), size)
            if kind == "nan" and a.size:
                a[0] = np.nan
            arrays[name] = a.reshape(shape)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


@FUZZ
@given(content=st.one_of(st.binary(max_size=400), npz_bytes()))
def test_motion_npz_loader(tmp_path, content):
    _load(motion.load_clip, tmp_path / "clip.npz", content, motion.MotionFormatError)


@FUZZ
@given(
    text=st.one_of(
        st.text(max_size=300),
        st.lists(
            st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=40),
            max_size=6,
        ),
    )
)
def test_motion_csv_loader(tmp_path, text):
    if not isinstance(text, str):
        text = "\n".join(",".join(repr(v) for v in row) for row in text)
    _load(motion.load_clip, tmp_path / "clip.csv", text, motion.MotionFormatError)


@st.composite
def safetensors_like(draw):
    """A header of random JSON (sometimes with our metadata key), a random length field, random body."""
    header = draw(
        st.one_of(
            st.dictionaries(
                st.text(max_size=8), st.one_of(st.integers(), st.text(max_size=8)), max_size=4
            ),
            st.just(
                {"__metadata__": {artifact.METADATA_KEY: json.dumps(artifact.expected_metadata())}}
            ),
            st.just({"__metadata__": {artifact.METADATA_KEY: "{not json"}}),
            st.just(
                {
                    "__metadata__": {
                        artifact.METADATA_KEY: json.dumps(
                            {
                                "artifact_version": 2,
                                **artifact.expected_metadata(),
                                "interface": {"methods": ["forward", "encode", "act"]},
                                "network": {"normalizer_eps": 0.01},
                            }
                        )
                    },
                    "mlp.0.weight": {"dtype": "F32", "shape": [2, 2], "data_offsets": [0, 99]},
                }
            ),
        )
    )
    raw = json.dumps(header).encode()
    n = draw(st.one_of(st.just(len(raw)), st.integers(0, 2**64 - 1)))
    return struct.pack("<Q", n) + raw + draw(st.binary(max_size=64))


@FUZZ
@given(content=st.one_of(st.binary(max_size=300), safetensors_like()))
def test_policy_artifact_loader(tmp_path, content):
    _load(artifact.load_artifact, tmp_path / "policy.safetensors", content, artifact.ArtifactError)


@pytest.mark.parametrize(
    "fields, words",
    [
        ({"joint_pos": np.array("x")}, "field 'joint_pos' must hold numbers, holds <U1"),
        ({"body_quat_w": np.array(["x"] * 4)}, "field 'body_quat_w' must hold numbers"),
        ({"joint_pos": np.array(0.1)}, "joint_pos () must be (T, joints)"),
        ({"fps": np.array([50.0, 60.0])}, "field 'fps' must hold one number, has 2"),
    ],
)
def test_an_npz_field_of_the_wrong_kind_is_refused_naming_it(tmp_path, fields, words):
    """Found by the fuzzer: a string or 0-d field raised NumPy's own ValueError / IndexError."""
    arrays = {
        "fps": np.array(50.0),
        "joint_pos": np.zeros((3, 29)),
        "body_pos_w": np.zeros((3, 2, 3)),
        "body_quat_w": np.tile([1.0, 0.0, 0.0, 0.0], (3, 2, 1)),
    } | fields
    path = tmp_path / "clip.npz"
    np.savez(path, **arrays)
    with pytest.raises(motion.MotionFormatError) as e:
        motion.load_clip(path)
    assert str(path) in str(e.value) and words in str(e.value)
