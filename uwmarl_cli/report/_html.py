"""Small HTML builders: every piece of text passes through `esc`, every figure is a data URI."""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Iterable, Sequence
from pathlib import Path

STYLE = """
body { font: 15px/1.45 system-ui, sans-serif; margin: 2em auto; max-width: 70em; padding: 0 1em; color: #222; }
h1, h2, h3 { line-height: 1.2; } h2 { border-bottom: 1px solid #ccc; padding-bottom: .2em; margin-top: 2em; }
table { border-collapse: collapse; margin: .6em 0 1.2em; }
th, td { border: 1px solid #ccc; padding: .25em .6em; text-align: left; vertical-align: top; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
figure { display: inline-block; margin: .4em .8em .8em 0; vertical-align: top; }
figure img { max-width: 34em; height: auto; border: 1px solid #ddd; }
figcaption { font-size: 90%; color: #555; }
.warn { color: #8a4b00; } .note { color: #555; } code, pre { font-size: 90%; }
pre { background: #f6f6f6; padding: .6em; overflow-x: auto; }
"""


def esc(text: object) -> str:
    """`text` as HTML text or attribute value: every markup character escaped."""
    return html.escape(str(text), quote=True)


def num(value: float | int | None, digits: int = 4) -> str:
    """A number as the page shows it: integers whole, floats to `digits` significant digits."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    if isinstance(value, int):
        return str(value)
    return f"{value:.{digits}g}"


Cell = str | float | int | None


def table(table_id: str, headers: Sequence[str], rows: Iterable[Sequence[Cell]]) -> str:
    """A table; numbers are right-aligned through `num`, anything else is escaped text.

    A cell given as `Markup` is inserted as it is (it was built from escaped parts).
    """
    head = "".join(f"<th>{esc(h)}</th>" for h in headers)
    body = []
    for row in rows:
        cells = []
        for value in row:
            if isinstance(value, Markup):
                cells.append(f"<td>{value}</td>")
            elif value is None or (isinstance(value, int | float) and not isinstance(value, bool)):
                cells.append(f'<td class="num">{num(value)}</td>')
            else:
                cells.append(f"<td>{esc(value)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f'<table id="{esc(table_id)}"><thead><tr>{head}</tr></thead><tbody>{"".join(body)}</tbody></table>'


class Markup(str):
    """A string of HTML already made safe (built only from escaped parts)."""


def link(href: str, text: str) -> Markup:
    """A relative link."""
    return Markup(f'<a href="{esc(href)}">{esc(text)}</a>')


def figure(path: Path, caption: str) -> str:
    """A PNG embedded as a base64 data URI, with its caption."""
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return (
        f'<figure><img src="data:image/png;base64,{data}" alt="{esc(caption)}">'
        f"<figcaption>{esc(caption)}</figcaption></figure>"
    )


def page(title: str, body: Sequence[str]) -> str:
    """A whole self-contained page: no external style, script, font or image."""
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{esc(title)}</title><style>{STYLE}</style></head>\n<body>\n"
        + "\n".join(body)
        + "\n</body></html>\n"
    )
