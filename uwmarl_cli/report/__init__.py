"""The HTML report: one self-contained page per campaign, an index across sites, and the summary."""

from uwmarl_cli.report.builder import (
    REPORT_HTML,
    REPORT_PARAMETERS,
    build_index,
    build_report,
    expected_manifest,
    report_inputs,
)
from uwmarl_cli.report.checks import Alert
from uwmarl_cli.report.summary import Summary, VehicleMission, read_summary, summary_text

__all__ = [
    "REPORT_HTML",
    "REPORT_PARAMETERS",
    "Alert",
    "Summary",
    "VehicleMission",
    "build_index",
    "build_report",
    "expected_manifest",
    "read_summary",
    "report_inputs",
    "summary_text",
]
