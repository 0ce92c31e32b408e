"""The exported policy as ONNX graphs, for onnxruntime and for deployers in C++.

The network is a few ``Gemm`` + ``Elu`` layers, so the graphs are written directly from the
artifact's weights with ``onnx.helper`` (milliseconds, no tracing, the same numbers by
construction): one graph per encoder (``window (B, D_m) -> latent (B, 64)``) and one for the
actor (``latent (B, 64), proprio (B, 96) -> action (B, 29)``, the normaliser inside). Each file
carries the artifact's metadata as the ``m3imic`` entry of its ``metadata_props`` (JSON), so an
ONNX deployment can run the same checks. ``m3imic-export --onnx PREFIX`` writes
``PREFIX.encoder_robot.onnx``, ``PREFIX.encoder_human.onnx``, ``PREFIX.encoder_ee.onnx`` and
``PREFIX.actor.onnx``; :class:`OnnxPolicy` runs them (the policy node's ``inference_backend:=onnx``).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from m3imic_core import layout, robot
from m3imic_core.artifact import METADATA_KEY, ArtifactError, validate_metadata
from m3imic_core.numpy_policy import ENCODERS, parse_weights, prior_frame

OPSET = 17
GRAPHS = (*(f"encoder_{m}" for m in layout.MODALITIES), "actor")


def _mlp_nodes(layers, x: str, prefix: str, inits: list, nodes: list) -> str:
    """Gemm (+ Elu between) for ``layers``; returns the output's name."""
    for k, (w, b) in enumerate(layers):
        wn, bn, out = f"{prefix}.{k}.weight", f"{prefix}.{k}.bias", f"{prefix}.{k}.out"
        inits += [numpy_helper.from_array(w, wn), numpy_helper.from_array(b, bn)]
        nodes.append(helper.make_node("Gemm", [x, wn, bn], [out], transB=1))
        x = out
        if k < len(layers) - 1:
            nodes.append(helper.make_node("Elu", [x], [f"{out}.elu"], alpha=1.0))
            x = f"{out}.elu"
    return x


def _model(
    name: str, inputs, output: tuple[str, int], nodes, inits, metadata: dict
) -> onnx.ModelProto:
    vi = [helper.make_tensor_value_info(n, TensorProto.FLOAT, ["batch", d]) for n, d in inputs]
    out = helper.make_tensor_value_info(output[0], TensorProto.FLOAT, ["batch", output[1]])
    graph = helper.make_graph(nodes, name, vi, [out], initializer=inits)
    model = helper.make_model(
        graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="m3imic"
    )
    model.ir_version = 8  # readable by onnxruntime >= 1.14 and the C++ runtimes deployers use
    helper.set_model_props(model, {METADATA_KEY: json.dumps(metadata)})
    onnx.checker.check_model(model)
    return model


def _prior_nodes(prior, action: str, inits: list, nodes: list) -> str:
    """``action + gain * (q_next - default pose)``, ``q_next`` the decoded window's frames mixed
    by one constant matrix (numpy_policy.prior_frame); returns the sum's name."""
    decoder, gain = prior
    d = _mlp_nodes(decoder, "latent", "prior.decoder", inits, nodes)
    pick = prior_frame(np.eye(layout.WINDOW_DIMS["robot"], dtype=np.float32)).astype(np.float32)
    inits += [
        numpy_helper.from_array(pick, "prior.pick"),
        numpy_helper.from_array(robot.DEFAULT_JOINT_POS.astype(np.float32), "prior.default_q"),
        numpy_helper.from_array(gain, "prior.gain"),
    ]
    nodes += [
        helper.make_node("MatMul", [d, "prior.pick"], ["prior.q"]),
        helper.make_node("Sub", ["prior.q", "prior.default_q"], ["prior.dq"]),
        helper.make_node("Mul", ["prior.dq", "prior.gain"], ["prior.out"]),
        helper.make_node("Add", [action, "prior.out"], ["action.with_prior"]),
    ]
    return "action.with_prior"


def build_models(
    weights: dict[str, np.ndarray], normalizer_eps: float, metadata: dict
) -> dict[str, onnx.ModelProto]:
    """The four graphs of a DeployedPolicy state dict (see the module docstring), by name."""
    proprio_dim = layout.proprioception_dim_of(metadata)
    encoders, actor, mean, std_eps, prior = parse_weights(weights, normalizer_eps, proprio_dim)
    models = {}
    for m, enc in zip(layout.MODALITIES, encoders):
        nodes, inits = [], []
        x = _mlp_nodes(enc, "window", "enc", inits, nodes)
        nodes.append(helper.make_node("Identity", [x], ["latent"]))
        models[f"encoder_{m}"] = _model(
            f"encoder_{m}",
            [("window", layout.WINDOW_DIMS[m])],
            ("latent", layout.LATENT_DIM),
            nodes,
            inits,
            metadata,
        )
    nodes = [
        helper.make_node("Concat", ["latent", "proprio"], ["x"], axis=-1),
        helper.make_node("Sub", ["x", "mean"], ["xc"]),
        helper.make_node("Mul", ["xc", "inv_std"], ["xn"]),
    ]
    inits = [
        numpy_helper.from_array(mean, "mean"),
        numpy_helper.from_array((1.0 / std_eps).astype(np.float32), "inv_std"),
    ]
    x = _mlp_nodes(actor, "xn", "mlp", inits, nodes)
    if prior is not None:
        x = _prior_nodes(prior, x, inits, nodes)
    nodes.append(helper.make_node("Identity", [x], ["action"]))
    models["actor"] = _model(
        "actor",
        [("latent", layout.LATENT_DIM), ("proprio", proprio_dim)],
        ("action", robot.NUM_JOINTS),
        nodes,
        inits,
        metadata,
    )
    return models


def onnx_paths(prefix: str | os.PathLike) -> dict[str, Path]:
    return {g: Path(f"{prefix}.{g}.onnx") for g in GRAPHS}


def write_onnx(
    prefix: str | os.PathLike, weights: dict[str, np.ndarray], normalizer_eps: float, metadata: dict
) -> dict[str, Path]:
    """Write the four graphs next to ``prefix``, each atomically; returns their paths."""
    models = build_models(weights, normalizer_eps, metadata)
    paths = onnx_paths(prefix)
    for g, model in models.items():
        tmp = paths[g].with_suffix(".onnx.tmp")
        tmp.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_bytes(model.SerializeToString())
        os.replace(tmp, paths[g])
    return paths


class OnnxPolicy:
    """``encode`` / ``act`` / ``forward`` of the graphs in onnxruntime (numpy in, (1, D) numpy out)."""

    def __init__(self, models: dict[str, bytes]):
        import onnxruntime as ort

        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1  # batch 1 at 50 Hz: one thread is the steadiest
        opts.inter_op_num_threads = 1
        self._enc = [
            ort.InferenceSession(models[f"encoder_{m}"], opts, providers=["CPUExecutionProvider"])
            for m in layout.MODALITIES
        ]
        self._actor = ort.InferenceSession(
            models["actor"], opts, providers=["CPUExecutionProvider"]
        )

    @classmethod
    def from_weights(
        cls, weights: dict[str, np.ndarray], normalizer_eps: float, metadata: dict | None = None
    ):
        return cls(
            {
                g: m.SerializeToString()
                for g, m in build_models(weights, normalizer_eps, metadata or {}).items()
            }
        )

    @classmethod
    def load(cls, prefix: str | os.PathLike) -> tuple[OnnxPolicy, dict]:
        """Read the four files of ``prefix`` (protobuf: data only), validate the metadata they carry."""
        blobs, metas = {}, []
        for g, p in onnx_paths(prefix).items():
            if not p.is_file():
                raise ArtifactError(
                    f"{p}: no such ONNX file (m3imic-export --onnx {prefix} writes it)"
                )
            model = onnx.load_model_from_string(p.read_bytes())
            props = {e.key: e.value for e in model.metadata_props}
            if METADATA_KEY not in props:
                raise ArtifactError(f"{p}: has no {METADATA_KEY!r} metadata")
            metas.append(json.loads(props[METADATA_KEY]))
            blobs[g] = p.read_bytes()
        if any(m != metas[0] for m in metas):
            raise ArtifactError(
                f"{prefix}: the four ONNX files carry different metadata (files of two exports?)"
            )
        validate_metadata(metas[0], str(prefix))
        return cls(blobs), metas[0]

    def encode(self, window: np.ndarray, modality: int) -> np.ndarray:
        if not 0 <= modality < len(ENCODERS):
            raise ValueError("modality index must be 0 (robot), 1 (human) or 2 (ee)")
        w = np.asarray(window, dtype=np.float32).reshape(1, -1)
        return self._enc[modality].run(None, {"window": w})[0]

    def act(self, latent: np.ndarray, proprio: np.ndarray) -> np.ndarray:
        z = np.asarray(latent, dtype=np.float32).reshape(1, -1)
        p = np.asarray(proprio, dtype=np.float32).reshape(1, -1)
        return self._actor.run(None, {"latent": z, "proprio": p})[0]

    def forward(self, window: np.ndarray, proprio: np.ndarray, modality: int) -> np.ndarray:
        return self.act(self.encode(window, modality), proprio)

    __call__ = forward
