"""``--ros-args`` for an installed node: parameter values as ``-p name:=value`` takes them.

One definition for the stack runner (:class:`m3imic_bringup.stack.NodeProcess`)
and the tests' node launcher (``tests/rosutil.py``): parameter literals and the whole command line
(:func:`node_command`). Dependency-free on purpose: importing it pulls in neither rclpy nor numpy.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path

# Plain words the ROS parameter parser (YAML) reads as a bool or nothing rather than as a string.
_YAML_WORDS = {"true", "false", "yes", "no", "on", "off", "y", "n", "null", "~"}
_YAML_SPECIAL = set(" :,[]{}#&*!|>'\"%@`")


def _needs_quotes(s: str) -> bool:
    if s == "" or s.lower() in _YAML_WORDS or any(c in _YAML_SPECIAL for c in s) or s[0] in "-?":
        return True
    try:
        float(s)  # "1", "0.5", "1e-3", "nan": would arrive as a number
        return True
    except ValueError:
        return False


def param_literal(value) -> str:
    """``value`` as the YAML text after ``name:=``, so that the node gets it with its Python type.

    bool -> ``true``/``false``; int/float -> their literal; list/tuple -> ``[a,b]``; str -> as is, or
    single-quoted where YAML would read it as something else (empty, ``true``, ``1.0``, a ``:``...).
    NumPy scalars count as their Python value.
    """
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):  # numpy scalar
        value = value.item()
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(param_literal(v) for v in value) + "]"
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'" if _needs_quotes(value) else value
    raise TypeError(
        f"parameter value {value!r} ({type(value).__name__}): use bool, int, float, str or a list of them"
    )


def param_args(parameters: Mapping[str, object] | None) -> list[str]:
    """``["-p", "name:=value", ...]`` for every parameter, in order."""
    out: list[str] = []
    for name, value in (parameters or {}).items():
        out += ["-p", f"{name}:={param_literal(value)}"]
    return out


def node_command(
    executable: str | Path,
    *,
    args: Iterable[str] = (),
    node_name: str | None = None,
    remappings: Mapping[str, str] | None = None,
    params_file: str | Path | None = None,
    parameters: Mapping[str, object] | None = None,
    log_level: str | None = None,
    prefix: Iterable[str] = (),
) -> list[str]:
    """The command line ``ros2 run`` runs: ``[*prefix, executable, *args, "--ros-args", ...]``.

    ``prefix`` is a wrapper that execs the node in its own place (same pid), e.g.
    ``("nice", "-n", "10")`` or ``("chrt", "-f", "50")``.
    """
    cmd = [*prefix, str(executable), *args, "--ros-args"]
    if node_name:
        cmd += ["-r", f"__node:={node_name}"]
    for key, value in (remappings or {}).items():
        cmd += ["-r", f"{key}:={value}"]
    if params_file:
        cmd += ["--params-file", str(params_file)]
    cmd += param_args(parameters)
    if log_level:
        cmd += ["--log-level", log_level]
    return cmd
