"""The grid stage: `compute` grids the samples, `write` writes `CAMPAIGN/grid/`, `load_grid` reads it back."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from uwmarl_cli import layout, manifest
from uwmarl_cli._atomic import replace_dir, write_bytes, write_text
from uwmarl_cli.errors import ArtifactError, ConfigError, OptionError
from uwmarl_cli.grid.artifact import GridFile, Heatmap, HotCell, QcKept, SampleCounts
from uwmarl_cli.grid.maps import GridMaps, GridResult, grid_samples, highest_variance_cell
from uwmarl_cli.grid.options import GridOptions
from uwmarl_cli.grid.region import Region, bbox_region, read_region_geojson
from uwmarl_cli.ingest import SCHEMA, read_samples, sample_columns
from uwmarl_cli.ingest.qc import USABLE
from uwmarl_cli.ingest.samples import qc_column
from uwmarl_cli.manifest import Manifest

if TYPE_CHECKING:
    import pandas as pd

CELLS = "cells.parquet"
GRID_JSON = "grid.json"
CELLS_GEOJSON = "cells.geojson"
_NEEDED = ("time_ns", "vehicle", "lat_deg", "lon_deg", "depth_m", "position_source")
_STATS = ("mean", "var", "std", "min", "max", "reward_raw", "reward_expanded")
_RERUN = "rerun `uwmarl grid`"
#: 8 decimals of a degree is about 1 mm: finer digits would only be noise in the file.
_COORD_DECIMALS = 8
#: Drawing the maps costs about this much per cell and depth layer (`uwmarl grid --rows 4000` on
#: the sample campaign: 16,000 cells in about 2 minutes on 2 cores); a grid past `LARGE_CELLS`
#: cell-layers would take many minutes, so it is refused unless asked for.
DRAW_S_PER_CELL = 0.008
LARGE_CELLS = 50_000


@dataclass(frozen=True, eq=False)
class GridComputed:
    """What the grid stage computed, ready to write: the maps, the samples they count, the manifest."""

    result: GridResult
    samples: pd.DataFrame  # the samples the maps count, for the heatmaps' tracks
    excluded: int  # samples left out by their QARTOD flag
    qc: tuple[int, ...]
    manifest: Manifest


def grid_campaign(
    campaign: Path, options: GridOptions, allow_large: bool = False, qc: tuple[int, ...] = USABLE
) -> GridResult:
    """Grid `CAMPAIGN/samples.parquet` and write `CAMPAIGN/grid/` (tables, GeoJSON, heatmaps): `compute`, then `write`."""
    computed = compute(campaign, options, allow_large, qc)
    write(campaign / layout.GRID_DIR, computed)
    return computed.result


def compute(
    campaign: Path, options: GridOptions, allow_large: bool = False, qc: tuple[int, ...] = USABLE
) -> GridComputed:
    """Grid the campaign's samples, writing nothing.

    Only samples whose QARTOD flag is in `qc` count (good or not evaluated by default; a table
    written before QC has no flags and counts whole). Raises `OptionError` for a variable that
    is a position/time column, or `ConfigError`, unless `allow_large`, for a grid of more than
    `LARGE_CELLS` cells × layers (its estimated drawing time is said).
    """
    columns = sample_columns(campaign)
    values = [c for c in columns if c not in SCHEMA and c not in {qc_column(v) for v in columns}]
    if options.variable in SCHEMA:
        raise OptionError(
            "variable",
            options.variable,
            "a column the samples are placed by, not a measured variable; "
            f"choose one of {', '.join(values) or 'none'}",
        )
    if options.variable not in columns:
        raise ConfigError(
            f"{campaign / layout.SAMPLES}: no variable column {options.variable!r}; "
            f"it has {', '.join(values) or 'none'}"
        )
    flags = qc_column(options.variable)
    samples = read_samples(campaign, [*_NEEDED, options.variable, *([flags] if flags in columns else [])])
    excluded = 0
    if flags in samples.columns:
        kept = samples[flags].isin(qc).to_numpy()
        excluded = int((~kept).sum())
        samples = samples[kept].drop(columns=flags).reset_index(drop=True)
    result = grid_samples(samples, options, _region(options))
    cells = result.spec.rows * result.spec.cols * len(result.maps)
    if cells > LARGE_CELLS and not allow_large:
        layers = f" x {len(result.maps)} layers" if len(result.maps) > 1 else ""
        raise ConfigError(
            f"a {result.spec.rows} x {result.spec.cols} grid{layers} is {cells:,} cells: drawing its maps would "
            f"take about {cells * DRAW_S_PER_CELL / 60:,.0f} minutes; choose fewer or larger cells, or give "
            f"`allow_large` (at most {LARGE_CELLS:,} without it)"
        )
    from uwmarl_cli.accuracy import resolution

    found = resolution(samples).warning(result.spec.cell_width_m, result.spec.cell_height_m, "grid cells")
    result = dataclasses.replace(result, warnings=(found,) if found else ())
    return GridComputed(result, samples, excluded, qc, expected_manifest(campaign, options, qc))


def write(folder: Path, computed: GridComputed, heatmaps: bool = True) -> None:
    """Write `computed` into `folder` (replaced whole): tables, GeoJSON, `grid.json` and, with `heatmaps`, figures.

    Drawing is most of the stage's time; a caller that reads only the tables (the evaluation's
    Phase-0 campaigns) leaves the heatmaps out, and `grid.json` then lists no figures.
    """
    from uwmarl_cli.grid.figures import save_heatmaps

    result = computed.result
    with replace_dir(folder) as out:
        write_bytes(out / CELLS, _cells_parquet(result))
        write_text(out / CELLS_GEOJSON, manifest.dumps(cells_geojson(result)))
        figures = save_heatmaps(result, computed.samples, out) if heatmaps else []
        doc = _grid_file(result, [Heatmap(**f) for f in figures], computed)
        write_text(out / GRID_JSON, doc.to_json())
        manifest.seal(out, computed.manifest)


def expected_manifest(campaign: Path, options: GridOptions, qc: tuple[int, ...] = USABLE) -> Manifest:
    """The manifest `grid_campaign` records for `options` and `qc` on the campaign's current inputs.

    A run reuses `CAMPAIGN/grid/` exactly when its manifest equals this.
    """
    params = {**options.parameters(), "qc": sorted(qc)}
    inputs = [campaign / layout.SAMPLES]
    if options.region_file is not None:
        # The name only: a moved region file with the same bytes is the same region.
        params["region_file"] = Path(options.region_file).name
        inputs.append(Path(options.region_file))
    return manifest.build("grid", params, inputs, base=campaign)


def load_grid(campaign: Path, layer: int = 0) -> GridMaps:
    """Read one depth layer's maps back from `CAMPAIGN/grid/`.

    Raises `ArtifactError` naming the file and the key or column when the folder is missing,
    damaged or edited into something the grid stage would not have written.
    """
    import pyarrow.parquet as pq

    folder = campaign / layout.GRID_DIR
    manifest.read(folder)
    doc = GridFile.read(folder / GRID_JSON)
    spec = doc.grid_spec(folder / GRID_JSON)
    layers = doc.layers
    if not 0 <= layer < len(layers):
        raise ArtifactError(f"{folder / GRID_JSON}: no layer {layer}; it has {len(layers)} layer(s)")
    variable, ddof, min_samples = doc.variable, doc.ddof, doc.min_samples
    path = folder / CELLS
    try:
        table = pq.read_table(path).to_pandas()
    except (OSError, ValueError) as exc:
        raise ArtifactError(f"{path}: unreadable ({exc}); {_RERUN}") from None
    missing = [c for c in ("layer", "row", "col", "count", "observed", *_STATS) if c not in table.columns]
    if missing:
        raise ArtifactError(f"{path}: no column(s) {', '.join(missing)}; {_RERUN}")
    cells = table[table["layer"] == layer].sort_values(["row", "col"])
    shape = (spec.rows, spec.cols)
    row, col = np.indices(shape)
    if len(cells) != spec.rows * spec.cols or not (
        np.array_equal(cells["row"], row.ravel()) and np.array_equal(cells["col"], col.ravel())
    ):
        raise ArtifactError(
            f"{path}: layer {layer} has {len(cells)} cells, not each of the {shape[0]} x {shape[1]} "
            f"cells of {GRID_JSON} once; {_RERUN}"
        )

    def grid(name: str, dtype: type) -> np.ndarray:
        try:
            return cells[name].to_numpy(dtype=dtype).reshape(shape)
        except (TypeError, ValueError) as exc:
            raise ArtifactError(f"{path}: column {name} is not {dtype.__name__} ({exc}); {_RERUN}") from None

    observed, stats = grid("observed", np.bool_), {name: grid(name, np.float64) for name in _STATS}
    for name, values in stats.items():
        # NaN marks an unobserved cell; an observed one has a real mean, a variance >= 0 and rewards.
        bad = observed & (
            np.isnan(values) | ((values < 0) if name in ("var", "std", "reward_raw") else False)
        )
        if bad.any():
            r, c = (int(i) for i in np.argwhere(bad)[0])
            raise ArtifactError(
                f"{path}: observed cell ({r}, {c}) has {name} {values[r, c]}, which the grid stage "
                f"never writes; {_RERUN}"
            )
    bounds = layers[layer]
    depth = None if bounds is None else (bounds[0], math.inf if bounds[1] is None else bounds[1])
    return GridMaps(
        spec=spec,
        variable=variable,
        ddof=ddof,
        min_samples=min_samples,
        layer=depth,
        count=grid("count", np.int64),
        observed=observed,
        **stats,
    )


def _region(options: GridOptions) -> Region | None:
    """The region the options name, if any."""
    if options.bbox is not None:
        return bbox_region(options.bbox)
    if options.region_file is not None:
        return read_region_geojson(Path(options.region_file))
    return None


def _cells_parquet(result: GridResult) -> bytes:
    """One row per (layer, row, col) with the cell centre, its statistics and flags."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    spec = result.spec
    row, col = (a.ravel() for a in np.indices((spec.rows, spec.cols)))
    lat, lon = spec.cell_center_latlon(row, col)
    n_layers = len(result.maps)
    columns: dict[str, Any] = {
        "layer": np.repeat(np.arange(n_layers, dtype=np.int64), row.size),
        "row": np.tile(row, n_layers),
        "col": np.tile(col, n_layers),
        "center_lat_deg": np.tile(lat, n_layers),
        "center_lon_deg": np.tile(lon, n_layers),
        "count": np.concatenate([m.count.ravel() for m in result.maps]),
    }
    for name in _STATS:
        columns[name] = np.concatenate([getattr(m, name).ravel() for m in result.maps])
    columns["observed"] = np.concatenate([m.observed.ravel() for m in result.maps])
    columns["in_region"] = np.tile(result.in_region.ravel(), n_layers)
    sink = pa.BufferOutputStream()
    pq.write_table(pa.table(columns), sink)
    return bytes(sink.getvalue().to_pybytes())


def cells_geojson(result: GridResult) -> dict[str, Any]:
    """An RFC 7946 FeatureCollection: one polygon (lon, lat; counter-clockwise) per cell in the region."""
    spec = result.spec
    row, col = np.nonzero(result.in_region)
    # Corners in projected metres walked south-west, south-east, north-east, north-west: with x
    # east and y north that is counter-clockwise, and the projection keeps the orientation.
    x0 = spec.west_m + col * spec.cell_width_m
    y0 = spec.north_m - (row + 1) * spec.cell_height_m
    xs = np.stack([x0, x0 + spec.cell_width_m, x0 + spec.cell_width_m, x0, x0], axis=1)
    ys = np.stack([y0, y0, y0 + spec.cell_height_m, y0 + spec.cell_height_m, y0], axis=1)
    lat, lon = spec.to_latlon(xs, ys)
    lat = np.round(lat, _COORD_DECIMALS)
    lon = np.round(lon, _COORD_DECIMALS)
    features = []
    for index, maps in enumerate(result.maps):
        for i, (r, c) in enumerate(zip(row.tolist(), col.tolist(), strict=True)):
            ring = [[float(a), float(b)] for a, b in zip(lon[i], lat[i], strict=True)]
            properties: dict[str, Any] = {"layer": index, "row": r, "col": c, "count": int(maps.count[r, c])}
            properties.update({name: _json_number(getattr(maps, name)[r, c]) for name in _STATS})
            properties["observed"] = bool(maps.observed[r, c])
            features.append(
                {
                    "type": "Feature",
                    "geometry": {"type": "Polygon", "coordinates": [ring]},
                    "properties": properties,
                }
            )
    return {"type": "FeatureCollection", "features": features}


def _json_number(value: float) -> float | None:
    """JSON has no NaN or infinity: unobserved (or overflowing) values become null."""
    return float(value) if math.isfinite(value) else None


def _grid_file(result: GridResult, figures: list[Heatmap], computed: GridComputed) -> GridFile:
    """The grid's description: spec, variable, layers, where the samples went, and the manifest."""
    first = result.maps[0]
    hottest = []
    for index, maps in enumerate(result.maps):
        cell = highest_variance_cell(maps)
        if cell is not None:
            hottest.append(HotCell(index, cell[0], cell[1], float(maps.var[cell])))
    return GridFile(
        spec=result.spec.to_dict(),
        variable=first.variable,
        ddof=first.ddof,
        min_samples=first.min_samples,
        layers=[None if m.layer is None else (m.layer[0], _json_number(m.layer[1])) for m in result.maps],
        excluded_cells=[(int(r), int(c)) for r, c in zip(*np.nonzero(~result.in_region), strict=True)],
        samples=SampleCounts(
            total=result.samples_total,
            inside=result.samples_inside,
            outside_region=result.samples_outside_region,
            no_position=result.samples_no_position,
            no_value=result.samples_no_value,
            no_layer=result.samples_no_layer,
        ),
        highest_variance=hottest,
        figures=figures,
        manifest=computed.manifest,
        qc=QcKept(sorted(computed.qc), computed.excluded),
        warnings=list(result.warnings),
    )


def grid_inputs(campaign: Path) -> list[Path]:
    """The grid files a later stage learns or plans from (what its manifest records of `grid/`)."""
    grid_dir = campaign / layout.GRID_DIR
    return [grid_dir / CELLS, grid_dir / GRID_JSON]


def require_current_grid(campaign: Path) -> None:
    """Raise `ArtifactError` when `grid/` was made from another `samples.parquet` than the campaign's."""
    manifest.require_current(campaign / layout.GRID_DIR, [campaign / layout.SAMPLES], campaign)
