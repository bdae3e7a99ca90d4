"""The report's edge of the envelope (issue 31): the highest airspeed at which each controller holds the wing.

Rows: the Volterra MPC on the shipped kernel schedule, on the edge schedule (``config/kernels/schedule_edge``:
order 2, docs/envelope.md) and on the rate schedule (``config/kernels/schedule_rate``: order 2, made for 24-30 m/s
under a rate limit; above 30 m/s its 30 m/s entry), the demo's LQI; columns: no flap-rate limit and :data:`RATE_LIMIT_DEG_S`. Each edge is
:func:`~aeroelastic_control.studies.envelope_edge.bisect_edge` over
:func:`~aeroelastic_control.studies.envelope_edge.controller_holds` (the regulator run of ``aeroelastic envelope``
from 5 deg, |flap| <= 15 deg, 10 s; held: completed, |pitch| < 0.05 deg over the last 2 s) in :data:`EDGE_RANGE` to
0.5 m/s, one edge per process of the campaign engine: what ``aeroelastic envelope --edge --no-physical-limit
--edge-range 24:60 [--kernels ...]`` prints.

Beside them the physical limit's edge, bracketed rather than bisected (a whole-run optimal-control solve per
airspeed takes minutes there): from below, the highest airspeed at which a bounded trajectory is shown (a
controller of the table holds the wing, or ``aeroelastic limit`` computes a limit: :data:`LIMIT_SOLVED_M_S`);
from above, per column, the lowest airspeed on a :data:`PROOF_RESOLUTION_M_S` grid at which
:mod:`aeroelastic_sim.null_controllable` proves that no flap history holds the wing (computed here: the proof takes
about a second an airspeed, a few under the rate limit, where it is the rate-aware proof: a linear program per
direction).

Deterministic (offline solve budgets), so the table is in the compared part of the report. ``test/test_report.py``
regenerates it from brackets about the committed edges (:class:`EdgeSearch` with ``known``): each edge is then
searched in ``[e, e + 0.5]`` only (two runs instead of the bisection's seven or so), which returns ``e`` exactly when
the controller holds the wing at ``e`` and not 0.5 m/s above, as the full bisection found.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

from aeroelastic_control.core.paths import package_root
from aeroelastic_control.report.cases import Progress
from aeroelastic_control.report.markdown_table import table_head, table_row
from aeroelastic_control.studies.campaign_engine import map_items
from aeroelastic_control.studies.envelope import LABELS, SHIPPED_SCHEDULE, EnvelopeSettings, point_document
from aeroelastic_control.studies.envelope_edge import EDGE_RESOLUTION_M_S, bisect_edge, controller_holds
from aeroelastic_control.studies.physical_limit import PROOF_BAND_DEG, infeasible_result, problem_from_scenario
from aeroelastic_control.simulation.scenario import Scenario

#: Airspeeds the edges are searched between, m/s (below 24 m/s every controller here holds the wing).
EDGE_RANGE = (24.0, 60.0)
#: The grid of the proof's airspeed (the bracket's high end), m/s: finer than the edges' (a proof costs no run).
PROOF_RESOLUTION_M_S = 0.1
#: The rate limit of the second column, deg/s.
RATE_LIMIT_DEG_S = 100.0
RATES: tuple[float | None, ...] = (None, RATE_LIMIT_DEG_S)
EDGE_SCHEDULE = "config/kernels/schedule_edge"
RATE_SCHEDULE = "config/kernels/schedule_rate"
#: The rows: key -> (label, controller, kernels).
ROWS: dict[str, tuple[str, str, str]] = {
    "mpc_shipped": (f"{LABELS['volterra_mpc']} (shipped schedule)", "volterra_mpc", SHIPPED_SCHEDULE),
    "mpc_edge": (f"{LABELS['volterra_mpc']} (edge schedule)", "volterra_mpc", EDGE_SCHEDULE),
    "mpc_rate": (f"{LABELS['volterra_mpc']} (rate schedule, 24-30 m/s)", "volterra_mpc", RATE_SCHEDULE),
    "lqr": (LABELS["lqr"], "lqr", SHIPPED_SCHEDULE),
}
#: Highest airspeed (m/s), per rate limit, at which ``aeroelastic limit`` computes a bounded whole-run optimum from
#: 5 deg (docs/where_mpc_wins.md, "The edge of the envelope"): 44.5 m/s without a rate limit (1.5595 deg; ``aeroelastic
#: limit config/scenarios/envelope_u30_regulator.yaml --edge --min 40 --max 48``), 30 m/s under 100 deg/s (1.4215
#: deg; the same with ``--set plant.flap_rate_limit_deg_s=100 --edge --min 30 --max 31 --tol 0.25``), both by
#: multiple shooting; no bounded start at 45 and 30.1 m/s, where IPOPT reports the problem infeasible too.
#: Quoted: the bisections take 20-60 s each, more than this table's regeneration should add.
LIMIT_SOLVED_M_S: dict[float | None, float] = {None: 44.5, RATE_LIMIT_DEG_S: 30.0}

Key = tuple[str, "float | None"]


@dataclass(frozen=True)
class EdgeSearch:
    """Where each edge is searched: the whole :data:`EDGE_RANGE` by bisection (``known`` None), or the bracket
    ``[e, e + 0.5]`` about a known edge ``e`` of each (row key, rate limit) (None: below the range)."""

    known: Mapping[Key, float | None] | None = None

    def bracket(self, key: Key) -> tuple[float, float]:
        low, high = EDGE_RANGE
        if self.known is None:
            return low, high
        edge = self.known[key]
        if edge is None:
            return low, low + EDGE_RESOLUTION_M_S
        return (high - EDGE_RESOLUTION_M_S, high) if math.isclose(edge, high) else (edge, edge + EDGE_RESOLUTION_M_S)


FULL_SEARCH = EdgeSearch()


@dataclass
class EdgeTable:
    """The edges found: (row key, rate limit) -> m/s (None: not held at the range's low end)."""

    edges: dict[Key, float | None] = field(default_factory=dict)
    proved_infeasible_m_s: dict[float | None, float | None] = field(default_factory=dict)
    """Per rate limit: the lowest airspeed of the proof's grid in the range at which no flap history holds the
    wing (proved), m/s (None: not proved at the range's top)."""


def _settings(kernels: str, rate: float | None) -> EnvelopeSettings:
    return EnvelopeSettings(controllers=("volterra_mpc", "lqr"), airspeeds=(EDGE_RANGE[0],), open_loop=False,
                            flap_rate_limit_deg_s=rate, kernels=kernels)


def edge_job(item: tuple[str, float | None, float, float]) -> tuple[Key, float | None]:
    """One edge: ``(row key, rate limit, low, high)`` -> its key and the edge found by bisection."""
    key, rate, low, high = item
    _, controller, kernels = ROWS[key]
    settings = _settings(kernels, rate)
    edge, _ = bisect_edge(lambda u: controller_holds(settings, controller, u), low, high)
    return (key, rate), edge


def proved_infeasible(low: float, high: float, rate: float | None = None) -> float | None:
    """The lowest airspeed on the grid ``low + k * PROOF_RESOLUTION_M_S`` up to ``high`` at which the proof of
    :func:`~aeroelastic_control.studies.physical_limit.infeasible_result` holds for the envelope's regulator case
    under the flap-rate limit ``rate`` (deg/s, None: none), by bisection (the unstable mode only grows with
    airspeed); None when it does not hold at ``high``."""
    def proved(u: float) -> bool:
        doc = point_document(_settings(SHIPPED_SCHEDULE, rate), "lqr", u)
        return infeasible_result(problem_from_scenario(Scenario.from_dict(doc, base_dir=package_root()))) is not None

    if not proved(high):
        return None
    # bisect_edge finds the highest airspeed *not* proved; the next grid point is the lowest proved.
    edge, _ = bisect_edge(lambda u: not proved(u), low, high, PROOF_RESOLUTION_M_S)
    return low if edge is None else round(edge + PROOF_RESOLUTION_M_S, 9)


def run_edge_table(jobs: int, progress: Progress | None, search: EdgeSearch = FULL_SEARCH) -> EdgeTable:
    """Every edge of the table (``jobs`` processes), and the proof's airspeed."""
    items = [(key, rate, *search.bracket((key, rate))) for rate in RATES for key in ROWS]

    def done(result: tuple[Key, float | None]) -> None:
        if progress:
            (key, rate), edge = result
            progress(f"edge {key}, rate limit {rate}: {edge} m/s")

    pool = map_items(edge_job, items, jobs, done)
    if pool.interrupted:
        raise KeyboardInterrupt
    table = EdgeTable(dict(pool.results))
    for rate in RATES:
        low = max([e for (_, r), e in table.edges.items() if r == rate and e is not None] + [LIMIT_SOLVED_M_S[rate]])
        table.proved_infeasible_m_s[rate] = proved_infeasible(low, EDGE_RANGE[1], rate)
    return table


def _cell(edge: float | None) -> str:
    if edge is None:
        return f"below {EDGE_RANGE[0]:g}"
    return f">= {edge:g}" if math.isclose(edge, EDGE_RANGE[1]) else f"{edge:g}"


def _limit_cell(table: EdgeTable, rate: float | None) -> str:
    held = [e for (_, r), e in table.edges.items() if r == rate and e is not None]
    shown = max(held + [LIMIT_SOLVED_M_S[rate]])
    above = table.proved_infeasible_m_s.get(rate)
    return f"[{shown:g}, {above:g})" if above is not None else f">= {shown:g}"


def _rate_words(rate: float | None) -> str:
    return "without a rate limit" if rate is None else f"under {rate:g} deg/s"


def edge_table_markdown(table: EdgeTable) -> list[str]:
    """The subsection: the table, the commands, how the physical limit's bracket is made."""
    low, high = EDGE_RANGE
    head = ["controller"] + [f"edge, rate limit {r:g} deg/s (m/s)" if r else "edge, no rate limit (m/s)"
                             for r in RATES]
    lines = ["### The edge of the envelope", "",
             f"The highest airspeed (bisection in {low:g}..{high:g} m/s to {EDGE_RESOLUTION_M_S:g} m/s) at which each "
             "controller holds the wing from 5 deg (the run completes and |pitch| < 0.05 deg over the last 2 s), "
             "|flap| <= 15 deg, 10 s, without and with a "
             f"{RATE_LIMIT_DEG_S:g} deg/s flap-rate limit: `aeroelastic envelope --edge --no-physical-limit "
             f"--edge-range {low:g}:{high:g} --out DIR` (the shipped schedule and the LQR; "
             f"`--kernels {EDGE_SCHEDULE}` for the edge schedule, `--kernels {RATE_SCHEDULE}` for the rate "
             "schedule; [envelope.md](../envelope.md)).", "",
             *table_head(head, "l" + "r" * len(RATES))]
    for key, (label, _, _) in ROWS.items():
        lines.append(table_row([label, *(_cell(table.edges.get((key, r))) for r in RATES)]))
    lines.append(table_row(["physical limit (bracketed, see below)", *(_limit_cell(table, r) for r in RATES)]))
    proved = [(r, u) for r, u in table.proved_infeasible_m_s.items() if u is not None]
    lines += ["", "The physical limit's edge is bracketed, [low, high): a bounded trajectory exists at the low figure (a "
              "controller above holds the wing there, or `aeroelastic limit` computes a bounded whole-run optimum "
              "there: "
              + ", ".join(f"{u:g} m/s " + _rate_words(r) for r, u in LIMIT_SOLVED_M_S.items()) + ")"
              + (f"; the high figure is proved, the lowest airspeed on a {PROOF_RESOLUTION_M_S:g} m/s grid from which "
                 "no flap history within |flap| <= 15 deg (and the rate limit) keeps the pitch within "
                 f"{PROOF_BAND_DEG:g} deg (the model's range) with the state bounded: "
                 + ", ".join(f"{u:g} m/s " + _rate_words(r) for r, u in proved)
                 + " (the unstable mode's bounded-input null-controllable region, the flap's part under the rate limit a "
                 "linear program per direction, the spring's along the pitch's reachable set: "
                 "`aeroelastic_sim/null_controllable.py`; `aeroelastic limit` says `infeasible` there)." if proved else "."), ""]
    return lines


def known_edges(markdown: str) -> dict[Key, float | None]:
    """The edges of a report's table (:func:`edge_table_markdown`), by (row key, rate limit): what
    :class:`EdgeSearch` brackets to check a committed report cheaply."""
    text = markdown.split("### The edge of the envelope", 1)[1]
    out: dict[Key, float | None] = {}
    for key, (label, _, _) in ROWS.items():
        row = next(line for line in text.splitlines() if line.startswith(f"| {label} |"))
        cells = [c.strip() for c in row.strip("|").split("|")[1:]]
        for rate, cell in zip(RATES, cells):
            out[(key, rate)] = None if cell.startswith("below") else float(cell.removeprefix(">= "))
    return out

