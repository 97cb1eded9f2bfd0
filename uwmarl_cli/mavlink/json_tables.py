"""mavlink2rest JSON (the payloads BlueOS records in MCAP) to and from columnar MAVLink message tables.

A payload is `{"header": {"system_id", "component_id", "sequence"}, "message": {"type": NAME,
field: value, ...}}`. Enums arrive as `{"type": "ENUM_ENTRY"}`, bitmasks as `{"bits": n}`,
char arrays as a string or a list of characters/codes, and HEARTBEAT's `type` field is
called `mavtype` because `type` names the message.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from uwmarl_cli.errors import ConfigError
from uwmarl_cli.mavlink._dialect import MessageLayout, ardupilotmega
from uwmarl_cli.mavlink.tlog import MessageTable

#: mavlink2rest renames a MAVLink field that would clash with the message's own `type` key.
_JSON_NAME = {"type": "mavtype"}


@functools.cache
def _enum_values() -> dict[str, int]:
    """Every enum entry name of the dialect -> its value."""
    from pymavlink.dialects.v20 import ardupilotmega as mav

    return {entry.name: value for entries in mav.enums.values() for value, entry in entries.items()}


@functools.cache
def _field_enums(name: str) -> dict[str, str]:
    """The enum each field of message `name` takes its values from."""
    from pymavlink.dialects.v20 import ardupilotmega as mav

    return dict(mav.mavlink_map[ardupilotmega().layout(name).msgid].fieldenums_by_name)


def _enum_entry(enum: str, value: int) -> str | None:
    """The name of `value` in `enum`, or None when it is not one entry (a bitmask of several)."""
    from pymavlink.dialects.v20 import ardupilotmega as mav

    entry = mav.enums.get(enum, {}).get(value)
    return str(entry.name) if entry is not None and not str(entry.name).endswith("_ENUM_END") else None


def _scalar(value: Any) -> Any:
    if isinstance(value, dict):
        if "bits" in value:
            return value["bits"]
        entry = value.get("type")
        return _enum_values().get(entry, 0) if isinstance(entry, str) else 0
    return value


def _chars(value: Any) -> bytes:
    if isinstance(value, str):
        return value.encode("ascii", "replace")
    if isinstance(value, list):
        return bytes(ord(c) if isinstance(c, str) else int(c) for c in value)
    return b""


def _column(layout: MessageLayout, fieldname: str, values: list[Any]) -> np.ndarray:
    kind = layout.dtype[fieldname]
    if kind.kind == "S":
        return np.array([_chars(v) for v in values], dtype=kind)
    if kind.shape:
        width = kind.shape[0]
        rows = [(list(v) + [0] * width)[:width] if isinstance(v, list) else [0] * width for v in values]
        return np.array(rows, dtype=kind.base)
    return np.array([_scalar(v) if v is not None else 0 for v in values], dtype=np.float64).astype(kind)


def table_from_json(
    name: str,
    time_us: np.ndarray,
    sysid: np.ndarray,
    compid: np.ndarray,
    messages: Sequence[Mapping[str, Any]],
) -> MessageTable:
    """Build the columnar table of message type `name` from the `message` objects of its payloads.

    Fields a payload lacks (older senders, no extensions) are 0, as MAVLink 2 truncation implies.
    """
    layout = ardupilotmega().layout(name)
    values = np.zeros(len(messages), dtype=layout.dtype)
    for fieldname in layout.dtype.names or ():
        key = _JSON_NAME.get(fieldname, fieldname)
        values[fieldname] = _column(layout, fieldname, [m.get(key) for m in messages])
    return MessageTable(
        name=layout.name,
        time_us=np.asarray(time_us, np.int64),
        sysid=np.asarray(sysid, np.uint8),
        compid=np.asarray(compid, np.uint8),
        values=values,
    )


def message_to_json(
    name: str, fields: Mapping[str, Any], system_id: int, component_id: int, sequence: int
) -> dict[str, Any]:
    """Return the mavlink2rest payload of one message; absent fields are 0, enums spelled by name.

    Raises:
        ConfigError: an unknown message type or field.
    """
    try:
        layout = ardupilotmega().layout(name)
    except KeyError:
        raise ConfigError(f"{name}: no such message in the ardupilotmega dialect") from None
    unknown = set(fields) - set(layout.fieldnames)
    if unknown:
        raise ConfigError(f"{name}: no field(s) {sorted(unknown)}; it has {list(layout.fieldnames)}")
    enums = _field_enums(layout.name)
    message: dict[str, Any] = {"type": layout.name}
    for fieldname in layout.fieldnames:
        kind = layout.dtype[fieldname]
        value = fields.get(fieldname, "" if kind.kind == "S" else [0] * kind.shape[0] if kind.shape else 0)
        if fieldname in enums:
            entry = _enum_entry(enums[fieldname], int(value))
            value = {"type": entry} if entry else {"bits": int(value)}
        elif kind.kind == "S":
            value = list(value.decode("ascii") if isinstance(value, bytes) else str(value))
        elif isinstance(value, np.generic):
            value = value.item()
        message[_JSON_NAME.get(fieldname, fieldname)] = value
    return {
        "header": {"system_id": system_id, "component_id": component_id, "sequence": sequence},
        "message": message,
    }
