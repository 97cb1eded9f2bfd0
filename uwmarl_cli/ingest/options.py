"""What the user chooses for ingest: the variables, the join tolerance, the water."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

from uwmarl_cli.errors import Choice, OptionError, parse_choices

if TYPE_CHECKING:
    from uwmarl_cli.cluster import Scheduler

class Water(Choice):
    """The water a pressure reading is turned into depth in."""

    FRESH = "fresh"
    SEA = "sea"


WATER_DENSITY_KG_M3 = {Water.FRESH: 997.0, Water.SEA: 1025.0}
#: Bounds of the options (the first four: what the physical world allows).
TOLERANCE_S_MAX = 3600.0
#: Surface pressure: the lowest weather at sea level is ~870 hPa, a lake 4,000 m up ~620 hPa.
SURFACE_HPA_RANGE = (500.0, 1100.0)
#: UTC time a log may carry: from the Unix epoch to 2100 (s); later is a damaged or misread clock.
UTC_RANGE_S = (0.0, 4_102_444_800.0)
JOBS_MAX = 256
_COLUMN = re.compile(r"^[a-z][a-z0-9_]*$")
#: A DataFlash variable source: `MESSAGE[INSTANCE].Column`, e.g. `BARO[0].Temp`; the instance is optional.
DATAFLASH_SOURCE = re.compile(r"^([A-Z0-9_]+)(?:\[(\d+)\])?\.(\w+)$")


@dataclass(frozen=True)
class QcLimits:
    """The QARTOD limits of one variable, in its own unit (per second for rates, seconds for flat lines)."""

    fail_span: tuple[float, float]
    suspect_span: tuple[float, float]
    spike_suspect: float
    spike_fail: float
    rate_per_s: float
    flat_suspect_s: float
    flat_fail_s: float
    flat_tolerance: float

    def as_dict(self) -> dict[str, object]:
        """The limits as plain JSON values, for manifests."""
        return {
            "fail_span": list(self.fail_span),
            "suspect_span": list(self.suspect_span),
            "spike_suspect": self.spike_suspect,
            "spike_fail": self.spike_fail,
            "rate_per_s": self.rate_per_s,
            "flat_suspect_s": self.flat_suspect_s,
            "flat_fail_s": self.flat_fail_s,
            "flat_tolerance": self.flat_tolerance,
        }


#: Water temperature from a Bar30-class sensor (0.01 °C resolution): a thermocline crossed at
#: 1 m/s stays under the rate limit; a stuck sensor repeats its last value exactly.
WATER_TEMPERATURE_LIMITS = QcLimits(
    fail_span=(-5.0, 45.0),
    suspect_span=(-2.0, 40.0),
    spike_suspect=0.5,
    spike_fail=2.0,
    rate_per_s=2.0,
    flat_suspect_s=300.0,
    flat_fail_s=900.0,
    flat_tolerance=1e-6,
)
DEFAULT_LIMITS: dict[str, QcLimits] = {"temperature_c": WATER_TEMPERATURE_LIMITS}


@dataclass(frozen=True)
class Variable:
    """One measured quantity: its column in the samples table and where a log keeps it.

    `source` is read by each adapter in its own terms (`SCALED_PRESSURE2.temperature` or
    `NAMED_VALUE_FLOAT:DO` for MAVLink, a topic and field for ROS, a column for CSV); None
    means the format's water temperature. `scale` multiplies the raw value.
    """

    column: str
    source: str | None = None
    scale: float = 1.0


WATER_TEMPERATURE = Variable("temperature_c")


def parse_variable(text: str) -> Variable:
    """Parse a variable: `temperature_c`, `SOURCE`, or `COLUMN=SOURCE` (e.g. `do_mg_l=NAMED_VALUE_FLOAT:DO`)."""
    # Here, not above: the command line reads these options at start-up, before any table or dialect.
    from uwmarl_cli.ingest.samples import SCHEMA
    from uwmarl_cli.mavlink.units import unit_suffix

    text = text.strip()
    if text == WATER_TEMPERATURE.column:
        return WATER_TEMPERATURE
    column, sep, source = text.partition("=")
    if not sep:
        source = text
        column = re.sub(r"[^a-z0-9]+", "_", text.lower()).strip("_")
        # A MAVLink field is stored converted (cdegC to °C): its column says the unit it is in.
        suffix = unit_suffix(text)
        column = f"{column}_{suffix}" if suffix and not column.endswith(f"_{suffix}") else column
    column = column.strip()
    source = source.strip()
    if not source or not _COLUMN.match(column):
        raise OptionError(
            "variable",
            repr(text),
            "expected temperature_c, SOURCE or COLUMN=SOURCE "
            "(COLUMN in lower_snake_case, e.g. do_mg_l=NAMED_VALUE_FLOAT:DO)",
        )
    if column in SCHEMA or column.endswith("_qc"):
        raise OptionError(
            "variable",
            repr(text),
            f"{column} is a column of the samples table itself; name the variable otherwise",
        )
    return Variable(column=column, source=source)


@dataclass(frozen=True)
class IngestOptions:
    """Parameters of one ingest; all but where it runs (`jobs`, `scheduler`) are recorded in the manifest."""

    variables: tuple[Variable, ...] = (WATER_TEMPERATURE,)
    tolerance_s: float = 1.0
    water: Water = Water.FRESH
    water_density_kg_m3: float | None = None  # overrides `water` when given
    surface_pressure_hpa: float | None = None
    jobs: int = 1
    strict: bool = False
    position_topic: str | None = None  # ROS 2: the NavSatFix topic, when a bag has several
    time_offset_s: float | None = None  # DataFlash without GPS time: UTC (s since the epoch) at boot
    csv_columns: tuple[
        tuple[str, str], ...
    ] = ()  # CSV: (key, header name), key in time/lat/lon/depth/vehicle
    csv_delimiter: str | None = None  # CSV: the field delimiter; None chooses it from the first lines
    csv_time_format: str | None = (
        None  # CSV: strftime form of text times (e.g. %d/%m/%Y %H:%M:%S); None: ISO 8601
    )
    csv_timezone: str = (
        "UTC"  # CSV: the zone of text times that carry none (QGroundControl writes local time)
    )
    qc_limits: tuple[tuple[str, QcLimits], ...] = tuple(
        sorted(DEFAULT_LIMITS.items())
    )  # column -> QARTOD limits
    scheduler: Scheduler | None = field(default=None, compare=False)  # read the files on this Dask cluster

    def __post_init__(self) -> None:
        parse_choices(self, {"water": tuple(Water)})
        if self.water_density_kg_m3 is not None and not 900.0 <= self.water_density_kg_m3 <= 1100.0:
            raise OptionError(
                "water_density_kg_m3",
                str(self.water_density_kg_m3),
                "expected 900–1100 (fresh 997, sea 1025)",
            )
        if not 0 < self.tolerance_s <= TOLERANCE_S_MAX:
            raise OptionError(
                "tolerance_s", str(self.tolerance_s), f"must be more than 0 and at most {TOLERANCE_S_MAX:g} s"
            )
        low, high = SURFACE_HPA_RANGE
        if self.surface_pressure_hpa is not None and not low <= self.surface_pressure_hpa <= high:
            raise OptionError(
                "surface_pressure_hpa",
                str(self.surface_pressure_hpa),
                f"expected {low:g}–{high:g} hPa (sea level is about 1013)",
            )
        first, last = UTC_RANGE_S
        if self.time_offset_s is not None and not first <= self.time_offset_s <= last:
            raise OptionError(
                "time_offset_s",
                str(self.time_offset_s),
                f"expected seconds since the Unix epoch, up to 2100 (at most {last:.0f})",
            )
        if not 1 <= self.jobs <= JOBS_MAX:
            raise OptionError("jobs", str(self.jobs), f"expected 1 to {JOBS_MAX}")
        for v in self.variables:
            if not (math.isfinite(v.scale) and v.scale != 0):
                raise OptionError(
                    "variables", v.column, f"scale {v.scale} must be a finite number other than 0"
                )
        if not self.variables:
            raise OptionError("variables", "()", "at least one variable is needed")
        try:
            ZoneInfo(self.csv_timezone)
        except (ValueError, ZoneInfoNotFoundError):
            raise OptionError(
                "csv_timezone",
                repr(self.csv_timezone),
                "not a time zone (e.g. UTC, Europe/Oslo, America/New_York)",
            ) from None
        if self.csv_time_format is not None and "%" not in self.csv_time_format:
            raise OptionError(
                "csv_time_format",
                repr(self.csv_time_format),
                "expected a strftime form, e.g. %d/%m/%Y %H:%M:%S",
            )
        if self.csv_delimiter is not None and len(self.csv_delimiter) != 1:
            raise OptionError(
                "csv_delimiter", repr(self.csv_delimiter), "expected one character (, ; or tab)"
            )

    @property
    def density_kg_m3(self) -> float:
        """Water density used to turn pressure into depth."""
        if self.water_density_kg_m3 is not None:
            return float(self.water_density_kg_m3)
        return WATER_DENSITY_KG_M3[self.water]

    @property
    def tolerance_ns(self) -> int:
        """Join tolerance in nanoseconds."""
        return round(self.tolerance_s * 1e9)

    def as_dict(self) -> dict[str, object]:
        """The options as plain JSON values, for manifests."""
        return {
            "variables": [{"column": v.column, "source": v.source, "scale": v.scale} for v in self.variables],
            "tolerance_s": self.tolerance_s,
            "water": self.water,
            "density_kg_m3": self.density_kg_m3,
            "surface_pressure_hpa": self.surface_pressure_hpa,
            "strict": self.strict,
            "position_topic": self.position_topic,
            "time_offset_s": self.time_offset_s,
            "csv_columns": dict(self.csv_columns),
            "csv_delimiter": self.csv_delimiter,
            "csv_time_format": self.csv_time_format,
            "csv_timezone": self.csv_timezone,
            "qc_limits": {column: limits.as_dict() for column, limits in self.qc_limits},
        }
