"""Random: waypoints drawn uniformly over the region, visited in the order drawn."""

from __future__ import annotations

import numpy as np

from uwmarl_cli.planners.model import PlannerInput, Route, fit_route


def random_waypoints(inp: PlannerInput) -> tuple[Route, ...]:
    """Per vehicle, uniform random waypoints (seeded by the input's seed and the vehicle's index) until the budget ends."""
    r = inp.region
    routes = []
    for k, v in enumerate(inp.vehicles):
        rng = np.random.default_rng([inp.seed, k])
        # No leg is shorter than zero and every hold is the vehicle's: this many waypoints
        # always outlast the budget.
        n = int(inp.budget_s / max(v.hold_s, 1.0)) + 2
        x = rng.uniform(r.west_m, r.east_m, n)
        y = rng.uniform(r.south_m, r.north_m, n)
        routes.append(fit_route(v, list(zip(x.tolist(), y.tolist(), strict=True)), inp.budget_s))
    return tuple(routes)
