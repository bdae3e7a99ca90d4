"""The report's "On a plant nobody designed on": every controller on the unsteady plant, beside its limit.

The plant is the section with unsteady aerodynamics (``plant.aerodynamics: wagner``: Wagner's indicial lift in
R.T. Jones' approximation with Theodorsen's apparent mass, docs/plant.md); the controllers are those of
``config/scenarios/wagner_mismatch_regulator.yaml`` and ``wagner_mismatch_tracking.yaml``: the demo's LQI designed
on the quasi-steady model (``lqr``) and on the unsteady plant (``lqr_plant``), the Volterra MPC on the
quasi-steady kernel schedule (``mpc``: the mismatch) and on the schedule identified on the unsteady plant
(``mpc_wagner``: ``config/kernels/schedule_wagner``), and the open loop. Each flies its case alone in process at
every airspeed of the grid, in three variants: the ideal actuator and exact state, a 100 deg/s flap-rate limit,
and noisy encoders (0.03 deg pitch, 0.1 mm plunge; every controller on the Kalman filter's estimate, whose model
is the quasi-steady plant). The physical limit (:mod:`aeroelastic_control.studies.physical_limit`) of each case and
variant is computed here: the ideal one and the rate-limited one; the noisy variant's is the ideal one, a lower
bound (the limit knows the exact state).

The limit's start: the applied flap of the quasi-steady LQI's own run of the case (``solve_limit(...,
initial_flap=...)``), at every airspeed alike; where that run diverges (from 16 m/s under the rate limit, and at
30 m/s), the flap of the next controller of :data:`LIMIT_STARTS` that completes the case, and the cell says which.
Where ``aeroelastic limit``'s own start (zero flap, or an LQR run above the flutter speed) converges, the two agree
(measured at 6, 18, 25 m/s, regulator: within 1e-9 deg; ``test/test_unsteady_study.py`` checks 18 m/s); at
16 m/s, where the open loop is a
bounded limit cycle, its zero-flap start crawls (9.3 deg after 11 iterations), so the uniform start is a
controller's. The iterations are capped (:data:`LIMIT_ITERATIONS`): a limit that does not converge within them
shows its value as an upper bound, marked.

Everything is deterministic (every MPC has the offline solve budget), so the section is part of the compared
report; the full grid is :data:`FULL_GRID` (``aeroelastic report --only unsteady``, and the full report), and
``test/test_report.py`` regenerates it on :data:`REDUCED_GRID` (every row it computes must be the committed one).
The median solve times go to the timing part.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from aeroelastic_control.studies.campaign_engine import map_items
from aeroelastic_control.report.markdown_table import section_head, table_head, table_row
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.paths import package_root
from aeroelastic_control.studies.physical_limit import LimitSettings, problem_from_scenario, solve_limit
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.scenario import Scenario, load_document

Progress = Callable[[str], None]

#: Section id (``aeroelastic report --only unsteady``).
SECTION_ID = "unsteady"
TITLE = "On a plant nobody designed on: unsteady aerodynamics"
CASE_FILES = {"regulator": os.path.join("config", "scenarios", "wagner_mismatch_regulator.yaml"),
              "tracking": os.path.join("config", "scenarios", "wagner_mismatch_tracking.yaml")}
CONTROLLERS = ("open_loop", "lqr", "lqr_plant", "mpc", "mpc_wagner")
LABELS = {"open_loop": "open loop", "lqr": "LQR, quasi-steady design", "lqr_plant": "LQR, plant design",
          "mpc": "Volterra MPC, quasi-steady schedule", "mpc_wagner": "Volterra MPC, wagner schedule"}
VARIANTS = ("ideal", "rate100", "noise")
VARIANT_TITLES = {"ideal": "ideal actuator, exact state", "rate100": "100 deg/s flap-rate limit",
                  "noise": "noisy encoders (0.03 deg pitch, 0.1 mm plunge), Kalman estimate"}
RATE_LIMIT_DEG_S = 100.0
SENSOR = {"pitch_noise_deg": 0.03, "plunge_noise_m": 1.0e-4, "pitch_quantisation_deg": None, "delay_steps": 0,
          "seed": 1}
"""The noisy variant's encoders (docs/estimation.md): one seed, so the runs are deterministic."""
#: The acceptance bounds of issue 28 on the MPC on the wagner schedule (regulator, ideal): ratio to the limit
#: at or below each airspeed.
ACCEPTANCE = ((25.0, 1.05), (30.0, 1.10))
#: The limit's most sequential-QP iterations (from a controller's flap they converge in 5-8 over the grid): a cap,
#: so that a start that crawls ends as a marked cell, not a stalled report.
LIMIT_ITERATIONS = 25


@dataclass(frozen=True)
class Grid:
    """What the study runs: airspeeds (m/s), cases, variants, controllers."""

    airspeeds: tuple[float, ...]
    cases: tuple[str, ...] = tuple(CASE_FILES)
    variants: tuple[str, ...] = VARIANTS
    controllers: tuple[str, ...] = CONTROLLERS


FULL_GRID = Grid((6.0, 12.5, 16.0, 18.0, 22.0, 25.0, 30.0))
"""Issue 28's study: 7 airspeeds, regulator and tracking, three variants, five controllers (182 runs, 28 limits)."""
REDUCED_GRID = Grid((18.0,), ("regulator",), ("ideal",))
"""What ``test/test_report.py`` regenerates (5 runs and 1 limit)."""


@dataclass(frozen=True)
class StudyRow:
    """One run (``controller`` set) or one limit (``controller`` None) of the study."""

    case: str
    variant: str
    airspeed: float
    controller: str | None = None
    pitch_rmse_deg: float | None = None
    status: str = ""
    """``completed``, ``diverged at T s``, ``not converged``, or why it did not run."""
    median_solve_ms: float | None = None
    note: str = ""
    """Of a limit: where its start came from when not the quasi-steady LQI's run (which diverged)."""


@dataclass
class StudyResult:
    grid: Grid
    rows: list[StudyRow] = field(default_factory=list)
    interrupted: bool = False

    def row(self, case: str, variant: str, airspeed: float, controller: str | None) -> StudyRow | None:
        return next((r for r in self.rows if r.case == case and r.variant == variant and r.controller == controller
                     and abs(r.airspeed - airspeed) < 1e-9), None)

    def limit(self, case: str, variant: str, airspeed: float) -> StudyRow | None:
        """The limit that holds for a variant (the noisy one's is the ideal one's, a lower bound)."""
        return self.row(case, "ideal" if variant == "noise" else variant, airspeed, None)


# ---------------------------------------------------------------------------- the runs
def scenario(case: str, variant: str, airspeed: float, controller: str | None) -> Scenario:
    """The case of ``case`` (:data:`CASE_FILES`) in ``variant`` at ``airspeed``, flown by ``controller`` alone
    (None or ``open_loop``: no controller)."""
    path = os.path.join(str(package_root()), CASE_FILES[case])
    doc = load_document(path)
    doc["plant"] = {**doc["plant"], "airspeed": airspeed}
    controllers = doc.get("controllers") or {}
    if controller in (None, "open_loop"):
        doc.update(controllers={}, active=None, switches=[])
    else:
        if controller not in controllers:
            raise ConfigError(f"active: unknown controller {controller!r} (controllers: {', '.join(controllers)})")
        doc.update(controllers={controller: dict(controllers[controller])}, active=controller, switches=[])
    if variant == "rate100":
        doc["plant"]["flap_rate_limit_deg_s"] = RATE_LIMIT_DEG_S
    elif variant == "noise":
        doc["sensor"] = dict(SENSOR)
        for options in doc["controllers"].values():
            options["state_source"] = "estimate"
    return Scenario.from_dict(doc, base_dir=os.path.dirname(path))


def run_job(item: tuple[str, str, float, str]) -> StudyRow:
    """A pool job: one controller on one case, variant and airspeed, in process."""
    case, variant, airspeed, controller = item
    try:
        result = run_in_process(scenario(case, variant, airspeed, controller))
    except (ConfigError, ValueError, OSError, RuntimeError) as exc:
        return StudyRow(case, variant, airspeed, controller, status=f"not run: {exc}")
    status = "completed" if result.status == "completed" else (
        f"diverged at {result.diverged_at_s:.2f} s" if result.diverged_at_s is not None else result.status)
    times = result.active_solve_times() if controller != "open_loop" else np.array([])
    times = times[np.isfinite(times)]
    median = float(np.median(times) * 1e3) if times.size else None
    return StudyRow(case, variant, airspeed, controller, result.pitch_rmse_deg, status, median)


#: The controllers whose run of a case is the limit's start, in turn: the first that completes the case.
LIMIT_STARTS = ("lqr", "mpc_wagner", "lqr_plant", "mpc")


def _start_flap(case: str, variant: str, airspeed: float, steps: int) -> tuple[np.ndarray | None, str]:
    """The limit's start: the applied flap of the first of :data:`LIMIT_STARTS` whose run completes the case
    (and which one), else None (``solve_limit``'s own start)."""
    for name in LIMIT_STARTS:
        run = run_in_process(scenario(case, variant, airspeed, name))
        if run.diverged_at_s is None and run.flap.size == steps:
            return run.flap, name
    return None, ""


def limit_job(item: tuple[str, str, float]) -> StudyRow:
    """A pool job: the physical limit of one case and variant at one airspeed, from the quasi-steady LQI's flap
    (or, where that run diverges, the next of :data:`LIMIT_STARTS` that completes; module docstring)."""
    case, variant, airspeed = item
    try:
        problem = problem_from_scenario(scenario(case, variant, airspeed, "lqr"))
        start, name = _start_flap(case, variant, airspeed, problem.steps)
        result = solve_limit(problem, LimitSettings(max_iterations=LIMIT_ITERATIONS), initial_flap=start)
    except (ConfigError, RuntimeError) as exc:
        return StudyRow(case, variant, airspeed, status=f"not computed: {exc}")
    note = "" if name == "lqr" else (f"from {name}'s flap" if name else "from aeroelastic limit's own start")
    if not result.converged:
        return StudyRow(case, variant, airspeed, None, result.pitch_rmse_deg,
                        f"not converged in {result.iterations} iterations", note=note)
    return StudyRow(case, variant, airspeed, None, result.pitch_rmse_deg, "completed", note=note)


def _job(item: tuple[str, tuple[Any, ...]]) -> StudyRow:
    kind, arg = item
    return limit_job(arg) if kind == "limit" else run_job(arg)  # type: ignore[arg-type]


def study_items(grid: Grid) -> list[tuple[str, tuple[Any, ...]]]:
    """The pool's items: the limits (the longest) first, then every run; the open loop only in the ideal variant
    (it applies no flap: a rate limit or a sensor changes nothing of its run)."""
    items: list[tuple[str, tuple[Any, ...]]] = [
        ("limit", (c, v, u)) for c in grid.cases for v in grid.variants if v != "noise" for u in grid.airspeeds]
    items += [("run", (c, v, u, k)) for c in grid.cases for v in grid.variants for u in grid.airspeeds
              for k in grid.controllers if k != "open_loop" or v == "ideal"]
    return items


def run_study(jobs: int = 1, progress: Progress | None = None, grid: Grid = FULL_GRID) -> StudyResult:
    """Every run and limit of ``grid`` in ``jobs`` processes."""
    def done(row: StudyRow) -> None:
        if progress:
            progress(f"unsteady: {row.case} {row.variant} {row.airspeed:g} m/s {row.controller or 'limit'} done")

    pool = map_items(_job, study_items(grid), jobs, done)
    return StudyResult(grid, list(pool.results), pool.interrupted)


# ---------------------------------------------------------------------------- the Markdown
def _cell(run: StudyRow | None, limit: StudyRow | None, lower_bound: bool) -> str:
    if run is None:
        return "not run"
    if run.status != "completed" or run.pitch_rmse_deg is None:
        return run.status
    if limit is None or limit.status != "completed" or limit.pitch_rmse_deg is None or lower_bound:
        return f"{run.pitch_rmse_deg:.4f}"
    return f"{run.pitch_rmse_deg:.4f} ({run.pitch_rmse_deg / limit.pitch_rmse_deg:.3f}x)"


def _limit_cell(limit: StudyRow | None, lower_bound: bool) -> str:
    if limit is None:
        return "not computed"
    note = f" ({limit.note})" if limit.note else ""
    if limit.status != "completed" or limit.pitch_rmse_deg is None:
        value = f"<= {limit.pitch_rmse_deg:.4f}, " if limit.pitch_rmse_deg is not None else ""
        return f"{value}{limit.status}{note}"
    return f">= {limit.pitch_rmse_deg:.4f}{note}" if lower_bound else f"{limit.pitch_rmse_deg:.4f}{note}"


def table_lines(result: StudyResult, case: str, variant: str) -> list[str]:
    """One case and variant: a row per airspeed (each row stands alone: the reduced grid's rows are the full
    grid's)."""
    names = [k for k in result.grid.controllers if k != "open_loop" or variant == "ideal"]
    lines = [f"| {case}, {variant} | U (m/s) | " + " | ".join(LABELS[k] for k in names) + " | physical limit |",
             "|---|---:|" + "---:|" * len(names) + "---:|"]
    lower = variant == "noise"
    for u in result.grid.airspeeds:
        limit = result.limit(case, variant, u)
        cells = [_cell(result.row(case, variant, u, k), limit, lower) for k in names]
        lines.append(f"| {case}, {variant} | {u:g} | " + " | ".join(cells) + f" | {_limit_cell(limit, lower)} |")
    return lines


def acceptance_lines(result: StudyResult) -> list[str]:
    """Issue 28's bounds on the MPC on the wagner schedule (regulator, ideal), airspeed by airspeed."""
    out = []
    for u in result.grid.airspeeds:
        bound = next((b for top, b in ACCEPTANCE if u <= top + 1e-9), None)
        run, limit = result.row("regulator", "ideal", u, "mpc_wagner"), result.limit("regulator", "ideal", u)
        if bound is None or run is None or limit is None:
            continue
        if run.pitch_rmse_deg is None or limit.pitch_rmse_deg is None or run.status != "completed":
            out.append(f"- {u:g} m/s: not measured ({run.status}; limit {limit.status})")
            continue
        ratio = run.pitch_rmse_deg / limit.pitch_rmse_deg
        out.append(f"- {u:g} m/s: {ratio:.3f}x the limit, bound {bound:.2f}x: {'met' if ratio <= bound else 'MISSED'}")
    return out


def _ratios(result: StudyResult, name: str) -> list[tuple[float, str]]:
    """``name``'s completed runs as (ratio to the limit, where) where the limit is not a lower bound."""
    out = []
    for r in result.rows:
        limit = result.limit(r.case, r.variant, r.airspeed)
        if r.controller == name and r.status == "completed" and r.variant != "noise" and limit is not None \
                and limit.status == "completed" and r.pitch_rmse_deg is not None and limit.pitch_rmse_deg:
            out.append((r.pitch_rmse_deg / limit.pitch_rmse_deg, f"{r.case}, {r.variant}, {r.airspeed:g} m/s"))
    return out


#: A completed run above this multiple of its limit (or of the lower bound) did not hold the plant near the
#: reference: a limit cycle under the rate limit, listed apart.
FAR_FROM_LIMIT = 1.5


def _far(result: StudyResult, row: StudyRow) -> float | None:
    """The ratio of a completed run to its limit (or lower bound) when above :data:`FAR_FROM_LIMIT`."""
    limit = result.limit(row.case, row.variant, row.airspeed)
    if row.status != "completed" or row.pitch_rmse_deg is None or limit is None or not limit.pitch_rmse_deg:
        return None
    ratio = row.pitch_rmse_deg / limit.pitch_rmse_deg
    return ratio if ratio > FAR_FROM_LIMIT else None


def summary_lines(result: StudyResult) -> list[str]:
    """Per controller: runs that held the plant, those that diverged or ended far from the limit, and its ratios
    to the limit (median, worst)."""
    lines = []
    for name in (k for k in result.grid.controllers if k != "open_loop"):
        rows = [r for r in result.rows if r.controller == name]
        lost = [f"{r.case}, {r.variant}, {r.airspeed:g} m/s ({r.status.replace('diverged at ', 'at ')})" for r in rows
                if r.status != "completed"]
        far = [f"{r.case}, {r.variant}, {r.airspeed:g} m/s ({_far(result, r):.2f}x)" for r in rows
               if _far(result, r) is not None]
        text = f"- {LABELS[name]}: held the plant in {len(rows) - len(lost) - len(far)} of {len(rows)} runs"
        text += f"; diverged or not run: {'; '.join(lost)}" if lost else ""
        text += f"; completed above {FAR_FROM_LIMIT:g}x the limit: {'; '.join(far)}" if far else ""
        ratios = [q for q in _ratios(result, name) if q[0] <= FAR_FROM_LIMIT]
        if ratios:
            worst = max(ratios)
            middle = float(np.median([q for q, _ in ratios]))
            text += (f"; x limit over the other ideal and rate-limited runs: median {middle:.3f}, worst "
                     f"{worst[0]:.3f} ({worst[1]})")
        lines.append(text)
    return lines


def _robust_line(result: StudyResult) -> list[str]:
    """What the quasi-steady LQR's runs say (the issue: if it is robust enough, that is a result too)."""
    rows = [r for r in result.rows if r.controller == "lqr"]
    held = [r for r in rows if r.status == "completed" and _far(result, r) is None]
    if not rows:
        return []
    if len(held) == len(rows):
        return ["The LQR designed on the quasi-steady model held the unsteady plant in every run of the grid: it is "
                "robust to this mismatch, and that is a result too; what a design or an identification on the true "
                "plant buys is read from the ratios to the limit above.", ""]
    return [f"The LQR designed on the quasi-steady model held the unsteady plant in {len(held)} of its {len(rows)} "
            "runs (the others are listed above); where it holds, its robustness to this mismatch is a result too, "
            "and the ratios to the limit say what a design or an identification on the true plant buys.", ""]


#: The section's first paragraph.
INTRO = ("Every controller on the unsteady plant (`plant.aerodynamics: wagner`: Wagner-Jones lags and apparent "
         "mass, flutter at 14.33 m/s against the quasi-steady plant's 12.37), designed or identified on the "
         "quasi-steady model or on the unsteady plant, beside that plant's physical limit (whole-run optimal "
         "control of the exact unsteady plant, `aeroelastic limit`), computed by this report "
         "(`aeroelastic_control/report/unsteady_plant.py`, [unsteady.md](../unsteady.md)). Cases: "
         "`config/scenarios/wagner_mismatch_regulator.yaml` (5 deg initial pitch, 10 s) and "
         "`wagner_mismatch_tracking.yaml` (1 deg reference from rest, 8 s), |flap| <= 15 deg, each controller "
         "alone (`aeroelastic run FILE --set plant.airspeed=U --set active=NAME`). Variants: "
         + "; ".join(f"`{v}`: {t}" for v, t in VARIANT_TITLES.items()) + ". Pitch RMSE in deg, in brackets "
         "its ratio to the limit; the noisy variant's limit is the ideal one (exact state): a lower bound, no "
         "ratio. The limit starts from the quasi-steady LQI's flap, or where that run diverges from the next "
         "controller's that completes, as marked (at 16 m/s `aeroelastic limit`'s own zero-flap start crawls: "
         "the open loop is a bounded limit cycle there).")


def unsteady_markdown(result: StudyResult) -> list[str]:
    """The section (deterministic: no solve times)."""
    lines = section_head(TITLE, INTRO)
    for case in result.grid.cases:
        for variant in result.grid.variants:
            lines += table_lines(result, case, variant) + [""]
    accept = acceptance_lines(result)
    if accept:
        lines += ["Acceptance (issue 28): the Volterra MPC on kernels identified from the unsteady plant within "
                  "1.05x of its limit up to 25 m/s and 1.10x at 30 m/s (regulator, ideal):", ""] + accept + [""]
    lines += ["Over the grid, per controller:", ""] + summary_lines(result) + [""]
    return lines + _robust_line(result)


def unsteady_timing_lines(result: StudyResult) -> list[str]:
    """Median solve time per step of each MPC, the largest median over the grid and where (wall-clock)."""
    lines = ["On a plant nobody designed on: median solve time per step, ms (the largest median over the runs):", ""]
    for name in ("mpc", "mpc_wagner", "lqr", "lqr_plant"):
        medians = [(r.median_solve_ms, r.case, r.variant, r.airspeed) for r in result.rows
                   if r.controller == name and r.median_solve_ms is not None and math.isfinite(r.median_solve_ms)]
        if medians:
            worst = max(medians)
            middle = float(np.median([m[0] for m in medians]))
            lines.append(f"- {LABELS[name]}: {worst[0]:.3f} ms ({worst[1]}, {worst[2]}, {worst[3]:g} m/s; "
                         f"{len(medians)} runs; median of the medians {middle:.3f} ms)")
    return lines + [""]
