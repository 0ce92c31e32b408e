"""The shipped parameters YAML and launch file agree with the node."""

from pathlib import Path

import pytest
import yaml

PKG = Path(__file__).resolve().parents[1]


def test_params_yaml_lists_every_node_parameter_with_its_default():
    pytest.importorskip("m3imic_msgs.msg", reason="m3imic_msgs not built/sourced")
    from m3imic_controller.node_parameters import PARAMETERS

    params = yaml.safe_load((PKG / "config" / "params.yaml").read_text())["policy_node"][
        "ros__parameters"
    ]
    assert set(params) == set(PARAMETERS)
    for name, (default, _) in PARAMETERS.items():
        assert params[name] == default and type(params[name]) is type(default), name


def test_readme_table_lists_every_parameter_with_its_default():
    pytest.importorskip("m3imic_msgs.msg", reason="m3imic_msgs not built/sourced")
    import re

    from m3imic_controller.node_parameters import PARAMETERS

    text = (PKG / "README.md").read_text()
    rows = dict(re.findall(r"^\| `([a-z0-9_]+)` \| `([^`]*)` \|", text, flags=re.M))
    assert set(rows) == set(PARAMETERS)
    for name, (default, _) in PARAMETERS.items():
        shown = (
            repr(default)
            if isinstance(default, str)
            else str(default).lower()
            if isinstance(default, bool)
            else str(default)
        )
        assert rows[name] == shown, name


def test_only_modality_can_change_at_run_time():
    """The node applies a parameter change only for ``modality``; the rest are read once at start-up and
    declared read-only, so that ``ros2 param set`` is refused instead of accepted and ignored."""
    pytest.importorskip("m3imic_msgs.msg", reason="m3imic_msgs not built/sourced")
    from m3imic_controller.node_parameters import PARAMETERS

    writable = sorted(name for name, (_, desc) in PARAMETERS.items() if not desc.read_only)
    assert writable == ["modality"]


def test_realtime_overlay_sets_known_parameters_within_their_ranges():
    pytest.importorskip("m3imic_msgs.msg", reason="m3imic_msgs not built/sourced")
    from m3imic_controller.node_parameters import PARAMETERS

    overlay = yaml.safe_load((PKG / "config" / "realtime.yaml").read_text())["policy_node"][
        "ros__parameters"
    ]
    assert overlay and set(overlay) <= set(PARAMETERS), set(overlay) - set(PARAMETERS)
    for name, value in overlay.items():
        default, desc = PARAMETERS[name]
        assert type(value) is type(default), name
        assert value != default, f"{name}: the overlay repeats the default"
        for r in (*desc.floating_point_range, *desc.integer_range):
            assert r.from_value <= value <= r.to_value, name
