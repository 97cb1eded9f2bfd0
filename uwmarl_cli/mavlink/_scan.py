"""Byte-level tlog scanning (the C kernel in `_cscan.c`), seen as numpy arrays.

A tlog record is an 8-byte big-endian µs timestamp followed by one MAVLink 1 (0xFE) or
MAVLink 2 (0xFD) frame. The scanner follows frame lengths while they validate; after a
failure it slides one byte at a time until the next position that holds a complete frame
with a known message id and a correct CRC, so a valid frame next to garbage is never lost.
A MAVLink 2 frame is also valid when its CRC matches its untruncated payload (the header's
length set to the message's full length, the payload zero-padded): the CRC quirk of senders
that truncate after computing it. Those frames are listed apart, never counted as damage.
"""

from __future__ import annotations

import numpy as np

from uwmarl_cli.mavlink import _cscan

#: How far past a record's start the scanner reads to judge it (that record and the two after it).
LOOKAHEAD = _cscan.LOOKAHEAD


def new_state() -> np.ndarray:
    """The scan state at a file's start: what `scan` carries from one window of a file to the next."""
    # next record, last trusted time, a time trusted, in sync, a damaged record's successor, last valid end
    return np.array([0, 0, 0, 1, -1, 0], np.int64)


def scan(
    buf: np.ndarray,
    known: np.ndarray,
    crc_extra: np.ndarray,
    full_length: np.ndarray,
    wanted: np.ndarray,
    origin: int = 0,
    stop: int | None = None,
    state: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Find every valid record in a window of a tlog (uint8 `buf`, the file's bytes from `origin`).

    Records starting before `stop` (default: the end of `buf`) are judged, from `state`'s next
    record on (default: a whole buffer from its start); `state` (from `new_state`) is updated for
    the next window. A window judges exactly as a scan of the whole file does when it starts at
    least `LOOKAHEAD` bytes before the next record and reaches `LOOKAHEAD` bytes past `stop`
    (or the file's start and end); the window reaching the file's end also measures a cut-off tail.

    Returns, for the valid frames whose msgid is `wanted`, in file order: record offsets in
    `buf`, timestamps (µs), msgids and `meta` rows (sysid, compid, header length, payload length);
    then `counts[msgid]` of every valid frame, `stats` = (bytes in valid records, bad CRCs,
    unknown ids, bytes of a cut-off last record, valid frames, records dropped for a damaged
    timestamp), and `quirks` rows (sysid, compid, msgid) of the frames valid by the CRC quirk.
    """
    buf = np.ascontiguousarray(buf, np.uint8)
    state = new_state() if state is None else state
    rec, stamp, ids, meta, counts, stats, quirks = _cscan.scan(
        buf,
        np.ascontiguousarray(known, np.bool_),
        np.ascontiguousarray(crc_extra, np.uint8),
        np.ascontiguousarray(full_length, np.uint8),
        np.ascontiguousarray(wanted, np.bool_),
        origin,
        origin + buf.size if stop is None else stop,
        state,
    )
    return (
        np.frombuffer(rec, np.int64),
        np.frombuffer(stamp, np.int64),
        np.frombuffer(ids, np.int32),
        np.frombuffer(meta, np.int32).reshape(-1, 4),
        np.frombuffer(counts, np.int64),
        np.frombuffer(stats, np.int64),
        np.frombuffer(quirks, np.int32).reshape(-1, 3),
    )


def gather(buf: np.ndarray, starts: np.ndarray, lengths: np.ndarray, width: int) -> np.ndarray:
    """Copy payloads into rows of `width` bytes, zero-padding MAVLink 2's truncated payloads."""
    out = _cscan.gather(
        np.ascontiguousarray(buf, np.uint8),
        np.ascontiguousarray(starts, np.int64),
        np.ascontiguousarray(lengths, np.int32),
        width,
    )
    return np.frombuffer(out, np.uint8).reshape(-1, width) if width else np.zeros((len(starts), 0), np.uint8)


def crc_rows(rows: np.ndarray, ends: np.ndarray, crc_extra: int) -> np.ndarray:
    """MAVLink X.25 CRC of each row of frames, over bytes 1..end-1 (after the magic), then CRC_EXTRA."""
    out = _cscan.crc_rows(
        np.ascontiguousarray(rows, np.uint8), np.ascontiguousarray(ends, np.int64), crc_extra
    )
    return np.frombuffer(out, np.uint16)
