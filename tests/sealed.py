"""A stage folder's manifest as the tests compare it: its `outputs` checked, then set aside."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from uwmarl_cli import manifest


def sealed_manifest(folder: Path) -> dict[str, Any]:
    """`folder`'s manifest without `outputs`, once each file they vouch for is there with its hash."""
    recorded = manifest.read(folder)
    outputs = recorded.pop("outputs")
    assert outputs, f"{folder}: the manifest vouches for no file"
    changed = [name for name, sha256 in outputs.items() if manifest.sha256_file(folder / name) != sha256]
    assert not changed, f"{folder}: {changed} differ from their recorded hashes"
    return recorded
