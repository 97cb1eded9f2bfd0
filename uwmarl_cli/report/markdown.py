"""The little markdown the stages write (headings, paragraphs, lists, tables, bold, code) as escaped HTML."""

from __future__ import annotations

import re

from uwmarl_cli.report._html import esc

_BOLD = re.compile(r"\*\*(.+?)\*\*")
_CODE = re.compile(r"`([^`]+)`")


def _inline(text: str) -> str:
    """Escaped text with **bold** and `code` marked up."""
    return _CODE.sub(r"<code>\1</code>", _BOLD.sub(r"<b>\1</b>", esc(text)))


def _row(line: str) -> list[str]:
    return [cell.strip() for cell in line.strip().strip("|").split("|")]


def markdown_html(text: str) -> str:
    """`text` as HTML: `#` headings one level below the page's sections, every character escaped."""
    out: list[str] = []
    block: list[str] = []
    kind = ""

    def flush() -> None:
        nonlocal kind
        if kind == "p":
            out.append(f"<p>{_inline(' '.join(block))}</p>")
        elif kind == "ul":
            out.append("<ul>" + "".join(f"<li>{_inline(b)}</li>" for b in block) + "</ul>")
        elif kind == "table":
            rows = [_row(b) for b in block if not set(b.replace("|", "").strip()) <= set("-: ")]
            head = "".join(f"<th>{_inline(c)}</th>" for c in rows[0])
            body = "".join("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>" for r in rows[1:])
            out.append(f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
        block.clear()
        kind = ""

    for line in text.splitlines():
        stripped = line.strip()
        heading = re.match(r"(#{1,6})\s+(.*)", stripped)
        this = (
            "" if not stripped or heading
            else "table" if stripped.startswith("|")
            else "ul" if stripped[:2] in ("- ", "* ")
            else "p"
        )  # fmt: skip
        if this != kind or this == "":
            flush()
        if heading:
            level = min(len(heading.group(1)) + 2, 6)
            out.append(f"<h{level}>{_inline(heading.group(2))}</h{level}>")
        elif this:
            kind = this
            block.append(stripped[2:] if this == "ul" else stripped)
    flush()
    return "\n".join(out)
