"""The walk-through notebook runs: every code cell, in order, in a fresh interpreter."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

NOTEBOOK = Path(__file__).resolve().parent.parent / "notebooks" / "walkthrough.ipynb"
# Runs each cell's source in one shared namespace, as a kernel would, and stops at the first
# exception with the cell's number; the last expression of a cell is evaluated like a kernel does.
DRIVER = """
import ast, json, sys, traceback
cells = json.load(open(sys.argv[1], encoding="utf-8"))
scope = {"__name__": "__main__"}
for number, source in enumerate(cells, 1):
    tree = ast.parse(source, f"cell {number}")
    last = tree.body.pop() if tree.body and isinstance(tree.body[-1], ast.Expr) else None
    try:
        exec(compile(tree, f"cell {number}", "exec"), scope)
        if last is not None:
            print(repr(eval(compile(ast.Expression(last.value), f"cell {number}", "eval"), scope)))
    except BaseException:
        traceback.print_exc()
        print(f"cell {number} failed", file=sys.stderr)
        sys.exit(1)
print(f"{len(cells)} cells ran")
"""


def code_cells(path: Path) -> list[str]:
    """The sources of a notebook's code cells, in order."""
    doc = json.loads(path.read_text(encoding="utf-8"))
    return ["".join(c["source"]) for c in doc["cells"] if c["cell_type"] == "code"]


def test_notebook_has_code_and_only_uses_the_public_package() -> None:
    cells = code_cells(NOTEBOOK)
    assert len(cells) >= 5
    imports = [line for cell in cells for line in cell.splitlines() if line.startswith(("import ", "from "))]
    assert all("uwmarl_cli" not in line or "._" not in line for line in imports), imports


@pytest.mark.slow
def test_every_cell_of_the_notebook_runs(tmp_path: Path) -> None:
    cells_file = tmp_path / "cells.json"
    cells = code_cells(NOTEBOOK)
    cells_file.write_text(json.dumps(cells), encoding="utf-8")
    done = subprocess.run(
        [sys.executable, "-c", DRIVER, str(cells_file)],
        cwd=tmp_path, env={**os.environ, "TMPDIR": str(tmp_path)}, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-4000:]
    assert done.stdout.strip().endswith(f"{len(cells)} cells ran")
    # The last cell reruns the whole chain with the notebook's parameters: only the report may change.
    assert "'ingest': 'reused', 'grid': 'reused', 'train': 'reused'" in done.stdout
    assert "'plan': 'reused'" in done.stdout
