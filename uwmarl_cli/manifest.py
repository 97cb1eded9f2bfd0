"""Provenance: every artifact records the tool version, its parameters, its inputs' hashes and (`seal`) its own.

`manifest.json` is the typed record `Manifest`: the stages build it, `run` compares it with
what a stage would record to reuse the stage's folder, and every reader gets it through `read`,
which names the file and the key of a damaged or hand-edited manifest.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from uwmarl_cli import __version__
from uwmarl_cli._atomic import MANIFEST_NAME, TOOL, manifest_damage, rebuild_message, sha256_file, write_text
from uwmarl_cli._fields import OMIT_NONE, decode_record, encode_record
from uwmarl_cli.errors import ArtifactError

__all__ = [
    "InputFile",
    "Manifest",
    "build",
    "dumps",
    "read",
    "require_current",
    "require_vouched",
    "seal",
    "sha256_file",
    "write",
]


@dataclass(frozen=True)
class InputFile:
    """An input as a manifest records it: its path (relative to the campaign), SHA-256 and size."""

    path: str
    sha256: str
    bytes: int


@dataclass(frozen=True)
class Manifest:
    """`manifest.json`: the uwmarl version, stage and parameters that made a folder, the files it
    was made from and, once sealed, the SHA-256 of each file it vouches for (`outputs`: relative
    path → SHA-256; empty while a stage that writes in place is writing)."""

    stage: str
    parameters: dict[str, Any] = field(default_factory=dict)
    inputs: tuple[InputFile, ...] = ()
    version: str = __version__
    tool: str = TOOL
    outputs: dict[str, str] | None = field(default=None, metadata=OMIT_NONE)

    def to_json(self) -> str:
        """The manifest as the one JSON form every artifact uses."""
        return dumps(encode_record(self))

    @classmethod
    def from_json(cls, data: object, source: Path | str, hint: str) -> Manifest:
        """Build a manifest from JSON `data` read from `source`, checking every key; `hint` says what to do."""
        return decode_record(cls, data, source, hint)

    def as_read(self) -> Manifest:
        """This manifest as reading it back gives it (its parameters' tuples become lists): what a
        folder's manifest is compared with."""
        return Manifest.from_json(json.loads(self.to_json()), "a manifest", "")

    def unsealed(self) -> Manifest:
        """The manifest without the outputs it vouches for: what the stage would record before writing."""
        return dataclasses.replace(self, outputs=None)


def build(
    stage: str,
    parameters: Mapping[str, Any],
    inputs: Iterable[Path],
    base: Path | None = None,
) -> Manifest:
    """Return a manifest for `stage`: version, parameters and the SHA-256 of each input file.

    Input paths are recorded relative to `base` when given (so a moved campaign still matches),
    and sorted, so the same run gives the same bytes. Raises `ArtifactError` when an input is an
    artifact whose own stage has not finished writing it (`require_vouched`).
    """
    inputs = list(inputs)
    require_vouched(inputs)
    records = [
        InputFile(p.name if base is None else _relative(p, base), sha256_file(p), p.stat().st_size) for p in inputs
    ]
    return Manifest(stage, dict(parameters), tuple(sorted(records, key=lambda r: r.path)))


def _relative(path: Path, base: Path) -> str:
    try:
        return path.resolve().relative_to(base.resolve()).as_posix()
    except ValueError:
        return path.resolve().as_posix()


def dumps(obj: Any) -> str:
    """Serialise JSON the one way every artifact uses: sorted keys, two-space indent, newline."""
    return json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n"


def write(folder: Path, manifest: Manifest) -> None:
    """Write `manifest.json` into `folder` atomically."""
    write_text(folder / MANIFEST_NAME, manifest.to_json())


def seal(folder: Path, manifest: Manifest) -> None:
    """Write `manifest.json` into a stage folder vouching for every file it holds by now.

    `outputs` maps each file's path relative to `folder` to its SHA-256: `uwmarl run` reuses the
    stage only while they are unchanged, and a later write carries over only what they do not name.
    """
    outputs = {
        p.relative_to(folder).as_posix(): sha256_file(p)
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p != folder / MANIFEST_NAME
    }
    write(folder, dataclasses.replace(manifest, outputs=outputs))


def read(folder: Path) -> Manifest:
    """Read a stage folder's manifest, or raise `ArtifactError` naming what is missing or wrong."""
    path = folder / MANIFEST_NAME
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ArtifactError(f"{folder}: no {MANIFEST_NAME}; run the stage that writes it first") from None
    except OSError as exc:
        raise ArtifactError(f"{path}: unreadable manifest ({exc.strerror or exc})") from None
    except ValueError:
        raise ArtifactError(rebuild_message(folder)) from None
    if not isinstance(data, dict):
        raise ArtifactError(rebuild_message(folder))
    if data.get("tool") != TOOL:
        raise ArtifactError(f"{path}: not a uwmarl manifest")
    return Manifest.from_json(data, path, "`uwmarl run --rebuild` recomputes the campaign and writes a new one")


def require_vouched(paths: Iterable[Path]) -> None:
    """Raise `ArtifactError` when one of `paths` lies in a folder whose stage has not finished writing it.

    A stage that writes into a folder it cannot swap whole (ingest, in the campaign root) first
    records a manifest that vouches for no output and last one with every output's hash; found
    in between (a write under way, or one killed), its files may be half old, half new.
    """
    for path in paths:
        folder = path.parent
        if path.name == MANIFEST_NAME or manifest_damage(folder) is not None:
            continue
        try:
            recorded = read(folder)
        except ArtifactError:
            continue  # not an artifact of ours: nothing vouches for it or against it
        if recorded.outputs == {}:
            stage = recorded.stage
            raise ArtifactError(
                f"{path}: the last `uwmarl {stage}` into {folder} did not finish (its {MANIFEST_NAME} "
                f"vouches for no output yet); run `uwmarl {stage}` or `uwmarl run` again"
            )


def require_current(folder: Path, inputs: Iterable[Path], base: Path) -> None:
    """Raise `ArtifactError` unless `folder`'s manifest records each of `inputs` with its current SHA-256.

    Paths are compared as `build` records them (relative to `base`, the campaign folder), so a
    stage refuses an artifact made from another version of its own input.
    """
    inputs = list(inputs)
    require_vouched(inputs)
    recorded = read(folder)
    hashes = {r.path: r.sha256 for r in recorded.inputs}
    rerun = f"rerun `uwmarl {recorded.stage} {base}`"
    for path in inputs:
        name = _relative(path, base)
        if not path.is_file():
            raise ArtifactError(f"{path}: missing, but {folder.name}/ was made from it; {rerun}")
        if hashes.get(name) != sha256_file(path):
            raise ArtifactError(f"{folder.name}/ was made from another {name}; {rerun}")
