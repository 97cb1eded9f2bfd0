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


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Run the modules that hold a slow end-to-end test first, so the workers of `-n auto` end on
    short tests rather than on the README's walk-through. `make test` keeps each module on one
    worker (`--dist loadscope --no-loadscope-reorder`), so its module-scoped fixtures are built once,
    and hands the modules out in this order."""
    slow = {getattr(item, "module", None) for item in items if item.get_closest_marker("slow") is not None}
    items.sort(key=lambda item: getattr(item, "module", None) not in slow)
