"""The oracle: a planner that knows the truth, for an upper bound on what planning can gain.

It goes where the map made from Phase 0 alone is most wrong: points of a lattice over the
region ranked by the error of that map's variability against the true variability, the
`ORACLE_POINTS` worst given out in tour order like the greedy planner's cells. The stage then
keeps, of these missions and every other method's, the one whose map is nearest the truth
(`stage._hindsight`), which makes the oracle an upper bound of the methods by construction.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from uwmarl_cli.evaluate.world import World
from uwmarl_cli.planners import PlannerInput, Route
from uwmarl_cli.planners._tour import filled_routes

#: Lattice points the oracle ranks, about, and how many of the worst it visits (tours grow cubically).
ORACLE_LATTICE = 1024
ORACLE_POINTS = 64
_SPACING = 2.0


def oracle(
    world: World, inp: PlannerInput, phase0_std: Callable[[np.ndarray, np.ndarray], np.ndarray]
) -> tuple[Route, ...]:
    """Routes through the points where the Phase-0 variability map (`phase0_std`) errs most (module docstring)."""
    r = inp.region
    step = math.sqrt(r.width_m * r.height_m / ORACLE_LATTICE)
    xs = np.arange(r.west_m + step / 2, r.east_m, step)
    ys = np.arange(r.south_m + step / 2, r.north_m, step)
    gx, gy = (a.ravel() for a in np.meshgrid(xs, ys))
    error = np.abs(phase0_std(gx, gy) - world.std_c(gx, gy))
    chosen: list[int] = []
    # Worst first, but never two points closer than `_SPACING` lattice steps: the visits spread
    # over every place the map is wrong instead of piling into the worst one.
    for i in np.argsort(-error, kind="stable"):
        if len(chosen) == ORACLE_POINTS or error[i] <= 0:
            break
        if all(math.hypot(gx[i] - gx[j], gy[i] - gy[j]) >= _SPACING * step for j in chosen):
            chosen.append(int(i))
    return filled_routes(inp.vehicles, [(float(gx[i]), float(gy[i])) for i in chosen], inp.budget_s)
