"""ROS-free declarations and checks of node parameters that every node of the stack shares.

A node's configuration is a dataclass whose fields are made by :func:`param`: the default, a
description, and optionally an inclusive range, a list of choices and whether the parameter may
change at run time (a :class:`Spec` in the field's metadata). From that one declaration the node
declares its ROS parameters (:func:`parameter_table`, ``m3imic_ros.parameters``), the config checks
its values (:func:`value_errors`), and the READMEs' tables are kept in step by tests.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable
from dataclasses import MISSING, Field, dataclass, field, fields

#: parameters every rclpy node has or accepts without declaring them
BUILTIN_PARAMETERS = ("use_sim_time", "start_type_description_service")


def unknown_parameters_error(given: Iterable[str], known: Iterable[str]) -> str:
    """A message naming every ``given`` parameter that no node declares, each with the closest
    declared name; '' when there is none. rclpy drops undeclared overrides silently, so a typo
    (``-p modalty:=human``) would otherwise run the node with the default."""
    known = sorted(set(known))
    unknown = sorted(
        n
        for n in set(given) - set(known)
        if n not in BUILTIN_PARAMETERS and not n.startswith("qos_overrides.")
    )
    if not unknown:
        return ""
    parts = []
    for name in unknown:
        close = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
        parts.append(f"{name!r}" + (f" (did you mean {close[0]!r}?)" if close else ""))
    return f"unknown parameter{'s' if len(parts) > 1 else ''} {', '.join(parts)}; known: {', '.join(known)}"


@dataclass(frozen=True)
class Spec:
    """What a configuration field says about its parameter besides the default."""

    description: str
    range: tuple[float, float] | None = None  # inclusive; for a list, each element
    choices: tuple | None = None
    read_only: bool = True


def param(default, description: str, lo=None, hi=None, *, choices=None, read_only=True) -> Field:
    """A configuration field: ``default`` (a list is copied per instance) and its :class:`Spec`."""
    spec = Spec(
        description,
        None if lo is None else (lo, hi),
        None if choices is None else tuple(choices),
        read_only,
    )
    if isinstance(default, list):
        return field(default_factory=lambda: list(default), metadata={"spec": spec})
    return field(default=default, metadata={"spec": spec})


def specs(config_cls) -> dict[str, tuple[object, Spec]]:
    """name -> (default, spec) of every field of a configuration class, in declaration order."""
    out = {}
    for f in fields(config_cls):
        default = f.default if f.default is not MISSING else f.default_factory()
        out[f.name] = (default, f.metadata["spec"])
    return out


def parameter_table(config_cls) -> list[tuple[str, object, str, tuple, tuple | None]]:
    """``(name, default, description, (lo, hi), choices)`` rows, as ``m3imic_ros.parameters``
    declares them ((None, None) without a range)."""
    return [
        (name, default, s.description, s.range or (None, None), s.choices)
        for name, (default, s) in specs(config_cls).items()
    ]


def value_errors(config) -> list[str]:
    """One message per field of ``config`` whose value is not finite, outside its range or not
    one of its choices, naming the field and the value; [] when all are good."""
    errs = []
    for f in fields(config):
        v, s = getattr(config, f.name), f.metadata["spec"]
        vals = v if isinstance(v, list) else [v]
        if isinstance(v, (float, list)) and not all(
            isinstance(x, (int, float)) and math.isfinite(x) for x in vals
        ):
            errs.append(f"{f.name}={v!r} is not a finite number")
            continue
        if s.range is not None and any(not s.range[0] <= x <= s.range[1] for x in vals):
            lo, hi = s.range
            errs.append(f"{f.name}={v!r} is outside [{lo:g}, {hi:g}] ({s.description})")
        if s.choices is not None and v not in s.choices:
            errs.append(f"{f.name}={v!r} is not one of {list(s.choices)}")
    return errs
