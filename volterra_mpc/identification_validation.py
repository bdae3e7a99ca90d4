"""Held-out validation of a kernel set against the simulator: NMSE and largest error per input kind and order."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from aeroelastic_control.core.errors import ConfigError
from aeroelastic_sim.model import AeroelasticPlant
from volterra_mpc.identification_config import ExcitationConfig
from volterra_mpc.identification_inputs import VALIDATION_KINDS, simulate_records, validation_inputs
from volterra_mpc.kernels import KernelSet
from volterra_mpc.predictor import predict_sequence


def nmse(predicted: np.ndarray, true: np.ndarray) -> float:
    """Normalised mean squared error: sum (predicted - true)^2 / sum true^2."""
    p = np.asarray(predicted, dtype=float)
    t = np.asarray(true, dtype=float)
    den = float(np.sum(t * t))
    if den == 0.0:
        raise ConfigError("NMSE undefined: the true signal is identically zero")
    return float(np.sum((p - t) ** 2)) / den


def prediction_errors(kernels: KernelSet, records: Sequence[tuple[np.ndarray, np.ndarray]],
                      order: int) -> dict[str, float]:
    """Pitch and plunge NMSE over ``records`` (flap, states from rest) of the terms up to ``order``, and the
    largest pitch error, deg."""
    pitch_error = pitch_energy = plunge_error = plunge_energy = 0.0
    worst = 0.0
    for flap, states in records:
        pitch, plunge = predict_sequence(kernels, None, flap, order=order)
        e_pitch = pitch - states[:, 1]
        pitch_error += float(e_pitch @ e_pitch)
        pitch_energy += float(states[:, 1] @ states[:, 1])
        e_plunge = plunge - states[:, 0]
        plunge_error += float(e_plunge @ e_plunge)
        plunge_energy += float(states[:, 0] @ states[:, 0])
        worst = max(worst, float(np.max(np.abs(e_pitch))))
    return {"nmse": pitch_error / pitch_energy, "nmse_plunge": plunge_error / plunge_energy,
            "max_error_deg": math.degrees(worst)}


def held_out_errors_by_order(kernels: KernelSet, plant: AeroelasticPlant, *, amplitude: float, steps: int,
                      n_records: int = 4, seed: int = 1000, kinds: Sequence[str] = VALIDATION_KINDS,
                      orders: Sequence[int] | None = None, excitation: ExcitationConfig | None = None
                      ) -> dict[int, dict[str, dict[str, float]]]:
    """Held-out figures per order (terms up to that order of ``kernels``) and input kind, from rest.

    Each kind draws its inputs with its own seed derived from ``seed``;
    training uses the excitation's seed, so they differ when the seeds do.
    The simulator runs once per input; every order is predicted on it.

    Returns
    -------
    dict
        ``{order: {kind: {"nmse", "nmse_plunge", "max_error_deg", ...}}}``;
        ``nmse`` is of pitch (sum squared error / sum squared true pitch).
    """
    orders = list(orders) if orders is not None else list(range(1, kernels.order + 1))
    out: dict[int, dict[str, dict[str, float]]] = {r: {} for r in orders}
    for i, kind in enumerate(kinds):
        flaps = validation_inputs(kind, amplitude=amplitude, steps=steps, dt=kernels.dt, n_records=n_records,
                                  seed=seed + 17 * i, excitation=excitation)
        records = simulate_records(plant, flaps, kernels.dt)
        for r in orders:
            out[r][kind] = {**prediction_errors(kernels, records, r), "records": n_records, "steps": steps,
                            "amplitude_deg": math.degrees(amplitude)}
    return out


def held_out_errors(kernels: KernelSet, plant: AeroelasticPlant, *, amplitude: float, steps: int, n_records: int = 4,
             seed: int = 1000, kinds: Sequence[str] = VALIDATION_KINDS, order: int | None = None,
             excitation: ExcitationConfig | None = None) -> dict[str, dict[str, float]]:
    """Held-out pitch NMSE and max error (deg) per input kind, using terms up to ``order`` (default all)."""
    r = order or kernels.order
    return held_out_errors_by_order(kernels, plant, amplitude=amplitude, steps=steps, n_records=n_records, seed=seed,
                             kinds=kinds, orders=[r], excitation=excitation)[r]
