"""Figure helpers: every figure is a `Figure` object on the Agg backend, saved atomically, and checkable.

`layout_problems` and `color_limits` are what a figure test asks of any figure: no text cut at the
edge or covering other text, legends inside the figure, and the colour scales of compared panels.
"""

from __future__ import annotations

import io
import itertools
from pathlib import Path
from typing import TYPE_CHECKING, Any

from uwmarl_cli._atomic import write_bytes

if TYPE_CHECKING:
    from matplotlib.figure import Figure
    from matplotlib.transforms import BboxBase

#: Okabe–Ito colours with distinct line styles: tracks told apart by colour-blind readers and in greyscale.
TRACK_STYLES = (
    ("#E69F00", "-"),
    ("#56B4E9", "--"),
    ("#009E73", "-."),
    ("#F0E442", ":"),
    ("#0072B2", "-"),
    ("#D55E00", "--"),
    ("#CC79A7", "-."),
)


def outline(width_pt: float = 2.6) -> list[Any]:
    """A dark outline under light text and lines drawn over a map, so they read on any colour."""
    from matplotlib import patheffects

    return [patheffects.withStroke(linewidth=width_pt, foreground="black")]


def new_figure(width_in: float = 6.4, height_in: float = 4.8, **kwargs: Any) -> Figure:
    """Return a new figure that touches no global pyplot state."""
    from matplotlib.figure import Figure

    return Figure(figsize=(width_in, height_in), layout="constrained", **kwargs)


def save_png(fig: Figure, path: Path, dpi: int = 120) -> None:
    """Render `fig` to PNG at `path` atomically, with no timestamp so reruns give the same bytes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    # The canvas renders the figure in one draw, its layout included; `savefig` draws it once more
    # beforehand, without rendering, for a layout that drawing computes anyway: the same bytes.
    canvas = FigureCanvasAgg(fig)
    figure_dpi = fig.dpi
    fig.set_dpi(dpi)
    buf = io.BytesIO()
    try:
        canvas.print_png(buf, metadata={"Software": None})
    finally:
        fig.set_dpi(figure_dpi)
    write_bytes(path, buf.getvalue())


def layout_problems(fig: Figure) -> list[str]:
    """What a reader would trip over in `fig` once drawn: text past its edges, tick labels that touch
    each other, a legend outside the figure. Empty when there is none."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.text import Text

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    page = fig.bbox
    problems = []
    texts = [
        t for t in fig.findobj(Text) if t.get_visible() and t.get_text().strip() and t.get_figure() is fig
    ]
    for text in texts:
        box = text.get_window_extent(renderer)
        if not _inside(box, page):
            problems.append(f"text {text.get_text()!r} is cut at the figure's edge")
    legends = [*fig.legends, *(a.get_legend() for a in fig.axes)]
    for legend in (lg for lg in legends if lg is not None):
        if not _inside(legend.get_window_extent(renderer), page):
            problems.append("a legend reaches outside the figure")
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            labels = [t for t in axis.get_ticklabels() if t.get_visible() and t.get_text().strip()]
            boxes = [t.get_window_extent(renderer) for t in labels]
            for (a, box_a), (b, box_b) in itertools.combinations(zip(labels, boxes, strict=True), 2):
                if box_a.overlaps(box_b):
                    problems.append(f"tick labels {a.get_text()!r} and {b.get_text()!r} overlap")
    return problems


def _inside(box: BboxBase, page: BboxBase, tolerance_px: float = 1.0) -> bool:
    return (
        box.x0 >= page.x0 - tolerance_px
        and box.y0 >= page.y0 - tolerance_px
        and box.x1 <= page.x1 + tolerance_px
        and box.y1 <= page.y1 + tolerance_px
    )


def color_limits(fig: Figure) -> list[tuple[float, float]]:
    """The (vmin, vmax) of each colour-mapped image or mesh on the figure's axes (colour bars aside)."""
    limits = []
    # A colour bar draws its own mesh with its mappable's norm: that is not another panel.
    for ax in (a for a in fig.axes if not hasattr(a, "_colorbar")):
        for artist in (*ax.images, *ax.collections):
            norm = artist.norm
            if artist.get_array() is not None and norm.vmin is not None and norm.vmax is not None:
                limits.append((float(norm.vmin), float(norm.vmax)))  # type: ignore[arg-type]  # stubs allow a tuple
    return limits
