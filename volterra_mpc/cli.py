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
from typing import Any

import numpy as np

from aeroelastic_control.analysis import plotting
from aeroelastic_control.core.actuator import ActuatorLimits
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.run_status import dumps
from aeroelastic_sim.simulator import Simulator
from aeroelastic_sim.model import PlantParameters
from aeroelastic_sim.unsteady import Aerodynamics


def _progress(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _memory(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--memory must be comma-separated seconds, got {text!r}") from None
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
                        "sindy (SINDYc), narx (polynomial NARX, FROLS), or deepc (its data record); the peers write one "
                        "model file format "
                        "(docs/peers.md) for controllers.<name>.model of a peer_mpc controller")
    p.add_argument("--order", type=int, default=None, choices=(1, 2, 3),
                   help="highest Volterra order (required with --model volterra)")
    p.add_argument("--degree", type=int, default=None, choices=(1, 2, 3),
                   help="koopman: highest degree of the polynomial observables; sindy: of the library; narx: of the "
                        "polynomial (default 2)")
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




def cmd_identify(args: argparse.Namespace) -> int:
    """``aeroelastic identify``: the flags as :class:`IdentifySettings`, the identification
    (:func:`~aeroelastic_control.studies.identify.identify_model`), its report printed."""
    # scipy through the basis, the peers' fits: loaded only by this subcommand
    from aeroelastic_control.studies.identify import IdentifySettings, identify_model

    settings = IdentifySettings(
        model=args.model, airspeed=args.airspeed, order=args.order, degree=args.degree, observables=args.observables,
        centers=args.centers, lags=args.lags, terms=args.terms, record_s=args.record_s, memory=args.memory,
        out=args.out, force=args.force,
        quick=args.quick, seed=args.seed, from_bag=None if args.from_bag is None else tuple(args.from_bag),
        v0_from=args.v0_from, closed_loop=args.closed_loop, aerodynamics=args.aerodynamics,
        excitation_deg=args.excitation_deg, progress=_progress)
    outcome = identify_model(settings)
    report = outcome.report
    if args.json:
        print(dumps(report))
    elif args.model == "deepc":
        print(f"deepc record: {report['record_samples']} samples, input Hankel rank {report['input_rank']}")
    elif args.model != "volterra":
        print(f"{args.model} model at U = {outcome.airspeed:g} m/s, held-out pitch NMSE over 1 s windows from rest: " +
              ", ".join(f"{k} {v:.3e}" for k, v in report["held_out_nmse"].items()))
    else:
        print(f"held-out pitch NMSE at U = {outcome.airspeed:g} m/s "
              f"(peak {report['held_out'][next(iter(report['held_out']))]['amplitude_deg']:.3g} deg inputs):")
        kinds = list(report["held_out"])
        print("order  " + "  ".join(f"{k:>10s}" for k in kinds))
        for r, table in report["held_out_by_order"].items():
            print(f"{r:>5s}  " + "  ".join(f"{table[k]['nmse']:10.3e}" for k in kinds))
        print(f"basis sizes {report['chosen_sizes']}, identification {report['timings']['total_s']:.1f} s")
    return 0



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
