"""NodeConfig: the one declaration of the policy node's parameters, checked without ROS."""

from __future__ import annotations

import dataclasses

import pytest

from m3imic_controller.node_config import NodeConfig, specs


def test_defaults_are_valid_and_every_field_has_a_spec():
    cfg = NodeConfig()
    assert [f.name for f in dataclasses.fields(cfg)] == list(specs())
    for name, (default, spec) in specs().items():
        assert getattr(cfg, name) == default
        assert spec.description
        if spec.range is not None:
            assert spec.range[0] <= default <= spec.range[1], name


@pytest.mark.parametrize(
    "values, words",
    [
        ({"modalty": "human"}, "not a policy_node parameter: modalty"),
        ({"executor": "multi"}, "executor='multi' is not one of ['events', 'single_threaded']"),
        ({"inference_backend": "tvm"}, "inference_backend='tvm' is not one of ['numpy'"),
        ({"modality": "face"}, "modality='face' is not one of ['robot', 'human', 'ee']"),
        ({"ramp_duration": 61.0}, "ramp_duration=61.0 is outside [0, 60]"),
        ({"realtime_priority": 100}, "realtime_priority=100 is outside [0, 99]"),
        ({"stats_window": 10.5}, "parameter stats_window=10.5: a int, not a float"),
    ],
)
def test_a_bad_value_is_refused_naming_the_parameter(values, words):
    with pytest.raises(ValueError) as e:
        NodeConfig.from_values(values)
    assert words in str(e.value)


def test_controller_config_carries_every_controller_value():
    """Each ControllerConfig / Limits / SafetyLimits value comes from the parameter of its name
    (reference limits: ``reference_<name>``); the two Limits fields without a parameter keep
    their defaults."""
    values = {}
    for name, (default, spec) in specs().items():
        if isinstance(default, bool):
            values[name] = not default
        elif isinstance(default, float) and spec.range is not None:
            values[name] = (default + spec.range[1]) / 2  # a different value within range
        elif isinstance(default, int) and spec.range is not None:
            values[name] = default + 1
    cfg = NodeConfig.from_values(values)
    c = cfg.controller_config()
    checked = 0
    for f in dataclasses.fields(c):
        if f.name == "reference_limits":
            for g in dataclasses.fields(c.reference_limits):
                value = getattr(c.reference_limits, g.name)
                if g.name in ("frame_dt_tolerance", "max_frames"):
                    assert value == g.default
                else:
                    assert (
                        value
                        == getattr(cfg, f"reference_{g.name}")
                        != specs()[f"reference_{g.name}"][0]
                    )
                    checked += 1
        elif f.name == "safety":
            for g in dataclasses.fields(c.safety):
                assert getattr(c.safety, g.name) == getattr(cfg, g.name) != specs()[g.name][0]
                checked += 1
        else:
            assert getattr(c, f.name) == getattr(cfg, f.name) != specs()[f.name][0]
            checked += 1
    assert checked == 18


def test_executor_choices_are_the_executors_node_main_builds():
    pytest.importorskip("rclpy", reason="rclpy not installed")
    from m3imic_controller.node_config import EXECUTORS
    from m3imic_ros.node_main import EXECUTORS as BUILT

    assert EXECUTORS == tuple(BUILT)
    assert specs()["executor"][1].choices == EXECUTORS
