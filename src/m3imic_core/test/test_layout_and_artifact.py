"""Observation layout sizes, shared observation terms, the policy artifact."""

import numpy as np
import pytest
import torch

from m3imic_core import artifact, layout, observations, robot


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
    p = observations.proprioception(q, q, torch.ones(B, 3), torch.full((B, 29), 2.0), torch.full((B, 29), 3.0), torch.full((B, 29), 4.0))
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


class _Tiny(torch.nn.Module):
    def forward(self, window: torch.Tensor, proprio: torch.Tensor, modality: int) -> torch.Tensor:
        return proprio[:, :29] * 0.0 + float(modality)

    @torch.jit.export
    def encode(self, window: torch.Tensor, modality: int) -> torch.Tensor:
        return window[:, :64]


def test_artifact_roundtrip_and_mismatch(tmp_path):
    p = tmp_path / "policy.pt"
    artifact.save_artifact(p, torch.jit.script(_Tiny()), {"note": "test"})
    mod, meta = artifact.load_artifact(p)
    assert meta["provenance"]["note"] == "test"
    out = mod(torch.zeros(1, 290), torch.zeros(1, 96), 2)
    assert out.shape == (1, 29) and float(out[0, 0]) == 2.0
    # a policy trained for another joint order or gains is refused, naming what differs
    meta["robot"]["joint_names"][0], meta["robot"]["joint_names"][1] = meta["robot"]["joint_names"][1], meta["robot"]["joint_names"][0]
    meta["robot"]["kp"][3] = 1.0
    with pytest.raises(artifact.ArtifactError) as e:
        artifact.validate_metadata(meta, "p.pt")
    msg = str(e.value)
    assert "robot.joint_names[0]" in msg and "robot.kp[3]" in msg
    meta = artifact.expected_metadata() | {"artifact_version": 1}
    meta["layout"]["horizon"] = 5
    with pytest.raises(artifact.ArtifactError, match="layout.horizon"):
        artifact.validate_metadata(meta)


def test_artifact_bad_files(tmp_path):
    with pytest.raises(artifact.ArtifactError, match="no such policy file"):
        artifact.load_artifact(tmp_path / "missing.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"garbage")
    with pytest.raises(artifact.ArtifactError, match="not a TorchScript policy"):
        artifact.load_artifact(bad)
    assert robot.NUM_JOINTS == 29


class _WithAct(_Tiny):
    @torch.jit.export
    def act(self, latent: torch.Tensor, proprio: torch.Tensor) -> torch.Tensor:
        return proprio[:, :29] * 0.0


def test_artifact_interface_is_recorded_from_the_module_and_checked(tmp_path):
    import json

    p, q = tmp_path / "act.pt", tmp_path / "old.pt"
    assert artifact.save_artifact(p, torch.jit.script(_WithAct()), {})["interface"] == {"methods": ["forward", "encode", "act"]}
    artifact.save_artifact(q, torch.jit.script(_Tiny()), {})
    assert artifact.read_metadata(q)["interface"] == {"methods": ["forward", "encode"]}
    mod, meta = artifact.load_artifact(p)
    assert artifact.interface_methods(meta) == ("forward", "encode", "act") and hasattr(mod, "act")
    # an artifact from before the entry existed: forward and encode, still loads
    meta = artifact.read_metadata(q)
    del meta["interface"]
    assert artifact.interface_methods(meta) == artifact.LEGACY_METHODS
    artifact.validate_metadata(meta)
    # metadata claiming act on a module without it is refused, naming the method
    meta["interface"] = {"methods": ["forward", "encode", "act"]}
    torch.jit.save(torch.jit.script(_Tiny()), str(q), _extra_files={artifact.METADATA_FILE: json.dumps(meta)})
    with pytest.raises(artifact.ArtifactError, match=r"interface methods \['act'\]"):
        artifact.load_artifact(q)
    for bad in ({"methods": "act"}, ["act"], {"methods": ["encode", "act"]}):
        meta["interface"] = bad
        with pytest.raises(artifact.ArtifactError, match="interface"):
            artifact.validate_metadata(meta)
    meta["interface"] = {"methods": ["forward", "act", "something_newer"]}  # a newer exporter's addition
    assert "something_newer" in artifact.interface_methods(meta)
