"""The ``aeroelastic lqr`` subcommand: design an LQR gain and print it.

::

    aeroelastic lqr --airspeed U [--discrete] --q-method 1|2 --qmax-plunge M --qmax-pitch-deg D
                    --qmax-plunge-rate MS --qmax-pitch-rate-deg-s DS --r-pitch-deg R [--json]

Prints the gain K (flap in rad = -K x for the SI state [h, alpha, hdot,
alphadot]) and the closed-loop eigenvalues. Weights follow Bryson's rule in
degrees (see :mod:`lqr_baseline.design`). ``--discrete`` designs the DLQR of
the zero-order-hold model at the 0.01 s control step of docs/metrics.md; its
``closed_loop_eigenvalues`` are then those of the discrete closed loop
(z-plane, stable inside the unit circle), and
``closed_loop_eigenvalues_continuous`` gives their s-plane equivalents
``log(z)/dt``.
"""

from __future__ import annotations

import argparse
from typing import Any

from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.run_status import dumps
from aeroelastic_sim.model import AeroelasticPlant, PlantParameters, check_airspeed
from lqr_baseline.design import QMax, bryson_weights, design_gain, positive

#: Control step of the discrete design, s (docs/metrics.md).
CONTROL_DT = 0.01

_QMAX_FLAGS = (("qmax_plunge", "--qmax-plunge", "plunge"), ("qmax_pitch_deg", "--qmax-pitch-deg", "pitch_deg"),
               ("qmax_plunge_rate", "--qmax-plunge-rate", "plunge_rate"),
               ("qmax_pitch_rate_deg_s", "--qmax-pitch-rate-deg-s", "pitch_rate_deg_s"))


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("lqr", help="design an LQR gain (Bryson's rule in degrees) and print K and the closed-loop "
                                   "eigenvalues")
    p.add_argument("--airspeed", type=float, required=True, help="free-stream velocity U, m/s")
    p.add_argument("--discrete", action="store_true",
                   help=f"discrete-time LQR of the zero-order-hold model at dt = {CONTROL_DT} s (default: continuous)")
    p.add_argument("--q-method", type=int, choices=(1, 2), required=True,
                   help="1: Bryson's rule on all four states (thesis Eq. 2.14); 2: pitch only (Eq. 2.15)")
    p.add_argument("--qmax-plunge", type=float, metavar="M", help="largest allowed plunge, m (method 1)")
    p.add_argument("--qmax-pitch-deg", type=float, metavar="D", required=True, help="largest allowed pitch, deg")
    p.add_argument("--qmax-plunge-rate", type=float, metavar="MS", help="largest allowed plunge rate, m/s (method 1)")
    p.add_argument("--qmax-pitch-rate-deg-s", type=float, metavar="DS",
                   help="largest allowed pitch rate, deg/s (method 1)")
    p.add_argument("--r-pitch-deg", type=float, metavar="R", required=True,
                   help="allowed flap deflection, deg (R = 1/R^2)")
    p.add_argument("--json", action="store_true", help="print JSON (keys K, closed_loop_eigenvalues, ...)")
    p.set_defaults(func=cmd_lqr)


def lqr_report(args: argparse.Namespace) -> dict[str, Any]:
    """The designed gain as the JSON document printed by ``--json``."""
    airspeed = check_airspeed(args.airspeed, "--airspeed")
    values: dict[str, float] = {}
    for attr, flag, key in _QMAX_FLAGS:
        value = getattr(args, attr)
        if args.q_method == 2 and key != "pitch_deg":
            if value is not None:
                raise ConfigError(f"{flag}: not used by --q-method 2 (pitch only); remove it")
            continue
        if value is None:
            raise ConfigError(f"{flag}: required with --q-method 1")
        values[key] = value
    # Name the flags, not the dataclass fields, in error messages.
    try:
        qmax = QMax(**values, path="qmax")
    except ConfigError as exc:
        msg = str(exc)
        for _attr, flag, key in _QMAX_FLAGS:
            msg = msg.replace(f"qmax.{key}", flag)
        raise ConfigError(msg) from None
    q, r = bryson_weights(args.q_method, qmax, positive(args.r_pitch_deg, "--r-pitch-deg"), path="")
    kind = "discrete" if args.discrete else "continuous"
    plant = AeroelasticPlant(airspeed, PlantParameters())
    design = design_gain(kind, plant.A, plant.B, q, r, dt=CONTROL_DT)
    report: dict[str, Any] = {
        "airspeed": airspeed,
        "design": kind,
        "dt": CONTROL_DT if args.discrete else None,
        "q_method": args.q_method,
        "qmax": values,
        "r_pitch_deg": args.r_pitch_deg,
        "K": [float(v) for v in design.K[0]],
        "closed_loop_eigenvalues": [[float(e.real), float(e.imag)] for e in design.closed_loop_eigenvalues],
        "eigenvalue_domain": "z" if args.discrete else "s",
        "stable": design.stable,
        "Q": design.Q.tolist(),
        "R": design.R.tolist(),
    }
    if args.discrete:
        report["closed_loop_eigenvalues_continuous"] = [[float(e.real), float(e.imag)]
                                                        for e in design.continuous_eigenvalues()]
    return report


def cmd_lqr(args: argparse.Namespace) -> int:
    report = lqr_report(args)
    if args.json:
        print(dumps(report))
        return 0
    print(f"LQR ({report['design']}{', dt = %g s' % CONTROL_DT if args.discrete else ''}) at U = "
          f"{report['airspeed']:g} m/s, q_method {report['q_method']}, R_pitch = {report['r_pitch_deg']:g} deg")
    print("K (flap rad = -K x, x = [h m, alpha rad, hdot m/s, alphadot rad/s]):")
    print("  " + "  ".join(f"{v: .6g}" for v in report["K"]))
    domain = "z-plane" if args.discrete else "1/s"
    print(f"closed-loop eigenvalues ({domain}):")
    for re_, im_ in report["closed_loop_eigenvalues"]:
        print(f"  {re_: .6f} {'+' if im_ >= 0 else '-'} {abs(im_):.6f}i")
    print("stable" if report["stable"] else "NOT stable")
    return 0
