"""The two curves of "Data-driven peers": pitch RMSE against the identification record's length and against
sensor noise (the 6 m/s regulator on the quasi-steady plant, every controller with its tuned weights).

Each point fits every peer (:func:`aeroelastic_control.report.peers.peers`) to a fresh open-loop record (band-
limited random flap, 5 deg peak, seed 0) and flies it; DeePC gets the record as its data. Lengths 2, 5, 10, 30 s,
noise-free. Noise: white Gaussian noise of 0, 0.01, 0.03, 0.1 deg on the recorded pitch of a 10 s record
(:func:`volterra_mpc.peer_curves.noisy_record`) and, with the same standard deviation, on the pitch every
controller measures in the run (``sensor.pitch_noise_deg``, seed 1). The Volterra MPC flies its shipped kernel
schedule: on the noise curve it measures the same noisy pitch; it has no point on the length curve (its kernels
are not identified from one record of a given length). The ratio's denominator is the noise-free limit.
"""

from __future__ import annotations

import os
import tempfile
from typing import Any

from aeroelastic_control.core.errors import ConfigError, DataError
from aeroelastic_control.core.paths import package_root
from aeroelastic_control.report import peers
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.scenario import Scenario
from volterra_mpc.peer_curves import noisy_record
from volterra_mpc.peer_file import ModelFile
from volterra_mpc.peer_fit import fit_model
from volterra_mpc.peer_identify import DEFAULT_AMPLITUDE_DEG, simulated_record, write_record

LENGTHS_S = (2.0, 5.0, 10.0, 30.0)
NOISES_DEG = (0.0, 0.01, 0.03, 0.1)
PLANT, AIRSPEED, CASE = "quasi_steady", 6.0, "regulator"
NOISE_RECORD_S = 10.0
SENSOR_SEED = 1
NO_LENGTH = "no point: kernels of the shipped schedule"


def curve_items() -> list[tuple[str, float]]:
    """The points: ``("length", s)`` and ``("noise", deg)``."""
    return [("length", s) for s in LENGTHS_S] + [("noise", n) for n in NOISES_DEG]


def _fly(doc: dict[str, Any], name: str, options: dict[str, Any], base_dir: str) -> str:
    """The run's pitch RMSE (deg, as text), or where it diverged, or why it did not run."""
    try:
        run = run_in_process(Scenario.from_dict({**doc, "controllers": {peers.slug(name): options},
                                                 "active": peers.slug(name), "switches": []}, base_dir=base_dir,
                                                warnings=False))
    except (ConfigError, DataError) as exc:
        return f"not run: {str(exc).splitlines()[0][:120]}"
    if run.diverged_at_s is not None:
        return f"diverged at {run.diverged_at_s:.2f} s"
    return f"{run.pitch_rmse_deg:.6f}"


def curve_point(item: tuple[str, float]) -> tuple[str, float, dict[str, str], None]:
    """A pool job: ``(kind, x, {controller: pitch RMSE deg as text, or why none}, None)``."""
    kind, x = item
    model = peers.plant_of(PLANT, AIRSPEED)
    seconds, noise = (x, 0.0) if kind == "length" else (NOISE_RECORD_S, x)
    record = noisy_record(simulated_record(model, peers.DT, seconds=seconds, amplitude_deg=DEFAULT_AMPLITUDE_DEG,
                                           seed=0), noise)
    doc = peers.case_document(CASE, PLANT, AIRSPEED)
    if noise:
        doc["sensor"] = {"pitch_noise_deg": noise, "seed": SENSOR_SEED}
    base_dir = os.path.dirname(os.path.join(package_root(), peers.unsteady_plant.CASE_FILES[CASE]))
    out: dict[str, str] = {}
    with tempfile.TemporaryDirectory() as directory:
        for name in peers.controllers():
            options = peers.controller_options(CASE, PLANT, AIRSPEED, name)
            if name == peers.VOLTERRA and kind == "length":
                out[name] = NO_LENGTH
                continue
            if name == peers.DEEPC:
                options["data"] = os.path.join(directory, "record.npz")
                write_record(record, peers.DT, options["data"])
            elif name != peers.VOLTERRA:
                peer = next(p for p in peers.peers() if p.label == name)
                try:
                    fitted = fit_model(peer.kind, record, peers.DT, peer.options)
                except DataError as exc:
                    out[name] = f"no fit: {str(exc).splitlines()[0][:120]}"
                    continue
                options["model"] = os.path.join(directory, f"{peers.slug(name)}.npz")
                ModelFile(peer.kind, fitted, AIRSPEED, peers.DT).save(options["model"], overwrite=True)
            out[name] = _fly(doc, name, options, base_dir)
    return kind, x, out, None
