"""The exported policy as a torch module, rebuilt from an artifact's weights (batched evaluation).

The same layers as :class:`m3imic_core.numpy_policy.NumpyPolicy` — built by code from the weights
that :func:`m3imic_core.numpy_policy.parse_weights` has checked, never loaded as code — for
``m3imic-eval`` (thousands of environments per call), the parity check and the node's ``torch``
inference backend.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn as nn

from m3imic_core import layout, robot
from m3imic_core.numpy_policy import ENCODERS, parse_weights, prior_frame


def _sequential(layers: list[tuple[np.ndarray, np.ndarray]]) -> nn.Sequential:
    mods: list[nn.Module] = []
    for k, (w, b) in enumerate(layers):
        lin = nn.Linear(w.shape[1], w.shape[0])
        with torch.no_grad():
            lin.weight.copy_(torch.from_numpy(w))
            lin.bias.copy_(torch.from_numpy(b))
        mods.append(lin)
        if k < len(layers) - 1:
            mods.append(nn.ELU())
    return nn.Sequential(*mods)


class TorchPolicy(nn.Module):
    """``encode(window, modality)``, ``act(latent, proprio)``, ``forward = act(encode(...))`` in float32."""

    def __init__(self, encoders, actor, mean: np.ndarray, std_eps: np.ndarray, prior=None):
        super().__init__()
        self.encoders = nn.ModuleList(_sequential(e) for e in encoders)
        self.mlp = _sequential(actor)
        self.prior_decoder = None if prior is None else _sequential(prior[0])
        if prior is not None:
            self.register_buffer("prior_gain", torch.from_numpy(prior[1].copy()))
            self.register_buffer(
                "default_q", torch.as_tensor(robot.DEFAULT_JOINT_POS, dtype=torch.float32)
            )
        self.register_buffer("mean", torch.from_numpy(mean.copy()))
        self.register_buffer("inv_std", torch.from_numpy((1.0 / std_eps).astype(np.float32)))
        self.requires_grad_(False)
        self.eval()

    @classmethod
    def from_weights(
        cls,
        weights: dict[str, np.ndarray],
        normalizer_eps: float,
        proprio_dim: int = layout.PROPRIOCEPTION_DIM,
    ) -> TorchPolicy:
        """Raises :class:`m3imic_core.numpy_policy.LayoutError` if ``weights`` is not a DeployedPolicy's."""
        return cls(*parse_weights(weights, normalizer_eps, proprio_dim))

    def encode(self, window: torch.Tensor, modality: int) -> torch.Tensor:
        if not 0 <= modality < len(ENCODERS):
            raise ValueError("modality index must be 0 (robot), 1 (human) or 2 (ee)")
        return self.encoders[modality](window)

    def act(self, latent: torch.Tensor, proprio: torch.Tensor) -> torch.Tensor:
        a = self.mlp((torch.cat([latent, proprio], dim=-1) - self.mean) * self.inv_std)
        if self.prior_decoder is not None:
            q = prior_frame(self.prior_decoder(latent))
            a = a + self.prior_gain * (q - self.default_q)
        return a

    def forward(self, window: torch.Tensor, proprio: torch.Tensor, modality: int) -> torch.Tensor:
        return self.act(self.encode(window, modality), proprio)
