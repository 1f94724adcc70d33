"""A report as a list of blocks, rendered to Markdown (figures as files beside it) and to self-contained HTML
(figures embedded as base64 PNG, no network needed)."""

from __future__ import annotations

import base64
import html
import re
from dataclasses import dataclass
from typing import Mapping, Sequence, Union

__all__ = [
    "Heading", "Para", "Bullets", "Table", "FigureRef", "Details", "Fold", "Block", "to_markdown", "to_html",
    "without_empty_notes",
]  # fmt: skip


@dataclass(frozen=True)
class Heading:
    text: str
    level: int = 2


@dataclass(frozen=True)
class Para:
    text: str


@dataclass(frozen=True)
class Bullets:
    items: tuple[str, ...]


@dataclass(frozen=True)
class Table:
    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    caption: str = ""


@dataclass(frozen=True)
class FigureRef:
    """A figure saved as ``figures/<name>.png`` (and .svg) beside the report."""

    name: str
    caption: str


@dataclass(frozen=True)
class Details:
    """A collapsed block of preformatted text (configurations)."""

    summary: str
    text: str


@dataclass(frozen=True)
class Fold:
    """Blocks shown collapsed under a one-line ``summary`` (HTML ``<details>``; in Markdown the same element, which
    renderers of GitHub's dialect fold too): the study tables and appendices, so that the page reads in a few
    screens."""

    summary: str
    blocks: tuple


Block = Union[Heading, Para, Bullets, Table, FigureRef, Details, Fold]


def without_empty_notes(table: Table) -> Table:
    """``table`` without its "note" column where no row has a note (a column no row fills says nothing)."""
    if "note" not in table.header:
        return table
    k = table.header.index("note")
    if any(row[k] for row in table.rows):
        return table

    def drop(cells):
        return tuple(c for i, c in enumerate(cells) if i != k)

    return Table(drop(table.header), tuple(drop(r) for r in table.rows), table.caption)


def _md_cell(s: str) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


def to_markdown(blocks: Sequence[Block], *, figure_dir: str = "figures") -> str:
    return "\n\n".join(_md_blocks(blocks, figure_dir)) + "\n"


def _md_blocks(blocks: Sequence[Block], figure_dir: str) -> list[str]:
    out: list[str] = []
    for b in blocks:
        if isinstance(b, Heading):
            out.append("#" * b.level + " " + b.text)
        elif isinstance(b, Para):
            out.append(b.text)
        elif isinstance(b, Bullets):
            out.append("\n".join(f"- {item}" for item in b.items))
        elif isinstance(b, Table):
            lines = []
            if b.caption:
                lines.append(f"*{b.caption}*\n")
            lines.append("| " + " | ".join(_md_cell(h) for h in b.header) + " |")
            lines.append("|" + "|".join("---" for _ in b.header) + "|")
            lines.extend("| " + " | ".join(_md_cell(c) for c in row) + " |" for row in b.rows)
            out.append("\n".join(lines))
        elif isinstance(b, FigureRef):
            out.append(f"![{b.caption}]({figure_dir}/{b.name}.png)\n\n*{b.caption}* ([SVG]({figure_dir}/{b.name}.svg))")
        elif isinstance(b, Details):
            out.append(f"<details><summary>{html.escape(b.summary)}</summary>\n\n```\n{b.text}\n```\n\n</details>")
        elif isinstance(b, Fold):
            inner = "\n\n".join(_md_blocks(b.blocks, figure_dir))
            out.append(f"<details><summary>{html.escape(b.summary)}</summary>\n\n{inner}\n\n</details>")
        else:  # pragma: no cover - the union is closed
            raise TypeError(f"unknown block {b!r}")
    return out


_CSS = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; max-width: 1100px; margin: 2em auto;
       padding: 0 1.5em; color: #222; line-height: 1.45; font-size: 15px; }
h1 { font-size: 1.7em; border-bottom: 2px solid #1f77b4; padding-bottom: .2em; }
h2 { font-size: 1.35em; margin-top: 1.8em; border-bottom: 1px solid #ddd; padding-bottom: .15em; }
h3 { font-size: 1.1em; margin-top: 1.4em; }
table { border-collapse: collapse; margin: .8em 0 1.2em; font-size: 13px; }
th, td { border: 1px solid #ccc; padding: 3px 8px; text-align: right; }
th { background: #f2f5f8; }
td:first-child, th:first-child { text-align: left; }
caption { caption-side: top; text-align: left; font-style: italic; padding-bottom: .3em; color: #444; }
figure { margin: 1.2em 0; }
figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { font-style: italic; color: #444; font-size: 13px; margin-top: .3em; }
details { margin: .4em 0; } summary { cursor: pointer; color: #1f5f9f; }
details.fold { border-left: 3px solid #dde6ef; padding-left: .8em; }
pre { background: #f7f7f7; padding: .8em; overflow-x: auto; font-size: 12px; }
code { background: #f3f3f3; padding: 0 .2em; font-size: .92em; }
"""


def to_html(blocks: Sequence[Block], images: Mapping[str, bytes], *, title: str) -> str:
    """Self-contained HTML: every FigureRef's PNG (``images[name]``) embedded as a data URI."""
    esc = html.escape
    out = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{esc(title)}</title>",
        f"<style>{_CSS}</style></head><body>",
    ]
    out.extend(_html_blocks(blocks, images))
    out.append("</body></html>")
    return "\n".join(out) + "\n"


_CODE = re.compile(r"`([^`]+)`")


def _inline(text: str) -> str:
    """``text`` escaped for HTML, with each `code span` (a pair of backticks, as in the Markdown output) drawn as
    <code>; an unpaired backtick stays as it is."""
    return _CODE.sub(lambda m: f"<code>{m.group(1)}</code>", html.escape(text))


def _html_blocks(blocks: Sequence[Block], images: Mapping[str, bytes]) -> list[str]:
    esc = _inline
    out: list[str] = []
    for b in blocks:
        if isinstance(b, Heading):
            out.append(f"<h{b.level}>{esc(b.text)}</h{b.level}>")
        elif isinstance(b, Para):
            out.append(f"<p>{esc(b.text)}</p>")
        elif isinstance(b, Bullets):
            out.append("<ul>" + "".join(f"<li>{esc(i)}</li>" for i in b.items) + "</ul>")
        elif isinstance(b, Table):
            cap = f"<caption>{esc(b.caption)}</caption>" if b.caption else ""
            head = "".join(f"<th>{esc(h)}</th>" for h in b.header)
            body = "".join("<tr>" + "".join(f"<td>{esc(str(c))}</td>" for c in row) + "</tr>" for row in b.rows)
            out.append(f"<table>{cap}<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
        elif isinstance(b, FigureRef):
            data = base64.b64encode(images[b.name]).decode("ascii")
            out.append(
                f'<figure><img alt="{html.escape(b.caption)}" src="data:image/png;base64,{data}">'
                f"<figcaption>{esc(b.caption)}</figcaption></figure>"
            )
        elif isinstance(b, Details):
            out.append(f"<details><summary>{esc(b.summary)}</summary><pre>{html.escape(b.text)}</pre></details>")
        elif isinstance(b, Fold):
            out.append(f'<details class="fold"><summary>{esc(b.summary)}</summary>')
            out.extend(_html_blocks(b.blocks, images))
            out.append("</details>")
        else:  # pragma: no cover
            raise TypeError(f"unknown block {b!r}")
    return out
