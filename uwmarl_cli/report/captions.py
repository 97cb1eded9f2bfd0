"""What each figure shows and what to look for in it, by the stem of its file name."""

from __future__ import annotations

import re
from pathlib import Path

#: Exact stems (a depth layer's suffix `_layerN` removed first): (title, what to look for).
_CAPTIONS = {
    "mean": ("Mean per cell", "Warm and cold parts of the site; hatched cells had too few samples to map."),
    "var": (
        "Variance per cell (the paper's reward)",
        "The brightest cells are where the water changes most: the regions of interest come from them.",
    ),
    "reward_expanded": (
        "Expanded reward 100^√variance",
        "The same order as the variance, with the gaps between small variances widened.",
    ),
    "count": (
        "Samples per cell",
        "Cells with few samples give unreliable variances; tracks show where each vehicle went.",
    ),
    "learning_curve": (
        "Learning curve",
        "The mean reward should rise and level off; the marks say when the policy stopped changing.",
    ),
    "q_policy": (
        "Learned values and policy",
        "Arrows should lead towards the high-variance cells of the variance map.",
    ),
    "visits_vs_reward": (
        "Visits against reward",
        "Cells with more reward should be visited more; a flat cloud means the agents did not learn it.",
    ),
    "time_breakdown": (
        "Mission time by part",
        "How much of each vehicle's mission is moving, sampling, surfacing and radio.",
    ),
    "plan": (
        "Regions, vehicles and routes",
        "Each vehicle's route through its region, in waypoint order; a region without a route gets no vehicle.",
    ),
    "final_map": ("Final global map", "The map after the planned missions, from every sample."),
    "steps_raw_vs_expanded": (
        "Steps to converge: raw against expanded reward",
        "The paper reports faster convergence on the expanded reward.",
    ),
}
#: Stem prefixes of figure families: (title prefix, what to look for).
_FAMILIES = (
    (
        "steps_vs_",
        "Steps to converge",
        "Lower is faster; runs that never converged are marked apart, not left out.",
    ),
    (
        "visits_",
        "Visit shares compared",
        "Panels share one colour scale: compare where the agents spend their time.",
    ),
    (
        "comms_",
        "Cost of the communication constraint",
        "How much surfacing and radio slow learning against ideal sharing.",
    ),
)
#: Words in the name of an evaluation figure, and what to look for in it.
_EVALUATION_LOOKS = (
    (
        "rmse",
        "Error of the reconstructed map against the truth: lower is better; bands are 95 % confidence intervals.",
    ),
    (
        "truth",
        "Truth, samples and reconstruction side by side on one colour scale: compare where each method sampled.",
    ),
    ("recall", "Share of the truly most variable cells found: higher is better."),
)
_LAYER = re.compile(r"_layer(\d+)$")


def caption(png: Path) -> tuple[str, str]:
    """The (title, what to look for) of a stage figure; an unknown figure is titled by its file name."""
    stem = png.stem
    layer = _LAYER.search(stem)
    base = _LAYER.sub("", stem)
    suffix = f", depth layer {layer.group(1)}" if layer else ""
    if base in _CAPTIONS:
        title, look = _CAPTIONS[base]
        return title + suffix, look
    words = base.replace("a_half", "aHalf").replace("t_half", "tHalf").replace("_", " ")
    for prefix, title, look in _FAMILIES:
        if base.startswith(prefix):
            return f"{title}: {words[len(prefix) :]}{suffix}", look
    look = next((text for word, text in _EVALUATION_LOOKS if word in base), "")
    return words + suffix, look
