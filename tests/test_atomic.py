"""Atomic writes: whole files or nothing, usual permissions, foreign folders left alone."""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path

import pytest

from uwmarl_cli._atomic import locked, remove_leftovers, replace_dir, sha256_file, write_text
from uwmarl_cli.errors import OutputError
from uwmarl_cli.manifest import Manifest, read, seal


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_written_files_and_folders_get_the_usual_permissions(tmp_path: Path) -> None:
    umask = os.umask(0)
    os.umask(umask)
    write_text(tmp_path / "a.txt", "x")
    with replace_dir(tmp_path / "stage") as tmp:
        write_text(tmp / "manifest.json", "{}")
    # The modes `open()` and `mkdir()` would give, not mkstemp's private 0600/0700.
    assert _mode(tmp_path / "a.txt") == 0o666 & ~umask
    assert _mode(tmp_path / "stage") == 0o777 & ~umask
    assert _mode(tmp_path / "stage" / "manifest.json") == 0o666 & ~umask


def test_a_failed_stage_leaves_the_old_folder_as_it_was(tmp_path: Path) -> None:
    stage = tmp_path / "grid"
    with replace_dir(stage) as tmp:
        write_text(tmp / "manifest.json", '{"tool": "uwmarl", "run": "old"}')
    with pytest.raises(RuntimeError), replace_dir(stage) as tmp:
        write_text(tmp / "manifest.json", '{"tool": "uwmarl", "run": "new"}')
        raise RuntimeError("interrupted")
    assert (stage / "manifest.json").read_text() == '{"tool": "uwmarl", "run": "old"}'
    assert [p.name for p in tmp_path.iterdir()] == ["grid"]


def test_a_folder_uwmarl_did_not_write_is_refused_untouched(tmp_path: Path) -> None:
    stage = tmp_path / "grid"
    stage.mkdir()
    (stage / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="did not write"), replace_dir(stage):
        pass
    assert [p.name for p in stage.iterdir()] == ["notes.txt"]


def test_a_manifest_json_of_another_tool_does_not_make_a_folder_ours(tmp_path: Path) -> None:
    stage = tmp_path / "report"
    stage.mkdir()
    (stage / "manifest.json").write_text('{"name": "my web app", "start_url": "/"}')
    (stage / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="did not write"), replace_dir(stage):
        pass
    assert sorted(p.name for p in stage.iterdir()) == ["manifest.json", "notes.txt"]


def _stage(tmp: Path, run: str) -> None:
    write_text(tmp / "map.png", f"map of {run}")
    (tmp / "figures").mkdir()
    write_text(tmp / "figures" / "a.png", f"figure of {run}")
    seal(tmp, Manifest("grid", {"run": run}))


def test_files_put_beside_a_stages_outputs_are_carried_into_its_next_version(tmp_path: Path) -> None:
    stage = tmp_path / "grid"
    with replace_dir(stage) as tmp:
        _stage(tmp, "old")
    assert read(stage).outputs == {
        "figures/a.png": sha256_file(stage / "figures" / "a.png"),
        "map.png": sha256_file(stage / "map.png"),
    }
    (stage / "notes.txt").write_text("mine")
    (stage / "figures" / "annotated.png").write_text("my drawing")
    with replace_dir(stage) as tmp:
        _stage(tmp, "new")
    assert (stage / "map.png").read_text() == "map of new"
    assert (stage / "notes.txt").read_text() == "mine"
    assert (stage / "figures" / "annotated.png").read_text() == "my drawing"
    assert set(read(stage).outputs or {}) == {"figures/a.png", "map.png"}  # vouching still for its own alone
    assert [p.name for p in tmp_path.iterdir()] == ["grid"]


@pytest.mark.parametrize(
    ("mine", "new_output"),
    [("extra.png", "extra.png"), ("layers/mine.txt", "layers")],
    ids=["a file of the same name", "a folder where the new file goes"],
)
def test_a_users_entry_in_the_way_of_a_new_output_stops_the_replacement(
    tmp_path: Path, mine: str, new_output: str
) -> None:
    stage = tmp_path / "grid"
    with replace_dir(stage) as tmp:
        write_text(tmp / "map.png", "map of old")
        seal(tmp, Manifest("grid"))
    write_text(stage / mine, "mine")
    clash = f"{re.escape(mine)}: uwmarl did not write it and now writes a file of that name"
    with pytest.raises(OutputError, match=clash), replace_dir(stage) as tmp:
        _stage(tmp, "new")
        write_text(tmp / new_output, "an output that is new in this version")
    assert (stage / mine).read_text() == "mine" and (stage / "map.png").read_text() == "map of old"
    assert [p.name for p in tmp_path.iterdir()] == ["grid"]


def test_notes_added_while_a_stage_runs_and_links_and_empty_folders_are_carried_as_they_are(
    tmp_path: Path,
) -> None:
    stage = tmp_path / "train"
    with replace_dir(stage) as tmp:
        _stage(tmp, "old")
    elsewhere = tmp_path / "field-photos"
    elsewhere.mkdir()
    (stage / "photos").symlink_to(elsewhere)
    (stage / "latest.png").symlink_to("map.png")
    (stage / "gone").symlink_to(tmp_path / "nothing-here")
    (stage / "to-sort").mkdir()
    with replace_dir(stage) as tmp:
        (stage / "notes.txt").write_text("written during the run")
        _stage(tmp, "new")
    assert (stage / "notes.txt").read_text() == "written during the run"
    assert os.readlink(stage / "photos") == str(elsewhere) and (stage / "photos").is_dir()
    assert os.readlink(stage / "latest.png") == "map.png"
    assert (stage / "latest.png").read_text() == "map of new"
    assert (stage / "gone").is_symlink() and not (stage / "gone").exists()
    assert (stage / "to-sort").is_dir() and not any((stage / "to-sort").iterdir())
    assert elsewhere.is_dir()


def test_a_write_under_a_file_is_one_output_error_naming_the_file(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match=r"notes.txt: is a file, not a folder; choose another output$"):
        write_text(tmp_path / "notes.txt" / "grid" / "grid.json", "{}")
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]


def test_the_lock_is_reentrant_in_a_process_and_removes_the_empty_folder_it_made(tmp_path: Path) -> None:
    folder = tmp_path / "campaign"
    with locked(folder), locked(folder):
        assert folder.is_dir()
    assert not folder.exists()
    with locked(folder):
        write_text(folder / "kept.txt", "x")
    assert (folder / "kept.txt").read_text() == "x"


def test_only_temporaries_of_what_uwmarl_writes_are_removed_as_leftovers(tmp_path: Path) -> None:
    (tmp_path / "samples.parquet").write_text("x")
    for name in (".samples.parquet.k2j3h4g5.tmp", ".manifest.json.abcd_123.tmp"):
        (tmp_path / name).write_text("half")
    for name in (".grid.x1y2z3w4.tmp", ".plan.qwertyui.old"):
        (tmp_path / name / "inner").mkdir(parents=True)
    (tmp_path / ".notes.20240101.old").write_text("mine")  # shaped like one, of nothing uwmarl writes
    (tmp_path / "grid.tmp").write_text("mine")
    assert remove_leftovers(tmp_path) == [
        ".grid.x1y2z3w4.tmp", ".manifest.json.abcd_123.tmp", ".plan.qwertyui.old", ".samples.parquet.k2j3h4g5.tmp",
    ]  # fmt: skip
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        ".notes.20240101.old",
        "grid.tmp",
        "samples.parquet",
    ]
