"""What the report runs: cases, their results, and running them in process (optionally in parallel).

A :class:`Case` names one run: a row of a thesis MPC table
(:mod:`volterra_mpc.tables`), a row of a thesis LQR table
(:mod:`lqr_baseline.study`), or a scenario document (our best designs: the
shipped tune studies' ``best.yaml``). :func:`run_case` runs one and returns a
picklable :class:`CaseResult`, never raising; :func:`run_cases` runs many,
longest first, through the campaign engine
(:func:`~aeroelastic_control.studies.campaign_engine.map_items`: in this process, or on a local Dask cluster of
``jobs`` workers). :func:`run_mpc_row` runs a thesis MPC row
on its own (ours beside the thesis's numbers, for the reproduction tests).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from aeroelastic_control.studies.campaign_engine import map_items
from aeroelastic_control.core.paths import package_root
from aeroelastic_control.report.conventions import FLAP_LIMIT_DEG
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.result import RunResult
from aeroelastic_control.simulation.scenario import Scenario
from lqr_baseline.study import THESIS_TABLES
from volterra_mpc import tables

#: A progress callback: called with one line per finished case or figure.
Progress = Callable[[str], None]


def stderr_progress(message: str) -> None:
    """The default progress callback: one line on stderr."""
    print(f"report: {message}", file=sys.stderr, flush=True)


@dataclass(frozen=True)
class Case:
    """One run of the report.

    Attributes
    ----------
    key:
        Unique name, e.g. ``"mpc:5.9:dTD1:files"``.
    kind:
        ``"mpc_row"`` (a :mod:`volterra_mpc.tables` row), ``"lqr_row"`` (a
        :mod:`lqr_baseline.study` row) or ``"doc"`` (a scenario document).
    ref:
        ``"table:label"`` for the row kinds, the kernels mode after ``|`` for MPC.
    doc:
        Scenario document for ``doc``.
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


def result_of(key: str, run: RunResult, wall: float) -> CaseResult:
    """The :class:`CaseResult` of a finished run (``wall``: its run time, s)."""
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
        reference_deg=ref, flap_deg=np.degrees(run.flap), solve_times_s=np.asarray(solve, dtype=float), wall_s=wall)


def case_document(case: Case) -> dict[str, Any]:
    """The scenario document of a case of kind ``mpc_row``, ``lqr_row`` or ``doc`` (file names relative to the
    package root)."""
    if case.kind == "mpc_row":
        key, kernels = case.ref.split("|")
        return tables.row(key).scenario_dict(kernels)
    if case.kind == "lqr_row":
        table, row = case.ref.split(":")
        return THESIS_TABLES[table][int(row) - 1].scenario_dict(flap_limit_deg=FLAP_LIMIT_DEG)
    if case.kind == "doc":
        return dict(case.doc or {})
    raise ValueError(f"unknown case kind {case.kind!r}")  # a programming error, reported as the case's error


def case_scenario(case: Case) -> Scenario:
    """The scenario of a case of kind ``mpc_row``, ``lqr_row`` or ``doc``."""
    return Scenario.from_dict(case_document(case), base_dir=package_root())


def run_case(case: Case) -> CaseResult:
    """Run one case in this process; failures are returned (with their reason), never raised."""
    start = time.perf_counter()
    try:
        run = run_in_process(case_scenario(case))
    except Exception as exc:  # a case that cannot run is reported with its reason
        return CaseResult(case.key, False, error=f"{type(exc).__name__}: {exc}", wall_s=time.perf_counter() - start)
    return result_of(case.key, run, time.perf_counter() - start)


def run_cases(cases: Sequence[Case], jobs: int = 1, progress: Progress | None = stderr_progress
              ) -> dict[str, CaseResult]:
    """Run cases (longest first), on ``jobs`` worker processes when ``jobs > 1``; results by key.

    Ctrl-C raises ``KeyboardInterrupt`` (:func:`~aeroelastic_control.studies.campaign_engine.map_items`: the cases
    not finished are cancelled).
    """
    order = sorted(cases, key=lambda c: -c.cost)
    results: dict[str, CaseResult] = {}
    n = len(order)

    def done(res: CaseResult) -> None:
        results[res.key] = res
        if progress is not None:
            status = "" if res.ok else f"  FAILED: {res.error}"
            progress(f"[{len(results):3d}/{n}] {res.key} ({res.wall_s:.1f} s){status}")

    if map_items(run_case, order, jobs, done).interrupted:
        raise KeyboardInterrupt
    return results


def solve_time_groups(results: dict[str, CaseResult], cases: Sequence[Case]) -> dict[str, tuple[int, np.ndarray]]:
    """Per histogram group (:attr:`Case.controller`): the number of cases and every finite solve time of them, s."""
    groups: dict[str, list[np.ndarray]] = {}
    for c in cases:
        r = results.get(c.key)
        if c.controller and r is not None and r.ok and r.solve_times_s is not None:
            t = r.solve_times_s[np.isfinite(r.solve_times_s)]
            if t.size:
                groups.setdefault(c.controller, []).append(t)
    return {name: (len(arrays), np.concatenate(arrays)) for name, arrays in groups.items()}


# --------------------------------------------------------------------------- one thesis MPC row on its own
@dataclass(frozen=True)
class MpcRowResult:
    """Our run of a thesis MPC row beside the thesis's numbers (deg)."""

    row: tables.TableRow
    kernels: str
    pitch_rmse_deg: float
    control_effort_deg: float
    not_ok_steps: int
    median_solve_ms: float

    @property
    def rmse_error(self) -> float:
        """Ours minus the thesis's pitch RMSE, deg."""
        return self.pitch_rmse_deg - self.row.thesis_rmse

    def to_json(self) -> dict[str, Any]:
        r = self.row
        return {"table": r.table, "label": r.label, "kernels": self.kernels,
                "thesis_rmse_deg": r.thesis_rmse, "thesis_ce_deg": r.thesis_ce,
                "pitch_rmse_deg": self.pitch_rmse_deg, "control_effort_deg": self.control_effort_deg,
                "rmse_error_deg": self.rmse_error, "reproduces_expected": r.reproduces,
                "not_ok_steps": self.not_ok_steps, "median_solve_ms": self.median_solve_ms, "note": r.note}


def run_mpc_row(row: tables.TableRow, kernels: str = "exact") -> MpcRowResult:
    """Run one thesis MPC row in process (``kernels``: ``"exact"``, ``"files"`` or a kernel file)."""
    result = run_in_process(Scenario.from_dict(row.scenario_dict(kernels), base_dir=package_root()))
    times = result.solve_times["mpc"]
    return MpcRowResult(row, kernels, result.pitch_rmse_deg, result.control_effort_deg,
                        sum(result.not_ok_steps().values()), float(np.nanmedian(times)) * 1e3)


def run_mpc_rows(selection: Sequence[tables.TableRow] | None = None, kernels: str = "exact") -> list[MpcRowResult]:
    """Run thesis MPC rows (all when None) and return ours beside theirs, in order."""
    return [run_mpc_row(r, kernels) for r in (selection if selection is not None else tables.ROWS)]


def format_mpc_results(results: Sequence[MpcRowResult]) -> str:
    """A plain-text table of thesis MPC rows, ours beside theirs."""
    lines = [f"{'row':24s} {'thesis RMSE':>11s} {'ours':>7s} {'diff':>7s} {'thesis CE':>9s} {'ours':>7s}  note"]
    for res in results:
        r = res.row
        lines.append(f"{r.key:24s} {r.thesis_rmse:11.3f} {res.pitch_rmse_deg:7.3f} {res.rmse_error:+7.3f} "
                     f"{r.thesis_ce:9.3f} {res.control_effort_deg:7.3f}  {r.note}")
    return "\n".join(lines)
