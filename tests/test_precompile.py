"""The set-up's precompile covers every kernel signature the stages call, so a run compiles nothing."""

from __future__ import annotations

import sys
from pathlib import Path

from numba.core.dispatcher import Dispatcher

from uwmarl_cli import precompile
from uwmarl_cli.grid import grid_campaign
from uwmarl_cli.grid.options import GridOptions
from uwmarl_cli.ingest import ingest
from uwmarl_cli.layout import SAMPLE_CAMPAIGN_DIR
from uwmarl_cli.marl import stage as train_stage
from uwmarl_cli.marl import sweep
from uwmarl_cli.marl.options import CommsMode, SweepOptions, TrainOptions
from uwmarl_cli.plan import stage as plan_stage
from uwmarl_cli.plan.options import PlanOptions
from uwmarl_cli.run import SAMPLE_FLEET


def signatures() -> dict[str, int]:
    """Each of the package's compiled kernels, by its module and name, with its count of compiled signatures."""
    return {
        f"{value.py_func.__module__}.{value.py_func.__qualname__}": len(value.signatures)
        for module in list(sys.modules.values())
        if module is not None and module.__name__.startswith("uwmarl_cli")
        for value in vars(module).values()
        if isinstance(value, Dispatcher)
    }


def test_after_the_precompile_grid_train_sweep_and_plan_in_every_comms_mode_compile_no_new_signature(
    tmp_path: Path,
) -> None:
    for group in precompile.GROUPS.values():
        group()
    before = signatures()
    assert before["uwmarl_cli.marl.engine._advance_surface"] >= 1  # the kernels were found
    campaign = tmp_path / "raritan"
    ingest([SAMPLE_CAMPAIGN_DIR / "raritan"], campaign)
    grid_campaign(campaign, GridOptions())
    for mode in CommsMode:
        train_stage.compute(campaign, TrainOptions(steps=60, comms=mode))
        study = SweepOptions(agents=(1, 2), a_half=(50.0,), t_half=(50.0,), seeds=1, steps=60, comms=mode)
        sweep.compute(campaign, study)
        plan_stage.compute(campaign, SAMPLE_FLEET, PlanOptions(planner="paper", steps=60, comms=mode))
    after = signatures()
    assert {k: n for k, n in after.items() if n != before.get(k, 0)} == {}
