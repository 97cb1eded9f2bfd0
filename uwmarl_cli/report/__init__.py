"""The HTML report: one self-contained page per campaign, an index across sites, and the summary."""

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from uwmarl_cli.layout import REPORT_HTML
    from uwmarl_cli.report.builder import build_index, report_page
    from uwmarl_cli.report.checks import Alert
    from uwmarl_cli.report.stage import (
        REPORT_PARAMETERS,
        ReportComputed,
        build_report,
        compute,
        expected_manifest,
        report_inputs,
        write,
    )
    from uwmarl_cli.report.summary import Summary, VehicleMission, read_summary, summary_text
else:
    from uwmarl_cli._lazy import exports

    __getattr__, __dir__ = exports(__name__, __file__)

__all__ = [
    "REPORT_HTML",
    "REPORT_PARAMETERS",
    "Alert",
    "ReportComputed",
    "Summary",
    "VehicleMission",
    "build_index",
    "build_report",
    "compute",
    "expected_manifest",
    "read_summary",
    "report_inputs",
    "report_page",
    "summary_text",
    "write",
]
