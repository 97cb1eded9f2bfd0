"""Phase 2 planning: regions of interest, vehicle assignment, routes and the `plan` stage."""

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from uwmarl_cli.plan.artifact import AssignmentFile
    from uwmarl_cli.plan.assign import ASSIGN_MODES, Assignment, AssignmentReport, AssignMode, assign_vehicles
    from uwmarl_cli.plan.fleet import BLUEROV2_DEFAULTS, Vehicle, VehicleSpec, load_fleet, resolve_fleet
    from uwmarl_cli.plan.roi import (
        CellTests,
        Roi,
        RoiCriterion,
        Significant,
        criterion_mask,
        detect_rois,
        local_variance,
        parse_criterion,
        significant_cells,
    )
else:
    from uwmarl_cli._lazy import exports

    __getattr__, __dir__ = exports(__name__, __file__)

__all__ = [
    "ASSIGN_MODES",
    "BLUEROV2_DEFAULTS",
    "AssignMode",
    "Assignment",
    "AssignmentFile",
    "AssignmentReport",
    "CellTests",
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
