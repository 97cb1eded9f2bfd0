"""What several test modules share: a stage folder's sealed manifest, a report page's tables, a small site's samples."""

from __future__ import annotations

from collections.abc import Callable
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from uwmarl_cli import layout, manifest
from uwmarl_cli.errors import OptionError
from uwmarl_cli.grid import GridOptions, grid_campaign
from uwmarl_cli.plan.fleet import Vehicle

#: Long enough for Dask worker processes to start on a busy machine.
START_TIMEOUT_S = 60.0


def sealed_manifest(folder: Path) -> manifest.Manifest:
    """`folder`'s manifest without `outputs`, once each file they vouch for is there with its hash."""
    recorded = manifest.read(folder)
    outputs = recorded.outputs
    assert outputs, f"{folder}: the manifest vouches for no file"
    changed = [name for name, sha256 in outputs.items() if manifest.sha256_file(folder / name) != sha256]
    assert not changed, f"{folder}: {changed} differ from their recorded hashes"
    return recorded.unsealed()


# --- report pages ---------------------------------------------------------------------------


class Tables(HTMLParser):
    """Every `<table id=...>` of a page as rows of cell texts, and every link's href."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: dict[str, list[list[str]]] = {}
        self.links: list[str] = []
        self.ids: dict[str, str] = {}
        self._table: str | None = None
        self._cell: list[str] | None = None
        self._span: str | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if tag == "table":
            self._table = a.get("id") or ""
            self.tables[self._table] = []
        elif tag == "tr" and self._table is not None:
            self.tables[self._table].append([])
        elif tag in ("td", "th") and self._table is not None:
            self._cell = []
        elif tag == "a" and a.get("href"):
            self.links.append(str(a["href"]))
        elif tag == "span" and a.get("id"):
            self._span = str(a["id"])
            self.ids[self._span] = ""

    def handle_endtag(self, tag: str) -> None:
        if tag == "table":
            self._table = None
        elif tag in ("td", "th") and self._cell is not None and self._table is not None:
            self.tables[self._table][-1].append("".join(self._cell).strip())
            self._cell = None
        elif tag == "span":
            self._span = None

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._cell.append(data)
        if self._span is not None:
            self.ids[self._span] += data


def parse(page: Path) -> Tables:
    """The tables, links and identified spans of a page."""
    parser = Tables()
    parser.feed(page.read_text(encoding="utf-8"))
    return parser


def body(tables: Tables, table_id: str) -> list[list[str]]:
    """The rows of a table without its header row."""
    return tables.tables[table_id][1:]


def shown(text: str, value: float) -> bool:
    """A number as the page shows it (four significant digits) equals the artifact's value."""
    return bool(np.isclose(float(text), value, rtol=1e-3, atol=0))


# --- a small site's samples -------------------------------------------------------------------

LAT0, LON0 = 40.7, -74.0  # a site in UTM zone 18N


def samples_frame(
    lat: np.ndarray, lon: np.ndarray, values: np.ndarray, depth: np.ndarray | None = None
) -> pd.DataFrame:
    """A samples table in the ingest schema (two vehicles, one sample every 10 ms)."""
    n = len(lat)
    return pd.DataFrame(
        {
            "time_ns": np.arange(n, dtype=np.int64) * 10_000_000,
            "vehicle": np.where(np.arange(n) % 2 == 0, "sys1@dive1.tlog", "sys2@dive1.tlog"),
            "source_file": "dive1.tlog",
            "lat_deg": lat,
            "lon_deg": lon,
            "depth_m": np.full(n, 1.0) if depth is None else depth,
            "position_source": "global_position_int",
            "depth_source": "scaled_pressure2",
            "position_dt_ns": np.zeros(n, dtype=np.int64),
            "temperature_c": values,
        }
    )


def site_samples(n: int, seed: int, span_deg: float = 0.0001) -> pd.DataFrame:
    """Samples uniformly over a small square, temperature around 28 degC."""
    rng = np.random.default_rng(seed)
    lat = LAT0 + rng.random(n) * span_deg
    lon = LON0 + rng.random(n) * span_deg
    return samples_frame(lat, lon, 28.0 + rng.normal(0.0, 0.05, n))


def in_box(samples: pd.DataFrame, bbox: tuple[float, float, float, float]) -> np.ndarray:
    """Which samples a latitude/longitude box holds, by direct comparison."""
    lat, lon = samples["lat_deg"].to_numpy(), samples["lon_deg"].to_numpy()
    return (lat >= bbox[0]) & (lat <= bbox[2]) & (lon >= bbox[1]) & (lon <= bbox[3])


def notched_square(span: float, notch: float) -> list[list[float]]:
    """A square ring (lon, lat), counter-clockwise, without the north-east square of side `notch`."""
    cut = span - notch
    return [
        [LON0, LAT0],
        [LON0 + span, LAT0],
        [LON0 + span, LAT0 + cut],
        [LON0 + cut, LAT0 + cut],
        [LON0 + cut, LAT0 + span],
        [LON0, LAT0 + span],
        [LON0, LAT0],
    ]


def in_notched_square(samples: pd.DataFrame, span: float, notch: float) -> np.ndarray:
    """Which samples the notched square holds, by direct comparison."""
    lat, lon = samples["lat_deg"].to_numpy(), samples["lon_deg"].to_numpy()
    square = (lat >= LAT0) & (lat <= LAT0 + span) & (lon >= LON0) & (lon <= LON0 + span)
    return square & ~((lat > LAT0 + span - notch) & (lon > LON0 + span - notch))


# --- a planning vehicle ----------------------------------------------------------------------


def plan_vehicle(vid: str, **changes: Any) -> Vehicle:
    """A vehicle ready to plan with at (0, 0): 1 m/s, 360 W, 10 s a cell, 100 Wh of 100 and no
    reserve, 100 mission items; `changes` replace any of its fields."""
    fields: dict[str, Any] = {
        "sysid": 1,
        "start_lat_deg": 0.0,
        "start_lon_deg": 0.0,
        "energy_wh": 100.0,
        "capacity_wh": 100.0,
        "reserve_pct": 0.0,
        "cruise_speed_m_s": 1.0,
        "power_w": 360.0,
        "time_per_cell_s": 10.0,
        "reward_threshold": 0.0,
        "sampling_depth_m": 1.0,
        "max_mission_items": 100,
    }
    return Vehicle(id=vid, **{**fields, **changes})


# --- a lawnmower survey and its fleet ---------------------------------------------------------

_SURVEY_LAT0, _SURVEY_LON0 = 40.0, -74.0  # the lawnmower survey's south-west corner
_M_PER_DEG_LAT = 111_000.0
_M_PER_DEG_LON = 111_000.0 * np.cos(np.radians(_SURVEY_LAT0))


def survey_campaign(folder: Path, noisy: list[tuple[int, int]]) -> Path:
    """A 40 m x 40 m lawnmower survey gridded 4 x 4 (10 m cells); the water is rough only in `noisy` cells."""
    rng = np.random.default_rng(11)
    east, north = np.meshgrid(np.arange(0.0, 40.0, 0.5), np.arange(0.25, 40.0, 2.0))
    east, north = east.ravel(), north.ravel()
    row, col = (3 - north // 10).astype(int), (east // 10).astype(int)
    rough = np.isin(row * 4 + col, [r * 4 + c for r, c in noisy])
    samples = pd.DataFrame(
        {
            "time_ns": np.arange(east.size, dtype=np.int64) * 1_000_000_000,
            "vehicle": np.where(north < 20, "sys1@dive1.tlog", "sys2@dive2.tlog"),
            "source_file": np.where(north < 20, "dive1.tlog", "dive2.tlog"),
            "lat_deg": _SURVEY_LAT0 + north / _M_PER_DEG_LAT,
            "lon_deg": _SURVEY_LON0 + east / _M_PER_DEG_LON,
            "depth_m": np.full(east.size, 1.0),
            "position_source": "local_ned+origin",
            "depth_source": "scaled_pressure2",
            "position_dt_ns": np.zeros(east.size, dtype=np.int64),
            "temperature_c": 28.5 + rng.normal(0.0, np.where(rough, 0.6, 0.05)),
        }
    )
    campaign = folder / "campaign"
    campaign.mkdir()
    samples.to_parquet(campaign / layout.SAMPLES)
    grid_campaign(campaign, GridOptions(rows=4, cols=4))
    return campaign


def survey_fleet(
    folder: Path, extra: str = "", sys2: str = "sampling_depth_m = 2.0", energy_wh: float = 200
) -> Path:
    """Two vehicles starting near the middle of the survey: sys1 and sys2 (its line replaced by `sys2`)."""
    path = folder / "fleet.toml"
    path.write_text(
        f"""
[defaults]
reserve_pct = 0
{extra}

[vehicles.sys1]
sysid = 1
start_lat_deg = {_SURVEY_LAT0 + 20 / _M_PER_DEG_LAT}
start_lon_deg = {_SURVEY_LON0 + 20 / _M_PER_DEG_LON}
energy_wh = {energy_wh}

[vehicles.sys2]
sysid = 2
start_lat_deg = {_SURVEY_LAT0 + 19 / _M_PER_DEG_LAT}
start_lon_deg = {_SURVEY_LON0 + 21 / _M_PER_DEG_LON}
energy_wh = {energy_wh}
{sys2}
""",
        encoding="utf-8",
    )
    return path


def assert_refuses_field(build: Callable[..., object], options: dict[str, object], message: str) -> None:
    """`build(**options)` raises an `OptionError` naming the one option given, its text starting with `message`."""
    with pytest.raises(OptionError) as refused:
        build(**options)
    assert str(refused.value).startswith(message)
    assert refused.value.field == next(iter(options))
