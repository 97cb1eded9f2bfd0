"""Shared test fixtures: the real public logs beside the checkout, a CLI runner, a local Dask cluster."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import pytest
from common import START_TIMEOUT_S
from typer.testing import CliRunner

if TYPE_CHECKING:
    from uwmarl_cli.cluster import Cluster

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


@pytest.fixture(scope="module")
def local2() -> Iterator[Cluster]:
    """A LocalCluster of two worker processes held open for one test module: a command's
    `--scheduler local:2` inside the module is this cluster."""
    from uwmarl_cli.cluster import connect, parse_scheduler

    with connect(parse_scheduler("local:2"), timeout_s=START_TIMEOUT_S) as cluster:
        assert cluster is not None
        yield cluster
