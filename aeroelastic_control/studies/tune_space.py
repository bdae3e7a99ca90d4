"""Tuning spaces: the SPACE.yaml of ``aeroelastic tune`` as validated dataclasses (docs/tuning.md).

A space file::

    controller: mpc                                   # optional: the scenario's controller flown (made active)
    set: {controllers.mpc.time_limit: 1.0}            # optional: fixed overrides of every scenario
    params:
      controllers.mpc.w_flap: {low: 1.0e-4, high: 10, log: true}    # float (log: sampled on a log scale)
      controllers.mpc.horizon: {low: 0.2, high: 2.0}
      controllers.mpc.order: {low: 1, high: 3, type: int}            # int (both bounds integers: int too)
      controllers.mpc.node_spacing: {choices: [0.05, 0.1, 0.2]}      # categorical
    objective: pitch_rmse_deg       # a run metric, ratio_to_limit, or {metric: weight, ...} (a weighted sum)
    direction: minimize             # or maximize
    constraints: {control_effort_deg: 3.0, status: completed}         # metric <= value; the run must complete
    scenarios: [SCENARIO, other.yaml]   # optional: robust tuning over several scenarios (SCENARIO: the command's)
    aggregate: mean                 # mean or max of the objective over the scenarios (and Monte Carlo draws)
    monte_carlo: {axes: {plant.params.k_alpha1: {uniform: [2.26, 3.38], draws: 4, seed: 1}}}
    limit_deg: 0.529                # optional: the physical limit (ratio_to_limit; else computed per case)

Every param key is applied (its low, its high, each choice) to every scenario and the scenario validated,
so a key that does not exist, a bad value, low >= high, an empty space, an unknown metric are one line
naming the key (:class:`ConfigError`), before any trial runs. The Monte Carlo axes are a campaign's
(:func:`aeroelastic_control.studies.campaign_spec.campaign_from_dict`): each scenario expanded into its draws.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

from aeroelastic_control.studies.campaign_spec import check_metric, campaign_from_dict, point_document
from aeroelastic_control.studies.campaign_stream import map_list
from aeroelastic_control.core import safe_yaml
from aeroelastic_control.core.errors import ConfigError, short_repr
from aeroelastic_control.core.validation import check_keys, choice, number, resolve_file, sequence
from aeroelastic_control.simulation.scenario import Scenario, load_document

_TOP_KEYS = ("controller", "set", "params", "objective", "direction", "constraints", "scenarios", "aggregate",
             "monte_carlo", "limit_deg")
#: The objective term that is the pitch RMSE over the case's physical limit (``aeroelastic limit``).
RATIO_TO_LIMIT = "ratio_to_limit"
#: The command line's scenario in ``scenarios:``.
COMMAND_SCENARIO = "SCENARIO"
AGGREGATES = ("mean", "max")
DIRECTIONS = ("minimize", "maximize")
#: Metrics every trial records besides the objective's and the constraints'.
RECORDED_METRICS = ("pitch_rmse_deg", "control_effort_deg", "peak_pitch_deg", "suppressed", "wall_s")


@dataclass(frozen=True)
class Param:
    """One tuned scenario key and its distribution."""

    key: str
    """Dotted scenario key (the ``--set`` syntax)."""
    kind: str
    """``float``, ``int`` or ``categorical``."""
    low: float | int | None = None
    high: float | int | None = None
    log: bool = False
    choices: tuple[Any, ...] = ()

    def values_to_check(self) -> tuple[Any, ...]:
        """The values validated against every scenario before the study: the bounds, or every choice."""
        return self.choices if self.kind == "categorical" else (self.low, self.high)


@dataclass(frozen=True)
class Case:
    """One scenario the objective is measured on: a scenario file, or one Monte Carlo draw of it."""

    label: str
    """``s0``, ``s1`` ... by scenario; ``s0.m3`` for draw 3 of scenario 0."""
    doc: dict
    """The scenario document, the space's ``set`` (and the draw's values, and ``active``) applied."""
    base_dir: str
    """Where its relative file names (kernels) resolve from: its scenario file's directory."""
    source: str
    """The scenario file."""


@dataclass(frozen=True)
class TuneSpace:
    """A validated space file over its scenarios (see the module docstring)."""

    path: str
    params: tuple[Param, ...]
    objective: tuple[tuple[str, float], ...]
    """``(metric or ratio_to_limit, weight)`` terms of a weighted sum (one term of weight 1: a plain metric)."""
    direction: str
    constraints: tuple[tuple[str, float], ...]
    """``(metric, largest allowed value)``; every trial must also complete (status ``completed``)."""
    cases: tuple[Case, ...]
    aggregate: str
    limit_deg: float | None
    controller: str | None
    fixed: tuple[tuple[str, Any], ...] = ()
    """The space's ``set`` overrides and ``active`` (the flown controller), applied to every scenario."""

    @property
    def metrics(self) -> tuple[str, ...]:
        """Every metric a trial's runs record: the objective's, the constraints', :data:`RECORDED_METRICS`."""
        names = [m for m, _ in self.objective if m != RATIO_TO_LIMIT] + [m for m, _ in self.constraints]
        return tuple(dict.fromkeys([*names, *RECORDED_METRICS]))

    @property
    def needs_limit(self) -> bool:
        return any(m == RATIO_TO_LIMIT for m, _ in self.objective)

    def fingerprint(self) -> str:
        """A hash of what defines the study (params, objective, constraints, cases): ``--resume`` refuses a
        directory whose study was made of another."""
        data = [[p.__dict__ for p in self.params], self.objective, self.direction, self.constraints,
                [(c.label, c.doc) for c in self.cases], self.aggregate, self.limit_deg]
        return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _bound(value: Any, path: str) -> float | int:
    """A bound: a number (YAML 1.1 reads ``1e-4`` as text: such text is taken as the number it spells)."""
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            pass
    return number(value, path) if not isinstance(value, int) or isinstance(value, bool) else value


def parse_param(key: Any, spec: Any) -> Param:
    """One entry of ``params``: ``{low, high[, log][, type]}`` or ``{choices: [...]}``."""
    path = f"params.{key}"
    if not isinstance(key, str) or not key.strip():
        raise ConfigError(f"params: expected dotted scenario keys, got {short_repr(key)}")
    if isinstance(spec, Mapping) and "choices" in spec:
        check_keys(spec, path, ("choices",), ("choices",))
        choices = tuple(sequence(spec["choices"], f"{path}.choices"))
        if not choices:
            raise ConfigError(f"{path}.choices: empty (name at least one value)")
        for c in choices:
            if c is not None and not isinstance(c, (bool, int, float, str)):
                raise ConfigError(f"{path}.choices: {short_repr(c)}: a choice is a number, text, true/false or null")
        return Param(key, "categorical", choices=choices)
    entry = check_keys(spec, path, ("low", "high", "log", "type"), ("low", "high"))
    low, high = _bound(entry["low"], f"{path}.low"), _bound(entry["high"], f"{path}.high")
    whole = isinstance(low, int) and isinstance(high, int)
    kind = choice(entry.get("type", "int" if whole and not entry.get("log") else "float"), f"{path}.type",
                  ("float", "int"))
    log = entry.get("log", False)
    if not isinstance(log, bool):
        raise ConfigError(f"{path}.log: expected true or false, got {short_repr(log)}")
    if kind == "int" and not whole:
        raise ConfigError(f"{path}: type int needs integer bounds, got [{low}, {high}]")
    if low >= high:
        raise ConfigError(f"{path}: low must be below high, got low {low:g} >= high {high:g}")
    if log and low <= 0:
        raise ConfigError(f"{path}.low: a log range needs low > 0, got {low:g}")
    if kind == "float":
        low, high = float(low), float(high)
    return Param(key, kind, low, high, log)


def parse_objective(value: Any) -> tuple[tuple[str, float], ...]:
    """``objective``: a metric name, ``ratio_to_limit``, or a mapping of them to weights."""
    if isinstance(value, str):
        terms = {value: 1.0}
    elif isinstance(value, Mapping) and value:
        terms = {k: number(_bound(w, f"objective.{k}"), f"objective.{k}") for k, w in value.items()}
    else:
        raise ConfigError(f"objective: expected a metric, {RATIO_TO_LIMIT} or a mapping of metrics to weights, "
                          f"got {short_repr(value)}")
    for name in terms:
        if name != RATIO_TO_LIMIT:
            check_metric(name, f"objective.{name}" if isinstance(value, Mapping) else "objective")
    return tuple((str(k), float(w)) for k, w in terms.items())


def parse_constraints(value: Any) -> tuple[tuple[str, float], ...]:
    """``constraints``: ``{metric: largest value, status: completed}``."""
    if value is None:
        return ()
    if not isinstance(value, Mapping):
        raise ConfigError(f"constraints: expected a mapping of metrics to their largest value, got {short_repr(value)}")
    out = []
    for name, limit in value.items():
        if name == "status":
            choice(limit, "constraints.status", ("completed",))  # a diverged or failed run never counts
            continue
        check_metric(name, f"constraints.{name}")
        out.append((str(name), number(_bound(limit, f"constraints.{name}"), f"constraints.{name}")))
    return tuple(out)


def _scenario_files(value: Any, scenario: str, space_dir: str) -> list[str]:
    names = sequence(value, "scenarios") if value is not None else [COMMAND_SCENARIO]
    if not names:
        raise ConfigError("scenarios: empty (name at least one scenario file, or SCENARIO)")
    return [os.path.abspath(scenario) if n == COMMAND_SCENARIO else resolve_file(n, f"scenarios.{i}", space_dir)
            for i, n in enumerate(names)]


def _cases_of(files: Sequence[str], overrides: Sequence[tuple[str, Any]], mc: Any) -> list[Case]:
    """Each scenario file with the fixed overrides (and ``active``), expanded into its Monte Carlo draws."""
    cases = []
    for i, path in enumerate(files):
        if not os.path.isfile(path):
            raise ConfigError(f"scenario file not found: {path}")
        base_dir = os.path.dirname(path)
        try:
            doc = point_document(load_document(path), overrides)
            Scenario.from_dict(doc, base_dir=base_dir, warnings=False)
        except (ConfigError, TypeError, ValueError) as exc:
            raise ConfigError(f"set: {path}: {exc}") from None
        if mc is None:
            cases.append(Case(f"s{i}", doc, base_dir, path))
            continue
        entry = check_keys(mc, "monte_carlo", ("axes", "combine"), ("axes",))
        try:
            spec = campaign_from_dict({"scenario": path, "set": dict(overrides), **entry}, path)
        except ConfigError as exc:
            raise ConfigError(f"monte_carlo: {exc}") from None
        cases += [Case(f"s{i}.m{p.index}", spec.document(p), base_dir, path) for p in spec.points()]
    return cases


def _error(case: Case, overrides: Sequence[tuple[str, Any]]) -> ConfigError | None:
    """Why ``case`` with ``overrides`` is not a valid scenario, or None."""
    try:
        Scenario.from_dict(point_document(case.doc, overrides), base_dir=case.base_dir, warnings=False)
    except (ConfigError, TypeError, ValueError) as exc:
        return exc if isinstance(exc, ConfigError) else ConfigError(str(exc))
    return None


def _error_text(item: tuple[Case, tuple[tuple[str, Any], ...]]) -> str | None:
    """:func:`_error` of ``(case, overrides)`` as text (a task of the engine: its result pickles)."""
    exc = _error(*item)
    return None if exc is None else str(exc)


def _errors(items: list[tuple[Case, tuple[tuple[str, Any], ...]]], jobs: int) -> list[str | None]:
    result = map_list(_error_text, items, jobs)
    if result.interrupted:
        raise KeyboardInterrupt
    return result.results


def _check_params(params: Sequence[Param], cases: Sequence[Case], jobs: int = 1) -> None:
    """Each param's bounds (or choices) applied to each case's scenario must make a valid scenario, alone or
    with one value of another param (``control_horizon`` = dt is valid with the ``first_node: free`` of another
    key's choices, not with the scenario's ``hold``: such pairs are left to the trials, a failed run pruned).
    The scenarios are built on ``jobs`` workers of the streaming engine; the first bad value in the space's order
    is the one reported."""
    singles = [(param, value, case) for param in params for value in param.values_to_check() for case in cases]
    for (param, value, case), error in zip(singles, _errors([(c, ((p.key, v),)) for p, v, c in singles], jobs)):
        if error is None:
            continue
        others = [(q.key, w) for q in params if q is not param for w in q.values_to_check()]
        if all(e is not None for e in _errors([(case, ((param.key, value), o)) for o in others], jobs)):
            raise ConfigError(f"params.{param.key}: {short_repr(value)}: {error}")


def space_from_dict(data: Any, scenario: str, path: str = "space.yaml", *, jobs: int = 1,
                    workers: Callable[[], None] | None = None) -> TuneSpace:
    """Validate a space document over the command line's ``scenario`` (see the module docstring); the values'
    checks on ``jobs`` workers (:func:`aeroelastic_control.studies.campaign_stream.map_list`), ``workers`` called
    to start them once the scenarios are built (their controllers' modules imported: the workers fork with them)."""
    doc = check_keys(data, "", _TOP_KEYS, ("params", "objective"))
    section = doc["params"]
    if not isinstance(section, Mapping) or not section:
        raise ConfigError("params: empty space (name at least one dotted scenario key to tune)")
    params = tuple(parse_param(k, v) for k, v in section.items())
    objective = parse_objective(doc["objective"])
    constraints = parse_constraints(doc.get("constraints"))
    fixed = doc.get("set") or {}
    if not isinstance(fixed, Mapping):
        raise ConfigError(f"set: expected a mapping of dotted keys to values, got {short_repr(fixed)}")
    controller = doc.get("controller")
    if controller is not None and not isinstance(controller, str):
        raise ConfigError(f"controller: expected a controller name of the scenario, got {short_repr(controller)}")
    files = _scenario_files(doc.get("scenarios"), scenario, os.path.dirname(os.path.abspath(path)))
    overrides = [(str(k), v) for k, v in fixed.items()] + ([("active", controller)] if controller else [])
    cases = _cases_of(files, overrides, doc.get("monte_carlo"))
    if workers is not None:
        workers()
    _check_params(params, cases, jobs)
    limit = doc.get("limit_deg")
    if limit is not None:
        limit = number(_bound(limit, "limit_deg"), "limit_deg", greater=0.0)
        if len(cases) != 1:
            raise ConfigError(f"limit_deg: one limit for {len(cases)} scenarios; leave it out (computed per case)")
    return TuneSpace(os.path.abspath(path), params, objective,
                     choice(doc.get("direction", "minimize"), "direction", DIRECTIONS), constraints, tuple(cases),
                     choice(doc.get("aggregate", "mean"), "aggregate", AGGREGATES), limit, controller,
                     tuple(overrides))


def load_space(path: str, scenario: str, *, jobs: int = 1, workers: Callable[[], None] | None = None) -> TuneSpace:
    """Read and validate a space file over ``scenario`` (errors: one line naming the key; the checks on ``jobs``
    workers, started by ``workers``: :func:`space_from_dict`)."""
    if not os.path.isfile(path):
        raise ConfigError(f"--space: file not found: {path}")
    with open(path, encoding="utf-8") as fh:
        data = safe_yaml.load(fh.read(), path)
    return space_from_dict(data, scenario, path, jobs=jobs, workers=workers)
