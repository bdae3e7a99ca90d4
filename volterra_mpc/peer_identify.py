"""``aeroelastic identify --model subspace|koopman|sindy|narx|deepc``: a peer's model file from the same sources as the
kernels (issue 30, docs/peers.md).

The record: simulated in open loop on the plant from rest under the identification's band-limited random flap
(:func:`volterra_mpc.identification_inputs.design_excitation`, no flap limit), or in closed loop (above the
flutter speed: a stabilising controller holds the plant while that flap is added to its command), or one
recorded run (a bag).
The held-out report is the same for every model: the multi-step pitch NMSE of the model's free-run prediction
from rest over 1 s windows of fresh draws of the training process, chirps and steps, simulated on the plant
(:func:`volterra_mpc.peer_fit.prediction_nmse`). ``deepc`` has no model: its "model file" is the record itself
(arrays t, flap, pitch, plunge, pitch_rate, plunge_rate: what ``controllers.<name>.data`` of a ``deepc``
controller reads), checked for persistency of excitation at the default DeePC settings.
"""

from __future__ import annotations

import importlib.metadata
import math
from dataclasses import replace
from typing import Any

import numpy as np

from aeroelastic_control.core.errors import ConfigError
from aeroelastic_sim.unsteady import plant_aerodynamics
from volterra_mpc.deepc_data import Record, hankel_data
from volterra_mpc.deepc_settings import DeePCSettings
from volterra_mpc.identification_closed_loop import run_closed_loop
from volterra_mpc.identification_config import ExcitationConfig
from volterra_mpc.identification_inputs import design_excitation, simulate_records, validation_inputs
from volterra_mpc.peer_file import ModelFile
from volterra_mpc.peer_fit import MODEL_TYPES, FitOptions, fit_model, prediction_nmse

#: Every ``--model`` of ``aeroelastic identify``.
IDENTIFY_MODELS = ("volterra",) + MODEL_TYPES + ("deepc",)
#: Held-out kinds of the report, their window (s) and number.
HELD_OUT_KINDS = ("draws", "chirp", "step")
HELD_OUT_WINDOW_S = 1.0
HELD_OUT_RECORDS = 4
#: Packages whose versions a model file records.
PACKAGES = ("numpy", "scipy", "nfoursid", "pysindy", "sysidentpy")
#: Default open-loop record: peak flap (deg) and length (s).
DEFAULT_AMPLITUDE_DEG = 5.0
DEFAULT_RECORD_S = 10.0
#: Default peak of the flap added to a stabilising controller's command in a closed-loop record, deg.
CLOSED_LOOP_AMPLITUDE_DEG = 1.0


def simulated_record(plant: Any, dt: float, *, seconds: float, amplitude_deg: float, seed: int) -> Record:
    """The open-loop record: band-limited random flap from rest (the plant diverging above flutter: one line)."""
    steps = int(round(seconds / dt)) + 1
    if steps < 3:
        raise ConfigError(f"--record-s {seconds:g}: a record needs at least 3 samples of dt {dt:g} s")
    config = ExcitationConfig(amplitude=math.radians(amplitude_deg), record_steps=steps, n_records=1, seed=seed)
    (applied, states), = simulate_records(plant, design_excitation(config, dt), dt)
    return Record(np.asarray(applied, float)[:steps - 1], np.asarray(states, float)[:steps],
                  f"simulated ({seconds:g} s, {amplitude_deg:g} deg, seed {seed})")


def closed_loop_record(plant: Any, controller: Any, dt: float, *, seconds: float, amplitude_deg: float,
                       seed: int) -> Record:
    """The closed-loop record (above the flutter speed): ``controller`` holds the plant from rest while the
    band-limited random flap is added to its command; the flap applied and the states."""
    steps = int(round(seconds / dt))
    config = ExcitationConfig(amplitude=math.radians(amplitude_deg), record_steps=steps, n_records=1, seed=seed)
    (applied, states), = run_closed_loop(plant, controller, design_excitation(config, dt), dt)
    return Record(np.asarray(applied, float), np.asarray(states, float),
                  f"closed loop ({seconds:g} s, {amplitude_deg:g} deg added, seed {seed})")


def held_out_nmse(model: Any, plant: Any, dt: float, amplitude_deg: float, controller: Any = None) -> dict[str, float]:
    """Pitch NMSE by kind over 1 s windows from rest (median over the windows), simulated on ``plant`` in open
    loop, or with ``controller`` holding it and the held-out flap added to its command (the model then predicts
    the flap applied)."""
    steps = int(round(HELD_OUT_WINDOW_S / dt))
    exc = ExcitationConfig(amplitude=math.radians(amplitude_deg), record_steps=steps, n_records=1)
    out = {}
    for kind in HELD_OUT_KINDS:
        flaps = validation_inputs(kind, amplitude=math.radians(amplitude_deg), steps=steps, dt=dt,
                                  n_records=HELD_OUT_RECORDS, seed=20_000, excitation=exc)
        runs = simulate_records(plant, [np.append(f, 0.0) for f in flaps], dt) if controller is None else \
            run_closed_loop(plant, controller, [np.append(f, 0.0) for f in flaps], dt)
        values = [prediction_nmse(model, Record(np.asarray(a)[:steps], np.asarray(s)[:steps + 1], kind))
                  for a, s in runs]
        out[kind] = float(np.median(values))
    return out


def versions() -> dict[str, str]:
    out = {}
    for name in PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def identify_peer(kind: str, record: Record, plant: Any, dt: float, options: FitOptions,
                  amplitude_deg: float, controller: Any = None) -> tuple[ModelFile | Record, dict[str, Any]]:
    """``(model file or, for deepc, the record checked; report)`` of ``kind`` fitted to ``record`` (held out in
    closed loop with ``controller``, when given)."""
    if kind == "deepc":
        settings = DeePCSettings(data="record", dt=dt, path="--model deepc")
        data = hankel_data(record, settings)
        report = {"type": "deepc", "record_samples": record.flap.size + 1, "source": record.source,
                  "input_rank": data.input_rank, "data_rank": data.data_rank}
        return record, report
    model = fit_model(kind, record, dt, options)
    nmse = held_out_nmse(model, plant, dt, amplitude_deg, controller)
    meta = {"source": record.source, "record_samples": record.flap.size + 1, "held_out_nmse": nmse,
            "held_out": {"window_s": HELD_OUT_WINDOW_S, "records_per_kind": HELD_OUT_RECORDS,
                         "amplitude_deg": amplitude_deg, "closed_loop": controller is not None},
            "package_versions": versions(), "options": options.__dict__,
            "aerodynamics": plant_aerodynamics(plant)}
    file = ModelFile(kind, model, float(plant.airspeed), dt, meta)
    return file, {"type": kind, "airspeed_m_s": float(plant.airspeed), "dt_s": dt, **meta}


def write_record(record: Record, dt: float, path: str) -> None:
    """DeePC's data file of ``record`` (arrays t, flap, pitch, plunge and the rates, SI)."""
    x = record.states
    np.savez(path, t=np.arange(len(x)) * dt, flap=record.flap, plunge=x[:, 0], pitch=x[:, 1],
             plunge_rate=x[:, 2], pitch_rate=x[:, 3])


def options_with(options: FitOptions, **changes: Any) -> FitOptions:
    """``options`` with the given (non-None) fields changed."""
    return replace(options, **{k: v for k, v in changes.items() if v is not None})
