"""A campaign's many files onto one timeline per vehicle: boot clocks placed, duplicates dropped.

The rules, in order:

1. **Boot clocks.** A DataFlash log with no GPS time (`time_base == "boot"`) is put on UTC by
   a tlog/MCAP of the same system id whose boot-clock span (`time_boot_ms`) overlaps its
   `TimeUS` span; with no such file, or several that disagree, it is refused with a message
   that says how to give `--time-offset`.
2. **Vehicles.** Files are one vehicle when the campaign file says so; otherwise when they
   are in the same folder and their vehicle has the same label before `@` (`sys1`, `ros2`,
   `csv`). The merged vehicle is named after its earliest file (`sys1@dive3.tlog`).
3. **Duplicates.** Within one vehicle, files are taken in order of samples (most first,
   then tlog, BlueOS MCAP, DataFlash, ROS 2 MCAP, CSV, then path); each keeps only its
   samples outside the time ranges (± `SEAM_NS`) of the files taken before it — so when a dive arrives
   twice (tlog and MCAP), one source serves each time range and no sample is counted twice.
   Two files that overlap in time but whose positions disagree (median more than
   `SAME_PLACE_M` apart) are two vehicles with the same id, not a duplicate: both are kept,
   each under its own name.
4. **Same content, wherever it is.** Across every input of one ingest, a sample whose vehicle
   label (before `@`), time, position, depth and values all equal a sample of another file is
   one sample: the same dive as tlog and as MCAP in two folders, a backup copy in a
   sub-folder. The copy from the file taken first (in the order of rule 3) is kept. Equal
   samples of one file stay (a bag can stamp two readings alike; the CSV adapter drops rows
   written twice itself).
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uwmarl_cli.errors import InputError
from uwmarl_cli.ingest.plausibility import distance_m
from uwmarl_cli.ingest.registry import FileResult
from uwmarl_cli.ingest.samples import constant_strings, equal_rows, selected_rows
from uwmarl_cli.ingest.streams import Streams

SAME_PLACE_M = 10.0
#: Columns that say where a sample came from, not what it is (rule 4 compares the rest).
_PROVENANCE = ("vehicle", "source_file", "position_source", "depth_source", "position_dt_ns")
#: How far past a kept file's first/last sample its time range reaches: two recorders' stamps of
#: one message differ by a little, while a dive split over files must lose nothing at the seam.
SEAM_NS = 50_000_000
FORMAT_RANK = {"tlog": 0, "blueos-mcap": 1, "dataflash": 2, "ros2-mcap": 3, "csv": 4}
_TIME_OFFSET_HELP = (
    "its TimeUS counts from boot and it has no GPS week/ms; give the UTC time of boot as "
    "`time_offset_s` (seconds since the Unix epoch), or ingest it with a tlog/MCAP of the same dive"
)


def place_boot_clocks(results: Sequence[FileResult], time_offset_given: bool) -> list[FileResult]:
    """Shift every boot-clock DataFlash result onto UTC through an overlapping MAVLink log; see rule 1."""
    clocks = [
        (r.path, sysid, clock) for r in results for sysid, clock in r.report.get("boot_clocks", {}).items()
    ]
    placed = []
    for result in results:
        if result.report.get("time_base") != "boot" or not result.streams or result.span_ns is None:
            placed.append(result)
            continue
        sysid = str(result.report.get("sysid"))
        start, end = result.span_ns
        matches = {
            (path, clock["utc_at_boot_ns"])
            for path, s, clock in clocks
            if s == sysid and clock["boot_span_ns"][0] <= end and start <= clock["boot_span_ns"][1]
        }
        offsets = sorted({offset for _, offset in matches})
        if not offsets or offsets[-1] - offsets[0] > 1_000_000_000:
            ambiguous = (
                f" (the overlapping {', '.join(sorted(str(p) for p, _ in matches))} disagree)"
                if offsets
                else ""
            )
            given = (
                ""
                if not time_offset_given
                else " `time_offset_s` was given but applies only when no GPS time is present;"
            )
            raise InputError(result.path, f"cannot put on UTC:{given} {_TIME_OFFSET_HELP}{ambiguous}")
        offset = int(np.median(offsets))
        placed.append(
            dataclasses.replace(
                result,
                streams=tuple(_shifted(s, offset) for s in result.streams),
                report={
                    **result.report,
                    "time_base": "boot_clock_of",
                    "placed_by": sorted(str(p) for p, _ in matches),
                },
                span_ns=(start + offset, end + offset),
            )
        )
    return placed


def _shifted(streams: Streams, offset_ns: int) -> Streams:
    def shift(frame: pd.DataFrame) -> pd.DataFrame:
        out = frame.copy()
        out["time_ns"] = out["time_ns"].astype(np.int64) + offset_ns
        return out

    return dataclasses.replace(
        streams,
        positions=shift(streams.positions),
        variables=shift(streams.variables),
        depths=shift(streams.depths),
        energy=shift(streams.energy),
    )


@dataclass(frozen=True)
class Piece:
    """The joined samples of one vehicle from one file, and what decides where it goes."""

    samples: pd.DataFrame
    path: Path
    format: str
    group: str  # files with the same group are one vehicle (rule 2)
    energy: pd.DataFrame  # the file's battery readings of this vehicle (`ENERGY_COLUMNS`)


def group_of(path: Path, vehicle: str, named: Mapping[Path, str]) -> str:
    """The vehicle group of a file's vehicle: the campaign's name for the file, else folder + label."""
    if path.resolve() in named:
        return named[path.resolve()]
    return f"{path.resolve().parent}/{vehicle.partition('@')[0]}"


def merge(
    pieces: Sequence[Piece], tolerance_ns: int, named: Mapping[Path, str]
) -> tuple[pd.DataFrame, dict[str, Any], dict[str, pd.DataFrame]]:
    """Merge the pieces onto one timeline per vehicle with no duplicated samples; rules 2 and 3.

    Returns the merged samples; a report: per vehicle, its files and the samples dropped as
    duplicates of another file's; and per vehicle the battery readings of all its files, in time
    order (a vehicle's last level is its latest file's, not its first file's).
    """
    by_group: dict[str, list[Piece]] = {}
    for piece in pieces:
        if len(piece.samples):
            by_group.setdefault(piece.group, []).append(piece)
    frames: list[pd.DataFrame] = []
    priority: list[tuple[int, int, str]] = []  # each frame's piece's place in rule 3's order
    report: dict[str, Any] = {}
    energy: dict[str, list[pd.DataFrame]] = {}
    for group, members in sorted(by_group.items()):
        # Each entry: (vehicle name, claimed [start, end] ranges, kept pieces' samples)
        vehicles: list[tuple[str, list[tuple[int, int]], list[pd.DataFrame]]] = []
        order = sorted(members, key=_taken_before)
        earliest = min(
            members,
            key=lambda p: (int(p.samples["time_ns"].min()), FORMAT_RANK.get(p.format, 9), str(p.path)),
        )
        for piece in order:
            t = piece.samples["time_ns"].to_numpy(np.int64)
            home = None
            for vehicle in vehicles:
                overlap = _inside(t, vehicle[1])
                if not overlap.any() or _same_place(piece.samples[overlap], vehicle[2], tolerance_ns):
                    home = vehicle
                    break
            label = str(piece.samples["vehicle"].iloc[0])
            if home is None:
                # The first vehicle of a group carries the group's name; a second one with the same id, its own.
                taken = {v[0] for v in vehicles}
                first = group if piece.path.resolve() in named else str(earliest.samples["vehicle"].iloc[0])
                name = first if not vehicles else label if label not in taken else f"{label}+{len(vehicles)}"
                home = (name, [], [])
                vehicles.append(home)
            keep = ~_inside(t, home[1])
            kept = selected_rows(piece.samples, keep).assign(
                vehicle=constant_strings(home[0], int(keep.sum()))
            )
            if len(kept):
                home[2].append(kept)
                priority.append(_taken_before(piece))
                home[1].append((int(t.min()), int(t.max())))
            energy.setdefault(home[0], []).append(piece.energy)
            entry = report.setdefault(home[0], {"files": [], "duplicates_dropped": 0})
            entry["files"].append(str(piece.path))
            entry["duplicates_dropped"] += int((~keep).sum())
        for _, _, kept_frames in vehicles:
            frames.extend(kept_frames)
    merged = _drop_same_content(frames, priority, report)
    readings = {
        vehicle: pd.concat(found, ignore_index=True).sort_values("time_ns", kind="stable", ignore_index=True)
        for vehicle, found in energy.items()
    }
    return merged, report, readings


def _taken_before(piece: Piece) -> tuple[int, int, str]:
    """Rule 3's order: most samples first, then by format, then by path."""
    return (-len(piece.samples), FORMAT_RANK.get(piece.format, 9), str(piece.path))


def _drop_same_content(
    frames: list[pd.DataFrame], priority: list[tuple[int, int, str]], report: dict[str, Any]
) -> pd.DataFrame:
    """Concatenate the kept samples, dropping every repeat of a sample's content (rule 4); counts go to `report`."""
    if not frames:
        return pd.DataFrame()
    merged = pd.concat(frames, ignore_index=True)
    key = merged.drop(columns=[c for c in _PROVENANCE if c in merged.columns])
    # Each frame is one vehicle: its label (before `@`) as a number per row, not a string per row.
    labels = [str(f["vehicle"].iloc[0]).partition("@")[0] for f in frames]
    label_id = {label: i for i, label in enumerate(sorted(set(labels)))}
    key["vehicle"] = np.repeat(
        np.array([label_id[label] for label in labels], np.int32), [len(f) for f in frames]
    )
    rows, group = equal_rows(key)
    del key
    if not len(rows):
        return merged
    # Of equal rows, the one from the frame taken first is kept (in row order within it).
    rank = {p: r for r, p in enumerate(sorted(set(priority)))}
    row_rank = np.repeat([rank[p] for p in priority], [len(f) for f in frames])[rows]
    order = np.lexsort((rows, row_rank))
    groups, at = np.unique(group[order], return_index=True)
    owner = np.empty(int(groups.max()) + 1, np.int64)
    owner[groups] = rows[order[at]]
    first = np.arange(len(merged))
    first[rows] = owner[group]
    # Within one file, equal samples are the file's own (a bag can stamp two readings alike).
    file_id = {path: i for i, path in enumerate(sorted({p[2] for p in priority}))}
    row_file = np.repeat([file_id[p[2]] for p in priority], [len(f) for f in frames])
    repeat = row_file[first] != row_file
    if not repeat.any():
        return merged
    vehicle = merged["vehicle"].to_numpy(object)
    for (name, kept_as), n in Counter(zip(vehicle[repeat], vehicle[first[repeat]], strict=True)).items():
        entry = report[str(name)]
        entry["duplicates_dropped"] += n
        if kept_as != name:
            entry.setdefault("duplicates_of", {})[str(kept_as)] = n
    return merged[~repeat].reset_index(drop=True)


def _inside(t: np.ndarray, ranges: list[tuple[int, int]]) -> np.ndarray:
    inside = np.zeros(t.shape, np.bool_)
    for start, end in ranges:
        inside |= (t >= start - SEAM_NS) & (t <= end + SEAM_NS)
    return inside


def _same_place(candidate: pd.DataFrame, kept: list[pd.DataFrame], tolerance_ns: int) -> bool:
    """True when the candidate's positions match the kept samples' at the same times (rule 3)."""
    ref = pd.concat(kept, ignore_index=True).sort_values("time_ns", kind="stable")
    rt = ref["time_ns"].to_numpy(np.int64)
    ct = candidate["time_ns"].to_numpy(np.int64)
    idx = np.clip(np.searchsorted(rt, ct), 0, len(rt) - 1)
    prev = np.clip(idx - 1, 0, len(rt) - 1)
    idx = np.where(np.abs(rt[prev] - ct) < np.abs(rt[idx] - ct), prev, idx)
    close = np.abs(rt[idx] - ct) <= tolerance_ns
    if not close.any():
        return True  # nothing to compare within tolerance: the same vehicle's gap, not a second vehicle
    distance = distance_m(
        candidate["lat_deg"].to_numpy()[close],
        candidate["lon_deg"].to_numpy()[close],
        ref["lat_deg"].to_numpy()[idx[close]],
        ref["lon_deg"].to_numpy()[idx[close]],
    )
    return bool(np.median(distance) <= SAME_PLACE_M)
