"""The physical limit's edge: the highest airspeed at which whole-run optimal control holds the wing.

:func:`limit_edge` bisects the airspeed of a scenario's case (its initial state, reference, flap and rate limits,
duration) between ``low`` and ``high`` to ``tol`` m/s: an airspeed is *feasible* when
:func:`~aeroelastic_control.studies.physical_limit.limit_of_scenario` computes a limit there (a bounded whole-run optimum,
converged or not), *infeasible* when it proves none exists (``status: infeasible``,
:mod:`aeroelastic_sim.null_controllable`) or finds no bounded start (no proof either way: the edge found is then a
lower bound of the true one, and ``proved_above_m_s`` an upper bound when some airspeed was proved infeasible).
``aeroelastic limit SCENARIO --edge [--min 30 --max 50]`` prints it.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field
from typing import Callable

from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.validation import number
from aeroelastic_control.studies.physical_limit import LimitSettings, limit_of_scenario
from aeroelastic_control.simulation.scenario import Scenario

Progress = Callable[[str], None]


@dataclass(frozen=True)
class EdgeResult:
    """The edge :func:`limit_edge` found."""

    airspeed_m_s: float | None
    """Highest airspeed tried at which a limit was computed, m/s (within ``tol`` of the edge); None when even
    ``low`` is infeasible."""
    status: str
    """``edge`` (feasible at ``airspeed_m_s``, not ``tol`` above it), ``feasible_to_high`` (feasible at ``high``:
    the edge is above the bracket) or ``infeasible_at_low``."""
    limit_pitch_rmse_deg: float | None
    """The limit at ``airspeed_m_s``, deg."""
    proved_above_m_s: float | None = None
    """Lowest airspeed tried at which no bounded flap history exists (proved), m/s; None if none was."""
    points: tuple[tuple[float, str, float | None], ...] = field(default=())
    """Every airspeed tried: (m/s, limit status or ``no_start``, limit deg or None), in the order tried."""
    wall_s: float = 0.0

    def to_json(self) -> dict:
        return {"edge_airspeed_m_s": self.airspeed_m_s, "status": self.status,
                "limit_pitch_rmse_deg": self.limit_pitch_rmse_deg, "proved_infeasible_above_m_s": self.proved_above_m_s,
                "points": [{"airspeed_m_s": u, "status": s, "limit_pitch_rmse_deg": v} for u, s, v in self.points],
                "wall_s": self.wall_s}


def _at(scenario: Scenario, airspeed: float) -> Scenario:
    """``scenario`` at ``airspeed``, rebuilt from its document (as ``--set plant.airspeed=U`` would), so that the
    closed-loop starts of :func:`limit_of_scenario`, which build their runs from the document, fly that airspeed too
    (replacing the plant's airspeed alone left the document's: the exact-expansion MPC's start flew 30 m/s at 44)."""
    doc = copy.deepcopy(dict(scenario.raw))
    doc["plant"] = {**dict(doc.get("plant") or {}), "airspeed": float(airspeed)}
    return Scenario.from_dict(doc, base_dir=scenario.base_dir, warnings=False)


def limit_edge(scenario: Scenario, low: float = 30.0, high: float = 50.0, tol: float = 0.5, *,
               settings: LimitSettings = LimitSettings(), progress: Progress | None = None) -> EdgeResult:
    """The highest airspeed in ``[low, high]`` (m/s, to ``tol``) at which the physical limit of ``scenario``'s case
    exists (module docstring): ``high`` first, then ``low``, then bisection."""
    low, high, tol = (number(v, name, greater=0.0) for v, name in ((low, "--min"), (high, "--max"), (tol, "--tol")))
    if high <= low:
        raise ConfigError(f"--max: must be above --min ({low:g}), got {high:g}")
    say = progress or (lambda _: None)
    t0 = time.perf_counter()
    points: list[tuple[float, str, float | None]] = []

    def feasible(airspeed: float) -> bool:
        try:
            result = limit_of_scenario(_at(scenario, airspeed), settings)
            point = (airspeed, result.status, None if result.infeasible else result.pitch_rmse_deg)
        except ConfigError as exc:
            if not str(exc).startswith("plant: no admissible start"):
                raise
            point = (airspeed, "no_start", None)
        points.append(point)
        say(f"edge: {airspeed:g} m/s: {point[1]}" + (f", limit {point[2]:.4f} deg" if point[2] is not None else ""))
        return point[2] is not None

    def done(edge: float | None, status: str) -> EdgeResult:
        value = next((v for u, _, v in points if u == edge), None)
        proved = [u for u, s, _ in points if s == "infeasible"]
        return EdgeResult(edge, status, value, min(proved) if proved else None, tuple(points),
                          time.perf_counter() - t0)

    if feasible(high):
        return done(high, "feasible_to_high")
    if not feasible(low):
        return done(None, "infeasible_at_low")
    while high - low > tol:
        mid = 0.5 * (low + high)
        low, high = (mid, high) if feasible(mid) else (low, mid)
    return done(low, "edge")
