"""Message classes by type name, and message fields from plain values (YAML).

What ``ros2 topic pub`` (``rosidl_runtime_py.set_message_fields``) and
``ros2 bag`` do with a type name and a YAML body, for the pip-wheel install
of ROS 2, which ships neither: the README examples are checked with it and
the bag recorder subscribes by type name.
"""

from __future__ import annotations

import array
import importlib
import re
import time

from builtin_interfaces.msg import Time

from m3imic_ros.convert import time_msg

_SEQUENCE = re.compile(r"sequence<([^,>]+)")


def message_type(name: str):
    """The class of ``pkg/msg/Name``, ``pkg/srv/Name`` or ``pkg/Name`` (a nested field's type)."""
    parts = name.split("/")
    if len(parts) not in (2, 3) or not all(parts):
        raise ValueError(f"{name!r} is not a ROS type name (pkg/msg/Name)")
    pkg, kind, cls = parts if len(parts) == 3 else (parts[0], "msg", parts[1])
    return getattr(importlib.import_module(f"{pkg}.{kind}"), cls)


def set_message_fields(msg, values: dict) -> None:
    """Apply ``values`` field by field as ``ros2 topic pub`` does.

    Unknown fields raise, numbers are converted to the field's type, nested
    messages and sequences of them are built, and a ``Time`` field given as
    ``now`` (the ``ros2 topic pub`` keyword) gets the wall clock.
    """
    fields = msg.get_fields_and_field_types()
    for key, value in values.items():
        if key not in fields:
            raise AttributeError(
                f"{type(msg).__name__} has no field {key!r} (fields: {sorted(fields)})"
            )
        current = getattr(msg, key)
        if value == "now" and isinstance(current, Time):
            setattr(msg, key, time_msg(time.time()))
        elif isinstance(value, dict):
            sub = type(current)()
            set_message_fields(sub, value)
            setattr(msg, key, sub)
        elif isinstance(value, list):
            inner = _SEQUENCE.match(fields[key])
            inner = inner.group(1) if inner else fields[key]
            if "/" in inner:
                cls = message_type(inner)
                items = []
                for v in value:
                    item = cls()
                    set_message_fields(item, v)
                    items.append(item)
                setattr(msg, key, items)
            elif isinstance(current, array.array):
                setattr(msg, key, array.array(current.typecode, value))
            else:
                setattr(msg, key, [type(current[0])(v) if current else v for v in value])
        else:
            setattr(msg, key, type(current)(value))
