"""Decoding tables generated from pymavlink's `ardupilotmega` dialect (ids, CRC_EXTRA, wire layout)."""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass

import numpy as np

# struct format character -> numpy little-endian type code
_NUMPY_CODE = {
    "B": "u1", "b": "i1", "H": "u2", "h": "i2", "I": "u4", "i": "i4",
    "Q": "u8", "q": "i8", "f": "f4", "d": "f8",
}  # fmt: skip
_TOKEN = re.compile(r"(\d*)([a-zA-Z])")


@dataclass(frozen=True)
class MessageLayout:
    """How one message type lies on the wire: its id, CRC_EXTRA and payload dtype (wire order)."""

    msgid: int
    name: str
    crc_extra: int
    dtype: np.dtype
    fieldnames: tuple[str, ...]
    units: dict[str, str]

    @property
    def wire_length(self) -> int:
        """Full (untruncated) payload length in bytes, extensions included."""
        return int(self.dtype.itemsize)


@dataclass(frozen=True)
class Dialect:
    """Every message of the dialect, plus flat lookup arrays the byte-level scanner uses."""

    by_id: dict[int, MessageLayout]
    by_name: dict[str, MessageLayout]
    crc_extra: np.ndarray  # uint8 [max_id + 1]
    known: np.ndarray  # bool  [max_id + 1]
    full_length: np.ndarray  # uint8 [max_id + 1], each message's `wire_length`

    def layout(self, name: str) -> MessageLayout:
        """Return the layout of a message by its MAVLink name (e.g. `SCALED_PRESSURE2`)."""
        return self.by_name[name.upper()]


def _dtype(struct_format: str, names: list[str]) -> np.dtype:
    tokens = _TOKEN.findall(struct_format.lstrip("<"))
    if len(tokens) != len(names):
        raise ValueError(f"format {struct_format!r} does not match fields {names}")
    fields: list[tuple[str, str] | tuple[str, str, tuple[int, ...]]] = []
    for (count, code), name in zip(tokens, names, strict=True):
        if code == "s":
            fields.append((name, f"S{count or 1}"))
        elif count and int(count) > 1:
            fields.append((name, "<" + _NUMPY_CODE[code], (int(count),)))
        else:
            fields.append((name, "<" + _NUMPY_CODE[code]))
    return np.dtype(fields)


@functools.cache
def ardupilotmega() -> Dialect:
    """Build (once) the decoding tables of the ArduPilot dialect, which ArduSub speaks."""
    from pymavlink.dialects.v20 import ardupilotmega as mav

    by_id: dict[int, MessageLayout] = {}
    for msgid, cls in mav.mavlink_map.items():
        by_id[msgid] = MessageLayout(
            msgid=msgid,
            name=cls.msgname,
            crc_extra=cls.crc_extra,
            dtype=_dtype(cls.unpacker.format, list(cls.ordered_fieldnames)),
            fieldnames=tuple(cls.fieldnames),
            units=dict(getattr(cls, "fieldunits_by_name", {}) or {}),
        )
    size = max(by_id) + 1
    crc = np.zeros(size, np.uint8)
    known = np.zeros(size, np.bool_)
    full_length = np.zeros(size, np.uint8)
    for msgid, layout in by_id.items():
        crc[msgid] = layout.crc_extra
        known[msgid] = True
        full_length[msgid] = layout.wire_length
    return Dialect(
        by_id=by_id,
        by_name={m.name: m for m in by_id.values()},
        crc_extra=crc,
        known=known,
        full_length=full_length,
    )
