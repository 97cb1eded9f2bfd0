"""The grid's heatmaps read right: nothing cut or overlapping, honest legends and colour scales."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.colors import LogNorm

from uwmarl_cli.figures import color_limits, layout_problems, new_figure
from uwmarl_cli.grid import GridOptions, grid_samples
from uwmarl_cli.grid.figures import Heatmap, heatmap, heatmaps
from uwmarl_cli.ingest import ingest
from uwmarl_cli.layout import SAMPLE_CAMPAIGN_DIR


@pytest.fixture(scope="module")
def sample_site(tmp_path_factory: pytest.TempPathFactory) -> pd.DataFrame:
    """The raritan sample site's samples: two vehicles, every cell of the default grid observed."""
    out = tmp_path_factory.mktemp("raritan")
    ingest([SAMPLE_CAMPAIGN_DIR / "raritan"], out)
    return pd.read_parquet(out / "samples.parquet")


@pytest.fixture(scope="module")
def real_site(tmp_path_factory: pytest.TempPathFactory) -> pd.DataFrame:
    """A real ArduSub telemetry log: one vehicle dwelling in a patch well under a metre across."""
    from conftest import REAL_LOGS

    log = REAL_LOGS / "ardusub-small.tlog"
    if not log.is_file():
        pytest.skip(f"real logs not found at {REAL_LOGS}")
    folder = tmp_path_factory.mktemp("real-log")
    shutil.copy(log, folder)
    out = tmp_path_factory.mktemp("real")
    ingest([folder / log.name], out)
    return pd.read_parquet(out / "samples.parquet")


def drawn(samples: pd.DataFrame, options: GridOptions | None = None) -> list[Heatmap]:
    return list(heatmaps(grid_samples(samples, options or GridOptions()), samples))


def legend_labels(h: Heatmap) -> list[str]:
    return [t.get_text() for legend in h.figure.legends for t in legend.get_texts()]


def test_every_heatmap_of_a_real_log_has_no_cut_or_overlapping_text(real_site: pd.DataFrame) -> None:
    maps = drawn(real_site)
    assert [h.kind for h in maps] == ["mean", "var", "reward_expanded", "count"]
    for h in maps:
        assert layout_problems(h.figure) == [], h.file
        longitudes = [t for t in h.figure.axes[0].child_axes[0].xaxis.get_ticklabels() if t.get_text()]
        assert len(longitudes) >= 2, h.file  # still a lat/lon reference on a map 0.64 m wide


def test_every_heatmap_of_the_sample_site_has_no_cut_or_overlapping_text(sample_site: pd.DataFrame) -> None:
    for h in drawn(sample_site):
        assert layout_problems(h.figure) == [], h.file


def test_the_unobserved_entry_appears_only_when_some_cell_is_unobserved(
    sample_site: pd.DataFrame, real_site: pd.DataFrame
) -> None:
    everywhere = drawn(sample_site)
    assert all(not any(label.startswith("unobserved") for label in legend_labels(h)) for h in everywhere)
    patchy = drawn(real_site)
    assert all("unobserved (< 5 samples)" in legend_labels(h) for h in patchy)


def test_the_marks_at_the_ends_of_the_tracks_are_explained(sample_site: pd.DataFrame) -> None:
    labels = legend_labels(drawn(sample_site)[0])
    assert labels[:2] == sorted(sample_site["vehicle"].unique())
    assert "where each track starts" in labels and "where each track ends" in labels


def test_variance_is_labelled_in_squared_degrees_and_maps_use_the_viridis_family(
    sample_site: pd.DataFrame,
) -> None:
    for h in drawn(sample_site):
        image = h.figure.axes[0].images[0]
        assert image.get_cmap().name in ("viridis", "cividis")
        if h.kind == "var":
            assert h.figure.axes[1].get_ylabel() == "variance (°C²)"


def test_a_narrow_reward_range_gets_a_linear_scale_and_only_a_decade_a_log_one(
    sample_site: pd.DataFrame,
) -> None:
    result = grid_samples(sample_site, GridOptions())
    maps = result.maps[0]
    reward = maps.reward_expanded
    assert 1 < np.nanmax(reward) / np.nanmin(reward) < 10
    narrow = heatmap(maps, "reward_expanded", "expanded reward", [], result.in_region)
    assert not isinstance(narrow.axes[0].images[0].norm, LogNorm)
    assert narrow.axes[1].get_ylabel() == "expanded reward (dimensionless)"
    wide = dataclasses.replace(maps, reward_expanded=np.where(maps.observed, 10.0 ** (reward * 3), np.nan))
    logarithmic = heatmap(wide, "reward_expanded", "expanded reward", [], result.in_region)
    assert isinstance(logarithmic.axes[0].images[0].norm, LogNorm)
    assert logarithmic.axes[1].get_ylabel() == "expanded reward (dimensionless, log scale)"


def test_the_depth_layers_of_one_kind_share_one_colour_scale(sample_site: pd.DataFrame) -> None:
    options = GridOptions(depth_layers=(0.0, 0.5))
    maps = drawn(sample_site, options)
    layers_maps = grid_samples(sample_site, options).maps
    for kind in ("mean", "var", "reward_expanded", "count"):
        layers = [h for h in maps if h.kind == kind]
        assert [h.file for h in layers] == [f"{kind}_layer0.png", f"{kind}_layer1.png"]
        limits = [color_limits(h.figure) for h in layers]
        assert limits[0] == limits[1] and len(limits[0]) == 1
        values = [getattr(m, kind)[m.observed] for m in layers_maps]
        assert limits[0][0] == pytest.approx((min(v.min() for v in values), max(v.max() for v in values)))


def test_a_depth_layer_draws_only_the_tracks_that_enter_it(sample_site: pd.DataFrame) -> None:
    deepest = sample_site.groupby("vehicle")["depth_m"].max()
    surface = [v for v, d in deepest.items() if d < 0.5]
    assert surface and len(surface) < len(deepest)  # one vehicle stays near the surface, one dives
    maps = drawn(sample_site, GridOptions(depth_layers=(0.0, 0.5)))
    shallow, deep = (next(h for h in maps if h.file == f"mean_layer{i}.png") for i in (0, 1))
    assert set(deepest.index) <= set(legend_labels(shallow))
    divers = set(deepest.index) - set(surface)
    assert not set(surface) & set(legend_labels(deep)) and divers <= set(legend_labels(deep))
    assert "depth 0.5 m and deeper" in deep.figure.get_suptitle()


def test_the_figure_check_finds_cut_text_overlapping_labels_and_a_legend_outside() -> None:
    fig = new_figure(3, 2)
    fig.set_layout_engine("none")
    ax = fig.add_axes((0.2, 0.2, 0.6, 0.6))
    ax.set_xticks([0, 0.01], ["a long tick label", "another long label"])
    ax.set_title("a title far too long for a figure only three inches wide, so it is cut")
    ax.plot([0, 1], [0, 1], label="data")
    fig.legend(loc="upper left", bbox_to_anchor=(0.95, 0.5))
    problems = layout_problems(fig)
    assert any(p.startswith("text 'a title far too long") for p in problems)
    assert "tick labels 'a long tick label' and 'another long label' overlap" in problems
    assert "a legend reaches outside the figure" in problems


def test_the_colour_limits_of_panels_leave_colour_bars_aside() -> None:
    fig = new_figure()
    left, right = fig.subplots(1, 2)
    a = left.imshow(np.arange(4.0).reshape(2, 2))
    right.imshow(np.arange(4.0).reshape(2, 2) * 2)
    fig.colorbar(a, ax=left)
    assert color_limits(fig) == [(0.0, 3.0), (0.0, 6.0)]


def test_saved_heatmaps_are_the_drawn_ones(sample_site: pd.DataFrame, tmp_path: Path) -> None:
    from uwmarl_cli.grid.figures import save_heatmaps

    result = grid_samples(sample_site, GridOptions())
    written = save_heatmaps(result, sample_site, tmp_path)
    assert [w["file"] for w in written] == [h.file for h in heatmaps(result, sample_site)]
    assert all((tmp_path / w["file"]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for w in written)
