"""Telemetry logs (QGroundControl/MAVProxy `.tlog`): MAVLink frames into per-vehicle streams."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from uwmarl_cli.ingest.mavlink_streams import mavlink_result, wanted_types
from uwmarl_cli.ingest.options import IngestOptions
from uwmarl_cli.ingest.registry import FileResult
from uwmarl_cli.mavlink import _scan
from uwmarl_cli.mavlink._dialect import ardupilotmega
from uwmarl_cli.mavlink.tlog import read_tlog


class TlogAdapter:
    """MAVLink 1/2 telemetry logs as QGroundControl, MAVProxy and BlueOS write them."""

    name = "tlog"

    def sniff(self, path: Path, head: bytes) -> bool:
        """A tlog holds at least one valid timestamped MAVLink frame in its first bytes."""
        dialect = ardupilotmega()
        buf = np.frombuffer(head, np.uint8)
        nothing = np.zeros_like(dialect.known)
        stats = _scan.scan(buf, dialect.known, dialect.crc_extra, dialect.full_length, nothing)[5]
        return bool(stats[4] > 0)

    def read(self, path: Path, options: IngestOptions) -> FileResult:
        """Decode the messages that carry position, depth, variables and energy, per system id."""
        tlog = read_tlog(path, wanted_types(options))
        report = dataclasses.asdict(tlog.report)
        return mavlink_result(path, self.name, tlog.messages, tlog.report.frames_by_type, report, options)


ADAPTER = TlogAdapter()
