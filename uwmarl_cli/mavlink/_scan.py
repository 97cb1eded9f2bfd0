"""Byte-level tlog scanning, compiled with numba: find every valid frame, check every CRC.

A tlog record is an 8-byte big-endian µs timestamp followed by one MAVLink 1 (0xFE) or
MAVLink 2 (0xFD) frame. The scanner follows frame lengths while they validate; after a
failure it slides one byte at a time until the next position that holds a complete frame
with a known message id and a correct CRC, so a valid frame next to garbage is never lost.
"""

# numba compiles these with its own integer types; numpy scalars where mypy expects int are fine.
# mypy: disable-error-code="return-value,arg-type,assignment,call-overload"
from __future__ import annotations

import numpy as np
from numba import njit

STX_V1 = 0xFE
STX_V2 = 0xFD
_HEADER_V1 = 6  # stx, len, seq, sysid, compid, msgid
_HEADER_V2 = 10  # stx, len, incompat, compat, seq, sysid, compid, msgid (3 bytes)
_SIGNATURE = 13
_SIGNED = 0x01
_STAMP = 8
_MAX_GAP_US = 3 * 24 * 3600 * 1_000_000

# Outcomes of looking for a frame at one position.
VALID = 0
NO_MAGIC = 1
UNKNOWN_ID = 2
BAD_CRC = 3
INCOMPLETE = 4


@njit(cache=True, nogil=True, inline="always")
def _crc_accumulate(byte: int, crc: int) -> int:
    tmp = (byte ^ (crc & 0xFF)) & 0xFF
    tmp = (tmp ^ (tmp << 4)) & 0xFF
    return ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF


@njit(cache=True, nogil=True)
def _frame_at(buf: np.ndarray, p: int, known: np.ndarray, crc_extra: np.ndarray) -> tuple[int, int, int]:
    """Classify the frame starting at `p`: (outcome, frame length, msgid)."""
    n = buf.shape[0]
    if p >= n:
        return INCOMPLETE, 0, -1
    stx = buf[p]
    if stx == STX_V2:
        if p + _HEADER_V2 > n:
            return INCOMPLETE, 0, -1
        length = np.int64(buf[p + 1])
        msgid = np.int64(buf[p + 7]) | (np.int64(buf[p + 8]) << 8) | (np.int64(buf[p + 9]) << 16)
        header = _HEADER_V2
        flen = _HEADER_V2 + length + 2
        if buf[p + 2] & _SIGNED:
            flen += _SIGNATURE
    elif stx == STX_V1:
        if p + _HEADER_V1 > n:
            return INCOMPLETE, 0, -1
        length = np.int64(buf[p + 1])
        msgid = np.int64(buf[p + 5])
        header = _HEADER_V1
        flen = _HEADER_V1 + length + 2
    else:
        return NO_MAGIC, 0, -1
    if msgid >= known.shape[0] or not known[msgid]:
        return UNKNOWN_ID, flen, msgid
    if p + flen > n:
        return INCOMPLETE, flen, msgid
    crc = 0xFFFF
    end = p + header + length
    for k in range(p + 1, end):
        crc = _crc_accumulate(np.int64(buf[k]), crc)
    crc = _crc_accumulate(np.int64(crc_extra[msgid]), crc)
    if (np.int64(buf[end]) | (np.int64(buf[end + 1]) << 8)) != crc:
        return BAD_CRC, flen, msgid
    return VALID, flen, msgid


@njit(cache=True, nogil=True, inline="always")
def _stamp_at(buf: np.ndarray, i: int) -> int:
    t = np.int64(0)
    for b in range(_STAMP):
        t = (t << 8) | np.int64(buf[i + b])
    return t


@njit(cache=True, nogil=True)
def scan(
    buf: np.ndarray, known: np.ndarray, crc_extra: np.ndarray, wanted: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Find every valid record in a tlog buffer.

    Returns, for the valid frames whose msgid is `wanted`, in file order: record offsets,
    timestamps (µs), msgids and `meta` rows (sysid, compid, header length, payload length);
    then `counts[msgid]` of every valid frame, and `stats` = (bytes in valid records,
    bad CRCs, unknown ids, bytes of a cut-off last record, valid frames, records dropped for a
    damaged timestamp).
    """
    n = buf.shape[0]
    cap = n // (_STAMP + 8) + 1
    rec = np.empty(cap, np.int64)
    stamp = np.empty(cap, np.int64)
    ids = np.empty(cap, np.int32)
    meta = np.empty((cap, 4), np.int32)  # sysid, compid, payload offset delta, payload length
    counts = np.zeros(known.shape[0], np.int64)
    k = 0
    good_bytes = 0
    bad_crc = 0
    bad_time = 0
    unknown = 0
    frames = 0
    i = 0
    last_end = 0
    last_t = np.int64(0)
    have_ref = False
    in_sync = True
    # Where the record after a damaged one would start if the damaged one's length is right:
    # the scanner still slides through every byte in between (trusting no length), but a
    # damaged frame found there is counted too.
    expect = -1
    while i + _STAMP < n:
        if i == expect:
            in_sync = True
        outcome, flen, msgid = _frame_at(buf, i + _STAMP, known, crc_extra)
        if outcome == VALID:
            t = _stamp_at(buf, i)
            confirmed = have_ref and abs(t - last_t) <= _MAX_GAP_US
            if not confirmed:
                # The timestamp lies outside the CRC, and noise holds a CRC-valid MAVLink 1
                # frame every few MB: a time far from the last trusted one must be confirmed
                # by the next record, as a real clock jump is. Until a time is trusted (at
                # the start of a file) a record stands unless the next two agree against it.
                nxt = i + _STAMP + flen
                o2, flen2, _ = _frame_at(buf, nxt + _STAMP, known, crc_extra)
                confirmed = o2 == VALID and abs(_stamp_at(buf, nxt) - t) <= _MAX_GAP_US
                if have_ref:
                    odd = not confirmed
                else:
                    odd = False
                    if o2 == VALID and not confirmed:
                        nn = nxt + _STAMP + flen2
                        o3, _, _ = _frame_at(buf, nn + _STAMP, known, crc_extra)
                        odd = o3 == VALID and abs(_stamp_at(buf, nn) - _stamp_at(buf, nxt)) <= _MAX_GAP_US
                if odd:
                    if in_sync:
                        bad_time += 1
                        i = nxt
                        continue
                    outcome = NO_MAGIC
        if outcome == VALID:
            p = i + _STAMP
            if confirmed:
                last_t = t
                have_ref = True
            counts[msgid] += 1
            frames += 1
            good_bytes += _STAMP + flen
            if wanted[msgid]:
                rec[k] = i
                stamp[k] = t
                ids[k] = msgid
                if buf[p] == STX_V2:
                    meta[k, 0] = buf[p + 5]
                    meta[k, 1] = buf[p + 6]
                    meta[k, 2] = _HEADER_V2
                else:
                    meta[k, 0] = buf[p + 3]
                    meta[k, 1] = buf[p + 4]
                    meta[k, 2] = _HEADER_V1
                meta[k, 3] = buf[p + 1]
                k += 1
            i += _STAMP + flen
            last_end = i
            in_sync = True
            continue
        if in_sync:
            if outcome == BAD_CRC:
                bad_crc += 1
                expect = i + _STAMP + flen
            elif outcome == UNKNOWN_ID:
                unknown += 1
                expect = i + _STAMP + flen
        in_sync = False
        i += 1
    # What follows the last valid record is a cut-off record when it begins like one.
    tail = 0
    if last_end < n:
        outcome, flen, msgid = _frame_at(buf, last_end + _STAMP, known, crc_extra)
        if outcome == INCOMPLETE:
            tail = n - last_end
    stats = np.array([good_bytes, bad_crc, unknown, tail, frames, bad_time], np.int64)
    return rec[:k].copy(), stamp[:k].copy(), ids[:k].copy(), meta[:k].copy(), counts, stats


@njit(cache=True, nogil=True)
def gather(buf: np.ndarray, starts: np.ndarray, lengths: np.ndarray, width: int) -> np.ndarray:
    """Copy payloads into rows of `width` bytes, zero-padding MAVLink 2's truncated payloads."""
    out = np.zeros((starts.shape[0], width), np.uint8)
    for r in range(starts.shape[0]):
        m = min(np.int64(lengths[r]), width)
        s = starts[r]
        for c in range(m):
            out[r, c] = buf[s + c]
    return out
