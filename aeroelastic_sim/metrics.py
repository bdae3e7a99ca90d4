"""The thesis's performance metrics (Eqs. 2.11-2.12), defined once for every report.

* Pitch RMSE: ``sqrt(mean((alpha - alpha_ref)^2))`` in degrees over every
  state sample of the run, the initial one included (1001 samples for 10 s
  at 0.01 s).
* Control effort (CE): RMS in degrees of the flap values applied, one per
  step (1000 for 10 s).
* Peak pitch: the largest ``|alpha|`` in degrees over the state samples.
* Suppressed: ``|alpha - alpha_ref| <`` :data:`SUPPRESSED_PITCH_DEG` at every
  state sample of the last :data:`SUPPRESSED_WINDOW_S` of a run that completed
  (the flight envelope, the campaigns and ``run --json`` use this one rule).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

#: A run counts as suppressed when |pitch - reference| stays below this over the last :data:`SUPPRESSED_WINDOW_S`, deg.
SUPPRESSED_PITCH_DEG = 0.05
#: Window at the end of a run over which suppression is judged, s.
SUPPRESSED_WINDOW_S = 2.0


def pitch_rmse_deg(pitch_rad: Sequence[float] | np.ndarray, reference_rad: Sequence[float] | np.ndarray | float = 0.0) -> float:
    """Pitch RMSE in degrees; ``reference_rad`` is a scalar or one value per sample."""
    pitch = np.asarray(pitch_rad, dtype=float)
    if pitch.size == 0:
        return math.nan
    err = pitch - np.asarray(reference_rad, dtype=float)
    return math.degrees(math.sqrt(float(np.mean(err * err))))


def control_effort_deg(flap_rad: Sequence[float] | np.ndarray) -> float:
    """Control effort: RMS of the applied flap, in degrees."""
    flap = np.asarray(flap_rad, dtype=float)
    if flap.size == 0:
        return math.nan
    return math.degrees(math.sqrt(float(np.mean(flap * flap))))


def solve_time_stats_ms(times_s: Sequence[float] | np.ndarray) -> dict[str, float] | None:
    """``{median, p99, max}`` of solve times given in seconds, in ms; None when empty."""
    t = np.asarray([v for v in times_s if v is not None and math.isfinite(v)], dtype=float)
    if t.size == 0:
        return None
    ms = t * 1e3
    return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)), "max": float(np.max(ms))}


def peak_pitch_deg(pitch_rad: Sequence[float] | np.ndarray) -> float:
    """Largest |pitch| over the finite samples, in degrees (NaN when there are none)."""
    pitch = np.asarray(pitch_rad, dtype=float)
    pitch = pitch[np.isfinite(pitch)]
    return math.degrees(float(np.max(np.abs(pitch)))) if pitch.size else math.nan


def tail_error_deg(t: Sequence[float] | np.ndarray, pitch_rad: Sequence[float] | np.ndarray,
                   reference_rad: Sequence[float] | np.ndarray | float = 0.0,
                   window_s: float = SUPPRESSED_WINDOW_S) -> float:
    """Largest |pitch - reference| over the samples of the last ``window_s`` of the run, deg (inf: no sample).

    The window holds the samples with ``t >= t_end - window_s`` (half a step of slack for the float times).
    A sample that is not finite counts as infinitely far.
    """
    t = np.asarray(t, dtype=float)
    if t.size == 0:
        return math.inf
    half_step = 0.5 * float(t[1] - t[0]) if t.size > 1 else 0.0
    tail = t >= t[-1] - window_s - half_step
    err = np.abs(np.asarray(pitch_rad, dtype=float) - np.asarray(reference_rad, dtype=float)) * np.ones(t.size)
    err = err[tail]
    if not np.all(np.isfinite(err)):
        return math.inf
    return math.degrees(float(np.max(err)))


def suppressed(t: Sequence[float] | np.ndarray, pitch_rad: Sequence[float] | np.ndarray,
               reference_rad: Sequence[float] | np.ndarray | float = 0.0, *, completed: bool = True) -> bool:
    """Whether a run suppressed its motion: completed, and :func:`tail_error_deg` below :data:`SUPPRESSED_PITCH_DEG`."""
    return bool(completed and tail_error_deg(t, pitch_rad, reference_rad) < SUPPRESSED_PITCH_DEG)
