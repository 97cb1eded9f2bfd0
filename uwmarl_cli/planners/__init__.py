"""Survey planners: Phase-0 samples, region, vehicles and a mission-time budget in; waypoints per vehicle out."""

from uwmarl_cli.planners.greedy import greedy
from uwmarl_cli.planners.informative import informative
from uwmarl_cli.planners.lawnmower import lawnmower
from uwmarl_cli.planners.model import (
    Planner,
    PlannerInput,
    PlannerVehicle,
    Region,
    Route,
    Waypoint,
    fit_route,
    route_time_s,
)
from uwmarl_cli.planners.random_waypoints import random_waypoints

#: The planners by the name `--planner`/`--methods` give them.
PLANNERS: dict[str, Planner] = {
    "lawnmower": lawnmower,
    "random": random_waypoints,
    "greedy": greedy,
    "informative": informative,
}

__all__ = [
    "PLANNERS",
    "Planner",
    "PlannerInput",
    "PlannerVehicle",
    "Region",
    "Route",
    "Waypoint",
    "fit_route",
    "greedy",
    "informative",
    "lawnmower",
    "random_waypoints",
    "route_time_s",
]
