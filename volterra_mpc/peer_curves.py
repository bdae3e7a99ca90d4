"""Two curves of the data-driven peers (issue 30, docs/peers.md): the 6 m/s regulator's pitch RMSE, as a ratio to
the physical limit, against the identification record's length and against sensor noise.

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python -m volterra_mpc.peer_curves [--out FILE] [--figure FILE]``.

Case: ``u6_regulator_best`` (the nonlinear quasi-steady plant, 5 deg initial pitch). Each point fits every peer
to a fresh open-loop record (band-limited random flap, peak 5 deg, seed 0) and flies the scenario's MPC on it;
DeePC gets the record as its data file (``deepc_u6_regulator``'s settings). Lengths 2, 5, 10, 30 s, noise-free.
Noise: white Gaussian noise of 0, 0.01, 0.03, 0.1 deg on the recorded pitch (10 s records) and the same on the
pitch the controllers measure in the run (``sensor.pitch_noise_deg``, seed 1); the ratio's denominator is the
noise-free physical limit. SINDy is left out: 150 ms a solve with the 4 s horizon (bench/bench_peers.py). The
Volterra MPC is left out too: its identification is not one record of a given length (many records, held-out
basis selection), so a point of it would not be the same experiment.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from aeroelastic_control.core.errors import ConfigError, DataError
from aeroelastic_control.studies.physical_limit import limit_of_scenario
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.scenario import Scenario, load_scenario
from aeroelastic_sim.model import AeroelasticPlant
from volterra_mpc.deepc_data import Record
from volterra_mpc.peer_compare import PEERS, SCENARIOS
from volterra_mpc.peer_file import ModelFile
from volterra_mpc.peer_fit import fit_model
from volterra_mpc.peer_identify import DEFAULT_AMPLITUDE_DEG, simulated_record, write_record
from volterra_mpc.peer_mpc import EXCLUDED

LENGTHS_S = (2.0, 5.0, 10.0, 30.0)
NOISES_DEG = (0.0, 0.01, 0.03, 0.1)
CURVE_PEERS = tuple(p for p in PEERS if p[1] != "sindy")
SCENARIO = "u6_regulator_best.yaml"
DT = 0.01


def noisy_record(record: Record, noise_deg: float) -> Record:
    if noise_deg == 0.0:
        return record
    states = record.states.copy()
    states[:, 1] += math.radians(noise_deg) * np.random.default_rng(7).standard_normal(len(states))
    return replace(record, states=states, source=f"{record.source} + {noise_deg:g} deg pitch noise")


def _ratio(doc: dict[str, Any], name: str, controller: dict[str, Any], limit: float) -> str:
    run = run_in_process(Scenario.from_dict({**doc, "controllers": {name: controller}}, base_dir=str(SCENARIOS)))
    if run.diverged_at_s is not None:
        return f"diverged at {run.diverged_at_s:g} s"
    return f"{run.pitch_rmse_deg / limit:.3f}"


def point(record: Record, doc: dict[str, Any], name: str, limit: float, directory: str) -> dict[str, str]:
    """{controller: pitch RMSE / limit (or why not)} for peers fitted to ``record`` and flown on ``doc``."""
    options = {k: v for k, v in doc["controllers"][name].items() if k not in EXCLUDED and k != "type"}
    out = {}
    for label, kind, fit_options in CURVE_PEERS:
        try:
            model = fit_model(kind, record, DT, fit_options)
        except DataError as exc:
            out[label] = f"no fit: {exc}"
            continue
        path = os.path.join(directory, f"{label.replace(' ', '_')}.npz")
        ModelFile(kind, model, 6.0, DT).save(path, overwrite=True)
        out[label] = _ratio(doc, name, {"type": "peer_mpc", "model": path, **options}, limit)
    data = os.path.join(directory, "record.npz")
    write_record(record, DT, data)
    deepc = yaml.safe_load((SCENARIOS / "deepc_u6_regulator.yaml").read_text())["controllers"]["deepc"]
    deepc = {**{k: v for k, v in deepc.items() if k != "excitation"}, "data": data, "time_limit": 1.0}
    try:
        out["deepc"] = _ratio(doc, name, deepc, limit)
    except (ConfigError, DataError) as exc:
        out["deepc"] = f"refused: {exc}"
    return out


def curves(quick: bool = False) -> tuple[float, dict[float, dict[str, str]], dict[float, dict[str, str]]]:
    """(physical limit, {length s: point}, {noise deg: point})."""
    path = SCENARIOS / SCENARIO
    doc = yaml.safe_load(path.read_text())
    if quick:
        doc["duration"] = 2.0
    name = doc["active"]
    limit = limit_of_scenario(load_scenario(str(path), [f"duration={doc['duration']}"])).pitch_rmse_deg
    plant = AeroelasticPlant(6.0)
    by_length, by_noise = {}, {}
    with tempfile.TemporaryDirectory() as directory:
        for seconds in LENGTHS_S:
            record = simulated_record(plant, DT, seconds=seconds, amplitude_deg=DEFAULT_AMPLITUDE_DEG, seed=0)
            by_length[seconds] = point(record, doc, name, limit, directory)
        record = simulated_record(plant, DT, seconds=10.0, amplitude_deg=DEFAULT_AMPLITUDE_DEG, seed=0)
        for noise in NOISES_DEG:
            noisy_doc = doc if noise == 0.0 else {**doc, "sensor": {"pitch_noise_deg": noise, "seed": 1}}
            by_noise[noise] = point(noisy_record(record, noise), noisy_doc, name, limit, directory)
    return limit, by_length, by_noise


def markdown(limit: float, by_length: dict[float, dict[str, str]], by_noise: dict[float, dict[str, str]]) -> str:
    labels = list(next(iter(by_length.values())))
    text = f"Pitch RMSE / physical limit ({limit:.4f} deg), 6 m/s regulator.\n\n"
    for title, rows, unit in (("record length", by_length, "s"), ("pitch noise", by_noise, "deg")):
        text += f"| {title} | " + " | ".join(labels) + " |\n|---|" + "---|" * len(labels) + "\n"
        for x, row in rows.items():
            text += f"| {x:g} {unit} | " + " | ".join(row[label] for label in labels) + " |\n"
        text += "\n"
    return text


def figure(path: str, by_length: dict[float, dict[str, str]], by_noise: dict[float, dict[str, str]]) -> None:
    """The two curves as one image (points that are not numbers are left out)."""
    import matplotlib  # optional dependency: the figure only

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # optional, as above

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, rows, xlabel in ((axes[0], by_length, "identification record, s"), (axes[1], by_noise,
                                                                                  "pitch noise, deg")):
        for label in next(iter(rows.values())):
            points = [(x, float(r[label])) for x, r in rows.items() if r[label].replace(".", "", 1).isdigit()]
            if points:
                ax.plot(*zip(*points), marker="o", label=label)
        ax.set_xlabel(xlabel)
        if rows is by_noise:
            ax.set_xscale("symlog", linthresh=0.01)
        else:
            ax.set_xscale("log")
        ax.set_xticks(list(rows), [f"{x:g}" for x in rows])
        ax.minorticks_off()
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("pitch RMSE / physical limit")
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="the peers against record length and sensor noise")
    parser.add_argument("--out", default=None, help="write the tables to this file (default: stdout)")
    parser.add_argument("--figure", default=None, help="write the two curves to this image")
    parser.add_argument("--quick", action="store_true", help="2 s runs (for trying things)")
    args = parser.parse_args(argv)
    limit, by_length, by_noise = curves(args.quick)
    text = markdown(limit, by_length, by_noise)
    if args.out:
        Path(args.out).write_text(text)
    else:
        sys.stdout.write(text)
    if args.figure:
        figure(args.figure, by_length, by_noise)
    return 0


if __name__ == "__main__":
    sys.exit(main())
