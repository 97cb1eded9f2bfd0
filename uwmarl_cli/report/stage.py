"""The report stage: `compute` reads a campaign's artifacts into its page, `write` writes it.

The report has no options of its own. Its manifest records the version and the SHA-256 of every
file it read (`report_inputs`), so `run` knows when the page is out of date.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from uwmarl_cli import layout, manifest
from uwmarl_cli._atomic import MANIFEST_NAME, replace_dir, write_text
from uwmarl_cli.layout import REPORT_HTML
from uwmarl_cli.manifest import Manifest
from uwmarl_cli.report.builder import report_page
from uwmarl_cli.report.checks import STAGE_DIRS
from uwmarl_cli.report.summary import EVALUATE_DIR

#: The report has no parameters of its own; its manifest still records its inputs' hashes.
REPORT_PARAMETERS: dict[str, Any] = {}
#: Stage folders the report reads, in the order of the pipeline.
_STAGE_DIRS = (*STAGE_DIRS, EVALUATE_DIR)


@dataclass(frozen=True)
class ReportComputed:
    """A campaign's report page and the manifest that vouches for what it read."""

    html: str
    manifest: Manifest


def report_inputs(campaign: Path) -> list[Path]:
    """Every file the report of `campaign` reads: the ingest report and each stage folder's files."""
    files = [campaign / name for name in (layout.INGEST_REPORT, MANIFEST_NAME) if (campaign / name).is_file()]
    for name in _STAGE_DIRS:
        folder = campaign / name
        if folder.is_dir():
            files.extend(sorted(p for p in folder.iterdir() if p.is_file() and not p.name.startswith(".")))
    return files


def expected_manifest(campaign: Path) -> Manifest:
    """The manifest the report records on the campaign's current artifacts."""
    return manifest.build("report", REPORT_PARAMETERS, report_inputs(campaign), base=campaign)


def compute(campaign: Path) -> ReportComputed:
    """Read the campaign's artifacts into its report page, writing nothing."""
    return ReportComputed(report_page(campaign), expected_manifest(campaign))


def write(campaign: Path, computed: ReportComputed) -> Path:
    """Replace `CAMPAIGN/report/` with the page and its manifest; return the page's path."""
    with replace_dir(campaign / layout.REPORT_DIR) as out:
        write_text(out / REPORT_HTML, computed.html)
        manifest.seal(out, computed.manifest)
    return campaign / layout.REPORT_DIR / REPORT_HTML


def build_report(campaign: Path) -> Path:
    """Write `CAMPAIGN/report/index.html` (and its manifest); return the page's path."""
    return write(campaign, compute(campaign))
