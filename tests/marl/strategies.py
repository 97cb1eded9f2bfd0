"""Hypothesis strategies shared by the engine and comms tests: small reward grids and runs."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st

from uwmarl_cli.marl.params import DECAY_UNITS, GAMMA, RunSpec


@st.composite
def grid_runs(draw: st.DrawFn, max_agents: int) -> tuple[np.ndarray, RunSpec, int]:
    """A reward grid up to 4 × 4 (NaN = unobserved), one run on it with given starts and decay units, and a step count."""
    rows, cols = draw(st.integers(1, 4)), draw(st.integers(1, 4))
    values = draw(
        st.lists(st.one_of(st.floats(0, 50), st.just(math.nan)), min_size=rows * cols, max_size=rows * cols)
    )
    agents = draw(st.integers(1, max_agents))
    spec = RunSpec(
        agents=agents,
        t_half=draw(st.sampled_from([1.0, 5.0, 20.0, 80.0])),
        a_half=draw(st.sampled_from([1.0, 5.0, 20.0, 80.0])),
        seed=draw(st.integers(0, 2**32)),
        reward="raw",
        gamma=draw(st.sampled_from([0.0, 0.5, GAMMA])),
        starts=tuple(draw(st.lists(st.integers(0, rows * cols - 1), min_size=agents, max_size=agents))),
        decay_per=draw(st.sampled_from(DECAY_UNITS)),
    )
    return np.array(values).reshape(rows, cols), spec, draw(st.integers(1, 120))
