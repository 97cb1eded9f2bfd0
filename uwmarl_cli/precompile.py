"""Compile the numba kernels into their on-disk cache ahead of the first run: `python -m uwmarl_cli.precompile`.

numba compiles a kernel on its first call and keeps it beside its module (`cache=True`), so
the first `train`, `plan` or `evaluate` after an install would spend 10-30 s compiling, and
every process that starts before the cache is written compiles again. The set-up (`make`) runs
this once: each group of kernels in its own process, with the argument types a run gives them
(`tests/test_precompile.py` checks that the stages then compile nothing more).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from uwmarl_cli.grid._kernels import Lattice, cell_index, mark_crossed_cells, moments
from uwmarl_cli.marl.comms import Survey
from uwmarl_cli.marl.engine import run_batch
from uwmarl_cli.marl.options import Comms, CommsMode
from uwmarl_cli.marl.params import RunSpec
from uwmarl_cli.plan.route import route_clock

_SURVEY = Survey(cell_width_m=10.0, cell_height_m=10.0)


def _grid() -> None:
    """The grid's kernels: cell of each point, per-cell moments, cells a region's boundary crosses."""
    lattice = Lattice(0.0, 20.0, 10.0, 10.0, 2, 2)
    x, y = np.array([5.0, 15.0]), np.array([15.0, 5.0])
    cells = cell_index(x, y, lattice, 1e-6)
    values = np.array([20.5, 21.0])
    moments(cells, values, 4)
    values.setflags(write=False)  # a column of the samples' table, as pandas hands it over
    moments(cells, values, 4)
    mark_crossed_cells(x, y, lattice, np.zeros(4, dtype=bool))


def _learning(mode: CommsMode) -> Callable[[], None]:
    """Phase-1 learning and the fixed routes' mission clock in one comms mode."""

    def compile_mode() -> None:
        comms = Comms(mode)
        reward = np.array([[1.0, 2.0], [3.0, np.nan]])
        spec = RunSpec(agents=2, t_half=5.0, a_half=5.0, seed=0, starts=(0, 1))
        run_batch(
            {spec.reward: reward}, [spec], 4, record_curve=True, record_actions=True, snapshot_at=2,
            comms=comms, survey=_SURVEY,
        )  # fmt: skip
        # Lead, legs and sampling in ms and cells per route, typed as `plan.route` builds them.
        lead, legs = np.zeros(2, dtype=np.int64), np.full((2, 3), 2_000, dtype=np.int64)
        cells, sample = np.array([2, 3], dtype=np.int64), np.full(2, 6_000, dtype=np.int64)
        route_clock(comms, 2, lead, legs, cells, sample, np.uint64(1))

    return compile_mode


#: Each group compiles in its own process (numba compiles on one core).
GROUPS: dict[str, Callable[[], None]] = {"grid": _grid, **{m.value: _learning(m) for m in CommsMode}}


def _compile(name: str) -> str:
    GROUPS[name]()
    return name


def main() -> None:
    """Compile every group, as many at a time as there are cores."""
    with ProcessPoolExecutor(max_workers=min(len(GROUPS), os.cpu_count() or 1)) as pool:
        for name in pool.map(_compile, GROUPS):
            print(f"compiled: {name}", file=sys.stderr)


if __name__ == "__main__":
    main()
