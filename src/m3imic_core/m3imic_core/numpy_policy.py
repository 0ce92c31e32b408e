"""The exported policy's arithmetic in NumPy, for the 50 Hz tick.

An artifact of ``m3imic-export`` is a TorchScript ``DeployedPolicy``
(``m3imic_train.models``): three encoders ``enc_robot`` / ``enc_human`` /
``enc_ee`` and the actor ``mlp`` — each a ``Sequential`` of ``Linear`` layers
with ELU between them — and the observation normaliser ``normalizer``
(``(x - _mean) / (_std + eps)``) on ``[latent || proprioception]``.

At batch 1 a TorchScript call spends most of its time in the interpreter and
per-operator dispatch, not in the arithmetic; the same matrix-vector products
in NumPy take about half the time when the tick runs once every 20 ms
(``bench/bench_tick_stages.py``). :class:`NumpyPolicy` reads the weights out of
the module once and runs them in float32. It is a twin, not a replacement:
``PolicyRunner`` uses it only after checking it against the TorchScript module
on random inputs (float32 rounding apart, the same numbers), and falls back to
TorchScript for any artifact whose layout it does not recognise.
"""

from __future__ import annotations

import numpy as np

from . import layout

#: module attribute of each modality's encoder, in ``layout.MODALITIES`` order (the modality index)
ENCODERS = ("enc_robot", "enc_human", "enc_ee")


class LayoutError(ValueError):
    """The module is not a ``DeployedPolicy`` this twin can run (the message says what is missing)."""


def _linear_stack(state: dict[str, np.ndarray], prefix: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """The ``Linear`` layers of ``Sequential`` ``prefix``: (weight (out, in), bias (out,)), in order."""
    idx = sorted({int(k[len(prefix) + 1 :].split(".")[0]) for k in state if k.startswith(prefix + ".")})
    if not idx:
        raise LayoutError(f"no parameters under {prefix!r}")
    layers = []
    for i in idx:
        w, b = state.get(f"{prefix}.{i}.weight"), state.get(f"{prefix}.{i}.bias")
        if w is None or b is None or w.ndim != 2 or b.shape != (w.shape[0],):
            raise LayoutError(f"{prefix}.{i} is not a Linear layer (weight (out, in) and bias (out,))")
        if layers and layers[-1][0].shape[0] != w.shape[1]:
            raise LayoutError(f"{prefix}.{i} takes {w.shape[1]} inputs, the layer before gives {layers[-1][0].shape[0]}")
        layers.append((np.array(w, dtype=np.float32, order="C"), np.array(b, dtype=np.float32)))  # copies: no aliasing
    return layers


def _mlp(layers: list[tuple[np.ndarray, np.ndarray]], x: np.ndarray) -> np.ndarray:
    """Linear, ELU, ..., Linear on a vector."""
    last = len(layers) - 1
    for k, (w, b) in enumerate(layers):
        x = w @ x
        x += b
        if k < last:  # ELU(α = 1): x for x > 0, exp(x) - 1 otherwise
            neg = np.minimum(x, 0.0)
            np.expm1(neg, out=neg)
            x = np.maximum(x, 0.0, out=x)
            x += neg
    return x


class NumpyPolicy:
    """``encode(window, modality)`` / ``act(latent, proprio)`` / ``forward`` of a DeployedPolicy, float32.

    Inputs are (D,) or (1, D) arrays; outputs are (1, D) like the module's, so a latent from
    :meth:`encode` goes back into :meth:`act` unchanged.
    """

    def __init__(self, encoders, actor, mean: np.ndarray, std_eps: np.ndarray):
        self.encoders = encoders
        self.actor = actor
        self.mean = mean
        self.inv_std = (1.0 / std_eps).astype(np.float32)  # a product per tick instead of a quotient
        self._check_sizes()

    @classmethod
    def from_module(cls, module) -> "NumpyPolicy":
        """Read the weights of a (scripted) ``DeployedPolicy``; :class:`LayoutError` if it is not one."""
        state = {k: v.detach().cpu().numpy() for k, v in module.state_dict().items()}
        encoders = [_linear_stack(state, name) for name in ENCODERS]
        actor = _linear_stack(state, "mlp")
        mean, std = state.get("normalizer._mean"), state.get("normalizer._std")
        eps = getattr(getattr(module, "normalizer", None), "eps", None)
        if mean is None or std is None or eps is None:
            raise LayoutError("no observation normaliser (normalizer._mean, normalizer._std, normalizer.eps)")
        mean = np.array(mean.reshape(-1), dtype=np.float32)
        std_eps = (std.reshape(-1).astype(np.float32) + np.float32(eps)).astype(np.float32)
        return cls(encoders, actor, mean, std_eps)

    def _check_sizes(self) -> None:
        for m, enc in zip(layout.MODALITIES, self.encoders):
            if enc[0][0].shape[1] != layout.WINDOW_DIMS[m] or enc[-1][0].shape[0] != layout.LATENT_DIM:
                raise LayoutError(
                    f"encoder of {m!r} maps {enc[0][0].shape[1]} -> {enc[-1][0].shape[0]}, "
                    f"expected {layout.WINDOW_DIMS[m]} -> {layout.LATENT_DIM}"
                )
        n_in = layout.LATENT_DIM + layout.PROPRIOCEPTION_DIM
        if self.actor[0][0].shape[1] != n_in or self.mean.shape != (n_in,):
            raise LayoutError(f"actor takes {self.actor[0][0].shape[1]} inputs, normaliser {self.mean.shape[0]}; expected {n_in}")

    def encode(self, window: np.ndarray, modality: int) -> np.ndarray:
        if not 0 <= modality < len(self.encoders):
            raise ValueError("modality index must be 0 (robot), 1 (human) or 2 (ee)")
        return _mlp(self.encoders[modality], np.asarray(window, dtype=np.float32).reshape(-1))[None]

    def act(self, latent: np.ndarray, proprio: np.ndarray) -> np.ndarray:
        x = np.concatenate((np.asarray(latent, dtype=np.float32).reshape(-1), np.asarray(proprio, dtype=np.float32).reshape(-1)))
        x -= self.mean
        x *= self.inv_std
        return _mlp(self.actor, x)[None]

    def forward(self, window: np.ndarray, proprio: np.ndarray, modality: int) -> np.ndarray:
        return self.act(self.encode(window, modality), proprio)

    __call__ = forward
