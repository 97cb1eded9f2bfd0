"""`plan/assignment.json` as typed records: what the plan decided, and each record's JSON shape.

Field names are the JSON keys. `AssignmentFile.to_json` gives the JSON-ready object and
`AssignmentFile.from_json` reads one back, checking every key's type and naming the key when
one is wrong (as `GridSpec.from_dict` does for the grid).
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from uwmarl_cli._fields import decode_record, encode_record, read_fields
from uwmarl_cli.errors import ArtifactError
from uwmarl_cli.manifest import Manifest

_HINT = "rerun `uwmarl plan`"

Cell = tuple[int, int]


@dataclass(frozen=True)
class CriterionEntry:
    """Which cells make regions: the criterion, its threshold (the noise floor for `significant`)."""

    text: str
    threshold: float
    connectivity: int
    level: float | None  # `significant`: the false-discovery rate allowed
    floor_var: float | None  # `significant`: σ0²
    floor_from: str | None  # "data" or "sensor"
    test: str | None  # how each cell was tested


@dataclass(frozen=True)
class CellTestEntry:
    """One cell's χ² test against the noise floor."""

    row: int
    col: int
    samples: int
    dof: int
    local_variance: float
    statistic: float
    p: float
    q: float
    significant: bool


@dataclass(frozen=True)
class WeightsEntry:
    """The priority and cost weights."""

    mu: float
    beta: float
    psi: float


@dataclass(frozen=True)
class RoiEntry:
    """One region: its cells, priority terms, and who serves it (or why no one does)."""

    id: int
    cells: tuple[Cell, ...]
    D_area_m2: float
    Gamma_mean_reward: float  # the mean grid reward of its cells (descriptive)
    Gamma: float  # the Phase-1 data-variation index Λ uses
    D_scaled: float
    Gamma_scaled: float
    Lambda_priority: float
    slots: int
    phase1_visit_share: float | None
    vehicles: tuple[str, ...]
    unassigned_reason: str | None


@dataclass(frozen=True)
class VehicleEntry:
    """One vehicle as planned with."""

    id: str
    sysid: int
    role: str
    start_lat_deg: float
    start_lon_deg: float
    energy_wh: float
    usable_energy_wh: float
    mission_time_s: float | None  # None: energy alone limits the mission
    sampling_depth_m: float
    position_accuracy_m: float


@dataclass(frozen=True)
class PairEntry:
    """Everything the assignment knows about one (region, vehicle) pair."""

    roi: int
    vehicle: str
    d_m: float
    d_scaled: float
    e_scaled: float
    cost: float
    share_cells: int
    required_wh: float
    feasible: bool


@dataclass(frozen=True)
class DecisionEntry:
    """Where one vehicle goes first and why."""

    vehicle: str
    roi: int | None
    decision: str
    reason: str


@dataclass(frozen=True)
class ModeEntry:
    """One assignment mode's outcome."""

    total_cost: float
    decisions: tuple[DecisionEntry, ...]


@dataclass(frozen=True)
class SurfacingEntry:
    """Where a route surfaces (after which of its cells) and how long it stays up."""

    after_cell: int
    surface_s: float


@dataclass(frozen=True)
class RouteEntry:
    """One mission: a vehicle's route in one region, its clock and its files."""

    vehicle: str
    roi: int
    sortie: int  # 1 for the vehicle's first mission of the day
    cells: tuple[Cell, ...]
    waypoints: int  # sampled cells
    travel_m: float
    time_s: float
    energy_wh: float
    within_usable_energy: bool
    cells_below_threshold: int
    end: str
    surfacings: tuple[SurfacingEntry, ...]
    mission_items: int
    mission_files: tuple[str, ...]
    # Each part's seconds on the mission clock and the total; empty in a plan written before it.
    mission_clock: dict[str, float] = dataclasses.field(default_factory=dict)


@dataclass(frozen=True)
class UnassignedEntry:
    """A region no vehicle serves, and why."""

    roi: int
    reason: str


@dataclass(frozen=True)
class SearchedEntry:
    """A refined cell and the vehicle that samples it."""

    row: int
    col: int
    vehicle: str


@dataclass(frozen=True)
class TeamEntry:
    """One region's team on the mission clock."""

    roi: int
    cells_between_surfacings: int
    surfacings: int
    collisions: int


@dataclass(frozen=True)
class CommsEntry:
    """The comms mode and each team's surfacings and collisions."""

    comms: str
    surface_every_s: float | None
    surfacing_s: float
    slot_s: float
    backoff_slots: int
    teams: tuple[TeamEntry, ...]


@dataclass(frozen=True)
class AssignmentFile:
    """Everything the plan decided: the planner, regions, tests, assignment in both modes, routes, missions."""

    planner: str  # `paper`, or the survey planner that made the routes
    criterion: CriterionEntry
    cell_tests: tuple[CellTestEntry, ...] | None
    weights: WeightsEntry
    mode: str
    rois: tuple[RoiEntry, ...]
    unassigned: tuple[UnassignedEntry, ...]
    vehicles: tuple[VehicleEntry, ...]
    pairs: tuple[PairEntry, ...]
    assignments: dict[str, ModeEntry]
    routes: tuple[RouteEntry, ...]
    searched_cells: tuple[SearchedEntry, ...]
    searched_cells_resolution: str
    comms: CommsEntry
    phase1_visits_from: str
    warnings: tuple[str, ...]
    manifest: Manifest

    def to_json(self) -> dict[str, Any]:
        """The JSON-ready object (tuples as lists)."""
        return typing.cast(dict[str, Any], encode_record(self))

    @classmethod
    def from_json(cls, data: object, source: Path | str) -> AssignmentFile:
        """Read `to_json`'s object from `source`; raise `ArtifactError` naming the key that is wrong."""
        record = decode_record(cls, data, source, _HINT)
        if record.mode not in record.assignments:
            raise ArtifactError(
                f"{source}: mode is {record.mode!r}, not one of the assignments "
                f"({', '.join(sorted(record.assignments))}); {_HINT}"
            )
        return record

    @property
    def decisions(self) -> tuple[DecisionEntry, ...]:
        """Where each vehicle goes first, in the mode the plan used."""
        return self.assignments[self.mode].decisions

    @classmethod
    def read(cls, path: Path) -> AssignmentFile:
        """Read `assignment.json` at `path`."""
        return cls.from_json(read_fields(path, _HINT).value, path)
