"""Atomic writes: a reader never sees a half-written file or folder, and nothing foreign is replaced."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from uwmarl_cli.errors import OutputError

MANIFEST_NAME = "manifest.json"
#: The `tool` every uwmarl manifest records; a `manifest.json` without it is someone else's.
TOOL = "uwmarl"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# mkstemp/mkdtemp create private (0600/0700) entries; what we publish gets the usual modes.
_UMASK = _umask()
_FILE_MODE = 0o666 & ~_UMASK
_DIR_MODE = 0o777 & ~_UMASK


def write_bytes(path: Path, data: bytes) -> None:
    """Write `data` to `path` through a temporary file in the same folder and a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, _FILE_MODE)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_text(path: Path, text: str) -> None:
    """Write UTF-8 `text` to `path` atomically."""
    write_bytes(path, text.encode("utf-8"))


def is_ours(folder: Path) -> bool:
    """True when `folder` holds a manifest that uwmarl wrote."""
    try:
        data = json.loads((folder / MANIFEST_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and data.get("tool") == TOOL


def check_replaceable_dir(path: Path) -> None:
    """Raise `OutputError` unless `path` is absent, empty, or a folder uwmarl wrote (has its manifest)."""
    if not path.exists():
        return
    if not path.is_dir():
        raise OutputError(f"{path}: exists and is not a folder; choose another output")
    if any(path.iterdir()) and not is_ours(path):
        raise OutputError(
            f"{path}: folder holds files that uwmarl did not write; choose an empty or new folder"
        )


@contextlib.contextmanager
def replace_dir(path: Path) -> Iterator[Path]:
    """Yield a fresh temporary folder; on success it atomically takes the place of `path`.

    The caller writes every file (including `manifest.json`) into the yielded folder. If the
    block raises, `path` is left exactly as it was.
    """
    check_replaceable_dir(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    os.chmod(tmp, _DIR_MODE)
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if path.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=path.parent))
        os.replace(path, old / path.name)
    os.replace(tmp, path)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
