"""Damage done to a tlog on purpose: garbage between records and flipped bits, with where."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uwmarl_cli.mavlink.writer import EncodedTlog


@dataclass(frozen=True)
class Damage:
    """Where a tlog was damaged on purpose, in the damaged file's byte offsets."""

    garbage: tuple[tuple[int, int], ...]  # (offset, length) of bytes inserted between records
    flipped: tuple[tuple[int, str, int], ...]  # (record offset, message type, byte offset of the flipped bit)
    intact_frames: dict[str, int]  # valid frames left of each message type


def _garbage(rng: np.random.Generator, fake_header: bool) -> bytes:
    """Random bytes; with `fake_header`, a MAVLink 2 magic and a header that claims a long payload."""
    junk = rng.integers(0, 256, int(rng.integers(5, 40)), dtype=np.uint8).tobytes()
    if fake_header:
        # A reader that trusts this length would skip the real frames that follow.
        junk = junk[:3] + bytes([0xFD, 200, 0, 0, 7, 1, 1, 30, 0, 0]) + junk[3:]
    return junk


def damage_tlog(
    encoded: EncodedTlog, rng: np.random.Generator, garbage_blocks: int = 3, bit_flips: int = 2
) -> tuple[bytes, Damage]:
    """Insert garbage between records and flip one payload bit in a few frames, at places drawn from `rng`.

    Flips go only into types with at least 100 frames, so no type loses its only frames. The
    first garbage block carries a fake frame header.
    """
    n = len(encoded.offset)
    names, counts = np.unique(encoded.name, return_counts=True)
    common = np.isin(encoded.name, names[counts >= 100])
    flip_records = np.sort(rng.choice(np.flatnonzero(common), bit_flips, replace=False))
    garbage_before = np.sort(rng.choice(np.arange(1, n), garbage_blocks, replace=False))
    data = bytearray(encoded.data)
    flips = []
    for r in flip_records:
        header = 10 if data[encoded.offset[r] + 8] == 0xFD else 6
        payload_len = data[encoded.offset[r] + 9]
        at = int(encoded.offset[r]) + 8 + header + int(rng.integers(0, payload_len))
        data[at] ^= 1 << int(rng.integers(0, 8))
        flips.append((int(r), str(encoded.name[r]), at))
    out = bytearray()
    garbage = []
    cut = 0
    shift = np.zeros(n + 1, np.int64)  # bytes inserted before each record
    for i, r in enumerate(garbage_before):
        out += data[cut : encoded.offset[r]]
        junk = _garbage(rng, fake_header=i == 0)
        garbage.append((len(out), len(junk)))
        out += junk
        shift[r:] += len(junk)
        cut = int(encoded.offset[r])
    out += data[cut:]
    intact = encoded.frame_counts()
    for _, name, _ in flips:
        intact[name] -= 1
    flipped = tuple((int(encoded.offset[r] + shift[r]), name, at + int(shift[r])) for r, name, at in flips)
    return bytes(out), Damage(tuple(garbage), flipped, intact)
