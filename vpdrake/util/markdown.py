"""Markdown tables, as the docs and the bench scripts print them: a header row, its rule, then the rows."""

from __future__ import annotations

from collections.abc import Iterable, Sequence


def table_row(cells: Sequence[object]) -> str:
    """One row: `| a | b |` (cells as str() gives them)."""
    return "| " + " | ".join(str(c) for c in cells) + " |"


def table_header(columns: Sequence[str]) -> str:
    """The header row and its rule, two lines."""
    return table_row(columns) + "\n|" + "---|" * len(columns)


def markdown_table(columns: Sequence[str], rows: Iterable[Sequence[object]]) -> str:
    """The whole table, without a final newline."""
    return "\n".join([table_header(columns), *(table_row(r) for r in rows)])
