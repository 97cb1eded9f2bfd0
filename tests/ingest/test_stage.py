"""The ingest stage as a whole: what it writes into the campaign folder, and in which order."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import pytest

from uwmarl_cli import layout
from uwmarl_cli._atomic import write_bytes
from uwmarl_cli.ingest import ingest, stage
from uwmarl_cli.layout import SAMPLE_CAMPAIGN_DIR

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
