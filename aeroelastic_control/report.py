"""The thesis, regenerated: every closed-loop case of chapters 4-5 beside the thesis's own numbers.

:func:`build_report` runs, in process, every thesis result table of
chapters 4 and 5 (LQR Tables 4.9-4.16 and 5.5-5.8 from
:mod:`lqr_baseline.study`, MPC Tables 4.17-4.22 and 5.9-5.23 from
:mod:`volterra_mpc.tables`, the comparison Tables 4.18, 4.21, 5.19 and
5.22 that quote rows of the others), the open-loop references (Figures
2.3-2.6) and our own designs ("Beyond the thesis"), then writes a Markdown
report with the thesis's rows and ours side by side, and PNG figures.

Conventions of every run (SPEC.md §2): dt = 0.01 s, flap limit 15 deg, no
rate limit; pitch RMSE over every state sample (t = 0 included), control
effort = RMS of the applied flap, both in degrees; regulator = 5 deg
initial pitch, tracking = 1 deg reference from rest. Every MPC run here is
an offline study with a 1 s solve budget (the real-time default is 0.8 dt),
so that no number depends on the machine's load: with that budget no solve
of any case is cut short, and the report is identical run to run.

The Markdown is split by :data:`TIMING_MARKER`: everything above it is
deterministic (the regression test ``test/test_report.py`` regenerates it
and requires it to equal the committed ``docs/report/README.md``);
everything below it (wall-clock solve times, run times) is not compared.

Cases run in parallel processes (``jobs``); figures are drawn in the same
pool after the runs. Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from aeroelastic_control.errors import ConfigError

#: Line that separates the compared (deterministic) part of the report from the timing part.
TIMING_MARKER = "<!-- timing: everything below this line is wall-clock and not compared by test/test_report.py -->"

#: Flap saturation of every run, deg (SPEC.md §2 default; the thesis prints none).
FLAP_LIMIT_DEG = 15.0

#: Solve budget of every MPC run in the report, s (offline: never reached, so the numbers do not depend on load).
MPC_TIME_LIMIT_S = 1.0

#: Tolerance on pitch RMSE, deg, within which a thesis row counts as reproduced (issue 5's acceptance).
REPRODUCE_TOL_DEG = 0.03

#: Physical limits (SPEC.md §5): whole-run optimal control on the exact plant, |beta| <= 15 deg, deg.
PHYSICAL_LIMIT_DEG = {"u6_regulator": 0.526, "u6_tracking": 0.135, "u12p5_regulator": 0.529,
                      "u12p5_tracking": 0.117}

#: LQR grid of the fair comparison: pitch-only Bryson (method 2), alpha_max 1 deg, R_pitch (deg) on a
#: 1-2-5 grid (only the ratio R_pitch/alpha_max matters with one weight), plain DLQR and LQI.
FAIR_LQR_R_PITCH_DEG = (1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000)
FAIR_LQR_TRACKING = ("feedforward", "integral")

_LQR_NOTE = ("The thesis's LQR tables do not reproduce under its own stated metric (10 s, every 0.01 s sample, "
             "5 deg initial pitch) with any reading of the units (issue 3): designs that barely move the flap "
             "(CE 0.07-0.26) are printed with pitch RMSE 1.63-1.64, while the open-loop RMSE over 10 s is "
             "0.61-0.63, so those numbers were not computed over the whole 10 s run (they match an RMSE over "
             "roughly the first 1.5 s, loosely), and several rows contradict each other (RMS effort above the "
             "stated peak deflection, effort not monotone in the weights). Ours use the metric of SPEC.md §2; "
             "nothing is fitted to the thesis's numbers. Q and R follow Bryson's rule in degrees "
             "(Q = diag(1/Qmax^2), R = 1/R_pitch^2), the reading most consistent with the trends.")

_OPEN_LOOP_6_NOTE = ("SPEC.md §1: at 6 m/s the thesis's open-loop RMSE is about 3 % below ours on both plants; "
                     "nothing in the thesis explains it (the 12.5 m/s values match), and the model is not tuned "
                     "to it")


def _progress(message: str) -> None:
    print(f"report: {message}", file=sys.stderr, flush=True)


# =========================================================================== cases (what is run)
@dataclass(frozen=True)
class Case:
    """One run of the report.

    Attributes
    ----------
    key:
        Unique name, e.g. ``"mpc:5.9:dTD1:files"``.
    kind:
        ``"mpc_row"`` (a :mod:`volterra_mpc.tables` row), ``"lqr_row"`` (a
        :mod:`lqr_baseline.study` row), ``"doc"`` (a scenario document) or
        ``"lqr_grid"`` (the fair-comparison LQR grid on a scenario document).
    ref:
        ``"table:label"`` for the row kinds, the kernels mode after ``|`` for MPC.
    doc:
        Scenario document for ``doc`` and ``lqr_grid``.
    controller:
        Group of the solve-time histogram, e.g. ``"LQR"``, ``"Volterra MPC, order 2"``.
    cost:
        Expected run time, s (longest cases are started first).
    """

    key: str
    kind: str
    ref: str = ""
    doc: dict[str, Any] | None = field(default=None, compare=False)
    controller: str = ""
    cost: float = 0.1


@dataclass
class CaseResult:
    """Metrics and trajectory of a case (angles in deg, plunge in mm, time in s)."""

    key: str
    ok: bool
    error: str = ""
    pitch_rmse_deg: float = math.nan
    control_effort_deg: float = math.nan
    max_flap_deg: float = math.nan
    tail_p2p_deg: float = math.nan
    """Pitch peak-to-peak over the last 2 s (a sustained oscillation shows here)."""
    tail_mean_error_deg: float = math.nan
    """Mean of pitch minus reference over the last 1 s (a steady offset shows here)."""
    not_ok_steps: int = 0
    t: np.ndarray | None = None
    plunge_mm: np.ndarray | None = None
    pitch_deg: np.ndarray | None = None
    reference_deg: np.ndarray | None = None
    flap_deg: np.ndarray | None = None
    solve_times_s: np.ndarray | None = None
    wall_s: float = 0.0
    chosen: dict[str, Any] | None = None
    """For ``lqr_grid``: the controller options of the grid point with the lowest RMSE."""


def _result_of(key: str, run: Any, wall: float, chosen: dict[str, Any] | None = None) -> CaseResult:
    t = np.asarray(run.t)
    pitch = np.degrees(run.states[:, 1])
    ref = np.degrees(run.reference)
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.01
    last2 = t >= t[-1] - 2.0 + 0.5 * dt
    last1 = t >= t[-1] - 1.0 + 0.5 * dt
    active = [n for n in run.active if n in run.solve_times]
    solve = run.active_solve_times() if active else np.zeros(0)
    return CaseResult(
        key=key, ok=True, pitch_rmse_deg=float(run.pitch_rmse_deg), control_effort_deg=float(run.control_effort_deg),
        max_flap_deg=float(np.degrees(np.max(np.abs(run.flap)))) if len(run.flap) else 0.0,
        tail_p2p_deg=float(np.ptp(pitch[last2])), tail_mean_error_deg=float(np.mean(pitch[last1] - ref[last1])),
        not_ok_steps=int(sum(run.not_ok_steps().values())), t=t, plunge_mm=run.states[:, 0] * 1e3, pitch_deg=pitch,
        reference_deg=ref, flap_deg=np.degrees(run.flap), solve_times_s=np.asarray(solve, dtype=float), wall_s=wall,
        chosen=chosen)


def run_case(case: Case) -> CaseResult:
    """Run one case in this process; failures are returned (with their reason), never raised."""
    from aeroelastic_control.runner import run_in_process
    from aeroelastic_control.scenario import Scenario, package_root

    start = time.perf_counter()
    try:
        if case.kind == "mpc_row":
            from volterra_mpc import tables

            key, kernels = case.ref.split("|")
            run = run_in_process(tables.row(key).scenario(kernels))
        elif case.kind == "lqr_row":
            from lqr_baseline.study import THESIS_TABLES

            table, row = case.ref.split(":")
            thesis_row = THESIS_TABLES[table][int(row) - 1]
            run = run_in_process(Scenario.from_dict(thesis_row.scenario_dict(flap_limit_deg=FLAP_LIMIT_DEG)))
        elif case.kind == "doc":
            run = run_in_process(Scenario.from_dict(case.doc, base_dir=package_root()))
        elif case.kind == "lqr_grid":
            return _run_lqr_grid(case, start)
        else:  # pragma: no cover - programming error
            raise ValueError(f"unknown case kind {case.kind!r}")
    except Exception as exc:  # a case that cannot run is reported with its reason
        return CaseResult(case.key, False, error=f"{type(exc).__name__}: {exc}", wall_s=time.perf_counter() - start)
    return _result_of(case.key, run, time.perf_counter() - start)


def _run_lqr_grid(case: Case, start: float) -> CaseResult:
    """Run every grid point of the fair LQR comparison; keep the lowest pitch RMSE (ties: first in grid order)."""
    from aeroelastic_control.runner import run_in_process
    from aeroelastic_control.scenario import Scenario, package_root

    best: tuple[float, Any, dict[str, Any]] | None = None
    errors = []
    for options in fair_lqr_grid():
        doc = dict(case.doc)
        doc["controllers"] = {"lqr": options}
        try:
            run = run_in_process(Scenario.from_dict(doc, base_dir=package_root()))
        except Exception as exc:
            errors.append(f"{options}: {exc}")
            continue
        rmse = float(run.pitch_rmse_deg)
        if math.isfinite(rmse) and (best is None or rmse < best[0]):
            best = (rmse, run, options)
    if best is None:
        return CaseResult(case.key, False, error="no LQR grid point could run: " + "; ".join(errors[:3]),
                          wall_s=time.perf_counter() - start)
    return _result_of(case.key, best[1], time.perf_counter() - start, chosen=best[2])


def fair_lqr_grid() -> list[dict[str, Any]]:
    """Controller options of the fair LQR grid (discrete LQR at dt, pitch-only Bryson weights)."""
    return [{"type": "lqr", "design": "discrete", "q_method": 2, "qmax": {"pitch_deg": 1.0}, "r_pitch_deg": float(r),
             "tracking": mode}
            for mode in FAIR_LQR_TRACKING for r in FAIR_LQR_R_PITCH_DEG]


# =========================================================================== configuration text
def _g(x: float) -> str:
    return f"{x:g}"


def describe_plant(airspeed: float, nonlinear: bool) -> str:
    """``"U = 6 m/s, nonlinear plant"`` plus the actuator limits."""
    plant = "nonlinear plant (k_α2 = 14.1 N m)" if nonlinear else "linear plant (k_α2 = 0)"
    return f"U = {_g(airspeed)} m/s, {plant}, dt 0.01 s, flap limit ±{_g(FLAP_LIMIT_DEG)} deg, no rate limit"


def describe_run(tracking: bool, duration: float) -> str:
    """The case and the run length the metrics are taken over."""
    if tracking:
        return f"tracking: from rest, 1 deg pitch reference from t = 0, metrics over {_g(duration)} s"
    return f"regulator: 5 deg initial pitch, reference 0, metrics over {_g(duration)} s"


def describe_mpc(opts: dict[str, Any]) -> str:
    """Every option of a ``volterra_mpc`` controller, in words."""
    order = int(opts.get("order", 1))
    kernels = opts["kernels"]
    source = "the plant's exact Volterra expansion" if kernels == "exact" else f"identified kernels `{kernels}`"
    model = "linear model V0 + V1" if order == 1 else "V0 + " + " + ".join(f"V{k}" for k in range(1, order + 1))
    pad = opts.get("pad_to")
    integral = opts.get("integral")
    terminal = opts.get("terminal_cost")
    return (f"Volterra MPC, order {order} ({model}) from {source}; T_H {_g(opts['horizon'])} s, "
            f"T_C {_g(opts['control_horizon'])} s, ΔT_D {_g(opts['node_spacing'])} s, "
            f"w_α {_g(opts.get('w_pitch', 100.0))}, w_β {_g(opts.get('w_flap', 0.0))}, "
            f"first node {opts.get('first_node', 'hold')}, "
            f"{'kernels padded to ' + _g(pad) + ' s' if pad else 'kernels not padded'}, "
            f"{'integral action ' + _g(integral) + ' /s' if integral else 'no integral action'}, "
            f"{'terminal cost ×' + _g(terminal) if terminal else 'no terminal cost'}, "
            f"solve budget {_g(opts.get('time_limit', MPC_TIME_LIMIT_S))} s")


def describe_lqr(opts: dict[str, Any]) -> str:
    """Every option of an ``lqr`` controller, in words."""
    design = opts.get("design", "discrete")
    kind = {"continuous": "continuous-time LQR (CARE)", "discrete": "discrete-time LQR (DARE, ZOH at 0.01 s)",
            "fixed_horizon": "fixed-horizon LQR"}[design]
    q = opts.get("qmax", {})
    if int(opts.get("q_method", 1)) == 1:
        weights = (f"Q method 1 (Bryson on all states): h_max {_g(q['plunge'])} m, ḣ_max {_g(q['plunge_rate'])} m/s, "
                   f"α_max {_g(q['pitch_deg'])} deg, α̇_max {_g(q['pitch_rate_deg_s'])} deg/s")
    else:
        weights = f"Q method 2 (pitch only): α_max {_g(q['pitch_deg'])} deg"
    tracking = opts.get("tracking", "feedforward")
    track = ("LQI (feed-forward plus pitch-error integral, integral weight 100 /(deg s)^2)" if tracking == "integral"
             else "steady-state feed-forward, no integral")
    return f"{kind}; {weights}; R_pitch {_g(opts['r_pitch_deg'])} deg; {track}"


def describe_doc(doc: dict[str, Any]) -> str:
    """Full configuration of a scenario document with one active controller."""
    p = doc["plant"]
    ctrl = doc["controllers"][doc["active"]]
    text = describe_mpc(ctrl) if ctrl["type"] == "volterra_mpc" else describe_lqr(ctrl)
    tracking = abs(float(doc["reference"][0]["pitch_deg"])) > 0
    return f"{describe_plant(p['airspeed'], p['nonlinear'])}; {text}; {describe_run(tracking, doc['duration'])}"


# =========================================================================== report structure
@dataclass
class Row:
    """One row of a report table: the thesis's numbers and the case that gives ours."""

    label: str
    config: str
    thesis_rmse: float | None
    thesis_ce: float | None
    case: str
    exact_case: str | None = None
    note: str = ""
    reproduces_expected: bool = True
    quoted_from: str = ""
    """For comparison tables: the table row this one quotes."""


@dataclass
class Section:
    """A thesis table (or another part of the report) with its rows and figure."""

    id: str
    title: str
    chapter: str
    rows: list[Row]
    note: str = ""
    figure: str | None = None
    figure_title: str = ""
    figure_rows: list[tuple[str, str]] = field(default_factory=list)
    """(legend label, case key) drawn on the figure."""
    counterpart: str = ""
    """The thesis figures this one corresponds to."""
    exact_column: bool = False
    extra_figures: list[tuple[str, str]] = field(default_factory=list)
    """(file, caption) of further figures of the section."""


class Plan:
    """Every case and section of the report, built once; selection by section id."""

    def __init__(self) -> None:
        self.cases: dict[str, Case] = {}
        self.sections: list[Section] = []
        self._build()

    # ------------------------------------------------------------------ helpers
    def add(self, case: Case) -> str:
        self.cases.setdefault(case.key, case)
        return case.key

    def section(self, sid: str) -> Section:
        for s in self.sections:
            if s.id == sid:
                return s
        raise KeyError(sid)

    @property
    def ids(self) -> list[str]:
        return [s.id for s in self.sections]

    def open_loop_doc(self, airspeed: float, nonlinear: bool) -> dict[str, Any]:
        return {"name": f"open_loop_{airspeed:g}_{'nonlinear' if nonlinear else 'linear'}",
                "plant": {"airspeed": airspeed, "nonlinear": nonlinear, "dt": 0.01, "flap_limit_deg": FLAP_LIMIT_DEG,
                          "flap_rate_limit_deg_s": None},
                "initial_state": {"pitch_deg": 5.0}, "duration": 10.0, "reference": [{"t": 0.0, "pitch_deg": 0.0}],
                "controllers": {}, "active": None}

    def open_loop_case(self, airspeed: float, nonlinear: bool) -> str:
        doc = self.open_loop_doc(airspeed, nonlinear)
        return self.add(Case(f"open_loop:{airspeed:g}:{'nonlinear' if nonlinear else 'linear'}", "doc", doc=doc,
                             cost=0.05))

    # ------------------------------------------------------------------ the plan
    def _build(self) -> None:
        from lqr_baseline.study import THESIS_TABLES
        from volterra_mpc import tables

        self._open_loop_section()
        self._kernel_section()
        lqr_captions = {
            "4.9": "continuous-time LQR, Q method 1, linear plant, 6 m/s",
            "4.10": "continuous-time LQR, Q method 2, linear plant, 6 m/s",
            "4.11": "continuous-time LQR, Q method 1, linear plant, 12.5 m/s",
            "4.12": "continuous-time LQR, Q method 2, linear plant, 12.5 m/s",
            "4.13": "discrete-time LQR, Q method 1, linear plant, 6 m/s",
            "4.14": "discrete-time LQR, Q method 2, linear plant, 6 m/s",
            "4.15": "discrete-time LQR, Q method 1, linear plant, 12.5 m/s",
            "4.16": "discrete-time LQR, Q method 2, linear plant, 12.5 m/s",
            "5.5": "discrete-time LQR, Q method 1, nonlinear plant, 6 m/s",
            "5.6": "discrete-time LQR, Q method 2, nonlinear plant, 6 m/s",
            "5.7": "discrete-time LQR, Q method 1, nonlinear plant, 12.5 m/s",
            "5.8": "discrete-time LQR, Q method 2, nonlinear plant, 12.5 m/s",
        }
        lqr_figs = {"4.9": "4.1-4.2", "4.10": "4.3-4.4", "4.11": "4.5-4.6", "4.12": "4.7-4.8", "4.13": "4.9-4.10",
                    "4.14": "4.11-4.12", "4.15": "4.13-4.14", "4.16": "4.15-4.16", "5.5": "5.1-5.2", "5.6": "5.3-5.4",
                    "5.7": "5.5-5.6", "5.8": "5.7-5.8"}
        lqr_sections: dict[str, Section] = {}
        for table, rows_ in THESIS_TABLES.items():
            sec_rows = []
            for r in rows_:
                key = self.add(Case(f"lqr:{table}:{r.row}", "lqr_row", ref=f"{table}:{r.row}", controller="LQR",
                                    cost=0.1))
                sec_rows.append(Row(f"row {r.row}", f"{describe_plant(r.airspeed, r.nonlinear)}; "
                                    f"{describe_lqr(r.controller_options())} (configuration Table {r.config_table}); "
                                    f"{describe_run(False, 10.0)}", r.thesis_rmse_deg, r.thesis_ce_deg, key,
                                    note="LQR metric (table note)", reproduces_expected=False))
            lqr_sections[table] = Section(
                table, f"Table {table}: RMSE and control effort, {lqr_captions[table]}",
                "4" if table.startswith("4") else "5", sec_rows, note=_LQR_NOTE,
                figure=f"fig_table_{table.replace('.', '_')}.png",
                figure_title=f"Table {table}: {lqr_captions[table]}",
                figure_rows=[(r.label, r.case) for r in sec_rows], counterpart=f"Figures {lqr_figs[table]}")

        mpc_captions = {
            "4.17": ("LMPC regulator, linear plant, 6 m/s", "4.22-4.23"),
            "4.19": ("LMPC tracking, linear plant, 6 m/s", "4.26-4.27"),
            "4.20": ("LMPC 'regulator' (numbers of the tracking case), linear plant, 12.5 m/s", "4.28-4.29"),
            "4.22": ("LMPC tracking, titled 12.5 m/s (numbers of 6 m/s tracking), linear plant", "4.32-4.33"),
            "5.9": ("linear MPC regulator, nonlinear plant, 6 m/s, T_H 4 s, T_C 2 s", "5.9-5.10"),
            "5.10": ("linear MPC tracking, nonlinear plant, 6 m/s, T_H 4 s, T_C 2 s", "5.11-5.12"),
            "5.11": ("second- and third-order NMPC regulator, 6 m/s, T_H 2 s, T_C 2 s", "5.13-5.16"),
            "5.12": ("second- and third-order NMPC tracking, 6 m/s, T_H 2 s, T_C 2 s", "5.17-5.20"),
            "5.13": ("NMPC regulator with varying control horizon, 6 m/s", "5.25-5.26"),
            "5.14": ("NMPC tracking with varying control horizon, 6 m/s", "5.27-5.28"),
            "5.15": ("NMPC regulator and tracking with padded and non-padded kernels, 6 m/s", "5.29-5.32"),
            "5.16": ("NMPC regulator with pitch and control weights, 6 m/s", "5.33-5.34"),
            "5.17": ("NMPC tracking with pitch and control weights, 6 m/s", "5.35-5.36"),
            "5.18": ("NMPC final designs, regulator and tracking, 6 m/s", "5.37-5.40"),
            "5.20": ("linear MPC regulator, nonlinear plant, 12.5 m/s", "5.43-5.44"),
            "5.21": ("linear MPC regulator with weights, nonlinear plant, 12.5 m/s", "5.45-5.46"),
            "5.23": ("linear MPC tracking, nonlinear plant, 12.5 m/s", "5.49-5.50"),
        }
        # Tables whose thesis rows include the open-loop response (same plant and airspeed, 10 s regulator).
        open_loop_rows = {"4.17": (6.0, False, 0.606), "4.20": (12.5, False, 4.421), "5.9": (6.0, True, 0.588),
                          "5.20": (12.5, True, 3.272)}
        mpc_sections: dict[str, Section] = {}
        for table, (caption, figs) in mpc_captions.items():
            sec_rows = []
            fig_rows = []
            if table in open_loop_rows:
                U, nl, thesis = open_loop_rows[table]
                key = self.open_loop_case(U, nl)
                note = _OPEN_LOOP_6_NOTE if U == 6.0 else ""
                if table == "4.20":
                    note = "the open-loop regulator response (5 deg initial pitch, 10 s), as in the thesis's table"
                sec_rows.append(Row("open loop", f"{describe_plant(U, nl)}; no controller (flap 0); "
                                    f"{describe_run(False, 10.0)}", thesis, None, key, note=note,
                                    reproduces_expected=U != 6.0))
                if table != "4.20":  # 4.20 is read as tracking: the regulator's open loop does not belong on its plot
                    fig_rows.append(("open loop", key))
            for r in tables.rows([table]):
                files = self.add(Case(f"mpc:{r.key}:files", "mpc_row", ref=f"{r.key}|files",
                                      controller=f"Volterra MPC, order {r.order}", cost=_mpc_cost(r)))
                exact = self.add(Case(f"mpc:{r.key}:exact", "mpc_row", ref=f"{r.key}|exact",
                                      controller=f"Volterra MPC, order {r.order}", cost=_mpc_cost(r)))
                opts = dict(r.options(r.kernel_file()))
                sec_rows.append(Row(r.label, f"{describe_plant(r.airspeed, r.nonlinear)}; {describe_mpc(opts)}; "
                                    f"{describe_run(r.case == tables.TRACKING, r.run_duration)}",
                                    r.thesis_rmse, r.thesis_ce, files, exact_case=exact, note=r.note,
                                    reproduces_expected=r.reproduces))
                fig_rows.append((r.label, files))
            mpc_sections[table] = Section(
                table, f"Table {table}: {caption}", table[0], sec_rows,
                figure=f"fig_table_{table.replace('.', '_')}.png",
                figure_title=f"Table {table}: {caption}", figure_rows=fig_rows, counterpart=f"Figures {figs}",
                exact_column=True)

        def quote(table: str, label: str, new_label: str, sections: dict[str, Section]) -> Row:
            src = next(r for r in sections[table].rows if r.label == label)
            return Row(new_label, src.config, src.thesis_rmse, src.thesis_ce, src.case, exact_case=src.exact_case,
                       note=src.note, reproduces_expected=src.reproduces_expected,
                       quoted_from=f"Table {table} {label}")

        comparisons = {
            "4.18": ("controllers chosen at 6 m/s, linear plant", "4.24-4.25", (6.0, False, None),
                     [("4.17", "dTD0.25", "LMPC", mpc_sections), ("4.13", "row 1", "DLQR (Q method 1)", lqr_sections),
                      ("4.14", "row 4", "DLQR (Q method 2)", lqr_sections)]),
            "4.21": ("controllers chosen at 12.5 m/s, linear plant", "4.30-4.31", (12.5, False, None),
                     [("4.20", "dTD0.25", "LMPC", mpc_sections), ("4.15", "row 3", "DLQR (Q method 1)", lqr_sections),
                      ("4.16", "row 2", "DLQR (Q method 2)", lqr_sections)]),
            "5.19": ("controllers chosen at 6 m/s, nonlinear plant", "5.41-5.42", (6.0, True, 0.588),
                     [("5.18", "regulator", "NMPC", mpc_sections), ("5.5", "row 3", "DLQR (Q method 1)", lqr_sections),
                      ("5.6", "row 5", "DLQR (Q method 2)", lqr_sections)]),
            "5.22": ("controllers chosen at 12.5 m/s, nonlinear plant", "5.47-5.48", (12.5, True, 3.272),
                     [("5.21", "w90_10", "LMPC", mpc_sections), ("5.7", "row 3", "DLQR (Q method 1)", lqr_sections),
                      ("5.8", "row 4", "DLQR (Q method 2)", lqr_sections)]),
        }
        comp_sections: dict[str, Section] = {}
        for table, (caption, figs, (U, nl, thesis_ol), quoted) in comparisons.items():
            ol = self.open_loop_case(U, nl)
            sec_rows = []
            if thesis_ol is not None:
                sec_rows.append(Row("open loop", f"{describe_plant(U, nl)}; no controller (flap 0); "
                                    f"{describe_run(False, 10.0)}", thesis_ol, None, ol,
                                    note=_OPEN_LOOP_6_NOTE if U == 6.0 else "", reproduces_expected=U != 6.0))
            sec_rows += [quote(t, lab, new, secs) for t, lab, new, secs in quoted]
            fig_rows = [("open loop", ol)] + [(r.label, r.case) for r in sec_rows if r.label != "open loop"]
            note = "Rows quote other tables (named in the row); their configurations and notes are those rows'."
            if table in ("4.18", "4.21"):
                note += (" The thesis's LMPC rows of chapter 4 are over 6 s (4.17) or are the tracking case (4.20), "
                         "the DLQR rows regulators over 10 s: the thesis compared unlike runs, and so does this "
                         "table, as printed.")
            comp_sections[table] = Section(
                table, f"Table {table}: comparison of the {caption}", table[0], sec_rows, note=note,
                figure=f"fig_table_{table.replace('.', '_')}.png", figure_title=f"Table {table}: {caption}",
                figure_rows=fig_rows, counterpart=f"Figures {figs}")

        order = ["4.9", "4.10", "4.11", "4.12", "4.13", "4.14", "4.15", "4.16", "4.17", "4.18", "4.19", "4.20",
                 "4.21", "4.22", "5.5", "5.6", "5.7", "5.8", "5.9", "5.10", "5.11", "5.12", "5.13", "5.14", "5.15",
                 "5.16", "5.17", "5.18", "5.19", "5.20", "5.21", "5.22", "5.23"]
        every = {**lqr_sections, **mpc_sections, **comp_sections}
        self.sections += [every[t] for t in order]
        self._beyond_section()

    def _open_loop_section(self) -> None:
        rows = []
        thesis = {(12.5, False): (4.421, "Table 4.20"), (12.5, True): (3.272, "Table 5.20"),
                  (6.0, False): (0.606, "Table 4.17"), (6.0, True): (0.588, "Table 5.9")}
        for U in (6.0, 12.5):
            for nl in (False, True):
                key = self.open_loop_case(U, nl)
                value, where = thesis[(U, nl)]
                rows.append(Row(f"{_g(U)} m/s, {'nonlinear' if nl else 'linear'}",
                                f"{describe_plant(U, nl)}; no controller (flap 0); {describe_run(False, 10.0)}",
                                value, None, key, note=(_OPEN_LOOP_6_NOTE if U == 6.0 else "") +
                                ("; " if U == 6.0 else "") + f"thesis value from {where}",
                                reproduces_expected=U != 6.0))
        self.sections.append(Section(
            "open-loop", "Open-loop responses (SPEC.md §1 reference values)", "2", rows,
            note="At 12.5 m/s the nonlinear plant settles into a limit cycle of about 2 Hz; the linear plant "
                 "diverges (doubling time about 8 s).",
            figure="fig_open_loop.png", figure_title="Open-loop responses, 5 deg initial pitch",
            figure_rows=[(r.label, r.case) for r in rows], counterpart="Figures 2.3-2.6"))

    def _kernel_section(self) -> None:
        self.sections.append(Section(
            "kernels", "Identified Volterra kernels", "3", [],
            note="The shipped kernel sets in `config/kernels/` (identified on the nonlinear plant, see "
                 "`aeroelastic identify`); the thesis's Figure 3.1 shows first- and second-order kernels at 6 m/s "
                 "(Prazenica, 2014). V0 responses are each normalised; V1 in 1/s (pitch) and m/(rad s) (plunge).",
            figure="fig_kernels_u6_order2.png", counterpart="Figure 3.1",
            extra_figures=[("fig_kernels_u12p5_order2.png",
                            "the second-order kernels we identified at 12.5 m/s (the thesis has none there), "
                            "4 s window, no fading memory")]))

    def _beyond_section(self) -> None:
        from aeroelastic_control.scenario import load_document, package_root

        root = package_root()
        self.best_docs: dict[str, dict[str, Any]] = {}
        for name in ("u6_regulator", "u6_tracking", "u12p5_regulator", "u12p5_tracking"):
            doc = load_document(os.path.join(root, "config", "scenarios", f"{name}_best.yaml"))
            doc["controllers"]["mpc"]["time_limit"] = MPC_TIME_LIMIT_S
            self.best_docs[name] = doc
            order = int(doc["controllers"]["mpc"].get("order", 1))
            self.add(Case(f"best:{name}", "doc", doc=doc, controller=f"Volterra MPC, order {order}",
                          cost=1.5 if name == "u12p5_regulator" else 0.8))
            grid_doc = {k: v for k, v in doc.items() if k not in ("controllers", "active", "switches")}
            grid_doc["active"] = "lqr"
            self.add(Case(f"fair_lqr:{name}", "lqr_grid", doc=grid_doc, controller="LQR", cost=2.5))
        # Order 1 vs order 2 kernels at 12.5 m/s, same MPC designs otherwise.
        self.order_docs: dict[str, dict[str, Any]] = {}
        for name in ("u12p5_regulator_best", "u12p5_tracking_best", "u12p5_regulator_thesis", "u12p5_tracking_thesis"):
            base = load_document(os.path.join(root, "config", "scenarios", f"{name}.yaml"))
            for order in (1, 2):
                doc = {**base, "controllers": {"mpc": dict(base["controllers"]["mpc"])}}
                doc["controllers"]["mpc"].update(kernels=f"config/kernels/u12p5_order{order}.npz", order=order,
                                                 time_limit=MPC_TIME_LIMIT_S)
                key = f"order:{name}:o{order}"
                self.order_docs[key] = doc
                cost = 16.0 if (order == 2 and name == "u12p5_regulator_best") else (1.0 if order == 2 else 0.3)
                self.add(Case(key, "doc", doc=doc, controller=f"Volterra MPC, order {order}", cost=cost))
        self.sections.append(Section("beyond", "Beyond the thesis", "beyond", []))

    # ------------------------------------------------------------------ selection
    def select(self, only: Sequence[str] | None) -> list[Section]:
        """The sections named in ``only`` (all when None or empty), in report order."""
        if not only:
            return list(self.sections)
        unknown = [t for t in only if t not in self.ids]
        if unknown:
            raise ConfigError(f"--only: unknown table {', '.join(repr(u) for u in unknown)} "
                              f"(known: {', '.join(self.ids)})")
        wanted = set(only)
        return [s for s in self.sections if s.id in wanted]

    def cases_for(self, sections: Sequence[Section]) -> list[Case]:
        keys: list[str] = []
        for s in sections:
            if s.id == "beyond":
                keys += [k for k in self.cases if k.startswith(("best:", "fair_lqr:", "order:"))]
                # The thesis's final designs and chosen DLQRs are compared with ours there.
                keys += [_THESIS_FINAL[n][0] for n in _THESIS_FINAL]
                keys += [k for k in self.cases if k.startswith("lqr:5.5:3") or k.startswith("lqr:5.6:5")
                         or k.startswith("lqr:5.7:3") or k.startswith("lqr:5.8:4")]
            for r in s.rows:
                keys.append(r.case)
                if r.exact_case:
                    keys.append(r.exact_case)
            keys += [k for _, k in s.figure_rows]
        seen: dict[str, None] = {}
        for k in keys:
            seen.setdefault(k, None)
        return [self.cases[k] for k in seen]


#: Per best-design case: the thesis's final design at that case (our run of it) and its label.
_THESIS_FINAL = {
    "u6_regulator": ("mpc:5.18:regulator:files", "Table 5.18 regulator"),
    "u6_tracking": ("mpc:5.18:tracking:files", "Table 5.18 tracking"),
    "u12p5_regulator": ("mpc:5.21:w90_10:files", "Table 5.21 w 90/10 (5.22's LMPC)"),
    "u12p5_tracking": ("mpc:5.23:dTD0.1:files", "Table 5.23 dT_D 0.1"),
}
_THESIS_FINAL_VALUES = {"u6_regulator": (0.552, 1.025), "u6_tracking": (0.235, 6.622),
                        "u12p5_regulator": (0.407, 1.429), "u12p5_tracking": (0.170, 2.322)}
_CASE_TITLES = {"u6_regulator": "6 m/s regulator", "u6_tracking": "6 m/s tracking",
                "u12p5_regulator": "12.5 m/s regulator", "u12p5_tracking": "12.5 m/s tracking"}


def _mpc_cost(r: Any) -> float:
    """Rough run time of a thesis MPC row, s (finer node spacing, longer runs cost more)."""
    return 0.05 + 0.02 * r.run_duration / max(r.node_spacing, 0.05) * (1.0 if r.order == 1 else 0.5)


# =========================================================================== execution
def run_cases(cases: Sequence[Case], jobs: int = 1,
              progress: Callable[[str], None] | None = _progress) -> dict[str, CaseResult]:
    """Run cases (longest first), in ``jobs`` processes when ``jobs > 1``; results by key."""
    order = sorted(cases, key=lambda c: -c.cost)
    results: dict[str, CaseResult] = {}
    n = len(order)

    def done(res: CaseResult) -> None:
        results[res.key] = res
        if progress is not None:
            status = "" if res.ok else f"  FAILED: {res.error}"
            progress(f"[{len(results):3d}/{n}] {res.key} ({res.wall_s:.1f} s){status}")

    if jobs <= 1:
        for c in order:
            done(run_case(c))
        return results
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = [pool.submit(run_case, c) for c in order]
        for f in as_completed(futures):
            done(f.result())
    return results


# =========================================================================== Markdown
def _f(x: float | None, digits: int = 3) -> str:
    if x is None or not math.isfinite(x):
        return "N/A"
    text = f"{x:.{digits}f}"
    # No "-0.000": a value that rounds to zero prints as zero.
    return text[1:] if text.startswith("-") and float(text) == 0.0 else text


def _d(ours: float | None, theirs: float | None) -> str:
    if ours is None or theirs is None or not (math.isfinite(ours) and math.isfinite(theirs)):
        return "—"
    d = round(ours, 3) - round(theirs, 3)  # difference of the printed digits
    text = f"{d:+.3f}"
    return "+0.000" if float(text) == 0.0 else text


def _ce(res: CaseResult) -> float | None:
    # Open loop applies no flap: the thesis prints N/A, so do we.
    return None if res.ok and res.flap_deg is not None and not np.any(res.flap_deg) else res.control_effort_deg


def _verdict(row: Row, res: CaseResult) -> str:
    if not res.ok:
        return "not computed"
    if row.thesis_rmse is None:
        return "—"
    close = abs(round(res.pitch_rmse_deg, 3) - row.thesis_rmse) <= REPRODUCE_TOL_DEG + 1e-9
    # A row with a known, explained gap (the note says why) is not called reproduced even when it is close.
    return "yes" if close and row.reproduces_expected else "no"


def _table_markdown(section: Section, results: dict[str, CaseResult]) -> list[str]:
    head = "| row | thesis RMSE | ours | Δ | thesis CE | ours | Δ |"
    sep = "|---|---:|---:|---:|---:|---:|---:|"
    if section.exact_column:
        head += " exact-model RMSE | exact-model CE |"
        sep += "---:|---:|"
    head += " reproduces | note |"
    sep += "---|---|"
    lines = [head, sep]
    for row in section.rows:
        res = results[row.case]
        label = row.label + (f" ({row.quoted_from})" if row.quoted_from else "")
        note = row.note
        verdict = _verdict(row, res)
        if not res.ok:
            note = f"cannot be computed: {res.error}" + (f"; {note}" if note else "")
            cells = [label, _f(row.thesis_rmse), "—", "—", _f(row.thesis_ce), "—", "—"]
        else:
            ce = _ce(res)
            cells = [label, _f(row.thesis_rmse), _f(res.pitch_rmse_deg), _d(res.pitch_rmse_deg, row.thesis_rmse),
                     _f(row.thesis_ce), _f(ce), _d(ce, row.thesis_ce)]
            if verdict == "no" and not note:
                note = f"differs by more than {REPRODUCE_TOL_DEG} deg; no explanation found"
            if res.not_ok_steps:
                note += f"{'; ' if note else ''}{res.not_ok_steps} solver steps not ok"
        if section.exact_column:
            ex = results.get(row.exact_case) if row.exact_case else None
            cells += [_f(ex.pitch_rmse_deg) if ex and ex.ok else "—", _f(_ce(ex)) if ex and ex.ok else "—"]
        cells += [verdict, note]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _section_markdown(section: Section, results: dict[str, CaseResult]) -> list[str]:
    lines = [f"### {section.title}", ""]
    if section.note:
        lines += [section.note, ""]
    if section.rows:
        lines += _table_markdown(section, results)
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


def _headline(results: dict[str, CaseResult], plan: Plan) -> list[str]:
    lines = ["| table | row | thesis RMSE | ours | Δ | thesis CE | ours | Δ | reproduces |",
             "|---|---|---:|---:|---:|---:|---:|---:|---|"]
    for table in ("5.18", "5.19", "5.20", "5.21", "5.22"):
        for row in plan.section(table).rows:
            res = results[row.case]
            ce = _ce(res) if res.ok else None
            lines.append(f"| {table} | {row.label} | {_f(row.thesis_rmse)} | {_f(res.pitch_rmse_deg)} | "
                         f"{_d(res.pitch_rmse_deg, row.thesis_rmse)} | {_f(row.thesis_ce)} | {_f(ce)} | "
                         f"{_d(ce, row.thesis_ce)} | {_verdict(row, res)} |")
    return lines


def headline_markdown(results: dict[str, CaseResult], plan: Plan | None = None) -> str:
    """The headline table (Tables 5.18-5.22, thesis vs ours) as Markdown."""
    return "\n".join(_headline(results, plan or Plan()))


def best_markdown(results: dict[str, CaseResult], plan: Plan) -> list[str]:
    """Our best MPC beside the thesis's final design, the best LQR and the physical limit."""
    lines = ["| case | thesis final design | thesis RMSE / CE | ours of it | our best MPC | best LQR (grid) | "
             "physical limit |",
             "|---|---|---|---|---|---|---:|"]
    for name, title in _CASE_TITLES.items():
        tkey, tlabel = _THESIS_FINAL[name]
        tr, tc = _THESIS_FINAL_VALUES[name]
        th = results[tkey]
        best = results[f"best:{name}"]
        lqr = results[f"fair_lqr:{name}"]
        lines.append(f"| {title} | {tlabel} | {_f(tr)} / {_f(tc)} | {_f(th.pitch_rmse_deg)} / "
                     f"{_f(th.control_effort_deg)} | {_f(best.pitch_rmse_deg)} / {_f(best.control_effort_deg)} | "
                     f"{_f(lqr.pitch_rmse_deg)} / {_f(lqr.control_effort_deg)} | {_f(PHYSICAL_LIMIT_DEG[name])} |")
    return lines


def _beyond_markdown(results: dict[str, CaseResult], plan: Plan) -> list[str]:
    L: list[str] = ["## Beyond the thesis", ""]
    L += ["Our own designs on the same four cases (nonlinear plant, same metric, same ±15 deg flap limit, no rate "
          "limit), beside the thesis's final designs (our run of them, identified kernels) and the physical limit of "
          "SPEC.md §5 (whole-run optimal control on the exact plant with the RMSE itself as cost: nothing can do "
          "better). Values are pitch RMSE / control effort, deg.", ""]
    L += best_markdown(results, plan)
    L += ["", "### Tracking without sustained oscillation, offset-free tracking", "",
          "Peak-to-peak pitch over the last 2 s shows a sustained oscillation (the thesis's linear MPC oscillated "
          "±0.2 deg about 1 deg at 12.5 m/s, §4.4.2 and §5.4.2); the mean error over the last 1 s shows a steady "
          "offset (a penalty on the flap itself, w_β > 0, causes one: SPEC.md §5).", "",
          "| case | design | RMSE | CE | pitch peak-to-peak, last 2 s | mean error, last 1 s | max flap |",
          "|---|---|---:|---:|---:|---:|---:|"]
    for name in ("u6_tracking", "u12p5_tracking"):
        for label, key in ((f"thesis ({_THESIS_FINAL[name][1]})", _THESIS_FINAL[name][0]),
                           ("our best MPC", f"best:{name}"), ("best LQR (grid)", f"fair_lqr:{name}")):
            r = results[key]
            L.append(f"| {_CASE_TITLES[name]} | {label} | {_f(r.pitch_rmse_deg)} | {_f(r.control_effort_deg)} | "
                     f"{_f(r.tail_p2p_deg, 4)} | {_f(r.tail_mean_error_deg, 4)} | {_f(r.max_flap_deg)} |")
    L += ["", "Configurations (`config/scenarios/*_best.yaml`, run here with a 1 s solve budget instead of the "
          "real-time 0.8 dt so that the numbers do not depend on load):", ""]
    for name, doc in plan.best_docs.items():
        L.append(f"- **our best MPC, {_CASE_TITLES[name]}**: {describe_doc(doc)}")
    L += ["", "![our best designs](fig_beyond_best.png)", "",
          "*fig_beyond_best.png: the thesis's final design, our best MPC and the best LQR on each case.*", ""]

    L += ["### The fair LQR comparison", "",
          "The thesis concluded that MPC beats LQR, but its LQR numbers were not computed with the metric of its "
          "MPC numbers (see the LQR tables' note) and its LQR designs were tuned by eye. Here the LQR is tuned as "
          "our MPC was, on the same case, metric and flap limit: discrete-time LQR (DARE, ZOH at 0.01 s), pitch-only "
          "Bryson weights (α_max 1 deg; with one weight only R_pitch/α_max matters), R_pitch on the grid "
          f"{', '.join(_g(r) for r in FAIR_LQR_R_PITCH_DEG)} deg, each with plain feed-forward and with LQI; "
          "the grid point with the lowest pitch RMSE is kept.", "",
          "| case | best LQR on the grid | RMSE | CE | our best MPC RMSE | CE | MPC − LQR RMSE | thesis's chosen DLQR, "
          "ours (thesis) |",
          "|---|---|---:|---:|---:|---:|---:|---|"]
    chosen_dlqr = {"u6_regulator": ("lqr:5.5:3", 1.722), "u12p5_regulator": ("lqr:5.7:3", 1.836)}
    for name, title in _CASE_TITLES.items():
        lq = results[f"fair_lqr:{name}"]
        mp = results[f"best:{name}"]
        c = lq.chosen or {}
        design = (f"R_pitch {_g(c.get('r_pitch_deg', math.nan))} deg, "
                  f"{'LQI' if c.get('tracking') == 'integral' else 'feed-forward'}") if c else "—"
        if name in chosen_dlqr:
            k, thesis = chosen_dlqr[name]
            dl = f"{_f(results[k].pitch_rmse_deg)} ({_f(thesis)}), Table {k.split(':')[1]} row {k.split(':')[2]}"
        else:
            dl = "— (the thesis ran no LQR tracking case)"
        L.append(f"| {title} | {design} | {_f(lq.pitch_rmse_deg)} | {_f(lq.control_effort_deg)} | "
                 f"{_f(mp.pitch_rmse_deg)} | {_f(mp.control_effort_deg)} | "
                 f"{_d(mp.pitch_rmse_deg, lq.pitch_rmse_deg)} | {dl} |")
    wins = sum(1 for n in _CASE_TITLES if round(results[f"best:{n}"].pitch_rmse_deg, 3)
               < round(results[f"fair_lqr:{n}"].pitch_rmse_deg, 3))
    gap_mpc = max(results[f"best:{n}"].pitch_rmse_deg - PHYSICAL_LIMIT_DEG[n] for n in _CASE_TITLES)
    gap_lqr = max(results[f"fair_lqr:{n}"].pitch_rmse_deg - PHYSICAL_LIMIT_DEG[n] for n in _CASE_TITLES)
    L += ["", f"Under one metric, our best MPC has the lower pitch RMSE on {wins} of the 4 cases. Over the four "
          f"cases our best MPC is at most {gap_mpc:.3f} deg above the physical limit and the best LQR at most "
          f"{gap_lqr:.3f} deg above it."]
    if wins <= 2:
        L += ["A well-tuned LQR is as good a pitch controller as the Volterra MPC on this plant and metric. "
              "The thesis's MPC-over-LQR margins (Tables 4.18, 4.21, 5.19, 5.22) come from its LQR metric and "
              "by-eye LQR tuning, not from the controllers. What the MPC adds is constraint handling inside the "
              "optimisation (the flap limit is planned for, not clipped afterwards) and a model that can be "
              "identified from data instead of derived."]
    L.append("")

    L += ["### Higher-order kernels at 12.5 m/s", "",
          "The thesis identified only first-order kernels at 12.5 m/s (§5.4). We identified a second-order set "
          "(`config/kernels/u12p5_order2.npz`, 4 s window, training amplitude 3 deg) and ran the same MPC designs "
          "with order 1 and order 2 kernels, nothing else changed.", "",
          "| design | order 1 RMSE / CE | order 2 RMSE / CE | Δ RMSE (2 − 1) |",
          "|---|---|---|---:|"]
    names = {"u12p5_regulator_best": "our best regulator", "u12p5_tracking_best": "our best tracking",
             "u12p5_regulator_thesis": "thesis regulator (5.21 w 90/10)",
             "u12p5_tracking_thesis": "thesis tracking (5.23 dT_D 0.1)"}
    for name, title in names.items():
        o1, o2 = results[f"order:{name}:o1"], results[f"order:{name}:o2"]
        L.append(f"| {title} | {_f(o1.pitch_rmse_deg)} / {_f(o1.control_effort_deg)} | {_f(o2.pitch_rmse_deg)} / "
                 f"{_f(o2.control_effort_deg)} | {_d(o2.pitch_rmse_deg, o1.pitch_rmse_deg)} |")
    L += ["", "Held-out prediction error of the two kernel sets (from the kernel files' validation record, NMSE of "
          "pitch, 2.5 deg inputs):", "", "| kernels | random draws | chirps | steps | ramps |",
          "|---|---:|---:|---:|---:|"]
    L += _validation_rows()
    deltas = [results[f"order:{n}:o2"].pitch_rmse_deg - results[f"order:{n}:o1"].pitch_rmse_deg for n in names]
    best_gain = -min(deltas)
    if best_gain < 0.005:
        L += ["", f"What they gain: the second-order kernels predict held-out responses more accurately, but in "
              f"closed loop they gain nothing (the most favourable change in pitch RMSE is "
              f"{_d(min(deltas), 0.0)} deg; with the "
              f"thesis's designs, which re-plan only every T_C = 2 s, order 2 is worse). Likely reasons: feedback "
              f"re-solved every step already corrects the first-order model's error, our designs sit within "
              f"0.02 deg of the physical limit, and the Volterra series converges poorly at 12.5 m/s (SPEC.md §5), "
              f"so the second-order term, fitted at 3 deg, extrapolates badly from the regulator's 5 deg start. "
              f"They also cost solve time (see Timing). At 12.5 m/s the first-order model is the one to use.", ""]
    else:
        L += ["", f"What they gain: up to {best_gain:.3f} deg of pitch RMSE in closed loop, at the cost of solve time "
              f"(see Timing).", ""]
    L += ["Configurations: the designs of `config/scenarios/u12p5_*_best.yaml` and `u12p5_*_thesis.yaml`, with "
          "`kernels` and `order` set to each kernel set and a 1 s solve budget:", ""]
    for key, doc in plan.order_docs.items():
        L.append(f"- **{key.split(':', 1)[1]}**: {describe_doc(doc)}")
    L += ["", "![order 1 vs order 2 kernels at 12.5 m/s](fig_beyond_order.png)", "",
          "*fig_beyond_order.png: order 1 (solid) and order 2 (dashed) kernels in the same MPC designs.*", ""]
    return L


def _validation_rows() -> list[str]:
    from aeroelastic_control.scenario import package_root
    from volterra_mpc.kernels import KernelSet

    out = []
    for order in (1, 2):
        path = os.path.join(package_root(), "config", "kernels", f"u12p5_order{order}.npz")
        try:
            held = KernelSet.load(path).metadata().get("validation", {}).get("held_out", {})
        except Exception as exc:  # the report still says which file is missing
            out.append(f"| u12p5_order{order} | cannot read: {exc} | | | |")
            continue
        cells = [f"{held[k]['nmse']:.2e}" if k in held else "—" for k in ("draws", "chirp", "step", "ramp")]
        out.append(f"| u12p5_order{order} | " + " | ".join(cells) + " |")
    return out


def _timing_markdown(results: dict[str, CaseResult], cases: Sequence[Case], total_s: float, jobs: int,
                     figures: bool) -> list[str]:
    L = [TIMING_MARKER, "", "## Timing", "",
         f"This run: {len(cases)} cases in {total_s:.1f} s wall-clock with `--jobs {jobs}`"
         f"{'' if figures else ', figures off'} ({os.cpu_count()} CPUs). Solve times are wall-clock per control "
         "step of the controller whose command was applied (LQR: the control law; MPC: the whole solve), ms.", "",
         "| controller | cases | steps | median | p99 | max |", "|---|---:|---:|---:|---:|---:|"]
    for name, (n_cases, times) in sorted(_solve_groups(results, cases).items()):
        ms = times * 1e3
        L.append(f"| {name} | {n_cases} | {times.size} | {np.median(ms):.3f} | "
                 f"{np.percentile(ms, 99):.3f} | {np.max(ms):.3f} |")
    slow = sorted(results.values(), key=lambda r: -r.wall_s)[:5]
    L += ["", "Slowest cases: " + ", ".join(f"{r.key} {r.wall_s:.1f} s" for r in slow) + ".", ""]
    order_cmp = [(k, results[k]) for k in results if k.startswith("order:")]
    if order_cmp:
        L += ["Median solve time of the order 1 / order 2 comparison (ms): " + ", ".join(
            f"{k.split(':', 1)[1]} {np.nanmedian(r.solve_times_s) * 1e3:.2f}" for k, r in sorted(order_cmp)
            if r.ok and r.solve_times_s is not None and r.solve_times_s.size) + ".", ""]
    L += ["![solve-time histogram](fig_solve_times.png)", "",
          "*fig_solve_times.png: solve-time histogram per controller (wall-clock, machine-dependent).*", ""]
    return L


def _solve_groups(results: dict[str, CaseResult], cases: Sequence[Case]) -> dict[str, tuple[int, np.ndarray]]:
    """Per histogram group: the number of cases and every finite solve time of them, s."""
    groups: dict[str, list[np.ndarray]] = {}
    for c in cases:
        r = results.get(c.key)
        if c.controller and r is not None and r.ok and r.solve_times_s is not None:
            t = r.solve_times_s[np.isfinite(r.solve_times_s)]
            if t.size:
                groups.setdefault(c.controller, []).append(t)
    return {name: (len(arrays), np.concatenate(arrays)) for name, arrays in groups.items()}


def report_markdown(plan: Plan, sections: Sequence[Section], results: dict[str, CaseResult], *,
                    only: Sequence[str] | None = None) -> str:
    """The compared (deterministic) part of the report."""
    L = ["# The thesis, regenerated", "",
         "Every closed-loop case of chapters 4 and 5 of the thesis (\"Model Predictive Control of a Nonlinear "
         "Aeroelastic System Using Volterra Series Representations\", 2016), run again in process, beside the "
         "thesis's own numbers. Generated by `aeroelastic report` (`aeroelastic_control/report.py`); do not edit "
         "by hand: `test/test_report.py` regenerates everything above the Timing section and compares it with "
         "this file.", ""]
    if only:
        L += [f"**Partial report** (`--only {' '.join(only)}`).", ""]
    L += ["**Conventions of every run** (SPEC.md §2): time step 0.01 s for the plant output and the controller "
          "(flap held over each step); flap limit ±15 deg (the thesis prints none), no rate limit; regulator = "
          "5 deg initial pitch, reference 0; tracking = from rest, 1 deg reference from t = 0. Pitch RMSE "
          "(Eq. 2.11) over every state sample, t = 0 included; control effort CE (Eq. 2.12) = RMS of the applied "
          "flap; both in degrees (`aeroelastic_sim/metrics.py`). Run lengths as stated per row (the thesis's "
          "chapter-4 tables at 6 m/s are over 6 s, see `volterra_mpc/tables.py`). MPC rows use the shipped "
          "identified kernels (`config/kernels/`), first node held at the applied flap, and a 1 s solve budget "
          "(offline; never reached); the exact-model columns use the plant's own Volterra expansion instead. "
          "Δ = ours − thesis of the printed digits; \"reproduces\" = pitch RMSE within "
          f"{REPRODUCE_TOL_DEG} deg and no known gap (the note then says why). The verdict is on pitch RMSE "
          "only: the control effort is more sensitive to what the thesis does not print (its flap limit, its "
          "solver's tolerances) and differs most at fine ΔT_D, where the flap saturates.", ""]
    ids = {s.id for s in sections}
    if {"5.18", "5.19", "5.20", "5.21", "5.22"} <= ids:
        L += ["## Headline: the final designs (Tables 5.18-5.22)", ""]
        L += _headline(results, plan)
        L += ["", "Table 5.21's w 90/10 row (quoted by 5.22) does not reproduce: 0.407 deg is below the physical "
              "limit of that case, 0.529 deg (SPEC.md §5), so it was not measured on this plant and metric. The "
              "DLQR rows differ because of the thesis's LQR metric (see the LQR tables). The 6 m/s open-loop gap "
              "is SPEC.md §1's.", ""]
        if "beyond" in ids:
            L += ["Our best designs (see Beyond the thesis), pitch RMSE / CE in deg:", ""]
            L += best_markdown(results, plan)
            L.append("")
    chapters = {"2": "## Chapter 2: open-loop references", "3": "## Chapter 3: identified kernels",
                "4": "## Chapter 4: linear plant", "5": "## Chapter 5: nonlinear plant"}
    current = None
    for s in sections:
        if s.id == "beyond":
            L += _beyond_markdown(results, plan)
            continue
        if s.chapter != current:
            current = s.chapter
            L += [chapters[s.chapter], ""]
            if s.chapter == "4":
                L += ["Configuration tables 4.1-4.8 (and 5.1-5.4 in chapter 5) define the Q and R of the LQR "
                      "result tables; they appear here as each row's configuration.", ""]
        L += _section_markdown(s, results)
    return "\n".join(L).rstrip() + "\n"


# =========================================================================== figures
@dataclass
class FigureJob:
    """Everything one figure needs, picklable so the pool can draw it."""

    path: str
    kind: str
    title: str = ""
    lines: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)


def _traj(res: CaseResult) -> dict[str, Any]:
    if not res.ok:
        return {}
    return {"t": res.t, "pitch": res.pitch_deg, "ref": res.reference_deg, "flap": res.flap_deg, "plunge": res.plunge_mm,
            "rmse": res.pitch_rmse_deg}


def draw_figure(job: FigureJob) -> str:
    """Draw one PNG (matplotlib Agg); returns its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if job.kind == "kernels":
        from volterra_mpc.cli import cmd_kernels_plot

        import contextlib
        import io

        with contextlib.redirect_stderr(io.StringIO()):
            cmd_kernels_plot(argparse.Namespace(kernels=job.extra["kernels"], out=job.path))
        return job.path
    if job.kind == "histogram":
        groups = job.extra["groups"]
        fig, ax = plt.subplots(figsize=(8, 4.5))
        all_ms = np.concatenate([g for g in groups.values()]) * 1e3 if groups else np.array([1.0])
        lo, hi = max(float(np.min(all_ms)), 1e-3), max(float(np.max(all_ms)), 1e-2)
        bins = np.logspace(math.log10(lo), math.log10(hi) + 1e-9, 60)
        for name, times in sorted(groups.items()):
            ax.hist(times * 1e3, bins=bins, histtype="step", linewidth=1.5,
                    label=f"{name} (median {np.median(times) * 1e3:.3g} ms, "
                          f"p99 {np.percentile(times, 99) * 1e3:.3g} ms)")
        ax.axvline(8.0, color="k", linestyle=":", linewidth=1, label="real-time budget 0.8 dt = 8 ms")
        ax.set_xscale("log")
        ax.set_yscale("log")
        # Steps that only play the stored plan (T_C > dt) cost microseconds: the left peak.
        ax.set_xlabel("controller time per control step (ms, wall-clock; left peak: steps between re-solves)")
        ax.set_ylabel("steps")
        ax.set_title(job.title, fontsize=10)
        ax.legend(fontsize=8)
        ax.grid(True, alpha=0.3)
        fig.tight_layout()
        fig.savefig(job.path, dpi=100)
        plt.close(fig)
        return job.path
    if job.kind == "open_loop":
        fig, axes = plt.subplots(2, 2, sharex=True, figsize=(11, 6.5))
        for col, U in enumerate(("6", "12.5")):
            for label, tr in job.lines:
                if not tr or not label.startswith(U + " "):
                    continue
                axes[0][col].plot(tr["t"], tr["plunge"], label=label)
                axes[1][col].plot(tr["t"], tr["pitch"], label=f"{label} (RMSE {tr['rmse']:.3f})")
            axes[0][col].set_title(f"U = {U} m/s: plunge (Figure {'2.3' if U == '6' else '2.5'})", fontsize=9)
            axes[1][col].set_title(f"U = {U} m/s: pitch (Figure {'2.4' if U == '6' else '2.6'})", fontsize=9)
            axes[0][col].set_ylabel("plunge (mm)")
            axes[1][col].set_ylabel("pitch (deg)")
            axes[1][col].set_xlabel("time (s)")
            for ax in (axes[0][col], axes[1][col]):
                ax.grid(True, alpha=0.3)
                ax.legend(fontsize=7, loc="upper right")
        fig.suptitle(job.title, fontsize=10)
        fig.tight_layout()
        fig.savefig(job.path, dpi=100)
        plt.close(fig)
        return job.path
    # Pitch above, flap below, one line per case.
    n = len(job.lines)
    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(10, 6.5))
    cmap = plt.get_cmap("tab10" if n <= 10 else "tab20")
    ref_drawn = False
    for i, (label, tr) in enumerate(job.lines):
        if not tr:
            continue
        style = job.extra.get("styles", {}).get(label, {})
        colour = style.get("color", "0.55" if label == "open loop" else cmap(i % cmap.N))
        ls = style.get("linestyle", ":" if label == "open loop" else "-")
        ax1.plot(tr["t"], tr["pitch"], color=colour, linestyle=ls, linewidth=1.3,
                 label=f"{label} (RMSE {tr['rmse']:.3f})")
        if label != "open loop" and len(tr["flap"]):
            ax2.step(tr["t"], np.append(tr["flap"], tr["flap"][-1]), where="post", color=colour, linestyle=ls,
                     linewidth=1.1, label=label)
        if not ref_drawn and np.any(tr["ref"]):
            ax1.plot(tr["t"], tr["ref"], color="k", linestyle="--", linewidth=0.9, label="reference")
            ref_drawn = True
    ax1.set_ylabel("pitch (deg)")
    ax2.set_ylabel("flap (deg)")
    ax2.set_xlabel("time (s)")
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
    ax1.legend(fontsize=7, loc="upper right", ncol=2 if n > 5 else 1)
    if ax2.lines:
        ax2.legend(fontsize=7, loc="upper right", ncol=2 if n > 5 else 1)
    fig.suptitle(job.title, fontsize=10)
    fig.tight_layout()
    fig.savefig(job.path, dpi=100)
    plt.close(fig)
    return job.path


def figure_jobs(plan: Plan, sections: Sequence[Section], results: dict[str, CaseResult], cases: Sequence[Case],
                out_dir: str) -> list[FigureJob]:
    """The figures of the selected sections, plus the solve-time histogram."""
    from aeroelastic_control.scenario import package_root

    jobs: list[FigureJob] = []
    for s in sections:
        if s.id == "kernels":
            for name in ("u6_order2", "u12p5_order2"):
                jobs.append(FigureJob(os.path.join(out_dir, f"fig_kernels_{name}.png"), "kernels",
                                      extra={"kernels": os.path.join(package_root(), "config", "kernels",
                                                                     f"{name}.npz")}))
            continue
        if s.id == "beyond":
            lines = []
            for name, title in _CASE_TITLES.items():
                lines.append((f"{title}: thesis final", _traj(results[_THESIS_FINAL[name][0]])))
                lines.append((f"{title}: our best MPC", _traj(results[f"best:{name}"])))
                lines.append((f"{title}: best LQR", _traj(results[f"fair_lqr:{name}"])))
            jobs.append(FigureJob(os.path.join(out_dir, "fig_beyond_best.png"), "grid",
                                  "Thesis final design, our best MPC and the best LQR (nonlinear plant)",
                                  lines=lines, extra={"cases": list(_CASE_TITLES.values())}))
            ordl = []
            styles = {}
            names = ("u12p5_regulator_best", "u12p5_tracking_best", "u12p5_regulator_thesis", "u12p5_tracking_thesis")
            for i, name in enumerate(names):
                for order in (1, 2):
                    label = f"{name.replace('u12p5_', '')} order {order}"
                    ordl.append((label, _traj(results[f"order:{name}:o{order}"])))
                    styles[label] = {"color": f"C{i}", "linestyle": "-" if order == 1 else "--"}
            jobs.append(FigureJob(os.path.join(out_dir, "fig_beyond_order.png"), "lines",
                                  "12.5 m/s: order 1 vs order 2 kernels in the same MPC designs", lines=ordl,
                                  extra={"styles": styles}))
            continue
        if not s.figure:
            continue
        lines = [(label, _traj(results[key])) for label, key in s.figure_rows]
        kind = "open_loop" if s.id == "open-loop" else "lines"
        styles = {}
        if s.id in ("5.11", "5.12"):
            # Second order solid, third order dashed, one colour per node spacing (Figures 5.13-5.20).
            for label, _ in s.figure_rows:
                o, d = label.split("_")
                spacing = ["dTD1", "dTD0.5", "dTD0.25", "dTD0.1"].index(d)
                styles[label] = {"color": f"C{spacing}", "linestyle": "-" if o == "o2" else "--"}
        jobs.append(FigureJob(os.path.join(out_dir, s.figure), kind, s.figure_title, lines=lines,
                              extra={"styles": styles}))
    groups = {name: t for name, (_, t) in _solve_groups(results, cases).items()}
    jobs.append(FigureJob(os.path.join(out_dir, "fig_solve_times.png"), "histogram",
                          "Solve time per control step, every case of this report", extra={"groups": groups}))
    return jobs


def _draw_grid(job: FigureJob) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = job.extra["cases"]
    fig, axes = plt.subplots(2, len(cases), figsize=(4.2 * len(cases), 6.5), sharex="col")
    for col, title in enumerate(cases):
        ax1, ax2 = axes[0][col], axes[1][col]
        drawn_ref = False
        for i, (label, tr) in enumerate([lt for lt in job.lines if lt[0].startswith(title + ":")]):
            if not tr:
                continue
            short = label.split(": ", 1)[1]
            ax1.plot(tr["t"], tr["pitch"], color=f"C{i}", linewidth=1.2, label=f"{short} ({tr['rmse']:.3f})")
            ax2.step(tr["t"], np.append(tr["flap"], tr["flap"][-1]), where="post", color=f"C{i}", linewidth=1.0)
            if not drawn_ref and np.any(tr["ref"]):
                ax1.plot(tr["t"], tr["ref"], color="k", linestyle="--", linewidth=0.8)
                drawn_ref = True
        ax1.set_title(title, fontsize=9)
        ax1.legend(fontsize=7, loc="upper right")
        ax2.set_xlabel("time (s)")
        for ax in (ax1, ax2):
            ax.grid(True, alpha=0.3)
    axes[0][0].set_ylabel("pitch (deg)")
    axes[1][0].set_ylabel("flap (deg)")
    fig.suptitle(job.title, fontsize=10)
    fig.tight_layout()
    fig.savefig(job.path, dpi=100)
    plt.close(fig)
    return job.path


def _draw(job: FigureJob) -> str:
    return _draw_grid(job) if job.kind == "grid" else draw_figure(job)


def draw_figures(jobs_: Sequence[FigureJob], jobs: int = 1,
                 progress: Callable[[str], None] | None = _progress) -> None:
    """Draw figures, in ``jobs`` processes when ``jobs > 1``."""
    n = len(jobs_)
    if jobs <= 1:
        for i, j in enumerate(jobs_, 1):
            _draw(j)
            if progress:
                progress(f"figure {i}/{n} {os.path.basename(j.path)}")
        return
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures: list[Future[str]] = [pool.submit(_draw, j) for j in jobs_]
        for i, f in enumerate(as_completed(futures), 1):
            path = f.result()
            if progress:
                progress(f"figure {i}/{n} {os.path.basename(path)}")


# =========================================================================== entry point
@dataclass
class Report:
    """A built report: the compared Markdown, the full Markdown, results and timings."""

    markdown: str
    """Compared part (everything above :data:`TIMING_MARKER`)."""
    full_markdown: str
    results: dict[str, CaseResult]
    wall_s: float
    path: str | None


def known_tables() -> list[str]:
    """Section ids accepted by ``--only``."""
    return Plan().ids


def build_report(out_dir: str | None = "docs/report", *, jobs: int = 1, only: Sequence[str] | None = None,
                 figures: bool = True, progress: Callable[[str], None] | None = _progress) -> Report:
    """Run the cases of the selected sections and write ``out_dir/README.md`` (and PNGs when ``figures``).

    Parameters
    ----------
    out_dir:
        Output directory (created if missing); None writes nothing (tests).
    jobs:
        Parallel processes (1 runs everything in this process).
    only:
        Section ids (thesis table numbers, ``open-loop``, ``kernels``, ``beyond``); all when None or empty.
    figures:
        Draw the PNGs; the Markdown (with its image links) is the same either way.
    progress:
        Called with one line per finished case and figure (stderr by default); None for quiet.
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ConfigError(f"--jobs: must be a positive integer, got {jobs!r}")
    start = time.perf_counter()
    plan = Plan()
    sections = plan.select(only)
    cases = plan.cases_for(sections)
    if out_dir is not None:
        try:
            os.makedirs(out_dir, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"--out {out_dir}: cannot create directory ({exc})") from None
    if progress:
        progress(f"running {len(cases)} cases with {jobs} process{'es' if jobs > 1 else ''}")
    results = run_cases(cases, jobs, progress)
    markdown = report_markdown(plan, sections, results, only=only)
    if figures and out_dir is not None:
        draw_figures(figure_jobs(plan, sections, results, cases, out_dir), jobs, progress)
    wall = time.perf_counter() - start
    full = markdown + "\n" + "\n".join(_timing_markdown(results, cases, wall, jobs, figures)).rstrip() + "\n"
    path = None
    if out_dir is not None:
        path = os.path.join(out_dir, "README.md")
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(full)
        if progress:
            progress(f"wrote {path} in {wall:.1f} s")
    return Report(markdown, full, results, wall, path)


def compared_part(text: str) -> str:
    """The part of a report's Markdown that the regression test compares (above :data:`TIMING_MARKER`)."""
    head, _, _ = text.partition(TIMING_MARKER)
    return head.rstrip() + "\n"


__all__ = ["Case", "CaseResult", "FigureJob", "Plan", "Report", "TIMING_MARKER", "build_report", "compared_part",
           "describe_doc", "describe_lqr", "describe_mpc", "draw_figure", "fair_lqr_grid", "headline_markdown",
           "known_tables", "run_case", "run_cases"]
