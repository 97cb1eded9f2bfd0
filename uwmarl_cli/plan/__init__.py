"""Phase 2 planning: regions of interest, vehicle assignment, routes and the `plan` stage."""

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from uwmarl_cli.plan.artifact import AssignmentFile
    from uwmarl_cli.plan.assign import Assignment, AssignmentReport, assign_vehicles
    from uwmarl_cli.plan.fleet import BLUEROV2_DEFAULTS, Vehicle, VehicleSpec, load_fleet, resolve_fleet
    from uwmarl_cli.plan.options import (
        ASSIGN_MODES,
        PLANNER_NAMES,
        AssignMode,
        PlannerName,
        PlanOptions,
        RoiCriterion,
        Significant,
        parse_criterion,
    )
    from uwmarl_cli.plan.roi import (
        CellTests,
        Roi,
        criterion_mask,
        detect_rois,
        local_variance,
        significant_cells,
    )
else:
    from uwmarl_cli._lazy import exports

    __getattr__, __dir__ = exports(__name__, __file__)

__all__ = [
    "ASSIGN_MODES",
    "BLUEROV2_DEFAULTS",
    "PLANNER_NAMES",
    "AssignMode",
    "Assignment",
    "AssignmentFile",
    "AssignmentReport",
    "CellTests",
    "PlanOptions",
    "PlannerName",
    "Roi",
    "RoiCriterion",
    "Significant",
    "Vehicle",
    "VehicleSpec",
    "assign_vehicles",
    "criterion_mask",
    "detect_rois",
    "load_fleet",
    "local_variance",
    "parse_criterion",
    "resolve_fleet",
    "significant_cells",
]
