"""Shared test fixtures: the real public logs beside the checkout, and a CLI runner."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

ROOT = Path(__file__).resolve().parent.parent
REAL_LOGS = ROOT.parent / "shared" / "real-logs"


@pytest.fixture
def real_logs() -> Path:
    """The folder of real public logs; tests that need it skip, with a message, where it is absent."""
    if not REAL_LOGS.is_dir():
        pytest.skip(f"real logs not found at {REAL_LOGS}")
    return REAL_LOGS


@pytest.fixture
def cli() -> CliRunner:
    """A runner for the `uwmarl` app that keeps stderr apart from stdout."""
    return CliRunner()
