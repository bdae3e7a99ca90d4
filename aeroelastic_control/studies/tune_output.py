"""The output of a tuning study: DIR/trials.parquet, DIR/best.yaml, DIR/summary.md, the figures, the JSON.

``trials.parquet``: one row per trial in trial order: ``number``, ``state`` (Optuna's: COMPLETE, PRUNED,
FAIL), ``status`` (``completed``, ``diverged``, ``failed``, ``constraint``, ``interrupted``), ``value`` (null
unless complete), one column per tuned key (its dotted name), one per metric (``metric`` for one case,
``metric.s0``, ``metric.s1.m2`` ... for several), ``error``, ``wall_s_trial`` (the trial's wall time; it and the
runs' ``wall_s`` and ``solve_time_ms.*`` are the wall-clock columns,
:func:`aeroelastic_control.studies.campaign_spec.is_wall_clock`). ``best.yaml``: the first scenario with the space's
``set``, the flown controller and the best trial's values applied, runnable as it is by ``aeroelastic run``.
``result.yaml``: the study's record, the digests of its space and scenario files among it
(:mod:`aeroelastic_control.studies.tune_record`).
"""

from __future__ import annotations

import math
import os
import warnings
from collections import Counter
from typing import Any, Sequence

import optuna
import yaml

from aeroelastic_control.studies.campaign_spec import is_wall_clock, point_document
from aeroelastic_control.studies.campaign_engine import write_parquet
from aeroelastic_control.analysis.plotting import pyplot
from aeroelastic_control.simulation.scenario import load_document
from aeroelastic_control.studies.campaign_stream import map_list
from aeroelastic_control.studies.tune import ERROR, METRICS, STATUS, STUDY_NAME, WALL, Study, counted, journal_storage
from aeroelastic_control.studies.tune_record import RESULT, result_record, write_record

TRIALS, BEST, SUMMARY = "trials.parquet", "best.yaml", "summary.md"
FIGURES = ("history.png", "importance.png")


def trial_rows(study: Study) -> list[dict[str, Any]]:
    """One row per trial (see the module docstring)."""
    keys = [p.key for p in study.space.params]
    rows = []
    for t in study.study.get_trials(deepcopy=False):
        if t.state in (optuna.trial.TrialState.RUNNING, optuna.trial.TrialState.WAITING):
            continue
        row: dict[str, Any] = {"number": t.number, "state": t.state.name, "status": t.user_attrs.get(STATUS),
                               "value": t.value if t.state == optuna.trial.TrialState.COMPLETE else None}
        row.update({k: t.params.get(k) for k in keys})
        row.update(t.user_attrs.get(METRICS) or {})
        row.update({"error": t.user_attrs.get(ERROR, ""), WALL: t.user_attrs.get(WALL)})
        rows.append(row)
    return rows


def best_trial(study: Study) -> optuna.trial.FrozenTrial | None:
    """The best complete trial, or None when no trial completed."""
    complete = study.study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    return study.study.best_trial if complete else None


def _absolute_files(value: Any, base_dir: str) -> Any:
    """Relative file names that exist next to the scenario made absolute (best.yaml lives elsewhere)."""
    if isinstance(value, dict):
        return {k: _absolute_files(v, base_dir) for k, v in value.items()}
    if isinstance(value, list):
        return [_absolute_files(v, base_dir) for v in value]
    if isinstance(value, str) and not os.path.isabs(value) and os.path.splitext(value)[1] and \
            os.path.isfile(os.path.join(base_dir, value)):
        return os.path.normpath(os.path.join(base_dir, value))
    return value


def best_document(study: Study, trial: optuna.trial.FrozenTrial) -> dict:
    """The first scenario file's document, the space's fixed overrides, the flown controller and the trial's
    values applied (a Monte Carlo draw's values are not: the scenario as the user wrote it)."""
    case = study.space.cases[0]
    doc = point_document(load_document(case.source), [*study.space.fixed, *trial.params.items()])
    return _absolute_files(doc, case.base_dir)


def write_best(study: Study, path: str) -> bool:
    trial = best_trial(study)
    if trial is None:
        return False
    header = (f"# aeroelastic tune: the best of {sum(1 for t in study.study.trials if counted(t))} trials, "
              f"trial {trial.number}, objective {trial.value:.6g}\n"
              f"# tuned: {', '.join(f'{k}={v!r}' for k, v in trial.params.items())}\n")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(header + yaml.safe_dump(best_document(study, trial), sort_keys=False))
    return True


def objective_text(study: Study) -> str:
    """The objective as the summary prints it: ``1 x ratio_to_limit``, ``1 x a + 0.05 x b``."""
    return " + ".join(f"{w:g} x {m}" for m, w in study.space.objective)


def write_result(study: Study, out_dir: str) -> bool:
    """``result.yaml`` (the record of a study with a best trial: its files' digests, sampler, seed, trials, best)."""
    trial = best_trial(study)
    if trial is None:
        return False
    space = study.space
    best = {"trial": trial.number, "value": trial.value, "params": dict(trial.params),
            "metrics": {k: v for k, v in (trial.user_attrs.get(METRICS) or {}).items() if not is_wall_clock(k)}}
    attrs = study.study.user_attrs
    write_record(result_record(space=space.path, scenarios=list(dict.fromkeys(c.source for c in space.cases)),
                               sampler=attrs.get("sampler"), seed=attrs.get("seed"),
                               trials=sum(1 for t in study.study.get_trials(deepcopy=False) if counted(t)),
                               statuses=statuses(study), objective=objective_text(study), direction=space.direction,
                               limits=study.limits, best=best, best_file=os.path.join(out_dir, BEST),
                               out_dir=out_dir), out_dir)
    return True


def statuses(study: Study) -> dict[str, int]:
    return dict(Counter(str(t.user_attrs.get(STATUS)) for t in study.study.get_trials(deepcopy=False)
                        if t.user_attrs.get(STATUS) is not None))


def summary_json(study: Study, out_dir: str, files: Sequence[str], interrupted: bool = False) -> dict[str, Any]:
    """``--json``: the best value, its values and trial, the trial counts by status, the files."""
    trial = best_trial(study)
    return {"best_value": None if trial is None else trial.value,
            "best_params": None if trial is None else dict(trial.params),
            "best_trial": None if trial is None else trial.number,
            "n_trials": sum(1 for t in study.study.get_trials(deepcopy=False) if counted(t)),
            "statuses": statuses(study), "interrupted": interrupted, "out": out_dir, "files": list(files)}


def _cell(value: Any) -> str:
    if isinstance(value, float):
        return "—" if not math.isfinite(value) else f"{value:.5g}"
    return "—" if value is None else str(value)


def write_summary(study: Study, path: str, command: str, figures: Sequence[str], wall_s: float) -> None:
    """``summary.md``: the command, the space, the counts, the best trial, the ten best, the figures."""
    space, info = study.space, summary_json(study, os.path.dirname(path), ())
    lines = [f"# Tuning study: {os.path.basename(space.path)}", ""]
    if command:
        lines += ["```sh", command, "```", ""]
    lines += [f"Scenarios: {', '.join(sorted({c.source for c in space.cases}))} ({len(space.cases)} case(s), "
              f"aggregate {space.aggregate}). Sampler {study.study.user_attrs.get('sampler')}, seed "
              f"{study.study.user_attrs.get('seed')}. Objective: {objective_text(study)} ({space.direction}).", ""]
    if study.limits:
        lines += ["Physical limits (deg): " + ", ".join(f"{k} {v:.4f}" for k, v in study.limits.items()), ""]
    lines += [f"Trials: {info['n_trials']} ({', '.join(f'{k} {v}' for k, v in sorted(info['statuses'].items()))}); "
              f"this session's wall time {wall_s:.1f} s.", "", "| key | kind | range |", "|---|---|---|"]
    lines += [f"| `{p.key}` | {p.kind}{' (log)' if p.log else ''} | "
              f"{list(p.choices) if p.kind == 'categorical' else f'{p.low:g} .. {p.high:g}'} |" for p in space.params]
    if info["best_trial"] is not None:
        lines += ["", f"**Best: trial {info['best_trial']}, objective {info['best_value']:.6g}**: "
                  + ", ".join(f"`{k}` = {_cell(v)}" for k, v in info["best_params"].items()) + f" (`{BEST}`)."]
    complete = sorted((r for r in trial_rows(study) if r["value"] is not None), key=lambda r: r["value"],
                      reverse=space.direction == "maximize")[:10]
    if complete:
        keys = [p.key for p in space.params]
        lines += ["", "| trial | objective | " + " | ".join(f"`{k}`" for k in keys) + " |",
                  "|---:|---:|" + "---:|" * len(keys)]
        lines += [f"| {r['number']} | {_cell(r['value'])} | " + " | ".join(_cell(r[k]) for k in keys) + " |"
                  for r in complete]
    lines += [""] + [f"![{f}]({f})" for f in figures]
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("\n".join(lines) + "\n")


def figure_names(study: Study) -> list[str]:
    """The figures a study has: history, importance (two keys or more, two complete trials), a slice per key
    (none before a trial completed)."""
    complete = len(study.study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)))
    if not complete:
        return []
    names = ["history.png"] + (["importance.png"] if complete >= 2 and len(study.space.params) > 1 else [])
    return names + [f"slice_{p.key}.png" for p in study.space.params]


def draw_figure(job: tuple[str, str]) -> str | None:
    """One figure of the study in ``out_dir`` (loaded from its journal: a worker of the engine draws it),
    as PNG: its name, or None when it needs more distinct trials than there are."""
    out_dir, name = job
    return _draw(optuna.load_study(study_name=STUDY_NAME, storage=journal_storage(out_dir)), out_dir, name)


def _draw(study: optuna.Study, out_dir: str, name: str) -> str | None:
    plt = pyplot()
    from optuna.visualization import matplotlib as ovm  # imports matplotlib: after the Agg backend is chosen

    def draw() -> Any:
        if name == "history.png":
            return ovm.plot_optimization_history(study)
        if name == "importance.png":
            return ovm.plot_param_importances(study, evaluator=optuna.importance.PedAnovaImportanceEvaluator())
        return ovm.plot_slice(study, params=[name[len("slice_"):-len(".png")]])

    # Optuna's figures set the ggplot style: kept to this figure, not left on the process's later ones.
    with warnings.catch_warnings(), plt.rc_context():
        warnings.simplefilter("ignore")  # optuna.visualization.matplotlib is marked experimental
        try:
            axes = draw()
        except (ValueError, RuntimeError, ZeroDivisionError):  # too few distinct trials for this figure
            return None
        figure = (axes.flat[0] if hasattr(axes, "flat") else axes).figure
        figure.set_size_inches(8, 4.5)
        figure.tight_layout()
        figure.savefig(os.path.join(out_dir, name), dpi=100)
        plt.close(figure)
    return name


def write_figures(study: Study, out_dir: str, jobs: int = 1) -> list[str]:
    """History, parameter importance (PED-ANOVA: no scikit-learn) and a slice per key, as PNG, on ``jobs``
    workers of the streaming engine; the files written (a figure that needs more complete trials than there
    are is left out). Ctrl-C raises KeyboardInterrupt."""
    names = figure_names(study)
    if jobs <= 1:
        drawn = [_draw(study.study, out_dir, name) for name in names]
    else:
        pooled = map_list(draw_figure, [(out_dir, name) for name in names], jobs)
        if pooled.interrupted:
            raise KeyboardInterrupt
        drawn = pooled.results
    return [name for name in drawn if name is not None]


def write_outputs(study: Study, out_dir: str, command: str, wall_s: float, figures: bool = True,
                  jobs: int = 1) -> list[str]:
    """trials.parquet, best.yaml (when a trial completed), the figures and summary.md; the files written."""
    rows = trial_rows(study)
    columns = list(dict.fromkeys(k for r in rows for k in r)) or ["number", "state", "status", "value"]
    write_parquet(rows, columns, os.path.join(out_dir, TRIALS))
    files = [TRIALS]
    if write_best(study, os.path.join(out_dir, BEST)) and write_result(study, out_dir):
        files += [BEST, RESULT]
    drawn = write_figures(study, out_dir, jobs) if figures else []
    write_summary(study, os.path.join(out_dir, SUMMARY), command, drawn, wall_s)
    return files + [SUMMARY] + drawn
