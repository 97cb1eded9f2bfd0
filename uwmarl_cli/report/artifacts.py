"""The records a campaign's report reads, each read once per page."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from uwmarl_cli import layout
from uwmarl_cli.ingest.artifact import IngestReport

if TYPE_CHECKING:
    from uwmarl_cli.grid.artifact import GridFile
    from uwmarl_cli.plan.artifact import AssignmentFile


@dataclass(frozen=True)
class Artifacts:
    """The records a report reads, each read once: `ingest.json`, and `grid.json` and
    `assignment.json` where their stage has run (else None)."""

    ingest: IngestReport
    grid: GridFile | None
    assignment: AssignmentFile | None

    @classmethod
    def read(cls, campaign: Path) -> Artifacts:
        """Read the campaign's records; raises `ArtifactError` naming the file and key of a damaged one."""
        from uwmarl_cli.grid.artifact import GridFile
        from uwmarl_cli.grid.stage import GRID_JSON
        from uwmarl_cli.plan.artifact import AssignmentFile
        from uwmarl_cli.plan.stage import ASSIGNMENT

        grid, plan = campaign / layout.GRID_DIR, campaign / layout.PLAN_DIR
        return cls(
            ingest=IngestReport.read(campaign / layout.INGEST_REPORT),
            grid=GridFile.read(grid / GRID_JSON) if grid.is_dir() else None,
            assignment=AssignmentFile.read(plan / ASSIGNMENT) if plan.is_dir() else None,
        )
