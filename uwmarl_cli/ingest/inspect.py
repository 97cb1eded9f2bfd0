"""`uwmarl inspect`: what one log holds and what it lacks, before anyone ingests it."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from uwmarl_cli.ingest.options import IngestOptions
from uwmarl_cli.ingest.stage import damage_warnings, file_notes, read_file


@dataclass(frozen=True)
class LogSummary:
    """A log's time span, contents, per-vehicle sources and variables, and its problems."""

    path: Path
    format: str
    start_ns: int | None
    end_ns: int | None
    contents: dict[str, int]
    vehicles: dict[str, dict[str, Any]]
    problems: tuple[str, ...]
    damage: tuple[str, ...]
    hints: tuple[str, ...]
    since_boot: bool = False  # the span counts from the autopilot's boot, not from the Unix epoch
    notes: tuple[str, ...] = ()  # intact but unusual frames (the sender CRC quirk)


def inspect_log(path: Path, options: IngestOptions | None = None) -> LogSummary:
    """Summarise one log file; raises `InputError` when it is not a log uwmarl reads."""
    options = options or IngestOptions()
    result = read_file(path, options)
    vehicles: dict[str, dict[str, Any]] = {}
    for s in result.streams:
        vehicles[s.vehicle] = {
            "position_sources": {
                str(k): int(v) for k, v in s.positions["position_source"].value_counts().sort_index().items()
            },
            "variables": {
                c: int(s.variables[c].notna().sum()) for c in s.variables.columns if c != "time_ns"
            },
            "depth_sources": {
                str(k): int(v) for k, v in s.depths["depth_source"].value_counts().sort_index().items()
            },
            "notes": list(s.notes),
        }
    return LogSummary(
        path=path,
        format=result.format,
        start_ns=result.span_ns[0] if result.span_ns else None,
        end_ns=result.span_ns[1] if result.span_ns else None,
        contents=dict(sorted(result.contents.items())),
        vehicles=vehicles,
        problems=result.problems,
        damage=tuple(damage_warnings(result)),
        hints=result.hints,
        since_boot=result.report.get("time_base") == "boot",
        notes=tuple(file_notes(result)),
    )
