#!/usr/bin/env python3
"""Regenerate a shipped kernel schedule (index.yaml and one .npz per airspeed): ``config/kernels/schedule/``
identified on the quasi-steady plant, ``config/kernels/schedule_wagner/`` on the unsteady one.

    .venv/bin/python scripts/make_kernel_schedule.py [--aerodynamics quasi_steady|wagner]
                                                     [--out-dir DIR] [--jobs 2] [--only 18 25 ...]

Every entry is identified in closed loop (``volterra_mpc.identification_closed_loop.identify_closed_loop``
with ``closed_loop_config(U, 1, memory_s=horizon)``: training seed 0, validation seed 10000), the plant
held by the envelope's LQR (the demo's discrete LQI, ``aeroelastic_control.studies.envelope``) while a 1 deg,
5 Hz band-limited excitation is added to its command. Closed loop is the only way above the flutter speed
(12.37 m/s); below it the same method is used so that every entry is made alike. Order 1, memory = the
horizon the MPC uses with the entry (:data:`DESIGNS`), so that the files stay small. Identification is
deterministic: rerunning gives the same files up to floating-point summation order. ``--only`` rewrites
those entries and keeps the other files; the index always lists every entry of :data:`AIRSPEEDS` whose
file exists.

``--aerodynamics wagner`` (default out dir ``config/kernels/schedule_wagner``) runs the same experiment on the
unsteady plant (``plant.aerodynamics: wagner``, Jones' coefficients, apparent mass: docs/plant.md): the LQR
holding it is the same demo LQI designed on the quasi-steady model (the thesis's design model; it holds the
unsteady plant over the whole schedule), the kernels are fitted to the unsteady plant's flap and states
alone (to the identification the unsteady plant is just data) and labelled ``aerodynamics: wagner``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any

# One BLAS thread per process: the fit is about ten times faster so on a loaded machine, and the files do not
# depend on the thread count. Set before numpy is imported.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from aeroelastic_control.studies.campaign_engine import map_items  # noqa: E402
from aeroelastic_control.core.paths import package_root  # noqa: E402
from aeroelastic_control.studies.envelope import EnvelopeSettings, point_document  # noqa: E402
from aeroelastic_control.simulation.scenario import Scenario  # noqa: E402
from aeroelastic_sim.unsteady import AERODYNAMICS, QUASI_STEADY, Aerodynamics, plant_aerodynamics  # noqa: E402
from volterra_mpc.identification_closed_loop import (DEFAULT_AMPLITUDE_DEG, closed_loop_config,  # noqa: E402
                                                  identify_closed_loop)

#: Airspeeds of the entries, m/s: every 2 m/s from 6 to 40, and the thesis's 12.5 (just above flutter).
AIRSPEEDS = tuple(sorted({float(u) for u in range(6, 41, 2)} | {12.5}))
#: The MPC design per entry: (horizon, node spacing), s. The memory of the kernels is the horizon. One design
#: suits the whole envelope (measured with exact kernels, terminal cost 1, against the physical limit, with and
#: without a 100 deg/s rate limit: docs/envelope.md): a short horizon above the flutter speed, where a longer
#: one is ill-conditioned, and fine nodes for the first tenths of a second.
DESIGNS: dict[float, tuple[float, float]] = {u: (0.48, 0.03) for u in AIRSPEEDS}
#: Training and validation seeds (tests validate on others).
SEED, VALIDATION_SEED = 0, 10_000
FORMAT = "aeroelastic_control.kernel_schedule"


def file_name(airspeed: float) -> str:
    """``u6_order1.npz``, ``u12p5_order1.npz``."""
    return f"u{airspeed:g}".replace(".", "p") + "_order1.npz"


def default_out_dir(aerodynamics: str) -> str:
    """``config/kernels/schedule`` (quasi-steady) or ``config/kernels/schedule_<aerodynamics>``."""
    name = "schedule" if aerodynamics == QUASI_STEADY else f"schedule_{aerodynamics}"
    return os.path.join(package_root(), "config", "kernels", name)


def lqr_factory(plant: Any) -> Any:
    """The envelope's LQR at ``plant``'s airspeed (it holds the plant during the experiment), designed on the
    quasi-steady model; on the unsteady plant the scenario's plant is the unsteady one (the simulated plant)."""
    doc = point_document(EnvelopeSettings(kernels="exact", controllers=("lqr",)), "lqr", plant.airspeed)
    doc["plant"]["aerodynamics"] = plant_aerodynamics(plant)
    return Scenario.from_dict(doc, base_dir=package_root()).build_controller("lqr")


def identify_file(airspeed: float, order: int, memory_s: float, path: str,
                  aerodynamics: str = QUASI_STEADY, amplitude_deg: float = DEFAULT_AMPLITUDE_DEG) -> dict[str, Any]:
    """Identify the set of ``order`` and ``memory_s`` at ``airspeed`` in closed loop on the plant of
    ``aerodynamics`` (excitation peak ``amplitude_deg``), write it to ``path``; a summary (runs in a worker
    process)."""
    t0 = time.perf_counter()
    config = closed_loop_config(airspeed, order, memory_s=memory_s, seed=SEED, aerodynamics=Aerodynamics(aerodynamics),
                                amplitude_deg=amplitude_deg)
    result = identify_closed_loop(config, lqr_factory, validation_seed=VALIDATION_SEED)
    result.kernels.save(path, overwrite=True)
    return {"airspeed": airspeed, "file": path, "seconds": round(time.perf_counter() - t0, 1),
            "sizes": result.report["chosen_sizes"],
            "held_out_nmse": {k: v["nmse"] for k, v in result.report["held_out"].items()}}


def identify_entry(job: tuple[float, str, str]) -> dict[str, Any]:
    """Identify one entry and write its file."""
    airspeed, out_dir, aerodynamics = job
    return identify_file(airspeed, 1, DESIGNS[airspeed][0], os.path.join(out_dir, file_name(airspeed)), aerodynamics)


def write_index_file(out_dir: str, comment: list[str], entries: list[str]) -> str:
    """``index.yaml`` of ``out_dir``: the ``comment`` lines, the format, the ``entries`` lines; its path."""
    lines = [f"# {line}" for line in comment] + [f"format: {FORMAT}", "format_version: 1", "entries:"]
    path = os.path.join(out_dir, "index.yaml")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("\n".join(lines + [f"  - {{{entry}}}" for entry in entries]) + "\n")
    return path


def write_index(out_dir: str, aerodynamics: str = QUASI_STEADY) -> str:
    """``index.yaml`` listing every entry of :data:`AIRSPEEDS` whose file exists, with its design."""
    if aerodynamics == QUASI_STEADY:
        comment = ["The shipped kernel schedule, written by scripts/make_kernel_schedule.py (do not edit by hand):",
                   "order-1 kernels identified in closed loop under the demo's LQI with a 1 deg, 5 Hz excitation",
                   f"(seeds {SEED}/{VALIDATION_SEED}); memory = the entry's horizon. Format: docs/kernel_schedule.md."]
    else:
        comment = [f"The kernel schedule of the unsteady plant (plant.aerodynamics: {aerodynamics}), written by",
                   f"  .venv/bin/python scripts/make_kernel_schedule.py --aerodynamics {aerodynamics} --jobs 2",
                   "(do not edit by hand): order-1 kernels identified in closed loop on that plant under the demo's",
                   f"LQI (designed on the quasi-steady model) with a 1 deg, 5 Hz excitation (seeds {SEED}/{VALIDATION_SEED});",
                   f"memory = the entry's horizon; each file's metadata says aerodynamics: {aerodynamics}. Format: "
                   "docs/kernel_schedule.md."]
    entries = [f"airspeed: {u:g}, file: {file_name(u)}, horizon: {DESIGNS[u][0]:g}, node_spacing: {DESIGNS[u][1]:g}"
               for u in AIRSPEEDS if os.path.isfile(os.path.join(out_dir, file_name(u)))]
    return write_index_file(out_dir, comment, entries)


def run_command(argv: list[str] | None, description: str, default_out: Any, airspeeds: tuple[float, ...],
                identify: Any, index: Any) -> int:
    """The command line of a schedule script: ``--aerodynamics``, ``--out-dir``, ``--jobs``, ``--only``;
    ``default_out(aerodynamics)`` the default folder, ``identify((U, out_dir, aerodynamics))`` writes one entry,
    ``index(out_dir, aerodynamics)`` the index (this script's and ``make_edge_schedule.py``'s)."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--aerodynamics", choices=AERODYNAMICS, default=QUASI_STEADY,
                        help="the plant identified (plant.aerodynamics; default quasi_steady)")
    parser.add_argument("--out-dir", default=None, help="default: the schedule's folder under config/kernels")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (default 1: in this process)")
    parser.add_argument("--only", nargs="*", type=float, default=None, metavar="U",
                        help=f"only these airspeeds (of {', '.join(f'{u:g}' for u in airspeeds)})")
    args = parser.parse_args(argv)
    args.out_dir = args.out_dir or default_out(args.aerodynamics)
    wanted = airspeeds if args.only is None else tuple(args.only)
    unknown = [u for u in wanted if u not in airspeeds]
    if unknown:
        parser.error(f"--only: not entries of the schedule: {unknown}")
    os.makedirs(args.out_dir, exist_ok=True)
    t0 = time.perf_counter()
    print(f"identifying {len(wanted)} entries with {args.jobs} process(es)", file=sys.stderr, flush=True)

    def done(summary: dict[str, Any]) -> None:
        print(json.dumps(summary), flush=True)

    # The fastest airspeeds first: their records are the costliest to fit (the LQR works hardest there).
    jobs = [(u, args.out_dir, args.aerodynamics) for u in sorted(wanted, reverse=True)]
    pooled = map_items(identify, jobs, args.jobs, done)  # --jobs > 1: a local Dask cluster
    written = index(args.out_dir, args.aerodynamics)
    print(f"wrote {written} ({len(pooled.results)} entries identified in {time.perf_counter() - t0:.0f} s)",
          file=sys.stderr)
    return 130 if pooled.interrupted else 0


def main(argv: list[str] | None = None) -> int:
    return run_command(argv, __doc__.splitlines()[0], default_out_dir, AIRSPEEDS, identify_entry, write_index)


if __name__ == "__main__":
    sys.exit(main())
