"""The core of ``aeroelastic identify`` for every model type: what the command and the API's ``identify`` run.

:class:`IdentifySettings` holds the command's options as typed fields (named as its flags: ``memory`` is
``--memory``, ``force`` is ``--force``), validated once by :func:`identify_model`, which identifies
(Volterra kernels in open or closed loop, from the simulator or from bags; or a peer's model:
``subspace``, ``koopman``, ``sindy``, ``narx``, or DeePC's data record), writes ``out`` and returns the result with
the report of ``identify --json``. Bad settings raise :class:`ConfigError` naming the flag, before any work.
``volterra_mpc/cli.py`` (the command) parses, calls it and prints; ``aeroelastic_control.api.identify`` calls
it with keywords.
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from aeroelastic_control.core.errors import ConfigError, DataError
from aeroelastic_control.simulation.scenario import controller_entry, load_scenario
from aeroelastic_sim.model import PlantParameters
from aeroelastic_sim.unsteady import AERODYNAMICS, Aerodynamics
from lqr_baseline.controller import LQRController
from volterra_mpc.deepc_data import Record
from volterra_mpc.identification import IdentificationResult, identify, identify_from_records
from volterra_mpc.identification_closed_loop import (closed_loop_config, design_model, identify_closed_loop,
                                                     identify_closed_loop_from_records, open_loop_problem,
                                                     validate_closed_loop)
from volterra_mpc.identification_config import default_config
from volterra_mpc.identification_validation import held_out_errors_by_order
from volterra_mpc.kernels import KernelSet
from volterra_mpc.peer_fit import FitOptions
from volterra_mpc.peer_identify import (CLOSED_LOOP_AMPLITUDE_DEG, DEFAULT_AMPLITUDE_DEG, DEFAULT_RECORD_S,
                                        IDENTIFY_MODELS, closed_loop_record, identify_peer, options_with,
                                        simulated_record, write_record)


def _stderr(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


@dataclass(frozen=True)
class IdentifySettings:
    """The options of ``aeroelastic identify``, one field a flag (see ``aeroelastic identify --help``).

    Attributes
    ----------
    model : str
        ``volterra`` (the kernels), ``subspace``, ``koopman``, ``sindy``, ``narx`` or ``deepc`` (its data record).
    airspeed : float, optional
        Free-stream velocity, m/s (``--airspeed``); from the bags or the scenario when they give it.
    order : int, optional
        Highest Volterra order, 1-3 (required for ``volterra``).
    degree, observables, centers, record_s
        The peers' options (``--degree``, ``--observables``, ``--centers``, ``--record-s``).
    lags : str or tuple of int, optional
        narx: the lags of pitch, plunge and flap (``--lags P,H,U``; default 2,2,2).
    terms : int, optional
        narx: FROLS's regressors per output (``--terms``; default: the Akaike criterion's choice).
    memory : tuple of float, optional
        ``--memory``: V0..V{order} in s (one value, the window, in closed loop).
    out : str, optional
        The file to write (``.npz``); ``force`` replaces an existing one.
    quick, seed
        A quarter of the training data; the seed of the draws.
    from_bag : tuple of str, optional
        Fit to recorded runs (``--from-bag``); ``v0_from`` takes V0 from a kernel file.
    closed_loop : str, optional
        None: open loop; ``""``: closed loop under an LQR at ``airspeed``; a scenario file: under its
        active controller.
    aerodynamics : str, optional
        ``quasi_steady`` or ``wagner``: the plant identified.
    excitation_deg : float, optional
        Peak of the excitation (closed loop) or of the peers' open-loop record, deg.
    params : PlantParameters, optional
        The plant's parameters for open-loop Volterra identification (the API's ``plant``; the command uses
        the default plant).
    progress : callable
        Called with one line per stage (the command: stderr).
    """

    model: str = "volterra"
    airspeed: float | None = None
    order: int | None = None
    degree: int | None = None
    observables: str | None = None
    centers: int | None = None
    lags: str | tuple[int, ...] | None = None
    terms: int | None = None
    record_s: float | None = None
    memory: tuple[float, ...] | None = None
    out: str | None = None
    force: bool = False
    quick: bool = False
    seed: int = 0
    from_bag: tuple[str, ...] | None = None
    v0_from: str | None = None
    closed_loop: str | None = None
    aerodynamics: str | None = None
    excitation_deg: float | None = None
    params: PlantParameters | None = None
    progress: Callable[[str], None] = field(default=_stderr, compare=False)


@dataclass
class IdentifyOutcome:
    """What :func:`identify_model` made.

    Attributes
    ----------
    result : object
        An :class:`~volterra_mpc.identification.IdentificationResult` for ``volterra``; the peer's model
        (``subspace``, ``koopman``, ``sindy``: what ``controllers.<name>.model`` of a ``peer_mpc`` loads); DeePC's
        data ``Record`` for ``deepc``.
    report : dict
        The dict ``aeroelastic identify --json`` prints (held-out NMSE, basis sizes, timings, ``out``).
    airspeed : float
        The airspeed identified at, m/s.
    """

    result: Any
    report: dict[str, Any]
    airspeed: float

    @property
    def kernels(self) -> Any:
        """The kernel set (:class:`~volterra_mpc.kernels.KernelSet`) of a ``volterra`` identification."""
        if not hasattr(self.result, "kernels"):
            raise AttributeError("kernels: only a volterra identification has kernels (see .result)")
        return self.result.kernels


def identify_model(args: IdentifySettings) -> IdentifyOutcome:
    """Identify what ``args`` asks, and write ``args.out``.

    Parameters
    ----------
    args : IdentifySettings
        The options; checked here, before any work.

    Returns
    -------
    IdentifyOutcome
        The result, the report of ``identify --json`` and the airspeed.

    Raises
    ------
    ConfigError
        A bad, missing or misplaced option, naming its flag.
    """
    if args.model not in IDENTIFY_MODELS:
        raise ConfigError(f"--model {args.model}: unknown model type; expected one of {', '.join(IDENTIFY_MODELS)}")
    if args.order is not None and args.order not in (1, 2, 3):
        raise ConfigError(f"--order: must be 1, 2 or 3, got {args.order!r}")
    if args.params is not None and (args.model != "volterra" or args.closed_loop is not None or args.from_bag):
        raise ConfigError("--params: only for open-loop Volterra identification on the simulator (closed loop: "
                          "the scenario's plant; bags: the plant recorded)")
    if args.model != "volterra":
        return _identify_peer(args)
    result, config = _identify_volterra(args)
    if args.out is not None:
        result.kernels.save(args.out, overwrite=args.force)
        args.progress(f"wrote {args.out}")
    report = dict(result.report)
    report["out"] = args.out
    report["kernels"] = result.kernels.summary()
    return IdentifyOutcome(result, report, config.airspeed)


def _identify_volterra(args: IdentifySettings) -> tuple[Any, Any]:

    if args.order is None:
        raise ConfigError("--order is required with --model volterra (1, 2 or 3)")
    for flag, value in (("--degree", args.degree), ("--record-s", args.record_s), ("--observables", args.observables),
                        ("--centers", args.centers), ("--lags", args.lags), ("--terms", args.terms)):
        if value is not None:
            raise ConfigError(f"{flag}: only for the peers' models (--model subspace|koopman|sindy|narx|deepc)")
    if args.out is not None:
        _check_out_file(args.out)
        if os.path.exists(args.out) and not args.force:
            raise ConfigError(f"--out {args.out}: file exists (add --force to replace it)")
    if args.closed_loop is not None:
        result, config = _closed_loop(args)
    else:
        if args.excitation_deg is not None:
            raise ConfigError("--excitation-deg needs --closed-loop")
        if args.memory is not None and len(args.memory) != args.order + 1:
            raise ConfigError(f"--memory needs {args.order + 1} values (V0..V{args.order}, s), got {len(args.memory)}")
        if args.v0_from is not None and args.from_bag is None:
            raise ConfigError("--v0-from needs --from-bag")
        runs = _read_bags(args.from_bag, args.progress) if args.from_bag is not None else None
        airspeed, dt = _flight_condition(args, runs)
        params = {} if args.params is None else {"params": args.params}
        config = _at_dt(default_config(airspeed, args.order, memory_s=args.memory, quick=args.quick, seed=args.seed,
                                       aerodynamics=_aerodynamics(args.aerodynamics, runs, None), **params), dt)
        _refuse_open_loop_beyond_flutter(config, "--from-bag" if runs is not None else "--airspeed")
        if runs is not None:
            result = _identify_from_bags(args, config, runs)
        else:
            result = identify(config, progress=args.progress)
    return result, config


def _lags(value: str | tuple[int, ...] | None) -> tuple[int, ...] | None:
    """``--lags P,H,U`` (or the API's tuple): three integers >= 1 (ConfigError otherwise)."""
    if value is None:
        return None
    try:
        values = tuple(int(v) for v in (value.split(",") if isinstance(value, str) else value))
    except (TypeError, ValueError):
        values = ()
    if len(values) != 3 or min(values) < 1:
        raise ConfigError(f"--lags {value}: three integers >= 1 expected, the lags of pitch, plunge and flap")
    return values


def _check_peer_flags(args: IdentifySettings) -> tuple[int, ...] | None:
    """The options of ``identify --model PEER`` that belong to another model, checked; the NARX lags."""
    for flag, value in (("--order", args.order), ("--v0-from", args.v0_from), ("--memory", args.memory)):
        if value is not None:
            raise ConfigError(f"{flag}: only with --model volterra (the peers are fitted to one record: open- or "
                              "closed-loop, or one bag)")
    for flag, value, models in (("--degree", args.degree, ("koopman", "sindy", "narx")),
                                ("--lags", args.lags, ("narx",)), ("--terms", args.terms, ("narx",)),
                                ("--observables", args.observables, ("koopman",)),
                                ("--centers", args.centers, ("koopman",))):
        if value is not None and args.model not in models:
            raise ConfigError(f"{flag}: only with --model {' or '.join(models)}")
    if args.terms is not None and args.terms < 1:
        raise ConfigError(f"--terms {args.terms}: at least 1 regressor per output")
    return _lags(args.lags)


def _identify_peer(args: IdentifySettings) -> IdentifyOutcome:
    """``identify --model subspace|koopman|sindy|narx|deepc``: the model file (deepc: its data record) and the
    report; the record is simulated on (or, from a bag, recorded on) the plant of ``aerodynamics``."""
    lags = _check_peer_flags(args)
    if args.closed_loop is not None and args.from_bag is not None:
        raise ConfigError("--closed-loop with --from-bag: a peer is fitted to the bag's record as it is; drop "
                          "--closed-loop")
    if args.out is not None:
        _check_out_file(args.out)
        if os.path.exists(args.out) and not args.force:
            raise ConfigError(f"--out {args.out}: file exists (add --force to replace it)")
    runs = _read_bags(args.from_bag, args.progress) if args.from_bag is not None else None
    if runs is not None and len(runs) != 1:
        raise ConfigError(f"--from-bag: a {args.model} model is fitted to one record; give one bag, got {len(runs)}")
    controller = None
    if args.closed_loop is not None:
        factory, airspeed, params, dt, scenario = _closed_loop_factory(args)
        plant = _aerodynamics(args.aerodynamics, None, scenario).plant(airspeed, params)
        controller = factory(plant)
    else:
        airspeed, dt = _flight_condition(args, runs)
        dt = 0.01 if dt is None else dt
        plant = _aerodynamics(args.aerodynamics, runs, None).plant(airspeed, PlantParameters())
    default_amplitude = DEFAULT_AMPLITUDE_DEG if controller is None else CLOSED_LOOP_AMPLITUDE_DEG
    amplitude = default_amplitude if args.excitation_deg is None else args.excitation_deg
    seconds = DEFAULT_RECORD_S if args.record_s is None else args.record_s
    if controller is not None:
        record = closed_loop_record(plant, controller, dt, seconds=seconds, amplitude_deg=amplitude, seed=args.seed)
    elif runs is None:

        problem = open_loop_problem(plant, seconds)
        if problem is not None:
            raise ConfigError(f"--airspeed: {problem}")
        record = simulated_record(plant, dt, seconds=seconds, amplitude_deg=amplitude, seed=args.seed)
    else:

        path, run = runs[0]
        flap, states = np.asarray(run.flap, float), np.asarray(run.states, float)
        record = Record(flap[:len(states) - 1], states, path)
        if open_loop_problem(plant, 1.0) is not None:  # above flutter: the held-out windows in closed loop
            controller = LQRController(design_model(plant))
    options = options_with(FitOptions(), degree=args.degree, observables=args.observables, centers=args.centers,
                           lags=lags, terms=args.terms)
    result, report = identify_peer(args.model, record, plant, dt, options, amplitude, controller)
    if args.out is not None:
        if args.model == "deepc":
            write_record(result, dt, args.out)
        else:
            result.save(args.out, overwrite=args.force)
        args.progress(f"wrote {args.out}")
    report["out"] = args.out
    return IdentifyOutcome(result, report, airspeed)


def _check_out_file(path: str) -> None:
    """ConfigError naming ``--out`` unless ``path`` can be written as a file (checked before any work)."""
    if os.path.isdir(path):
        raise ConfigError(f"--out {path}: is a directory (give the kernel file's name, e.g. "
                          f"{os.path.join(path, 'kernels.npz')})")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        what = "is not a directory" if os.path.exists(parent) else "does not exist"
        raise ConfigError(f"--out {path}: directory {parent} {what}")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"--out {path}: cannot write in {parent} (permission denied)")


def _at_dt(config: Any, dt: float | None) -> Any:
    """``config`` at the bags' (or scenario's) step: the same memories in s, records of as many s."""
    if dt is None or dt == config.dt:
        return config
    steps = max(int(round(config.excitation.record_steps * config.dt / dt)), 1)
    return replace(config, dt=dt, excitation=replace(config.excitation, record_steps=steps))


def _refuse_open_loop_beyond_flutter(config: Any, option: str) -> None:
    """One-line ConfigError, before any work, when open-loop identification cannot work at this airspeed."""

    problem = open_loop_problem(config.plant(), max(config.memory_s))
    if problem is not None:
        raise ConfigError(f"{option}: {problem}")


def _aerodynamics(flag: str | None, runs: list[tuple[str, Any]] | None, scenario: Any) -> Any:
    """The plant's :class:`~aeroelastic_sim.unsteady.Aerodynamics`: ``--aerodynamics``, else the bags' recorded
    model (each bag that records one must agree with it and with the flag), else the scenario's, else
    quasi-steady."""
    recorded = [(path, run.aerodynamics) for path, run in runs or () if run.aerodynamics is not None]
    for path, model in recorded:
        if model not in AERODYNAMICS:
            raise ConfigError(f"--from-bag {path}: the simulator's status records aerodynamics {model!r}, not one of "
                              f"{', '.join(AERODYNAMICS)} (damaged or foreign bag)")
    for path, model in recorded:
        want = flag or recorded[0][1]
        if model != want:
            source = "--aerodynamics" if flag else f"the bag {recorded[0][0]}"
            raise ConfigError(f"--aerodynamics: the bag {path} was recorded on the {model} plant, {source} says "
                              f"{want} (kernels are labelled with the plant they were identified on)")
    if scenario is not None and flag in (None, scenario.plant.aerodynamics.model):
        return scenario.plant.aerodynamics
    model = flag or (recorded[0][1] if recorded else None)
    return Aerodynamics(model) if model else Aerodynamics()


def _closed_loop_factory(args: IdentifySettings) -> tuple[Any, float, Any, float, Any]:
    """``(controller_factory, airspeed m/s, plant parameters, dt s, scenario or None)`` of ``--closed-loop
    [SCENARIO]``: an LQR at ``--airspeed`` with default settings designed on the quasi-steady model, or the
    scenario's active controller built for the plant given (the quasi-steady design model and the simulated
    plant, as a scenario run has them)."""

    if not args.closed_loop:
        if args.airspeed is None and args.from_bag is None:
            raise ConfigError("--airspeed is required (m/s)")
        return (lambda plant: LQRController(design_model(plant))), args.airspeed, PlantParameters(), 0.01, None
    scenario = load_scenario(args.closed_loop)
    name = scenario.active
    if name is None:
        raise ConfigError(f"--closed-loop {args.closed_loop}: the scenario has no active controller to hold the plant")
    build = controller_entry(scenario.controllers[name]["type"], "build", f"controllers.{name}.type")
    settings, context = scenario.controller_settings[name], scenario.context(name)

    def factory(plant: Any) -> Any:
        return build(settings, replace(context, plant=design_model(plant), simulated_plant=plant))

    airspeed = args.airspeed if args.airspeed is not None else scenario.plant.airspeed
    return factory, airspeed, scenario.plant.params, scenario.plant.dt, scenario


def _closed_loop(args: IdentifySettings) -> tuple[Any, Any]:
    """``--closed-loop``: the identification result and its settings (from the simulator or from bags)."""

    if args.v0_from is not None:
        raise ConfigError("--v0-from: closed-loop identification fits V0 jointly with the kernels; drop --v0-from")
    if args.memory is not None and len(args.memory) != 1:
        raise ConfigError(f"--memory with --closed-loop takes one value (the window of V0 and every order, s), got "
                          f"{len(args.memory)}")
    factory, airspeed, params, dt, scenario = _closed_loop_factory(args)
    runs = _read_bags(args.from_bag, args.progress) if args.from_bag is not None else None
    if runs is not None:
        airspeed, dt = _flight_condition(replace(args, airspeed=airspeed), runs)
    kw = {} if args.excitation_deg is None else {"amplitude_deg": args.excitation_deg}
    config = _at_dt(closed_loop_config(airspeed, args.order, params=params, quick=args.quick, seed=args.seed,
                                       memory_s=args.memory[0] if args.memory else None,
                                       aerodynamics=_aerodynamics(args.aerodynamics, runs, scenario), **kw), dt)
    if runs is None:
        return identify_closed_loop(config, factory, progress=args.progress), config
    t_start = time.perf_counter()
    records = [(np.asarray(run.flap), np.asarray(run.states)) for _, run in runs]
    kernels = identify_closed_loop_from_records(records, config, progress=args.progress)
    plant = config.plant()
    by_order = validate_closed_loop(kernels, plant, factory(plant), config, progress=args.progress)
    report = {"source": [path for path, _ in runs], "closed_loop": True, "airspeed_m_s": config.airspeed,
              "aerodynamics": config.aerodynamics.model,
              "dt_s": config.dt, "held_out": by_order[kernels.order],
              "held_out_by_order": {str(r): t for r, t in by_order.items()},
              "chosen_sizes": [spec.size for spec in kernels.basis_specs],
              "timings": {"total_s": time.perf_counter() - t_start}}
    return IdentificationResult(kernels, report), config


def _read_bags(paths: tuple[str, ...] | list[str], progress: Callable[[str], None] = _stderr) -> list[tuple[str, Any]]:
    """(path, rebuilt run) of each ``--from-bag`` bag, checked to hold a complete record of flap and states."""
    from aeroelastic_control.analysis.bag_analysis import analyze_bag  # the bag reader: loaded only with --from-bag

    out = []
    for path in paths:
        try:
            run = analyze_bag(path)
        except DataError as exc:
            raise ConfigError(f"--from-bag {path}: {exc}") from None
        for problem in run.problems:
            progress(f"warning: {path}: {problem}")
        if run.steps < 1:
            raise ConfigError(f"--from-bag {path}: no complete step (state + flap applied) in the bag")
        if not (np.all(np.isfinite(run.flap)) and np.all(np.isfinite(run.states))):
            raise ConfigError(f"--from-bag {path}: the bag has steps without /aeroelastic/flap_applied or states "
                              "(damaged bag); identification needs a complete record")
        if len(run.airspeeds) > 1:
            raise ConfigError(f"--from-bag {path}: the airspeed changed during the run "
                              f"({run.airspeeds[0]:g} to {run.airspeeds[-1]:g} m/s, {len(run.airspeeds)} values); "
                              "one flight condition per bag")
        out.append((path, run))
    return out


def _flight_condition(args: IdentifySettings, runs: list[tuple[str, Any]] | None) -> tuple[float, float | None]:
    """Airspeed (m/s) and, with bags, dt (s): the bags' own, which ``--airspeed`` must match when given."""
    if runs is None:
        if args.airspeed is None:
            raise ConfigError("--airspeed is required (m/s)")
        return args.airspeed, None
    recorded = [(path, run.airspeeds[0]) for path, run in runs if run.airspeeds]
    for path, u in recorded:
        first_path, first = recorded[0]
        if not math.isclose(u, first, rel_tol=1e-9, abs_tol=1e-12):
            raise ConfigError(f"--from-bag: {first_path} was recorded at {first:g} m/s and {path} at {u:g} m/s; "
                              "kernels are identified at one airspeed")
        if args.airspeed is not None and not math.isclose(u, args.airspeed, rel_tol=1e-9, abs_tol=1e-12):
            raise ConfigError(f"--airspeed {args.airspeed:g} m/s does not match the bag {path}, recorded at "
                              f"{u:g} m/s (kernels fitted at the wrong airspeed do not predict the plant)")
    if args.airspeed is None and not recorded:
        raise ConfigError("--airspeed is required (m/s): the bags do not record the simulator's airspeed")
    airspeed = recorded[0][1] if recorded else args.airspeed
    if len(recorded) < len(runs):
        getattr(args, "progress", _stderr)(f"warning: {len(runs) - len(recorded)} bag(s) do not record their airspeed: "
                                           f"{airspeed:g} m/s assumed")
    steps = {path: run.dt_s for path, run in runs}
    first_path, dt = next(iter(steps.items()))
    for path, d in steps.items():
        if not math.isclose(d, dt, rel_tol=1e-9):
            raise ConfigError(f"--from-bag: {first_path} steps by {dt:g} s and {path} by {d:g} s; one dt for all bags")
    return airspeed, dt


def _identify_from_bags(args: IdentifySettings, config: Any, runs: list[tuple[str, Any]]) -> Any:
    """Kernels fitted to the (flap applied, state) records of bags, validated on the simulator."""

    t_start = time.perf_counter()
    records = []
    for path, run in runs:
        args.progress(f"{path}: {run.steps} steps from t = {run.t[0]:g} s, U = {config.airspeed:g} m/s, "
                  f"dt = {config.dt:g} s")
        records.append((np.asarray(run.flap), np.asarray(run.states)))
    v0 = KernelSet.load(args.v0_from, airspeed=config.airspeed, dt=config.dt) if args.v0_from else None
    kernels = identify_from_records(records, config, v0=v0, progress=args.progress)
    plant = config.plant()
    amplitude = config.validation_amplitude or config.excitation.amplitude
    by_order = held_out_errors_by_order(kernels, plant, amplitude=amplitude, steps=config.validation_steps or 1000,
                                 n_records=config.validation_records, seed=10_000, excitation=config.excitation)
    report = {"source": [path for path, _ in runs], "airspeed_m_s": config.airspeed, "dt_s": config.dt,
              "aerodynamics": config.aerodynamics.model,
              "held_out": by_order[kernels.order], "held_out_by_order": {str(r): t for r, t in by_order.items()},
              "chosen_sizes": [spec.size for spec in kernels.basis_specs],
              "timings": {"total_s": time.perf_counter() - t_start}}
    return IdentificationResult(kernels, report)
