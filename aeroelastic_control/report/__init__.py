"""The thesis, regenerated: every closed-loop case of chapters 4-5 beside the thesis's own numbers.

:func:`build_report` runs, in process, every thesis result table of
chapters 4 and 5 (LQR Tables 4.9-4.16 and 5.5-5.8 from
:mod:`lqr_baseline.study`, MPC Tables 4.17-4.22 and 5.9-5.23 from
:mod:`volterra_mpc.tables`, the comparison Tables 4.18, 4.21, 5.19 and
5.22 that quote rows of the others), the open-loop references (Figures
2.3-2.6), our own designs ("Beyond the thesis") and the flight envelope
(:mod:`~aeroelastic_control.report.flight_envelope`), then writes a Markdown
report with the thesis's rows and ours side by side, and PNG figures.

Conventions of every run (the cases and metrics of ``docs/metrics.md``):
dt = 0.01 s, flap limit 15 deg, no rate limit; pitch RMSE over every state
sample (t = 0 included), control effort = RMS of the applied flap, both in
degrees; regulator = 5 deg initial pitch, tracking = 1 deg reference from
rest. Every MPC run here is an offline study with a 1 s solve budget (the
real-time default is 0.8 dt), so that no number depends on the machine's
load: with that budget no solve of any case is cut short, and the report is
identical run to run.

The Markdown is split by :data:`TIMING_MARKER`: everything above it is
deterministic (the regression test ``test/test_report.py`` regenerates it
and requires it to equal the committed ``docs/report/README.md``);
everything below it (wall-clock solve times, run times) is not compared.

Cases, limits and figures run through the campaign engine
(:func:`aeroelastic_control.studies.campaign_engine.map_items`, as ``aeroelastic campaign`` and
the envelope do): in this process with ``jobs == 1``, else on a local Dask cluster
of ``jobs`` worker processes (started once, kept for every step). The cases are also
a campaign file, ``config/campaigns/thesis_report.yaml``. Progress goes to stderr.

Modules, one role each:

* :mod:`~aeroelastic_control.report.conventions`: the constants every run shares.
* :mod:`~aeroelastic_control.report.cases`: what is run and running it.
* :mod:`~aeroelastic_control.report.thesis`: the thesis's tables as the report lays them out (data).
* :mod:`~aeroelastic_control.report.plan`: sections, rows and the cases they need.
* :mod:`~aeroelastic_control.report.describe`: each run's configuration in words.
* :mod:`~aeroelastic_control.report.markdown`: the Markdown.
* :mod:`~aeroelastic_control.report.figures`: the PNGs.
* :mod:`~aeroelastic_control.report.flight_envelope`: "Beyond the thesis: the flight envelope".
* :mod:`~aeroelastic_control.report.edge_table`: that section's edge of the envelope (issue 31).
* :mod:`~aeroelastic_control.report.limits`: the physical limits, computed once per run (``aeroelastic limit``).
* :mod:`~aeroelastic_control.report.where_mpc_wins`: "Where MPC wins" (the ``wins_*.yaml`` cases).
* :mod:`~aeroelastic_control.report.unsteady_plant`: "On a plant nobody designed on" (the unsteady plant).
* :mod:`~aeroelastic_control.report.peers`: "Data-driven peers" (every identified model and DeePC; its
  Markdown and figure in :mod:`~aeroelastic_control.report.peers_markdown`, its curves in
  :mod:`~aeroelastic_control.report.peer_curves`, its tuning in :mod:`~aeroelastic_control.report.peer_tuning`).

May import: the base, the plant, the numeric packages, :mod:`~aeroelastic_control.simulation`,
:mod:`~aeroelastic_control.analysis` and :mod:`~aeroelastic_control.studies`. No ROS.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from typing import Sequence

from aeroelastic_control.studies.campaign_engine import require_dask
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.paths import make_output_dir
from aeroelastic_control.report.cases import Case, CaseResult, Progress, run_case, run_cases, stderr_progress
from aeroelastic_control.report.conventions import (FLAP_LIMIT_DEG, MPC_TIME_LIMIT_S, PHYSICAL_LIMIT_DEG,
                                                    REPRODUCE_TOL_DEG, TIMING_MARKER)
from aeroelastic_control.report.describe import describe_doc, describe_lqr, describe_mpc
from aeroelastic_control.report.figures import FigureJob, draw_figure, draw_figures, figure_jobs
from aeroelastic_control.report.figure_digest import digest_markdown
from aeroelastic_control.report.flight_envelope import EnvelopeResult, run_envelopes
from aeroelastic_control.report.edge_table import FULL_SEARCH, EdgeSearch, EdgeTable, run_edge_table
from aeroelastic_control.report.limits import report_limits
from aeroelastic_control.report import peers as peers_study
from aeroelastic_control.report.unsteady_plant import FULL_GRID, Grid, StudyResult, run_study
from aeroelastic_control.report.unsteady_plant import SECTION_ID as UNSTEADY_ID
from aeroelastic_control.report.where_mpc_wins import SECTION_ID as WINS_ID
from aeroelastic_control.report.where_mpc_wins import WinsResult, run_wins
from aeroelastic_control.report.markdown import headline_markdown, report_markdown, timing_markdown
from aeroelastic_control.report.plan import Plan, Row, Section


@dataclass
class Report:
    """A built report: the compared Markdown, the full Markdown, results and timings."""

    markdown: str
    """Compared part (everything above :data:`TIMING_MARKER`)."""
    full_markdown: str
    results: dict[str, CaseResult]
    wall_s: float
    path: str | None
    envelopes: dict[str, EnvelopeResult] = field(default_factory=dict)
    """The flight envelopes (``envelope``, ``envelope_rate``) when that section was selected."""
    limits: dict[str, float] = field(default_factory=dict)
    """The four cases' physical limits computed by this run (when "Beyond the thesis" was selected), deg."""
    wins: WinsResult | None = None
    """"Where MPC wins" when that section was selected."""
    unsteady: StudyResult | None = None
    """"On a plant nobody designed on" when that section was selected."""
    edges: EdgeTable | None = None
    """The edge of the envelope (part of the envelope section) when that section was selected."""
    peers: peers_study.PeersResult | None = None
    """"Data-driven peers" when that section was selected."""


def known_tables() -> list[str]:
    """Section ids accepted by ``--only``."""
    return Plan().ids


def _check_jobs(jobs: int) -> None:
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ConfigError(f"--jobs: must be a positive integer, got {jobs!r}")
    require_dask(jobs)


FULL_REPORT_DIR = "docs/report"
"""Where the full report goes by default (the committed report)."""
PARTIAL_REPORT_ROOT = "runs"
"""Where a partial report (``only`` given) goes by default: ``runs/report_only_<sections>/``."""


class _DefaultOut:
    """The default of :func:`build_report`'s ``out_dir``: :func:`report_dir` of ``only``."""

    def __repr__(self) -> str:
        return "DEFAULT_OUT"


DEFAULT_OUT = _DefaultOut()
"""``out_dir`` of :func:`build_report` when not given: :data:`FULL_REPORT_DIR` for the full report,
``runs/report_only_<sections>/`` for a partial one (never the committed report)."""


def report_dir(out_dir: str | None | _DefaultOut, only: Sequence[str] | None) -> str | None:
    """The directory a report is written to: ``out_dir`` when given (None: nothing is written), else
    :data:`FULL_REPORT_DIR` for the full report and ``runs/report_only_<ids>`` (the selected sections' ids
    joined by ``_``) for a partial one, so that a partial report never replaces the full one by default."""
    if not isinstance(out_dir, _DefaultOut):
        return out_dir
    if not only:
        return FULL_REPORT_DIR
    ids = [s.id for s in Plan().select(only)]
    return os.path.join(PARTIAL_REPORT_ROOT, "report_only_" + "_".join(ids))


def build_report(out_dir: str | None | _DefaultOut = DEFAULT_OUT, *, jobs: int = 1,
                 only: Sequence[str] | None = None, figures: bool = True, progress: Progress | None = stderr_progress,
                 unsteady_grid: Grid = FULL_GRID, edge_search: EdgeSearch = FULL_SEARCH,
                 peers_grid: peers_study.Grid = peers_study.FULL_GRID) -> Report:
    """Run the cases of the selected sections and write ``out_dir/README.md`` (and PNGs when ``figures``).

    Parameters
    ----------
    out_dir:
        Output directory (created if missing); None writes nothing (tests). Default (:func:`report_dir`):
        ``docs/report`` for the full report, ``runs/report_only_<sections>/`` when ``only`` selects sections.
    jobs:
        Parallel processes (1 runs everything in this process).
    only:
        Section ids (thesis table numbers, ``open-loop``, ``kernels``, ``beyond``, ``envelope``, ``wins``,
        ``unsteady``, ``peers``); all when None or empty.
    figures:
        Draw the PNGs; the Markdown (with its image links) is the same either way.
    unsteady_grid:
        The grid of "On a plant nobody designed on" (``unsteady``; default the full study; ``test/test_report.py``
        regenerates it on :data:`~aeroelastic_control.report.unsteady_plant.REDUCED_GRID`).
    edge_search:
        Where the envelope section's edges are searched (:mod:`~aeroelastic_control.report.edge_table`; default
        the whole range; ``test/test_report.py`` brackets the committed edges).
    peers_grid:
        The grid of "Data-driven peers" (``peers``; default the whole comparison; the test regenerates
        :data:`~aeroelastic_control.report.peers.REDUCED_GRID`).
    progress:
        Called with one line per finished case and figure (stderr by default); None for quiet.
    """
    _check_jobs(jobs)
    start = time.perf_counter()
    plan = Plan()
    sections = plan.select(only)
    out_dir = report_dir(out_dir, only)
    cases = plan.cases_for(sections)
    if out_dir is not None:
        make_output_dir(out_dir)
    if progress:
        progress(f"running {len(cases)} cases with {jobs} process{'es' if jobs > 1 else ''}")
    results = run_cases(cases, jobs, progress)
    ids = {s.id for s in sections}
    envelopes = run_envelopes(jobs, progress) if "envelope" in ids else {}
    edges = run_edge_table(jobs, progress, edge_search) if "envelope" in ids else None
    limits = report_limits(jobs, progress) if "beyond" in ids else None
    wins = run_wins(jobs, progress) if WINS_ID in ids else None
    if wins is not None and wins.interrupted:
        raise KeyboardInterrupt
    unsteady = run_study(jobs, progress, unsteady_grid) if UNSTEADY_ID in ids else None
    if unsteady is not None and unsteady.interrupted:
        raise KeyboardInterrupt
    peers = peers_study.run_study(jobs, progress, peers_grid, peers_study.known_limits(unsteady)) \
        if peers_study.SECTION_ID in ids else None
    if peers is not None and peers.interrupted:
        raise KeyboardInterrupt
    # The figures' data digests are part of the compared text, figures drawn or not (figure_digest).
    fig_jobs = figure_jobs(sections, results, cases, out_dir or "", envelopes, peers)
    markdown = report_markdown(plan, sections, results, only=only, envelopes=envelopes, limits=limits, wins=wins,
                               unsteady=unsteady, edges=edges, peers=peers)
    markdown = markdown.rstrip() + "\n\n" + "\n".join(digest_markdown(fig_jobs)).rstrip() + "\n"
    if figures and out_dir is not None:
        draw_figures(fig_jobs, jobs, progress)
    wall = time.perf_counter() - start
    timing = timing_markdown(results, cases, wall, jobs, figures, envelopes, unsteady, peers)
    full = markdown + "\n" + "\n".join(timing).rstrip() + "\n"
    path = None
    if out_dir is not None:
        path = os.path.join(out_dir, "README.md")
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(full)
        if progress:
            progress(f"wrote {path} in {wall:.1f} s")
    return Report(markdown, full, results, wall, path, envelopes, limits or {}, wins, unsteady, edges, peers)


def compared_part(text: str) -> str:
    """The part of a report's Markdown that the regression test compares (above :data:`TIMING_MARKER`)."""
    head, _, _ = text.partition(TIMING_MARKER)
    return head.rstrip() + "\n"


__all__ = ["Case", "CaseResult", "DEFAULT_OUT", "FLAP_LIMIT_DEG",
           "FULL_REPORT_DIR", "FigureJob", "PARTIAL_REPORT_ROOT",
           "MPC_TIME_LIMIT_S", "PHYSICAL_LIMIT_DEG", "Plan", "REPRODUCE_TOL_DEG", "Report", "Row", "Section",
           "TIMING_MARKER", "build_report", "compared_part", "describe_doc", "describe_lqr", "describe_mpc",
           "draw_figure", "headline_markdown", "known_tables", "report_dir", "run_case",
           "run_cases"]
