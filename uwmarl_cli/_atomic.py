"""Atomic writes: a reader never sees a half-written file or folder, and nothing foreign is replaced."""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import os
import re
import shutil
import tempfile
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import BinaryIO

from uwmarl_cli import layout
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
#: What `write_bytes` and `replace_dir` leave behind when the process is killed mid-write:
#: `.NAME.XXXXXXXX.tmp` (a file or folder) and `.NAME.XXXXXXXX.old`, XXXXXXXX from `tempfile`.
_LEFTOVER = re.compile(r"\.(.+)\.[a-z0-9_]{8}\.(?:tmp|old)")
_CAMPAIGN_NAMES = {
    MANIFEST_NAME, layout.SAMPLES, layout.INGEST_REPORT, layout.GRID_DIR, layout.TRAIN_DIR,
    layout.SWEEP_DIR, layout.PLAN_DIR, layout.REPORT_DIR,
}  # fmt: skip
#: Folders this process holds the lock of, with how many `locked` blocks hold each.
_HELD: dict[Path, int] = {}


@contextlib.contextmanager
def writing(path: Path) -> Iterator[None]:
    """Turn the operating system's errors on writing `path` into one `OutputError` naming it."""
    try:
        yield
    except OSError as exc:
        raise OutputError(f"{path}: cannot write ({os_reason(exc)})") from None


def os_reason(exc: OSError) -> str:
    """What an OS error means for the person at the terminal."""
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return "the disk is full; free some space or write elsewhere"
    if exc.errno == errno.EROFS:
        return "the file system is read-only"
    if exc.errno in (errno.EACCES, errno.EPERM):
        return "permission denied"
    return exc.strerror or str(exc)


def write_bytes(path: Path, data: bytes) -> None:
    """Write `data` to `path` through a temporary file in the same folder and a rename.

    Raises `OutputError` naming `path` when the system refuses (a full disk, a read-only or
    unwritable folder, a file where a folder should be); nothing is left behind.
    """
    write_with(path, lambda fh: fh.write(data))


def write_with(path: Path, write: Callable[[BinaryIO], object]) -> None:
    """Let `write` fill `path` through a temporary file in the same folder and a rename, as `write_bytes` does.

    For content made a part at a time (a Parquet file, row group by row group), so that it need
    not be held in memory whole.
    """
    with writing(path):
        _make_folder(path.parent)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        try:
            os.fchmod(fd, _FILE_MODE)
            with os.fdopen(fd, "wb") as fh:
                write(fh)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise


def _make_folder(folder: Path) -> None:
    """Create `folder` and its parents; raise `OutputError` when a file or a dead link is in the way."""
    _nearest_folder(folder)
    folder.mkdir(parents=True, exist_ok=True)


def _nearest_folder(path: Path) -> Path:
    """`path` or its nearest existing parent; `OutputError` when that is a file or a link leads nowhere."""
    for here in (path, *path.parents):
        if here.is_symlink() and not here.exists():
            raise OutputError(f"{here}: a symbolic link to nothing (or to itself); choose another output")
        if here.exists():
            break
    if not here.is_dir():
        raise OutputError(
            f"{here}: exists and is not a folder; choose another output"
            if here == path
            else f"{here}: is a file, not a folder; choose another output"
        )
    return here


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


def manifest_damage(folder: Path) -> str | None:
    """Why `folder/manifest.json` cannot be read as a JSON object (cut short, garbled); None when it can or is absent.

    A manifest that is an object of another tool is not damaged: it is someone else's.
    """
    path = folder / MANIFEST_NAME
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        return None
    except UnicodeDecodeError as exc:
        return f"not UTF-8 text (byte {exc.start})"
    except OSError as exc:
        return os_reason(exc)
    try:
        data = json.loads(text)
    except ValueError as exc:
        return f"not JSON ({exc})"
    return None if isinstance(data, dict) else "not a JSON object"


def rebuild_message(folder: Path) -> str:
    """The one-line refusal of a folder whose manifest is damaged, naming the way out."""
    return (
        f"{folder / MANIFEST_NAME}: damaged ({manifest_damage(folder)}); `uwmarl run --rebuild` "
        "recomputes the campaign and writes a new one"
    )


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
    """Raise `OutputError` unless `path` is absent, empty, or a folder uwmarl wrote (has its manifest).

    An absent `path` must be creatable: no file or dead link where one of its folders would be.
    """
    if _nearest_folder(path) != path:
        return
    with writing(path):
        if not any(path.iterdir()) or is_ours(path):
            return
    if manifest_damage(path) is not None:
        raise OutputError(rebuild_message(path))
    raise OutputError(f"{path}: folder holds files that uwmarl did not write; choose an empty or new folder")


@contextlib.contextmanager
def locked(folder: Path) -> Iterator[None]:
    """Hold `folder` (created if absent) for this process while it writes there.

    A second uwmarl process that asks for the same folder gets a one-line `OutputError`, not a
    share of the work. Taking the lock removes what a killed write left (`_LEFTOVER`): no one
    else can be writing it then. Re-entrant within a process; a folder created here and still
    empty at the end is removed again.
    """
    key = folder.resolve()
    if key in _HELD:
        _HELD[key] += 1
        try:
            yield
        finally:
            _HELD[key] -= 1
        return
    created = not folder.exists()
    with writing(folder):
        _make_folder(folder)
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        held = True
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise OutputError(
                f"{folder}: busy: another uwmarl process is writing this folder; wait for it to finish"
            ) from None
        except OSError as exc:
            # A file system without locks (some network mounts) is written unlocked, as before,
            # and what looks left over may be another writer's: it stays.
            if exc.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOTSUP, errno.EINVAL):
                raise OutputError(f"{folder}: cannot lock it for writing ({os_reason(exc)})") from None
            held = False
        _HELD[key] = 1
        try:
            if held:
                remove_leftovers(folder)
            yield
        finally:
            del _HELD[key]
            if created:
                with contextlib.suppress(OSError):
                    folder.rmdir()  # only when still empty
    finally:
        os.close(fd)


def remove_leftovers(folder: Path) -> list[str]:
    """Remove the temporary files and folders a killed write left in `folder`; return their names."""
    removed = []
    entries = sorted(os.scandir(folder), key=lambda e: e.name)
    # Only a temporary of something uwmarl writes here: a hidden `.x.20240101.old` of the user's stays.
    ours = {e.name for e in entries} | _CAMPAIGN_NAMES
    for entry in entries:
        match = _LEFTOVER.fullmatch(entry.name)
        if match is None or match[1] not in ours:
            continue
        with writing(folder / entry.name):
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(entry.path)
            else:
                os.unlink(entry.path)
        removed.append(entry.name)
    return removed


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
    with locked(path.parent):
        with writing(path):
            tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
            os.chmod(tmp, _DIR_MODE)
        try:
            yield tmp
            for rel in _beside_outputs(path):
                _carry(path, rel, tmp)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        with writing(path):
            try:
                old = None
                if path.exists():
                    old = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=path.parent))
                    os.replace(path, old / path.name)
                os.replace(tmp, path)
            except OSError:
                if old is not None and (old / path.name).exists():
                    os.replace(old / path.name, path)
                shutil.rmtree(tmp, ignore_errors=True)
                raise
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
