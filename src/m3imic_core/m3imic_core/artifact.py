"""The exported policy artifact: network weights and metadata, data only.

A policy file (``*.safetensors``, written by ``m3imic-export``) is a
`safetensors <https://github.com/huggingface/safetensors>`_ container: an
8-byte header length, a JSON header, raw little-endian tensors. Loading one
parses JSON and copies numbers; nothing in the file is ever executed (format
1 was a TorchScript archive, whose loading runs code the file carries). The
tensors are a ``DeployedPolicy``'s (``m3imic_train.models``): the three
encoders ``enc_robot`` / ``enc_human`` / ``enc_ee`` and the actor ``mlp``,
each ``<name>.<i>.weight`` / ``<name>.<i>.bias`` of ``Linear`` layers with
ELU between them, and the normaliser ``normalizer._mean`` / ``_std``. The
network is rebuilt from code (:mod:`m3imic_core.numpy_policy`,
:mod:`m3imic_core.torch_policy`).

The header's ``__metadata__["m3imic"]`` holds, as JSON, the robot facts
(:func:`m3imic_core.robot.robot_facts`), the observation layout
(:func:`m3imic_core.layout.layout_metadata`), the ``interface``
(``{"methods": ["forward", "encode", "act"]}``), the ``network``
(``normalizer_eps``) and training provenance. :func:`load_artifact` checks an
optional SHA-256 pin of the file, then validates the metadata against this
code's facts — refusing a mismatch and naming every field that differs —
before it reads a single weight.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import struct
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from m3imic_core import layout, robot

#: key of the safetensors header's ``__metadata__`` entry that holds this stack's metadata (JSON)
METADATA_KEY = "m3imic"
ARTIFACT_VERSION = 2
#: a header larger than this is not one of ours (ours: ~6 kB); refused before it is read
MAX_HEADER_BYTES = 1 << 24
#: how to turn a format-1 (TorchScript) artifact into this format; it runs the old file's code, so trusted files only
CONVERT_COMMAND = "m3imic-export --from-torchscript OLD.pt -o NEW.safetensors"
#: the methods every artifact's network has (recorded in its metadata as ``interface.methods``)
KNOWN_METHODS = ("forward", "encode", "act")


class ArtifactError(RuntimeError):
    """The policy file cannot be used; the message says why."""


def expected_metadata(
    reference_root_motion: bool = False, anchor_position_error: bool = False
) -> dict[str, Any]:
    """What a compatible artifact must declare (robot facts + layout, of the method's observations
    or with the options beyond it)."""
    return {
        "robot": robot.robot_facts(),
        "layout": layout.layout_metadata(reference_root_motion, anchor_position_error),
    }


def _diff(expected: Any, actual: Any, path: str, out: list[str], rtol: float = 1e-4) -> None:
    if isinstance(expected, dict):
        if not isinstance(actual, dict):
            out.append(f"{path}: expected a mapping, artifact has {type(actual).__name__}")
            return
        for k, v in expected.items():
            if k not in actual:
                out.append(f"{path}.{k}: missing in the artifact")
            else:
                _diff(v, actual[k], f"{path}.{k}", out, rtol)
        return
    if isinstance(expected, (list, tuple)):
        if not isinstance(actual, (list, tuple)) or len(actual) != len(expected):
            n = len(actual) if isinstance(actual, (list, tuple)) else "no"
            out.append(f"{path}: expected {len(expected)} entries, artifact has {n}")
            return
        for i, (e, a) in enumerate(zip(expected, actual)):
            _diff(e, a, f"{path}[{i}]", out, rtol)
        return
    if isinstance(expected, float) or isinstance(actual, float):
        try:
            if math.isclose(float(expected), float(actual), rel_tol=rtol, abs_tol=1e-9):
                return
        except (TypeError, ValueError):
            pass
    elif expected == actual:
        return
    out.append(f"{path}: this stack has {expected!r}, the artifact has {actual!r}")


def fact_differences(meta: dict[str, Any]) -> list[str]:
    """One line per robot fact or layout entry in which ``meta`` differs from this stack (any format)."""
    problems: list[str] = []
    options = layout.reference_root_motion_of(meta), layout.anchor_position_error_of(meta)
    for key, exp in expected_metadata(*options).items():
        _diff(exp, meta.get(key), key, problems)
    return problems


def validate_metadata(meta: dict[str, Any], source: str = "policy") -> None:
    """Raise :class:`ArtifactError` listing every field that differs from this stack."""
    if meta.get("artifact_version") != ARTIFACT_VERSION:
        raise ArtifactError(
            f"{source}: artifact_version {meta.get('artifact_version')!r}, "
            f"this stack reads version {ARTIFACT_VERSION}"
        )
    problems = fact_differences(meta)
    for check in (interface_methods, target_limits):
        try:
            check(meta)
        except ArtifactError as e:
            problems.append(str(e))
    if problems:
        shown = "\n  ".join(problems[:20])
        more = f"\n  ... and {len(problems) - 20} more" if len(problems) > 20 else ""
        raise ArtifactError(f"{source}: metadata does not match this robot/stack:\n  {shown}{more}")


def target_limits(meta: dict[str, Any]) -> str:
    """Name of the range (``robot.TARGET_LIMITS``) the policy's targets were clamped to in training.

    Artifacts written before the choice existed were all trained with the soft limits.
    """
    commands = meta.get("commands") or {}
    name = commands.get("target_limits", "soft") if isinstance(commands, dict) else None
    if name not in robot.TARGET_LIMITS:
        raise ArtifactError(
            f"commands.target_limits {name!r}: this stack knows {sorted(robot.TARGET_LIMITS)}"
        )
    return name


def interface_methods(meta: dict[str, Any]) -> tuple[str, ...]:
    """The methods the artifact declares (``interface.methods``); :class:`ArtifactError` for a missing or
    malformed entry or one that lacks a method this stack calls."""
    iface = meta.get("interface")
    methods = iface.get("methods") if isinstance(iface, dict) else None
    if not isinstance(methods, list) or not all(isinstance(m, str) for m in methods):
        raise ArtifactError(
            f"interface: expected {{'methods': [names]}}, the artifact has {iface!r}"
        )
    missing = [m for m in KNOWN_METHODS if m not in methods]
    if missing:
        raise ArtifactError(f"interface.methods: {methods!r} lacks {missing}")
    return tuple(
        methods
    )  # names this stack does not know (a newer exporter's additions) are ignored


def _check_network(meta: dict[str, Any], source: str) -> float:
    eps = (
        (meta.get("network") or {}).get("normalizer_eps")
        if isinstance(meta.get("network"), dict)
        else None
    )
    if not isinstance(eps, (int, float)) or isinstance(eps, bool) or not (0.0 <= float(eps) < 1.0):
        raise ArtifactError(
            f"{source}: network.normalizer_eps must be a number in [0, 1), the artifact has {eps!r}"
        )
    return float(eps)


def save_artifact(
    path: str | os.PathLike,
    weights: dict[str, np.ndarray],
    provenance: dict[str, Any],
    normalizer_eps: float,
    target_limits: str = "soft",
    reference_root_motion: bool = False,
    anchor_position_error: bool = False,
) -> dict[str, Any]:
    """Write ``weights`` (a DeployedPolicy state dict as float32 arrays) with full metadata, atomically.

    The weights must build the twin (:class:`m3imic_core.numpy_policy.NumpyPolicy`) — so a file
    this writes always loads — and the metadata claims the methods that twin has.
    """
    from safetensors.numpy import save_file

    from m3imic_core.numpy_policy import NumpyPolicy

    if target_limits not in robot.TARGET_LIMITS:
        raise ValueError(f"target_limits {target_limits!r}: one of {sorted(robot.TARGET_LIMITS)}")
    arrays = {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in weights.items()}
    # raises LayoutError naming what is wrong
    NumpyPolicy.from_weights(
        arrays,
        normalizer_eps,
        layout.proprioception_dim(reference_root_motion, anchor_position_error),
    )
    meta = {
        "artifact_version": ARTIFACT_VERSION,
        **expected_metadata(reference_root_motion, anchor_position_error),
        "interface": {"methods": list(KNOWN_METHODS)},
        "network": {"normalizer_eps": float(normalizer_eps)},
        "commands": {"target_limits": target_limits},
        "provenance": provenance,
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".safetensors", dir=path.parent)
    os.close(fd)
    try:
        save_file(arrays, tmp, metadata={METADATA_KEY: json.dumps(meta, indent=1)})
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return meta


def sha256(path: str | os.PathLike) -> str:
    """Hex SHA-256 of a file (what the policy node's ``policy_sha256`` parameter pins)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _header(path: Path) -> dict[str, Any]:
    """The safetensors header of ``path`` as JSON data (read by hand: length, then that many bytes)."""
    if not path.is_file():
        raise ArtifactError(f"{path}: no such policy file")
    with open(path, "rb") as f:
        head = f.read(8)
        if head[:2] == b"PK":
            raise ArtifactError(
                f"{path}: a TorchScript/pickle archive (artifact format 1), whose loading can run code the file "
                f"carries; this stack reads data-only artifacts (format {ARTIFACT_VERSION}). Convert a file you "
                f"trust with `{CONVERT_COMMAND}`"
            )
        if len(head) < 8:
            raise ArtifactError(
                f"{path}: {len(head)} bytes, too short for a safetensors policy file"
            )
        (n,) = struct.unpack("<Q", head)
        size = path.stat().st_size
        if n > MAX_HEADER_BYTES or n > size - 8:
            raise ArtifactError(
                f"{path}: header length {n} does not fit a safetensors policy file of {size} bytes"
            )
        raw = f.read(n)
    try:
        header = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ArtifactError(
            f"{path}: not a safetensors policy file (header is not JSON: {e})"
        ) from None
    if not isinstance(header, dict):
        raise ArtifactError(f"{path}: not a safetensors policy file (header is not a JSON object)")
    return header


def read_metadata(path: str | os.PathLike) -> dict[str, Any]:
    """Metadata of an artifact, without validating it and without reading its weights."""
    path = Path(path)
    extra = _header(path).get("__metadata__")
    text = extra.get(METADATA_KEY) if isinstance(extra, dict) else None
    if not isinstance(text, str):
        raise ArtifactError(
            f"{path}: has no {METADATA_KEY!r} metadata; was it written by m3imic-export?"
        )
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as e:
        raise ArtifactError(f"{path}: {METADATA_KEY!r} metadata is not valid JSON ({e})") from None
    if not isinstance(meta, dict):
        raise ArtifactError(f"{path}: {METADATA_KEY!r} metadata is not a JSON object")
    return meta


def load_weights(
    path: str | os.PathLike, sha256_pin: str = ""
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Check the pin, validate the metadata, then read the weights: ``(weights, metadata)``.

    ``sha256_pin`` (hex, optional) must equal the file's SHA-256, checked before the file is
    parsed at all. Raises :class:`ArtifactError` saying what is wrong.
    """
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    path = Path(path)
    if sha256_pin:
        if not path.is_file():
            raise ArtifactError(f"{path}: no such policy file")
        actual = sha256(path)
        if actual != sha256_pin.strip().lower():
            raise ArtifactError(f"{path}: SHA-256 {actual} is not the pinned {sha256_pin}")
    meta = read_metadata(path)
    validate_metadata(meta, str(path))
    _check_network(meta, str(path))
    try:
        weights = load_file(str(path))
    except (SafetensorError, OSError, ValueError) as e:
        raise ArtifactError(f"{path}: unreadable tensors ({e})") from None
    bad = [k for k, v in weights.items() if v.dtype != np.float32 or not np.isfinite(v).all()]
    if bad:
        raise ArtifactError(f"{path}: tensor {bad[0]} is not finite float32")
    return weights, meta


def load_artifact(path: str | os.PathLike, sha256_pin: str = "", backend: str = "torch"):
    """Load and validate: ``(network, metadata)`` or :class:`ArtifactError`.

    ``network`` has ``forward(window, proprio, modality)``, ``encode(window, modality)`` and
    ``act(latent, proprio)``: a :class:`m3imic_core.torch_policy.TorchPolicy` (batched, for
    evaluation) or, with ``backend="numpy"``, a :class:`m3imic_core.numpy_policy.NumpyPolicy`.
    """
    from m3imic_core.numpy_policy import LayoutError, NumpyPolicy

    weights, meta = load_weights(path, sha256_pin)
    eps = meta["network"]["normalizer_eps"]  # checked by load_weights
    dim = layout.proprioception_dim_of(meta)
    try:
        if backend == "numpy":
            return NumpyPolicy.from_weights(weights, eps, dim), meta
        if backend != "torch":
            raise ValueError(f"backend {backend!r}: 'torch' or 'numpy'")
        from m3imic_core.torch_policy import TorchPolicy

        return TorchPolicy.from_weights(weights, eps, dim), meta
    except LayoutError as e:
        raise ArtifactError(f"{path}: {e}") from None


def default_artifact_path() -> Path:
    """The policy shipped with the stack (``m3imic_core/policies/default.safetensors``)."""
    return Path(__file__).parent / "policies" / "default.safetensors"
