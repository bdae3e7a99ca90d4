"""The report's "Where MPC wins": every study case, every controller, beside the physical limit.

The cases are the scenario files ``config/scenarios/wins_*.yaml`` (actuator limits, servo lag and delay,
gusts, noisy sensors); each defines every controller of its case, and each controller flies a run of its own
(``--set active=NAME --set switches=[]``, in process, the file's other controllers left out: in hot standby
they would change nothing but the cost). Per run: pitch RMSE, peak |pitch|, control effort
(docs/metrics.md), and how it ended. Per deterministic case (no Dryden turbulence) the physical limit of
:mod:`aeroelastic_control.studies.physical_limit` (``aeroelastic limit``), computed here through the same campaign engine;
a case the limit does not model (a servo lag or delay) shows why instead, and the limit of a case with a
``sensor`` (exact state) is a lower bound for the loops through the sensor. Everything is deterministic (every
MPC of the files has an offline solve budget), so the section is part of the compared report.
"""

from __future__ import annotations

import glob
import math
import os
import re
from dataclasses import dataclass, field
from typing import Any, Callable

from aeroelastic_control.studies.campaign_engine import map_items
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.paths import package_root
from aeroelastic_control.studies.physical_limit import limit_of_scenario
from aeroelastic_control.report.markdown_table import section_head, table_head, table_row
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.scenario import Scenario, load_document, load_scenario
from aeroelastic_sim.metrics import peak_pitch_deg

Progress = Callable[[str], None]

#: Section id (``aeroelastic report --only wins``).
SECTION_ID = "wins"
TITLE = "Where MPC wins: actuator limits and dynamics, gusts, noisy sensors"
PATTERN = os.path.join("config", "scenarios", "wins_*.yaml")


def case_files(root: str | None = None) -> list[str]:
    """The study's scenario files, relative to the repository, in name order."""
    base = root or str(package_root())
    return sorted(os.path.relpath(p, base) for p in glob.glob(os.path.join(base, PATTERN)))


@dataclass(frozen=True)
class RunRow:
    """One controller on one case."""

    case: str
    controller: str
    pitch_rmse_deg: float | None = None
    peak_pitch_deg: float | None = None
    control_effort_deg: float | None = None
    status: str = ""
    """``completed``, ``diverged at T s`` or the error that kept it from running."""


@dataclass(frozen=True)
class LimitRow:
    """The physical limit of one case, or why there is none."""

    case: str
    pitch_rmse_deg: float | None = None
    note: str = ""
    lower_bound: bool = False
    """The limit of the ideal actuator for a case with a servo lag or delay: a lower bound of its own (the
    flaps a lagged or delayed servo can apply within the limits are among those the ideal one can)."""


@dataclass
class WinsResult:
    """Every run and limit of the study."""

    runs: list[RunRow] = field(default_factory=list)
    limits: dict[str, LimitRow] = field(default_factory=dict)
    titles: dict[str, str] = field(default_factory=dict)
    """Each case's one-line description (the first comment line of its file)."""
    interrupted: bool = False

    def run(self, case: str, controller: str) -> RunRow | None:
        return next((r for r in self.runs if r.case == case and r.controller == controller), None)


def _case_name(path: str) -> str:
    return os.path.splitext(os.path.basename(path))[0]


def _title(path: str) -> str:
    with open(os.path.join(str(package_root()), path), encoding="utf-8") as fh:
        first = fh.readline().strip().lstrip("#").strip()
    first = first.removeprefix("Where MPC wins:").strip()
    return re.split(r"\s+at the\b", first)[0].rstrip(".,; ")


def _controllers(path: str) -> list[str]:
    doc = load_document(os.path.join(str(package_root()), path))
    return list((doc.get("controllers") or {}).keys())


def flown_alone(path: str, controller: str) -> Scenario:
    """The case of ``path`` flown by ``controller`` alone (``active``, no switches): the file's other
    controllers would only fly in hot standby, which changes nothing of the run but its cost."""
    full = os.path.join(str(package_root()), path)
    doc = load_document(full)
    controllers = doc.get("controllers") or {}
    if controller not in controllers:
        raise ConfigError(f"active: unknown controller {controller!r} (controllers: {', '.join(controllers)})")
    doc.update(controllers={controller: controllers[controller]}, active=controller, switches=[])
    if doc.get("fallback") not in (None, controller):
        doc["fallback"] = None
    return Scenario.from_dict(doc, base_dir=os.path.dirname(full))


def run_one(item: tuple[str, str]) -> RunRow:
    """A pool job: one controller (``item = (path, controller)``) flying its case in process."""
    path, controller = item
    case = _case_name(path)
    try:
        result = run_in_process(flown_alone(path, controller))
    except (ConfigError, ValueError, OSError, RuntimeError) as exc:
        return RunRow(case, controller, status=f"not run: {exc}")
    # The run's states stop at a divergence already (the metrics' own range).
    pitch = result.states[:, 1]
    status = "completed" if result.status == "completed" else (
        f"diverged at {result.diverged_at_s:.2f} s" if result.diverged_at_s is not None else result.status)
    return RunRow(case, controller, result.pitch_rmse_deg, peak_pitch_deg(pitch),
                  result.control_effort_deg, status)


def limit_one(path: str) -> LimitRow:
    """A pool job: the physical limit of a case (None with the reason when the limit does not model it)."""
    case = _case_name(path)
    try:
        scenario = load_scenario(os.path.join(str(package_root()), path))
        ideal = bool(getattr(scenario.plant, "flap_lag_s", 0) or getattr(scenario.plant, "flap_delay_steps", 0))
        if ideal:
            scenario = load_scenario(os.path.join(str(package_root()), path),
                                     ["plant.flap_lag_s=0", "plant.flap_delay_steps=0"])
        if type(getattr(scenario, "disturbance", None)).__name__ == "Dryden":
            return LimitRow(case, note="random turbulence: no deterministic limit")
        sensed = scenario.sensor is not None
        result = limit_of_scenario(scenario)
    except ConfigError as exc:
        return LimitRow(case, note=str(exc).split(": ", 1)[-1])
    except RuntimeError as exc:  # the simulator diverged on the zero-flap start
        return LimitRow(case, note=f"not computed: {exc}")
    if not result.converged:
        return LimitRow(case, note=f"not converged (<= {result.pitch_rmse_deg:.3f})")
    if sensed:  # the limit knows the exact state: a lower bound for a loop through noisy sensors
        return LimitRow(case, result.pitch_rmse_deg, "exact state: a lower bound", True)
    return LimitRow(case, result.pitch_rmse_deg, "ideal actuator: a lower bound" if ideal else "", ideal)


def _job(item: tuple[str, Any]) -> RunRow | LimitRow:
    kind, arg = item
    return limit_one(arg) if kind == "limit" else run_one(arg)


def run_wins(jobs: int = 1, progress: Progress | None = None, files: list[str] | None = None) -> WinsResult:
    """Run every controller of every case and compute every limit (``jobs`` processes)."""
    files = case_files() if files is None else files
    items: list[tuple[str, Any]] = [("limit", p) for p in files]
    items += [("run", (p, c)) for p in files for c in _controllers(p)]

    def done(row: RunRow | LimitRow) -> None:
        if progress:
            what = f"{row.case} {row.controller}" if isinstance(row, RunRow) else f"{row.case} limit"
            progress(f"wins: {what} done")

    pool = map_items(_job, items, jobs, done)
    out = WinsResult(titles={_case_name(p): _title(p) for p in files}, interrupted=pool.interrupted)
    for row in pool.results:
        if isinstance(row, LimitRow):
            out.limits[row.case] = row
        else:
            out.runs.append(row)
    return out  # map_items gives the results in item order: the runs are in case and controller order


#: A limit below this (deg) prints as 0.000 and has no ratio: the flap can cancel the case's gust.
NEGLIGIBLE_DEG = 5e-4


def _value(x: float | None) -> str:
    return "—" if x is None or not math.isfinite(x) else f"{x:.3f}"


def _limit_cell(row: LimitRow | None) -> str:
    if row is None:
        return "not computed"
    if row.pitch_rmse_deg is None:
        return f"— ({row.note})"
    return f">= {_value(row.pitch_rmse_deg)} ({row.note})" if row.lower_bound else _value(row.pitch_rmse_deg)


def _ratio(run: RunRow, limit: LimitRow | None) -> str:
    # Against a lower bound or a limit of about zero (a known gust the flap cancels), no ratio.
    if limit is None or limit.pitch_rmse_deg is None or limit.lower_bound or limit.pitch_rmse_deg < NEGLIGIBLE_DEG \
            or run.pitch_rmse_deg is None or run.status != "completed":
        return "—"
    return f"{run.pitch_rmse_deg / limit.pitch_rmse_deg:.3f}"


#: The section's first paragraph.
INTRO = ("Every case of `config/scenarios/wins_*.yaml`, every controller its file defines, each flying the whole run "
         "(`aeroelastic run FILE --set active=NAME`), beside the case's physical limit (`aeroelastic limit FILE`: "
         "whole-run optimal control of the exact plant with the same flap and rate limits and the known gust, from "
         "the exact state; the best RMSE any controller could reach). In the noisy-sensor cases the controllers read "
         "either the Kalman filter's estimate from the encoders (`mpc`, `lqg`) or the true state (`mpc_true`, `lqr`; "
         "docs/estimation.md). Pitch RMSE, peak |pitch| and control effort (RMS flap) in deg; \"x limit\" is the "
         "pitch RMSE over the limit.")
#: The table's columns.
COLUMNS = ("case", "controller", "pitch RMSE", "peak \\|pitch\\|", "control effort", "x limit", "physical limit", "run")


def wins_markdown(result: WinsResult) -> list[str]:
    """The section (deterministic)."""
    lines = section_head(TITLE, INTRO) + table_head(COLUMNS, "llrrrrrl")
    for case, title in result.titles.items():
        limit = result.limits.get(case)
        for i, run in enumerate(r for r in result.runs if r.case == case):
            lines.append(table_row([f"`{case}`: {title}" if i == 0 else "", run.controller,
                                    _value(run.pitch_rmse_deg), _value(run.peak_pitch_deg),
                                    _value(run.control_effort_deg), _ratio(run, limit),
                                    _limit_cell(limit) if i == 0 else "", run.status]))
    return lines + [""]
