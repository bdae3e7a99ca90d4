"""The Markdown and the figure of "Data-driven peers" (:mod:`aeroelastic_control.report.peers`).

Every table row stands alone (plant, case, airspeed and controller in its first cells), so the reduced grid's rows
are the full grid's (``test/test_report.py``). The solve times are wall-clock: they go to the timing part.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from aeroelastic_control.analysis.plotting import pyplot, save_figure
from aeroelastic_control.report import peers as study
from aeroelastic_control.report.markdown_table import section_head, table_head, table_row
from aeroelastic_control.report.peer_curves import LENGTHS_S, NOISES_DEG
from aeroelastic_control.report.peer_tuning import TRIALS, tuned_summary, tuned_values
from aeroelastic_control.report.peers import DEEPC, VOLTERRA, PeerRow, PeersResult

FIGURE = "fig_peers_curves.png"
#: The acceptance's bound on the best data-driven controller (issue 30), x the limit.
BOUND = 1.05
LABELS = {VOLTERRA: "Volterra MPC", DEEPC: "DeePC"}
#: The columns of a case's table.
COLUMNS = ("plant, case", "U (m/s)", "controller", "held-out chirp NMSE", "pitch RMSE deg", "x limit", "effort deg",
           "steps not ok", "note")


def label(name: str) -> str:
    return LABELS.get(name, f"MPC on {name}")


def _ratio(row: PeerRow | None, limit: PeerRow | None) -> float | None:
    if row is None or limit is None or row.status != "completed" or row.pitch_rmse_deg is None \
            or limit.status != "completed" or not limit.pitch_rmse_deg:
        return None
    return row.pitch_rmse_deg / limit.pitch_rmse_deg


def _note(row: PeerRow) -> str:
    name, tuned = row.controller or "", tuned_values(row.case, row.controller or "")
    parts = []
    if name == VOLTERRA:
        parts.append("kernels " + ("schedule_wagner" if row.plant == "wagner" else "schedule"))
    if name == DEEPC:
        parts.append(f"horizon {tuned.get('horizon', study.DEEPC_BASE['horizon']):g} s")
    if not tuned:
        parts.append("not tuned (no entry in peers_tuned.yaml): the case's values")
    if row.not_ok and row.status == "completed":
        parts.append(f"{row.not_ok} fallback steps")
    return "; ".join(parts)


def _nmse_cell(row: PeerRow) -> str:
    if row.controller == VOLTERRA:
        return "— (not this record)"
    if row.controller == DEEPC:
        return "— (no model)"
    if row.nmse is not None and not math.isfinite(row.nmse):
        return "diverged (held-out prediction)"
    return f"{row.nmse:.2e}" if row.nmse is not None else "—"


def row_line(row: PeerRow, limit: PeerRow | None) -> str:
    head = f"| {study.PLANT_LABELS[row.plant]}, {row.case} | {row.airspeed:g} | {label(row.controller or '')} | "
    if row.status != "completed" or row.pitch_rmse_deg is None:
        return head + f"{_nmse_cell(row)} | {row.status} | {row.status} | — | " \
                      f"{'—' if row.not_ok is None else row.not_ok} | {_note(row)} |"
    ratio = _ratio(row, limit)
    return head + (f"{_nmse_cell(row)} | {row.pitch_rmse_deg:.4f} | "
                   f"{'— (no limit)' if ratio is None else f'{ratio:.3f}'} | {row.control_effort_deg:.4f} | "
                   f"{row.not_ok} | {_note(row)} |")


def _limit_line(plant: str, case: str, u: float, limit: PeerRow | None) -> str:
    value = "not computed" if limit is None else (
        f"{limit.pitch_rmse_deg:.4f}" if limit.status == "completed" and limit.pitch_rmse_deg is not None
        else limit.status)
    return f"| {study.PLANT_LABELS[plant]}, {case} | {u:g} | physical limit | | {value} | 1 | | | aeroelastic limit |"


def table_lines(result: PeersResult, plant: str, case: str) -> list[str]:
    lines = table_head(COLUMNS, "lrlrrrrrl")
    for u in result.grid.airspeeds:
        limit = result.row(plant, u, case, None)
        lines.append(_limit_line(plant, case, u, limit))
        for name in result.grid.names():
            row = result.row(plant, u, case, name)
            lines.append(row_line(row, limit) if row is not None else
                         f"| {study.PLANT_LABELS[plant]}, {case} | {u:g} | {label(name)} | | not run | | | | |")
    return lines


def _best(result: PeersResult, plant: str, u: float, case: str,
          names: tuple[str, ...]) -> tuple[float, str] | None:
    limit = result.row(plant, u, case, None)
    ratios = [(r, n) for n in names if (r := _ratio(result.row(plant, u, case, n), limit)) is not None]
    return min(ratios) if ratios else None


def acceptance_lines(result: PeersResult) -> list[str]:
    """Per case: the best data-driven peer (the Volterra MPC left out) and whether it is within :data:`BOUND`."""
    peers = tuple(n for n in result.grid.names() if n != VOLTERRA)
    out = []
    for plant in result.grid.plants:
        for case in result.grid.cases:
            for u in result.grid.airspeeds:
                best = _best(result, plant, u, case, peers)
                volterra = _ratio(result.row(plant, u, case, VOLTERRA), result.row(plant, u, case, None))
                where = f"- {study.PLANT_LABELS[plant]}, {case}, {u:g} m/s: "
                vtext = "not completed" if volterra is None else f"{volterra:.3f}x"
                if best is None:
                    out.append(where + f"no data-driven peer completed the case (Volterra MPC {vtext})")
                    continue
                verdict = f"within {BOUND:.2f}x" if best[0] <= BOUND else f"NOT within {BOUND:.2f}x"
                out.append(where + f"best peer {label(best[1])}, {best[0]:.3f}x the limit, {verdict} "
                                   f"(Volterra MPC {vtext})")
    return out


def controller_lines(result: PeersResult) -> list[str]:
    """Per controller over the grid: completed runs, the median and worst ratio, where it did not complete."""
    out = []
    for name in result.grid.names():
        rows = [r for r in result.rows if r.controller == name]
        ratios = [(q, f"{study.PLANT_LABELS[r.plant]}, {r.case}, {r.airspeed:g} m/s") for r in rows
                  if (q := _ratio(r, result.row(r.plant, r.airspeed, r.case, None))) is not None]
        lost = [f"{study.PLANT_LABELS[r.plant]}, {r.case}, {r.airspeed:g} m/s ({r.status})" for r in rows
                if r.status != "completed"]
        text = f"- {label(name)}: completed {len(rows) - len(lost)} of {len(rows)} runs"
        if ratios:
            worst = max(ratios)
            text += f"; x limit median {float(np.median([q for q, _ in ratios])):.3f}, worst {worst[0]:.3f} " \
                    f"({worst[1]})"
        out.append(text + (f"; not completed: {'; '.join(lost)}" if lost else ""))
    return out


def volterra_loses_lines(result: PeersResult) -> list[str]:
    """The cases where some peer beats the Volterra MPC's ratio by more than 0.5 %, or the Volterra MPC fails."""
    out = []
    peers = tuple(n for n in result.grid.names() if n != VOLTERRA)
    for plant in result.grid.plants:
        for case in result.grid.cases:
            for u in result.grid.airspeeds:
                best = _best(result, plant, u, case, peers)
                volterra = _ratio(result.row(plant, u, case, VOLTERRA), result.row(plant, u, case, None))
                if best is not None and (volterra is None or best[0] < volterra - 0.005):
                    vtext = "did not complete" if volterra is None else f"{volterra:.3f}x"
                    out.append(f"- {study.PLANT_LABELS[plant]}, {case}, {u:g} m/s: {label(best[1])} "
                               f"{best[0]:.3f}x, Volterra MPC {vtext}")
    return out or ["- nowhere by more than 0.5 % of the limit"]


def curve_lines(result: PeersResult) -> list[str]:
    """The two curves' tables (pitch RMSE / the noise-free limit of the 6 m/s quasi-steady regulator)."""
    if not result.curves:
        return []
    limit = result.row("quasi_steady", 6.0, "regulator", None)
    names = study.controllers() if result.grid.controllers is None else result.grid.names()
    lines = [f"Pitch RMSE / physical limit ({_limit_text(limit)}), quasi-steady plant, 6 m/s regulator, each point "
             "its own record (`aeroelastic_control/report/peer_curves.py`):", ""]
    for kind, title, unit in (("length", "record length", "s"), ("noise", "pitch noise", "deg")):
        points = result.curves.get(kind, {})
        lines += table_head([title, *(label(n) for n in names)], "l" + "r" * len(names))
        for x, point in sorted(points.items()):
            lines.append(table_row([f"{x:g} {unit}", *(_curve_cell(point.get(n, "not run"), limit) for n in names)]))
        lines.append("")
    return lines + [f"![the two curves]({FIGURE})", "",
                    f"*{FIGURE}: pitch RMSE / limit against the record's length and the pitch noise.*", ""]


def _limit_text(limit: PeerRow | None) -> str:
    return "not computed" if limit is None or limit.pitch_rmse_deg is None else f"{limit.pitch_rmse_deg:.4f} deg"


def _curve_cell(text: str, limit: PeerRow | None) -> str:
    try:
        value = float(text)
    except ValueError:
        return text
    if limit is None or limit.status != "completed" or not limit.pitch_rmse_deg:
        return f"{value:.4f} deg"
    return f"{value / limit.pitch_rmse_deg:.3f}"


def curve_ratios(result: PeersResult) -> dict[str, dict[str, dict[str, float | None]]]:
    """The figure's data: ``{kind: {controller: {x: ratio or None}}}``."""
    limit = result.row("quasi_steady", 6.0, "regulator", None)
    out: dict[str, dict[str, dict[str, float | None]]] = {}
    for kind, points in result.curves.items():
        for x, point in points.items():
            for name, text in point.items():
                cell = _curve_cell(text, limit)
                value = float(cell) if cell.replace(".", "", 1).isdigit() else None
                out.setdefault(kind, {}).setdefault(name, {})[f"{x:g}"] = value
    return out


def draw_curves(job: Any) -> None:
    """The figure job of the two curves (``extra``: :func:`curve_ratios`)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for ax, kind, xlabel, ticks in ((axes[0], "length", "identification record, s", LENGTHS_S),
                                    (axes[1], "noise", "pitch noise, deg", NOISES_DEG)):
        for i, (name, points) in enumerate(job.extra.get(kind, {}).items()):  # one colour per controller
            xy = [(float(x), v) for x, v in points.items() if v is not None and math.isfinite(v)]
            if xy:
                ax.plot(*zip(*sorted(xy)), marker="o", color=f"C{i}", label=label(name))
        ax.set_xscale("symlog", linthresh=0.01) if kind == "noise" else ax.set_xscale("log")
        ax.set_xticks(list(ticks), [f"{x:g}" for x in ticks])
        ax.minorticks_off()
        ax.set_xlabel(xlabel)
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("pitch RMSE / physical limit")
    axes[1].legend(fontsize=8)
    save_figure(fig, job.path, title=job.title)


def figure_job(result: PeersResult | None, out_dir: str) -> list[Any]:
    """The figure of the two curves (none without them)."""
    from aeroelastic_control.report.figures import FigureJob  # figures imports this module

    if result is None or not result.curves:
        return []
    return [FigureJob(os.path.join(out_dir, FIGURE), "peer_curves",
                      "Data-driven peers, 6 m/s regulator (quasi-steady): record length and sensor noise",
                      extra=curve_ratios(result))]


def _budget_text() -> str:
    budget = tuned_summary()["budget"]
    if not budget:
        return "No controller is tuned yet (no `config/tuning/peers_tuned.yaml`): each flies the case's values."
    return (f"Every controller is tuned with the same budget: `aeroelastic tune`, {budget.get('trials', TRIALS)} "
            f"trials of {str(budget.get('sampler', 'tpe')).upper()} seeded {budget.get('seed', 0)}, objective the "
            f"pitch RMSE over the physical limit, one space file per family (`config/tuning/peers_mpc_<case>.yaml`: "
            "w_flap, w_plunge, terminal_cost for every MPC, the Volterra MPC's included; "
            "`config/tuning/peers_deepc_<case>.yaml`: w_flap, lambda_g, lambda_y, horizon). Tuning every cell was "
            "too slow for the shared 2-core machine, so each controller was tuned at ONE condition, the "
            f"{study.PLANT_LABELS.get(budget.get('plant'), budget.get('plant'))} plant at "
            f"{budget.get('airspeed', 0):g} m/s, regulator and tracking apart, and those values fly every airspeed "
            "and both plants (`config/tuning/peers_tuned.yaml`; `python -m aeroelastic_control.report.peers_cli "
            "tune` then `collect`). Elsewhere the weights are not the best each could have.")


#: The section's first paragraph (the second: the tuning budget, :func:`_budget_text`).
INTRO = ("Every identified model of `aeroelastic identify --model` flown by the same MPC (`peer_mpc`: the Volterra "
         "MPC's cost, constraints, horizon, nodes, solver and fallbacks, only the model differs), DeePC on the same "
         "data, and the Volterra MPC on its shipped kernel schedule, beside the physical limit "
         "([peers.md](../peers.md), `aeroelastic_control/report/peers.py`). Cases: those of the unsteady "
         "study (`config/scenarios/wagner_mismatch_regulator.yaml`: 5 deg initial pitch, 10 s; "
         "`wagner_mismatch_tracking.yaml`: 1 deg reference from rest, 8 s; |flap| <= 15 deg; horizon 0.48 s, "
         "nodes 0.03 s), on the quasi-steady plant and on the unsteady one (`plant.aerodynamics: wagner`). At "
         "each airspeed and plant every peer is fitted to ONE 10 s record, DeePC's data too "
         "(`config/kernels/peers/`): band-limited random flap, 5 deg peak, open loop from rest below the flutter "
         "speed (12.37 m/s quasi-steady, 14.33 m/s unsteady), else in closed loop (an LQR holds the plant, 1 deg "
         "peak added). Held-out NMSE: the model file's chirp column (1 s windows). The limit: `aeroelastic "
         "limit` (on the unsteady plant the unsteady study's, the same numbers). Pitch RMSE and effort (RMS "
         "flap) in deg; \"steps not ok\": solves that fell back. Median and p99 solve times: the Timing part "
         "(wall-clock).")


def peers_markdown(result: PeersResult) -> list[str]:
    """The section (deterministic: no solve times)."""
    lines = section_head(study.TITLE, INTRO, _budget_text())
    for plant in result.grid.plants:
        for case in result.grid.cases:
            lines += [f"### {study.PLANT_LABELS[plant]} plant, {case}", ""] + table_lines(result, plant, case) + [""]
    lines += [f"Acceptance (issue 30): the best data-driven peer within {BOUND:.2f}x of the limit, case by case:", ""]
    lines += acceptance_lines(result) + ["", "Over the grid, per controller:", ""] + controller_lines(result)
    lines += ["", "Where a peer beats the Volterra MPC (by more than 0.5 % of the limit) or the Volterra MPC does not "
                  "complete:", ""] + volterra_loses_lines(result) + [""]
    return lines + curve_lines(result)


def peers_timing_lines(result: PeersResult) -> list[str]:
    """Median and p99 solve time per run (wall-clock), ms."""
    lines = ["Data-driven peers: solve time per step, ms (median / p99; wall-clock, a loaded 2-core machine):", ""]
    lines += table_head(["plant, case", "U (m/s)", "controller", "median", "p99"], "lrlrr")
    for r in result.rows:
        if r.controller is not None and r.median_ms is not None:
            lines.append(table_row([f"{study.PLANT_LABELS[r.plant]}, {r.case}", f"{r.airspeed:g}", label(r.controller),
                                    f"{r.median_ms:.2f}", f"{r.p99_ms:.2f}"]))
    return lines + [""]
