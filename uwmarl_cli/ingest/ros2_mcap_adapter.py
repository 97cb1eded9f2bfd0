"""ROS 2 bags (rosbag2 MCAP, CDR) and every other MCAP: `sensor_msgs` position, temperature, pressure.

Positions come from a `sensor_msgs/msg/NavSatFix` topic (fixes with status ≥ 0), the water
temperature from a `sensor_msgs/msg/Temperature` topic, depth from a
`sensor_msgs/msg/FluidPressure` topic. When a bag holds several topics of a kind, the user
names one: `--position-topic /gps/fix`, `--variable temperature_c=/ctd/temperature:temperature`
(`TOPIC:FIELD`, a dotted field path into the message). Only the channels so chosen are
decoded, with mcap-ros2-support; times are each message's `log_time` (ns). An MCAP that
is not a ROS 2 bag, or holds nothing of this, is refused in one line that lists what it holds.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uwmarl_cli.errors import ConfigError, LogFormatError, OptionError
from uwmarl_cli.ingest import _mcap
from uwmarl_cli.ingest.options import IngestOptions, Variable
from uwmarl_cli.ingest.registry import FileResult, read_head
from uwmarl_cli.ingest.samples import constant_strings, depth_from_pressure_m, surface_hpa
from uwmarl_cli.ingest.streams import DEPTH_COLUMNS, ENERGY_COLUMNS, POSITION_COLUMNS, Streams, empty_frame

NAVSATFIX = "sensor_msgs/msg/NavSatFix"
TEMPERATURE = "sensor_msgs/msg/Temperature"
PRESSURE = "sensor_msgs/msg/FluidPressure"
#: The option that chooses among a bag's topics of a kind: its field, its value when it chose
#: none, and how a value names one (no option chooses a FluidPressure topic).
_CHOSEN_BY = {
    NAVSATFIX: ("position_topic", "None", "TOPIC"),
    TEMPERATURE: ("variable", "'temperature_c'", "temperature_c=TOPIC:FIELD"),
}
_FIELD = {TEMPERATURE: "temperature"}
_NO_FIX = -1  # sensor_msgs/NavSatStatus STATUS_NO_FIX


def describe(channels: Iterable[_mcap.Channel], counts: dict[str, int]) -> str:
    """One line naming what an MCAP holds: message types with their topics and counts."""
    groups: dict[str, list[str]] = {}
    for c in sorted(channels, key=lambda c: c.topic):
        kind = f"{c.schema_name or '(no schema)'} [{c.message_encoding}]"
        groups.setdefault(kind, []).append(c.topic)
    parts = []
    for kind, topics in sorted(groups.items()):
        shown = ", ".join(f"{t} ({counts.get(t, 0)})" for t in topics[:3])
        more = f" and {len(topics) - 3} more topics" if len(topics) > 3 else ""
        parts.append(f"{kind} on {shown}{more}")
    return "; ".join(parts) if parts else "no channels"


def _topics_of(channels: list[_mcap.Channel], datatype: str) -> list[str]:
    return sorted({c.topic for c in channels if c.schema_name == datatype})


def _pick(path: Path, channels: list[_mcap.Channel], datatype: str, given: str | None = None) -> str | None:
    """The topic of `datatype` to read: the one given (`position_topic`), the only one, or None when there is none."""
    topics = _topics_of(channels, datatype)
    if given is not None:
        if given not in {c.topic for c in channels}:
            raise OptionError(
                "position_topic",
                repr(given),
                f"not a topic of {path} (it has {', '.join(sorted({c.topic for c in channels}))})",
            )
        return given
    if len(topics) > 1:
        if datatype not in _CHOSEN_BY:
            raise ConfigError(f"{path}: several {datatype} topics ({', '.join(topics)})")
        field, unchosen, form = _CHOSEN_BY[datatype]
        raise OptionError(
            field, unchosen, f"{path} has several {datatype} topics ({', '.join(topics)}); name one as {form}"
        )
    return topics[0] if topics else None


def _variable_source(path: Path, variable: Variable, channels: list[_mcap.Channel]) -> tuple[str | None, str]:
    """(topic, dotted field) of a variable; topic None when the bag has none of the default kind."""
    if variable.source is None:
        return _pick(path, channels, TEMPERATURE), "temperature"
    topic, colon, fieldpath = (
        variable.source.rpartition(":") if ":" in variable.source else (variable.source, "", "")
    )
    if topic not in {c.topic for c in channels}:
        raise OptionError(
            "variable",
            repr(variable.source),
            f"{path} has no topic {topic!r} (a ROS 2 variable is TOPIC:FIELD, e.g. /ctd/temperature:temperature)",
        )
    if not colon:
        datatype = next(c.schema_name for c in channels if c.topic == topic)
        if datatype not in _FIELD:
            raise OptionError(
                "variable", repr(variable.source), f"{topic} is {datatype}; name the field as {topic}:FIELD"
            )
        fieldpath = _FIELD[datatype]
    return topic, fieldpath


def _field(message: Any, fieldpath: str, where: str) -> float:
    value = message
    for part in fieldpath.split("."):
        try:
            value = getattr(value, part)
        except AttributeError:
            raise ConfigError(f"{where}: the message has no field {fieldpath!r}") from None
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: field {fieldpath!r} is not a number") from None


class Ros2McapAdapter:
    """ROS 2 bags as rosbag2 records them in MCAP (CDR), and the refusal of any other MCAP."""

    name = "ros2-mcap"

    def sniff(self, path: Path, head: bytes) -> bool:
        """Any MCAP the BlueOS adapter did not take (it is tried first), or one a line-ending conversion damaged."""
        return head.startswith((_mcap.MAGIC, _mcap.MAGIC_LF))

    def read(self, path: Path, options: IngestOptions) -> FileResult:
        """Decode the chosen NavSatFix, variable and FluidPressure topics into one vehicle's streams."""
        if read_head(path).startswith(_mcap.MAGIC_LF):
            raise LogFormatError(
                path,
                "an MCAP whose magic lost its \\r: a text-mode copy or line-ending conversion changed the "
                "file (every CR LF became LF); copy it again in binary mode",
            )
        channels = _mcap.list_channels(path)
        chosen = choose_topics(path, channels, options)
        scan = _mcap.scan_mcap(path, lambda c: c.topic in chosen.wanted)
        decoded = _decode(path, scan)
        return bag_result(
            path,
            self.name,
            scan.channels.values(),
            scan.topic_counts(),
            decoded,
            chosen,
            options,
            scan.truncated,
        )


@dataclass(frozen=True)
class Topics:
    """The topics a ROS 2 bag is read from: position, pressure, each variable's (topic, field)."""

    position: str | None
    pressure: str | None
    sources: dict[str, tuple[str | None, str]]

    @property
    def wanted(self) -> set[str]:
        """Every topic to decode."""
        return {t for t in (self.position, self.pressure) if t} | {t for t, _ in self.sources.values() if t}


def choose_topics(path: Path, channels: list[_mcap.Channel], options: IngestOptions) -> Topics:
    """The topics to read: the ones the options name, else the only one of each kind."""
    return Topics(
        position=_pick(path, channels, NAVSATFIX, options.position_topic),
        pressure=_pick(path, channels, PRESSURE),
        sources={v.column: _variable_source(path, v, channels) for v in options.variables},
    )


def bag_result(
    path: Path,
    format_name: str,
    channels: Iterable[_mcap.Channel],
    counts: dict[str, int],
    decoded: dict[str, list[tuple[int, Any]]],
    topics: Topics,
    options: IngestOptions,
    truncated: str | None,
) -> FileResult:
    """One vehicle's streams from a ROS 2 bag's decoded messages (MCAP or SQLite storage alike)."""
    channels = list(channels)
    holds = describe(channels, counts)
    positions = _positions(decoded.get(topics.position or "", []))
    variables = _variables(decoded, topics.sources)
    lacks = []
    if positions.empty:
        lacks.append(
            f"no position ({f'no {NAVSATFIX} topic' if topics.position is None else f'{topics.position} has no fix'})"
        )
    if variables.empty:
        missing = ", ".join(c for c, (t, _) in topics.sources.items() if t is None) or "every variable"
        lacks.append(f"no variable ({missing}: no {TEMPERATURE} topic)")
    problems = (
        [
            f"{' and '.join(lacks)}; it holds {holds}; map them with `position_topic` TOPIC "
            "and `variables` COLUMN=TOPIC:FIELD"
        ]
        if lacks
        else []
    )
    streams: tuple[Streams, ...] = ()
    if not positions.empty and not variables.empty:
        streams = (
            Streams(
                vehicle=f"ros2@{path.name}",
                source_file=path.name,
                positions=positions,
                variables=variables,
                depths=_depths(decoded.get(topics.pressure or "", []), topics.pressure, options),
                energy=empty_frame(ENERGY_COLUMNS),
            ),
        )
    times = [t for rows in decoded.values() for t, _ in rows]
    return FileResult(
        path=path,
        format=format_name,
        streams=streams,
        report={
            "messages": sum(counts.values()),
            "topics": len(channels),
            "decoded": sum(len(v) for v in decoded.values()),
            "warnings": [truncated] if truncated else [],
        },
        contents=counts,
        problems=tuple(problems),
        span_ns=(min(times), max(times)) if times else None,
    )


def _decode(path: Path, scan: _mcap.McapScan) -> dict[str, list[tuple[int, Any]]]:
    """Decode the kept messages of each topic with mcap-ros2-support, in log-time order."""
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    factory = DecoderFactory()
    out: dict[str, list[tuple[int, Any]]] = {}
    for cid, rows in scan.messages.items():
        channel = scan.channels[cid]
        schema = Schema(
            id=cid, name=channel.schema_name, encoding=channel.schema_encoding, data=channel.schema_data
        )
        decoder = factory.decoder_for(channel.message_encoding, schema)
        if decoder is None:
            raise LogFormatError(
                path,
                f"topic {channel.topic} is {channel.schema_name} [{channel.message_encoding}], not a ROS 2 CDR message",
            )
        out.setdefault(channel.topic, []).extend((t, decoder(data)) for t, data in rows)
    for rows in out.values():
        rows.sort(key=lambda r: r[0])
    return out


def _positions(rows: list[tuple[int, Any]]) -> pd.DataFrame:
    fixes = [
        (t, m.latitude, m.longitude)
        for t, m in rows
        if m.status.status > _NO_FIX and np.isfinite(m.latitude) and np.isfinite(m.longitude)
    ]
    if not fixes:
        return empty_frame((*POSITION_COLUMNS, "position_rank"))
    t, lat, lon = (np.array(c) for c in zip(*fixes, strict=True))
    return pd.DataFrame(
        {
            "time_ns": t.astype(np.int64),
            "lat_deg": lat.astype(np.float64),
            "lon_deg": lon.astype(np.float64),
            "position_source": constant_strings("navsatfix", len(t)),
            "position_rank": np.zeros(len(t), np.int64),
        }
    )


def _variables(
    decoded: dict[str, list[tuple[int, Any]]], sources: dict[str, tuple[str | None, str]]
) -> pd.DataFrame:
    frames = []
    for column, (topic, fieldpath) in sources.items():
        rows = decoded.get(topic, []) if topic else []
        if rows:
            where = f"{topic}:{fieldpath}"
            frames.append(
                pd.DataFrame(
                    {
                        "time_ns": np.array([t for t, _ in rows], np.int64),
                        column: np.array([_field(m, fieldpath, where) for _, m in rows], np.float64),
                    }
                )
            )
    columns = ["time_ns", *sources]
    if not frames:
        return pd.DataFrame({c: pd.Series(dtype="int64" if c == "time_ns" else "float64") for c in columns})
    return pd.concat(frames, ignore_index=True).reindex(columns=columns)


def _depths(rows: list[tuple[int, Any]], topic: str | None, options: IngestOptions) -> pd.DataFrame:
    if not rows:
        return empty_frame(DEPTH_COLUMNS)
    t = np.array([r[0] for r in rows], np.int64)
    hpa = np.array([m.fluid_pressure for _, m in rows], np.float64) / 100.0
    return pd.DataFrame(
        {
            "time_ns": t,
            "depth_m": depth_from_pressure_m(hpa, surface_hpa(hpa, options), options.density_kg_m3),
            "depth_source": constant_strings(f"fluidpressure:{topic}", len(t)),
        }
    )


ADAPTER = Ros2McapAdapter()
