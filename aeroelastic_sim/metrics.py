"""The thesis's performance metrics (Eqs. 2.11-2.12), defined once for every report.

* Pitch RMSE: ``sqrt(mean((alpha - alpha_ref)^2))`` in degrees over every
  state sample of the run, the initial one included (1001 samples for 10 s
  at 0.01 s).
* Control effort (CE): RMS in degrees of the flap values applied, one per
  step (1000 for 10 s).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np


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
