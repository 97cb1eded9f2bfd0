from typing import Any

_Buffer = Any  # anything with the buffer protocol: bytes, bytearray, a contiguous numpy array

LOOKAHEAD: int

def scan(
    buf: _Buffer,
    known: _Buffer,
    crc_extra: _Buffer,
    full_length: _Buffer,
    wanted: _Buffer,
    origin: int,
    stop: int,
    state: _Buffer,
) -> tuple[bytearray, bytearray, bytearray, bytearray, bytearray, bytearray, bytearray]: ...
def gather(buf: _Buffer, starts: _Buffer, lengths: _Buffer, width: int) -> bytearray: ...
def crc_rows(rows: _Buffer, ends: _Buffer, crc_extra: int) -> bytearray: ...
