"""Provenance: every artifact records the tool version, its parameters, its inputs' hashes and (`seal`) its own."""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from uwmarl_cli import __version__
from uwmarl_cli._atomic import MANIFEST_NAME, TOOL, manifest_damage, rebuild_message, sha256_file, write_text
from uwmarl_cli.errors import ArtifactError

__all__ = ["build", "dumps", "read", "require_current", "require_vouched", "seal", "sha256_file", "write"]


def build(
    stage: str,
    parameters: Mapping[str, Any],
    inputs: Iterable[Path],
    base: Path | None = None,
) -> dict[str, Any]:
    """Return a manifest for `stage`: version, parameters and the SHA-256 of each input file.

    Input paths are recorded relative to `base` when given (so a moved campaign still matches),
    and sorted, so the same run gives the same bytes. Raises `ArtifactError` when an input is an
    artifact whose own stage has not finished writing it (`require_vouched`).
    """
    inputs = list(inputs)
    require_vouched(inputs)
    records: list[dict[str, Any]] = []
    for p in inputs:
        name = p.name if base is None else _relative(p, base)
        records.append({"path": name, "sha256": sha256_file(p), "bytes": p.stat().st_size})
    records.sort(key=lambda r: str(r["path"]))
    return {
        "tool": TOOL,
        "version": __version__,
        "stage": stage,
        "parameters": dict(parameters),
        "inputs": records,
    }


def _relative(path: Path, base: Path) -> str:
    try:
        return path.resolve().relative_to(base.resolve()).as_posix()
    except ValueError:
        return path.resolve().as_posix()


def dumps(obj: Any) -> str:
    """Serialise JSON the one way every artifact uses: sorted keys, two-space indent, newline."""
    return json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n"


def write(folder: Path, manifest: Mapping[str, Any]) -> None:
    """Write `manifest.json` into `folder` atomically."""
    write_text(folder / MANIFEST_NAME, dumps(manifest))


def seal(folder: Path, manifest: Mapping[str, Any]) -> None:
    """Write `manifest.json` into a stage folder vouching for every file it holds by now.

    `outputs` maps each file's path relative to `folder` to its SHA-256: `uwmarl run` reuses the
    stage only while they are unchanged, and a later write carries over only what they do not name.
    """
    outputs = {
        p.relative_to(folder).as_posix(): sha256_file(p)
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p != folder / MANIFEST_NAME
    }
    write(folder, {**manifest, "outputs": outputs})


def read(folder: Path) -> dict[str, Any]:
    """Read a stage folder's manifest, or raise `ArtifactError` naming what is missing."""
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
    return data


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
        if recorded.get("outputs") == {}:
            stage = recorded.get("stage", "the stage")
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
    hashes = {r.get("path"): r.get("sha256") for r in recorded.get("inputs", []) if isinstance(r, dict)}
    rerun = f"rerun `uwmarl {recorded.get('stage', folder.name)} {base}`"
    for path in inputs:
        name = _relative(path, base)
        if not path.is_file():
            raise ArtifactError(f"{path}: missing, but {folder.name}/ was made from it; {rerun}")
        if hashes.get(name) != sha256_file(path):
            raise ArtifactError(f"{folder.name}/ was made from another {name}; {rerun}")
