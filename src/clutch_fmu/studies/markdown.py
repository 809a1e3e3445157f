"""Markdown pieces of the reports (report.py, report_edges.py): millimetres from metres, pipe tables."""

from __future__ import annotations

from collections.abc import Iterable, Sequence


def mm(x: float) -> str:
    """x [m] in mm, three decimals."""
    return f"{x * 1e3:.3f}"


def table(header: Sequence[str], rows: Iterable[Sequence[str]], align: str = "") -> list[str]:
    """A pipe table's lines; `align`: a letter per column (l, r, c), default first left, the rest right."""
    align = align or "l" + "r" * (len(header) - 1)
    marks = {"l": "---", "r": "---:", "c": ":---:"}
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(marks[a] for a in align) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines
