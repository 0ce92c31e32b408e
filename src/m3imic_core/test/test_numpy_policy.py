"""The NumPy and torch twins of the exported policy: the same numbers, and clear refusals."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from m3imic_core import artifact, layout, robot
from m3imic_core.numpy_policy import LayoutError, NumpyPolicy
from m3imic_core.torch_policy import TorchPolicy


def _shipped():
    path = artifact.default_artifact_path()
    if not path.is_file():
        pytest.skip(f"no shipped policy at {path}")
    return artifact.load_weights(path)


def test_twins_of_the_shipped_policy_agree():
    weights, meta = _shipped()
    eps = meta["network"]["normalizer_eps"]
    net, twin = TorchPolicy.from_weights(weights, eps), NumpyPolicy.from_weights(weights, eps)
    gen = torch.Generator().manual_seed(0)
    for i, m in enumerate(layout.MODALITIES):
        w = torch.randn(1, layout.WINDOW_DIMS[m], generator=gen)
        p = torch.randn(1, layout.PROPRIOCEPTION_DIM, generator=gen)
        with torch.no_grad():
            expected_z, expected = net.encode(w, i).numpy(), net(w, p, i).numpy()
        z = twin.encode(w.numpy(), i)
        assert z.shape == expected_z.shape == (1, layout.LATENT_DIM)
        np.testing.assert_allclose(z, expected_z, atol=1e-5, rtol=1e-5)
        np.testing.assert_allclose(twin.act(z, p.numpy()), expected, atol=1e-5, rtol=1e-5)
        np.testing.assert_allclose(
            twin(w.numpy()[0], p.numpy()[0], i), expected, atol=1e-5, rtol=1e-5
        )  # 1-D inputs
    for bad in (twin, net):
        with pytest.raises(ValueError, match="modality index"):
            bad.encode(
                np.zeros(layout.WINDOW_DIMS["robot"], np.float32)
                if bad is twin
                else torch.zeros(1, 290),
                3,
            )


def _named(robot_in=layout.WINDOW_DIMS["robot"], normalizer=True, extra=False) -> dict:
    """Just the tensors of a DeployedPolicy, with one size or part changed by the test."""
    z, h = layout.LATENT_DIM, 8
    w = {}
    for m in layout.MODALITIES:
        d = robot_in if m == "robot" else layout.WINDOW_DIMS[m]
        w |= {
            f"enc_{m}.0.weight": np.zeros((h, d)),
            f"enc_{m}.0.bias": np.zeros(h),
            f"enc_{m}.2.weight": np.zeros((z, h)),
            f"enc_{m}.2.bias": np.zeros(z),
        }
    n = z + layout.PROPRIOCEPTION_DIM
    w |= {
        "mlp.0.weight": np.zeros((h, n)),
        "mlp.0.bias": np.zeros(h),
        "mlp.2.weight": np.zeros((29, h)),
        "mlp.2.bias": np.zeros(29),
    }
    if normalizer:
        w |= {"normalizer._mean": np.zeros(n), "normalizer._std": np.ones(n)}
    if extra:
        w["decoder.0.weight"] = np.zeros((2, 2))
    return w


def test_layouts_it_cannot_run_are_refused_by_name():
    NumpyPolicy.from_weights(_named(), 0.01)  # the layout itself is fine
    with pytest.raises(LayoutError, match="encoder of 'robot' maps 100 -> 64, expected 290 -> 64"):
        NumpyPolicy.from_weights(_named(robot_in=100), 0.01)
    with pytest.raises(LayoutError, match="no observation normaliser"):
        TorchPolicy.from_weights(_named(normalizer=False), 0.01)
    with pytest.raises(LayoutError, match="unexpected tensors"):
        NumpyPolicy.from_weights(_named(extra=True), 0.01)
    with pytest.raises(LayoutError, match="no parameters under 'enc_robot'"):
        NumpyPolicy.from_weights({"mlp.0.weight": np.zeros((3, 3))}, 0.01)


def _with_prior(gain_shape=(29,), decoder_out=layout.WINDOW_DIMS["robot"]) -> dict:
    """``_named()`` plus an action prior: a decoder whose window is its bias alone (zero weights),
    so the decoded reference is known, and a gain on three joints."""
    w = _named()
    rng = np.random.default_rng(0)
    window = rng.uniform(-1.0, 1.0, decoder_out).astype(np.float32)
    w |= {
        "prior.decoder.0.weight": np.zeros((8, layout.LATENT_DIM)),
        "prior.decoder.0.bias": np.zeros(8),
        "prior.decoder.2.weight": np.zeros((decoder_out, 8)),
        "prior.decoder.2.bias": window,
        "prior.gain": np.zeros(gain_shape, np.float32),
    }
    if gain_shape == (29,):
        w["prior.gain"][[12, 15, 22]] = 1.0 / robot.ACTION_SCALE[[12, 15, 22]]
    return w


def test_an_action_prior_holds_the_decoded_reference_on_its_joints_in_every_twin():
    w = _with_prior()
    net, twin = TorchPolicy.from_weights(w, 0.01), NumpyPolicy.from_weights(w, 0.01)
    onnx_policy = pytest.importorskip("m3imic_core.onnx_policy")
    graphs = onnx_policy.OnnxPolicy.from_weights(w, 0.01)
    window = w["prior.decoder.2.bias"].reshape(layout.HORIZON, robot.NUM_JOINTS)
    c0, c1 = layout.PRIOR_FRAME_WEIGHTS
    q_next = c0 * window[0] + c1 * window[1]  # one frame ahead of the window's first
    z = np.random.default_rng(1).standard_normal((1, layout.LATENT_DIM)).astype(np.float32)
    p = np.zeros((1, layout.PROPRIOCEPTION_DIM), np.float32)
    a = twin.act(z, p)
    # the actor MLP gives 0 here: the target is the decoded reference on the three joints only
    target = robot.DEFAULT_JOINT_POS + robot.ACTION_SCALE * a[0]
    np.testing.assert_allclose(target[[12, 15, 22]], q_next[[12, 15, 22]], atol=1e-5)
    others = np.setdiff1d(np.arange(29), [12, 15, 22])
    np.testing.assert_allclose(target[others], robot.DEFAULT_JOINT_POS[others], atol=1e-6)
    with torch.no_grad():
        np.testing.assert_allclose(net.act(torch.from_numpy(z), torch.from_numpy(p)), a, atol=1e-5)
    np.testing.assert_allclose(graphs.act(z, p), a, atol=1e-5)


def test_a_prior_it_cannot_run_is_refused_by_name():
    with pytest.raises(LayoutError, match="prior.gain must be 29 finite numbers"):
        NumpyPolicy.from_weights(_with_prior(gain_shape=(28,)), 0.01)
    with pytest.raises(LayoutError, match="prior.decoder maps 64 -> 100, expected 64 -> 290"):
        TorchPolicy.from_weights(_with_prior(decoder_out=100), 0.01)
    w = _with_prior()
    w["prior.gain"][0] = np.nan
    with pytest.raises(LayoutError, match="prior.gain"):
        NumpyPolicy.from_weights(w, 0.01)
    del w["prior.gain"]
    with pytest.raises(LayoutError, match="prior.gain"):
        NumpyPolicy.from_weights(w, 0.01)
