"""The HTML report: one self-contained page per campaign, and an index across sites."""

from uwmarl_cli.report.builder import (
    REPORT_HTML,
    REPORT_PARAMETERS,
    build_index,
    build_report,
    expected_manifest,
    report_inputs,
)

__all__ = [
    "REPORT_HTML",
    "REPORT_PARAMETERS",
    "build_index",
    "build_report",
    "expected_manifest",
    "report_inputs",
]
