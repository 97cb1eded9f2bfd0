"""MAVLink-shaped logs (tlog, BlueOS MCAP): columnar message tables into per-vehicle streams.

Every source of MAVLink messages decodes into the same `MessageTable`s (one array per field,
per message type); this module is the one place that decides, from those tables, which
position, depth, variable and energy streams a vehicle gets.
"""

from __future__ import annotations

import contextlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uwmarl_cli.errors import OptionError
from uwmarl_cli.ingest.options import DATAFLASH_SOURCE, IngestOptions, Variable
from uwmarl_cli.ingest.registry import FileResult
from uwmarl_cli.ingest.samples import constant_strings, depth_from_pressure_m, surface_hpa
from uwmarl_cli.ingest.streams import DEPTH_COLUMNS, ENERGY_COLUMNS, POSITION_COLUMNS, Streams, empty_frame
from uwmarl_cli.mavlink._dialect import ardupilotmega
from uwmarl_cli.mavlink.tlog import MessageTable
from uwmarl_cli.mavlink.units import UNITS

#: Decoded message tables by MAVLink message name.
Tables = Mapping[str, MessageTable]

AUTOPILOT_COMPID = 1
GCS_SYSID = 255
NAMED_VALUE = "NAMED_VALUE_FLOAT"
#: The external Bar30 on a BlueROV2 reports the water temperature (cdegC) and pressure (hPa).
WATER_MESSAGE = "SCALED_PRESSURE2"
#: Altimeters: DISTANCE_SENSOR facing down (MAV_SENSOR_ROTATION_PITCH_270), e.g. the Ping sonar.
ALTIMETER = ("DISTANCE_SENSOR", "current_distance")
DOWNWARD = 25
#: Variables named by what they are rather than where a MAVLink log keeps them.
ALIASES = {"altitude_m": ALTIMETER, "water_depth_m": ALTIMETER}
BASE_TYPES = (
    "GLOBAL_POSITION_INT",
    "GPS_RAW_INT",
    "LOCAL_POSITION_NED",
    "GPS_GLOBAL_ORIGIN",
    WATER_MESSAGE,
    "BATTERY_STATUS",
    "SYS_STATUS",
    NAMED_VALUE,
)


_SUFFIXES = {suffix for _, suffix, _ in UNITS.values()}


class ForeignSource(OptionError):
    """A variable's source names a DataFlash message (`BARO[0].Temp`) that MAVLink does not have.

    In an ingest that also reads DataFlash logs it is theirs: a MAVLink log (e.g. the tlog that
    gives a BIN its UTC time) simply holds none of it. Raised only when no input could hold it.
    """



def source_message(variable: Variable) -> tuple[str, str, float, str | None]:
    """Resolve a variable to (message, field, scale to the stored unit, NAMED_VALUE_FLOAT name or None).

    A field with a unit in `UNITS` is converted (SCALED_PRESSURE2.temperature: cdegC to °C);
    a column whose unit suffix says otherwise (`_m` for a temperature) is refused.
    """
    if variable.source is None:
        return WATER_MESSAGE, "temperature", 0.01 * variable.scale, None
    if variable.source in ALIASES:
        message, fieldname = ALIASES[variable.source]
        return message, fieldname, 0.01 * variable.scale, None
    message, colon, name = variable.source.partition(":")
    if colon:
        if message.upper() != NAMED_VALUE:
            raise OptionError("variable", repr(variable.source), f"only {NAMED_VALUE}:NAME takes a name")
        return NAMED_VALUE, "value", variable.scale, name
    message, dot, fieldname = variable.source.partition(".")
    dialect = ardupilotmega()
    try:
        layout = dialect.layout(message)
    except KeyError:
        if DATAFLASH_SOURCE.match(variable.source):
            raise ForeignSource(
                "variable",
                repr(variable.source),
                f"no MAVLink message {message!r}; a DataFlash message is read from the autopilot's .BIN log, "
                "so give that log too",
            ) from None
        raise OptionError("variable", repr(variable.source), f"no MAVLink message {message!r}") from None
    names = layout.dtype.names or ()
    if not dot or fieldname not in names or layout.dtype[fieldname].shape:
        fields = ", ".join(n for n in names if not layout.dtype[n].shape)
        raise OptionError("variable", repr(variable.source), f"{message} has the scalar fields {fields}")
    unit = layout.units.get(fieldname)
    stored, suffix, factor = UNITS.get(unit or "", (unit or "", "", 1.0))
    claimed = next(
        (s for s in sorted(_SUFFIXES, key=len, reverse=True) if variable.column.endswith(f"_{s}")), None
    )
    if claimed is not None and claimed != suffix:
        raise OptionError(
            "variable",
            f"{variable.column}={variable.source}",
            f"{layout.name}.{fieldname} is in {unit or 'no unit'}{f', stored in {stored}' if suffix else ''}; "
            f"the column's suffix _{claimed} says otherwise"
            + (f" (name it e.g. {variable.column.removesuffix('_' + claimed)}_{suffix})" if suffix else ""),
        )
    return layout.name, fieldname, factor * variable.scale, None


def _one_component(table: MessageTable | None, sysid: int) -> MessageTable | None:
    """The rows of `sysid`, from the autopilot component when it sends the type, else the busiest."""
    if table is None:
        return None
    mine = table.where(table.sysid == sysid)
    if len(mine) == 0:
        return None
    compids, counts = np.unique(mine.compid, return_counts=True)
    compid = AUTOPILOT_COMPID if AUTOPILOT_COMPID in compids else int(compids[np.argmax(counts)])
    return mine.where(mine.compid == compid)


def _ns(table: MessageTable) -> np.ndarray:
    return table.time_us.astype(np.int64) * 1000


def _positions(tables: Tables, sysid: int) -> tuple[pd.DataFrame, list[str]]:
    """Valid fixes in order of preference, and a sentence per source that gave none."""
    frames: list[pd.DataFrame] = []
    missing: list[str] = []

    def add(rank: int, source: str, t: np.ndarray, lat: np.ndarray, lon: np.ndarray) -> None:
        frames.append(
            pd.DataFrame(
                {
                    "time_ns": t,
                    "lat_deg": lat,
                    "lon_deg": lon,
                    "position_source": constant_strings(source, len(t)),
                    "position_rank": np.full(len(t), rank, np.int64),
                }
            )
        )

    gpi = _one_component(tables.get("GLOBAL_POSITION_INT"), sysid)
    if gpi is None:
        missing.append("no GLOBAL_POSITION_INT")
    else:
        fix = (gpi["lat"] != 0) | (gpi["lon"] != 0)
        if fix.any():
            add(0, "global_position_int", _ns(gpi)[fix], gpi["lat"][fix] / 1e7, gpi["lon"][fix] / 1e7)
        else:
            missing.append("GLOBAL_POSITION_INT is all zeros (no fix)")
    gps = _one_component(tables.get("GPS_RAW_INT"), sysid)
    if gps is None:
        missing.append("no GPS_RAW_INT")
    else:
        fix = (gps["fix_type"] >= 3) & ((gps["lat"] != 0) | (gps["lon"] != 0))
        if fix.any():
            add(1, "gps_raw_int", _ns(gps)[fix], gps["lat"][fix] / 1e7, gps["lon"][fix] / 1e7)
        else:
            missing.append("GPS_RAW_INT has no 3D fix")
    ned = _one_component(tables.get("LOCAL_POSITION_NED"), sysid)
    origin = _one_component(tables.get("GPS_GLOBAL_ORIGIN"), sysid)
    if ned is None:
        missing.append("no LOCAL_POSITION_NED")
    elif origin is None:
        missing.append("LOCAL_POSITION_NED has no GPS_GLOBAL_ORIGIN to place it on the map")
    else:
        lat, lon = _place_ned(origin["latitude"][-1] / 1e7, origin["longitude"][-1] / 1e7, ned["x"], ned["y"])
        add(2, "local_ned+origin", _ns(ned), lat, lon)
    if not frames:
        return empty_frame((*POSITION_COLUMNS, "position_rank")), missing
    return pd.concat(frames, ignore_index=True), missing


def _place_ned(
    lat0: float, lon0: float, north_m: np.ndarray, east_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Map NED offsets from the EKF origin to lat/lon through an azimuthal equidistant projection."""
    from pyproj import Transformer

    aeqd = f"+proj=aeqd +lat_0={lat0} +lon_0={lon0} +datum=WGS84 +units=m +no_defs"
    to_ll = Transformer.from_crs(aeqd, "EPSG:4326", always_xy=True)
    lon, lat = to_ll.transform(np.asarray(east_m, np.float64), np.asarray(north_m, np.float64))
    return np.asarray(lat), np.asarray(lon)


def _depths(tables: Tables, sysid: int, options: IngestOptions) -> pd.DataFrame:
    press = _one_component(tables.get(WATER_MESSAGE), sysid)
    if press is not None:
        p = press["press_abs"].astype(np.float64)
        depth = depth_from_pressure_m(p, surface_hpa(p, options), options.density_kg_m3)
        source = "scaled_pressure2"
        t = _ns(press)
    else:
        ned = _one_component(tables.get("LOCAL_POSITION_NED"), sysid)
        if ned is None:
            return empty_frame(DEPTH_COLUMNS)
        depth = ned["z"].astype(np.float64)
        source = "local_ned_z"
        t = _ns(ned)
    return pd.DataFrame(
        {"time_ns": t, "depth_m": depth, "depth_source": constant_strings(source, len(t))}
    )


def _variables(tables: Tables, sysid: int, options: IngestOptions) -> tuple[pd.DataFrame, list[str]]:
    frames: list[pd.DataFrame] = []
    missing: list[str] = []
    for variable in options.variables:
        try:
            message, fieldname, scale, name = source_message(variable)
        except ForeignSource:
            missing.append(f"no {variable.source} for {variable.column} (a DataFlash message)")
            continue
        table = tables.get(message)
        if table is not None and variable.source in ALIASES:
            # Only a downward sensor's reading within its own range is the distance to the bottom,
            # whichever component sends it (the Ping sonar is not the autopilot).
            distance = table["current_distance"]
            table = table.where(
                (table["orientation"] == DOWNWARD)
                & (distance >= table["min_distance"])
                & (distance <= table["max_distance"])
            )
        table = _one_component(table, sysid)
        if table is not None and name is not None:
            names = np.char.rstrip(table["name"], b"\x00")
            table = table.where(names == name.encode())
        if table is None or len(table) == 0:
            what = f"{message}:{name}" if name else message
            missing.append(f"no {what} for {variable.column}")
            continue
        frames.append(
            pd.DataFrame(
                {"time_ns": _ns(table), variable.column: table[fieldname].astype(np.float64) * scale}
            )
        )
    columns = ["time_ns", *(v.column for v in options.variables)]
    if not frames:
        return pd.DataFrame(
            {c: pd.Series(dtype="int64" if c == "time_ns" else "float64") for c in columns}
        ), missing
    merged = pd.concat(frames, ignore_index=True).reindex(columns=columns)
    return merged, missing


def _energy(tables: Tables, sysid: int) -> pd.DataFrame:
    battery = _one_component(tables.get("BATTERY_STATUS"), sysid)
    if battery is not None:
        remaining = battery["battery_remaining"].astype(np.float64)
        consumed = battery["energy_consumed"].astype(np.float64)
        return pd.DataFrame(
            {
                "time_ns": _ns(battery),
                "battery_remaining_pct": np.where(remaining < 0, np.nan, remaining),
                # energy_consumed is in hJ; −1 means the autopilot does not know.
                "energy_consumed_wh": np.where(consumed < 0, np.nan, consumed * 100.0 / 3600.0),
            }
        )
    status = _one_component(tables.get("SYS_STATUS"), sysid)
    if status is None:
        return empty_frame(ENERGY_COLUMNS)
    remaining = status["battery_remaining"].astype(np.float64)
    return pd.DataFrame(
        {
            "time_ns": _ns(status),
            "battery_remaining_pct": np.where(remaining < 0, np.nan, remaining),
            "energy_consumed_wh": np.full(len(status), np.nan),
        }
    )


def _vehicle_sysids(tables: Tables) -> list[int]:
    ids: set[int] = set()
    for name in ("GLOBAL_POSITION_INT", "GPS_RAW_INT", "LOCAL_POSITION_NED", WATER_MESSAGE):
        table = tables.get(name)
        if table is not None:
            ids.update(int(s) for s in np.unique(table.sysid))
    ids.discard(GCS_SYSID)
    return sorted(ids)


def _span_ns(tables: Tables) -> tuple[int, int] | None:
    times = [t.time_us for t in tables.values() if len(t)]
    if not times:
        return None
    return int(min(t.min() for t in times)) * 1000, int(max(t.max() for t in times)) * 1000


def _hints(tables: Tables, contents: Mapping[str, int]) -> tuple[str, ...]:
    """The `--variable` sources this log offers besides the water temperature."""
    hints: list[str] = []
    named = tables.get(NAMED_VALUE)
    if named is not None:
        names = sorted({n.rstrip(b"\x00").decode("ascii", "replace") for n in np.unique(named["name"])})
        hints.extend(f"{NAMED_VALUE}:{n}" for n in names)
    if "SCALED_PRESSURE" in contents:
        hints.append("SCALED_PRESSURE.temperature (°C; internal barometer: enclosure air, not water)")
    return tuple(hints)


#: Messages that carry the autopilot's boot clock beside the log's UTC stamp.
_BOOT_CLOCK = ("SCALED_PRESSURE2", "GLOBAL_POSITION_INT")


def boot_clocks(tables: Tables) -> dict[str, dict[str, Any]]:
    """Per system id: UTC ns at boot (median of log time − time_boot_ms) and the boot-clock span covered.

    This is what puts a DataFlash log of the same vehicle and boot (TimeUS since boot) on UTC.
    """
    out: dict[str, dict[str, Any]] = {}
    for sysid in _vehicle_sysids(tables):
        offsets, boot = [], []
        for name in _BOOT_CLOCK:
            table = _one_component(tables.get(name), sysid)
            if table is not None and len(table):
                boot_ns = table["time_boot_ms"].astype(np.int64) * 1_000_000
                offsets.append(_ns(table) - boot_ns)
                boot.append(boot_ns)
        if offsets:
            every = np.concatenate(boot)
            out[str(sysid)] = {
                "utc_at_boot_ns": int(np.median(np.concatenate(offsets))),
                "boot_span_ns": [int(every.min()), int(every.max())],
            }
    return out


def wanted_types(options: IngestOptions) -> list[str]:
    """The MAVLink message types a reader must decode for these options, sorted."""
    types = set(BASE_TYPES)
    for variable in options.variables:
        with contextlib.suppress(ForeignSource):
            types.add(source_message(variable)[0])
    return sorted(types)


def mavlink_result(
    path: Path,
    format_name: str,
    tables: Tables,
    contents: Mapping[str, int],
    report: dict[str, Any],
    options: IngestOptions,
) -> FileResult:
    """Turn the decoded tables of one MAVLink-shaped file into per-vehicle streams and problems."""
    streams: list[Streams] = []
    problems: list[str] = []
    sysids = _vehicle_sysids(tables)
    for sysid in sysids:
        vehicle = f"sys{sysid}@{path.name}"
        positions, no_fix = _positions(tables, sysid)
        variables, no_var = _variables(tables, sysid, options)
        if positions.empty:
            problems.append(f"{vehicle}: no position fix ({'; '.join(no_fix)})")
        if variables.empty:
            problems.append(f"{vehicle}: no variable ({'; '.join(no_var)})")
        if positions.empty or variables.empty:
            continue
        streams.append(
            Streams(
                vehicle=vehicle,
                source_file=path.name,
                positions=positions,
                variables=variables,
                depths=_depths(tables, sysid, options),
                energy=_energy(tables, sysid),
                # A source that is there but unusable (all-zero fixes on a DVL vehicle) is news; an absent one is not.
                notes=(*(n for n in no_fix if not n.startswith("no ")), *no_var),
            )
        )
    if not sysids:
        problems.append("no vehicle sends position or SCALED_PRESSURE2 in this log")
    return FileResult(
        path=path,
        format=format_name,
        streams=tuple(streams),
        report={**report, "boot_clocks": boot_clocks(tables)},
        contents=dict(contents),
        problems=tuple(problems),
        hints=_hints(tables, contents),
        span_ns=_span_ns(tables),
    )
