"""The exported policy's arithmetic in NumPy, for the 50 Hz tick.

An artifact (:mod:`m3imic_core.artifact`) holds a ``DeployedPolicy``'s
weights (``m3imic_train.models``): three encoders ``enc_robot`` /
``enc_human`` / ``enc_ee`` and the actor ``mlp`` — each a ``Sequential`` of
``Linear`` layers with ELU between them — and the observation normaliser
``normalizer`` (``(x - _mean) / (_std + eps)``) on ``[latent ||
proprioception]``. A policy trained with an action prior (``action_prior`` in
its training config) also holds ``prior.decoder`` (the robot decoder) and
``prior.gain`` (29,): its action is the actor's plus ``gain * (q_next -
default pose)``, ``q_next`` the decoded reference one frame ahead
(:func:`prior_frame`). :func:`parse_weights` checks that layout and is shared
by this twin, the batched torch one (:mod:`m3imic_core.torch_policy`) and the
ONNX graphs (:mod:`m3imic_core.onnx_policy`).

At batch 1 the same matrix-vector products in NumPy take about half the time
of a torch call (interpreter and per-operator dispatch,
``bench/bench_tick_stages.py``), so the node runs this; ``PolicyRunner``
checks it against the torch twin on random inputs at load.
"""

from __future__ import annotations

import numpy as np

from . import layout, robot

#: module attribute of each modality's encoder, in ``layout.MODALITIES`` order (the modality index)
ENCODERS = ("enc_robot", "enc_human", "enc_ee")


class LayoutError(ValueError):
    """The module is not a ``DeployedPolicy`` this twin can run (the message says what is missing)."""


def _linear_stack(state: dict[str, np.ndarray], prefix: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """The ``Linear`` layers of ``Sequential`` ``prefix``: (weight (out, in), bias (out,)), in order."""
    idx = sorted(
        {int(k[len(prefix) + 1 :].split(".")[0]) for k in state if k.startswith(prefix + ".")}
    )
    if not idx:
        raise LayoutError(f"no parameters under {prefix!r}")
    layers = []
    for i in idx:
        w, b = state.get(f"{prefix}.{i}.weight"), state.get(f"{prefix}.{i}.bias")
        if w is None or b is None or w.ndim != 2 or b.shape != (w.shape[0],):
            raise LayoutError(
                f"{prefix}.{i} is not a Linear layer (weight (out, in) and bias (out,))"
            )
        if layers and layers[-1][0].shape[0] != w.shape[1]:
            raise LayoutError(
                f"{prefix}.{i} takes {w.shape[1]} inputs, the layer before gives {layers[-1][0].shape[0]}"
            )
        layers.append(
            (np.array(w, dtype=np.float32, order="C"), np.array(b, dtype=np.float32))
        )  # copies: no aliasing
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


def prior_frame(decoded: np.ndarray) -> np.ndarray:
    """(..., 29) the reference one frame ahead, from (..., 290) decoded robot windows
    (``layout.PRIOR_FRAME_WEIGHTS`` of the first two frames)."""
    n = robot.NUM_JOINTS
    c0, c1 = layout.PRIOR_FRAME_WEIGHTS
    return c0 * decoded[..., :n] + c1 * decoded[..., n : 2 * n]


def _parse_prior(weights: dict[str, np.ndarray]):
    """``(decoder layers, gain)`` of an artifact with an action prior, None without one."""
    if not any(k.startswith("prior.") for k in weights):
        return None
    decoder = _linear_stack(weights, "prior.decoder")
    if (
        decoder[0][0].shape[1] != layout.LATENT_DIM
        or decoder[-1][0].shape[0] != layout.WINDOW_DIMS["robot"]
    ):
        raise LayoutError(
            f"prior.decoder maps {decoder[0][0].shape[1]} -> {decoder[-1][0].shape[0]}, expected "
            f"{layout.LATENT_DIM} -> {layout.WINDOW_DIMS['robot']}"
        )
    gain = weights.get("prior.gain")
    if gain is None or np.shape(gain) != (robot.NUM_JOINTS,) or not np.isfinite(gain).all():
        raise LayoutError(f"prior.gain must be {robot.NUM_JOINTS} finite numbers")
    return decoder, np.array(gain, dtype=np.float32)


def parse_weights(
    weights: dict[str, np.ndarray],
    normalizer_eps: float,
    proprio_dim: int = layout.PROPRIOCEPTION_DIM,
):
    """``(encoders, actor, mean, std + eps, prior)`` of a ``DeployedPolicy`` state dict, float32
    copies, checked against the observation layout (``proprio_dim``: the artifact's,
    :func:`layout.proprioception_dim`); ``prior``: ``(decoder, gain)`` or None. :class:`LayoutError`
    names the first thing that does not fit."""
    known = (*(e + "." for e in ENCODERS), "mlp.", "normalizer.", "prior.decoder.", "prior.gain")
    unknown = sorted(k for k in weights if not k.startswith(known))
    if unknown:
        raise LayoutError(
            f"unexpected tensors {unknown[:3]} (a DeployedPolicy has encoders, mlp, normalizer "
            "and, with an action prior, prior.decoder and prior.gain)"
        )
    encoders = [_linear_stack(weights, name) for name in ENCODERS]
    actor = _linear_stack(weights, "mlp")
    mean, std = weights.get("normalizer._mean"), weights.get("normalizer._std")
    if mean is None or std is None:
        raise LayoutError("no observation normaliser (normalizer._mean, normalizer._std)")
    mean = np.array(np.reshape(mean, -1), dtype=np.float32)
    std_eps = (np.reshape(std, -1).astype(np.float32) + np.float32(normalizer_eps)).astype(
        np.float32
    )
    if mean.shape != std_eps.shape or not (std_eps > 0).all():
        raise LayoutError(
            "normalizer._std (+ eps) must be positive and as long as normalizer._mean"
        )
    _check_sizes(encoders, actor, mean, proprio_dim)
    return encoders, actor, mean, std_eps, _parse_prior(weights)


def _check_sizes(encoders, actor, mean, proprio_dim: int) -> None:
    for m, enc in zip(layout.MODALITIES, encoders):
        if enc[0][0].shape[1] != layout.WINDOW_DIMS[m] or enc[-1][0].shape[0] != layout.LATENT_DIM:
            raise LayoutError(
                f"encoder of {m!r} maps {enc[0][0].shape[1]} -> {enc[-1][0].shape[0]}, "
                f"expected {layout.WINDOW_DIMS[m]} -> {layout.LATENT_DIM}"
            )
    n_in = layout.LATENT_DIM + proprio_dim
    if actor[-1][0].shape[0] != robot.NUM_JOINTS:
        raise LayoutError(
            f"actor gives {actor[-1][0].shape[0]} actions, expected {robot.NUM_JOINTS}"
        )
    if actor[0][0].shape[1] != n_in or mean.shape != (n_in,):
        raise LayoutError(
            f"actor takes {actor[0][0].shape[1]} inputs, normaliser {mean.shape[0]}; expected {n_in}"
        )


class NumpyPolicy:
    """``encode(window, modality)`` / ``act(latent, proprio)`` / ``forward`` of a DeployedPolicy, float32.

    Inputs are (D,) or (1, D) arrays; outputs are (1, D) like the module's, so a latent from
    :meth:`encode` goes back into :meth:`act` unchanged.
    """

    def __init__(self, encoders, actor, mean: np.ndarray, std_eps: np.ndarray, prior=None):
        """The layers :func:`parse_weights` returns (it checks them; :meth:`from_weights` is the way in)."""
        self.encoders = encoders
        self.actor = actor
        self.prior = prior
        self.default_q = robot.DEFAULT_JOINT_POS.astype(np.float32)
        self.mean = mean
        self.inv_std = (1.0 / std_eps).astype(
            np.float32
        )  # a product per tick instead of a quotient
        self.proprio_dim = int(mean.shape[0]) - layout.LATENT_DIM

    @classmethod
    def from_weights(
        cls,
        weights: dict[str, np.ndarray],
        normalizer_eps: float,
        proprio_dim: int = layout.PROPRIOCEPTION_DIM,
    ) -> NumpyPolicy:
        """The twin of a ``DeployedPolicy`` state dict; :class:`LayoutError` if it is not one."""
        return cls(*parse_weights(weights, normalizer_eps, proprio_dim))

    def encode(self, window: np.ndarray, modality: int) -> np.ndarray:
        if not 0 <= modality < len(self.encoders):
            raise ValueError("modality index must be 0 (robot), 1 (human) or 2 (ee)")
        return _mlp(self.encoders[modality], np.asarray(window, dtype=np.float32).reshape(-1))[None]

    def act(self, latent: np.ndarray, proprio: np.ndarray) -> np.ndarray:
        x = np.concatenate(
            (
                np.asarray(latent, dtype=np.float32).reshape(-1),
                np.asarray(proprio, dtype=np.float32).reshape(-1),
            )
        )
        z = x[: layout.LATENT_DIM].copy()
        x -= self.mean
        x *= self.inv_std
        a = _mlp(self.actor, x)
        if self.prior is not None:
            decoder, gain = self.prior
            a += gain * (prior_frame(_mlp(decoder, z)) - self.default_q)
        return a[None]

    def forward(self, window: np.ndarray, proprio: np.ndarray, modality: int) -> np.ndarray:
        return self.act(self.encode(window, modality), proprio)

    __call__ = forward
