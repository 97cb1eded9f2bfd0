"""The allocator settings of the commands that read logs: Arrow's system pool, unless the user chose one."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

_POOL = (
    "from uwmarl_cli.cli._memory import return_freed_memory; return_freed_memory(); "
    "import pyarrow; print(pyarrow.default_memory_pool().backend_name)"
)


@pytest.mark.parametrize("before", [False, True], ids=["pyarrow not imported yet", "pyarrow imported"])
def test_the_commands_that_read_logs_allocate_arrow_memory_with_malloc(before: bool) -> None:
    env = {k: v for k, v in os.environ.items() if k != "ARROW_DEFAULT_MEMORY_POOL"}
    code = ("import pyarrow; " if before else "") + _POOL
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "system"


def test_a_memory_pool_the_user_chose_is_kept() -> None:
    env = {**os.environ, "ARROW_DEFAULT_MEMORY_POOL": "mimalloc"}
    done = subprocess.run([sys.executable, "-c", _POOL], env=env, capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "mimalloc"
