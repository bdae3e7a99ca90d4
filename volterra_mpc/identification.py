"""Volterra kernel identification: the two pipelines, from the simulator and from recorded runs.

:func:`identify` (from the simulator) is

1. design training inputs (:func:`~volterra_mpc.identification_inputs.design_excitation`:
   band-limited random records, fresh draws per seed),
2. run the simulator on them from rest,
3. expand V1..V3 in a basis (:mod:`volterra_mpc.basis`) and fit all orders
   together by linear least squares (:func:`~volterra_mpc.identification_fit.fit_kernels`);
   the basis size of each order is chosen by the error on held-out draws (a
   selection set), not by hand; the final fit uses training and selection data,
4. V0 from central differences of +-eps initial-condition responses
   (:func:`v0_central_differences`),
5. validation on fresh inputs of several kinds
   (:func:`~volterra_mpc.identification_validation.held_out_errors_by_order`),
6. a :class:`~volterra_mpc.kernels.KernelSet` carrying the figures.

:func:`identify_from_records` runs steps 3-4 on arbitrary recorded runs
(flap applied, state), e.g. from a bag, so a model can come from a testbed.
The settings and the two regimes (fading memory or not) are in
:mod:`volterra_mpc.identification_config`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any, Sequence

import numpy as np

from aeroelastic_control.core.errors import ConfigError
from aeroelastic_sim.model import AeroelasticPlant
from volterra_mpc.identification_config import IdentificationConfig, non_negative
from volterra_mpc.identification_fit import FitRecord, FitResult, Progress, fit_kernels, quiet
from volterra_mpc.identification_inputs import VALIDATION_KINDS, design_excitation, simulate_records
from volterra_mpc.identification_validation import held_out_errors_by_order
from volterra_mpc.kernels import KernelSet
from volterra_mpc.predictor import predict_sequence

Record = tuple[np.ndarray, np.ndarray]
"""A recorded run: flap applied over each step, shape (n,), rad, and the states at the step boundaries,
shape (n + 1, 4), SI ``[h, alpha, hdot, alphadot]``."""

SELECTION_SEED_OFFSET = 7919
"""The selection records are drawn with the excitation's seed plus this."""


@dataclass(frozen=True)
class IdentificationResult:
    """A kernel set with the report of how it was obtained."""

    kernels: KernelSet
    report: dict[str, Any]


# ---------------------------------------------------------------------------- from the simulator
def identify(config: IdentificationConfig, *, progress: Progress = quiet, validate_kinds: Sequence[str] =
             VALIDATION_KINDS, validation_seed: int = 10_000) -> IdentificationResult:
    """Design inputs, simulate, fit, validate: the full pipeline (module docstring).

    Returns
    -------
    IdentificationResult
        ``kernels.validation`` holds the held-out figures per kind and
        ``report`` the basis-selection table and timings.
    """
    t_start = time.perf_counter()
    plant = config.plant()
    train, select = _simulated_training(config, plant, progress)
    t_sim = time.perf_counter()
    fit = fit_kernels(train, select, config.candidate_specs(), ridge=config.ridge, progress=progress)
    t_fit = time.perf_counter()
    progress("  V0 from +-eps initial-condition responses")
    v0 = v0_central_differences(plant, config.memory_steps[0], config.dt, config.v0_eps)
    kernels = assemble_kernel_set(config, fit, v0, source="simulator")
    by_order = _held_out(kernels, config, plant, validate_kinds, validation_seed, progress)
    figures = by_order[config.order]
    t_end = time.perf_counter()
    timings = {"simulate_s": t_sim - t_start, "fit_s": t_fit - t_sim, "total_s": t_end - t_start}
    kernels = replace(kernels, validation={"held_out": figures, "basis_selection": fit.selection,
                                           "validation_seed": validation_seed})
    report = {"config": config_summary(config), "held_out": figures,
              "held_out_by_order": {str(r): t for r, t in by_order.items()}, "basis_selection": fit.selection,
              "chosen_sizes": [s.size for s in fit.specs], "timings": timings,
              "training_rows": fit.training_rows, "selection_rows": fit.selection_rows}
    return IdentificationResult(kernels, report)


def _simulated_training(config: IdentificationConfig, plant: AeroelasticPlant,
                        progress: Progress) -> tuple[list[FitRecord], list[FitRecord]]:
    """Training and selection records: the excitation's draws run on the simulator from rest."""
    exc = config.excitation
    progress(f"identify: U = {config.airspeed:g} m/s, order {config.order}, {exc.n_records} x {exc.record_steps} "
             f"training steps, peak {math.degrees(exc.amplitude):.3g} deg, {config.basis_kind} basis")
    flaps = design_excitation(exc, config.dt)
    selection_flaps = design_excitation(exc, config.dt, seed=exc.seed + SELECTION_SEED_OFFSET,
                                        n_records=exc.n_selection)
    progress(f"  simulating {len(flaps) + len(selection_flaps)} records")
    return (_records_at_rest(simulate_records(plant, flaps, config.dt)),
            _records_at_rest(simulate_records(plant, selection_flaps, config.dt)))


def _records_at_rest(records: Sequence[Record]) -> list[FitRecord]:
    return [FitRecord(np.asarray(u, float), np.asarray(s, float)[:, [1, 0]]) for u, s in records]


def _held_out(kernels: KernelSet, config: IdentificationConfig, plant: AeroelasticPlant, kinds: Sequence[str],
              seed: int, progress: Progress) -> dict[int, dict[str, dict[str, float]]]:
    """Validation per order and input kind on fresh inputs (:func:`held_out_errors_by_order`), reported as it goes."""
    exc = config.excitation
    amplitude = config.validation_amplitude or exc.amplitude
    steps = config.validation_steps or exc.record_steps
    progress(f"  validating on held-out inputs ({', '.join(kinds)}), peak {math.degrees(amplitude):.3g} deg")
    by_order = held_out_errors_by_order(kernels, plant, amplitude=amplitude, steps=steps,
                                 n_records=config.validation_records, seed=seed, kinds=kinds, excitation=exc)
    for r, table in by_order.items():
        for kind, f in table.items():
            progress(f"    terms up to order {r}: {kind:6s} pitch NMSE {f['nmse']:.3e}  "
                     f"max error {f['max_error_deg']:.3g} deg")
    return by_order


def config_summary(config: IdentificationConfig) -> dict[str, Any]:
    """JSON-ready summary of the identification settings (report and kernel-file provenance)."""
    exc = config.excitation
    return {"airspeed_m_s": config.airspeed, "order": config.order, "dt_s": config.dt,
            "aerodynamics": config.aerodynamics.model,
            "memory_s": list(config.memory_s), "basis_kind": config.basis_kind,
            "candidate_sizes": [list(s) for s in config.sizes], "poles": list(config.poles),
            "excitation": {"amplitude_deg": math.degrees(exc.amplitude), "record_steps": exc.record_steps,
                           "n_records": exc.n_records, "selection_records": exc.n_selection,
                           "bandwidth_hz": exc.bandwidth_hz, "min_fraction": exc.min_fraction, "seed": exc.seed},
            "v0_eps": list(config.v0_eps)}


def assemble_kernel_set(config: IdentificationConfig, fit: FitResult, v0: np.ndarray, source: str) -> KernelSet:
    """The :class:`KernelSet` of a fit and its V0, with the identification settings as provenance."""
    return KernelSet(
        airspeed=config.airspeed, dt=config.dt, v0=v0,
        bases=tuple(s.matrix() for s in fit.specs), basis_specs=fit.specs, coefficients=fit.coefficients,
        training_amplitude=config.excitation.amplitude, fading_memory=config.fading_memory,
        info={"source": source, "identification": config_summary(config),
              "plant_params": {"k_alpha": list(config.params.k_alpha)},
              "training_rows": fit.training_rows, "selection_rows": fit.selection_rows},
        aerodynamics=config.aerodynamics.model)  # the plant simulated, or the one the records came from


# ---------------------------------------------------------------------------- zero-order kernels
def v0_central_differences(plant: AeroelasticPlant, memory_steps: int, dt: float,
                           eps: Sequence[float]) -> np.ndarray:
    """V0 (2, M0 + 1, 4) from free responses to +-eps[s] in each state s (central differences).

    Central differences cancel the even-order terms of the free response, so
    the result is the linear free response to O(eps^2) (not literal unit
    initial conditions, which would leave the Volterra regime).
    """
    v0 = np.zeros((2, memory_steps + 1, 4))
    zeros = np.zeros(memory_steps)
    for s in range(4):
        responses = []
        for sign in (1.0, -1.0):
            x0 = np.zeros(4)
            x0[s] = sign * eps[s]
            states = simulate_records(plant, [zeros], dt, x0)[0][1]
            responses.append(states[:, [1, 0]].T)  # (pitch, plunge) x (M0 + 1)
        v0[:, :, s] = (responses[0] - responses[1]) / (2.0 * eps[s])
    return v0


# ---------------------------------------------------------------------------- from recorded runs
def identify_from_records(records: Sequence[Record], config: IdentificationConfig, *,
                          v0: np.ndarray | KernelSet | None = None, selection_fraction: float = 0.2,
                          rest_tol: float = 1e-12, progress: Progress = quiet) -> KernelSet:
    """Kernels from recorded runs: each record is (flap applied, states).

    Parameters
    ----------
    records:
        Pairs ``(flap, states)``: flap applied over each step, shape (n,),
        rad, and the states at the step boundaries, shape (n + 1, 4), SI
        ``[h, alpha, hdot, alphadot]``, sampled at ``config.dt``.
    config:
        Bases, memories, candidate sizes, dt and airspeed (its excitation
        is only used for the recorded training amplitude metadata).
    v0:
        Zero-order kernels to use, shape (2, M0 + 1, 4), or a kernel set to
        take them from; None fits them from the records that start away
        from rest (see Notes).
    selection_fraction:
        Share of the kernel-fit records (or, with fewer than 5 records, of
        each record's samples, the latest ones) held out to choose the
        basis size.
    rest_tol:
        A record whose initial state has max |x0| <= rest_tol starts at rest.

    Notes
    -----
    Records starting at rest (zero flap history) feed the kernel fit with
    every sample. Records starting away from rest only feed it after the V0
    memory (fading memory only; without fading memory they are not used
    for the kernels). V0 is then fitted, sample by sample, to what the
    kernels leave unexplained in the first M0 samples of those records, by
    least squares over their initial states; they must span all four state
    directions. Free-decay records from small symmetric deflections
    (+-eps in each state) make this the central difference of
    :func:`v0_central_differences`.
    """
    if not isinstance(config, IdentificationConfig):
        raise ConfigError("config must be an IdentificationConfig")
    if not isinstance(records, (list, tuple)) or not records:
        raise ConfigError("records must be a non-empty list of (flap, states) pairs")
    fraction = non_negative(selection_fraction, "selection_fraction")
    if fraction >= 1.0:
        raise ConfigError(f"selection_fraction must be in [0, 1), got {selection_fraction!r}")
    at_rest, moving = _sort_records(records, config, rest_tol)
    train, select = _split_for_selection(_kernel_stretches(at_rest, moving, config), fraction)
    progress(f"identify_from_records: {len(train)} training and {len(select)} selection stretches")
    fit = fit_kernels(train, select, config.candidate_specs(), ridge=config.ridge, progress=progress)
    m0 = config.memory_steps[0]
    provisional = assemble_kernel_set(config, fit, np.zeros((2, m0 + 1, 4)), source="records")
    return replace(provisional, v0=_zero_order_kernels(v0, provisional, moving, config))


def _sort_records(records: Sequence[Record], config: IdentificationConfig,
                  rest_tol: float) -> tuple[list[FitRecord], list[Record]]:
    """The records checked, as fit records of those starting at rest and (flap, states) of the others."""
    at_rest: list[FitRecord] = []
    moving: list[Record] = []
    for i, record in enumerate(records):
        flap, states = _checked_record(i, record, config)
        if np.max(np.abs(states[0])) <= rest_tol:
            at_rest.append(FitRecord(flap, states[:, [1, 0]]))
        else:
            moving.append((flap, states))
    return at_rest, moving


def _checked_record(i: int, record: Any, config: IdentificationConfig) -> Record:
    """Record ``i`` as float arrays of matching shapes, finite, within the window without fading memory."""
    try:
        flap, states = record
    except (TypeError, ValueError):
        raise ConfigError(f"records[{i}] must be a (flap, states) pair") from None
    u = np.asarray(flap, dtype=float)
    x = np.asarray(states, dtype=float)
    if u.ndim != 1 or x.ndim != 2 or x.shape != (u.size + 1, 4):
        raise ConfigError(f"records[{i}]: flap must have shape (n,) and states (n+1, 4), got {u.shape} and "
                          f"{x.shape}")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(x))):
        raise ConfigError(f"records[{i}]: non-finite values")
    if not config.fading_memory and u.size > max(config.memory_steps):
        raise ConfigError(f"records[{i}]: {u.size} steps exceed the {max(config.memory_steps)}-step window "
                          "of a non-fading identification; cut it into records from rest")
    return u, x


def _kernel_stretches(at_rest: list[FitRecord], moving: list[Record],
                      config: IdentificationConfig) -> list[FitRecord]:
    """What feeds the kernel fit: the records from rest, and (fading memory only) the others after the V0
    memory; only stretches that carry flap."""
    m0 = config.memory_steps[0]
    stretches = list(at_rest)
    if config.fading_memory:
        for u, x in moving:
            if u.size > m0 + 10:
                stretches.append(FitRecord(u, x[:, [1, 0]], first_row=m0 + 1))
    stretches = [r for r in stretches if r.flap.size >= r.first_row and np.any(r.flap != 0.0)]
    if not stretches:
        raise ConfigError("no record carries flap excitation usable for the kernel fit (records from rest, "
                          "or longer than the V0 memory with fading memory)")
    return stretches


def _split_for_selection(stretches: list[FitRecord], fraction: float) -> tuple[list[FitRecord], list[FitRecord]]:
    """Training and selection data: the last ``fraction`` of the stretches, or with fewer than 5 of them
    the last ``fraction`` of each stretch's samples."""
    if len(stretches) >= 5:
        n_select = int(round(fraction * len(stretches)))
        return stretches[:len(stretches) - n_select], stretches[len(stretches) - n_select:]
    train, select = [], []
    for r in stretches:
        n = r.flap.size
        cut = max(r.first_row + 1, int(round((1.0 - fraction) * n)))
        train.append(FitRecord(r.flap[:cut], r.outputs[:cut + 1], r.first_row))
        if fraction > 0 and cut < n:
            select.append(FitRecord(r.flap, r.outputs, cut + 1))
    return train, select


def _zero_order_kernels(v0: np.ndarray | KernelSet | None, kernels: KernelSet, moving: list[Record],
                        config: IdentificationConfig) -> np.ndarray:
    """V0 as given (an array, or a compatible kernel set's), or fitted to the records away from rest."""
    if v0 is None:
        return fit_v0_to_residuals(kernels, moving, config.memory_steps[0])
    if isinstance(v0, KernelSet):
        v0.check_compatible(dt=config.dt, airspeed=config.airspeed, source="v0 kernel set")
        return np.array(v0.v0)
    return np.asarray(v0, dtype=float)


def fit_v0_to_residuals(kernels: KernelSet, moving: Sequence[Record], m0: int) -> np.ndarray:
    """V0 (2, m0 + 1, 4) by least squares over the records' initial states, sample by sample, of what
    ``kernels`` (with their V0 ignored) leave unexplained in each record's first ``m0`` samples."""
    usable = [(u, x) for u, x in moving if u.size >= m0]
    if not usable:
        raise ConfigError(f"V0 needs records starting away from rest, at least {m0} steps long (free responses "
                          "to small deflections of each state), or pass v0=")
    X0 = np.array([x[0] for _, x in usable])  # (records, 4)
    # Scale state columns so the rank test does not mix metres with rad/s.
    scale = np.max(np.abs(X0), axis=0)
    scale[scale == 0.0] = 1.0
    sv = np.linalg.svd(X0 / scale, compute_uv=False)
    rank = int(np.sum(sv > 1e-8 * sv[0]))
    if rank < 4:
        raise ConfigError(f"the initial states of the {len(usable)} records away from rest span only {rank} of the "
                          "4 state directions; add free responses from plunge, pitch, plunge-rate and pitch-rate "
                          "deflections, or pass v0=")
    residual = np.empty((len(usable), 2, m0 + 1))
    for i, (u, x) in enumerate(usable):
        pitch, plunge = predict_sequence(kernels, None, u[:m0])
        residual[i, 0] = x[:m0 + 1, 1] - pitch
        residual[i, 1] = x[:m0 + 1, 0] - plunge
    # One least-squares problem per output and sample; all share the same matrix.
    sol = np.linalg.lstsq(X0 / scale, residual.reshape(len(usable), -1), rcond=None)[0]  # (4, 2 (m0+1))
    return (sol / scale[:, None]).reshape(4, 2, m0 + 1).transpose(1, 2, 0)
