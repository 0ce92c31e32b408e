"""The policy node's parameters as rclpy declares them: name -> (default, descriptor).

``declare(node)`` declares them and reads them into a ``NodeConfig``. Built from :class:`m3imic_controller.node_config.NodeConfig`, the one declaration of every
parameter; rclpy then enforces the ranges and read-only flags. Used by the node, by
``scripts/params_table.py`` (the README table) and by the tests that keep the README and
``config/params.yaml`` in step.
"""

from __future__ import annotations

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

from m3imic_controller.node_config import NodeConfig, Spec, specs
from m3imic_core.parameters import unknown_parameters_error


def descriptor(default: object, spec: Spec) -> ParameterDescriptor:
    """The rclpy descriptor of one parameter: its description, read-only flag and range."""
    d = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
    if spec.range is not None:
        lo, hi = spec.range
        if isinstance(default, float):
            d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi)]
        else:
            d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
    return d


#: name -> (default, descriptor), in declaration order
PARAMETERS = {
    name: (default, descriptor(default, spec)) for name, (default, spec) in specs().items()
}


def declare(node) -> NodeConfig:
    """Declare every parameter on ``node`` and read them, once, into a :class:`NodeConfig`.
    An override that names no parameter is refused (rclpy would drop it silently, and a typo
    such as ``-p modalty:=human`` would run the node with the default)."""
    for name, (default, desc) in PARAMETERS.items():
        node.declare_parameter(name, default, desc)
    unknown = unknown_parameters_error(getattr(node, "_parameter_overrides", {}) or {}, PARAMETERS)
    if unknown:
        raise ValueError(unknown)
    return NodeConfig.from_values({name: node.get_parameter(name).value for name in PARAMETERS})
