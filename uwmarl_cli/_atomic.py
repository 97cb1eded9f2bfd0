"""Atomic writes: a reader never sees a half-written file or folder, and nothing foreign is replaced."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path

from uwmarl_cli.errors import OutputError

MANIFEST_NAME = "manifest.json"
#: The `tool` every uwmarl manifest records; a `manifest.json` without it is someone else's.
TOOL = "uwmarl"
_CHUNK = 1 << 20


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


def sha256_file(path: Path) -> str:
    """Return the hex SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        while chunk := fh.read(_CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


def changed_files(base: Path, recorded: Iterable[tuple[str, str]]) -> list[str]:
    """Of the recorded (path relative to `base`, SHA-256) pairs, the paths that are gone or differ now."""
    return [
        name for name, sha256 in recorded if not (base / name).is_file() or sha256_file(base / name) != sha256
    ]


def _manifest(folder: Path) -> dict[str, object] | None:
    try:
        data = json.loads((folder / MANIFEST_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and data.get("tool") == TOOL else None


def is_ours(folder: Path) -> bool:
    """True when `folder` holds a manifest that uwmarl wrote."""
    return _manifest(folder) is not None


def vouched_outputs(folder: Path) -> Mapping[str, str]:
    """The files uwmarl's manifest in `folder` vouches for: relative path → SHA-256 (`outputs`).

    Empty when it vouches for none: no manifest of ours, one written before manifests recorded
    their outputs, or the empty `outputs` of a write still in progress.
    """
    outputs = (_manifest(folder) or {}).get("outputs")
    if not isinstance(outputs, dict):
        return {}
    return {str(k): str(v) for k, v in outputs.items()}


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
    block raises, `path` is left exactly as it was. What `path` holds beside the outputs its
    manifest vouches for (a user's notes, links, folders, even ones added while the stage ran)
    is carried into the new folder; one in the way of a new output stops the swap with a
    one-line error and leaves `path` as it was.
    """
    check_replaceable_dir(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    os.chmod(tmp, _DIR_MODE)
    try:
        yield tmp
        for rel in _beside_outputs(path):
            _carry(path, rel, tmp)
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


def _beside_outputs(path: Path) -> list[str]:
    """Files, links and empty folders in `path` its manifest does not vouch for (none if it vouches for nothing)."""
    outputs = vouched_outputs(path)
    if not outputs:
        return []
    found = []
    for root, folders, files in os.walk(path):  # not into linked folders: a link is one entry
        here = Path(root)
        links = [name for name in folders if (here / name).is_symlink()]
        found += [(here / name).relative_to(path).as_posix() for name in (*files, *links)]
        if here != path and not folders and not files:
            found.append(here.relative_to(path).as_posix())
    return sorted(rel for rel in found if rel not in outputs and rel != MANIFEST_NAME)


def _carry(path: Path, rel: str, tmp: Path) -> None:
    """Copy entry `rel` of `path` into the new folder `tmp` as it is (a link stays a link)."""
    source, target = path / rel, tmp / rel
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        if source.is_symlink():
            os.symlink(os.readlink(source), target)
        elif source.is_dir():
            target.mkdir(exist_ok=True)
        elif target.exists():
            raise FileExistsError(target)
        else:
            shutil.copy2(source, target)
    except (FileExistsError, NotADirectoryError) as exc:
        raise OutputError(
            f"{source}: uwmarl did not write it and now writes a file of that name; "
            f"move it out of {path}, then run again"
        ) from exc
    except OSError as exc:
        raise OutputError(
            f"{source}: cannot carry it into the new {path.name}/ ({exc.strerror or exc})"
        ) from exc
