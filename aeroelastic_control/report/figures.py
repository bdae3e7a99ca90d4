"""The report's figures: one picklable :class:`FigureJob` per PNG, drawn through the campaign engine.

:func:`figure_jobs` lists the figures of the selected sections (a pitch and
flap plot per thesis table, the open-loop responses, the kernels, our
designs, the solve-time histogram); :func:`draw_figure` draws one with the
shared primitives of :mod:`aeroelastic_control.analysis.plotting`;
:func:`draw_figures` draws them all.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import os
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from aeroelastic_control.studies.campaign_engine import map_items
from aeroelastic_control.core.paths import package_root
from aeroelastic_control.studies.envelope import draw_envelope_figure
from aeroelastic_control.analysis.plotting import (finish_trajectory_axes, plot_flap, plot_pitch, plot_reference, pyplot,
                                          save_figure, trajectory_figure)
from aeroelastic_control.report import thesis
from aeroelastic_control.report.figure_digest import data_digest, stamp_png
from aeroelastic_control.report.cases import Case, CaseResult, Progress, solve_time_groups, stderr_progress
from aeroelastic_control.report.flight_envelope import FIGURE as ENVELOPE_FIGURE
from aeroelastic_control.report.flight_envelope import Envelopes, limits_of
from aeroelastic_control.report.peers import PeersResult
from aeroelastic_control.report.peers_markdown import draw_curves
from aeroelastic_control.report.peers_markdown import figure_job as peers_figure_jobs
from aeroelastic_control.report.plan import Section
from volterra_mpc.cli import cmd_kernels_plot

#: Kernel sets drawn in chapter 3 (``config/kernels/<name>.npz``).
KERNEL_FIGURES = ("u6_order2", "u12p5_order2")

#: Real-time solve budget marked on the solve-time histogram, ms (0.8 dt).
REAL_TIME_BUDGET_MS = 8.0


@dataclass
class FigureJob:
    """Everything one figure needs, picklable so the pool can draw it.

    Attributes
    ----------
    path:
        PNG to write.
    kind:
        ``"lines"`` (pitch and flap, one line per case), ``"grid"`` (one
        column per case), ``"open_loop"``, ``"kernels"`` or ``"histogram"``.
    title:
        Figure title.
    lines:
        (label, trajectory of :func:`trajectory_of`) per line.
    extra:
        Per kind: ``styles`` (label -> colour/linestyle) for ``lines``,
        ``cases`` (column titles) for ``grid``, ``kernels`` (file) for
        ``kernels``, ``groups`` (name -> solve times, s) for ``histogram``.
    """

    path: str
    kind: str
    title: str = ""
    lines: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)


def trajectory_of(res: CaseResult) -> dict[str, Any]:
    """What a figure draws of a result (empty for a case that could not run)."""
    if not res.ok:
        return {}
    return {"t": res.t, "pitch": res.pitch_deg, "ref": res.reference_deg, "flap": res.flap_deg, "plunge": res.plunge_mm,
            "rmse": res.pitch_rmse_deg}


# --------------------------------------------------------------------------- drawing
def _draw_kernels(job: FigureJob) -> None:
    with contextlib.redirect_stderr(io.StringIO()):  # the kernels command reports the file it wrote
        cmd_kernels_plot(argparse.Namespace(kernels=job.extra["kernels"], out=job.path))


def _draw_histogram(job: FigureJob) -> None:
    groups = job.extra["groups"]
    fig, ax = pyplot().subplots(figsize=(8, 4.5))
    all_ms = np.concatenate([g for g in groups.values()]) * 1e3 if groups else np.array([1.0])
    lo, hi = max(float(np.min(all_ms)), 1e-3), max(float(np.max(all_ms)), 1e-2)
    bins = np.logspace(math.log10(lo), math.log10(hi) + 1e-9, 60)
    for name, times in sorted(groups.items()):
        ax.hist(times * 1e3, bins=bins, histtype="step", linewidth=1.5,
                label=f"{name} (median {np.median(times) * 1e3:.3g} ms, "
                      f"p99 {np.percentile(times, 99) * 1e3:.3g} ms)")
    ax.axvline(REAL_TIME_BUDGET_MS, color="k", linestyle=":", linewidth=1,
               label=f"real-time budget 0.8 dt = {REAL_TIME_BUDGET_MS:g} ms")
    ax.set_xscale("log")
    ax.set_yscale("log")
    # Steps that only play the stored plan (T_C > dt) cost microseconds: the left peak.
    ax.set_xlabel("controller time per control step (ms, wall-clock; left peak: steps between re-solves)")
    ax.set_ylabel("steps")
    ax.set_title(job.title, fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    save_figure(fig, job.path)


def _draw_open_loop(job: FigureJob) -> None:
    """Plunge above pitch, 6 m/s left and 12.5 m/s right (the thesis's Figures 2.3-2.6)."""
    fig, axes = pyplot().subplots(2, 2, sharex=True, figsize=(11, 6.5))
    for col, airspeed in enumerate(("6", "12.5")):
        plunge_ax, pitch_ax = axes[0][col], axes[1][col]
        for label, tr in job.lines:
            if not tr or not label.startswith(airspeed + " "):
                continue
            plunge_ax.plot(tr["t"], tr["plunge"], label=label)
            plot_pitch(pitch_ax, tr["t"], tr["pitch"], label=f"{label} (RMSE {tr['rmse']:.3f})")
        plunge_ax.set_title(f"U = {airspeed} m/s: plunge (Figure {'2.3' if airspeed == '6' else '2.5'})", fontsize=9)
        pitch_ax.set_title(f"U = {airspeed} m/s: pitch (Figure {'2.4' if airspeed == '6' else '2.6'})", fontsize=9)
        plunge_ax.set_ylabel("plunge (mm)")
        pitch_ax.set_ylabel("pitch (deg)")
        pitch_ax.set_xlabel("time (s)")
        for ax in (plunge_ax, pitch_ax):
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7, loc="upper right")
    save_figure(fig, job.path, title=job.title)


def _draw_lines(job: FigureJob) -> None:
    """Pitch above, flap below, one line per case; the open loop grey and dotted, without flap."""
    n = len(job.lines)
    fig, pitch_ax, flap_ax = trajectory_figure(figsize=(10, 6.5))
    cmap = pyplot().get_cmap("tab10" if n <= 10 else "tab20")
    ref_drawn = False
    for i, (label, tr) in enumerate(job.lines):
        if not tr:
            continue
        style = job.extra.get("styles", {}).get(label, {})
        colour = style.get("color", "0.55" if label == "open loop" else cmap(i % cmap.N))
        linestyle = style.get("linestyle", ":" if label == "open loop" else "-")
        plot_pitch(pitch_ax, tr["t"], tr["pitch"], color=colour, linestyle=linestyle, linewidth=1.3,
                   label=f"{label} (RMSE {tr['rmse']:.3f})")
        if label != "open loop":
            plot_flap(flap_ax, tr["t"], tr["flap"], color=colour, linestyle=linestyle, linewidth=1.1, label=label)
        if not ref_drawn and np.any(tr["ref"]):
            plot_reference(pitch_ax, tr["t"], tr["ref"], linewidth=0.9, label="reference")
            ref_drawn = True
    finish_trajectory_axes(pitch_ax, flap_ax, legend_columns=2 if n > 5 else 1)
    save_figure(fig, job.path, title=job.title)


def _draw_grid(job: FigureJob) -> None:
    """One column per case (pitch above, flap below); lines labelled ``"<case title>: <design>"``."""
    cases = job.extra["cases"]
    fig, axes = pyplot().subplots(2, len(cases), figsize=(4.2 * len(cases), 6.5), sharex="col")
    for col, title in enumerate(cases):
        pitch_ax, flap_ax = axes[0][col], axes[1][col]
        drawn_ref = False
        for i, (label, tr) in enumerate([lt for lt in job.lines if lt[0].startswith(title + ":")]):
            if not tr:
                continue
            design = label.split(": ", 1)[1]
            plot_pitch(pitch_ax, tr["t"], tr["pitch"], color=f"C{i}", linewidth=1.2,
                       label=f"{design} ({tr['rmse']:.3f})")
            plot_flap(flap_ax, tr["t"], tr["flap"], color=f"C{i}", linewidth=1.0)
            if not drawn_ref and np.any(tr["ref"]):
                plot_reference(pitch_ax, tr["t"], tr["ref"], linewidth=0.8)
                drawn_ref = True
        pitch_ax.set_title(title, fontsize=9)
        pitch_ax.legend(fontsize=7, loc="upper right")
        flap_ax.set_xlabel("time (s)")
        for ax in (pitch_ax, flap_ax):
            ax.grid(True, alpha=0.3)
    axes[0][0].set_ylabel("pitch (deg)")
    axes[1][0].set_ylabel("flap (deg)")
    save_figure(fig, job.path, title=job.title)


def _draw_envelope(job: FigureJob) -> None:
    """Pitch RMSE against airspeed (:func:`aeroelastic_control.studies.envelope.draw_envelope_figure`)."""
    draw_envelope_figure(job.extra["result"], job.extra["limits"], job.path, job.title)


_DRAWERS: dict[str, Callable[[FigureJob], None]] = {"kernels": _draw_kernels, "histogram": _draw_histogram,
                                                    "open_loop": _draw_open_loop, "lines": _draw_lines,
                                                    "grid": _draw_grid, "envelope": _draw_envelope,
                                                    "peer_curves": draw_curves}


def draw_figure(job: FigureJob) -> str:
    """Draw one PNG (matplotlib Agg), its data digest written into it (:mod:`.figure_digest`); returns its path."""
    _DRAWERS[job.kind](job)
    stamp_png(job.path, data_digest(job))
    return job.path


def draw_figures(figures: Sequence[FigureJob], jobs: int = 1, progress: Progress | None = stderr_progress) -> None:
    """Draw figures, on ``jobs`` worker processes when ``jobs > 1`` (the campaign engine's ``map_items``)."""
    n = len(figures)
    count = 0

    def done(path: str) -> None:
        nonlocal count
        count += 1
        if progress:
            progress(f"figure {count}/{n} {os.path.basename(path)}")

    if map_items(draw_figure, figures, jobs, done).interrupted:
        raise KeyboardInterrupt


# --------------------------------------------------------------------------- which figures
def _kernel_jobs(out_dir: str) -> list[FigureJob]:
    return [FigureJob(os.path.join(out_dir, f"fig_kernels_{name}.png"), "kernels",
                      extra={"kernels": os.path.join(package_root(), "config", "kernels", f"{name}.npz")})
            for name in KERNEL_FIGURES]


def _beyond_jobs(results: dict[str, CaseResult], out_dir: str) -> list[FigureJob]:
    """Our best designs beside the thesis's and the best LQR; order 1 vs order 2 kernels."""
    lines = []
    for name, title in thesis.CASE_TITLES.items():
        lines.append((f"{title}: thesis final", trajectory_of(results[thesis.THESIS_FINAL[name][0]])))
        lines.append((f"{title}: our best MPC", trajectory_of(results[f"best:{name}"])))
        lines.append((f"{title}: best LQR", trajectory_of(results[f"best_lqr:{name}"])))
    best = FigureJob(os.path.join(out_dir, "fig_beyond_best.png"), "grid",
                     "Thesis final design, our best MPC and the best LQR (nonlinear plant)", lines=lines,
                     extra={"cases": list(thesis.CASE_TITLES.values())})
    order_lines = []
    styles = {}
    for i, name in enumerate(thesis.ORDER_DESIGNS):
        for order in (1, 2):
            label = f"{name.replace('u12p5_', '')} order {order}"
            order_lines.append((label, trajectory_of(results[f"order:{name}:o{order}"])))
            styles[label] = {"color": f"C{i}", "linestyle": "-" if order == 1 else "--"}
    order = FigureJob(os.path.join(out_dir, "fig_beyond_order.png"), "lines",
                      "12.5 m/s: order 1 vs order 2 kernels in the same MPC designs", lines=order_lines,
                      extra={"styles": styles})
    return [best, order]


def _section_job(section: Section, results: dict[str, CaseResult], out_dir: str) -> FigureJob:
    """The figure of a thesis table (or of the open-loop responses)."""
    lines = [(label, trajectory_of(results[key])) for label, key in section.figure_rows]
    kind = "open_loop" if section.id == "open-loop" else "lines"
    styles = {}
    if section.id in ("5.11", "5.12"):
        # Second order solid, third order dashed, one colour per node spacing (Figures 5.13-5.20).
        for label, _ in section.figure_rows:
            order, spacing = label.split("_")
            colour = ["dTD1", "dTD0.5", "dTD0.25", "dTD0.1"].index(spacing)
            styles[label] = {"color": f"C{colour}", "linestyle": "-" if order == "o2" else "--"}
    return FigureJob(os.path.join(out_dir, section.figure), kind, section.figure_title, lines=lines,
                     extra={"styles": styles})


def figure_jobs(sections: Sequence[Section], results: dict[str, CaseResult], cases: Sequence[Case],
                out_dir: str, envelopes: Envelopes | None = None,
                peers: PeersResult | None = None) -> list[FigureJob]:
    """The figures of the selected sections, plus the solve-time histogram (``peers``: "Data-driven peers")."""
    jobs: list[FigureJob] = []
    for s in sections:
        if s.id == "kernels":
            jobs += _kernel_jobs(out_dir)
        elif s.id == "beyond":
            jobs += _beyond_jobs(results, out_dir)
        elif s.id == "envelope" and envelopes:
            main = envelopes["envelope"]
            jobs.append(FigureJob(os.path.join(out_dir, ENVELOPE_FIGURE), "envelope",
                                  "Flight envelope: 5 deg initial pitch, |flap| <= 15 deg, 10 s",
                                  extra={"result": main, "limits": limits_of(main)}))
        elif s.id == "peers":
            jobs += peers_figure_jobs(peers, out_dir)
        elif s.figure:
            jobs.append(_section_job(s, results, out_dir))
    groups = {name: times for name, (_, times) in solve_time_groups(results, cases).items()}
    jobs.append(FigureJob(os.path.join(out_dir, "fig_solve_times.png"), "histogram",
                          "Solve time per control step, every case of this report", extra={"groups": groups}))
    return jobs
