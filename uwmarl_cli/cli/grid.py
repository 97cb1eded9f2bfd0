"""`uwmarl grid`: put a campaign's samples on a metric grid and write its per-cell maps."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from uwmarl_cli import layout
from uwmarl_cli.cli._common import numbers
from uwmarl_cli.errors import ConfigError, check_choice
from uwmarl_cli.grid.options import PROJECTIONS, GridOptions

#: The defaults the flags below show and fall back to: the library's own.
_GRID = GridOptions()


def grid(
    campaign: Annotated[Path, typer.Argument(help="Campaign folder holding samples.parquet.")],
    rows: Annotated[
        int | None, typer.Option(help="Rows of cells (default 4, the paper's 4 x 4).")
    ] = _GRID.rows,
    cols: Annotated[int | None, typer.Option(help="Columns of cells (default 4).")] = _GRID.cols,
    cell_size_m: Annotated[
        float | None, typer.Option(help="Square cells of this size in metres, instead of --rows/--cols.")
    ] = _GRID.cell_size_m,
    region: Annotated[
        Path | None, typer.Option(help="GeoJSON Polygon/MultiPolygon; only samples inside it count.")
    ] = None,
    bbox: Annotated[
        str | None, typer.Option(help="Region as two corners: LAT1,LON1,LAT2,LON2 (degrees).")
    ] = None,
    projection: Annotated[
        str, typer.Option(help="utm (the region's UTM zone) or aeqd (azimuthal equidistant, centred).")
    ] = _GRID.projection,
    variable: Annotated[str, typer.Option(help="The samples column to map.")] = _GRID.variable,
    ddof: Annotated[
        int, typer.Option(help="Delta degrees of freedom of the variance (1: sample).")
    ] = _GRID.ddof,
    min_samples: Annotated[
        int, typer.Option(help="Cells with fewer samples are unobserved.")
    ] = _GRID.min_samples,
    depth_layers: Annotated[
        str | None, typer.Option(help="Depth bounds in m, e.g. 0,1,2: layers [0,1), [1,2), [2,inf).")
    ] = None,
    qc: Annotated[
        str,
        typer.Option(
            help="QARTOD flags of the samples to use: any of good, not_evaluated, suspect, fail, missing "
            "(comma-separated), or all."
        ),
    ] = "good,not_evaluated",
    allow_large: Annotated[
        bool, typer.Option(help="Draw a grid of more than 50,000 cells x layers (it takes many minutes).")
    ] = False,
) -> None:
    """Grid the samples: per-cell count, mean, variance and the paper's rewards, with heatmaps."""
    from uwmarl_cli.grid import highest_variance_cell, stage

    box = numbers(bbox, "--bbox") if bbox is not None else None
    if box is not None and len(box) != 4:
        raise ConfigError(f"--bbox {bbox}: expected four numbers LAT1,LON1,LAT2,LON2")
    options = GridOptions(
        rows=rows,
        cols=cols,
        cell_size_m=cell_size_m,
        bbox=(box[0], box[1], box[2], box[3]) if box is not None else None,
        region_file=str(region) if region is not None else None,
        projection=check_choice("projection", projection, PROJECTIONS),
        variable=variable,
        ddof=ddof,
        min_samples=min_samples,
        depth_layers=numbers(depth_layers, "--depth-layers") if depth_layers is not None else (),
    )
    computed = stage.compute(campaign, options, allow_large=allow_large, qc=_qc_flags(qc))
    stage.write(campaign / layout.GRID_DIR, computed)
    result, spec = computed.result, computed.result.spec
    typer.echo(
        f"grid: {spec.rows} x {spec.cols} cells of {spec.cell_width_m:.2f} m x {spec.cell_height_m:.2f} m, "
        f"CRS {spec.crs}"
    )
    typer.echo(
        f"samples: {result.samples_inside} inside, {result.samples_outside_region} outside the region, "
        f"{result.samples_no_position} without position, {result.samples_no_value} without {variable}, "
        f"{result.samples_no_layer} outside the depth layers"
    )
    if computed.excluded:
        typer.echo(f"qc: {computed.excluded} samples left out by their QARTOD flag (kept: --qc {qc})")
    for index, maps in enumerate(result.maps):
        depth = "all depths" if maps.layer is None else f"{maps.layer[0]:g}-{maps.layer[1]:g} m"
        line = f"layer {index} ({depth}): {int(maps.observed.sum())}/{int(result.in_region.sum())} cells observed"
        cell = highest_variance_cell(maps)
        if cell is not None:
            lat, lon = spec.cell_center_latlon(*cell)
            line += (
                f"; highest variance {float(maps.var[cell]):.4g} at row {cell[0]}, col {cell[1]} "
                f"({float(lat):.6f}, {float(lon):.6f})"
            )
        typer.echo(line)
    for warning in result.warnings:
        typer.echo(f"warning: {warning}", err=True)
    typer.echo(f"wrote {campaign / layout.GRID_DIR}")


def _qc_flags(text: str) -> tuple[int, ...]:
    """Parse `--qc`: flag names (or `all`) into QARTOD flag values."""
    from uwmarl_cli.ingest.qc import FLAG_NAMES

    by_name = {name.replace(" ", "_"): flag for flag, name in FLAG_NAMES.items()}
    names = [part.strip() for part in text.split(",")]
    if names == ["all"]:
        return tuple(sorted(FLAG_NAMES))
    unknown = [n for n in names if n not in by_name]
    if unknown or not names:
        raise ConfigError(f"--qc {text!r}: expected all, or some of {', '.join(by_name)}")
    return tuple(sorted({by_name[n] for n in names}))
