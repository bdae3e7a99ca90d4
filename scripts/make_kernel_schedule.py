#!/usr/bin/env python3
"""Regenerate a kernel schedule (index.yaml and one .npz per airspeed): the shipped ``config/kernels/schedule/``,
the edge ``schedule_edge/`` or the rate-limit ``schedule_rate/`` (``--schedule``), on either plant.

    .venv/bin/python scripts/make_kernel_schedule.py [--schedule shipped|edge|rate]
                                                     [--aerodynamics quasi_steady|wagner]
                                                     [--out-dir DIR] [--jobs 2] [--only 18 25 ...]

``scripts/make_edge_schedule.py`` and ``scripts/make_rate_schedule.py`` (the names the edge and rate indexes give)
are this script with ``--schedule edge`` and ``--schedule rate``.

Every entry is identified in closed loop (``volterra_mpc.identification_closed_loop.identify_closed_loop``
with ``closed_loop_config(U, order, memory_s=horizon, amplitude_deg=...)``: training seed 0, validation seed
10000), the plant held by the envelope's LQR (the demo's discrete LQI, ``aeroelastic_control.studies.envelope``)
while a 5 Hz band-limited excitation (1 deg peak; the rate schedule's 3 deg) is added to its command. Closed loop
is the only way above the flutter speed (12.37 m/s); below it the same method is used so that every entry is made
alike. Each schedule's order, design and airspeeds are a row of :data:`SCHEDULES`: the shipped one order 1, memory
= the horizon the MPC uses with the entry, so that the files stay small; the edge and rate ones order 2. Never the
exact plant's kernels. Identification is deterministic: rerunning gives the same files up to floating-point
summation order. ``--only`` rewrites those entries and keeps the other files; the index always lists every entry
of the schedule whose file exists.

``--aerodynamics wagner`` (default out dir ``config/kernels/<folder>_wagner``, e.g. ``schedule_wagner``) runs the
same experiment on the unsteady plant (``plant.aerodynamics: wagner``, Jones' coefficients, apparent mass:
docs/plant.md): the LQR holding it is the same demo LQI designed on the quasi-steady model (the thesis's design
model; it holds the unsteady plant over the whole schedule), the kernels are fitted to the unsteady plant's flap
and states alone (to the identification the unsteady plant is just data) and labelled ``aerodynamics: wagner``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass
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

#: Training and validation seeds (tests validate on others).
SEED, VALIDATION_SEED = 0, 10_000
FORMAT = "aeroelastic_control.kernel_schedule"


@dataclass(frozen=True)
class Schedule:
    """One kernel schedule this script writes: its entries, the design written with each, its index's comment.

    The comment lines are format strings (``{seed}``, ``{validation_seed}``, ``{amplitude:g}``, ``{aerodynamics}``);
    ``unsteady_comment`` is added after ``comment`` on a plant other than the quasi-steady one, or replaces it
    (``unsteady_replaces``).
    """

    folder: str
    """``config/kernels/<folder>`` (``<folder>_<aerodynamics>`` for the unsteady plant)."""
    airspeeds: tuple[float, ...]
    order: int
    horizon: float
    """The MPC's horizon with every entry, s; the memory of the kernels."""
    node_spacing: float
    comment: tuple[str, ...]
    unsteady_comment: tuple[str, ...] = ()
    unsteady_replaces: bool = False
    amplitude_deg: float = DEFAULT_AMPLITUDE_DEG
    """Peak of the excitation added to the LQI's command during identification, deg."""
    order_in_index: bool = True
    """Every entry of the index names ``order`` (the shipped order-1 schedule's do not: order 1 is the default)."""

    def design(self) -> dict[str, float]:
        """The design written with every entry of the index."""
        return {**({"order": self.order} if self.order_in_index else {}), "horizon": self.horizon,
                "node_spacing": self.node_spacing}

    def file_name(self, airspeed: float) -> str:
        """``u6_order1.npz``, ``u12p5_order1.npz``, ``u40_order2.npz``."""
        return f"u{airspeed:g}".replace(".", "p") + f"_order{self.order}.npz"

    def out_dir(self, aerodynamics: str) -> str:
        """``config/kernels/<folder>`` (quasi-steady) or ``config/kernels/<folder>_<aerodynamics>``."""
        name = self.folder if aerodynamics == QUASI_STEADY else f"{self.folder}_{aerodynamics}"
        return os.path.join(package_root(), "config", "kernels", name)

    def comment_lines(self, aerodynamics: str) -> list[str]:
        """The index's comment on the plant of ``aerodynamics``."""
        lines = list(self.comment)
        if aerodynamics != QUASI_STEADY:
            lines = list(self.unsteady_comment) if self.unsteady_replaces else lines + list(self.unsteady_comment)
        return [line.format(seed=SEED, validation_seed=VALIDATION_SEED, amplitude=self.amplitude_deg,
                            aerodynamics=aerodynamics) for line in lines]


_ORDER2_COMMENT = "order-2 kernels identified in closed loop under the demo's LQI with a {amplitude:g} deg, 5 Hz "
#: The schedules, by ``--schedule`` name.
SCHEDULES = {
    # The shipped schedule (and, with --aerodynamics wagner, that of the unsteady plant): order 1 at every 2 m/s
    # from 6 to 40 and the thesis's 12.5 (just above flutter). One design suits the whole envelope (measured with
    # exact kernels, terminal cost 1, against the physical limit, with and without a 100 deg/s rate limit:
    # docs/envelope.md): a short horizon above the flutter speed, where a longer one is ill-conditioned, and fine
    # nodes for the first tenths of a second.
    "shipped": Schedule(
        "schedule", tuple(sorted({float(u) for u in range(6, 41, 2)} | {12.5})), 1, 0.48, 0.03, order_in_index=False,
        comment=("The shipped kernel schedule, written by scripts/make_kernel_schedule.py (do not edit by hand):",
                 "order-1 kernels identified in closed loop under the demo's LQI with a 1 deg, 5 Hz excitation",
                 "(seeds {seed}/{validation_seed}); memory = the entry's horizon. Format: docs/kernel_schedule.md."),
        unsteady_replaces=True, unsteady_comment=(
            "The kernel schedule of the unsteady plant (plant.aerodynamics: {aerodynamics}), written by",
            "  .venv/bin/python scripts/make_kernel_schedule.py --aerodynamics {aerodynamics} --jobs 2",
            "(do not edit by hand): order-1 kernels identified in closed loop on that plant under the demo's",
            "LQI (designed on the quasi-steady model) with a 1 deg, 5 Hz excitation (seeds {seed}/{validation_seed});",
            "memory = the entry's horizon; each file's metadata says aerodynamics: {aerodynamics}. Format: "
            "docs/kernel_schedule.md.")),
    # The edge of the envelope (issue 31: past 30 m/s and under flap-rate limits, where the pitch swings to 9 deg and
    # more from a 5 deg start and the pitch spring's quadratic term, k_alpha2 = 14.1 N m/rad^2, changes the
    # stiffness by tens of per cent): order 2 at every 1 m/s from 24 to 48. The design was chosen by measurement
    # against the physical limit (docs/envelope.md, "The edge"): a horizon short enough that the open-loop
    # prediction of the unstable mode stays accurate, long enough for a 100 deg/s rate limit, and nodes at every
    # step so that the plan can be bang-bang as the optimum is.
    "edge": Schedule(
        "schedule_edge", tuple(float(u) for u in range(24, 49)), 2, 0.3, 0.01,
        comment=("The edge kernel schedule, written by scripts/make_edge_schedule.py (do not edit by hand):",
                 _ORDER2_COMMENT + "excitation",
                 "(seeds {seed}/{validation_seed}); memory = the entry's horizon. Format: docs/kernel_schedule.md."),
        unsteady_comment=("Identified on the unsteady plant (plant.aerodynamics: {aerodynamics}; --aerodynamics "
                          "{aerodynamics}); each file's metadata says so.",)),
    # The MPC under a flap-rate limit at 24-30 m/s (issue 31 point 3: under 100 deg/s from 5 deg the shipped order-1
    # schedule is 1.14 x the limit at 27 m/s and diverges from 29 m/s): the shipped schedule's method and design with
    # order 2 and a larger excitation, so that the records reach the pitch at which the spring's quadratic term
    # matters (the rate-limited runs swing to 5-8 deg); 6 nodes (move blocking). Measured in docs/envelope.md.
    "rate": Schedule(
        "schedule_rate", tuple(float(u) for u in range(24, 31)), 2, 0.48, 0.08, amplitude_deg=3.0,
        comment=("The rate-limit kernel schedule, written by scripts/make_rate_schedule.py (do not edit by hand):",
                 _ORDER2_COMMENT + "excitation (seeds {seed}/{validation_seed}); memory = the entry's horizon. "
                 "Format: docs/kernel_schedule.md."),
        unsteady_comment=("Identified on the unsteady plant (plant.aerodynamics: {aerodynamics}).",)),
}


def lqr_factory(plant: Any) -> Any:
    """The envelope's LQR at ``plant``'s airspeed (it holds the plant during the experiment), designed on the
    quasi-steady model; on the unsteady plant the scenario's plant is the unsteady one (the simulated plant)."""
    doc = point_document(EnvelopeSettings(kernels="exact", controllers=("lqr",)), "lqr", plant.airspeed)
    doc["plant"]["aerodynamics"] = plant_aerodynamics(plant)
    return Scenario.from_dict(doc, base_dir=package_root()).build_controller("lqr")


def identify_entry(job: tuple[str, float, str, str]) -> dict[str, Any]:
    """Identify one entry ``(schedule name, airspeed, out_dir, aerodynamics)`` in closed loop, write its file; a
    summary (runs in a worker process)."""
    name, airspeed, out_dir, aerodynamics = job
    schedule = SCHEDULES[name]
    path = os.path.join(out_dir, schedule.file_name(airspeed))
    t0 = time.perf_counter()
    config = closed_loop_config(airspeed, schedule.order, memory_s=schedule.horizon, seed=SEED,
                                aerodynamics=Aerodynamics(aerodynamics), amplitude_deg=schedule.amplitude_deg)
    result = identify_closed_loop(config, lqr_factory, validation_seed=VALIDATION_SEED)
    result.kernels.save(path, overwrite=True)
    return {"airspeed": airspeed, "file": path, "seconds": round(time.perf_counter() - t0, 1),
            "sizes": result.report["chosen_sizes"],
            "held_out_nmse": {k: v["nmse"] for k, v in result.report["held_out"].items()}}


def write_index(schedule: Schedule, out_dir: str, aerodynamics: str = QUASI_STEADY) -> str:
    """``index.yaml`` of ``out_dir``: the comment, the format, every entry of the schedule whose file exists with
    its design; its path."""
    lines = [f"# {line}" for line in schedule.comment_lines(aerodynamics)]
    lines += [f"format: {FORMAT}", "format_version: 1", "entries:"]
    design = ", ".join(f"{k}: {v:g}" for k, v in schedule.design().items())
    lines += [f"  - {{airspeed: {u:g}, file: {schedule.file_name(u)}, {design}}}" for u in schedule.airspeeds
              if os.path.isfile(os.path.join(out_dir, schedule.file_name(u)))]
    path = os.path.join(out_dir, "index.yaml")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("\n".join(lines) + "\n")
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--schedule", choices=tuple(SCHEDULES), default="shipped",
                        help="the schedule written (default shipped: config/kernels/schedule)")
    parser.add_argument("--aerodynamics", choices=AERODYNAMICS, default=QUASI_STEADY,
                        help="the plant identified (plant.aerodynamics; default quasi_steady)")
    parser.add_argument("--out-dir", default=None, help="default: the schedule's folder under config/kernels")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (default 1: in this process)")
    parser.add_argument("--only", nargs="*", type=float, default=None, metavar="U",
                        help="only these airspeeds (entries of the schedule)")
    args = parser.parse_args(argv)
    schedule = SCHEDULES[args.schedule]
    args.out_dir = args.out_dir or schedule.out_dir(args.aerodynamics)
    wanted = schedule.airspeeds if args.only is None else tuple(args.only)
    unknown = [u for u in wanted if u not in schedule.airspeeds]
    if unknown:
        parser.error(f"--only: not entries of the {args.schedule} schedule ("
                     f"{', '.join(f'{u:g}' for u in schedule.airspeeds)}): {unknown}")
    os.makedirs(args.out_dir, exist_ok=True)
    t0 = time.perf_counter()
    print(f"identifying {len(wanted)} entries with {args.jobs} process(es)", file=sys.stderr, flush=True)

    def done(summary: dict[str, Any]) -> None:
        print(json.dumps(summary), flush=True)

    # The fastest airspeeds first: their records are the costliest to fit (the LQR works hardest there).
    jobs = [(args.schedule, u, args.out_dir, args.aerodynamics) for u in sorted(wanted, reverse=True)]
    pooled = map_items(identify_entry, jobs, args.jobs, done)  # --jobs > 1: a local Dask cluster
    written = write_index(schedule, args.out_dir, args.aerodynamics)
    print(f"wrote {written} ({len(pooled.results)} entries identified in {time.perf_counter() - t0:.0f} s)",
          file=sys.stderr)
    return 130 if pooled.interrupted else 0


if __name__ == "__main__":
    sys.exit(main())
