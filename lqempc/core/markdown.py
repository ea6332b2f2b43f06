"""Markdown pieces of a report or a page: escaped cells, tables, numbers and vectors."""

from __future__ import annotations

from typing import Iterable, Sequence

from .wording import num, plural, vec

__all__ = ["cell", "table", "num", "vec", "plural", "yes_no"]


def cell(v) -> str:
    """Text for one table cell: ``|`` escaped, line breaks as spaces, numbers by :func:`num`."""
    if v is None or isinstance(v, (bool, float, int)) and not isinstance(v, str):
        text = num(v)
    else:
        text = str(v)
    return text.replace("\\|", "|").replace("|", "\\|").replace("\r", " ").replace("\n", " ")


def table(header: Sequence[str], rows: Iterable[Sequence]) -> list[str]:
    """A GFM table whose every row has the header's cell count (cells escaped by :func:`cell`)."""
    n = len(header)
    out = ["| " + " | ".join(cell(h) for h in header) + " |", "|" + "---|" * n]
    for r in rows:
        r = list(r)
        if len(r) != n:
            raise ValueError(f"a table row has {len(r)} cells, the header {n}")
        out.append("| " + " | ".join(cell(c) for c in r) + " |")
    return out


def yes_no(v) -> str:
    """A verdict: yes, **no** or ? (not decided)."""
    return {True: "yes", False: "**no**", None: "?"}[v]
