"""Declaring a node's parameters from its config table: descriptors with ranges, refusals by name.

A node whose configuration is a dataclass with a ``parameter_table()`` of
``(name, default, description, (lo, hi), choices)`` rows (``m3imic_sim.config``,
``m3imic_bridge.config``) declares every row read-only with its range and
choices in the descriptor (what ``ros2 param describe`` shows, and rclpy
enforces for numbers), and refuses an out-of-range value, a wrong type or an
undeclared parameter with one message naming it. The config's own
``validate()`` then checks what a descriptor cannot (cross-parameter rules).
"""

from __future__ import annotations

from collections.abc import Iterable

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)
from rclpy.node import Node

from m3imic_core.parameters import unknown_parameters_error

#: one row of a parameter table
Row = tuple[str, object, str, tuple, "tuple | None"]


def descriptor(name: str, default, description: str, rng: tuple, choices) -> ParameterDescriptor:
    """Read-only descriptor; a float / int range becomes rclpy's range, a list a double array."""
    d = ParameterDescriptor(name=name, description=description, read_only=True)
    lo, hi = rng
    if choices:
        d.additional_constraints = "one of: " + ", ".join(choices)
    if lo is not None and not isinstance(default, bool):
        if isinstance(default, float):
            d.floating_point_range = [
                FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)
            ]
        elif isinstance(default, int):
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        elif isinstance(default, list):
            d.additional_constraints = f"[lo, hi], each in [{lo:g}, {hi:g}]"
    if isinstance(default, list):
        d.type = ParameterType.PARAMETER_DOUBLE_ARRAY
    return d


def declare_table(
    node: Node, table: Iterable[Row], error: type[Exception] = ValueError
) -> dict[str, object]:
    """Declare every row on ``node``; the values given (or defaults) by name.

    Raises ``error`` naming the parameter for a value rclpy refuses (range,
    type) and for a parameter given on the command line that no row declares.
    """
    values = {}
    for name, default, description, rng, choices in table:
        desc = descriptor(name, default, description, rng, choices)
        try:
            values[name] = node.declare_parameter(name, default, desc).value
        except Exception as e:  # rclpy raises several types for range / type problems
            raise error(f"parameter '{name}': {e}") from e
    unknown = unknown_parameters_error(getattr(node, "_parameter_overrides", {}) or {}, values)
    if unknown:
        raise error(unknown)
    return values
