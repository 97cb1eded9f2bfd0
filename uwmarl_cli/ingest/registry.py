"""Log adapters register here and are chosen by sniffing a file's first bytes, not by `if` chains."""

from __future__ import annotations

import importlib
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
    "uwmarl_cli.ingest.csv_adapter",  # last: any text with a header row
]


def adapters() -> list[Adapter]:
    """Return the registered adapters, importing each module on first use."""
    return [importlib.import_module(m).ADAPTER for m in ADAPTER_MODULES]


def adapter_for(path: Path, candidates: Sequence[Adapter] | None = None) -> Adapter:
    """Return the adapter that recognises `path`, or raise `InputError` naming the file."""
    with reading(path), path.open("rb") as fh:
        head = fh.read(HEAD_BYTES)
    if not head:
        raise InputError(path, "empty file")
    for adapter in candidates if candidates is not None else adapters():
        if adapter.sniff(path, head):
            return adapter
    known = ", ".join(a.name for a in (candidates if candidates is not None else adapters()))
    raise InputError(path, f"not a log format uwmarl reads (it reads {known})")
