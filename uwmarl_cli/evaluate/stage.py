"""The `evaluate` stage: per scenario and seed a truth world, its Phase-0 campaign, every method at every budget.

Work is split by (scenario, seed): the seed's world, Phase-0 campaign and fitted estimator
kernels are made once and serve every method and budget, and the pairs run here, in a process
pool (`jobs`) or on a Dask cluster (`scheduler`), one pair per task. A pair's task writes no
file the stage keeps: the mission files it keeps come back with its rows, and the stage writes
them. Rows come back sorted, so the same seeds give the same `results.parquet` bytes wherever
they ran.

Budget rule: each vehicle gets `budget_s` of mission time (all vehicles fly at once). A mission
that ends early leaves its vehicle holding at its last waypoint, sampling, until the budget is
spent (ArduSub keeps position when a mission ends): `idle_s` reports that time. A mission the
simulator's clock puts over the budget is cut where the budget ends: `unflown_s` reports what
was not flown. A vehicle a method gives no mission stays ashore. `mission_s` is the longest
time a vehicle of the fleet spent on the water; `energy_wh` is every vehicle's power over its
time on the water.
"""

from __future__ import annotations

import math
import shutil
import tempfile
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from uwmarl_cli._atomic import check_replaceable_dir, replace_dir, write_bytes, write_text
from uwmarl_cli.cluster import connect, map_chunks
from uwmarl_cli.errors import ConfigError
from uwmarl_cli.evaluate.estimate import bin_samples, fit_kernels, reconstruct
from uwmarl_cli.evaluate.fly import Flight, fly, track_of
from uwmarl_cli.evaluate.methods import plan_missions
from uwmarl_cli.evaluate.metrics import score
from uwmarl_cli.evaluate.options import METHODS, EvaluateOptions
from uwmarl_cli.evaluate.phase0 import survey_phase0
from uwmarl_cli.evaluate.scenario import Scenario, load_scenario
from uwmarl_cli.evaluate.world import World, draw_world, truth_grid
from uwmarl_cli.manifest import Manifest

if TYPE_CHECKING:
    import pandas as pd

EVALUATE_DIR = "evaluate"
RESULTS = "results.parquet"
SUMMARY = "summary.md"
#: Columns of `results.parquet`, in order.
COLUMNS = (
    "scenario",
    "method",
    "budget_factor",
    "budget_s",
    "seed",
    "variability_rmse",
    "mean_rmse",
    "patch_rmse",
    "top_cell_recall",
    "first_patch_s",
    "energy_wh",
    "mission_s",
    "idle_s",
    "unflown_s",
    "vehicles_flown",
)


@dataclass(frozen=True, eq=False)
class MapPanel:
    """One method's reconstruction of the figure seed's variability, with the samples it flew."""

    method: str
    std_c: np.ndarray  # (rows, cols) of the truth grid
    x_m: np.ndarray  # the method's own samples (logged positions)
    y_m: np.ndarray


@dataclass(frozen=True, eq=False)
class SeedResult:
    """Rows for one scenario and seed; for the figure seed also the maps and mission files at the figure budget."""

    rows: list[dict[str, Any]]
    truth_std: np.ndarray | None = None  # (rows, cols)
    phase0_xy: tuple[np.ndarray, np.ndarray] | None = None
    panels: tuple[MapPanel, ...] = field(default_factory=tuple)
    missions: dict[str, dict[str, bytes]] = field(default_factory=dict)  # folder -> file name -> bytes


@dataclass(frozen=True)
class _Task:
    scenario: Scenario
    seed: int
    methods: tuple[str, ...]
    budgets: tuple[float, ...]
    figure_budget: float | None  # keep maps and mission files at this budget (the figure seed only)


def figure_budget(budgets: Sequence[float]) -> float:
    """The budget the map figures show: 1× when evaluated, else the nearest to it."""
    return min(budgets, key=lambda b: (abs(math.log(b)), b))


def run_seed(task: _Task) -> SeedResult:
    """Evaluate every method at every budget for one scenario and seed, on one BLAS thread."""
    with _one_blas_thread():
        return _run_seed(task)


def _run_seed(task: _Task) -> SeedResult:
    scenario, seed = task.scenario, task.seed
    world = draw_world(scenario, seed)
    gx, gy, shape = truth_grid(scenario)
    kept: dict[str, Path] = {}
    with tempfile.TemporaryDirectory(prefix="uwmarl-evaluate-") as tmp:
        work = Path(tmp)
        phase0 = survey_phase0(world, seed, work)
        bins0 = bin_samples(scenario, phase0.x_m, phase0.y_m, phase0.value_c)
        kernels = fit_kernels(scenario, bins0, seed)

        def phase0_std(x: np.ndarray, y: np.ndarray) -> np.ndarray:
            return reconstruct(scenario, kernels, bins0, x, y)[1]

        t0 = phase0.duration_s
        true_mean = world.mean_c(gx, gy, t0)
        true_std = world.std_c(gx, gy)
        in_patch = world.in_patch(gx, gy)
        rows: list[dict[str, Any]] = []
        panels: list[MapPanel] = []
        for b, factor in enumerate(task.budgets):
            budget = factor * phase0.duration_s
            outcomes: dict[str, _Outcome] = {}
            for method in task.methods:
                folder = work / "missions" / f"{method}-{b}"
                if factor == task.figure_budget:
                    kept[f"{method}-{factor:g}x"] = folder
                items = plan_missions(method, world, phase0, budget, seed, folder, phase0_std)
                rng = np.random.default_rng([seed, METHODS.index(method), round(factor * 1000)])
                flights, row = _fly_all(world, items, t0, budget, rng)
                x = np.concatenate([phase0.x_m, *(f.logged_x_m for f in flights)])
                y = np.concatenate([phase0.y_m, *(f.logged_y_m for f in flights)])
                v = np.concatenate([phase0.value_c, *(f.value_c for f in flights)])
                est_mean, est_std = reconstruct(scenario, kernels, bin_samples(scenario, x, y, v), gx, gy)
                s = score(true_mean, true_std, in_patch, est_mean, est_std)
                row = {
                    "scenario": scenario.name,
                    "method": method,
                    "budget_factor": factor,
                    "budget_s": budget,
                    "seed": seed,
                    "variability_rmse": s.variability_rmse,
                    "mean_rmse": s.mean_rmse,
                    "patch_rmse": s.patch_rmse,
                    "top_cell_recall": s.top_cell_recall,
                    "first_patch_s": _first_patch_s(world, flights),
                    **row,
                }
                outcome = _Outcome(row, est_std, flights, folder)
                if method == "oracle":
                    outcome = _hindsight(outcome, outcomes.values())
                outcomes[method] = outcome
                rows.append(outcome.row)
                if task.figure_budget == factor:
                    fl = outcome.flights
                    mx = np.concatenate([f.logged_x_m for f in fl]) if fl else np.zeros(0)
                    my = np.concatenate([f.logged_y_m for f in fl]) if fl else np.zeros(0)
                    panels.append(MapPanel(method, outcome.std_c.reshape(shape), mx, my))
        missions = {
            name: {f.name: f.read_bytes() for f in sorted(folder.iterdir())} for name, folder in kept.items()
        }
    if task.figure_budget is None:
        return SeedResult(rows)
    return SeedResult(rows, true_std.reshape(shape), (phase0.x_m, phase0.y_m), tuple(panels), missions)


@dataclass(frozen=True, eq=False)
class _Outcome:
    """One method's missions at one budget, flown and scored: its row, reconstruction and flights."""

    row: dict[str, Any]
    std_c: np.ndarray  # the reconstructed variability on the truth grid, flattened
    flights: list[Flight]
    folder: Path  # its mission files


def _hindsight(own: _Outcome, others: Iterable[_Outcome]) -> _Outcome:
    """The oracle's outcome: of its own truth-guided missions and every other method's at this budget
    (each flown in the same water with the same noise), the one whose map is nearest the truth.

    Knowing the truth, the oracle can judge missions by their result; so it is at least as good as
    every method it is evaluated with, and better where its own missions win. What it chose is
    what its folder holds: another method's mission files replace its own.
    """
    best = min((own, *others), key=lambda o: o.row["variability_rmse"])  # ties keep its own
    if best is own:
        return own
    for old in own.folder.iterdir():
        old.unlink()
    for path in sorted(best.folder.iterdir()):
        shutil.copyfile(path, own.folder / path.name)
    return _Outcome({**best.row, "method": own.row["method"]}, best.std_c, best.flights, own.folder)


def _fly_all(
    world: World, items: dict[str, list[Any]], t0_s: float, budget_s: float, rng: np.random.Generator
) -> tuple[list[Flight], dict[str, Any]]:
    """Fly every vehicle's mission for the budget; the flights and the time and energy columns."""
    flights = []
    on_water, idle, unflown, energy = 0.0, 0.0, 0.0, 0.0
    for v in world.scenario.vehicles:
        if v.id not in items:
            continue
        track = track_of(v, items[v.id])
        flights.append(fly(world, v, track, t0_s, budget_s, rng))
        on_water = max(on_water, budget_s)
        idle += max(0.0, budget_s - track.mission_s)
        unflown += max(0.0, track.mission_s - budget_s)
        energy += v.power_w * budget_s / 3600.0
    return flights, {
        "energy_wh": energy,
        "mission_s": on_water,
        "idle_s": idle,
        "unflown_s": unflown,
        "vehicles_flown": len(flights),
    }


def _first_patch_s(world: World, flights: list[Flight]) -> float:
    """Seconds from the mission's start to the first sample taken inside the most variable true patch."""
    if not world.patches:
        return math.nan
    top = world.top_patch
    firsts = [f.t_s[hits][0] for f in flights if (hits := world.in_patch(f.x_m, f.y_m, top)).any()]
    return float(min(firsts)) if firsts else math.nan


def _one_blas_thread() -> Any:
    """Limit BLAS to one thread (a context manager; also applies at once): the tasks use the cores,
    and on a busy machine threaded BLAS on the small matrices here spins more than it computes.

    threadpoolctl limits only the libraries already loaded, so the ones the tasks compute with
    (scipy's BLAS, scikit-learn's OpenMP) are loaded first: a task's bytes must not depend on
    whether the process had loaded them before.
    """
    import scipy.linalg  # noqa: F401
    import sklearn.gaussian_process  # noqa: F401
    from threadpoolctl import threadpool_limits  # type: ignore[import-untyped]  # scikit-learn's own dependency

    return threadpool_limits(1)


def run_all(
    scenarios: Sequence[Scenario],
    options: EvaluateOptions,
    progress: Callable[[str], None] | None = None,
) -> dict[tuple[str, int], SeedResult]:
    """Run every (scenario, seed) pair: here, in a pool of `options.jobs` processes, or on `options.scheduler`."""
    fig = figure_budget(options.budgets)
    tasks = [
        _Task(s, seed, options.methods, options.budgets, fig if seed == options.seed else None)
        for s in scenarios
        for seed in range(options.seed, options.seed + options.seeds)
    ]

    def done(index: int) -> None:
        if progress:
            progress(f"{tasks[index].scenario.name} seed {tasks[index].seed}")

    with connect(options.scheduler) as cluster:
        results = map_chunks(run_seed, tasks, cluster=cluster, jobs=options.jobs, progress=done)
    return {(t.scenario.name, t.seed): r for t, r in zip(tasks, results, strict=True)}


def load_scenarios(names: Sequence[str]) -> tuple[Scenario, ...]:
    """Load every scenario; two with the same name are refused (their rows would mix)."""
    scenarios = tuple(load_scenario(n) for n in names)
    seen: dict[str, str] = {}
    for s in scenarios:
        if s.name in seen:
            raise ConfigError(f"{s.source}: scenario name {s.name!r} is also that of {seen[s.name]}")
        seen[s.name] = s.source
    return scenarios


@dataclass(frozen=True)
class EvaluateResult:
    """What the stage wrote and the verdicts it computed."""

    folder: Path
    rows: int
    summary: str  # the text of summary.md
    figures: tuple[str, ...]


@dataclass(frozen=True)
class EvaluateComputed:
    """What the evaluation computed, ready to write: every pair's result, the table, the summary."""

    options: EvaluateOptions
    scenarios: tuple[Scenario, ...]
    results: dict[tuple[str, int], SeedResult]
    table: pd.DataFrame  # one row per scenario, method, budget and seed, in COLUMNS
    summary: str  # the text of summary.md
    manifest: Manifest


def compute(options: EvaluateOptions, progress: Callable[[str], None] | None = None) -> EvaluateComputed:
    """Evaluate every method on every scenario (here, or on `options.scheduler`), writing nothing."""
    import pandas as pd

    from uwmarl_cli import manifest
    from uwmarl_cli.evaluate.summary import summary_markdown

    scenarios = load_scenarios(options.scenarios)
    # Where each scenario came from (bundled, or the file given) beside the options that named it.
    parameters = {**options.parameters(), "scenario_sources": {s.name: s.source for s in scenarios}}
    stage = manifest.build("evaluate", parameters, [_scenario_file(s) for s in scenarios])
    with connect(options.scheduler):
        results = run_all(scenarios, options, progress)
    rows = [row for key in sorted(results) for row in results[key].rows]
    table = pd.DataFrame(rows, columns=list(COLUMNS))
    order = {m: i for i, m in enumerate(options.methods)}
    table = table.sort_values(
        ["scenario", "budget_factor", "method", "seed"], key=lambda c: c.map(order) if c.name == "method" else c
    ).reset_index(drop=True)
    text = summary_markdown(table, options.methods, figure_budget(options.budgets))
    return EvaluateComputed(options, scenarios, results, table, text, stage)


def write(output: Path, computed: EvaluateComputed) -> EvaluateResult:
    """Replace `output/evaluate/` with the results, the missions flown, the summary, figures and manifest."""
    from uwmarl_cli import manifest
    from uwmarl_cli.evaluate.figures import maps_figure, rmse_vs_budget
    from uwmarl_cli.figures import save_png

    options, results = computed.options, computed.results
    folder = output / EVALUATE_DIR
    with replace_dir(folder) as tmp:
        for (name, _), result in sorted(results.items()):
            for mission, files in result.missions.items():
                kept = tmp / "missions" / name / mission
                kept.mkdir(parents=True)  # also when the method flew no vehicle
                for file_name, data in files.items():
                    write_bytes(kept / file_name, data)
        write_bytes(tmp / RESULTS, _parquet(computed.table))
        write_text(tmp / SUMMARY, computed.summary)
        figures = ["rmse_vs_budget.png"]
        names = [s.name for s in computed.scenarios]
        save_png(rmse_vs_budget(computed.table, names, options.methods), tmp / figures[0])
        fig = figure_budget(options.budgets)
        for s in computed.scenarios:
            name = f"maps-{s.name}.png"
            save_png(maps_figure(s, results[(s.name, options.seed)], options.seed, fig), tmp / name)
            figures.append(name)
        manifest.seal(tmp, computed.manifest)
    return EvaluateResult(folder, len(computed.table), computed.summary, tuple(figures))


def evaluate(
    output: Path, options: EvaluateOptions, progress: Callable[[str], None] | None = None
) -> EvaluateResult:
    """Evaluate every method on every scenario and write `output/evaluate/` (results, summary, figures, manifest).

    A folder that cannot be replaced is refused before any work, and it is replaced only once
    everything is computed: a failed evaluation leaves it as it was.
    """
    check_replaceable_dir(output / EVALUATE_DIR)
    return write(output, compute(options, progress))


def _scenario_file(scenario: Scenario) -> Path:
    """The file a scenario was read from (a bundled one inside the installed package)."""
    from importlib import resources

    if scenario.source.startswith("bundled:"):
        ref = resources.files("uwmarl_cli.evaluate").joinpath("scenarios").joinpath(f"{scenario.name}.toml")
        return Path(str(ref))
    return Path(scenario.source)


def _parquet(table: Any) -> bytes:
    """The results table as Parquet bytes that depend on its values only."""
    import io

    import pyarrow as pa
    import pyarrow.parquet as pq

    buf = io.BytesIO()
    pq.write_table(pa.Table.from_pandas(table, preserve_index=False), buf)
    return buf.getvalue()
