"""The NumPy twin of the exported policy: the shipped artifact's numbers, and clear refusals."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from m3imic_core import artifact, layout
from m3imic_core.numpy_policy import LayoutError, NumpyPolicy


def _shipped():
    path = artifact.default_artifact_path()
    if not path.is_file():
        pytest.skip(f"no shipped policy at {path}")
    return artifact.load_artifact(path)[0]


def test_twin_of_the_shipped_policy_gives_its_actions():
    module = _shipped()
    twin = NumpyPolicy.from_module(module)
    gen = torch.Generator().manual_seed(0)
    for i, m in enumerate(layout.MODALITIES):
        w = torch.randn(1, layout.WINDOW_DIMS[m], generator=gen)
        p = torch.randn(1, layout.PROPRIOCEPTION_DIM, generator=gen)
        with torch.no_grad():
            expected_z, expected = module.encode(w, i).numpy(), module(w, p, i).numpy()
        z = twin.encode(w.numpy(), i)
        assert z.shape == expected_z.shape == (1, layout.LATENT_DIM)
        np.testing.assert_allclose(z, expected_z, atol=1e-5, rtol=1e-5)
        np.testing.assert_allclose(twin.act(z, p.numpy()), expected, atol=1e-5, rtol=1e-5)
        np.testing.assert_allclose(twin(w.numpy()[0], p.numpy()[0], i), expected, atol=1e-5, rtol=1e-5)  # 1-D inputs
    with pytest.raises(ValueError, match="modality index"):
        twin.encode(np.zeros(layout.WINDOW_DIMS["robot"], np.float32), 3)


class _Named(nn.Module):
    """Just the parameters of a DeployedPolicy, with one size or part changed by the test."""

    def __init__(self, robot_in=layout.WINDOW_DIMS["robot"], normalizer=True):
        super().__init__()
        z, h = layout.LATENT_DIM, 8
        for m in layout.MODALITIES:
            d = robot_in if m == "robot" else layout.WINDOW_DIMS[m]
            setattr(self, f"enc_{m}", nn.Sequential(nn.Linear(d, h), nn.ELU(), nn.Linear(h, z)))
        self.mlp = nn.Sequential(nn.Linear(z + layout.PROPRIOCEPTION_DIM, h), nn.ELU(), nn.Linear(h, 29))
        if normalizer:
            self.normalizer = nn.Module()
            self.normalizer.register_buffer("_mean", torch.zeros(1, z + layout.PROPRIOCEPTION_DIM))
            self.normalizer.register_buffer("_std", torch.ones(1, z + layout.PROPRIOCEPTION_DIM))
            self.normalizer.eps = 1e-2


def test_layouts_it_cannot_run_are_refused_by_name():
    NumpyPolicy.from_module(_Named())  # the layout itself is fine
    with pytest.raises(LayoutError, match="encoder of 'robot' maps 100 -> 64, expected 290 -> 64"):
        NumpyPolicy.from_module(_Named(robot_in=100))
    with pytest.raises(LayoutError, match="no observation normaliser"):
        NumpyPolicy.from_module(_Named(normalizer=False))
    with pytest.raises(LayoutError, match="no parameters under 'enc_robot'"):
        NumpyPolicy.from_module(nn.Linear(3, 3))
