"""The grid stage: samples on a metric grid, per-cell statistics and the paper's reward maps."""

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from uwmarl_cli.grid.maps import (
        GridMaps,
        GridResult,
        expand_reward,
        grid_crs,
        grid_samples,
        highest_variance_cell,
        make_spec,
    )
    from uwmarl_cli.grid.options import DEFAULT_DDOF, DEFAULT_MIN_SAMPLES, DEFAULT_SHAPE, GridOptions
    from uwmarl_cli.grid.region import Region, bbox_region, read_region_geojson
    from uwmarl_cli.grid.spec import GridSpec, aeqd_crs, project, utm_crs
    from uwmarl_cli.grid.stage import (
        cells_geojson,
        expected_manifest,
        grid_campaign,
        grid_inputs,
        load_grid,
        require_current_grid,
    )
    from uwmarl_cli.grid.stats import CellStats, cell_stats
else:
    from uwmarl_cli._lazy import exports

    __getattr__, __dir__ = exports(__name__, __file__)

__all__ = [
    "DEFAULT_DDOF",
    "DEFAULT_MIN_SAMPLES",
    "DEFAULT_SHAPE",
    "CellStats",
    "GridMaps",
    "GridOptions",
    "GridResult",
    "GridSpec",
    "Region",
    "aeqd_crs",
    "bbox_region",
    "cell_stats",
    "cells_geojson",
    "expand_reward",
    "expected_manifest",
    "grid_campaign",
    "grid_crs",
    "grid_inputs",
    "grid_samples",
    "highest_variance_cell",
    "load_grid",
    "make_spec",
    "project",
    "read_region_geojson",
    "require_current_grid",
    "utm_crs",
]
