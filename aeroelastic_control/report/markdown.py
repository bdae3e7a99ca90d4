"""The report as Markdown: the thesis's tables beside ours, the headline, "Beyond the thesis", the timing.

Everything :func:`report_markdown` returns is deterministic (the compared
part of ``docs/report/README.md``); :func:`timing_markdown` renders the
wall-clock part below :data:`~aeroelastic_control.report.conventions.TIMING_MARKER`.
Numbers print to their digits with :func:`format_value`; Δ columns are
differences of the printed digits (:func:`format_delta`). Links into the
repository's documentation are relative to ``docs/report/``.
"""

from __future__ import annotations

import math
import os
from typing import Any, Mapping, Sequence

import numpy as np

from aeroelastic_control.core.paths import package_root
from aeroelastic_control.report import thesis
from aeroelastic_control.report.cases import Case, CaseResult, solve_time_groups
from aeroelastic_control.report.conventions import PHYSICAL_LIMIT_DEG, REPRODUCE_TOL_DEG, TIMING_MARKER
from aeroelastic_control.report.describe import describe_doc
from aeroelastic_control.report.edge_table import EdgeTable, edge_table_markdown
from aeroelastic_control.report.markdown_table import section_head, table_head, table_row
from aeroelastic_control.report.flight_envelope import Envelopes, envelope_markdown, envelope_timing_markdown
from aeroelastic_control.report.peers import SECTION_ID as PEERS_ID
from aeroelastic_control.report.peers import PeersResult
from aeroelastic_control.report.peers_markdown import peers_markdown, peers_timing_lines
from aeroelastic_control.report.unsteady_plant import SECTION_ID as UNSTEADY_ID
from aeroelastic_control.report.unsteady_plant import StudyResult, unsteady_markdown, unsteady_timing_lines
from aeroelastic_control.report.where_mpc_wins import SECTION_ID as WINS_ID
from aeroelastic_control.report.where_mpc_wins import WinsResult, wins_markdown
from aeroelastic_control.report.plan import Plan, Row, Section
from volterra_mpc.kernels import KernelSet

Results = dict[str, CaseResult]

CHAPTER_HEADINGS = {"2": "## Chapter 2: open-loop references", "3": "## Chapter 3: identified kernels",
                    "4": "## Chapter 4: linear plant", "5": "## Chapter 5: nonlinear plant"}


# --------------------------------------------------------------------------- cells
def format_value(x: float | None, digits: int = 3) -> str:
    """``x`` to ``digits`` decimals; ``N/A`` for None or a non-finite value; never ``-0.000``."""
    if x is None or not math.isfinite(x):
        return "N/A"
    text = f"{x:.{digits}f}"
    # No "-0.000": a value that rounds to zero prints as zero.
    return text[1:] if text.startswith("-") and float(text) == 0.0 else text


def format_delta(ours: float | None, theirs: float | None) -> str:
    """Ours minus theirs of the printed (3-decimal) digits, signed; ``—`` when either is missing."""
    if ours is None or theirs is None or not (math.isfinite(ours) and math.isfinite(theirs)):
        return "—"
    d = round(ours, 3) - round(theirs, 3)  # difference of the printed digits
    text = f"{d:+.3f}"
    return "+0.000" if float(text) == 0.0 else text


def shown_effort(res: CaseResult) -> float | None:
    """The control effort to print: None (N/A) for an open-loop run, which applies no flap."""
    # Open loop applies no flap: the thesis prints N/A, so do we.
    return None if res.ok and res.flap_deg is not None and not np.any(res.flap_deg) else res.control_effort_deg


def verdict(row: Row, res: CaseResult) -> str:
    """``yes`` when our pitch RMSE is within the tolerance of the thesis's and no gap is known, else ``no``."""
    if not res.ok:
        return "not computed"
    if row.thesis_rmse is None:
        return "—"
    close = abs(round(res.pitch_rmse_deg, 3) - row.thesis_rmse) <= REPRODUCE_TOL_DEG + 1e-9
    # A row with a known, explained gap (the note says why) is not called reproduced even when it is close.
    return "yes" if close and row.reproduces_expected else "no"


# --------------------------------------------------------------------------- thesis tables
def _table_header(section: Section) -> list[str]:
    exact = ["exact-model RMSE", "exact-model CE"] if section.exact_column else []
    return table_head(["row", "thesis RMSE", "ours", "Δ", "thesis CE", "ours", "Δ", *exact, "reproduces", "note"],
                      "lrrrrrr" + "rr" * bool(exact) + "ll")


def _table_line(section: Section, row: Row, results: Results) -> str:
    res = results[row.case]
    label = row.label + (f" ({row.quoted_from})" if row.quoted_from else "")
    note = row.note
    row_verdict = verdict(row, res)
    if not res.ok:
        note = f"cannot be computed: {res.error}" + (f"; {note}" if note else "")
        cells = [label, format_value(row.thesis_rmse), "—", "—", format_value(row.thesis_ce), "—", "—"]
    else:
        effort = shown_effort(res)
        cells = [label, format_value(row.thesis_rmse), format_value(res.pitch_rmse_deg),
                 format_delta(res.pitch_rmse_deg, row.thesis_rmse), format_value(row.thesis_ce),
                 format_value(effort), format_delta(effort, row.thesis_ce)]
        if row_verdict == "no" and not note:
            note = f"differs by more than {REPRODUCE_TOL_DEG} deg; no explanation found"
        if res.not_ok_steps:
            note += f"{'; ' if note else ''}{res.not_ok_steps} solver steps not ok"
    if section.exact_column:
        exact = results.get(row.exact_case) if row.exact_case else None
        computed = exact is not None and exact.ok
        cells += [format_value(exact.pitch_rmse_deg) if computed else "—",
                  format_value(shown_effort(exact)) if computed else "—"]
    return table_row(cells + [row_verdict, note])


def table_markdown(section: Section, results: Results) -> list[str]:
    """The Markdown table of a section: thesis and ours per row, Δ, verdict and note."""
    return _table_header(section) + [_table_line(section, row, results) for row in section.rows]


def section_markdown(section: Section, results: Results) -> list[str]:
    """A section: heading, note, table, every row's configuration and the figures."""
    lines = [f"### {section.title}", ""]
    if section.note:
        lines += [section.note, ""]
    if section.rows:
        lines += table_markdown(section, results)
        lines += ["", "Configuration of every row:", ""]
        for row in section.rows:
            lines.append(f"- **{row.label}**: {row.config}")
        lines.append("")
    if section.figure:
        what = "pitch and flap against time for the table's cases" if section.rows else "the kernels"
        lines += [f"![{section.title}]({section.figure})", "",
                  f"*{section.figure}: {what} (counterpart of the thesis's {section.counterpart}).*", ""]
    for name, caption in section.extra_figures:
        lines += [f"![{caption}]({name})", "", f"*{name}: {caption}.*", ""]
    return lines


def headline_lines(results: Results, plan: Plan) -> list[str]:
    """The headline table (Tables 5.18-5.22, thesis vs ours), one line per row."""
    lines = table_head(["table", "row", "thesis RMSE", "ours", "Δ", "thesis CE", "ours", "Δ", "reproduces"],
                       "llrrrrrrl")
    for table in thesis.HEADLINE_TABLES:
        for row in plan.section(table).rows:
            res = results[row.case]
            effort = shown_effort(res) if res.ok else None
            lines.append(f"| {table} | {row.label} | {format_value(row.thesis_rmse)} | "
                         f"{format_value(res.pitch_rmse_deg)} | {format_delta(res.pitch_rmse_deg, row.thesis_rmse)} | "
                         f"{format_value(row.thesis_ce)} | {format_value(effort)} | "
                         f"{format_delta(effort, row.thesis_ce)} | {verdict(row, res)} |")
    return lines


def headline_markdown(results: Results, plan: Plan | None = None) -> str:
    """The headline table (Tables 5.18-5.22, thesis vs ours) as Markdown."""
    return "\n".join(headline_lines(results, plan or Plan()))


# --------------------------------------------------------------------------- beyond the thesis
def _rmse_and_effort(res: CaseResult) -> str:
    return f"{format_value(res.pitch_rmse_deg)} / {format_value(res.control_effort_deg)}"


def best_markdown(results: Results, plan: Plan, limits: Mapping[str, float] | None = None) -> list[str]:
    """Our best MPC beside the thesis's final design, the best LQR and the physical limit (``limits``: computed,
    by case; the quoted :data:`PHYSICAL_LIMIT_DEG` where None or missing)."""
    limits = {**PHYSICAL_LIMIT_DEG, **(limits or {})}
    lines = table_head(["case", "thesis final design", "thesis RMSE / CE", "ours of it", "our best MPC",
                        "best LQR (tuned)", "physical limit"], "llllllr")
    for name, title in thesis.CASE_TITLES.items():
        final_key, final_label = thesis.THESIS_FINAL[name]
        final_rmse, final_effort = thesis.THESIS_FINAL_VALUES[name]
        lines.append(f"| {title} | {final_label} | {format_value(final_rmse)} / {format_value(final_effort)} | "
                     f"{_rmse_and_effort(results[final_key])} | {_rmse_and_effort(results[f'best:{name}'])} | "
                     f"{_rmse_and_effort(results[f'best_lqr:{name}'])} | "
                     f"{format_value(limits[name])} |")
    return lines


def tuned_sources(plan: Plan) -> list[str]:
    """Where the "our best MPC" and "best LQR (tuned)" columns come from: each case's two shipped tune studies
    (``config/tuning/results/<study>/``), their command, budget and best trial."""
    lines = ["Where the \"our best MPC\" and \"best LQR (tuned)\" columns come from: the best trial of a tuning "
             "study each (`aeroelastic tune`, [tuning.md](../tuning.md)), shipped in `config/tuning/results/<study>/` "
             "(`best.yaml`, run here as it is; `result.yaml`, the study's record: the digests of its space and "
             "scenario files, which the report checks):", ""]
    for name, title in thesis.CASE_TITLES.items():
        for label, study in zip(("our best MPC", "best LQR"), plan.tuned[name]):
            rec = study.record
            best = rec["best"]
            lines.append(f"- {title}, {label}: `{study.name}`, trial {best['trial']} of {rec['trials']} "
                         f"({rec['sampler']}, seed {rec['seed']}; objective {rec['objective']}, "
                         f"{format_value(best['value'], 4)}): `{study.command}`")
    return lines + [""]


def _configurations_and_figure(intro: str, designs: list[tuple[str, dict[str, Any]]], figure: str, alt: str,
                               caption: str) -> list[str]:
    """A list of designs (name, scenario document) with their full configuration, then their figure."""
    lines = [intro, ""]
    lines += [f"- **{name}**: {describe_doc(doc)}" for name, doc in designs]
    return lines + ["", f"![{alt}]({figure})", "", f"*{figure}: {caption}.*", ""]


#: The first paragraph of "Beyond the thesis".
BEYOND_INTRO = ("Our own designs on the same four cases (nonlinear plant, same metric, same ±15 deg flap limit, no rate "
                "limit), beside the thesis's final designs (our run of them, identified kernels) and the physical limit "
                "of [metrics.md](../metrics.md) (whole-run optimal control on the exact plant with the RMSE itself as "
                "cost: nothing can do better). Values are pitch RMSE / control effort, deg.")


def _best_designs_part(results: Results, plan: Plan, limits: Mapping[str, float] | None) -> list[str]:
    lines = section_head("Beyond the thesis", BEYOND_INTRO)
    return lines + best_markdown(results, plan, limits) + [""] + tuned_sources(plan)


def _tracking_part(results: Results, plan: Plan) -> list[str]:
    lines = ["", "### Tracking without sustained oscillation, offset-free tracking", "",
             "Peak-to-peak pitch over the last 2 s shows a sustained oscillation (the thesis's linear MPC oscillated "
             "±0.2 deg about 1 deg at 12.5 m/s, §4.4.2 and §5.4.2); the mean error over the last 1 s shows a "
             "steady offset (a penalty on the flap itself, w_β > 0, causes one: [plant.md](../plant.md)).", ""]
    lines += table_head(["case", "design", "RMSE", "CE", "pitch peak-to-peak, last 2 s", "mean error, last 1 s",
                         "max flap"], "llrrrrr")
    for name in ("u6_tracking", "u12p5_tracking"):
        final_key, final_label = thesis.THESIS_FINAL[name]
        for label, key in ((f"thesis ({final_label})", final_key), ("our best MPC", f"best:{name}"),
                           ("best LQR (tuned)", f"best_lqr:{name}")):
            r = results[key]
            lines.append(f"| {thesis.CASE_TITLES[name]} | {label} | {format_value(r.pitch_rmse_deg)} | "
                         f"{format_value(r.control_effort_deg)} | {format_value(r.tail_p2p_deg, 4)} | "
                         f"{format_value(r.tail_mean_error_deg, 4)} | {format_value(r.max_flap_deg)} |")
    lines.append("")
    return lines + _configurations_and_figure(
        "Configurations (`config/tuning/results/*/best.yaml`, each MPC with a 1 s solve budget instead of the "
        "real-time 0.8 dt so that the numbers do not depend on load):",
        [(f"our best MPC, {thesis.CASE_TITLES[name]}", doc) for name, doc in plan.best_docs.items()]
        + [(f"best LQR, {thesis.CASE_TITLES[name]}", plan.cases[f"best_lqr:{name}"].doc or {}) for name in plan.tuned],
        "fig_beyond_best.png", "our best designs",
        "the thesis's final design, our best MPC and the best LQR on each case")


def _lqr_design(doc: Mapping[str, Any]) -> str:
    """A tuned LQR's weights in short, to 3 digits (its full configuration: the tracking part's list)."""
    opts = doc["controllers"][doc["active"]]
    q = opts.get("qmax", {})
    cells = [f"{label} {float(q[k]):.3g} {unit}" for k, label, unit in
             (("plunge", "h_max", "m"), ("pitch_deg", "α_max", "deg"), ("plunge_rate", "ḣ_max", "m/s"),
              ("pitch_rate_deg_s", "α̇_max", "deg/s")) if k in q]
    cells.append(f"R_pitch {float(opts['r_pitch_deg']):.3g} deg")
    integral = opts.get("tracking") == "integral"
    cells.append(f"LQI ({float(opts.get('integral_gain', 100.0)):.3g})" if integral else "feed-forward")
    return ", ".join(cells)


def _fair_lqr_line(name: str, title: str, results: Results, plan: Plan) -> str:
    lqr, mpc = results[f"best_lqr:{name}"], results[f"best:{name}"]
    design = _lqr_design(plan.cases[f"best_lqr:{name}"].doc or {})
    if name in thesis.THESIS_CHOSEN_DLQR:
        key, thesis_rmse = thesis.THESIS_CHOSEN_DLQR[name]
        _, table, row = key.split(":")
        dlqr = f"{format_value(results[key].pitch_rmse_deg)} ({format_value(thesis_rmse)}), Table {table} row {row}"
    else:
        dlqr = "— (the thesis ran no LQR tracking case)"
    return (f"| {title} | {design} | {format_value(lqr.pitch_rmse_deg)} | {format_value(lqr.control_effort_deg)} | "
            f"{format_value(mpc.pitch_rmse_deg)} | {format_value(mpc.control_effort_deg)} | "
            f"{format_delta(mpc.pitch_rmse_deg, lqr.pitch_rmse_deg)} | {dlqr} |")


def _fair_lqr_conclusion(results: Results, limits: Mapping[str, float] | None = None) -> list[str]:
    names = thesis.CASE_TITLES
    limits = {**PHYSICAL_LIMIT_DEG, **(limits or {})}
    wins = sum(1 for n in names if round(results[f"best:{n}"].pitch_rmse_deg, 3)
               < round(results[f"best_lqr:{n}"].pitch_rmse_deg, 3))
    gap_mpc = max(results[f"best:{n}"].pitch_rmse_deg - limits[n] for n in names)
    gap_lqr = max(results[f"best_lqr:{n}"].pitch_rmse_deg - limits[n] for n in names)
    lines = ["", f"Under one metric, our best MPC has the lower pitch RMSE on {wins} of the 4 cases. Over the four "
             f"cases our best MPC is at most {gap_mpc:.3f} deg above the physical limit and the best LQR at most "
             f"{gap_lqr:.3f} deg above it."]
    if wins <= 2:
        lines += ["A well-tuned LQR is as good a pitch controller as the Volterra MPC on this plant and metric. "
                  "The thesis's MPC-over-LQR margins (Tables 4.18, 4.21, 5.19, 5.22) come from its LQR metric and "
                  "by-eye LQR tuning, not from the controllers. What the MPC adds is constraint handling inside the "
                  "optimisation (the flap limit is planned for, not clipped afterwards) and a model that can be "
                  "identified from data instead of derived."]
    return lines + [""]


def _fair_lqr_part(results: Results, plan: Plan, limits: Mapping[str, float] | None = None) -> list[str]:
    lines = ["### The fair LQR comparison", "",
             "The thesis concluded that MPC beats LQR, but its LQR numbers were not computed with the metric of its "
             "MPC numbers (see the LQR tables' note) and its LQR designs were tuned by eye. Here the LQR is tuned "
             "as our MPC is, by the same method with the same budget: `aeroelastic tune` (TPE, seed 0, the trials "
             "named above), on the same case, metric and flap limit, toward the same objective (pitch RMSE over "
             "the physical limit). Its space (`config/tuning/lqr_<case>.yaml`): discrete-time LQR (DARE, ZOH at "
             "0.01 s), Bryson weights on all four states (the largest plunge, pitch, plunge rate and pitch rate, "
             "m, deg, m/s, deg/s), R_pitch, and feed-forward or LQI (the regulators) or LQI's integral weight (the "
             "tracking cases), starting from the shipped LQI's weights.", ""]
    lines += table_head(["case", "tuned LQR", "RMSE", "CE", "our best MPC RMSE", "CE", "MPC − LQR RMSE",
                         "thesis's chosen DLQR, ours (thesis)"], "llrrrrrl")
    lines += [_fair_lqr_line(name, title, results, plan) for name, title in thesis.CASE_TITLES.items()]
    return lines + _fair_lqr_conclusion(results, limits)


def validation_lines() -> list[str]:
    """Held-out NMSE of pitch of the two 12.5 m/s kernel sets, from their files' validation record."""
    out = []
    for order in (1, 2):
        path = os.path.join(package_root(), "config", "kernels", f"u12p5_order{order}.npz")
        try:
            held = KernelSet.load(path).metadata().get("validation", {}).get("held_out", {})
        except Exception as exc:  # the report still says which file is missing
            out.append(f"| u12p5_order{order} | cannot read: {exc} | | | |")
            continue
        cells = [f"{held[k]['nmse']:.2e}" if k in held else "—" for k in ("draws", "chirp", "step", "ramp")]
        out.append(table_row([f"u12p5_order{order}", *cells]))
    return out


def _kernel_order_conclusion(results: Results) -> list[str]:
    deltas = [results[f"order:{n}:o2"].pitch_rmse_deg - results[f"order:{n}:o1"].pitch_rmse_deg
              for n in thesis.ORDER_DESIGNS]
    best_gain = -min(deltas)
    if best_gain < 0.005:
        return ["", f"What they gain: the second-order kernels predict held-out responses more accurately, but in "
                f"closed loop they gain nothing (the most favourable change in pitch RMSE is "
                f"{format_delta(min(deltas), 0.0)} deg; with the thesis's designs, which re-plan only every "
                f"T_C = 2 s, order 2 is worse). Likely reasons: feedback re-solved every step already corrects the "
                f"first-order model's error, our designs sit within 0.02 deg of the physical limit, and the "
                f"Volterra series converges poorly at 12.5 m/s ([plant.md](../plant.md)), so the second-order "
                f"term, fitted at 3 deg, extrapolates badly from the regulator's 5 deg start. They also cost solve "
                f"time (see Timing). At 12.5 m/s the first-order model is the one to use.", ""]
    return ["", f"What they gain: up to {best_gain:.3f} deg of pitch RMSE in closed loop, at the cost of solve time "
            f"(see Timing).", ""]


def _kernel_order_part(results: Results, plan: Plan) -> list[str]:
    lines = ["### Higher-order kernels at 12.5 m/s", "",
             "The thesis identified only first-order kernels at 12.5 m/s (§5.4). We identified a second-order set "
             "(`config/kernels/u12p5_order2.npz`, 4 s window, training amplitude 3 deg) and ran the same MPC "
             "designs with order 1 and order 2 kernels, nothing else changed.", ""]
    lines += table_head(["design", "order 1 RMSE / CE", "order 2 RMSE / CE", "Δ RMSE (2 − 1)"], "lllr")
    for name, title in thesis.ORDER_DESIGNS.items():
        order1, order2 = results[f"order:{name}:o1"], results[f"order:{name}:o2"]
        lines.append(f"| {title} | {_rmse_and_effort(order1)} | {_rmse_and_effort(order2)} | "
                     f"{format_delta(order2.pitch_rmse_deg, order1.pitch_rmse_deg)} |")
    lines += ["", "Held-out prediction error of the two kernel sets (from the kernel files' validation record, NMSE "
              "of pitch, 2.5 deg inputs):", ""]
    lines += table_head(["kernels", "random draws", "chirps", "steps", "ramps"], "lrrrr")
    lines += validation_lines()
    lines += _kernel_order_conclusion(results)
    return lines + _configurations_and_figure(
        "Configurations: the designs of `config/scenarios/u12p5_*_best.yaml` and `u12p5_*_thesis.yaml`, with "
        "`kernels` and `order` set to each kernel set and a 1 s solve budget:",
        [(key.split(":", 1)[1], doc) for key, doc in plan.order_docs.items()],
        "fig_beyond_order.png", "order 1 vs order 2 kernels at 12.5 m/s",
        "order 1 (solid) and order 2 (dashed) kernels in the same MPC designs")


def beyond_markdown(results: Results, plan: Plan, limits: Mapping[str, float] | None = None) -> list[str]:
    """The "Beyond the thesis" chapter: best designs, tracking quality, the fair LQR comparison, kernel order
    (``limits``: the four cases' computed physical limits)."""
    return (_best_designs_part(results, plan, limits) + _tracking_part(results, plan)
            + _fair_lqr_part(results, plan, limits) + _kernel_order_part(results, plan))


# --------------------------------------------------------------------------- the document
def _preamble(only: Sequence[str] | None) -> list[str]:
    lines = ["# The thesis, regenerated", "",
             "Every closed-loop case of chapters 4 and 5 of the thesis (\"Model Predictive Control of a Nonlinear "
             "Aeroelastic System Using Volterra Series Representations\", 2016), run again in process, beside the "
             "thesis's own numbers. Generated by `aeroelastic report` (`aeroelastic_control/report/`); do not edit "
             "by hand: `test/test_report.py` regenerates everything above the Timing section and compares it with "
             "this file.", ""]
    if only:
        lines += [f"**Partial report** (`--only {' '.join(only)}`).", ""]
    lines += ["**Conventions of every run** ([metrics.md](../metrics.md)): time step 0.01 s for the plant output "
              "and the controller (flap held over each step); flap limit ±15 deg (the thesis prints none), no rate "
              "limit; regulator = 5 deg initial pitch, reference 0; tracking = from rest, 1 deg reference from "
              "t = 0. Pitch RMSE (Eq. 2.11) over every state sample, t = 0 included; control effort CE (Eq. 2.12) = "
              "RMS of the applied flap; both in degrees (`aeroelastic_sim/metrics.py`). Run lengths as stated per "
              "row (the thesis's chapter-4 tables at 6 m/s are over 6 s, see `volterra_mpc/tables.py`). MPC rows "
              "use the shipped identified kernels (`config/kernels/`), first node held at the applied flap, and a "
              "1 s solve budget (offline; never reached); the exact-model columns use the plant's own Volterra "
              "expansion instead. Δ = ours − thesis of the printed digits; \"reproduces\" = pitch RMSE within "
              f"{REPRODUCE_TOL_DEG} deg and no known gap (the note then says why). The verdict is on pitch RMSE "
              "only: the control effort is more sensitive to what the thesis does not print (its flap limit, its "
              "solver's tolerances) and differs most at fine ΔT_D, where the flap saturates.", ""]
    return lines


def _headline_part(results: Results, plan: Plan, ids: set[str], limits: Mapping[str, float] | None) -> list[str]:
    lines = ["## Headline: the final designs (Tables 5.18-5.22)", ""]
    lines += headline_lines(results, plan)
    lines += ["", "Table 5.21's w 90/10 row (quoted by 5.22) does not reproduce: 0.407 deg is below the physical "
              "limit of that case, 0.529 deg ([metrics.md](../metrics.md)), so it was not measured on this plant "
              "and metric. The DLQR rows differ because of the thesis's LQR metric (see the LQR tables). The "
              "6 m/s open-loop gap is the one noted in [plant.md](../plant.md).", ""]
    if "beyond" in ids:
        lines += ["Our best designs (see Beyond the thesis), pitch RMSE / CE in deg:", ""]
        lines += best_markdown(results, plan, limits)
        lines.append("")
    return lines


def report_markdown(plan: Plan, sections: Sequence[Section], results: Results, *,
                    only: Sequence[str] | None = None, envelopes: Envelopes | None = None,
                    limits: Mapping[str, float] | None = None, wins: WinsResult | None = None,
                    unsteady: StudyResult | None = None, edges: EdgeTable | None = None,
                    peers: PeersResult | None = None) -> str:
    """The compared (deterministic) part of the report (``envelopes``: the flight envelope and ``edges`` its edge
    table, ``limits``: the four cases' computed physical limits, ``wins``: "Where MPC wins", ``unsteady``: "On a
    plant nobody designed on", ``peers``: "Data-driven peers", when selected)."""
    lines = _preamble(only)
    ids = {s.id for s in sections}
    if set(thesis.HEADLINE_TABLES) <= ids:
        lines += _headline_part(results, plan, ids, limits)
    current = None
    for s in sections:
        if s.id == "beyond":
            lines += beyond_markdown(results, plan, limits)
            continue
        if s.id == WINS_ID:
            lines += wins_markdown(wins) if wins is not None else []
            continue
        if s.id == UNSTEADY_ID:
            lines += unsteady_markdown(unsteady) if unsteady is not None else []
            continue
        if s.id == PEERS_ID:
            lines += peers_markdown(peers) if peers is not None else []
            continue
        if s.id == "envelope":
            lines += envelope_markdown(envelopes or {}) + (edge_table_markdown(edges) if edges is not None else [])
            continue
        if s.chapter != current:
            current = s.chapter
            lines += [CHAPTER_HEADINGS[s.chapter], ""]
            if s.chapter == "4":
                lines += ["Configuration tables 4.1-4.8 (and 5.1-5.4 in chapter 5) define the Q and R of the LQR "
                          "result tables; they appear here as each row's configuration.", ""]
        lines += section_markdown(s, results)
    return "\n".join(lines).rstrip() + "\n"


# --------------------------------------------------------------------------- timing (not compared)
def timing_markdown(results: Results, cases: Sequence[Case], total_s: float, jobs: int, figures: bool,
                    envelopes: Envelopes | None = None, unsteady: StudyResult | None = None,
                    peers: PeersResult | None = None) -> list[str]:
    """The wall-clock part of the report, starting with :data:`TIMING_MARKER`."""
    lines = [TIMING_MARKER, "", "## Timing", "",
             f"This run: {len(cases)} cases in {total_s:.1f} s wall-clock with `--jobs {jobs}`"
             f"{'' if figures else ', figures off'} ({os.cpu_count()} CPUs). Solve times are wall-clock per control "
             "step of the controller whose command was applied (LQR: the control law; MPC: the whole solve), ms.", ""]
    lines += table_head(["controller", "cases", "steps", "median", "p99", "max"], "lrrrrr")
    for name, (n_cases, times) in sorted(solve_time_groups(results, cases).items()):
        ms = times * 1e3
        lines.append(f"| {name} | {n_cases} | {times.size} | {np.median(ms):.3f} | "
                     f"{np.percentile(ms, 99):.3f} | {np.max(ms):.3f} |")
    slow = sorted(results.values(), key=lambda r: -r.wall_s)[:5]
    lines += ["", "Slowest cases: " + ", ".join(f"{r.key} {r.wall_s:.1f} s" for r in slow) + ".", ""]
    order_cmp = [(k, results[k]) for k in results if k.startswith("order:")]
    if order_cmp:
        lines += ["Median solve time of the order 1 / order 2 comparison (ms): " + ", ".join(
            f"{k.split(':', 1)[1]} {np.nanmedian(r.solve_times_s) * 1e3:.2f}" for k, r in sorted(order_cmp)
            if r.ok and r.solve_times_s is not None and r.solve_times_s.size) + ".", ""]
    if envelopes:
        lines += envelope_timing_markdown(envelopes)
    if unsteady is not None:
        lines += unsteady_timing_lines(unsteady)
    if peers is not None:
        lines += peers_timing_lines(peers)
    lines += ["![solve-time histogram](fig_solve_times.png)", "",
              "*fig_solve_times.png: solve-time histogram per controller (wall-clock, machine-dependent).*", ""]
    return lines
