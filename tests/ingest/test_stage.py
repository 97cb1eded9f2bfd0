"""The ingest stage as a whole: what it writes into the campaign folder, and in which order."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from uwmarl_cli import layout
from uwmarl_cli._atomic import write_bytes
from uwmarl_cli.ingest import Adapter, _mcap, adapter_for, collect_logs, ingest, stage
from uwmarl_cli.ingest.csv_adapter import CsvAdapter, write_survey_csv
from uwmarl_cli.ingest.mcap_writer import encode_blueos_mcap
from uwmarl_cli.layout import SAMPLE_CAMPAIGN_DIR
from uwmarl_cli.mavlink.writer import Message

SITE = SAMPLE_CAMPAIGN_DIR / "raritan"


def _manifest(campaign: Path) -> dict[str, Any]:
    return dict(json.loads((campaign / "manifest.json").read_text(encoding="utf-8")))


def test_manifest_records_the_hash_of_every_file_it_wrote(tmp_path: Path) -> None:
    out = tmp_path / "campaign"
    ingest([SITE / "raritan-sys1-surface.tlog"], out)
    outputs = _manifest(out)["outputs"]
    assert outputs == {
        name: hashlib.sha256((out / name).read_bytes()).hexdigest()
        for name in (layout.SAMPLES, layout.INGEST_REPORT)
    }


def test_an_interrupted_reingest_leaves_no_new_samples_under_the_old_manifest(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "campaign"
    ingest([SITE / "raritan-sys1-surface.tlog"], out)
    old_samples = (out / layout.SAMPLES).read_bytes()

    def interrupted(path: Path, data: bytes) -> None:
        write_bytes(path, data)  # the new samples land, then the run dies
        raise KeyboardInterrupt

    monkeypatch.setattr(stage, "write_bytes", interrupted)
    with pytest.raises(KeyboardInterrupt):
        ingest([SITE / "raritan-sys2-dvl.tlog"], out)
    new_samples = (out / layout.SAMPLES).read_bytes()
    assert new_samples != old_samples
    left = _manifest(out)
    # The manifest on disk belongs to the interrupted run and vouches for no output.
    assert [i["path"] for i in left["inputs"]] == ["raritan-sys2-dvl.tlog"]
    assert left["outputs"] == {}
    monkeypatch.undo()
    ingest([SITE / "raritan-sys2-dvl.tlog"], out)  # the folder is still ours to replace
    assert _manifest(out)["outputs"][layout.SAMPLES] == hashlib.sha256(new_samples).hexdigest()


def test_ingesting_a_folder_into_itself_twice_gives_the_same_samples(tmp_path: Path) -> None:
    folder = tmp_path / "day"
    folder.mkdir()
    (folder / "dive.tlog").write_bytes((SITE / "raritan-sys1-surface.tlog").read_bytes())
    out = folder / "out"
    first = ingest([folder], out)
    # A later export inside the campaign folder reads as a survey CSV: it must not come back in.
    write_survey_csv(out / "exports" / "samples.csv", first.samples, ["temperature_c"])
    assert isinstance(adapter_for(out / "exports" / "samples.csv"), CsvAdapter)
    first_bytes = (out / layout.SAMPLES).read_bytes()
    second = ingest([folder], out)
    assert (out / layout.SAMPLES).read_bytes() == first_bytes
    assert second.report["ignored_files"] == []
    assert [f["path"] for f in second.report["files"]] == [str(folder / "dive.tlog")]


def test_a_foreign_manifest_does_not_hide_a_folder(tmp_path: Path) -> None:
    (tmp_path / "logs").mkdir()
    (tmp_path / "logs" / "manifest.json").write_text('{"name": "my notes"}', encoding="utf-8")
    (tmp_path / "logs" / "dive.tlog").write_bytes((SITE / "raritan-sys1-surface.tlog").read_bytes())
    logs, skipped = collect_logs([tmp_path])
    assert [p.name for p, _ in logs] == ["dive.tlog"]
    assert [(s.path.name, s.reason) for s in skipped] == [("manifest.json", "not a log format uwmarl reads")]


def test_each_input_is_sniffed_once_and_a_cut_off_mcap_only_at_its_head(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    dive = [
        (1_563_285_600_000_000_000 + k * 10_000_000, Message("SCALED_PRESSURE2", {"temperature": 1200 + k}))
        for k in range(3000)
    ]
    data = encode_blueos_mcap(dive, chunk_size=4096)
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) * 3 // 4])  # no summary, no footer
    (tmp_path / "dive.tlog").write_bytes((SITE / "raritan-sys1-surface.tlog").read_bytes())
    sniffed: list[Path] = []
    records_read: list[object] = []
    real_sniff, real_records = stage.sniff, _mcap._records

    def counting_sniff(path: Path) -> Adapter | None:
        sniffed.append(path)
        return real_sniff(path)

    def counting_records(path: Path, emit_chunks: bool) -> Iterator[object]:
        for record in real_records(path, emit_chunks):
            records_read.append(record)
            yield record

    monkeypatch.setattr(stage, "sniff", counting_sniff)
    monkeypatch.setattr(_mcap, "_records", counting_records)
    logs, _ = collect_logs([tmp_path])
    assert sorted(p.name for p in sniffed) == ["cut.mcap", "dive.tlog"]
    assert {p.name: a.name for p, a in logs} == {"cut.mcap": "blueos-mcap", "dive.tlog": "tlog"}
    assert len(records_read) <= 3  # header, maybe a schema, the first chunk: never the whole file
    sniffed.clear()
    ingest([tmp_path], tmp_path / "out")
    assert sorted(p.name for p in sniffed) == ["cut.mcap", "dive.tlog"]


def test_samples_parquet_keeps_a_dictionary_for_every_column_but_the_time(tmp_path: Path) -> None:
    import pyarrow.parquet as pq

    out = tmp_path / "campaign"
    ingest([SITE / "raritan-sys1-surface.tlog"], out)
    chunks = pq.ParquetFile(out / layout.SAMPLES).metadata.row_group(0)
    encodings = {chunks.column(i).path_in_schema: chunks.column(i).encodings for i in range(chunks.num_columns)}
    assert "RLE_DICTIONARY" not in encodings.pop("time_ns")
    assert all("RLE_DICTIONARY" in e for e in encodings.values()), encodings


def test_a_settings_file_beside_the_logs_is_no_skipped_file_but_a_note_is(tmp_path: Path) -> None:
    (tmp_path / "campaign.toml").write_text("[ingest]\ntolerance_s = 1.0\n", encoding="utf-8")
    (tmp_path / "notes.txt").write_text("river high after rain", encoding="utf-8")
    (tmp_path / "dive.tlog").write_bytes((SITE / "raritan-sys1-surface.tlog").read_bytes())
    logs, skipped = collect_logs([tmp_path])
    assert [p.name for p, _ in logs] == ["dive.tlog"]
    assert [(s.path.name, s.reason) for s in skipped] == [("notes.txt", "not a log format uwmarl reads")]
