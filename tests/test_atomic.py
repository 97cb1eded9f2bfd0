"""Atomic writes: whole files or nothing, usual permissions, foreign folders left alone."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from uwmarl_cli._atomic import replace_dir, write_text
from uwmarl_cli.errors import OutputError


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
