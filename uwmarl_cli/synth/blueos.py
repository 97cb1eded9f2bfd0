"""The sample campaign's dives as BlueOS MCAP recordings (mavlink2rest JSON per message)."""

from __future__ import annotations

from typing import Any

import numpy as np

from uwmarl_cli.mavlink.tlog import decode_tlog
from uwmarl_cli.mavlink.writer import EncodedTlog, Message

#: Sites whose dives the sample campaign also holds as BlueOS MCAP, in a `<site>-blueos` folder.
BLUEOS_SITES: tuple[str, ...] = ("carnegie",)


def _json_column(column: np.ndarray) -> list[Any]:
    """One field's values as mavlink2rest writes them: numbers, lists for arrays, bytes for chars."""
    if column.dtype == np.float32:
        # mavlink2rest prints a float32 in the fewest digits that read back to it (1016.4); via
        # float64 it would carry the float32's binary tail (1016.4000244140625): longer, no truer.
        return column.astype(str).astype(np.float64).tolist()
    return column.tolist()


def blueos_records(encoded: EncodedTlog) -> list[tuple[int, Message]]:
    """Return a tlog's frames as BlueOS records them: (log_time ns, decoded message), in file order.

    BlueOS's mavlink2rest decodes every frame it forwards and its recorder stamps each when it
    arrives, so the recording of a dive holds the tlog's messages at the tlog's times. Pass the
    clean `encoded` tlog: a recorder never sees a frame that fails its CRC.
    """
    tables = decode_tlog(np.frombuffer(encoded.data, np.uint8), "BlueOS recording").messages
    columns = {
        name: (
            {f: _json_column(t[f]) for f in t.values.dtype.names or ()},
            t.sysid.tolist(),
            t.compid.tolist(),
        )
        for name, t in tables.items()
    }
    next_row = dict.fromkeys(tables, 0)
    records = []
    for time_us, name in zip(encoded.time_us.tolist(), encoded.name.tolist(), strict=True):
        fields, sysid, compid = columns[name]
        j = next_row[name]
        next_row[name] = j + 1
        message = Message(name, {f: values[j] for f, values in fields.items()}, sysid[j], compid[j])
        records.append((time_us * 1000, message))
    return records
