#!/usr/bin/env python3
"""Regenerate the rate-limit kernel schedule ``config/kernels/schedule_rate/`` (index.yaml and one .npz per airspeed).

    .venv/bin/python scripts/make_rate_schedule.py [--out-dir config/kernels/schedule_rate] [--jobs 2]
                                                   [--only 27 28 ...]

The schedule for the MPC under a flap-rate limit at 24-30 m/s (issue 31 point 3: under 100 deg/s from 5 deg the
shipped order-1 schedule is 1.14 x the limit at 27 m/s and diverges from 29 m/s). Every entry is an **order-2**
kernel set identified in closed loop by the project's own identification
(``volterra_mpc.identification_closed_loop.identify_closed_loop`` with ``closed_loop_config(U, 2, memory_s=0.48,
amplitude_deg=AMPLITUDE_DEG)``: training seed 0, validation seed 10000), the plant held by the envelope's LQR
(the demo's discrete LQI) while a band-limited 5 Hz excitation of :data:`AMPLITUDE_DEG` peak is added to its
command: the shipped schedule's method with order 2 and a larger excitation, so that the records reach the
pitch at which the spring's quadratic term matters (the rate-limited runs swing to 5-8 deg). Never the exact
plant's kernels. The design of every entry (:data:`DESIGN`) is the shipped schedule's (horizon 0.48 s, nodes every
0.03 s), with order 2; measured against the physical limit in docs/envelope.md. Deterministic.
"""

from __future__ import annotations

import os
import sys
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as make_kernel_schedule.py: before numpy is imported
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from make_kernel_schedule import (QUASI_STEADY, SEED, VALIDATION_SEED, identify_file, run_command,  # noqa: E402
                                  write_index_file)

from aeroelastic_control.core.paths import package_root  # noqa: E402

#: Airspeeds of the entries, m/s: every 1 m/s from 24 to 30.
AIRSPEEDS = tuple(float(u) for u in range(24, 31))
#: Peak of the excitation added to the LQI's command during identification, deg.
AMPLITUDE_DEG = 3.0
#: The MPC design of every entry: Volterra order, horizon (s) = the kernels' memory, node spacing (s).
DESIGN = {"order": 2, "horizon": 0.48, "node_spacing": 0.08}


def file_name(airspeed: float) -> str:
    """``u27_order2.npz``."""
    return f"u{airspeed:g}".replace(".", "p") + f"_order{DESIGN['order']}.npz"


def identify_entry(job: tuple[float, str, str]) -> dict[str, Any]:
    """Identify one entry and write its file."""
    airspeed, out_dir, aerodynamics = job
    return identify_file(airspeed, DESIGN["order"], DESIGN["horizon"], os.path.join(out_dir, file_name(airspeed)),
                         aerodynamics, amplitude_deg=AMPLITUDE_DEG)


def write_index(out_dir: str, aerodynamics: str) -> str:
    """``index.yaml`` listing every entry of :data:`AIRSPEEDS` whose file exists, with :data:`DESIGN`."""
    comment = ["The rate-limit kernel schedule, written by scripts/make_rate_schedule.py (do not edit by hand):",
               f"order-2 kernels identified in closed loop under the demo's LQI with a {AMPLITUDE_DEG:g} deg, 5 Hz "
               f"excitation (seeds {SEED}/{VALIDATION_SEED}); memory = the entry's horizon. Format: "
               "docs/kernel_schedule.md."]
    if aerodynamics != QUASI_STEADY:
        comment.append(f"Identified on the unsteady plant (plant.aerodynamics: {aerodynamics}).")
    design = ", ".join(f"{k}: {v:g}" for k, v in DESIGN.items())
    entries = [f"airspeed: {u:g}, file: {file_name(u)}, {design}" for u in AIRSPEEDS
               if os.path.isfile(os.path.join(out_dir, file_name(u)))]
    return write_index_file(out_dir, comment, entries)


def rate_out_dir(aerodynamics: str) -> str:
    """``config/kernels/schedule_rate`` (``schedule_rate_<aerodynamics>`` for the unsteady plant)."""
    suffix = "" if aerodynamics == QUASI_STEADY else f"_{aerodynamics}"
    return os.path.join(package_root(), "config", "kernels", f"schedule_rate{suffix}")


def main(argv: list[str] | None = None) -> int:
    return run_command(argv, __doc__.splitlines()[0], rate_out_dir, AIRSPEEDS, identify_entry, write_index)


if __name__ == "__main__":
    sys.exit(main())
