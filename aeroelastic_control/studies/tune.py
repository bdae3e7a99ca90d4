"""Tuning studies: Optuna's samplers over a space of scenario keys, the trials run on the campaign engine.

The split is Optuna's own: a *study* (:func:`open_study`: its sampler, its storage, the physical limits it
needs), *trials* (asked from the study, each a set of values for the space's keys, run as one campaign
row per case by :func:`aeroelastic_control.studies.campaign_engine.run_row` and told back with their value or
their status), and the *storage*, Optuna's ``JournalStorage`` on a ``JournalFileBackend`` in
``DIR/journal.log``: every ask and every tell is appended and flushed as it happens.

:func:`run_study` streams the trials (Optuna's ask-and-tell interface) on
:func:`aeroelastic_control.studies.campaign_stream.stream_items`: one run per worker in flight (``--jobs`` forked
local processes, or the threads of a Dask ``--scheduler``), a trial asked as soon as a worker is free and told
as soon as its last run is in (no worker waits for a batch's slowest trial). A trial whose run diverged or
failed, or broke a constraint, is told ``PRUNED`` with its status and reason as user attributes (``status``,
``error``): never a value. Ctrl-C: the trials told stay told; each trial asked but not told is told ``FAIL``
with status ``interrupted`` and its values enqueued again, so that ``--resume`` reruns it first (a process
killed outright leaves its trials ``RUNNING``: :func:`recover_interrupted` does the same at the next start).
Interrupted trials do not count toward ``--trials``; every other finished trial counts once.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import threading
import time
import warnings
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Mapping, Sequence

import optuna
from optuna.trial import TrialState

from aeroelastic_control.studies.campaign_engine import RunTask, failed_row, run_row
from aeroelastic_control.studies.campaign_stream import map_list, stream_items
from aeroelastic_control.studies.campaign_spec import point_document
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.run_status import COMPLETED, INTERRUPTED
from aeroelastic_control.studies.physical_limit import limit_of_scenario
from aeroelastic_control.simulation.scenario import Scenario
from aeroelastic_control.studies.tune_space import RATIO_TO_LIMIT, Case, Param, TuneSpace

#: The study's journal in the output directory (Optuna's journal file format).
STUDY_JOURNAL = "journal.log"
STUDY_NAME = "tune"
#: A trial's ``status`` user attribute when a constraint (not the run) failed it.
CONSTRAINT = "constraint"
#: Trial user attributes: the outcome (``completed``, ``diverged``, ``failed``, ``constraint``, ``interrupted``).
STATUS, ERROR, METRICS, WALL = "status", "error", "metrics", "wall_s_trial"
#: The most often :func:`run_study` calls its ``progress`` (and at the end), s.
PROGRESS_EVERY_S = 2.0

optuna.logging.set_verbosity(optuna.logging.WARNING)


def make_sampler(name: str, seed: int) -> optuna.samplers.BaseSampler:
    """TPE (default; multivariate, a constant liar for the trials running beside it), CMA-ES or random."""
    with warnings.catch_warnings():  # multivariate TPE and the constant liar are marked experimental
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        if name == "tpe":
            return optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True)
        if name == "cmaes":
            return optuna.samplers.CmaEsSampler(seed=seed, warn_independent_sampling=False)
        if name == "random":
            return optuna.samplers.RandomSampler(seed=seed)
    raise ConfigError(f"--sampler: must be one of tpe, cmaes, random, got {name!r}")


def journal_storage(out_dir: str) -> optuna.storages.JournalStorage:
    """The study's storage: an append-only journal file in ``out_dir``."""
    backend = optuna.storages.journal.JournalFileBackend(os.path.join(out_dir, STUDY_JOURNAL))
    return optuna.storages.JournalStorage(backend)


def has_study(out_dir: str) -> bool:
    return os.path.isfile(os.path.join(out_dir, STUDY_JOURNAL))


@dataclass
class Study:
    """An open study: Optuna's, its storage (for the calls by trial number) and what the trials need."""

    study: optuna.Study
    storage: optuna.storages.JournalStorage
    space: TuneSpace
    limits: dict[str, float]
    """Physical limit (deg) of each case, by label (only when the objective has ``ratio_to_limit``)."""

    def trial_id(self, number: int) -> int:
        study_id = self.storage.get_study_id_from_name(self.study.study_name)
        return self.storage.get_trial_id_from_study_id_trial_number(study_id, number)


def open_study(out_dir: str, space: TuneSpace, sampler: str, seed: int, resume: bool, *,
               limits: Callable[[Sequence[Case]], dict[str, float]] | None = None) -> Study:
    """Create the study in ``out_dir`` (refused if one is there, unless ``resume``), or load it to resume.

    A resumed study must be of the same space (its fingerprint), sampler and seed; its sampler is seeded with
    ``seed`` plus the trials it holds, so that it does not draw the first trials' values again. The first
    trial of a new study is the scenario's own values (when every one is in its range): the start design.
    ``limits``: computes the cases' physical limits (only called when the objective needs them and the study
    does not hold them yet).
    """
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out {out_dir}: cannot create the directory: {exc.strerror or exc}") from None
    exists = has_study(out_dir)
    if exists and not resume:
        raise ConfigError(f"--out {out_dir}: holds a study already; continue it with --resume (or choose another DIR)")
    storage = journal_storage(out_dir)
    settings = {"fingerprint": space.fingerprint(), "sampler": sampler, "seed": seed}
    if exists and STUDY_NAME in {s.study_name for s in optuna.get_all_study_summaries(storage)}:
        held = optuna.load_study(study_name=STUDY_NAME, storage=storage).user_attrs
        for key, value in settings.items():
            if held.get(key) != value:
                flag = "--space/SCENARIO" if key == "fingerprint" else f"--{key}"
                raise ConfigError(f"--resume: {flag} differs from the study in {out_dir} ({key} {held.get(key)!r}, "
                                  f"now {value!r})")
        count = len(optuna.load_study(study_name=STUDY_NAME, storage=storage).trials)
        study = optuna.load_study(study_name=STUDY_NAME, storage=storage, sampler=make_sampler(sampler, seed + count))
    else:
        study = optuna.create_study(study_name=STUDY_NAME, storage=storage, sampler=make_sampler(sampler, seed),
                                    direction=space.direction)
        for key, value in settings.items():
            study.set_user_attr(key, value)
        start = start_values(space)
        if start:
            study.enqueue_trial(start, user_attrs={"start": True})
    held_limits = dict(study.user_attrs.get("limits") or {})
    if space.needs_limit and not held_limits:
        held_limits = ({space.cases[0].label: space.limit_deg} if space.limit_deg is not None
                       else (limits or case_limits)(space.cases))
        study.set_user_attr("limits", held_limits)
    return Study(study, storage, space, held_limits)


def _lookup(doc: Mapping[str, Any], key: str) -> Any:
    node: Any = doc
    for part in key.split("."):
        if isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        elif isinstance(node, Mapping) and part in node:
            node = node[part]
        else:
            return None
    return node


def _in_range(param: Param, value: Any) -> bool:
    if param.kind == "categorical":
        return value in param.choices
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    return param.low <= value <= param.high and (param.kind == "float" or isinstance(value, int))


def start_values(space: TuneSpace) -> dict[str, Any]:
    """The first case's own values of the space's keys, or {} when one is missing or out of its range."""
    values = {p.key: _lookup(space.cases[0].doc, p.key) for p in space.params}
    if all(_in_range(p, values[p.key]) for p in space.params):
        return {k: (float(v) if p.kind == "float" else v) for p, (k, v) in zip(space.params, values.items())}
    return {}


def case_limit(case: Case) -> float:
    """The physical limit of a case (``aeroelastic limit``), deg: one task of the engine."""
    result = limit_of_scenario(Scenario.from_dict(case.doc, base_dir=case.base_dir, warnings=False))
    return float(result.to_json()["limit_pitch_rmse_deg"])


def case_limits(cases: Sequence[Case], jobs: int = 1, scheduler: str | None = None) -> dict[str, float]:
    """Every case's physical limit, on the engine; Ctrl-C raises KeyboardInterrupt."""
    result = map_list(case_limit, list(cases), jobs, scheduler=scheduler)
    if result.interrupted:
        raise KeyboardInterrupt
    return {case.label: value for case, value in zip(cases, result.results)}


@contextlib.contextmanager
def sigint_deferred() -> Iterator[None]:
    """Ctrl-C held off until the block ends, then raised: a journal write (Optuna takes a lock file, appends,
    releases it) is never cut in half. Nothing changes where SIGINT is ignored or off the main thread."""
    if threading.current_thread() is not threading.main_thread() or \
            signal.getsignal(signal.SIGINT) in (signal.SIG_IGN, None):
        yield
        return
    caught: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, _frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        raise KeyboardInterrupt


# --------------------------------------------------------------------------- trials
def suggest(trial: optuna.Trial, params: Sequence[Param]) -> dict[str, Any]:
    """The trial's values of the space's keys (Optuna's suggest calls)."""
    out = {}
    for p in params:
        if p.kind == "categorical":
            out[p.key] = trial.suggest_categorical(p.key, list(p.choices))
        elif p.kind == "int":
            out[p.key] = trial.suggest_int(p.key, int(p.low), int(p.high), log=p.log)
        else:
            out[p.key] = trial.suggest_float(p.key, float(p.low), float(p.high), log=p.log)
    return out


def trial_tasks(space: TuneSpace, number: int, values: Mapping[str, Any], first_index: int) -> list[RunTask]:
    """One engine task per case of a trial: the case's document with the trial's values applied."""
    overrides = tuple(values.items())
    return [RunTask(first_index + j, f"t{number}.{case.label}", overrides, point_document(case.doc, overrides),
                    case.base_dir, space.metrics) for j, case in enumerate(space.cases)]


@dataclass(frozen=True)
class Outcome:
    """What a trial's runs give: its state, value (None unless complete), status, reason and metrics."""

    state: TrialState
    value: float | None
    status: str
    error: str
    metrics: dict[str, Any]


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def case_value(space: TuneSpace, row: Mapping[str, Any], limit: float | None) -> float:
    """The objective of one case's row: the weighted sum of its terms (NaN when a metric is missing)."""
    total = 0.0
    for name, weight in space.objective:
        metric = row.get("pitch_rmse_deg") if name == RATIO_TO_LIMIT else row.get(name)
        if not _finite(metric):
            return math.nan
        total += weight * (float(metric) / limit if name == RATIO_TO_LIMIT else float(metric))
    return total


def outcome_of(space: TuneSpace, rows: Sequence[Mapping[str, Any]], limits: Mapping[str, float]) -> Outcome:
    """A trial's outcome from its rows (one per case, in case order)."""
    single = len(space.cases) == 1
    metrics = {(m if single else f"{m}.{case.label}"): row.get(m)
               for case, row in zip(space.cases, rows) for m in space.metrics}
    values = []
    for case, row in zip(space.cases, rows):
        where = "" if single else f"{case.label}: "
        if row["status"] != COMPLETED:
            return Outcome(TrialState.PRUNED, None, row["status"], where + (row.get("error") or row["status"]), metrics)
        for name, largest in space.constraints:
            value = row.get(name)
            if not _finite(value) or value > largest:
                return Outcome(TrialState.PRUNED, None, CONSTRAINT, f"{where}{name} {value} > {largest:g}", metrics)
        value = case_value(space, row, limits.get(case.label))
        if not math.isfinite(value):
            return Outcome(TrialState.PRUNED, None, "failed", f"{where}objective is not finite", metrics)
        values.append(value)
    if space.aggregate == "max":
        value = max(values) if space.direction == "minimize" else min(values)
    else:
        value = sum(values) / len(values)
    return Outcome(TrialState.COMPLETE, value, COMPLETED, "", metrics)


def tell(study: Study, trial: optuna.Trial, outcome: Outcome, wall_s: float) -> None:
    """Record the outcome as user attributes, then tell Optuna the state (and value)."""
    trial.set_user_attr(STATUS, outcome.status)
    trial.set_user_attr(ERROR, outcome.error)
    trial.set_user_attr(METRICS, {k: (v if v is None or not isinstance(v, float) or math.isfinite(v) else None)
                                  for k, v in outcome.metrics.items()})
    trial.set_user_attr(WALL, wall_s)
    if outcome.state == TrialState.COMPLETE:
        study.study.tell(trial, outcome.value)
    else:
        study.study.tell(trial, state=outcome.state)


def recover_interrupted(study: Study) -> list[int]:
    """Tell every trial left ``RUNNING`` (asked, never told: Ctrl-C or a killed process) ``FAIL`` with status
    ``interrupted``, and enqueue its values again (a trial cut short before all its values were drawn has none to
    run again: it is only marked); the trial numbers so marked."""
    marked = []
    keys = {p.key for p in study.space.params}
    with sigint_deferred():
        for trial in study.study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
            study.storage.set_trial_user_attr(study.trial_id(trial.number), STATUS, INTERRUPTED)
            study.study.tell(trial.number, state=TrialState.FAIL)
            if set(trial.params) == keys:
                study.study.enqueue_trial(dict(trial.params), user_attrs={"rerun_of": trial.number})
            marked.append(trial.number)
    return marked


def counted(trial: optuna.trial.FrozenTrial) -> bool:
    """Whether a trial counts toward ``--trials``: finished, and not interrupted."""
    if trial.state in (TrialState.COMPLETE, TrialState.PRUNED):
        return True
    return trial.state == TrialState.FAIL and trial.user_attrs.get(STATUS) != INTERRUPTED


def trials_done(study: Study) -> int:
    return sum(1 for t in study.study.get_trials(deepcopy=False) if counted(t))


@dataclass
class StudyRun:
    """What :func:`run_study` did."""

    ran: int
    """Trials finished by this call."""
    interrupted: bool
    wall_s: float


class _Stream:
    """The trials of one :func:`run_study` call as a feed of the streaming engine: a trial is asked when a
    worker is free and fewer than ``cap`` trials are asked and not told, its case runs handed out one by
    one; a trial is told as soon as its last run is in (then the next ask sees it)."""

    def __init__(self, study: Study, budget: int, cap: int) -> None:
        self.study, self.budget, self.cap = study, budget, cap
        self.queue: list[RunTask] = []
        self.trials: dict[int, optuna.Trial] = {}
        self.rows: dict[int, dict[str, dict[str, Any]]] = {}
        self.started: dict[int, float] = {}
        self.asked = self.index = 0
        self.labels = [c.label for c in study.space.cases]

    def feed(self) -> RunTask | None:
        if not self.queue and self.asked < self.budget and len(self.trials) < self.cap:
            with sigint_deferred():  # an ask and its values are journal writes
                trial = self.study.study.ask()
                values = suggest(trial, self.study.space.params)
            self.asked += 1
            self.trials[trial.number], self.rows[trial.number] = trial, {}
            self.started[trial.number] = time.perf_counter()
            self.queue = trial_tasks(self.study.space, trial.number, values, self.index)
            self.index += len(self.queue)
        return self.queue.pop(0) if self.queue else None

    def done(self, task: RunTask, row: dict[str, Any]) -> None:
        if row["status"] == INTERRUPTED:  # Ctrl-C inside a run in this process: not a result, and the end
            raise KeyboardInterrupt
        number, label = task.run_id[1:].split(".", 1)
        rows = self.rows[int(number)]
        rows[label] = row
        if len(rows) == len(self.labels):
            trial = self.trials.pop(int(number))
            with sigint_deferred():
                tell(self.study, trial, outcome_of(self.study.space, [rows[lb] for lb in self.labels],
                                                   self.study.limits), time.perf_counter() - self.started[int(number)])


def run_study(study: Study, trials: int, *, jobs: int = 1, scheduler: str | None = None, batch: int | None = None,
              progress: Callable[[Study, int], None] | None = None) -> StudyRun:
    """Run trials until ``trials`` count (see :func:`counted`), streamed: one run per worker (``jobs``, or the
    threads of the ``scheduler`` cluster) in flight, a trial asked as soon as a worker is free; at most
    ``batch`` trials (default: no cap beyond the workers) asked and not yet told."""
    start = time.perf_counter()
    recover_interrupted(study)
    before = trials_done(study)
    stream = _Stream(study, trials - before, batch or trials)
    last = [time.perf_counter()]

    def done(task: RunTask, row: dict[str, Any]) -> None:
        stream.done(task, row)
        end = stream.asked == stream.budget and not stream.trials
        if progress is not None and (end or time.perf_counter() - last[0] >= PROGRESS_EVERY_S):
            last[0] = time.perf_counter()
            progress(study, trials)

    try:
        interrupted = not stream_items(run_row, stream.feed, done, jobs, scheduler=scheduler, on_error=failed_row)
    except KeyboardInterrupt:  # between runs (an ask, a tell)
        interrupted = True
    if interrupted:  # the trials asked and not told are marked, their values enqueued again
        recover_interrupted(study)
    return StudyRun(trials_done(study) - before, interrupted, time.perf_counter() - start)
