"""`grid.json`, the grid's description, as a typed record: what `grid.stage` writes and every reader reads.

It holds the grid's spec, the variable and its variance settings, the depth layers, the cells
outside the region, where the samples went, the highest-variance cells, the figures drawn, the
quality flags kept, warnings and the stage's manifest. `GridFile.read` names the file and key of
a damaged or hand-edited description.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from uwmarl_cli import manifest
from uwmarl_cli._fields import Fields, decode_record, encode_record, read_fields
from uwmarl_cli.grid.spec import GridSpec
from uwmarl_cli.manifest import Manifest

#: What a reader of a missing or damaged description is told to do.
REGRID = "rerun `uwmarl grid`"
#: How rows and columns lie on the map, said in the file for a person reading it.
ORIENTATION = "row 0 is the north edge, column 0 the west edge; Up = north = row - 1"


@dataclass(frozen=True)
class SampleCounts:
    """Where the samples went: inside the grid, outside its region, without a position, value or layer."""

    total: int
    inside: int
    outside_region: int
    no_position: int
    no_value: int
    no_layer: int = 0


@dataclass(frozen=True)
class HotCell:
    """A layer's cell of highest variance."""

    layer: int
    row: int
    col: int
    var: float


@dataclass(frozen=True)
class Heatmap:
    """A heatmap the grid drew: its layer, what it shows (mean, var, reward, count) and its file."""

    layer: int
    kind: str
    file: str


@dataclass(frozen=True)
class QcKept:
    """The QARTOD flags whose samples were gridded, and how many samples the others left out."""

    kept_flags: list[int]
    excluded: int


@dataclass(frozen=True)
class GridFile:
    """The grid's description (`spec` as `GridSpec.to_dict` gives it; `grid_spec` checks and builds it)."""

    spec: dict[str, Any]
    variable: str
    ddof: int
    min_samples: int
    #: Per layer: None (all depths) or (top, bottom) in metres, bottom None for no bottom.
    layers: list[tuple[float, float | None] | None]
    samples: SampleCounts
    manifest: Manifest
    orientation: str = ORIENTATION
    excluded_cells: list[tuple[int, int]] = field(default_factory=list)
    highest_variance: list[HotCell] = field(default_factory=list)
    figures: list[Heatmap] = field(default_factory=list)
    qc: QcKept | None = None
    warnings: list[str] = field(default_factory=list)

    def to_json(self) -> str:
        """The description as the one JSON form every artifact uses (sorted keys, indented)."""
        return manifest.dumps(encode_record(self))

    def grid_spec(self, source: Path | str) -> GridSpec:
        """The grid's spec, its types, sizes and CRS checked; `source` names the file in errors."""
        return GridSpec.from_dict(self.spec, source)

    @classmethod
    def from_json(cls, data: object, source: Path | str) -> GridFile:
        """Build the description from JSON `data` read from `source`, checking every key and bound."""
        doc = decode_record(cls, data, source, REGRID)
        fields = Fields(data, source, REGRID)
        if doc.ddof < 0:
            raise fields.error("ddof", doc.ddof, "a whole number of at least 0")
        if doc.min_samples < 1:
            raise fields.error("min_samples", doc.min_samples, "a whole number of at least 1")
        if not doc.layers:
            raise fields.error("layers", doc.layers, "a non-empty list of null or [top, bottom or null] depths")
        return doc

    @classmethod
    def read(cls, path: Path) -> GridFile:
        """Read `grid.json` at `path`."""
        return cls.from_json(read_fields(path, REGRID).value, path)
