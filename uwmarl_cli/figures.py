"""Figure helpers: every figure is a `Figure` object on the Agg backend, saved atomically."""

from __future__ import annotations

import io
from pathlib import Path
from typing import TYPE_CHECKING, Any

from uwmarl_cli._atomic import write_bytes

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def new_figure(width_in: float = 6.4, height_in: float = 4.8, **kwargs: Any) -> Figure:
    """Return a new figure that touches no global pyplot state."""
    from matplotlib.figure import Figure

    return Figure(figsize=(width_in, height_in), layout="constrained", **kwargs)


def save_png(fig: Figure, path: Path, dpi: int = 120) -> None:
    """Render `fig` to PNG at `path` atomically, with no timestamp so reruns give the same bytes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    write_bytes(path, buf.getvalue())
