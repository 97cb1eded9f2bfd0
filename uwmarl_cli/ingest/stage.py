"""The ingest stage: a folder of logs in, one samples table and a report out."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import pandas as pd

from uwmarl_cli import layout, manifest
from uwmarl_cli._atomic import (
    MANIFEST_NAME,
    check_replaceable_dir,
    locked,
    sha256_file,
    write_bytes,
    write_with,
)
from uwmarl_cli._fields import encode_record
from uwmarl_cli.cluster import Cluster, connect, map_chunks
from uwmarl_cli.errors import ArtifactError, InputError, NoDataError, OptionError
from uwmarl_cli.ingest.artifact import FileEntry, IngestReport, SkippedFile, VehicleSummary
from uwmarl_cli.ingest.mavlink_streams import source_message
from uwmarl_cli.ingest.options import IngestOptions
from uwmarl_cli.ingest.plausibility import drop_far_positions, plausible_samples, positions_in_range
from uwmarl_cli.ingest.qc import flag_samples
from uwmarl_cli.ingest.quality import drop_frozen_fixes
from uwmarl_cli.ingest.registry import NOT_A_LOG, Adapter, FileResult, adapter_for, sniff
from uwmarl_cli.ingest.samples import (
    JoinCounts,
    check_schema,
    empty_samples,
    join,
    sort_samples,
    vehicle_runs,
)
from uwmarl_cli.ingest.timeline import Piece, group_of, merge, place_boot_clocks
from uwmarl_cli.manifest import Manifest

#: The variable that is the vehicle's depth plus its altitude above the bottom.
WATER_DEPTH = "water_depth_m"
#: Formats whose `water_depth_m` is read from an altimeter (`mavlink_streams.ALIASES`), not given.
MAVLINK_FORMATS = ("tlog", "blueos-mcap")
#: pyarrow's default row group length (`pq.write_table`'s).
_ROW_GROUP_ROWS = 1 << 20
#: Called as each file is read: (the file, its size in bytes, the size of every file to read).
ProgressCallback = Callable[[Path, int, int], None]


@dataclass(frozen=True)
class IngestResult:
    """What an ingest wrote and found; `report` is the JSON written to `ingest.json`."""

    campaign: Path
    samples: pd.DataFrame
    report: dict[str, Any]

    @property
    def warnings(self) -> list[str]:
        """Damage and data problems a user should read."""
        return list(self.report["warnings"])

    @property
    def notes(self) -> list[str]:
        """What was unusual but intact (e.g. the sender CRC quirk); never an error, even with `strict`."""
        return list(self.report["notes"])


@dataclass(frozen=True)
class Skipped:
    """An input that ingest did not read, and why (a note, an unreadable file, a FIFO, a failed read)."""

    path: Path
    reason: str


def collect_logs(paths: Sequence[Path]) -> tuple[list[tuple[Path, Adapter]], list[Skipped]]:
    """Expand folders recursively and sniff each file once; return ((file, its adapter)..., what was skipped).

    A file named on the command line must be a readable log; inside a folder, files that no
    adapter recognises (notes, videos), unreadable files and sub-folders, dangling links and
    special files (FIFOs, devices) are skipped with their reason; uwmarl's settings files (TOML) and
    a sub-folder that holds a uwmarl manifest (a campaign or stage folder, e.g. an earlier
    ingest's output) are left out.
    """
    chosen: dict[Path, tuple[Path, Adapter]] = {}
    skipped: list[Skipped] = []
    for path in paths:
        if not path.is_dir():
            # Raises with the file's name when it is not a log.
            chosen.setdefault(path.resolve(), (path, adapter_for(path)))
            continue
        found_files, unreadable = _walk(path)
        skipped.extend(unreadable)
        for found in found_files:
            try:
                adapter = sniff(found)
            except InputError as exc:
                skipped.append(Skipped(found, exc.problem))
                continue
            if adapter is None:
                # uwmarl's own settings (a campaign, fleet or QC limits file) kept with the logs are no news.
                if found.suffix.lower() != ".toml":
                    skipped.append(Skipped(found, NOT_A_LOG))
            else:
                # A file named twice (on its own and inside a folder given too) is read once.
                chosen.setdefault(found.resolve(), (found, adapter))
    # A rosbag2 bag's metadata.yaml is read with its SQLite file: part of a log, not skipped.
    bags = {p.resolve().parent for p, a in chosen.values() if a.name == "rosbag2-sqlite"}
    skipped = [s for s in skipped if not (s.path.name == "metadata.yaml" and s.path.resolve().parent in bags)]
    if not chosen:
        names = ", ".join(shown(p) for p in paths)
        why = f" ({skip_line(skipped, len(skipped))})" if skipped else ""
        raise InputError(names, f"no log file uwmarl can read was found{why}")
    return list(chosen.values()), skipped


def collect_inputs(paths: Sequence[Path]) -> tuple[list[Path], list[Skipped]]:
    """The files `collect_logs` would read, and those it skips (what ingest records as its inputs)."""
    logs, skipped = collect_logs(paths)
    return [p for p, _ in logs], skipped


def shown(path: str | Path) -> str:
    """A path as text that any terminal, JSON or Parquet writer takes (bytes that are not UTF-8 escaped)."""
    return str(path).encode("utf-8", "backslashreplace").decode("utf-8")


def skip_line(skipped: Sequence[Skipped], found: int) -> str:
    """The count line of what was skipped: `2 of 14 files skipped: a.txt (not a log ...), b (a FIFO ...)`."""
    what = "; ".join(f"{shown(s.path)} ({s.reason})" for s in skipped)
    return f"{len(skipped)} of {found} file(s) skipped: {what}"


def _walk(root: Path) -> tuple[list[Path], list[Skipped]]:
    """Every visible file under `root`, sorted, leaving out the sub-folders uwmarl wrote; and the folders it cannot read."""
    files: list[Path] = []
    unreadable: list[Skipped] = []

    def refused(exc: OSError) -> None:
        unreadable.append(Skipped(Path(exc.filename), f"cannot read the folder ({exc.strerror or exc})"))

    for folder, subfolders, names in os.walk(root, onerror=refused):
        here = Path(folder)
        if here != root and _is_uwmarl_folder(here):
            subfolders.clear()
            continue
        subfolders[:] = [d for d in subfolders if not d.startswith(".")]
        files.extend(here / n for n in names if not n.startswith("."))
    return sorted(files), unreadable


def _is_uwmarl_folder(folder: Path) -> bool:
    if not (folder / MANIFEST_NAME).is_file():
        return False
    try:
        manifest.read(folder)
    except ArtifactError:
        return False  # someone else's manifest.json: the folder is data like any other
    return True


def read_file(path: Path, options: IngestOptions) -> FileResult:
    """Read one log with the adapter that recognises it."""
    return adapter_for(path).read(path, options)


def _read_all(
    logs: list[tuple[Path, Adapter]],
    options: IngestOptions,
    progress: ProgressCallback | None,
    named: set[Path],
    cluster: Cluster | None,
) -> tuple[list[FileResult], list[Skipped]]:
    """Read every log (here, in `options.jobs` processes or on `cluster`, one file per task).

    A log found in a folder that cannot be read is skipped with its reason, not fatal to the
    rest; a file `named` on the command line (or the only one) must be readable: its error is
    the ingest's.
    """
    sizes = [p.stat().st_size for p, _ in logs]
    total = sum(sizes)
    required = len(logs) == 1
    tasks = [(path, adapter, required or path.resolve() in named) for path, adapter in logs]

    def finished(index: int) -> None:
        if progress:
            progress(logs[index][0], sizes[index], total)

    outcomes = map_chunks(
        functools.partial(_read_log, options=options),
        tasks,
        cluster=cluster,
        jobs=options.jobs,
        progress=finished,
    )
    results = [r for r in outcomes if isinstance(r, FileResult)]
    failed = [
        Skipped(path, f"cannot be read: {e.problem}")
        for (path, _), e in zip(logs, outcomes, strict=True)
        if isinstance(e, InputError)
    ]
    return results, failed


def _read_log(task: tuple[Path, Adapter, bool], options: IngestOptions) -> FileResult | InputError:
    """Read one log of `_read_all`; its `InputError` is the value, unless the file must be read (then raised)."""
    path, adapter, required = task
    try:
        return adapter.read(path, options)
    except InputError as exc:
        if required:
            raise
        return exc


def _vehicle_summary(samples: pd.DataFrame, energy: Mapping[str, pd.DataFrame]) -> dict[str, VehicleSummary]:
    summary: dict[str, VehicleSummary] = {}
    for vehicle, start, stop in vehicle_runs(samples):
        rows = samples.iloc[start:stop]
        last = rows.iloc[-1]
        battery = consumed = None
        e = energy.get(str(vehicle))
        if e is not None and not e.empty:
            pct = e["battery_remaining_pct"].dropna()
            wh = e["energy_consumed_wh"].dropna()
            battery = float(pct.iloc[-1]) if len(pct) else None
            consumed = float(wh.iloc[-1]) if len(wh) else None
        summary[str(vehicle)] = VehicleSummary(
            samples=len(rows),
            first_time_ns=int(rows["time_ns"].iloc[0]),
            last_time_ns=int(last["time_ns"]),
            last_lat_deg=float(last["lat_deg"]),
            last_lon_deg=float(last["lon_deg"]),
            position_sources={
                str(k): int(v) for k, v in rows["position_source"].value_counts().sort_index().items()
            },
            depth_m_range=_range(rows["depth_m"]),
            battery_remaining_pct=battery,
            energy_consumed_wh=consumed,
        )
    return summary


def _range(values: pd.Series) -> tuple[float, float] | None:
    v = values.dropna()
    return (float(v.min()), float(v.max())) if len(v) else None


def damage_warnings(result: FileResult) -> list[str]:
    """One line saying what in a file was damaged and skipped, or nothing when it was clean."""
    r = result.report
    parts = []
    if r.get("bytes_skipped"):
        parts.append(f"{r['bytes_skipped']} bytes skipped")
    if r.get("bad_crc"):
        parts.append(f"{r['bad_crc']} frames with bad CRC")
    if r.get("bad_timestamps"):
        parts.append(f"{r['bad_timestamps']} records with a damaged timestamp")
    if r.get("unknown_ids"):
        parts.append(f"{r['unknown_ids']} frames of unknown message ids")
    if r.get("truncated_tail_bytes"):
        parts.append(f"cut off at the end ({r['truncated_tail_bytes']} bytes of a partial record)")
    parts.extend(str(w) for w in r.get("warnings", ()))
    return [f"{result.path}: damaged: {', '.join(parts)}"] if parts else []


def file_notes(result: FileResult) -> list[str]:
    """Lines about a file's intact but unusual frames (the sender CRC quirk): news, not damage."""
    quirk: dict[str, dict[str, int]] = result.report.get("sender_crc_quirk") or {}
    lines = []
    for sender, types in sorted(quirk.items()):
        what = ", ".join(f"{name} {n}" for name, n in sorted(types.items()))
        lines.append(
            f"{result.path}: sender CRC quirk: {sum(types.values())} frames from {sender} ({what}) read as "
            "intact: their CRC covers the payload before its trailing zeros were cut"
        )
    return lines


def ingest(
    inputs: Sequence[Path],
    output: Path,
    options: IngestOptions | None = None,
    progress: ProgressCallback | None = None,
    vehicle_names: Mapping[Path, str] | None = None,
) -> IngestResult:
    """Read every log under `inputs` into `output/samples.parquet` and `output/ingest.json`.

    Files are merged onto one timeline per vehicle with no duplicated samples (see
    `uwmarl_cli.ingest.timeline`); `vehicle_names` maps files to the vehicle a campaign file names.
    With `options.scheduler` the files are read on that Dask cluster, and the same bytes written.
    Raises `InputError`/`NoDataError` (nothing written) when no input yields a sample,
    `OptionError` (field `strict`) when `options.strict` and anything was damaged or left out,
    `OutputError` when `output` holds files uwmarl did not write, and `ClusterError` (before
    any file is read) when the cluster cannot be used.
    """
    check_replaceable_dir(output)
    with locked(output):  # a second writer of this campaign is told it is busy
        computed = compute(inputs, options or IngestOptions(), progress, vehicle_names)
        write(output, computed)
    return IngestResult(campaign=output, samples=computed.samples, report=encode_record(computed.report))


@dataclass(frozen=True, eq=False)
class IngestComputed:
    """What the ingest stage computed, ready to write: the samples, `ingest.json`, the manifest."""

    samples: pd.DataFrame
    report: IngestReport
    manifest: Manifest


def compute(
    inputs: Sequence[Path],
    options: IngestOptions,
    progress: ProgressCallback | None = None,
    vehicle_names: Mapping[Path, str] | None = None,
) -> IngestComputed:
    """Read, merge and check every log under `inputs`, writing nothing (the errors of `ingest`)."""
    variables = [v.column for v in options.variables]
    named = {Path(p).resolve(): v for p, v in (vehicle_names or {}).items()}
    read = _read_pieces(inputs, options, progress, named)
    files, skipped, pieces = read.files, read.skipped, read.pieces
    problems, damage, warnings, notes = read.problems, read.damage, read.warnings, read.notes
    merged, timelines, energy = merge(pieces, options.tolerance_ns, named)
    for vehicle, timeline in sorted(timelines.items()):
        for owner, n in sorted(timeline.get("duplicates_of", {}).items()):
            notes.append(
                f"{vehicle}: {n} samples dropped: the same vehicle, time and values were read as {owner}"
            )
    far = None
    if len(merged):
        merged, far = drop_far_positions(merged)
        if far is not None:
            warnings.append(far.warning())
    frames = [merged] if len(merged) else []
    samples = pd.concat(frames, ignore_index=True) if frames else empty_samples(variables)
    skips = [skip_line(skipped, read.files_found)] if skipped else []
    if samples.empty:
        raise NoDataError(
            ", ".join(shown(f) for f in files),
            "no samples: " + "; ".join([*(problems or ["no reading had a position"]), *damage, *skips]),
        )
    samples = sort_samples(samples)
    samples, qc_counts = flag_samples(samples, variables, dict(options.qc_limits))
    check_schema(samples, variables)
    warnings = [*skips, *warnings, *problems]
    if options.strict and warnings:
        raise OptionError(
            "strict", "True", warnings[0] + (f" (and {len(warnings) - 1} more)" if len(warnings) > 1 else "")
        )

    # What `expected_manifest` gives, on the files already sniffed (each input is sniffed once).
    stage_manifest = _stage_manifest(inputs, files, options, vehicle_names)
    report = IngestReport(
        tool=stage_manifest.tool,
        version=stage_manifest.version,
        stage=stage_manifest.stage,
        parameters=stage_manifest.parameters,
        inputs=list(stage_manifest.inputs),
        variables=variables,
        samples=len(samples),
        vehicles=_vehicle_summary(samples, energy),
        files=read.per_file,
        timelines=timelines,
        qc=qc_counts,
        far_positions_dropped=dataclasses.asdict(far) if far is not None else None,
        files_found=read.files_found,
        files_contributing=sorted({str(p.path) for p in pieces if len(p.samples)}),
        skipped_files=[SkippedFile(str(s.path), s.reason) for s in skipped],
        ignored_files=[str(s.path) for s in skipped if s.reason == NOT_A_LOG],
        warnings=warnings,
        notes=notes,
    )
    return IngestComputed(samples, report, stage_manifest)


@dataclass
class _Found:
    """What the read phase found: one piece per vehicle and file, and what each file said."""

    files: list[Path]
    files_found: int  # the logs and the files skipped
    skipped: list[Skipped]
    pieces: list[Piece] = dataclasses.field(default_factory=list)
    per_file: list[FileEntry] = dataclasses.field(default_factory=list)
    warnings: list[str] = dataclasses.field(default_factory=list)
    notes: list[str] = dataclasses.field(default_factory=list)
    problems: list[str] = dataclasses.field(default_factory=list)
    damage: list[str] = dataclasses.field(default_factory=list)  # for the error when nothing could be read


def _read_pieces(
    inputs: Sequence[Path], options: IngestOptions, progress: ProgressCallback | None, named: Mapping[Path, str]
) -> _Found:
    """Read every log and join each vehicle's streams into samples.

    The decoded streams are dropped when this returns, so what follows (the QC's libraries among
    it) runs beside the samples alone.
    """
    variables = [v.column for v in options.variables]
    with connect(options.scheduler) as cluster:
        logs, skipped = collect_logs(inputs)
        if logs and all(adapter.name in MAVLINK_FORMATS for _, adapter in logs):
            # Only MAVLink logs: a DataFlash source is a mistake here, not another format's variable.
            for variable in options.variables:
                source_message(variable)
        given = {p.resolve() for p in inputs if not p.is_dir()}
        read, failed = _read_all(logs, options, progress, given, cluster)
    files = [p for p, _ in logs]
    out = _Found(files, len(files) + len(skipped), skipped + failed)
    for result in place_boot_clocks(read, options.time_offset_s is not None):
        lines = damage_warnings(result)
        out.warnings.extend(lines)
        out.notes.extend(file_notes(result))
        # A lone file is already named by the error; several need each problem to say whose it is.
        out.problems.extend(p if len(files) == 1 else f"{result.path}: {p}" for p in result.problems)
        out.damage.extend(line.removeprefix(f"{result.path}: ") if len(files) == 1 else line for line in lines)
        joined: dict[str, JoinCounts] = {}
        frozen: dict[str, dict[str, int]] = {}
        dropped_implausible: dict[str, dict[str, int]] = {}
        for raw in result.streams:
            streams, dropped = drop_frozen_fixes(
                dataclasses.replace(raw, vehicle=shown(raw.vehicle), source_file=shown(raw.source_file))
            )
            if dropped:
                frozen[streams.vehicle] = dropped
                what = ", ".join(f"{n} {source}" for source, n in sorted(dropped.items()))
                out.warnings.append(
                    f"{result.path}: {streams.vehicle}: dropped frozen position fixes ({what}): "
                    "the same lat/lon for 10 s or more while the vehicle moved (a UGPS without lock)"
                )
            streams, off_globe = positions_in_range(streams)
            if off_globe:
                out.warnings.append(
                    f"{result.path}: {streams.vehicle}: {off_globe} position fixes dropped: "
                    "latitude beyond ±90° or longitude beyond ±180°"
                )
            samples, counts = join(streams, options.tolerance_ns)
            if WATER_DEPTH in samples.columns and result.format in MAVLINK_FORMATS:
                # The bottom lies the altimeter's distance below the vehicle.
                samples[WATER_DEPTH] = samples[WATER_DEPTH] + samples["depth_m"]
            samples, implausible = plausible_samples(samples, variables, result.path)
            if implausible:
                what = ", ".join(f"{n} with an impossible {c}" for c, n in sorted(implausible.items()))
                out.warnings.append(f"{result.path}: {streams.vehicle}: samples dropped: {what}")
                dropped_implausible[streams.vehicle] = implausible
            out.pieces.append(
                Piece(
                    samples,
                    result.path,
                    result.format,
                    group_of(result.path, streams.vehicle, named),
                    streams.energy,
                )
            )
            joined[streams.vehicle] = counts
            if counts.no_position:
                out.warnings.append(
                    f"{result.path}: {streams.vehicle}: {counts.no_position} of {counts.readings} readings "
                    f"dropped: no position within {options.tolerance_s:g} s"
                )
        out.per_file.append(
            FileEntry(
                path=str(result.path),
                format=result.format,
                report=result.report,
                vehicles={v: vars(c) for v, c in joined.items()},
                frozen_fixes_dropped=frozen,
                implausible_dropped=dropped_implausible,
                problems=list(result.problems),
            )
        )
    return out


def write(output: Path, computed: IngestComputed) -> None:
    """Write `samples.parquet`, `ingest.json` and the manifest of `computed` into the campaign folder `output`."""
    check_replaceable_dir(output)
    output.mkdir(parents=True, exist_ok=True)
    stage_manifest = computed.manifest
    # The campaign root holds other stages' folders, so it cannot be swapped as a whole. The
    # manifest is replaced first by one that vouches for no output, and written last with the
    # hash of each file: an interrupted re-ingest never leaves new samples under an old manifest.
    manifest.write(output, dataclasses.replace(stage_manifest, outputs={}))
    write_with(output / layout.SAMPLES, functools.partial(_write_parquet, computed.samples, stage_manifest))
    report_bytes = computed.report.to_json().encode()
    write_bytes(output / layout.INGEST_REPORT, report_bytes)
    outputs = {
        layout.SAMPLES: sha256_file(output / layout.SAMPLES),
        layout.INGEST_REPORT: hashlib.sha256(report_bytes).hexdigest(),
    }
    manifest.write(output, dataclasses.replace(stage_manifest, outputs=outputs))


def expected_manifest(
    inputs: Sequence[Path],
    options: IngestOptions | None = None,
    vehicle_names: Mapping[Path, str] | None = None,
) -> Manifest:
    """The manifest `ingest` records for `inputs` and `options` on the files as they are now.

    Input paths and the files a campaign file names are recorded relative to the inputs' common
    folder, so a moved field-season folder still matches. The written manifest adds `outputs`.
    """
    files, _ = collect_inputs(inputs)
    return _stage_manifest(inputs, files, options or IngestOptions(), vehicle_names)


def _stage_manifest(
    inputs: Sequence[Path],
    files: Sequence[Path],
    options: IngestOptions,
    vehicle_names: Mapping[Path, str] | None,
) -> Manifest:
    """The ingest manifest of `files`, the logs `collect_logs(inputs)` found."""
    root = _common_root(inputs)
    named = sorted((Path(p).resolve(), v) for p, v in (vehicle_names or {}).items())
    parameters = {
        **options.as_dict(),
        "vehicles": {Path(os.path.relpath(p, root)).as_posix(): v for p, v in named},
    }
    return manifest.build("ingest", parameters, files, base=root)


def _common_root(inputs: Sequence[Path]) -> Path:
    dirs = [p if p.is_dir() else p.parent for p in inputs]
    return Path(os.path.commonpath([d.resolve() for d in dirs]))


def _write_parquet(samples: pd.DataFrame, stage_manifest: Manifest, fh: BinaryIO) -> None:
    """Write the samples as zstd Parquet with the manifest in its metadata, one row group at a time.

    Row groups of pyarrow's default length give the bytes `pq.write_table` gives, while memory
    holds one group's Arrow copy, not the table's. Every column but the time is dictionary
    encoded: the time is unique per sample, so its dictionary would only cost memory (31 MB for
    180,000 samples) and size.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    schema = pa.Schema.from_pandas(samples, preserve_index=False)
    schema = schema.with_metadata(
        {**(schema.metadata or {}), b"uwmarl": stage_manifest.to_json().encode()}
    )
    dictionary = [name for name in schema.names if name != "time_ns"]
    with pq.ParquetWriter(fh, schema, compression="zstd", use_dictionary=dictionary) as writer:
        for start in range(0, len(samples), _ROW_GROUP_ROWS) or [0]:
            part = samples.iloc[start : start + _ROW_GROUP_ROWS]
            writer.write_table(pa.Table.from_pandas(part, schema=schema, preserve_index=False))


def sample_columns(campaign: Path) -> list[str]:
    """The columns of a campaign's samples table.

    Raises `ArtifactError` when ingest has not run, `InputError` when the file is not Parquet.
    """
    import pyarrow.parquet as pq

    path = campaign / layout.SAMPLES
    if not path.is_file():
        raise ArtifactError(f"{path}: no samples table; run `uwmarl ingest` first")
    try:
        return list(pq.read_schema(path).names)
    except (OSError, ValueError) as exc:
        raise InputError(path, f"not a readable parquet file ({exc})") from None


def read_samples(campaign: Path, columns: Sequence[str] | None = None) -> pd.DataFrame:
    """Read a campaign's samples table: every column, or only `columns`.

    Raises `ArtifactError` when ingest has not run, `InputError` when the file is not Parquet
    or lacks a column asked for.
    """
    import pyarrow.parquet as pq

    path = campaign / layout.SAMPLES
    names = sample_columns(campaign)
    missing = [c for c in columns or () if c not in names]
    if missing:
        raise InputError(path, f"missing column(s) {', '.join(missing)} of the samples table")
    try:
        return pq.read_table(path, columns=list(columns) if columns else None).to_pandas()
    except (OSError, ValueError) as exc:
        raise InputError(path, f"not a readable parquet file ({exc})") from None
