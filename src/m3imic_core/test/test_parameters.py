from dataclasses import dataclass

from m3imic_core.parameters import (
    Spec,
    param,
    parameter_table,
    specs,
    unknown_parameters_error,
    value_errors,
)


def test_unknown_parameters_are_named_with_the_closest_known_one():
    known = ["modality", "policy", "ramp_duration"]
    assert (
        unknown_parameters_error(["modality", "use_sim_time", "qos_overrides./x.depth"], known)
        == ""
    )
    msg = unknown_parameters_error(["modalty", "policy"], known)
    assert msg.startswith("unknown parameter 'modalty' (did you mean 'modality'?)")
    msg = unknown_parameters_error(["zzz", "ramp_duraton"], known)
    assert "'ramp_duraton' (did you mean 'ramp_duration'?)" in msg and "'zzz';" in msg.replace(
        "'zzz',", "'zzz';"
    )
    assert msg.startswith("unknown parameters")


@dataclass
class _Config:
    rate: float = param(50.0, "a rate [Hz]", 1.0, 500.0)
    count: int = param(3, "a count", 1, 10)
    mode: str = param("a", "a mode", choices=("a", "b"), read_only=False)
    scale: list = param([0.5, 1.5], "each in range", 0.1, 2.0)
    name: str = param("x", "free text")


def test_one_declaration_gives_defaults_specs_and_table_rows():
    a, b = _Config(), _Config()
    a.scale.append(9.0)
    assert b.scale == [0.5, 1.5]  # a list default is copied per instance
    s = specs(_Config)
    assert list(s) == ["rate", "count", "mode", "scale", "name"]
    assert s["rate"] == (50.0, Spec("a rate [Hz]", (1.0, 500.0)))
    assert s["mode"][1].choices == ("a", "b") and s["mode"][1].read_only is False
    assert parameter_table(_Config)[2] == ("mode", "a", "a mode", (None, None), ("a", "b"))
    assert parameter_table(_Config)[1] == ("count", 3, "a count", (1, 10), None)


def test_value_errors_name_each_bad_field_and_its_value():
    assert value_errors(_Config()) == []
    errs = value_errors(
        _Config(rate=float("nan"), count=11, mode="c", scale=[0.5, 3.0], name="anything")
    )
    assert errs == [
        "rate=nan is not a finite number",
        "count=11 is outside [1, 10] (a count)",
        "mode='c' is not one of ['a', 'b']",
        "scale=[0.5, 3.0] is outside [0.1, 2] (each in range)",
    ]
    assert value_errors(_Config(scale=[0.5, float("inf")])) == [
        "scale=[0.5, inf] is not a finite number"
    ]
