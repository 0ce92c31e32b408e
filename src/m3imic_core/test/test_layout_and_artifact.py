"""Observation layout sizes, shared observation terms, the policy artifact."""

import hashlib
import math
import pathlib
import pickle

import numpy as np
import pytest
import torch

from m3imic_core import artifact, layout, observations
from m3imic_core.numpy_policy import LayoutError


def test_layout_dimensions_match_method():
    assert layout.WINDOW_OFFSETS == (0, 2, 4, 6, 8, 10, 12, 14, 16, 18)
    assert layout.WINDOW_DIMS == {"robot": 290, "human": 1260, "ee": 450}
    assert layout.PROPRIOCEPTION_DIM == 96
    assert layout.PRIVILEGED_DIM == 231
    assert layout.ACTOR_OBS_DIM == 2096
    assert len(layout.SMPLX_BODY_JOINTS) == 21 and layout.SMPLX_BODY_JOINTS[-1] == "right_wrist"


def test_window_indices_clamp_at_clip_end():
    idx = observations.window_frame_indices(torch.tensor([0, 95]), 100)
    assert idx[0].tolist() == list(range(0, 20, 2))
    assert idx[1].tolist() == [95, 97, 99, 99, 99, 99, 99, 99, 99, 99]


def test_proprioception_layout():
    B = 3
    q = torch.tensor([[1.0, 0, 0, 0]]).repeat(B, 1)
    p = observations.proprioception(
        q,
        q,
        torch.ones(B, 3),
        torch.full((B, 29), 2.0),
        torch.full((B, 29), 3.0),
        torch.full((B, 29), 4.0),
    )
    assert p.shape == (B, 96)
    s = layout.term_slices(layout.PROPRIOCEPTION_TERMS)
    assert p[0, s["anchor_orientation_error_6d"]].tolist() == [1, 0, 0, 0, 1, 0]
    assert torch.all(p[:, s["joint_velocity"]] == 3.0) and torch.all(p[:, s["last_action"]] == 4.0)
    assert observations.proprioception_noise_scale().shape == (96,)


def test_ee_window_layout():
    pos = torch.arange(10 * 5 * 3, dtype=torch.float32).reshape(1, 10, 5, 3)
    quat = torch.tensor([1.0, 0, 0, 0]).expand(1, 10, 5, 4)
    w = observations.ee_window(pos, quat)
    assert w.shape == (1, 450)
    assert w[0, :15].tolist() == list(range(15))  # 15 positions first
    assert w[0, 15:21].tolist() == [1, 0, 0, 0, 1, 0]  # then 6D rotations


def test_to_root_frame_inverts_root_pose():
    rq = torch.tensor([[np.cos(0.3), 0, 0, np.sin(0.3)]], dtype=torch.float64)
    rp = torch.tensor([[1.0, 2.0, 0.7]], dtype=torch.float64)
    bp = rp[:, None] + torch.tensor([[[0.0, 0.0, 0.3]]], dtype=torch.float64)
    pos, quat = observations.to_root_frame(bp, rq[:, None], rp, rq)
    np.testing.assert_allclose(pos.numpy(), [[[0, 0, 0.3]]], atol=1e-12)
    np.testing.assert_allclose(quat.numpy(), [[[1, 0, 0, 0]]], atol=1e-12)


def _weights(
    hidden: int = 8,
    robot_in: int = layout.WINDOW_DIMS["robot"],
    seed: int = 0,
    proprio_dim: int = layout.PROPRIOCEPTION_DIM,
) -> dict:
    """A small DeployedPolicy state dict (the layout, not the size, is under test)."""
    g = np.random.default_rng(seed)
    z, n_in = layout.LATENT_DIM, layout.LATENT_DIM + proprio_dim
    w = {}
    for m in layout.MODALITIES:
        d = robot_in if m == "robot" else layout.WINDOW_DIMS[m]
        for k, (a, b) in enumerate([(d, hidden), (hidden, z)]):
            w[f"enc_{m}.{2 * k}.weight"] = g.normal(0, 0.1, (b, a)).astype(np.float32)
            w[f"enc_{m}.{2 * k}.bias"] = g.normal(0, 0.1, b).astype(np.float32)
    for k, (a, b) in enumerate([(n_in, hidden), (hidden, 29)]):
        w[f"mlp.{2 * k}.weight"] = g.normal(0, 0.1, (b, a)).astype(np.float32)
        w[f"mlp.{2 * k}.bias"] = g.normal(0, 0.1, b).astype(np.float32)
    w["normalizer._mean"] = g.normal(0, 1, n_in).astype(np.float32)
    w["normalizer._std"] = g.uniform(0.5, 2, n_in).astype(np.float32)
    return w


def test_artifact_roundtrip_and_mismatch(tmp_path):
    p = tmp_path / "policy.safetensors"
    weights = _weights()
    meta = artifact.save_artifact(p, weights, {"note": "test"}, normalizer_eps=0.01)
    assert meta["interface"] == {"methods": ["forward", "encode", "act"]}
    net, meta = artifact.load_artifact(p)
    assert meta["provenance"]["note"] == "test" and artifact.read_metadata(p) == meta
    # the rebuilt network computes normalise([z || p]) -> MLP, z from the modality's encoder
    w, pr = torch.randn(2, 450), torch.randn(2, 96)
    z = torch.nn.functional.elu(
        w @ torch.from_numpy(weights["enc_ee.0.weight"]).T
        + torch.from_numpy(weights["enc_ee.0.bias"])
    )
    z = z @ torch.from_numpy(weights["enc_ee.2.weight"]).T + torch.from_numpy(
        weights["enc_ee.2.bias"]
    )
    x = (torch.cat([z, pr], -1) - torch.from_numpy(weights["normalizer._mean"])) / (
        torch.from_numpy(weights["normalizer._std"]) + 0.01
    )
    a = torch.nn.functional.elu(
        x @ torch.from_numpy(weights["mlp.0.weight"]).T + torch.from_numpy(weights["mlp.0.bias"])
    )
    a = a @ torch.from_numpy(weights["mlp.2.weight"]).T + torch.from_numpy(weights["mlp.2.bias"])
    torch.testing.assert_close(net(w, pr, 2), a, atol=1e-5, rtol=1e-5)
    np_net, _ = artifact.load_artifact(p, backend="numpy")
    np.testing.assert_allclose(
        np_net.forward(w[0].numpy(), pr[0].numpy(), 2), a[:1].numpy(), atol=1e-5, rtol=1e-5
    )
    # a policy trained for another joint order or gains is refused, naming what differs
    meta["robot"]["joint_names"][0], meta["robot"]["joint_names"][1] = (
        meta["robot"]["joint_names"][1],
        meta["robot"]["joint_names"][0],
    )
    meta["robot"]["kp"][3] = 1.0
    with pytest.raises(artifact.ArtifactError) as e:
        artifact.validate_metadata(meta, "p.safetensors")
    msg = str(e.value)
    assert "robot.joint_names[0]" in msg and "robot.kp[3]" in msg
    meta = artifact.expected_metadata() | {
        "artifact_version": artifact.ARTIFACT_VERSION,
        "interface": {"methods": list(artifact.KNOWN_METHODS)},
    }
    meta["layout"]["horizon"] = 5
    with pytest.raises(artifact.ArtifactError, match="layout.horizon"):
        artifact.validate_metadata(meta)


def test_a_wrong_network_is_refused_at_export_and_at_load(tmp_path):
    with pytest.raises(LayoutError, match="encoder of 'robot' maps 100 -> 64"):
        artifact.save_artifact(tmp_path / "x.safetensors", _weights(robot_in=100), {}, 0.01)
    assert not list(tmp_path.iterdir())  # nothing half-written
    # a file written by hand with a wrong network: the metadata is fine, the layout is named
    from safetensors.numpy import save_file

    good = tmp_path / "good.safetensors"
    artifact.save_artifact(good, _weights(), {}, 0.01)
    text = artifact._header(good)["__metadata__"][artifact.METADATA_KEY]
    bad = tmp_path / "bad.safetensors"
    save_file(_weights(robot_in=100), str(bad), metadata={artifact.METADATA_KEY: text})
    with pytest.raises(
        artifact.ArtifactError, match="bad.safetensors: encoder of 'robot' maps 100"
    ):
        artifact.load_artifact(bad)
    nan = _weights()
    nan["mlp.0.bias"][3] = np.nan
    save_file(nan, str(bad), metadata={artifact.METADATA_KEY: text})
    with pytest.raises(artifact.ArtifactError, match="mlp.0.bias is not finite"):
        artifact.load_artifact(bad)


def test_artifact_bad_files(tmp_path):
    with pytest.raises(artifact.ArtifactError, match="no such policy file"):
        artifact.load_artifact(tmp_path / "missing.safetensors")
    bad = tmp_path / "bad.safetensors"
    for content, match in [
        (b"garbage", "too short"),
        (b"\xff" * 16, "header length"),
        ((5).to_bytes(8, "little") + b"{oops", "header is not JSON"),
        ((2).to_bytes(8, "little") + b"{}", "has no 'm3imic' metadata"),
    ]:
        bad.write_bytes(content)
        with pytest.raises(artifact.ArtifactError, match=match):
            artifact.load_artifact(bad)


class _Marker:
    """Unpickling this creates ``path``: the witness that a loader ran code from a file."""

    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (pathlib.Path.touch, (pathlib.Path(self.path),))


def test_format_1_and_pickle_files_are_refused_and_run_nothing(tmp_path):
    marker = tmp_path / "ran"
    evil = tmp_path / "evil.pt"
    torch.save(
        {"payload": _Marker(marker)}, evil
    )  # a torch zip archive, as TorchScript artifacts are
    for loader in (artifact.read_metadata, artifact.load_artifact, artifact.load_weights):
        with pytest.raises(
            artifact.ArtifactError, match="format 1.*m3imic-export --from-torchscript"
        ):
            loader(evil)
    assert not marker.exists()
    # the same check from the unpickler's side: a plain pickle is not JSON either
    raw = tmp_path / "evil.pkl"
    raw.write_bytes(pickle.dumps(_Marker(marker)))
    with pytest.raises(artifact.ArtifactError):
        artifact.load_artifact(raw)
    assert not marker.exists()


def test_sha256_pin(tmp_path):
    p = tmp_path / "policy.safetensors"
    artifact.save_artifact(p, _weights(), {}, 0.01)
    digest = hashlib.sha256(p.read_bytes()).hexdigest()
    assert artifact.sha256(p) == digest
    artifact.load_artifact(p, sha256_pin=digest.upper())  # hex case does not matter
    with pytest.raises(artifact.ArtifactError, match="is not the pinned"):
        artifact.load_artifact(p, sha256_pin="0" * 64)


def test_artifact_interface_is_checked():
    meta = {"interface": {"methods": ["forward", "encode", "act"]}}
    assert artifact.interface_methods(meta) == ("forward", "encode", "act")
    for bad in (None, {"methods": "act"}, ["act"], {"methods": ["forward", "encode"]}):
        with pytest.raises(artifact.ArtifactError, match="interface"):
            artifact.interface_methods({"interface": bad})
    meta["interface"]["methods"].append("something_newer")  # a newer exporter's addition
    assert "something_newer" in artifact.interface_methods(meta)


def test_target_limits_are_recorded_and_checked(tmp_path):
    p = tmp_path / "hard.safetensors"
    meta = artifact.save_artifact(p, _weights(), {}, 0.01, target_limits="hard")
    assert (
        artifact.target_limits(meta) == "hard" == artifact.target_limits(artifact.read_metadata(p))
    )
    assert artifact.target_limits({}) == "soft"  # artifacts from before the choice
    with pytest.raises(artifact.ArtifactError, match="target_limits 'loose'"):
        artifact.target_limits({"commands": {"target_limits": "loose"}})
    with pytest.raises(ValueError, match="target_limits 'loose'"):
        artifact.save_artifact(
            tmp_path / "x.safetensors", _weights(), {}, 0.01, target_limits="loose"
        )
    assert not (tmp_path / "x.safetensors").exists()


def test_the_root_motion_layout_is_declared_and_refused_where_it_does_not_fit(tmp_path):
    assert layout.proprioception_dim(True) == 96 + 40
    assert [n for n, _ in layout.proprioception_terms(True)][-1] == "reference_root_motion"
    # the method's layout reads as it always did: no new key, so older artifacts still validate
    assert "reference_root_motion" not in layout.layout_metadata()
    p = tmp_path / "rm.safetensors"
    meta = artifact.save_artifact(
        p, _weights(proprio_dim=136), {}, 0.01, reference_root_motion=True
    )
    assert layout.reference_root_motion_of(meta)
    net, meta = artifact.load_artifact(p, backend="numpy")
    assert net.proprio_dim == 136
    out = net.act(np.zeros(layout.LATENT_DIM), np.zeros(136))
    assert out.shape == (1, 29) and np.isfinite(out).all()
    # weights of the method's size under the root-motion flag (or the reverse) do not build
    with pytest.raises(LayoutError, match="expected 200"):
        artifact.save_artifact(
            tmp_path / "x.safetensors", _weights(), {}, 0.01, reference_root_motion=True
        )
    with pytest.raises(LayoutError, match="expected 160"):
        artifact.save_artifact(tmp_path / "y.safetensors", _weights(proprio_dim=136), {}, 0.01)
    # an artifact that says root motion but lists the method's terms is refused, naming the field
    meta["layout"]["proprioception_terms"] = meta["layout"]["proprioception_terms"][:-1]
    with pytest.raises(artifact.ArtifactError, match="proprioception_terms"):
        artifact.validate_metadata(meta, "rm")


def test_the_anchor_error_option_follows_the_root_motion_and_is_declared(tmp_path):
    terms = [n for n, _ in layout.proprioception_terms(True, True)]
    assert terms[-2:] == ["reference_root_motion", "anchor_position_error"]
    assert (
        layout.proprioception_dim(True, True) == 139
        and layout.proprioception_dim(False, True) == 99
    )
    assert "anchor_position_error" not in layout.layout_metadata(True)
    meta = artifact.save_artifact(
        tmp_path / "ae.safetensors",
        _weights(proprio_dim=139),
        {},
        0.01,
        reference_root_motion=True,
        anchor_position_error=True,
    )
    assert layout.anchor_position_error_of(meta) and layout.proprioception_dim_of(meta) == 139
    assert artifact.fact_differences(meta) == []
    net, _ = artifact.load_artifact(tmp_path / "ae.safetensors", backend="numpy")
    assert net.proprio_dim == 139
    # the flag without its term in the list (or the list without the flag) is a mismatch
    meta["layout"].pop("anchor_position_error")
    assert any("proprioception_terms" in d for d in artifact.fact_differences(meta))


def test_the_anchor_position_error_is_the_reference_pelvis_in_the_robot_pelvis_frame():
    yaw90 = torch.tensor([[math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]])  # wxyz
    robot_pos = torch.tensor([[1.0, 2.0, 0.8]])
    ref_pos = torch.tensor([[1.0, 3.0, 0.8]])  # 1 m along world +y: ahead of a robot facing +y
    err = observations.anchor_position_error(robot_pos, yaw90, ref_pos)
    torch.testing.assert_close(err, torch.tensor([[1.0, 0.0, 0.0]]), atol=1e-6, rtol=0)


def test_root_motion_is_the_velocity_in_the_pelvis_frame_and_the_yaw_rate():
    # a reference facing +y (yaw 90 deg) walking along +y at 1 m/s while turning at 0.5 rad/s
    q = torch.tensor([[[np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)]]], dtype=torch.float64)
    v = torch.tensor([[[0.0, 1.0, 0.0]]], dtype=torch.float64)
    w = torch.tensor([[[0.1, 0.2, 0.5]]], dtype=torch.float64)
    got = observations.root_motion_window(q, v, w)
    np.testing.assert_allclose(got.numpy(), [[1.0, 0.0, 0.0, 0.5]], atol=1e-12)
    # the node's NumPy twin gives the same numbers on a whole random window
    g = torch.Generator().manual_seed(0)
    q = torch.nn.functional.normalize(
        torch.randn(1, 10, 4, generator=g, dtype=torch.float64), dim=-1
    )
    v, w = (torch.randn(1, 10, 3, generator=g, dtype=torch.float64) for _ in range(2))
    np.testing.assert_allclose(
        observations.root_motion_window_numpy(q[0].numpy(), v[0].numpy(), w[0].numpy()),
        observations.root_motion_window(q, v, w)[0].numpy(),
        atol=1e-12,
    )
