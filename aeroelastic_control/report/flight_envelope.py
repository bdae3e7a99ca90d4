"""The report's "Beyond the thesis: the flight envelope": the envelope study, its tables, its figure.

Two envelopes of :mod:`aeroelastic_control.studies.envelope` run for the report
(:func:`envelope_settings`): the default one (every integer airspeed 6-40 m/s, the
MPC on the shipped kernel schedule, the LQR, the open loop) and the same
controllers with a 100 deg/s flap-rate limit at the airspeeds that have a
physical limit for it. Both are beside the physical-limit reference points
of :data:`~aeroelastic_control.report.conventions.ENVELOPE_PHYSICAL_LIMIT_DEG`.
Everything in :func:`envelope_markdown` is deterministic (the solve budget
of the envelope's MPC is offline); the solve times go to the timing part
(:func:`envelope_timing_markdown`).
"""

from __future__ import annotations

import math
import os
from typing import Mapping

from aeroelastic_control.studies.envelope import (LABELS, EnvelopeResult, EnvelopeSettings, conditions, envelope_table,
                                          reference_limits, run_envelope, summary_lines)
from aeroelastic_control.report.cases import Progress
from aeroelastic_control.report.conventions import ENVELOPE_PHYSICAL_LIMIT_DEG
from aeroelastic_control.report.limits import envelope_limits
from aeroelastic_control.report.markdown_table import table_head, table_row

#: The rate limit of the second envelope, deg/s (the one the reference points have).
RATE_LIMIT_DEG_S = 100.0



def envelope_settings() -> dict[str, EnvelopeSettings]:
    """The envelopes of the report, by name: the default study (with the thesis's 12.5 m/s besides the integer
    airspeeds), and the rate-limited one without the open loop (which applies no flap, so a rate limit changes
    nothing for it). Built when the report runs: building checks the shipped schedule."""
    return {"envelope": EnvelopeSettings(airspeeds=tuple(sorted({*EnvelopeSettings().airspeeds, 12.5}))),
            "envelope_rate": EnvelopeSettings(airspeeds=tuple(sorted(ENVELOPE_PHYSICAL_LIMIT_DEG[RATE_LIMIT_DEG_S])),
                                              flap_rate_limit_deg_s=RATE_LIMIT_DEG_S, open_loop=False)}

#: Figure of the section.
FIGURE = "fig_envelope.png"

Envelopes = Mapping[str, EnvelopeResult]


def run_envelopes(jobs: int, progress: Progress | None) -> dict[str, EnvelopeResult]:
    """Run the envelopes of :func:`envelope_settings` (each in ``jobs`` processes), then compute their physical
    limits (:func:`aeroelastic_control.report.limits.envelope_limits`, in the same number of processes)."""
    out = {}
    for name, settings in envelope_settings().items():
        result = run_envelope(settings, jobs, (lambda m, n=name: progress(f"{n} {m}")) if progress else None)
        if result.interrupted:
            raise KeyboardInterrupt
        out[name] = result
    computed = envelope_limits([r.settings.flap_rate_limit_deg_s for r in out.values()], jobs, progress)
    for result in out.values():
        result.physical_limits = computed.get(result.settings.flap_rate_limit_deg_s, {})
    return out


def limits_of(result: EnvelopeResult) -> dict[float, float]:
    """The physical-limit points that hold for ``result``'s runs: computed ones over the quoted reference points
    (a point the computation cannot reach keeps its quoted value: :func:`quoted_only`)."""
    return {**reference_limits(result.settings, ENVELOPE_PHYSICAL_LIMIT_DEG), **(result.physical_limits or {})}


def quoted_only(result: EnvelopeResult) -> list[float]:
    """Airspeeds whose limit point is quoted, not computed in this run."""
    return sorted(set(reference_limits(result.settings, ENVELOPE_PHYSICAL_LIMIT_DEG)) - set(result.physical_limits or {}))


def _quoted_note(result: EnvelopeResult) -> list[str]:
    quoted = quoted_only(result)
    if not quoted:
        return []
    return [f"The limit at {', '.join(f'{u:g}' for u in quoted)} m/s is quoted (computed earlier in this project): `aeroelastic "
            "limit` finds no start there that stays bounded (zero flap, an LQR run and the MPC all diverge).", ""]


def _ratio(rmse: float | None, limit: float) -> str:
    if rmse is None or not math.isfinite(rmse):
        return "—"
    return f"{rmse:.3f} ({rmse / limit:.3f} x)"


def against_limit_lines(result: EnvelopeResult) -> list[str]:
    """Each controller's pitch RMSE as a multiple of the physical limit, at the airspeeds that have one."""
    names = list(result.settings.controllers)
    lines = table_head(["U (m/s)", "physical limit", *(f"{LABELS[n]} RMSE (x limit)" for n in names)],
                       "rr" + "r" * len(names))
    for airspeed, limit in sorted(limits_of(result).items()):
        if not any(result.point(name, airspeed) for name in names):
            continue  # an airspeed this envelope did not run
        cells = []
        for name in names:
            p = result.point(name, airspeed)
            done = p is not None and p.status == "completed"
            cells.append(_ratio(p.pitch_rmse_deg, limit) if done else (p.status if p is not None else "not run"))
        lines.append(table_row([f"{airspeed:g}", f"{limit:.3f}", *cells]))
    return lines


def envelope_markdown(envelopes: Envelopes) -> list[str]:
    """The section (deterministic: no solve times)."""
    main, rate = envelopes["envelope"], envelopes["envelope_rate"]
    lines = ["## Beyond the thesis: the flight envelope", "",
             "The thesis stops at 12.5 m/s, just above the flutter speed (12.37 m/s). Here the Volterra MPC runs "
             "at every integer airspeed from 6 to 40 m/s (and 12.5) on kernels identified at a grid of airspeeds (closed loop "
             "above the flutter speed; the shipped schedule `config/kernels/schedule/`: kernels interpolated "
             "between the neighbouring entries, the nearest entry's horizon and node spacing), beside the demo's LQR (discrete LQI, designed at each airspeed) "
             "and the open loop: `aeroelastic envelope --jobs 2 --out DIR` "
             "([envelope.md](../envelope.md)). The physical limits are whole-run optimal control on the exact "
             "nonlinear plant with the RMSE itself as the cost, as in [metrics.md](../metrics.md), computed by this "
             "report at the airspeeds shown (`aeroelastic limit`, `aeroelastic_control/report/limits.py`).", "",
             conditions(main.settings), ""]
    lines += envelope_table(main, limits_of(main), solve_times=False)
    lines += ["", "Highest airspeed at which each suppresses flutter:", ""] + summary_lines(main) + [""]
    lines += ["Against the physical limit:", ""] + against_limit_lines(main) + [""]
    lines += [f"With a {RATE_LIMIT_DEG_S:g} deg/s flap-rate limit (the physical limits are those of the rate-limited "
              "plant):", "", conditions(rate.settings), ""]
    lines += against_limit_lines(rate) + [""] + _quoted_note(rate) + _quoted_note(main)
    lines += envelope_table(rate, limits_of(rate), solve_times=False) + [""]
    lines += [f"![pitch RMSE against airspeed]({FIGURE})", "",
              f"*{FIGURE}: pitch RMSE against airspeed, one line per controller, the open loop and the physical "
              "limits (stars); crosses at the top: runs that diverged.*", ""]
    return lines


def envelope_timing_markdown(envelopes: Envelopes) -> list[str]:
    """Median solve time per step of each controller, its largest over the airspeeds (wall-clock)."""
    lines = ["Flight envelope: median solve time per step, ms (the largest median over the airspeeds, and where):", ""]
    for name, result in envelopes.items():
        for controller in result.settings.controllers:
            medians = [(p.median_solve_ms, p.airspeed) for p in result.points
                       if p.controller == controller and p.median_solve_ms is not None]
            if medians:
                worst, where = max(medians)
                lines.append(f"- {name}, {LABELS[controller]}: {worst:.3f} ms at {where:g} m/s "
                             f"({len(medians)} airspeeds, the study {result.wall_s:.1f} s)")
    return lines + [""]


def figure_path(out_dir: str) -> str:
    return os.path.join(out_dir, FIGURE)
