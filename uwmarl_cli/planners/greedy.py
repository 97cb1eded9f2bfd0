"""Greedy: the lattice cells of highest observed variance first, each vehicle's share in tour order."""

from __future__ import annotations

import numpy as np

from uwmarl_cli.planners._tour import filled_routes
from uwmarl_cli.planners.lattice import lattice
from uwmarl_cli.planners.model import PlannerInput, Route

#: Greedy ranks a coarser lattice than the informative planner: a hold per cell is its unit of work.
GREEDY_CELLS = 64


def greedy(inp: PlannerInput) -> tuple[Route, ...]:
    """Rank the observed cells by their samples' variance and give them out in that order (see `filled_routes`).

    Cells with fewer than three samples have no variance and are not ranked.
    """
    grid = lattice(inp, GREEDY_CELLS)
    observed = np.flatnonzero(np.isfinite(grid.var))
    order = observed[np.argsort(-grid.var[observed], kind="stable")]
    centres = grid.centres()[order]
    return filled_routes(inp.vehicles, [(float(x), float(y)) for x, y in centres], inp.budget_s)
