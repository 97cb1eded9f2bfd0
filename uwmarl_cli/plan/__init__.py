"""Phase 2 planning: regions of interest, vehicle assignment, routes and the `plan` stage."""

from uwmarl_cli.plan.assign import ASSIGN_MODES, Assignment, AssignmentReport, AssignMode, assign_vehicles
from uwmarl_cli.plan.fleet import BLUEROV2_DEFAULTS, Vehicle, VehicleSpec, load_fleet, resolve_fleet
from uwmarl_cli.plan.roi import Roi, RoiCriterion, criterion_mask, detect_rois, parse_criterion

__all__ = [
    "ASSIGN_MODES",
    "BLUEROV2_DEFAULTS",
    "AssignMode",
    "Assignment",
    "AssignmentReport",
    "Roi",
    "RoiCriterion",
    "Vehicle",
    "VehicleSpec",
    "assign_vehicles",
    "criterion_mask",
    "detect_rois",
    "load_fleet",
    "parse_criterion",
    "resolve_fleet",
]
