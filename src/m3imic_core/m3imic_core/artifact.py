"""The exported policy artifact: one TorchScript file with its metadata inside.

``policy.pt`` is a TorchScript module with

* ``forward(window, proprio, modality: int) -> action``: ``window`` is the
  flattened reference window of the given modality (index into
  ``layout.MODALITIES``: 0 robot, 1 human, 2 ee), ``proprio`` the 96 raw
  proprioceptive values; normalisation is inside the module. ``action`` is
  the unclipped policy output (29, SDK order); the joint target is
  ``default + action_scale * clip(action, +/- action_clip)``.
* ``encode(window, modality: int) -> z`` (64-d latent).
* optionally ``act(z, proprio) -> action``: the normaliser and actor on
  ``[z || proprio]``, so that ``forward(w, p, m) == act(encode(w, m), p)``.
  The latent depends only on the reference window, so a deployment can
  encode each window once when it arrives and run only ``act`` per control
  tick. Artifacts written before ``act`` existed have no ``interface``
  entry and are run through ``forward``.

and a ``metadata.json`` extra file holding the robot facts
(:func:`m3imic_core.robot.robot_facts`), the observation layout
(:func:`m3imic_core.layout.layout_metadata`), the ``interface`` —
``{"methods": [...]}``, the methods the module exports (recorded by
:func:`save_artifact` from the module itself; absent in old artifacts,
which means ``forward`` and ``encode``) — and training provenance.
:func:`validate_metadata` compares them with this code's facts and refuses a
mismatch, naming every field that differs — deployment never runs a policy
trained for another joint order, gain set or window.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

from m3imic_core import layout, robot

METADATA_FILE = "metadata.json"
ARTIFACT_VERSION = 1
# The methods an artifact may export, and those of one without an ``interface`` entry (written
# before ``act`` existed; still version 1: the entry only adds, it changes nothing that was there).
KNOWN_METHODS = ("forward", "encode", "act")
LEGACY_METHODS = ("forward", "encode")


class ArtifactError(RuntimeError):
    """The policy file cannot be used; the message says why."""


def expected_metadata() -> dict[str, Any]:
    """What a compatible artifact must declare (robot facts + layout)."""
    return {"robot": robot.robot_facts(), "layout": layout.layout_metadata()}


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


def validate_metadata(meta: dict[str, Any], source: str = "policy") -> None:
    """Raise :class:`ArtifactError` listing every field that differs from this stack."""
    if meta.get("artifact_version") != ARTIFACT_VERSION:
        raise ArtifactError(
            f"{source}: artifact_version {meta.get('artifact_version')!r}, "
            f"this stack reads version {ARTIFACT_VERSION}"
        )
    problems: list[str] = []
    for key, exp in expected_metadata().items():
        _diff(exp, meta.get(key), key, problems)
    try:
        interface_methods(meta)
    except ArtifactError as e:
        problems.append(str(e))
    if problems:
        shown = "\n  ".join(problems[:20])
        more = f"\n  ... and {len(problems) - 20} more" if len(problems) > 20 else ""
        raise ArtifactError(f"{source}: metadata does not match this robot/stack:\n  {shown}{more}")


def interface_methods(meta: dict[str, Any]) -> tuple[str, ...]:
    """The methods the artifact declares (``interface.methods``); an old artifact without the entry:
    ``forward`` and ``encode``. Raises :class:`ArtifactError` for a malformed entry (not a list of
    names, or without ``forward``)."""
    iface = meta.get("interface")
    if iface is None:
        return LEGACY_METHODS
    methods = iface.get("methods") if isinstance(iface, dict) else None
    if not isinstance(methods, list) or not all(isinstance(m, str) for m in methods):
        raise ArtifactError(f"interface: expected {{'methods': [names]}}, the artifact has {iface!r}")
    if "forward" not in methods:
        raise ArtifactError(f"interface.methods: {methods!r} lacks 'forward', which every artifact must have")
    return tuple(methods)  # names this stack does not know (a newer exporter's additions) are ignored by users


def module_methods(module) -> list[str]:
    """The :data:`KNOWN_METHODS` a (scripted) module has, in that order."""
    return [m for m in KNOWN_METHODS if callable(getattr(module, m, None))]


def save_artifact(path: str | os.PathLike, module, provenance: dict[str, Any]) -> dict[str, Any]:
    """Write a scripted ``module`` with full metadata to ``path`` atomically.

    ``interface.methods`` is read off the module, so the metadata cannot claim a method it lacks.
    """
    import torch

    meta = {"artifact_version": ARTIFACT_VERSION, **expected_metadata(),
            "interface": {"methods": module_methods(module)}, "provenance": provenance}  # fmt: skip
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".pt", dir=path.parent)
    os.close(fd)
    try:
        torch.jit.save(module, tmp, _extra_files={METADATA_FILE: json.dumps(meta, indent=1)})
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return meta


def read_metadata(path: str | os.PathLike) -> dict[str, Any]:
    """Metadata of an artifact without validating it."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise ArtifactError(f"{path}: no such policy file")
    extra = {METADATA_FILE: ""}
    try:
        torch.jit.load(str(path), map_location="cpu", _extra_files=extra)
    except Exception as e:
        raise ArtifactError(f"{path}: not a TorchScript policy ({e})") from None
    if not extra[METADATA_FILE]:
        raise ArtifactError(f"{path}: has no {METADATA_FILE}; was it written by m3imic-export?")
    try:
        return json.loads(extra[METADATA_FILE])
    except json.JSONDecodeError as e:
        raise ArtifactError(f"{path}: {METADATA_FILE} is not valid JSON ({e})") from None


def load_artifact(path: str | os.PathLike):
    """Load and validate: returns ``(module, metadata)`` or raises :class:`ArtifactError`."""
    import torch

    path = Path(path)
    meta = read_metadata(path)
    validate_metadata(meta, str(path))
    module = torch.jit.load(str(path), map_location="cpu")
    module.eval()
    missing = [m for m in interface_methods(meta) if not callable(getattr(module, m, None))]
    if missing:
        raise ArtifactError(f"{path}: metadata declares interface methods {missing} the module does not have")
    return module, meta


def default_artifact_path() -> Path:
    """The policy shipped with the stack (``m3imic_core/policies/default.pt``)."""
    return Path(__file__).parent / "policies" / "default.pt"
