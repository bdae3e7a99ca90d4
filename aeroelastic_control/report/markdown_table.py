"""The Markdown shapes every section of the report writes: a section's head, a table's head and its rows.

Written once here and not in :mod:`aeroelastic_control.report.markdown` (which imports every section's module, so
a section importing it would be a cycle); imports nothing of the project.
"""

from __future__ import annotations

from typing import Iterable

#: The alignment row's cell per letter of a table's ``align``: left, right.
_ALIGN = {"l": "---|", "r": "---:|"}


def section_head(title: str, *paragraphs: str) -> list[str]:
    """``## title``, then each paragraph, each followed by a blank line."""
    lines = [f"## {title}", ""]
    for paragraph in paragraphs:
        lines += [paragraph, ""]
    return lines


def table_row(cells: Iterable[str]) -> str:
    """One row of a table: ``| a | b |``."""
    return "| " + " | ".join(cells) + " |"


def table_head(columns: Iterable[str], align: str) -> list[str]:
    """The column titles' row and the alignment row; ``align`` holds one letter per column, ``l`` (left) or ``r``
    (right)."""
    return [table_row(columns), "|" + "".join(_ALIGN[a] for a in align)]
