"""Log adapters register here and are chosen by sniffing a file's first bytes, not by `if` chains."""

from __future__ import annotations

import importlib
import os
import stat
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from uwmarl_cli.errors import InputError, reading
from uwmarl_cli.ingest.options import IngestOptions
from uwmarl_cli.ingest.streams import Streams

HEAD_BYTES = 4096


@dataclass(frozen=True)
class FileResult:
    """Everything one log file yields: per-vehicle streams, the damage report, what it holds."""

    path: Path
    format: str
    streams: tuple[Streams, ...]
    report: dict[str, Any]
    contents: dict[str, int] = field(default_factory=dict)  # message type / topic -> count
    problems: tuple[str, ...] = ()  # why a vehicle or the file gave no samples
    hints: tuple[str, ...] = ()  # other variables the file could give (`--variable` sources)
    span_ns: tuple[int, int] | None = None  # first and last time in the file, UTC ns


class Adapter(Protocol):
    """One log format: recognise it from its first bytes, read it into streams."""

    name: str

    def sniff(self, path: Path, head: bytes) -> bool:
        """True when `head` (the file's first bytes) looks like this format."""
        ...

    def read(self, path: Path, options: IngestOptions) -> FileResult:
        """Read the file into per-vehicle streams; raise `InputError` when it cannot be read."""
        ...


#: Adapter modules, each exposing `ADAPTER`; tried in this order (the most specific sniff first).
ADAPTER_MODULES: list[str] = [
    "uwmarl_cli.ingest.blueos_mcap_adapter",
    "uwmarl_cli.ingest.ros2_mcap_adapter",
    "uwmarl_cli.ingest.dataflash_adapter",
    "uwmarl_cli.ingest.tlog_adapter",
    "uwmarl_cli.ingest.rosbag2_sqlite_adapter",
    "uwmarl_cli.ingest.csv_adapter",  # last: any text with a header row
]


def adapters() -> list[Adapter]:
    """Return the registered adapters, importing each module on first use."""
    return [importlib.import_module(m).ADAPTER for m in ADAPTER_MODULES]


NOT_A_LOG = "not a log format uwmarl reads"
_KINDS = ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))  # fmt: skip


def read_head(path: Path) -> bytes:
    """The first `HEAD_BYTES` of a regular file; FIFOs, devices and sockets are refused by name, never opened to wait.

    Raises:
        InputError: the path is missing, a dangling link, a folder, not a regular file or unreadable.
    """
    if path.is_symlink() and not path.exists():
        raise InputError(path, "a symbolic link whose target is gone")
    with reading(path):
        # O_NONBLOCK: opening a FIFO for reading would otherwise wait for a writer forever.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        try:
            mode = os.fstat(fd).st_mode
            if stat.S_ISDIR(mode):
                raise IsADirectoryError(path)
            if not stat.S_ISREG(mode):
                kind = next((name for test, name in _KINDS if test(mode)), "a special file")
                raise InputError(path, f"{kind}, not a regular file: uwmarl opens only regular files")
            return os.read(fd, HEAD_BYTES)
        finally:
            os.close(fd)


def sniff(path: Path, candidates: Sequence[Adapter] | None = None) -> Adapter | None:
    """Return the adapter that recognises `path`, or None when none does; `InputError` when it cannot be read."""
    head = read_head(path)
    if not head:
        raise InputError(path, "empty file")
    return next(
        (a for a in (candidates if candidates is not None else adapters()) if a.sniff(path, head)), None
    )


def adapter_for(path: Path, candidates: Sequence[Adapter] | None = None) -> Adapter:
    """Return the adapter that recognises `path`, or raise `InputError` naming the file."""
    adapter = sniff(path, candidates)
    if adapter is None:
        known = ", ".join(a.name for a in (candidates if candidates is not None else adapters()))
        raise InputError(path, f"{NOT_A_LOG} (it reads {known})")
    return adapter
