"""The edge of the envelope: the highest airspeed at which each controller holds the wing, found by bisection.

A controller *holds* the wing at an airspeed when its regulator run of the envelope
(:func:`aeroelastic_control.studies.envelope.point_document`: nonlinear plant, ``pitch0_deg`` initial pitch, reference 0,
10 s) completes with |pitch| < :data:`~aeroelastic_sim.metrics.SUPPRESSED_PITCH_DEG` over the last
:data:`~aeroelastic_sim.metrics.SUPPRESSED_WINDOW_S` (the envelope's ``suppressed``). Its *edge* between two
airspeeds ``low`` and ``high`` is found by bisection to :data:`EDGE_RESOLUTION_M_S` (:func:`bisect_edge`), which
assumes that holding is monotone in airspeed (held below the edge, lost above it): the answer is an airspeed at
which the controller was seen to hold, with one at most :data:`EDGE_RESOLUTION_M_S` faster at which it did not.

The physical limit's edge is the highest airspeed at which whole-run optimal control on the exact plant keeps the
wing bounded and brought back (:func:`physical_limit_edge`, the one hook that names how it is computed: the same
bisection over :func:`limit_holds`, the physical-limit solve at one airspeed with the MPC's own run among its
starts). The limit solver's own edge (:func:`aeroelastic_control.studies.limit_edge.limit_edge`, ``aeroelastic
limit --edge``) starts from zero flap and an LQR run only: from 5 deg with a 15 deg flap it finds 43.0 m/s where
this hook finds 44.5 m/s (the MPC holds the wing there, so a bounded trajectory exists); both are lower bounds,
and 48 m/s is proved infeasible (:mod:`aeroelastic_sim.null_controllable`).

``aeroelastic envelope --edge`` (:mod:`aeroelastic_control.cli.envelope`) is the command line; it writes
:func:`edge_markdown` and the JSON of :func:`run_edges`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Callable, Sequence

from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.paths import package_root
from aeroelastic_control.studies.envelope import (LABELS, EnvelopePoint, EnvelopeSettings, point_document, run_point,
                                          with_rate_limit)
from aeroelastic_control.studies.physical_limit import limit_of_scenario
from aeroelastic_control.simulation.scenario import Scenario
from aeroelastic_sim.metrics import SUPPRESSED_PITCH_DEG, SUPPRESSED_WINDOW_S, tail_error_deg

#: Resolution of the bisection, m/s.
EDGE_RESOLUTION_M_S = 0.5
#: Name of the physical limit's row, and its label: the bisection over :func:`limit_holds` is a lower bound (where
#: every start of the solver diverges, the MPC's run among them, the airspeed counts as not feasible).
PHYSICAL_LIMIT = "physical_limit"
PHYSICAL_LIMIT_LABEL = "physical limit (optimal control; lower bound: its starts include the MPC's run)"
Progress = Callable[[str], None]


def _quiet(_: str) -> None:
    pass


def bisect_edge(holds: Callable[[float], bool], low: float, high: float,
                resolution: float = EDGE_RESOLUTION_M_S) -> tuple[float | None, list[tuple[float, bool]]]:
    """The highest airspeed in ``[low, high]`` at which ``holds`` is true, to ``resolution`` m/s, and every
    ``(airspeed, held)`` tried in order.

    None when it does not hold at ``low``; ``high`` when it holds there. Otherwise bisection on the grid
    ``low + k * resolution`` (so that the answers are round numbers) between the last airspeed held and the first
    not held, until they are one step apart; the one held is returned.
    """
    if not (math.isfinite(low) and math.isfinite(high) and 0.0 < low < high):
        raise ConfigError(f"--edge-range: expected 0 < LOW < HIGH, got {low:g}:{high:g}")
    if not (math.isfinite(resolution) and resolution > 0.0):
        raise ConfigError(f"edge resolution: expected a number > 0 m/s, got {resolution!r}")
    tried: list[tuple[float, bool]] = []

    def probe(u: float) -> bool:
        held = bool(holds(u))
        tried.append((u, held))
        return held

    if not probe(low):
        return None, tried
    if probe(high):
        return high, tried
    # On the grid low + k * resolution (k = 0 .. top, the last point high itself): held at k = 0, not at top.
    top = max(1, math.ceil((high - low) / resolution - 1e-9))
    held_k, lost_k = 0, top
    while lost_k - held_k > 1:
        mid = (held_k + lost_k) // 2
        if probe(round(low + mid * resolution, 9)):
            held_k = mid
        else:
            lost_k = mid
    return round(low + held_k * resolution, 9), tried


def controller_holds(settings: EnvelopeSettings, controller: str, airspeed: float) -> bool:
    """Whether ``controller`` holds the wing at ``airspeed`` under ``settings`` (its envelope run suppressed)."""
    point = EnvelopePoint(controller, airspeed, point_document(settings, controller, airspeed))
    return run_point(point).suppressed


def limit_holds(settings: EnvelopeSettings, airspeed: float) -> bool:
    """Whether whole-run optimal control keeps the wing bounded and brought back at ``airspeed`` (the physical
    limit's flap sequence, run on the exact plant, ends with |pitch| < the suppression bound over the last
    window); False where the solve finds no bounded start (:class:`ConfigError`, :class:`RuntimeError`): zero flap,
    an LQR run, the run of the MPC of ``settings`` (its kernels) and that of an MPC on the exact plant's order-2
    expansion (:func:`~aeroelastic_control.studies.physical_limit.model_mpc_scenario`) all diverge, and multiple
    shooting from zero (:func:`~aeroelastic_control.studies.physical_limit.shooting_limit`) finds no bounded run."""
    # The MPC's run is the solver's start of last resort (where zero flap and an LQR run diverge).
    doc = point_document(settings, "volterra_mpc", airspeed)
    scenario = Scenario.from_dict(doc, base_dir=package_root())
    try:
        result = limit_of_scenario(scenario)
    except (ConfigError, RuntimeError):
        return False
    t = [k * scenario.plant.dt for k in range(result.states.shape[0])]
    return tail_error_deg(t, result.states[:, 1]) < SUPPRESSED_PITCH_DEG


def physical_limit_edge(settings: EnvelopeSettings, low: float, high: float) -> float | None:
    """The physical limit's edge (m/s, or None when not even ``low`` is feasible): bisection over
    :func:`limit_holds` (the tighter lower bound: module docstring)."""
    return bisect_edge(lambda u: limit_holds(settings, u), low, high)[0]


@dataclass(frozen=True)
class EdgeRow:
    """One edge: a controller (or the physical limit) under one flap-rate limit."""

    controller: str
    flap_rate_limit_deg_s: float | None
    edge_m_s: float | None
    """Highest airspeed held, m/s (None: not even the lowest of the range)."""
    tried: tuple[tuple[float, bool], ...] = ()
    """The bisection's airspeeds and whether each was held (empty for the physical limit's hook)."""

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def run_edges(settings: EnvelopeSettings, rates: Sequence[float | None], low: float, high: float,
              physical_limit: bool = True, progress: Progress = _quiet) -> tuple[list[EdgeRow], bool]:
    """The edge of each controller of ``settings`` (and of the physical limit) under each flap-rate limit, and
    whether Ctrl-C cut the study short (then the rows are the edges whose bisection finished)."""
    rows: list[EdgeRow] = []
    try:
        for rate in rates:
            conditions = with_rate_limit(settings, rate)
            for controller in settings.controllers:
                edge, tried = bisect_edge(lambda u, c=controller: controller_holds(conditions, c, u), low, high)
                progress(f"{controller}, rate limit {rate}: edge {edge} m/s ({len(tried)} runs)")
                rows.append(EdgeRow(controller, rate, edge, tuple(tried)))
            if physical_limit:
                edge = physical_limit_edge(conditions, low, high)
                progress(f"physical limit, rate limit {rate}: edge {edge} m/s")
                rows.append(EdgeRow(PHYSICAL_LIMIT, rate, edge))
    except KeyboardInterrupt:
        return rows, True
    return rows, False


def edge_markdown(settings: EnvelopeSettings, rows: Sequence[EdgeRow], low: float, high: float) -> list[str]:
    """The edges as a Markdown table, one row per controller, one column per rate limit."""
    rates = list(dict.fromkeys(r.flap_rate_limit_deg_s for r in rows))
    names = list(dict.fromkeys(r.controller for r in rows))
    head = ["controller"] + [f"edge, rate limit {r:g} deg/s (m/s)" if r else "edge, no rate limit (m/s)"
                             for r in rates]
    lines = [f"Highest airspeed (bisection in {low:g}..{high:g} m/s to {EDGE_RESOLUTION_M_S:g} m/s) at which each "
             f"controller holds the wing from {settings.pitch0_deg:g} deg (completed, |pitch| < "
             f"{SUPPRESSED_PITCH_DEG:g} deg over the last {SUPPRESSED_WINDOW_S:g} s), |flap| <= "
             f"{settings.flap_limit_deg:g} deg, MPC kernels `{settings.kernels}`.", "",
             "| " + " | ".join(head) + " |", "|---|" + "---:|" * len(rates)]
    for name in names:
        cells = [LABELS.get(name, PHYSICAL_LIMIT_LABEL)]
        for rate in rates:
            row = next((r for r in rows if r.controller == name and r.flap_rate_limit_deg_s == rate), None)
            edge = None if row is None else row.edge_m_s
            cells.append("not run" if row is None else "below the range" if edge is None else
                         (f">= {edge:g}" if math.isclose(edge, high) else f"{edge:g}"))
        lines.append("| " + " | ".join(cells) + " |")
    return lines + [""]
