#!/usr/bin/env python3
"""Benchmark: kernel identification time, and MPC prediction-plus-Jacobian time.

    .venv/bin/python bench/bench_kernels.py [--skip-identify] [--skip-closed-loop] [--closed-loop-only]
                                            [--airspeeds 6,12,14.5,18,25,30,40] [--repeat 2000]

Prints (1) the wall-clock time of ``identify(default_config(U, N))`` for the
shipped sets (target: under 20 s for 6 m/s order 3 on 2 cores), split into
simulation, fit and total, (1b) closed-loop identification time per
airspeed (``identify_closed_loop(closed_loop_config(U, N), LQRController)``,
orders 1 and 2, default memory, validation included) with its memory and
held-out chirp NMSE, and (2) the time of one ``Predictor`` prepare
(once per control tick) and one prediction-plus-Jacobian evaluation (per
optimiser iteration) for a 4 s horizon, 17 nodes at 0.25 s spacing, with
the shipped sets, plus the multiply-add count of the evaluation.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, HERE)

from lqr_baseline.controller import LQRController  # noqa: E402
from volterra_mpc.identification import identify  # noqa: E402
from volterra_mpc.identification_closed_loop import closed_loop_config, identify_closed_loop  # noqa: E402
from volterra_mpc.identification_config import default_config  # noqa: E402
from volterra_mpc.kernels import KernelSet  # noqa: E402
from volterra_mpc.predictor import Predictor, nodal_interpolation  # noqa: E402

SETS = {"u6_order1": (6.0, 1), "u6_order2": (6.0, 2), "u6_order3": (6.0, 3),
        "u12p5_order1": (12.5, 1), "u12p5_order2": (12.5, 2)}


def _flops(k: KernelSet, H: int, nn: int) -> int:
    """Multiply-adds of one evaluate(jacobian=True), both outputs (see Predictor's docstring)."""
    total = 2 * H * nn                      # order 1: K1 @ nodes
    if k.order >= 2:
        total += 2 * H * nn * nn + 4 * H * nn  # quadratic forms (G C2 G) q, linear part
    if k.order >= 3:
        n = k.bases[2].shape[1]
        total += H * n * nn                 # z = G3 @ nodes
        total += H * n * n + 2 * H * n ** 3  # z z, (C3 z z) per output
        total += 2 * H * n + 2 * H * n * nn  # value and Jacobian chain
    return total


def _closed_loop(airspeeds: list[float]) -> None:
    """Closed-loop identification time per airspeed and order (the LQR holds the plant)."""
    print("closed-loop identification (closed_loop_config defaults, LQR, validation on draws and chirp included):")
    for airspeed in airspeeds:
        for order in (1, 2):
            t0 = time.perf_counter()
            result = identify_closed_loop(closed_loop_config(airspeed, order), LQRController)
            t = result.report["timings"]
            k = result.kernels
            print(f"  U={airspeed:4.1f} order {order}: memory {k.memory_s['v0']:4.2f} s, total "
                  f"{time.perf_counter() - t0:5.2f} s (simulate {t['simulate_s']:.2f} s, fit {t['fit_s']:.2f} s), "
                  f"{result.report['training_rows']} rows, sizes {result.report['chosen_sizes']}, held-out chirp "
                  f"NMSE {result.report['held_out']['chirp']['nmse']:.2e}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skip-identify", action="store_true")
    parser.add_argument("--skip-closed-loop", action="store_true")
    parser.add_argument("--closed-loop-only", action="store_true")
    parser.add_argument("--airspeeds", default="6,12,14.5,18,25,30,40", help="closed loop: m/s, comma separated")
    parser.add_argument("--repeat", type=int, default=2000)
    args = parser.parse_args(argv)
    print(f"cores available: {os.cpu_count()}, OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}")
    if not args.skip_closed_loop:
        _closed_loop([float(u) for u in args.airspeeds.split(",")])
    if args.closed_loop_only:
        return 0
    if not args.skip_identify:
        print("identification (default_config, validation on 4 kinds included):")
        for name, (airspeed, order) in SETS.items():
            t0 = time.perf_counter()
            result = identify(default_config(airspeed, order))
            t = result.report["timings"]
            print(f"  {name:13s} U={airspeed:4.1f} order {order}: total {time.perf_counter() - t0:5.2f} s "
                  f"(simulate {t['simulate_s']:.2f} s, fit {t['fit_s']:.2f} s), sizes {result.report['chosen_sizes']}")
    H, spacing = 400, 25
    P = nodal_interpolation(H, spacing)
    rng = np.random.default_rng(0)
    print(f"prediction + Jacobian, horizon {H * 0.01:g} s, {P.shape[1]} nodes at {spacing * 0.01:g} s:")
    for name, (airspeed, order) in SETS.items():
        k = KernelSet.load(os.path.join(HERE, "config", "kernels", name + ".npz"), dt=0.01, airspeed=airspeed)
        t0 = time.perf_counter()
        pred = Predictor(k, P)
        t_build = time.perf_counter() - t0
        past = rng.standard_normal(400) * 0.05
        x0 = np.array([0.0, 0.05, 0.0, 0.0])
        reps = max(args.repeat // 10, 10)
        t0 = time.perf_counter()
        for _ in range(reps):
            ctx = pred.prepare(x0, past_flap=past)
        t_prep = (time.perf_counter() - t0) / reps
        nodes = rng.standard_normal(P.shape[1]) * 0.05
        t0 = time.perf_counter()
        for _ in range(args.repeat):
            ctx.evaluate(nodes, jacobian=True)
        t_eval = (time.perf_counter() - t0) / args.repeat
        print(f"  {name:13s}: build {t_build * 1e3:6.1f} ms, prepare {t_prep * 1e6:7.0f} us, "
              f"predict+Jacobian {t_eval * 1e6:6.0f} us ({_flops(k, H, P.shape[1]) / 1e3:.0f} k multiply-adds)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
