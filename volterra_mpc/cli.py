"""``aeroelastic identify``, ``aeroelastic validate`` and ``aeroelastic kernels ...`` subcommands.

Progress goes to stderr; results (a table, or JSON with ``--json``) to
stdout. User mistakes raise :class:`ConfigError` (exit code 2).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import time
from dataclasses import replace
from typing import Any

import numpy as np

from aeroelastic_control.analysis import plotting
from aeroelastic_control.core.actuator import ActuatorLimits
from aeroelastic_control.core.errors import ConfigError, DataError
from aeroelastic_control.core.run_status import dumps
from aeroelastic_sim.simulator import Simulator
from aeroelastic_sim.model import AeroelasticPlant, PlantParameters
from aeroelastic_sim.unsteady import AERODYNAMICS, Aerodynamics


def _progress(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _memory(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--memory must be comma-separated seconds, got {text!r}") from None
    return values


def _lags(text: str | None) -> tuple[int, ...] | None:
    """``--lags P,H,U``: three integers >= 1 (ConfigError otherwise)."""
    if text is None:
        return None
    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3 or min(values) < 1:
        raise ConfigError(f"--lags {text}: three integers >= 1 expected, the lags of pitch, plunge and flap")
    return values


def register(subparsers: Any) -> None:
    """Add the kernel subcommands to the ``aeroelastic`` parser."""
    p = subparsers.add_parser("identify", help="identify Volterra kernels (simulator or recorded bag)",
                              description="Identify Volterra kernels V0..VN at one airspeed: design training "
                                          "inputs, simulate, fit by least squares with held-out basis selection, "
                                          "validate on held-out draws, chirps, steps and ramps, write a .npz.")
    p.add_argument("--airspeed", type=float, help="free-stream velocity U, m/s")
    p.add_argument("--model", default="volterra", metavar="TYPE",
                   help="what to identify: volterra (the kernels, default), subspace (N4SID), koopman (EDMDc), "
                        "sindy (SINDYc), narx (polynomial NARX, FROLS), or deepc (its data record); the peers write one model file format "
                        "(docs/peers.md) for controllers.<name>.model of a peer_mpc controller")
    p.add_argument("--order", type=int, default=None, choices=(1, 2, 3),
                   help="highest Volterra order (required with --model volterra)")
    p.add_argument("--degree", type=int, default=None, choices=(1, 2, 3),
                   help="koopman: highest degree of the polynomial observables; sindy: of the library; narx: of the polynomial (default 2)")
    p.add_argument("--lags", default=None, metavar="P,H,U",
                   help="narx: the lags of pitch, plunge and flap (default 2,2,2)")
    p.add_argument("--terms", type=int, default=None,
                   help="narx: FROLS's regressors per output (default: chosen by the Akaike criterion)")
    p.add_argument("--observables", default=None, choices=("polynomial", "rbf"),
                   help="koopman: polynomial observables (up to --degree, default) or the state and Gaussian RBFs")
    p.add_argument("--centers", type=int, default=None, help="koopman rbf: number of centres (default 20)")
    p.add_argument("--record-s", type=float, default=None,
                   help="peers: length of the simulated open-loop record, s (default 10)")
    p.add_argument("--memory", type=_memory, default=None,
                   help="memory of V0,V1,..,VN in s, comma separated (default 4,4,2,2 with fading memory, "
                        "a 4 s window otherwise); with --closed-loop one value, the window (default 2 s, shorter "
                        "above flutter: the longest MPC horizon the set will serve)")
    p.add_argument("--out", default=None, help="output kernel file (.npz)")
    p.add_argument("--force", action="store_true", help="replace an existing --out file")
    p.add_argument("--quick", action="store_true", help="a quarter of the training data (for trying things)")
    p.add_argument("--seed", type=int, default=0, help="seed of the training draws")
    p.add_argument("--from-bag", default=None, nargs="+", metavar="BAG",
                   help="fit to recorded runs instead (one record per bag: flap applied and state, e.g. bags of "
                        "`aeroelastic run --ros` or `aeroelastic record` on a testbed), at the bags' airspeed and "
                        "dt (--airspeed, if given, must match; needed for bags that do not record it)")
    p.add_argument("--v0-from", default=None, metavar="KERNELS.npz",
                   help="with --from-bag: take V0 from this kernel set instead of fitting it from the bags "
                        "(a bag of one run rarely spans the four initial-state directions V0 needs)")
    p.add_argument("--closed-loop", nargs="?", const="", default=None, metavar="SCENARIO",
                   help="identify in closed loop (needed above the flutter speed): a stabilising controller holds "
                        "the plant while the excitation is added to its flap command, and the plant's kernels are "
                        "fitted to the applied flap and the states; the controller is an LQR designed at "
                        "--airspeed, or SCENARIO's active controller (its plant parameters and dt; --airspeed "
                        "defaults to its airspeed); with --from-bag: fit the bags' closed-loop records")
    p.add_argument("--aerodynamics", choices=("quasi_steady", "wagner"), default=None,
                   help="the plant identified (plant.aerodynamics): the simulator's model, and the kernel file's "
                        "label (default: SCENARIO's with --closed-loop SCENARIO, the bags' recorded one with "
                        "--from-bag, else quasi_steady); the controller holding the plant in closed loop is designed "
                        "on the quasi-steady model unless SCENARIO's says otherwise (design_model)")
    p.add_argument("--excitation-deg", type=float, default=None,
                   help="with --closed-loop: peak of the excitation added to the command, deg (default 1); peers: "
                        "peak of the open-loop record's flap (default 5)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=cmd_identify)

    v = subparsers.add_parser("validate", help="compare a kernel set's prediction with the simulator",
                              description="Run the simulator on a flap input (CSV columns t,flap_deg; flap held "
                                          "over each step, t spaced by the kernels' dt) and compare the kernel "
                                          "prediction of pitch with it.")
    v.add_argument("kernels", help="kernel file (.npz)")
    v.add_argument("--input", required=True, help="CSV file with columns t,flap_deg")
    v.add_argument("--pitch0-deg", type=float, default=0.0, help="initial pitch, deg (other states 0)")
    v.add_argument("--order", type=int, default=None, help="use terms up to this order (default all)")
    v.add_argument("--json", action="store_true", help="print JSON (nmse, max_error_deg, t, predicted_pitch_deg, "
                                                       "simulated_pitch_deg)")
    v.set_defaults(func=cmd_validate)

    k = subparsers.add_parser("kernels", help="inspect kernel files")
    ksub = k.add_subparsers(dest="kernels_command", metavar="ACTION")
    ksub.required = True
    kp = ksub.add_parser("plot", help="plot V0, V1 and V2 (and a V3 slice) to an image")
    kp.add_argument("kernels", help="kernel file (.npz)")
    kp.add_argument("--out", required=True, help="image file (.png, .pdf, .svg)")
    kp.set_defaults(func=cmd_kernels_plot)
    ki = ksub.add_parser("info", help="print a kernel file's metadata as JSON")
    ki.add_argument("kernels", help="kernel file (.npz)")
    ki.set_defaults(func=cmd_kernels_info)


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


def cmd_identify(args: argparse.Namespace) -> int:
    # scipy through the basis: 1 s, loaded only by the subcommands that use it
    from volterra_mpc.identification import identify
    from volterra_mpc.identification_config import default_config
    from volterra_mpc.peer_identify import IDENTIFY_MODELS

    if args.model not in IDENTIFY_MODELS:
        raise ConfigError(f"--model {args.model}: unknown model type; expected one of {', '.join(IDENTIFY_MODELS)}")
    if args.model != "volterra":
        return _identify_peer(args)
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
        runs = _read_bags(args.from_bag) if args.from_bag is not None else None
        airspeed, dt = _flight_condition(args, runs)
        config = _at_dt(default_config(airspeed, args.order, memory_s=args.memory, quick=args.quick, seed=args.seed,
                                       aerodynamics=_aerodynamics(args.aerodynamics, runs, None)), dt)
        _refuse_open_loop_beyond_flutter(config, "--from-bag" if runs is not None else "--airspeed")
        if runs is not None:
            result = _identify_from_bags(args, config, runs)
        else:
            result = identify(config, progress=_progress)
    if args.out is not None:
        result.kernels.save(args.out, overwrite=args.force)
        _progress(f"wrote {args.out}")
    report = dict(result.report)
    report["out"] = args.out
    report["kernels"] = result.kernels.summary()
    if args.json:
        print(dumps(report))
    else:
        print(f"held-out pitch NMSE at U = {config.airspeed:g} m/s "
              f"(peak {report['held_out'][next(iter(report['held_out']))]['amplitude_deg']:.3g} deg inputs):")
        kinds = list(report["held_out"])
        print("order  " + "  ".join(f"{k:>10s}" for k in kinds))
        for r, table in report["held_out_by_order"].items():
            print(f"{r:>5s}  " + "  ".join(f"{table[k]['nmse']:10.3e}" for k in kinds))
        print(f"basis sizes {report['chosen_sizes']}, identification {report['timings']['total_s']:.1f} s")
    return 0


def _check_peer_flags(args: argparse.Namespace) -> tuple[int, ...] | None:
    """The flags of ``identify --model PEER`` that belong to another model, checked; the NARX lags."""
    for flag, value in (("--order", args.order), ("--v0-from", args.v0_from), ("--memory", args.memory)):
        if value is not None:
            raise ConfigError(f"{flag}: only with --model volterra (the peers are fitted to one record: open- or "
                              "closed-loop, or one bag)")
    for flag, value, models in (("--degree", args.degree, ("koopman", "sindy", "narx")), ("--lags", args.lags, ("narx",)),
                                ("--terms", args.terms, ("narx",)),
                                ("--observables", args.observables, ("koopman",)),
                                ("--centers", args.centers, ("koopman",))):
        if value is not None and args.model not in models:
            raise ConfigError(f"{flag}: only with --model {' or '.join(models)}")
    if args.terms is not None and args.terms < 1:
        raise ConfigError(f"--terms {args.terms}: at least 1 regressor per output")
    return _lags(args.lags)


def _identify_peer(args: argparse.Namespace) -> int:
    """``identify --model subspace|koopman|sindy|narx|deepc``: the model file (deepc: its data record) and the report."""
    # the peers' fits (pysindy, nfoursid): loaded only by this subcommand
    from volterra_mpc.deepc_data import Record
    from volterra_mpc.peer_fit import FitOptions
    from volterra_mpc.peer_identify import (CLOSED_LOOP_AMPLITUDE_DEG, DEFAULT_AMPLITUDE_DEG, DEFAULT_RECORD_S,
                                            closed_loop_record, identify_peer, options_with, simulated_record,
                                            write_record)

    lags = _check_peer_flags(args)
    if args.closed_loop is not None and args.from_bag is not None:
        raise ConfigError("--closed-loop with --from-bag: a peer is fitted to the bag's record as it is; drop "
                          "--closed-loop")
    if args.out is not None:
        _check_out_file(args.out)
        if os.path.exists(args.out) and not args.force:
            raise ConfigError(f"--out {args.out}: file exists (add --force to replace it)")
    runs = _read_bags(args.from_bag) if args.from_bag is not None else None
    if runs is not None and len(runs) != 1:
        raise ConfigError(f"--from-bag: a {args.model} model is fitted to one record; give one bag, got {len(runs)}")
    controller = None
    if args.closed_loop is not None:
        factory, airspeed, params, dt, _ = _closed_loop_factory(args)
        plant = AeroelasticPlant(airspeed, params)
        controller = factory(plant)
    else:
        airspeed, dt = _flight_condition(args, runs)
        dt = 0.01 if dt is None else dt
        plant = AeroelasticPlant(airspeed)
    default_amplitude = DEFAULT_AMPLITUDE_DEG if controller is None else CLOSED_LOOP_AMPLITUDE_DEG
    amplitude = default_amplitude if args.excitation_deg is None else args.excitation_deg
    seconds = DEFAULT_RECORD_S if args.record_s is None else args.record_s
    if controller is not None:
        record = closed_loop_record(plant, controller, dt, seconds=seconds, amplitude_deg=amplitude, seed=args.seed)
    elif runs is None:
        # scipy through the basis: loaded only by the subcommands that use it
        from volterra_mpc.identification_closed_loop import open_loop_problem

        problem = open_loop_problem(plant, seconds)
        if problem is not None:
            raise ConfigError(f"--airspeed: {problem}")
        record = simulated_record(plant, dt, seconds=seconds, amplitude_deg=amplitude, seed=args.seed)
    else:
        # the LQR and the open-loop check: loaded only by this subcommand
        from lqr_baseline.controller import LQRController
        from volterra_mpc.identification_closed_loop import open_loop_problem

        path, run = runs[0]
        flap, states = np.asarray(run.flap, float), np.asarray(run.states, float)
        record = Record(flap[:len(states) - 1], states, path)
        if open_loop_problem(plant, 1.0) is not None:  # above flutter: the held-out windows in closed loop
            controller = LQRController(plant)
    options = options_with(FitOptions(), degree=args.degree, observables=args.observables, centers=args.centers,
                           lags=lags, terms=args.terms)
    result, report = identify_peer(args.model, record, plant, dt, options, amplitude, controller)
    if args.out is not None:
        if args.model == "deepc":
            write_record(result, dt, args.out)
        else:
            result.save(args.out, overwrite=args.force)
        _progress(f"wrote {args.out}")
    report["out"] = args.out
    if args.json:
        print(dumps(report))
    elif args.model == "deepc":
        print(f"deepc record: {report['record_samples']} samples, input Hankel rank {report['input_rank']}")
    else:
        print(f"{args.model} model at U = {airspeed:g} m/s, held-out pitch NMSE over 1 s windows from rest: " +
              ", ".join(f"{k} {v:.3e}" for k, v in report["held_out_nmse"].items()))
    return 0


def _at_dt(config: Any, dt: float | None) -> Any:
    """``config`` at the bags' (or scenario's) step: the same memories in s, records of as many s."""
    if dt is None or dt == config.dt:
        return config
    steps = max(int(round(config.excitation.record_steps * config.dt / dt)), 1)
    return replace(config, dt=dt, excitation=replace(config.excitation, record_steps=steps))


def _refuse_open_loop_beyond_flutter(config: Any, option: str) -> None:
    """One-line ConfigError, before any work, when open-loop identification cannot work at this airspeed."""
    # scipy through the basis: loaded only by the subcommands that use it
    from volterra_mpc.identification_closed_loop import open_loop_problem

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


def _closed_loop_factory(args: argparse.Namespace) -> tuple[Any, float, Any, float, Any]:
    """``(controller_factory, airspeed m/s, plant parameters, dt s, scenario or None)`` of ``--closed-loop
    [SCENARIO]``: an LQR at ``--airspeed`` with default settings designed on the quasi-steady model, or the
    scenario's active controller built for the plant given (the quasi-steady design model and the simulated
    plant, as a scenario run has them)."""
    # the controllers and scenarios (top layer and the LQR): loaded only by --closed-loop
    from aeroelastic_control.simulation.scenario import controller_entry, load_scenario
    from aeroelastic_sim.model import PlantParameters
    from lqr_baseline.controller import LQRController
    from volterra_mpc.identification_closed_loop import design_model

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


def _closed_loop(args: argparse.Namespace) -> tuple[Any, Any]:
    """``--closed-loop``: the identification result and its settings (from the simulator or from bags)."""
    # scipy through the basis: loaded only by the subcommands that use it
    from volterra_mpc.identification import IdentificationResult
    from volterra_mpc.identification_closed_loop import (closed_loop_config, identify_closed_loop,
                                                         identify_closed_loop_from_records, validate_closed_loop)

    if args.v0_from is not None:
        raise ConfigError("--v0-from: closed-loop identification fits V0 jointly with the kernels; drop --v0-from")
    if args.memory is not None and len(args.memory) != 1:
        raise ConfigError(f"--memory with --closed-loop takes one value (the window of V0 and every order, s), got "
                          f"{len(args.memory)}")
    factory, airspeed, params, dt, scenario = _closed_loop_factory(args)
    runs = _read_bags(args.from_bag) if args.from_bag is not None else None
    if runs is not None:
        airspeed, dt = _flight_condition(argparse.Namespace(**{**vars(args), "airspeed": airspeed}), runs)
    kw = {} if args.excitation_deg is None else {"amplitude_deg": args.excitation_deg}
    config = _at_dt(closed_loop_config(airspeed, args.order, params=params, quick=args.quick, seed=args.seed,
                                       memory_s=args.memory[0] if args.memory else None,
                                       aerodynamics=_aerodynamics(args.aerodynamics, runs, scenario), **kw), dt)
    if runs is None:
        return identify_closed_loop(config, factory, progress=_progress), config
    t_start = time.perf_counter()
    records = [(np.asarray(run.flap), np.asarray(run.states)) for _, run in runs]
    kernels = identify_closed_loop_from_records(records, config, progress=_progress)
    plant = config.plant()
    by_order = validate_closed_loop(kernels, plant, factory(plant), config, progress=_progress)
    report = {"source": [path for path, _ in runs], "closed_loop": True, "airspeed_m_s": config.airspeed,
              "aerodynamics": config.aerodynamics.model,
              "dt_s": config.dt, "held_out": by_order[kernels.order],
              "held_out_by_order": {str(r): t for r, t in by_order.items()},
              "chosen_sizes": [spec.size for spec in kernels.basis_specs],
              "timings": {"total_s": time.perf_counter() - t_start}}
    return IdentificationResult(kernels, report), config


def _read_bags(paths: list[str]) -> list[tuple[str, Any]]:
    """(path, rebuilt run) of each ``--from-bag`` bag, checked to hold a complete record of flap and states."""
    from aeroelastic_control.analysis.bag_analysis import analyze_bag  # the bag reader: loaded only with --from-bag

    out = []
    for path in paths:
        try:
            run = analyze_bag(path)
        except DataError as exc:
            raise ConfigError(f"--from-bag {path}: {exc}") from None
        for problem in run.problems:
            _progress(f"warning: {path}: {problem}")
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


def _flight_condition(args: argparse.Namespace, runs: list[tuple[str, Any]] | None) -> tuple[float, float | None]:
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
        _progress(f"warning: {len(runs) - len(recorded)} bag(s) do not record their airspeed: {airspeed:g} m/s assumed")
    steps = {path: run.dt_s for path, run in runs}
    first_path, dt = next(iter(steps.items()))
    for path, d in steps.items():
        if not math.isclose(d, dt, rel_tol=1e-9):
            raise ConfigError(f"--from-bag: {first_path} steps by {dt:g} s and {path} by {d:g} s; one dt for all bags")
    return airspeed, dt


def _identify_from_bags(args: argparse.Namespace, config: Any, runs: list[tuple[str, Any]]) -> Any:
    """Kernels fitted to the (flap applied, state) records of bags, validated on the simulator."""
    # scipy through the basis: 1 s, loaded only by the subcommands that use it
    from volterra_mpc.identification import IdentificationResult, identify_from_records
    from volterra_mpc.identification_validation import held_out_errors_by_order
    from volterra_mpc.kernels import KernelSet

    t_start = time.perf_counter()
    records = []
    for path, run in runs:
        _progress(f"{path}: {run.steps} steps from t = {run.t[0]:g} s, U = {config.airspeed:g} m/s, "
                  f"dt = {config.dt:g} s")
        records.append((np.asarray(run.flap), np.asarray(run.states)))
    v0 = KernelSet.load(args.v0_from, airspeed=config.airspeed, dt=config.dt) if args.v0_from else None
    kernels = identify_from_records(records, config, v0=v0, progress=_progress)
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


def _read_flap_csv(path: str) -> tuple[np.ndarray, np.ndarray]:
    if not os.path.isfile(path):
        raise ConfigError(f"--input {path}: no such file")
    try:
        with open(path, newline="") as fh:
            reader = csv.DictReader(fh)
            fields = [f.strip() for f in (reader.fieldnames or [])]
            if "t" not in fields or "flap_deg" not in fields:
                raise ConfigError(f"--input {path}: needs a header with columns t,flap_deg, got {fields}")
            t, flap = [], []
            for line, row in enumerate(reader, start=2):
                row = {k.strip(): v for k, v in row.items() if k is not None}
                try:
                    t.append(float(row["t"]))
                    flap.append(float(row["flap_deg"]))
                except (TypeError, ValueError):
                    raise ConfigError(f"--input {path}: line {line}: t and flap_deg must be numbers") from None
    except UnicodeDecodeError:
        raise ConfigError(f"--input {path}: not a text CSV file") from None
    if len(t) < 1:
        raise ConfigError(f"--input {path}: no data rows")
    ta, fa = np.array(t), np.array(flap)
    if not (np.all(np.isfinite(ta)) and np.all(np.isfinite(fa))):
        raise ConfigError(f"--input {path}: non-finite values")
    return ta, fa


def cmd_validate(args: argparse.Namespace) -> int:
    # scipy through the basis: 1 s, loaded only by the subcommands that use it
    from volterra_mpc.identification_validation import nmse
    from volterra_mpc.kernels import KernelSet
    from volterra_mpc.predictor import predict_sequence

    kernels = KernelSet.load(args.kernels)
    t, flap_deg = _read_flap_csv(args.input)
    if t.size > 1:
        steps = np.diff(t)
        if not np.allclose(steps, kernels.dt, rtol=1e-6, atol=1e-9):
            raise ConfigError(f"--input {args.input}: t must be spaced by the kernels' dt = {kernels.dt:g} s "
                              f"(got steps {steps.min():g} .. {steps.max():g} s)")
    if not math.isfinite(args.pitch0_deg):
        raise ConfigError("--pitch0-deg must be finite")
    x0 = np.array([0.0, math.radians(args.pitch0_deg), 0.0, 0.0])
    limits = ActuatorLimits()
    plant = Aerodynamics(kernels.aerodynamics).plant(kernels.airspeed, PlantParameters())  # the plant identified
    sim = Simulator(plant, dt=kernels.dt, limits=limits, initial_state=x0)
    states, applied = sim.simulate(np.radians(flap_deg))
    pitch, _ = predict_sequence(kernels, x0, applied, order=args.order)
    true = states[:, 1]
    err = float(nmse(pitch, true))
    result = {
        "kernels": args.kernels, "input": args.input, "airspeed_m_s": kernels.airspeed,
        "order": args.order or kernels.order, "pitch0_deg": args.pitch0_deg,
        "flap_limit_deg": math.degrees(limits.flap_limit),
        "nmse": err, "max_error_deg": float(np.degrees(np.max(np.abs(pitch - true)))),
        "t": (t[0] + np.arange(true.size) * kernels.dt).tolist(),
        "predicted_pitch_deg": np.degrees(pitch).tolist(),
        "simulated_pitch_deg": np.degrees(true).tolist(),
    }
    if args.json:
        print(dumps(result))
    else:
        print(f"pitch NMSE {err:.3e}, max error {result['max_error_deg']:.4g} deg over {true.size} samples "
              f"(U = {kernels.airspeed:g} m/s, order {result['order']})")
    return 0


def cmd_kernels_info(args: argparse.Namespace) -> int:
    # scipy through the basis: 1 s, loaded only by the subcommands that use it
    from volterra_mpc.kernels import KernelSet

    print(dumps(KernelSet.load(args.kernels).metadata()))
    return 0


def cmd_kernels_plot(args: argparse.Namespace) -> int:
    # scipy through the basis: 1 s, loaded only by the subcommands that use it
    from volterra_mpc.kernels import STATE_NAMES, KernelSet

    k = KernelSet.load(args.kernels)
    out_dir = os.path.dirname(os.path.abspath(args.out))
    if not os.path.isdir(out_dir):
        raise ConfigError(f"--out {args.out}: directory {out_dir} does not exist")
    panels = 2 + (1 if k.order >= 2 else 0) + (1 if k.order >= 3 else 0)
    fig, axes = plotting.pyplot().subplots(2, panels, figsize=(4.2 * panels, 7.0), squeeze=False)
    for row, output in enumerate(("pitch", "plunge")):
        ax = axes[row][0]
        t0 = k.time_grid(0)
        v0 = k.sampled(0, output)
        for s, name in enumerate(STATE_NAMES):
            ax.plot(t0, v0[:, s] / max(np.max(np.abs(v0[:, s])), 1e-300), label=name)
        ax.set_title(f"V0 {output} (each normalised)")
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=7)
        ax = axes[row][1]
        ax.plot(k.time_grid(1), k.sampled(1, output))
        ax.set_title(f"V1 {output} [{'1/s' if output == 'pitch' else 'm/(rad s)'}]")
        ax.set_xlabel("lag [s]")
        if k.order >= 2:
            plotting.plot_symmetric_map(fig, axes[row][2], k.sampled(2, output), k.time_grid(2), f"V2 {output}")
        if k.order >= 3:
            f = k.bases[2]
            c = k.coefficient(3, output)
            m = int(np.argmax(np.abs(k.sampled(1, output)[:f.shape[0]])))
            # Slice V3[:, :, m] at the lag of V1's peak: a full V3 grid is M**3 values.
            lags = k.time_grid(3)
            plotting.plot_symmetric_map(fig, axes[row][3], f @ (c @ f[m]) @ f.T / k.dt ** 3, lags,
                                        f"V3 {output}, third lag {lags[m]:.2f} s")
    try:
        plotting.save_figure(fig, args.out, dpi=90, title_fontsize=None,
                             title=f"Volterra kernels, U = {k.airspeed:g} m/s, dt = {k.dt:g} s, order {k.order}")
    except (ValueError, OSError) as exc:
        raise ConfigError(f"--out {args.out}: cannot write image ({exc})") from None
    _progress(f"wrote {args.out}")
    return 0
