"""DataFlash `.BIN` logs: GPS/POS positions, the external pressure sensor (BARO instance 1 on ArduSub).

The reading itself lives in `uwmarl_cli.mavlink.dataflash` (the only importer of pymavlink);
this adapter picks the streams. `TimeUS` counts from boot: it goes onto UTC through the GPS
week/ms when the log has a GPS fix, else through `--time-offset` (UTC of boot), else it is
left on the boot clock for the ingest stage to place through an overlapping tlog/MCAP of the
same vehicle (`report["time_base"] == "boot"`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from uwmarl_cli.errors import OptionError
from uwmarl_cli.ingest.options import DATAFLASH_SOURCE, WATER_TEMPERATURE, IngestOptions, Variable
from uwmarl_cli.ingest.registry import FileResult
from uwmarl_cli.ingest.samples import constant_strings, depth_from_pressure_m, surface_hpa
from uwmarl_cli.ingest.streams import DEPTH_COLUMNS, ENERGY_COLUMNS, POSITION_COLUMNS, Streams, empty_frame
from uwmarl_cli.mavlink.dataflash import FMT_ID, HEAD, DataflashLog, boot_to_utc_ns, read_dataflash

#: On ArduSub, BARO instance 1 is the external Bar30: the water's pressure (Pa) and temperature (°C).
WATER_BARO = 1
BASE_TYPES = ("GPS", "POS", "BARO")



def _source(variable: Variable) -> tuple[str, int | None, str]:
    """(message, instance, column) of a variable; the default is the water temperature.

    Without an instance, a message's only instance is read; BARO's is instance 1 when the log
    has it (the external Bar30 on ArduSub, not the enclosure's barometer, instance 0); any other
    message with several instances must name one.
    """
    if variable.source is None:
        return "BARO", WATER_BARO, "Temp"
    match = DATAFLASH_SOURCE.match(variable.source.strip())
    if match is None:
        raise OptionError(
            "variable",
            repr(variable.source),
            "a DataFlash variable is MESSAGE.Column or MESSAGE[INSTANCE].Column, e.g. BARO.Temp "
            "(BARO instance 1, the water) or BARO[0].Temp",
        )
    message, instance, column = match[1], match[2], match[3]
    return message, None if instance is None else int(instance), column


def _instance(
    log: DataflashLog, message: str, instance: int | None, variable: Variable
) -> dict[str, np.ndarray] | None:
    """The rows of one instance of `message` (all rows when it has one instance), or None."""
    table = log.get(message)
    if table is None or "I" not in table:
        # Logs before instance columns (ArduPlane 3.8) write a message's first instance alone.
        return table if instance in (None, 0) else None
    ids = table["I"].astype(np.int64)
    if instance is None:
        found = np.unique(ids)
        if len(found) == 1:
            return table
        if message == "BARO" and WATER_BARO in found:
            instance = WATER_BARO
    if instance is None:
        raise OptionError(
            "variable",
            repr(variable.source),
            f"{log.path} has {message} instances {', '.join(str(i) for i in found)}; name one, "
            f"e.g. {message}[{found[0]}].{_source(variable)[2]}",
        )
    pick = ids == instance
    return {k: v[pick] for k, v in table.items()} if pick.any() else None


def _water_baro(log: DataflashLog) -> dict[str, np.ndarray] | None:
    return _instance(log, "BARO", WATER_BARO, WATER_TEMPERATURE)


def _positions(log: DataflashLog, offset_ns: int) -> pd.DataFrame:
    frames = []
    for rank, (name, source) in enumerate((("POS", "pos"), ("GPS", "gps"))):
        table = log.get(name)
        if table is None:
            continue
        good = (table["Lat"] != 0) | (table["Lng"] != 0)
        if name == "GPS":
            good &= table["Status"].astype(np.int64) >= 3
        n = int(good.sum())
        frames.append(
            pd.DataFrame(
                {
                    "time_ns": table["TimeUS"][good].astype(np.int64) * 1000 + offset_ns,
                    "lat_deg": table["Lat"][good].astype(np.float64),
                    "lon_deg": table["Lng"][good].astype(np.float64),
                    "position_source": constant_strings(source, n),
                    "position_rank": np.full(n, rank, np.int64),
                }
            )
        )
    frames = [f for f in frames if len(f)]
    return (
        pd.concat(frames, ignore_index=True) if frames else empty_frame((*POSITION_COLUMNS, "position_rank"))
    )


def _depths(log: DataflashLog, offset_ns: int, options: IngestOptions) -> pd.DataFrame:
    baro = _water_baro(log)
    if baro is None:
        return empty_frame(DEPTH_COLUMNS)
    hpa = baro["Press"].astype(np.float64) / 100.0
    return pd.DataFrame(
        {
            "time_ns": baro["TimeUS"].astype(np.int64) * 1000 + offset_ns,
            "depth_m": depth_from_pressure_m(hpa, surface_hpa(hpa, options), options.density_kg_m3),
            "depth_source": constant_strings("baro1", len(hpa)),
        }
    )


def read_variables(
    log: DataflashLog, options: IngestOptions, offset_ns: int = 0
) -> tuple[pd.DataFrame, list[str]]:
    """The variables' readings (`time_ns` + one column each, TimeUS + `offset_ns`) and what is missing."""
    frames = []
    missing = []
    for variable in options.variables:
        message, instance, column = _source(variable)
        table = _instance(log, message, instance, variable)
        if table is None or column not in table:
            what = (
                f"BARO instance {WATER_BARO} (the external pressure sensor)"
                if variable.source is None
                else variable.source
            )
            missing.append(f"no {what} for {variable.column}")
            continue
        frames.append(
            pd.DataFrame(
                {
                    "time_ns": table["TimeUS"].astype(np.int64) * 1000 + offset_ns,
                    variable.column: table[column].astype(np.float64) * variable.scale,
                }
            )
        )
    columns = ["time_ns", *(v.column for v in options.variables)]
    if not frames:
        empty = pd.DataFrame({c: pd.Series(dtype="int64" if c == "time_ns" else "float64") for c in columns})
        return empty, missing
    return pd.concat(frames, ignore_index=True).reindex(columns=columns), missing


class DataflashAdapter:
    """ArduPilot DataFlash logs (`.BIN`), as the autopilot writes them to its SD card."""

    name = "dataflash"

    def sniff(self, path: Path, head: bytes) -> bool:
        """A DataFlash log starts with the FMT record that describes FMT itself."""
        return head[:3] == HEAD + bytes([FMT_ID])

    def read(self, path: Path, options: IngestOptions) -> FileResult:
        """Read positions, BARO and the variables; put TimeUS on UTC where the log or options allow."""
        types = {*BASE_TYPES, *(_source(v)[0] for v in options.variables)}
        log = read_dataflash(path, types)
        boot_utc = boot_to_utc_ns(log.get("GPS"))
        time_base = "gps"
        if boot_utc is None and options.time_offset_s is not None:
            boot_utc, time_base = round(options.time_offset_s * 1e9), "time_offset"
        if boot_utc is None:
            time_base = "boot"
        offset = boot_utc or 0
        sysid = int(log.parameters.get("SYSID_THISMAV", 1))
        vehicle = f"sys{sysid}@{path.name}"
        positions = _positions(log, offset)
        variables, missing = read_variables(log, options, offset)
        lacks = []
        if positions.empty:
            lacks.append("no position (no GPS with a 3D fix, no POS)")
        if variables.empty:
            lacks.append(f"no variable ({'; '.join(missing)})")
        holds = ", ".join(f"{k} {v}" for k, v in sorted(log.counts.items()))
        problems = (
            [
                f"{vehicle}: {' and '.join(lacks)}; it holds {holds}; map a column with `variables` COLUMN=MESSAGE.Column"
            ]
            if lacks
            else []
        )
        streams: tuple[Streams, ...] = ()
        if not lacks:
            streams = (
                Streams(
                    vehicle=vehicle,
                    source_file=path.name,
                    positions=positions,
                    variables=variables,
                    depths=_depths(log, offset, options),
                    energy=empty_frame(ENERGY_COLUMNS),
                    notes=tuple(missing),
                ),
            )
        times = [int(t["TimeUS"].min()) * 1000 + offset for t in log.tables.values() if len(t["TimeUS"])]
        ends = [int(t["TimeUS"].max()) * 1000 + offset for t in log.tables.values() if len(t["TimeUS"])]
        return FileResult(
            path=path,
            format=self.name,
            streams=streams,
            report={
                "records": sum(log.counts.values()),
                "time_base": time_base,
                "sysid": sysid,
                "warnings": [log.damage] if log.damage else [],
            },
            contents=dict(log.counts),
            problems=tuple(problems),
            span_ns=(min(times), max(ends)) if times else None,
        )


ADAPTER = DataflashAdapter()
