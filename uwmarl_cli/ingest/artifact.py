"""`ingest.json`, the ingest report, as a typed record: what `ingest.stage` writes and every reader reads.

The report holds the stage's manifest (tool, version, parameters, inputs' hashes) and what the
reading found: the samples kept per vehicle, each file's damage and counts, timelines, quality
flags, skipped files, warnings and notes. A reader gets it through `IngestReport.read`, which
names the file and key of a damaged or hand-edited report.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from uwmarl_cli import manifest
from uwmarl_cli._fields import OMIT_NONE, decode_record, encode_record, read_fields
from uwmarl_cli.manifest import InputFile

#: What a reader of a missing or damaged report is told to do.
REREAD = "run `uwmarl ingest` first"


@dataclass(frozen=True)
class SkippedFile:
    """A file or folder that could not be read, and why."""

    path: str
    reason: str


@dataclass(frozen=True)
class FileEntry:
    """One log: its format, its reader's report (damage, frames, clocks), per-vehicle join counts
    and what was dropped from it."""

    path: str
    format: str
    report: dict[str, Any]
    vehicles: dict[str, dict[str, int]]
    frozen_fixes_dropped: dict[str, dict[str, int]] = field(default_factory=dict)
    implausible_dropped: dict[str, dict[str, int]] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class VehicleSummary:
    """A vehicle's samples kept, its last fix and, when its logs report them, its battery and energy."""

    samples: int
    first_time_ns: int
    last_time_ns: int
    last_lat_deg: float
    last_lon_deg: float
    position_sources: dict[str, int]
    depth_m_range: tuple[float, float] | None
    battery_remaining_pct: float | None = field(default=None, metadata=OMIT_NONE)
    energy_consumed_wh: float | None = field(default=None, metadata=OMIT_NONE)


@dataclass(frozen=True)
class IngestReport:
    """The ingest report: the stage's manifest and what reading the logs found."""

    tool: str
    version: str
    stage: str
    parameters: dict[str, Any]
    inputs: list[InputFile]
    variables: list[str]
    samples: int
    vehicles: dict[str, VehicleSummary]
    files: list[FileEntry]
    timelines: dict[str, Any] = field(default_factory=dict)
    qc: dict[str, Any] = field(default_factory=dict)
    far_positions_dropped: dict[str, Any] | None = None
    files_found: int = 0
    files_contributing: list[str] = field(default_factory=list)
    skipped_files: list[SkippedFile] = field(default_factory=list)
    ignored_files: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def to_json(self) -> str:
        """The report as the one JSON form every artifact uses (sorted keys, indented)."""
        return manifest.dumps(encode_record(self))

    @classmethod
    def from_json(cls, data: object, source: Path | str) -> IngestReport:
        """Build the report from JSON `data` read from `source`, checking every key."""
        return decode_record(cls, data, source, REREAD)

    @classmethod
    def read(cls, path: Path) -> IngestReport:
        """Read `ingest.json` at `path`; a missing, unreadable or mistyped report is an `ArtifactError` naming it."""
        return cls.from_json(read_fields(path, REREAD).value, path)
