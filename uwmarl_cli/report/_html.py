"""Small HTML builders: every piece of text passes through `esc`, every figure is a data URI."""

from __future__ import annotations

import base64
import html
from collections.abc import Iterable, Sequence
from pathlib import Path

from uwmarl_cli.units import number

STYLE = """
body { font: 15px/1.45 system-ui, sans-serif; margin: 1.5em auto; max-width: 70em; padding: 0 1em; color: #222; }
h1, h2, h3 { line-height: 1.2; } h2 { border-bottom: 1px solid #ccc; padding-bottom: .2em; margin-top: 2em; }
nav { font-size: 95%; } nav a { margin-right: .8em; }
table { border-collapse: collapse; margin: .6em 0 1.2em; max-width: 100%; }
th, td { border: 1px solid #ccc; padding: .25em .6em; text-align: left; vertical-align: top; overflow-wrap: anywhere; }
thead th { background: #f2f2f2; overflow-wrap: normal; } table.kv th { background: #f7f7f7; font-weight: 600; white-space: nowrap; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
figure { display: inline-block; width: 33em; max-width: 100%; margin: .4em .8em 1em 0; vertical-align: top; }
figure img { width: 100%; height: auto; border: 1px solid #ddd; }
.site { display: inline-block; width: 33em; max-width: 100%; margin-right: 1.5em; vertical-align: top; }
figcaption { font-size: 90%; color: #444; }
#summary { background: #f4f8fb; border: 1px solid #b9cfe0; border-radius: 6px; padding: .2em 1.2em 1em; margin-top: 1em; }
#summary h2 { margin-top: .6em; }
.warn { color: #8a4b00; } .note { color: #555; } code, pre { font-size: 90%; overflow-wrap: anywhere; }
pre { background: #f6f6f6; padding: .6em; overflow-x: auto; white-space: pre-wrap; }
"""


def esc(text: object) -> str:
    """`text` as HTML text or attribute value: every markup character escaped."""
    return html.escape(str(text), quote=True)


Cell = str | float | int | None


def table(table_id: str, headers: Sequence[str], rows: Iterable[Sequence[Cell]]) -> str:
    """A table; numbers are right-aligned through `units.number`, anything else is escaped text.

    A cell given as `Markup` is inserted as it is (it was built from escaped parts).
    """
    head = "".join(f"<th>{esc(h)}</th>" for h in headers)
    body = []
    for row in rows:
        cells = []
        for value in row:
            cells.append(_cell(value))
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f'<table id="{esc(table_id)}"><thead><tr>{head}</tr></thead><tbody>{"".join(body)}</tbody></table>'


def kv_table(table_id: str, rows: Iterable[tuple[str, Cell]]) -> str:
    """A table of key/value rows: each key is its row's header, and there is no header row."""
    body = "".join(f'<tr><th scope="row">{esc(key)}</th>{_cell(value)}</tr>' for key, value in rows)
    return f'<table id="{esc(table_id)}" class="kv"><tbody>{body}</tbody></table>'


def _cell(value: Cell) -> str:
    if isinstance(value, Markup):
        return f"<td>{value}</td>"
    if value is None or (isinstance(value, int | float) and not isinstance(value, bool)):
        return f'<td class="num">{number(value)}</td>'
    return f"<td>{esc(value)}</td>"


class Markup(str):
    """A string of HTML already made safe (built only from escaped parts)."""


def link(href: str, text: str) -> Markup:
    """A relative link."""
    return Markup(f'<a href="{esc(href)}">{esc(text)}</a>')


def figure(path: Path, title: str, caption: str = "", css_class: str = "") -> str:
    """A PNG embedded as a base64 data URI, under it its title and what to look for."""
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    what = f" {esc(caption)}" if caption else ""
    cls = f' class="{esc(css_class)}"' if css_class else ""
    return (
        f'<figure{cls}><img src="data:image/png;base64,{data}" alt="{esc(title)}">'
        f"<figcaption><b>{esc(title)}</b>.{what}</figcaption></figure>"
    )


def section(section_id: str, title: str, parts: Iterable[str]) -> str:
    """A titled section of the page that the navigation links to."""
    return f'<section id="{esc(section_id)}">\n<h2>{esc(title)}</h2>\n' + "\n".join(parts) + "\n</section>"


def page(title: str, body: Sequence[str]) -> str:
    """A whole self-contained page: no external style, script, font or image."""
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{esc(title)}</title><style>{STYLE}</style></head>\n<body>\n"
        + "\n".join(body)
        + "\n</body></html>\n"
    )
