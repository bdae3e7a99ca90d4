"""Benchmark of ``aeroelastic limit``: wall time per case (the physical limits the report and the studies use).

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/bench_limit.py [--repeat 3]`` (a script, not a timed test).

For each case (12.5 m/s regulator from 5 deg over 10 s: flap limit 15, 3 and 2 deg, rate limit 100, 50 and
25 deg/s; 6 m/s tracking 1 deg over 8 s; a 1-cosine gust at 12.5 m/s from rest; above the flutter speed 18 m/s,
25 m/s under 100 deg/s, whose start is the scenario's MPC run, and 30 m/s under 100 deg/s, found by multiple
shooting after every start diverged: its wall time includes those failed starts) the best of ``--repeat`` solves of
:func:`aeroelastic_control.studies.physical_limit.limit_of_scenario`, its iterations and the limit (the wall time is
the solver's; the MPC run of a start is not in it). Wall-clock
figures: they depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aeroelastic_control.studies.physical_limit import limit_of_scenario  # noqa: E402
from aeroelastic_control.simulation.scenario import load_scenario  # noqa: E402

REGULATOR = "config/scenarios/u12p5_regulator_best.yaml"
GUST = ["initial_state.pitch_deg=0", "disturbance={type: one_minus_cosine, w_m_s: 1.0, gradient_m: 5.0}"]
CASES = [
    ("flap 15 deg", REGULATOR, []),
    ("flap 3 deg", REGULATOR, ["plant.flap_limit_deg=3"]),
    ("flap 2 deg", REGULATOR, ["plant.flap_limit_deg=2"]),
    ("rate 100 deg/s", REGULATOR, ["plant.flap_rate_limit_deg_s=100"]),
    ("rate 50 deg/s", REGULATOR, ["plant.flap_rate_limit_deg_s=50"]),
    ("rate 25 deg/s", REGULATOR, ["plant.flap_rate_limit_deg_s=25"]),
    ("6 m/s tracking", "config/scenarios/u6_tracking_best.yaml", []),
    ("1-cosine gust, flap 3 deg", REGULATOR, GUST + ["plant.flap_limit_deg=3"]),
    ("18 m/s", "config/scenarios/envelope_u18_regulator.yaml", []),
    ("25 m/s, rate 100 deg/s", "config/scenarios/envelope_u25_regulator.yaml", ["plant.flap_rate_limit_deg_s=100"]),
    ("30 m/s, rate 100 deg/s", "config/scenarios/envelope_u30_regulator.yaml", ["plant.flap_rate_limit_deg_s=100"]),
]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    os.chdir(Path(__file__).resolve().parents[1])
    print(f"# aeroelastic limit, best of {args.repeat} ({platform.processor() or platform.machine()}, "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')})")
    print(f"{'case':<28}{'limit deg':>10}{'iterations':>12}{'wall s':>9}")
    for label, path, sets in CASES:
        scenario = load_scenario(path, sets)
        results = [limit_of_scenario(scenario) for _ in range(args.repeat)]
        best = min(results, key=lambda r: r.wall_s)
        print(f"{label:<28}{best.pitch_rmse_deg:>10.4f}{best.iterations:>12d}{best.wall_s:>9.2f}"
              + ("" if best.converged else "  (not converged)"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
