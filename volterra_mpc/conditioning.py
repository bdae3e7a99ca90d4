"""Is the MPC's prediction over its horizon numerically meaningful? A check made when a controller is built.

The MPC's QP has the Hessian ``2 R'R``, with ``R`` the sensitivity of the
predicted pitch (and plunge) to the planned flap. When the plant is
open-loop unstable, that sensitivity grows like ``exp(Re(lambda) t)`` over
the horizon, and the Hessian's entries like its square: at 30 m/s
(``Re(lambda) = 8.8 /s``) over T_H = 4 s the pitch grows by 2e15, the
Hessian spans 30 orders of magnitude, its round-off makes it indefinite and
OSQP reports the problem non-convex on every solve (the controller then
holds the flap, status ``fallback_hold``). The same happens with a kernel set
whose gains are absurd (scaled by 1e100) or overflow (1e300).

:func:`prediction_warnings` states those conditions as one-line warnings,
which the scenario check collects (``Scenario.warnings``) and ``aeroelastic
run`` prints: the run still goes ahead, but nobody is surprised by its
statuses.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

MAX_GROWTH = 1e6
"""Largest growth of the linearised plant's response over the horizon that is not warned about.

Beyond it the Hessian spans more than 12 orders of magnitude: order-3 solves
already fail there (18 m/s, 4 s), order 1 a few orders later."""

MAX_GAIN_DEG_PER_DEG = 1e6
"""Largest predicted pitch change per degree of planned flap (deg/deg) that is not warned about."""


def horizon_growth(plant: Any, horizon_s: float) -> tuple[float, float]:
    """``(growth, rate)``: ``exp(rate * horizon_s)`` with ``rate`` the largest ``Re(lambda)`` of the
    linearised plant, 1/s (growth 1 for a stable plant)."""
    rate = float(np.max(np.linalg.eigvals(np.asarray(plant.A, dtype=float)).real))
    exponent = max(rate, 0.0) * float(horizon_s)
    return (math.exp(exponent) if exponent < 700.0 else math.inf), rate


def prediction_warnings(plant: Any, horizon_s: float, pitch_jacobian_deg: np.ndarray | None) -> list[str]:
    """One-line warnings (empty when the prediction is well conditioned).

    Parameters
    ----------
    plant:
        The design plant (its linearisation ``A``).
    horizon_s:
        The cost horizon T_H, s.
    pitch_jacobian_deg:
        Predicted pitch per planned flap node at rest, deg/deg (any shape), or None.
    """
    out: list[str] = []
    growth, rate = horizon_growth(plant, horizon_s)
    if growth > MAX_GROWTH:
        out.append(f"the prediction over the {horizon_s:g} s horizon is ill-conditioned: the linearised plant "
                   f"(Re(lambda) = {rate:.3g} /s) grows by {growth:.2g} over it (more than {MAX_GROWTH:.0e}), so "
                   "the solver may fail on every step and the controller hold the flap; shorten the horizon")
    if pitch_jacobian_deg is not None:
        with np.errstate(all="ignore"):
            jac = np.asarray(pitch_jacobian_deg, dtype=float)
            finite = bool(np.all(np.isfinite(jac)))
            gain = float(np.max(np.abs(jac))) if finite and jac.size else 0.0
        if not finite:
            out.append("the prediction's sensitivity to the flap is not finite (kernel gains overflow): every "
                       "solve will fail and the controller hold the flap")
        elif gain > MAX_GAIN_DEG_PER_DEG and growth <= MAX_GROWTH:
            out.append(f"the prediction is ill-conditioned: up to {gain:.2g} deg of pitch per deg of flap (more "
                       f"than {MAX_GAIN_DEG_PER_DEG:.0e}); check the kernel gains")
    return out
