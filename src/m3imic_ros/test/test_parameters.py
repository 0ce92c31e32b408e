"""declare_table: ranges and choices in the descriptor, refusals that name the parameter."""

import pytest

rclpy = pytest.importorskip("rclpy", reason="ROS 2 not sourced (source scripts/env.sh)")

from rcl_interfaces.msg import ParameterType  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from m3imic_ros.parameters import declare_table  # noqa: E402

TABLE = [
    ("rate", 50.0, "a rate [Hz]", (1.0, 500.0), None),
    ("count", 3, "a count", (1, 10), None),
    ("mode", "a", "a mode", (None, None), ("a", "b")),
    ("scale", [0.5, 1.5], "a range", (0.1, 2.0), None),
]


class Refused(ValueError):
    pass


@pytest.fixture
def make_node(ros_domain):
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)  # a domain of its own (the repository's conftest)
    nodes = []

    def make(**overrides):
        node = Node(
            "table_probe",
            context=ctx,
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
        )
        nodes.append(node)
        return node

    yield make
    for n in nodes:
        n.destroy_node()
    rclpy.shutdown(context=ctx)


def test_values_and_descriptors(make_node):
    node = make_node(rate=100.0)
    values = declare_table(node, TABLE, Refused)
    assert values == {"rate": 100.0, "count": 3, "mode": "a", "scale": [0.5, 1.5]}
    d = {n: node.describe_parameter(n) for n in values}
    assert d["rate"].read_only and d["rate"].floating_point_range[0].to_value == 500.0
    assert d["count"].integer_range[0].from_value == 1
    assert d["mode"].additional_constraints == "one of: a, b"
    assert d["scale"].type == ParameterType.PARAMETER_DOUBLE_ARRAY


@pytest.mark.parametrize(
    "overrides, words",
    [
        ({"rate": 1000.0}, "parameter 'rate'"),
        ({"count": 11}, "parameter 'count'"),
        ({"rat": 10.0}, "did you mean 'rate'"),
    ],
)
def test_refusals_name_the_parameter(make_node, overrides, words):
    with pytest.raises(Refused, match=words):
        declare_table(make_node(**overrides), TABLE, Refused)
