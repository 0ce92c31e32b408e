"""Artifact loading and validation, command composition, soft-limit clamp, NaN guard."""

import json

import numpy as np
import pytest
import torch
from threadpoolctl import threadpool_info

from m3imic_controller import policy_runner
from m3imic_controller.policy_runner import PolicyOutputError, PolicyRunner
from m3imic_core import artifact, layout, robot
from m3imic_core.pd import validate_command


def test_artifact_has_the_real_interface(runner):
    for m in layout.MODALITIES:
        a = runner.infer(torch.zeros(1, layout.WINDOW_DIMS[m]), torch.zeros(1, 96), m)
        assert a.shape == (29,) and np.all(np.isfinite(a))
    assert runner.metadata["provenance"]["trained"] is False
    np.testing.assert_array_equal(runner.kp, robot.KP)


def _rewrite_metadata(src, dst, edit):
    """A copy of artifact ``src`` with its metadata changed by ``edit(meta)`` (the weights as they are)."""
    from safetensors.numpy import load_file, save_file

    meta = artifact.read_metadata(src)
    edit(meta)
    save_file(load_file(str(src)), str(dst), metadata={artifact.METADATA_KEY: json.dumps(meta)})
    return dst


def test_mismatching_metadata_is_refused_naming_what_differs(tmp_path, artifact_path):
    def edit(meta):
        meta["robot"]["joint_names"][0], meta["robot"]["joint_names"][1] = (
            meta["robot"]["joint_names"][1],
            meta["robot"]["joint_names"][0],
        )
        meta["robot"]["kd"][5] *= 2.0
        meta["robot"]["control_dt"] = 0.01

    bad = _rewrite_metadata(artifact_path, tmp_path / "bad.safetensors", edit)
    with pytest.raises(artifact.ArtifactError) as e:
        PolicyRunner.load(bad)
    msg = str(e.value)
    for field in ("robot.joint_names[0]", "robot.kd[5]", "robot.control_dt"):
        assert field in msg
    bad = _rewrite_metadata(
        artifact_path,
        tmp_path / "eps.safetensors",
        lambda m: m["network"].update(normalizer_eps="x"),
    )
    with pytest.raises(artifact.ArtifactError, match="network.normalizer_eps"):
        PolicyRunner.load(bad)


def test_sha256_pin_is_checked_before_anything_else(artifact_path):
    digest = artifact.sha256(artifact_path)
    assert PolicyRunner.load(artifact_path, sha256=digest).backend == "numpy"
    with pytest.raises(artifact.ArtifactError, match="is not the pinned"):
        PolicyRunner.load(artifact_path, sha256="ab" * 32)


def test_missing_default_artifact_says_how_to_pass_one(monkeypatch, tmp_path):
    monkeypatch.setattr(
        artifact, "default_artifact_path", lambda: tmp_path / "policies" / "default.safetensors"
    )
    with pytest.raises(artifact.ArtifactError) as e:
        policy_runner.resolve_policy_path("")
    assert "no default policy artifact" in str(e.value) and "policy:=" in str(e.value)
    assert policy_runner.resolve_policy_path("/x/p.pt").name == "p.pt"


def test_commands_are_clamped_to_soft_limits_and_never_nan(runner):
    big = np.full(29, 1e6)
    for a in (big, -big, np.zeros(29)):
        cmd = runner.action_command(a)
        validate_command(cmd)
        assert np.all(cmd.position >= robot.SOFT_JOINT_LIMITS[:, 0]) and np.all(
            cmd.position <= robot.SOFT_JOINT_LIMITS[:, 1]
        )
        np.testing.assert_array_equal(cmd.kp, robot.KP)
    np.testing.assert_allclose(
        runner.action_command(np.zeros(29)).position, robot.DEFAULT_JOINT_POS
    )
    # the action clip applies before the clamp, exactly as training maps actions to targets
    a = np.linspace(-12, 12, 29)
    np.testing.assert_allclose(
        runner.action_command(a).position,
        np.clip(robot.action_to_joint_target(a), *robot.SOFT_JOINT_LIMITS.T),
    )
    # anything non-finite is replaced by the damping command
    cmd = runner.action_command(np.zeros(29))
    cmd.position[3] = np.nan
    safe, why = runner.safe(cmd)
    assert "not finite" in why and not safe.kp.any() and np.all(np.isfinite(safe.position))
    # a position target beyond the soft limits (built by hand, not by action_command) is refused too
    cmd = runner.action_command(np.zeros(29))
    cmd.position[0] = robot.JOINT_LIMITS[0, 1]
    safe, why = runner.safe(cmd)
    assert "soft joint limits" in why and not safe.kp.any()
    cmd = runner.action_command(np.zeros(29))
    with pytest.raises(
        ValueError
    ):  # the gains are the runner's, shared by every command: read-only
        cmd.kp[2] = -1.0
    cmd.kp = cmd.kp.copy()  # a command with gains of its own gets the full check
    cmd.kp[2] = -1.0
    assert "kp" in runner.safe(cmd)[1]
    cmd = runner.action_command(np.zeros(29))
    cmd.velocity = np.full(29, np.inf)
    assert "velocity" in runner.safe(cmd)[1]


def test_action_command_is_training_target_map_bit_for_bit(runner):
    """The in-place target computation equals clamp(default + scale * clip(a)) exactly, NaN included."""
    rng = np.random.default_rng(3)
    for a in (rng.standard_normal((200, 29)) * 20).tolist() + [[np.nan] * 29]:
        a = np.asarray(a)
        expected = np.minimum(
            np.maximum(
                runner.default + runner.scale * np.clip(a, -runner.clip, runner.clip), runner.q_min
            ),
            runner.q_max,
        )
        np.testing.assert_array_equal(runner.action_command(a).position, expected)
    a = np.ones(29)
    runner.action_command(a)
    np.testing.assert_array_equal(a, np.ones(29))  # the action itself is not written into


def test_encode_then_act_equals_forward_for_every_modality(artifact_path, switch_artifact_path):
    """The per-tick path (encode once, act per tick) gives forward's numbers bit for bit."""
    gen = torch.Generator().manual_seed(3)
    for path in (artifact_path, switch_artifact_path):
        assert artifact.read_metadata(path)["interface"]["methods"] == ["forward", "encode", "act"]
        for backend in ("numpy", "torch", "onnx"):
            r = PolicyRunner.load(path, backend=backend)
            assert r.use_act and r.backend == backend
            for m in layout.MODALITIES:
                w = torch.randn(1, layout.WINDOW_DIMS[m], generator=gen)
                p = torch.randn(1, layout.PROPRIOCEPTION_DIM, generator=gen)
                z = r.encode(w, m)
                assert z.shape == (1, layout.LATENT_DIM)
                a = r.act(z, p)
                assert a.shape == (29,) and np.array_equal(a, r.infer(w, p, m))
    # the switch artifact's modalities still differ by its offset through act()
    r = PolicyRunner.load(switch_artifact_path)
    w, p = torch.zeros(1, layout.WINDOW_DIMS["robot"]), torch.zeros(1, 96)
    z_robot = r.encode(w, "robot")
    assert (
        float(
            np.abs(
                r.act(z_robot, p) - r.infer(torch.zeros(1, layout.WINDOW_DIMS["human"]), p, "human")
            ).min()
        )
        > 0.5
    )


def test_forward_path_gives_the_same_numbers(runner):
    fwd = PolicyRunner.load(runner.source, use_act=False)
    assert not fwd.use_act
    for m in layout.MODALITIES:
        w, p = torch.randn(1, layout.WINDOW_DIMS[m]), torch.randn(1, 96)
        assert np.array_equal(fwd.infer(w, p, m), runner.act(runner.encode(w, m), p))


def test_format_1_artifact_is_refused_with_the_conversion_command(tmp_path):
    old = tmp_path / "old.pt"
    torch.jit.save(torch.jit.script(torch.nn.Linear(2, 2)), str(old))
    with pytest.raises(artifact.ArtifactError, match="format 1.*m3imic-export --from-torchscript"):
        PolicyRunner.load(old)


def test_non_finite_policy_output_raises(runner):
    r = PolicyRunner(PolicyRunner.load(runner.source, backend="torch").net, runner.metadata)
    with torch.no_grad():
        r.net.mlp[-1].bias[4] = float("nan")
    with pytest.raises(PolicyOutputError, match="non-finite"):
        r.infer(torch.zeros(1, 290), torch.zeros(1, 96), "robot")


def test_the_training_export_loads_and_runs(tmp_path):
    """What m3imic-export writes (an untrained actor here) is what the node runs."""
    export = pytest.importorskip(
        "m3imic_train.export", reason="training package (rsl_rl, tensordict) not importable"
    )
    from m3imic_train.config import NETWORK_SIZES
    from m3imic_train.models import M3imicActor

    sizes = NETWORK_SIZES["default"]
    actor = M3imicActor(
        export.dummy_observations(),
        {"actor": ["proprio"]},
        "actor",
        layout.FRAME_DIMS["robot"],
        hidden_dims=sizes["policy"],
        ae_hidden=sizes["encoder"],
        activation="elu",
        obs_normalization=True,
        distribution_cfg={"class_name": "GaussianDistribution", "init_std": 1.0, "std_type": "log"},
    ).eval()
    from m3imic_train.models import DeployedPolicy

    p = tmp_path / "exported.safetensors"
    artifact.save_artifact(
        p,
        export.deployed_weights(DeployedPolicy(actor)),
        {"note": "untrained export"},
        float(actor.obs_normalizer.eps),
    )
    assert artifact.read_metadata(p)["interface"]["methods"] == ["forward", "encode", "act"]
    r = PolicyRunner.load(p)
    assert r.use_act
    for m in layout.MODALITIES:
        w, pr = torch.randn(1, layout.WINDOW_DIMS[m]), torch.randn(1, 96)
        a = r.infer(w, pr, m)
        assert np.array_equal(r.act(r.encode(w, m), pr), a)
        with torch.no_grad():
            expected = DeployedPolicy(actor)(w, pr, layout.MODALITIES.index(m))
        np.testing.assert_allclose(a, expected.numpy().reshape(-1), rtol=1e-5, atol=1e-6)


def _shipped_path():
    path = artifact.default_artifact_path()
    if not path.is_file():
        pytest.skip(f"no shipped policy at {path}")
    return path


def test_shipped_policy_runs_in_the_numpy_twin_with_torchs_commands():
    path = _shipped_path()
    fast, ref = PolicyRunner.load(path), PolicyRunner.load(path, backend="torch")
    assert (fast.backend, fast.backend_note) == ("numpy", "")
    # one BLAS thread, like torch's one intra-op thread (num_threads=1, the node's torch_threads default)
    assert all(p["num_threads"] == 1 for p in threadpool_info() if p["user_api"] == "blas"), (
        threadpool_info()
    )
    assert torch.get_num_threads() == 1
    assert ref.backend == "torch" and ref.twin is None and "torch requested" in ref.backend_note
    gen = torch.Generator().manual_seed(3)
    for m in layout.MODALITIES:
        for _ in range(5):
            w = torch.randn(1, layout.WINDOW_DIMS[m], generator=gen)
            p = torch.randn(1, layout.PROPRIOCEPTION_DIM, generator=gen)
            a_fast, a_ref = fast.act(fast.encode(w, m), p), ref.act(ref.encode(w, m), p)
            assert isinstance(fast.encode(w, m), np.ndarray) and isinstance(
                ref.encode(w, m), torch.Tensor
            )
            np.testing.assert_allclose(a_fast, a_ref, atol=1e-5)
            np.testing.assert_allclose(fast.infer(w, p, m), ref.infer(w, p, m), atol=1e-5)
            # what reaches the robot: the targets, within a few microradians
            np.testing.assert_allclose(
                fast.action_command(a_fast).position, ref.action_command(a_ref).position, atol=1e-5
            )


def test_twin_falls_back_to_torch_when_its_numbers_differ(artifact_path, monkeypatch):
    with pytest.raises(ValueError, match="backend 'tflite': one of numpy, torch, onnx"):
        PolicyRunner.load(artifact_path, backend="tflite")
    real = policy_runner.NumpyPolicy.from_weights

    def off_by_a_bit(
        weights, eps, proprio_dim
    ):  # a twin whose arithmetic is not the network's (e.g. another activation)
        twin = real(weights, eps, proprio_dim)
        twin.actor[-1][1][:] += 1e-3
        return twin

    monkeypatch.setattr(policy_runner.NumpyPolicy, "from_weights", staticmethod(off_by_a_bit))
    r = PolicyRunner.load(artifact_path)
    assert r.backend == "torch" and r.twin is None
    assert "differs from torch by 0.001" in r.backend_note, r.backend_note


def test_targets_are_clamped_to_the_range_the_artifact_was_trained_with(tmp_path):
    from m3imic_controller.testing import make_test_artifact

    far = np.full(robot.NUM_JOINTS, 1e3)  # every target past its limit
    for limits in ("soft", "hard", "effort"):
        r = PolicyRunner.load(
            make_test_artifact(tmp_path / f"{limits}.safetensors", target_limits=limits)
        )
        assert r.target_limits == limits
        np.testing.assert_array_equal(
            r.position_command(far).position, robot.TARGET_LIMITS[limits][:, 1]
        )
        np.testing.assert_array_equal(
            r.target_from_action(-far),
            np.maximum(
                robot.DEFAULT_JOINT_POS - robot.ACTION_SCALE * robot.ACTION_CLIP,
                robot.TARGET_LIMITS[limits][:, 0],
            ),
        )
