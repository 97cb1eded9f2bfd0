"""Reuse in `uwmarl run`: a stage is reused only when it wrote what the run expects and its outputs are intact."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from common import sealed_manifest

from uwmarl_cli import grid, ingest, manifest, report
from uwmarl_cli.errors import ArtifactError
from uwmarl_cli.layout import SAMPLE_CAMPAIGN_DIR, SAMPLES
from uwmarl_cli.marl import stage as train
from uwmarl_cli.marl import sweep
from uwmarl_cli.marl.options import SweepOptions, TrainOptions
from uwmarl_cli.plan import stage as plan
from uwmarl_cli.plan.options import PlanOptions
from uwmarl_cli.run import SAMPLE_FLEET, RunOptions, Site, is_current, run_pipeline

# Short learning runs and a tiny study: reuse depends on manifests and hashes, not on how long a stage learned.
OPTIONS = RunOptions(
    train=TrainOptions(steps=200),
    sweep=SweepOptions(agents=(1, 2), a_half=(200.0,), t_half=(200.0,), seeds=2, steps=200),
    plan=PlanOptions(steps=200),
)


def run(site: Site, out: Path) -> dict[str, str]:
    """Run the pipeline for one site; return each stage's status."""
    return {o.stage: o.status for o in run_pipeline([site], out, OPTIONS).outcomes}


@pytest.fixture(scope="module")
def lake(tmp_path_factory: pytest.TempPathFactory) -> tuple[Site, Path]:
    """A site of the sample campaign's logs, run once into a campaign folder."""
    logs = tmp_path_factory.mktemp("logs") / "lake"
    shutil.copytree(SAMPLE_CAMPAIGN_DIR / "raritan", logs)
    # A campaign file's name for a vehicle's logs, as the example fleet calls it.
    site = Site("lake", (logs,), SAMPLE_FLEET, {next(iter(sorted(logs.glob("*sys1*")))): "sys1"})
    out = tmp_path_factory.mktemp("run") / "lake"
    assert set(run(site, out).values()) == {"computed"}
    return site, out


@pytest.fixture
def copy(lake: tuple[Site, Path], tmp_path: Path) -> tuple[Site, Path]:
    """The run's campaign folder copied, so a test may damage it."""
    site, out = lake
    shutil.copytree(out, tmp_path / "lake")
    return site, tmp_path / "lake"


def test_ingest_writes_exactly_its_expected_manifest_and_the_hashes_of_its_outputs(
    lake: tuple[Site, Path],
) -> None:
    site, out = lake
    recorded = manifest.read(out)
    outputs = recorded.outputs
    expected = ingest.expected_manifest(site.inputs, OPTIONS.ingest, vehicle_names=site.vehicle_names)
    assert recorded.unsealed() == expected.as_read()
    (named,) = site.vehicle_names
    assert recorded.parameters["vehicles"] == {named.name: "sys1"}
    assert outputs == {name: manifest.sha256_file(out / name) for name in (SAMPLES, "ingest.json")}


def test_every_later_stage_writes_exactly_its_expected_manifest(lake: tuple[Site, Path]) -> None:
    site, out = lake
    assert OPTIONS.sweep is not None and site.fleet is not None
    assert sealed_manifest(out / "grid") == grid.expected_manifest(out, OPTIONS.grid).as_read()
    assert sealed_manifest(out / "train") == train.expected_manifest(out, OPTIONS.train).as_read()
    assert sealed_manifest(out / "sweep") == sweep.expected_manifest(out, OPTIONS.sweep).as_read()
    assert sealed_manifest(out / "plan") == plan.expected_manifest(out, site.fleet, OPTIONS.plan).as_read()
    assert sealed_manifest(out / "report") == report.expected_manifest(out).as_read()


def test_a_vehicle_renamed_in_the_campaign_file_makes_the_ingest_stale(lake: tuple[Site, Path]) -> None:
    site, out = lake
    renamed = {path: "bravo" for path in site.vehicle_names}
    assert is_current(
        out, ingest.expected_manifest(site.inputs, OPTIONS.ingest, vehicle_names=site.vehicle_names)
    )
    assert not is_current(out, ingest.expected_manifest(site.inputs, OPTIONS.ingest, vehicle_names=renamed))


def test_a_hand_edited_samples_table_is_recomputed_and_the_later_stages_reused(
    copy: tuple[Site, Path],
) -> None:
    site, out = copy
    original = (out / SAMPLES).read_bytes()
    table = pq.read_table(out / SAMPLES)
    pq.write_table(table.slice(0, table.num_rows - 1), out / SAMPLES)  # a row deleted by hand
    done = run(site, out)
    assert done["ingest"] == "computed"
    # Ingest gives the same bytes again, so nothing made from them is stale.
    assert (out / SAMPLES).read_bytes() == original
    assert {done[s] for s in ("grid", "train", "sweep", "plan", "report")} == {"reused"}


def test_a_half_rewritten_ingest_report_is_recomputed(copy: tuple[Site, Path]) -> None:
    site, out = copy
    with (out / "ingest.json").open("ab") as fh:
        fh.write(b" ")
    assert run(site, out)["ingest"] == "computed"


def test_a_missing_output_is_recomputed(copy: tuple[Site, Path]) -> None:
    site, out = copy
    (out / SAMPLES).unlink()
    assert run(site, out)["ingest"] == "computed"
    assert (out / SAMPLES).is_file()


def test_a_manifest_left_by_an_interrupted_ingest_vouches_for_nothing(copy: tuple[Site, Path]) -> None:
    site, out = copy
    expected = ingest.expected_manifest(site.inputs, OPTIONS.ingest, vehicle_names=site.vehicle_names)
    assert is_current(out, expected)
    # Ingest writes this first and the hashes of what it wrote last.
    manifest.write(out, dataclasses.replace(manifest.read(out), outputs={}))
    assert not is_current(out, expected)
    assert run(site, out)["ingest"] == "computed"
    assert is_current(out, expected)


def test_a_hand_edited_manifest_is_read_as_its_record_naming_the_key_and_its_stage_is_recomputed(
    copy: tuple[Site, Path],
) -> None:
    site, out = copy
    path = out / "grid" / "manifest.json"
    doc = json.loads(path.read_text(encoding="utf-8"))
    path.write_text(json.dumps({**doc, "inputs": [{**doc["inputs"][0], "bytes": "many"}]}), encoding="utf-8")
    with pytest.raises(ArtifactError, match=r"grid/manifest\.json: inputs\[0\]\.bytes is \"many\"; expected a whole number"):
        manifest.read(out / "grid")
    done = run(site, out)
    assert (done["ingest"], done["grid"]) == ("reused", "computed")
    assert manifest.read(out / "grid").inputs[0].bytes == (out / SAMPLES).stat().st_size


def test_a_damaged_mission_is_recomputed_and_notes_beside_it_are_kept(copy: tuple[Site, Path]) -> None:
    site, out = copy
    mission = sorted((out / "plan").glob("*.plan"))[0]
    original = mission.read_bytes()
    mission.write_bytes(original[: len(original) // 2])  # a copy cut short
    (out / "plan" / "deck-notes.txt").write_text("sys1 launched 14:05")
    done = run(site, out)
    assert done["plan"] == "computed"
    assert {done[s] for s in ("ingest", "grid", "train", "sweep")} == {"reused"}
    assert mission.read_bytes() == original
    assert (out / "plan" / "deck-notes.txt").read_text() == "sys1 launched 14:05"
    # Outputs alone are vouched for: the notes do not make the plan stale on the next run.
    assert "deck-notes.txt" not in (manifest.read(out / "plan").outputs or {})
    assert run(site, out)["plan"] == "reused"
