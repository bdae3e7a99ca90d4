"""Figures that cannot go stale: a digest of each figure's data, in the report's text and in the PNG itself.

Every figure of the report is drawn from a :class:`~aeroelastic_control.report.figures.FigureJob` built from
the same run data as the tables. :func:`data_digest` hashes what a job draws (its title, its lines' labels
and arrays, its styles; a kernel figure's kernel file; the envelope's points and limits), rounded to 1e-3 of
the plotted unit (a thousandth of a degree, far below a pixel, and far above the last bits in which two
machines' floating point may differ). The report lists the digests in its compared part
(:func:`digest_markdown`), so ``test/test_report.py``'s regeneration fails when a figure's data moves, and
:func:`stamp_png` writes the digest into the PNG as a ``tEXt`` chunk (key :data:`PNG_KEY`), so the test also
fails when a committed PNG was drawn from other data than the report's text describes (:func:`png_digest`);
the hashing and the PNG chunk are :mod:`aeroelastic_control.analysis.png_digest`'s.

The solve-time histogram draws wall-clock times, which differ from run to run: its digest covers what is
deterministic about it (the controller groups, their step counts, the budget line), not the times.
"""

from __future__ import annotations

import hashlib
import os
from typing import Any, Iterable

from aeroelastic_control.analysis.png_digest import DECIMALS, PNG_KEY, digest_of, png_digest, stamp_png
from aeroelastic_control.report.markdown_table import table_head, table_row

HEADING = "## Figure data digests"

def _file_digest(path: str) -> str:
    with open(path, "rb") as fh:
        return hashlib.sha256(fh.read()).hexdigest()


def figure_data(job: Any) -> dict[str, Any]:
    """What a figure job draws, as plain data (see the module docstring)."""
    extra = dict(job.extra)
    if job.kind == "kernels":
        extra = {"kernels": os.path.basename(extra["kernels"]), "file_sha256": _file_digest(extra["kernels"])}
    elif job.kind == "histogram":
        extra = {"groups": {name: len(times) for name, times in extra["groups"].items()}}
    elif job.kind == "envelope":
        result = extra["result"]
        extra = {"points": [(p.controller, p.airspeed, p.status, p.pitch_rmse_deg, bool(p.suppressed))
                            for p in result.points], "limits": dict(extra["limits"] or {})}
    return {"kind": job.kind, "title": job.title, "lines": [[label, tr] for label, tr in job.lines], "extra": extra}


def data_digest(job: Any) -> str:
    """The digest of a figure job's data: 16 hex digits of a SHA-256."""
    return digest_of(figure_data(job))


def digest_markdown(jobs: Iterable[Any]) -> list[str]:
    """The report's section listing each figure's data digest (in the compared part of the report)."""
    rows = sorted((os.path.basename(job.path), data_digest(job)) for job in jobs)
    lines = [HEADING, "",
             "Each figure's data, hashed (`aeroelastic_control/report/figure_digest.py`: values rounded to 1e-3; the "
             "solve-time histogram's wall-clock times left out). The same digest is written into each PNG; "
             "`test/test_report.py` fails when a figure's data moves or a PNG was drawn from other data.", "",
             *table_head(["figure", "data digest"], "ll")]
    return lines + [table_row([name, f"`{digest}`"]) for name, digest in rows] + [""]


def committed_digests(markdown: str) -> dict[str, str]:
    """Figure -> digest, read back from a report's :data:`HEADING` section."""
    if HEADING not in markdown:
        return {}
    section = markdown.split(HEADING, 1)[1].split("\n## ", 1)[0]
    out = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 2 and cells[0].endswith(".png"):
            out[cells[0]] = cells[1].strip("`")
    return out


__all__ = ["DECIMALS", "HEADING", "PNG_KEY", "committed_digests", "data_digest", "digest_markdown", "figure_data",
           "png_digest", "stamp_png"]
