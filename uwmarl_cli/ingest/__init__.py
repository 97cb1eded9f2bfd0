"""Ingest: logs of every format into one samples table (docs/design.md §3–§4)."""

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from uwmarl_cli.ingest.inspect import LogSummary, inspect_log
    from uwmarl_cli.ingest.options import WATER_TEMPERATURE, IngestOptions, Variable, parse_variable
    from uwmarl_cli.ingest.registry import Adapter, FileResult, adapter_for, adapters
    from uwmarl_cli.ingest.samples import SCHEMA, JoinCounts, join
    from uwmarl_cli.ingest.stage import (
        IngestResult,
        Skipped,
        collect_inputs,
        collect_logs,
        expected_manifest,
        ingest,
        read_file,
        read_samples,
        sample_columns,
    )
    from uwmarl_cli.ingest.streams import Streams
else:
    from uwmarl_cli._lazy import exports

    __getattr__, __dir__ = exports(__name__, __file__)

__all__ = [
    "SCHEMA",
    "WATER_TEMPERATURE",
    "Adapter",
    "FileResult",
    "IngestOptions",
    "IngestResult",
    "JoinCounts",
    "LogSummary",
    "Skipped",
    "Streams",
    "Variable",
    "adapter_for",
    "adapters",
    "collect_inputs",
    "collect_logs",
    "expected_manifest",
    "ingest",
    "inspect_log",
    "join",
    "parse_variable",
    "read_file",
    "read_samples",
    "sample_columns",
]
