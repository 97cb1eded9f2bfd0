"""`plan/assignment.json` as typed records: what the plan decided, and each record's JSON shape.

Field names are the JSON keys. `AssignmentFile.to_json` gives the JSON-ready object and
`AssignmentFile.from_json` reads one back, checking every key's type and naming the key when
one is wrong (as `GridSpec.from_dict` does for the grid).
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any, Union

from uwmarl_cli._fields import _MISSING, Fields, is_number, read_fields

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
    mission_clock: dict[str, float]
    cells_below_threshold: int
    end: str
    surfacings: tuple[SurfacingEntry, ...]
    mission_items: int
    mission_files: tuple[str, ...]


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
    manifest: dict[str, Any]

    def to_json(self) -> dict[str, Any]:
        """The JSON-ready object (tuples as lists)."""
        return typing.cast(dict[str, Any], _encode(self))

    @classmethod
    def from_json(cls, data: object, source: Path | str) -> AssignmentFile:
        """Read `to_json`'s object from `source`; raise `ArtifactError` naming the key that is wrong."""
        return typing.cast(AssignmentFile, _decode(cls, data, Fields({"": data}, source, _HINT), ""))

    @classmethod
    def read(cls, path: Path) -> AssignmentFile:
        """Read `assignment.json` at `path`."""
        return cls.from_json(read_fields(path, _HINT).value, path)


def _encode(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _encode(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, tuple | list):
        return [_encode(v) for v in value]
    if isinstance(value, dict):
        return {k: _encode(v) for k, v in value.items()}
    return value


@cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _decode(kind: Any, value: Any, fields: Fields, where: str) -> Any:
    """Check `value` against the type `kind` and build it; `where` is the key path for errors."""
    origin, args = typing.get_origin(kind), typing.get_args(kind)
    if origin in (Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        return _decode(next(a for a in args if a is not type(None)), value, fields, where)
    if dataclasses.is_dataclass(kind):
        if not isinstance(value, dict):
            raise fields.error(where or "the top level", value, "an object")
        out = {}
        for name, hint in _hints(typing.cast(type, kind)).items():
            if name not in value:
                raise fields.error(f"{where}.{name}".lstrip("."), _MISSING, _expected(hint))
            out[name] = _decode(hint, value[name], fields, f"{where}.{name}".lstrip("."))
        return typing.cast(Any, kind)(**out)
    if origin is tuple:
        if not isinstance(value, list) or (args[-1] is not Ellipsis and len(value) != len(args)):
            raise fields.error(where, value, _expected(kind))
        each = [args[0]] * len(value) if args[-1] is Ellipsis else list(args)
        return tuple(
            _decode(a, v, fields, f"{where}[{i}]") for i, (a, v) in enumerate(zip(each, value, strict=True))
        )
    if origin is dict:
        if not isinstance(value, dict):
            raise fields.error(where, value, "an object")
        return {k: _decode(args[1], v, fields, f"{where}.{k}") for k, v in value.items()}
    if kind is Any:
        return value
    ok = {
        bool: lambda v: isinstance(v, bool),
        int: lambda v: isinstance(v, int) and not isinstance(v, bool),
        float: is_number,
        str: lambda v: isinstance(v, str),
    }[kind]
    if not ok(value):
        raise fields.error(where, value, _expected(kind))
    return float(value) if kind is float else value


def _expected(kind: Any) -> str:
    names = {bool: "true or false", int: "a whole number", float: "a number", str: "a string"}
    if kind in names:
        return names[kind]
    origin = typing.get_origin(kind)
    if origin is tuple:
        return "a list"
    if origin in (Union, types.UnionType):
        return " or ".join(_expected(a) if a is not type(None) else "null" for a in typing.get_args(kind))
    return "an object"
