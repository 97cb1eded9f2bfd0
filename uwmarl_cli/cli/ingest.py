"""`uwmarl ingest` and `uwmarl inspect`."""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Mapping
from inspect import Parameter, signature
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from uwmarl_cli.cli._common import FIELDS, SchedulerOption, in_flags
from uwmarl_cli.cli._memory import return_freed_memory
from uwmarl_cli.errors import ConfigError
from uwmarl_cli.ingest.options import IngestOptions, parse_variable

if TYPE_CHECKING:
    from uwmarl_cli.ingest import LogSummary

#: The defaults the flags below show and fall back to: the library's own.
_INGEST = IngestOptions()

VariableOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--variable",
        help="Variable to read: temperature_c (default), SOURCE or COLUMN=SOURCE, "
        "e.g. do_mg_l=NAMED_VALUE_FLOAT:DO. Repeat for several.",
    ),
]


ToleranceOpt = Annotated[
    float,
    typer.Option("--tolerance-s", help="Join a reading to a position fix at most this far away in time (s)."),
]
WaterOpt = Annotated[
    str, typer.Option("--water", help="Water density for depth from pressure: fresh or sea.")
]
SurfacePressureOpt = Annotated[
    float | None,
    typer.Option(
        "--surface-pressure-hpa", help="Surface pressure (hPa); default: the lowest reading of each log."
    ),
]
PositionTopicOpt = Annotated[
    str | None,
    typer.Option(
        "--position-topic", help="ROS 2 bags: the sensor_msgs/NavSatFix topic to use when there are several."
    ),
]
TimeOffsetOpt = Annotated[
    float | None,
    typer.Option(
        "--time-offset", help="DataFlash logs without GPS time: UTC at boot, in seconds since the Unix epoch."
    ),
]
CsvColumnOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--csv-column",
        help="CSV column by header name: KEY=NAME, KEY one of time, date, lat, lon, depth, vehicle. Repeat.",
    ),
]
CsvDelimiterOpt = Annotated[
    str | None,
    typer.Option(
        "--csv-delimiter",
        help="CSV field delimiter: , ; or tab (default: the one that splits the first lines evenly).",
    ),
]
CsvTimeFormatOpt = Annotated[
    str | None,
    typer.Option(
        "--csv-time-format",
        help="CSV text times in this strftime form, e.g. '%d/%m/%Y %H:%M:%S.%f' (default ISO 8601).",
    ),
]
CsvTimezoneOpt = Annotated[
    str,
    typer.Option(
        "--csv-timezone",
        help="CSV text times without a zone are in this one (QGroundControl's CSVs: local time).",
    ),
]
QcLimitsOpt = Annotated[
    Path | None,
    typer.Option(
        "--qc-limits",
        help="TOML file of QARTOD limits per variable ([COLUMN] tables of QcLimits keys; default: water temperature's).",
        dir_okay=False,
    ),
]
StrictOpt = Annotated[
    bool, typer.Option("--strict", help="Fail on any damage or dropped data instead of reporting it.")
]

#: The ingest flags `ingest` and `run` share, as the parameters `takes_ingest_flags` gives them.
_FLAG_PARAMETERS = tuple(
    Parameter(name, Parameter.KEYWORD_ONLY, annotation=kind, default=default)
    for name, kind, default in (
        ("variable", VariableOpt, None),
        ("tolerance_s", ToleranceOpt, _INGEST.tolerance_s),
        ("water", WaterOpt, _INGEST.water),
        ("surface_pressure_hpa", SurfacePressureOpt, None),
        ("position_topic", PositionTopicOpt, None),
        ("time_offset", TimeOffsetOpt, None),
        ("csv_column", CsvColumnOpt, None),
        ("csv_delimiter", CsvDelimiterOpt, None),
        ("csv_time_format", CsvTimeFormatOpt, None),
        ("csv_timezone", CsvTimezoneOpt, _INGEST.csv_timezone),
        ("qc_limits", QcLimitsOpt, None),
        ("strict", StrictOpt, _INGEST.strict),
    )
)
#: The parameters of the ingest flags, by name.
INGEST_FLAGS = tuple(p.name for p in _FLAG_PARAMETERS)


def takes_ingest_flags(command: Callable[..., None]) -> Callable[..., None]:
    """Give `command` the ingest flags after its own parameters, declared once for every command
    that ingests; the command reads them from its context's `params` (`ingest_options`, `given_flags`)."""
    own = signature(command, eval_str=True)

    @functools.wraps(command)
    def wrapper(*args: Any, **kwargs: Any) -> None:
        for name in INGEST_FLAGS:
            kwargs.pop(name, None)
        command(*args, **kwargs)

    wrapper.__signature__ = own.replace(  # type: ignore[attr-defined]
        parameters=[*own.parameters.values(), *_FLAG_PARAMETERS]
    )
    return wrapper


#: The flags whose value is an `IngestOptions` field as it is (the others are parsed first).
_PARSED = ("variable", "csv_column", "qc_limits")


def given_flags(ctx: typer.Context) -> list[str]:
    """The ingest flags the command line set (not left at their defaults), as `--flag` names."""
    return [
        f"--{name.replace('_', '-')}"
        for name in INGEST_FLAGS
        if name in ctx.params
        and (source := ctx.get_parameter_source(name)) is not None
        and source.name != "DEFAULT"
    ]


def ingest_options(params: Mapping[str, Any], **extra: Any) -> IngestOptions:
    """The ingest options of the command line's ingest flags (`params`: the command's parameters by name)."""
    from uwmarl_cli.ingest.qc import load_qc_limits

    variable = params.get("variable")
    variables = tuple(parse_variable(v) for v in variable) if variable else _INGEST.variables
    pairs = []
    for text in params.get("csv_column") or ():
        key, sep, name = text.partition("=")
        if not sep or not key.strip() or not name.strip():
            raise ConfigError(f"--csv-column {text!r}: expected KEY=NAME, e.g. time='GPS Time'")
        pairs.append((key.strip(), name.strip()))
    # A flag the command does not have keeps the library's default.
    given = {FIELDS.get(name, name): params[name] for name in INGEST_FLAGS if name in params and name not in _PARSED}
    if given.get("csv_delimiter") == "tab":
        given["csv_delimiter"] = "\t"
    if params.get("qc_limits") is not None:
        given["qc_limits"] = load_qc_limits(params["qc_limits"])
    return IngestOptions(variables=variables, csv_columns=tuple(pairs), **given, **extra)


@takes_ingest_flags
def ingest(
    ctx: typer.Context,
    logs: Annotated[
        list[Path], typer.Argument(help="Log files or folders (searched recursively), or one campaign.toml.")
    ],
    output: Annotated[Path, typer.Option("-o", "--output", help="Campaign folder to write.")],
    jobs: Annotated[int, typer.Option(help="Files read in parallel (processes).")] = _INGEST.jobs,
    scheduler: SchedulerOption = None,
) -> None:
    """Read logs (tlog, BlueOS/ROS 2 MCAP, DataFlash, CSV) or a campaign.toml into one samples table."""
    return_freed_memory()
    from rich.progress import BarColumn, DownloadColumn, Progress, TextColumn, TimeRemainingColumn

    from uwmarl_cli.campaign import Campaign, ingest_campaign, load_campaign
    from uwmarl_cli.cluster import parse_scheduler

    if len(logs) == 1 and logs[0].suffix == ".toml":
        if given := given_flags(ctx):
            raise ConfigError(
                f"{logs[0]}: give ingest options in the campaign file, not also on the command line ({given[0]})"
            )
        campaign = load_campaign(logs[0])
        # Where the files are read is the command line's to say over the campaign file's.
        options = campaign.options
        if jobs != 1:
            options = dataclasses.replace(options, jobs=jobs)
        if scheduler:
            options = dataclasses.replace(options, scheduler=parse_scheduler(scheduler))
        campaign = dataclasses.replace(campaign, options=options)
    else:
        options = ingest_options(ctx.params, jobs=jobs, scheduler=parse_scheduler(scheduler))
        campaign = Campaign(inputs=tuple(logs), options=options)
    with Progress(
        TextColumn("ingest"), BarColumn(), DownloadColumn(), TimeRemainingColumn(), transient=True, disable=True
    ) as bar:  # fmt: skip
        task = bar.add_task("ingest", total=None)

        def advance(_path: Path, size: int, total: int) -> None:
            # The inputs' size is known once they are found: show the bar only when it is worth it.
            if bar.disable and total >= (8 << 20):
                bar.disable = False
                bar.start()
            bar.update(task, total=total, advance=size)

        result = ingest_campaign(campaign, output, progress=advance)
    report = result.report
    contributing = len(report["files_contributing"])
    typer.echo(
        f"{report['samples']} samples from {contributing} of {report['files_found']} file(s) -> {output}"
    )
    for vehicle, info in report["vehicles"].items():
        sources = ", ".join(f"{k} {v}" for k, v in info["position_sources"].items())
        dropped = report["timelines"].get(vehicle, {}).get("duplicates_dropped", 0)
        duplicates = f"; {dropped} duplicate samples dropped" if dropped else ""
        typer.echo(f"  {vehicle}: {info['samples']} samples ({sources}){duplicates}")
    for column, flags in report["qc"].items():
        typer.echo(f"  {column} QC (QARTOD): " + ", ".join(f"{n} {flag}" for flag, n in flags.items()))
    for note in result.notes:
        typer.echo(f"note: {in_flags(note)}", err=True)
    for warning in result.warnings:
        typer.echo(f"warning: {in_flags(warning)}", err=True)


def inspect(
    log: Annotated[
        Path, typer.Argument(help="One log file, or a folder: every log in it (a bag folder: its bag).")
    ],
    variable: VariableOpt = None,
) -> None:
    """Print what a log holds: time span, message counts, position sources and variables."""
    from uwmarl_cli.ingest import collect_logs, inspect_log
    from uwmarl_cli.ingest.stage import skip_line

    options = ingest_options({"variable": variable})
    if not log.is_dir():
        _show(inspect_log(log, options))
        return
    logs, skipped = collect_logs([log])
    for path, _ in logs:
        _show(inspect_log(path, options))
    if skipped:
        typer.echo(skip_line(skipped, len(logs) + len(skipped)))


def _show(summary: LogSummary) -> None:
    """Print one log's summary."""
    import datetime as dt

    def when(ns: int | None) -> str:
        if ns is None:
            return "?"
        return dt.datetime.fromtimestamp(ns / 1e9, dt.UTC).isoformat(timespec="seconds")

    typer.echo(f"{summary.path} ({summary.format})")
    if summary.start_ns is not None and summary.end_ns is not None:
        span = (summary.end_ns - summary.start_ns) / 1e9
        if summary.since_boot:
            typer.echo(
                f"  time: {summary.start_ns / 1e9:.1f} s .. {summary.end_ns / 1e9:.1f} s since boot ({span:.1f} s); "
                "the log's clock is not on UTC: give --time-offset or ingest it with a tlog/MCAP of the same dive"
            )
        else:
            typer.echo(f"  time: {when(summary.start_ns)} .. {when(summary.end_ns)} ({span:.1f} s)")
    typer.echo("  contents: " + ", ".join(f"{k} {v}" for k, v in summary.contents.items()))
    for vehicle, info in summary.vehicles.items():
        typer.echo(f"  {vehicle}:")
        typer.echo("    position: " + ", ".join(f"{k} {v}" for k, v in info["position_sources"].items()))
        typer.echo("    variables: " + ", ".join(f"{k} {v}" for k, v in info["variables"].items()))
        if info["depth_sources"]:
            typer.echo("    depth: " + ", ".join(f"{k} {v}" for k, v in info["depth_sources"].items()))
        for note in info["notes"]:
            typer.echo(f"    missing: {in_flags(note)}")
    for problem in summary.problems:
        typer.echo(f"  missing: {in_flags(problem)}")
    for damage in summary.damage:
        typer.echo(f"  {in_flags(damage)}")
    for note in summary.notes:
        typer.echo(f"  {in_flags(note)}")
    if summary.hints:
        typer.echo("  other variables (--variable): " + ", ".join(summary.hints))
