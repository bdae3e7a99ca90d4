"""What a bag says about each step besides state and flap: reference, active controller, events, health.

Step 4 of rebuilding a run (:mod:`aeroelastic_control.analysis.rebuild`). Stamped
records are matched to steps by stamp: the controllers' ``/diagnostics``
reports (``stamp_ns``, ``pitch_ref_rad``, ``solve_time_ms``), the mux's change
records (``active_controller``, ``active_since_ns``, ``event``) and the
candidate commands on ``/controllers/<name>/flap_cmd``. The two latched
topics without a stamp are placed by receive time only where no stamped
record covers a step:

* ``/aeroelastic/pitch_ref`` cannot be dated otherwise: a value applies from
  the first state sample received at or after it (the first value also
  before it: a recorder that matched the latched publisher late);
* ``/aeroelastic/active_controller`` is placed the same way, then each change
  is moved to the step that agrees best with the stamped evidence: the mux
  forwards its active controller's candidate unchanged, so at each step the
  forwarded command equals the candidate of the controller in charge.

The run's health comes from the simulator's status (``"<node>: simulator"``)
and the mux's (``flap_mux``): the last value of each counter in the bag.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from aeroelastic_control.core import contract
from aeroelastic_control.core.report_batch import expand
from aeroelastic_control.analysis.rebuild import Grid, RunStates

UNKNOWN = "unknown"
"""Controller name of steps for which the bag says nothing about the active controller."""

FALLBACK_RE = re.compile(r"^\s*(?P<to>\S+)\s+\(fallback from (?P<from>[^:)]+?)(?::\s*(?P<reason>.*))?\)\s*$")
"""An ``/aeroelastic/active_controller`` text announcing a watchdog fallback."""


def number(text: Any) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def integer(text: Any) -> int | None:
    try:
        return int(text)
    except (TypeError, ValueError):
        v = number(text)
        return int(v) if math.isfinite(v) else None


def controller_of(status_name: str, values: Mapping[str, str]) -> str:
    if values.get(contract.KEY_CONTROLLER):
        return values[contract.KEY_CONTROLLER]
    name = status_name.strip()
    if name.startswith(contract.CONTROLLER_STATUS_PREFIX):
        name = name[len(contract.CONTROLLER_STATUS_PREFIX):]
    name = name.split(":")[0].strip().split("/")[-1]
    suffix = contract.CONTROLLER_NODE_SUFFIX
    return name[: -len(suffix)] if name.endswith(suffix) else name


def latest_at_or_before(times: np.ndarray, event_times: np.ndarray) -> np.ndarray:
    """For each of ``times``, the index of the last event with time <= it (-1 if none). Stable for ties."""
    return np.searchsorted(event_times, times, side="right") - 1


@dataclass
class Diag:
    """One decoded /diagnostics status: receive time, header stamp, name, message and key-values."""

    log: int
    stamp: int
    name: str
    message: str
    values: dict[str, str]


def diagnostics(messages: list[Any], run: RunStates) -> tuple[list[Diag], int]:
    """Statuses received during the analysed epoch, in file order, and the number of undecodable arrays.

    A status batching several answers (:mod:`aeroelastic_control.core.report_batch`) comes out as one
    :class:`Diag` per answer, in order."""
    out: list[Diag] = []
    bad = 0
    for m in messages:
        if m.topic != contract.DIAGNOSTICS_TOPIC or not run.belongs(m.log_time_ns):
            continue
        if m.message is None:
            bad += 1
            continue
        stamp = contract.stamp_to_ns(m.message.header.stamp)
        for status in m.message.status:
            for values in expand(contract.diagnostic_values(status)):
                out.append(Diag(m.log_time_ns, stamp, status.name, status.message, values))
    return out, bad


# --------------------------------------------------------------------------- reference

def reference(messages: list[Any], diags: list[Diag], grid: Grid, n: int, logs: np.ndarray, run: RunStates,
              problems: list[str], active: list[str] | None = None) -> np.ndarray:
    """Pitch reference per state sample (rad): controllers' exact records, else ``pitch_ref`` by receive time.
    Where ``active`` (the controller of each step) is given, the active controller's record of a step wins: a hot
    standby lagging behind the loop answers an older state after a new reference arrived and records that state
    with the new reference."""
    ref = np.zeros(n + 1)
    covered = np.zeros(n + 1, dtype=bool)
    exact = np.zeros(n + 1, dtype=bool)
    msgs = [(m.log_time_ns, float(m.message.data)) for m in messages
            if m.topic == contract.PITCH_REF_TOPIC and m.message is not None and run.belongs(m.log_time_ns)
            and math.isfinite(float(m.message.data))]
    late = 0
    if msgs:
        msgs.sort(key=lambda r: r[0])  # stable: equal receive times keep file order
        idx = latest_at_or_before(logs, np.array([r[0] for r in msgs], dtype=np.int64))
        late = int((idx < 0).sum())  # a latched value received after the first samples held before it too
        ref[:] = [msgs[max(int(i), 0)][1] for i in idx]
        covered[:] = True
    records = [(grid.step_of(integer(d.values[contract.KEY_STAMP])), number(d.values[contract.KEY_REFERENCE]), d)
               for d in diags if contract.KEY_REFERENCE in d.values and contract.KEY_STAMP in d.values]
    records = [(k, value, d) for k, value, d in records if k is not None and k <= n and math.isfinite(value)]
    for k, value, _ in records:
        ref[k], covered[k], exact[k] = value, True, True
    for k, value, d in records if active else ():
        if k < len(active) and controller_of(d.name, d.values) == active[k]:
            ref[k] = value
    if late and not exact[:late].all():
        problems.append(f"the first {contract.PITCH_REF_TOPIC} was received after {late} state samples; its value "
                        "is assumed before it too (latched value received late)")
    if not covered.all():
        problems.append(f"no pitch reference recorded for {int((~covered).sum())} of {n + 1} state samples (first "
                        f"at t = {grid.time(int(np.argmin(covered))):.6g} s): 0 rad assumed there")
    return ref


# --------------------------------------------------------------------------- active controller

def _candidates(messages: list[Any], grid: Grid, run: RunStates) -> dict[str, dict[int, float]]:
    """Each controller's candidate command per step, from ``/controllers/<name>/flap_cmd``."""
    out: dict[str, dict[int, float]] = {}
    for m in messages:
        name = contract.controller_of_cmd_topic(m.topic)
        if name is None or m.message is None or not run.belongs(m.log_time_ns):
            continue
        d = contract.flap_from_msg(m.message)
        k = grid.step_of(d.stamp_ns) if d.ok else None
        if k is not None:  # the last answer of a stamp: after a reset, the new epoch's comes last
            out.setdefault(name, {})[k] = float(d.value)  # type: ignore[arg-type]
    return out


def _refine(active: list[str], commands: dict[int, float], candidates: dict[str, dict[int, float]]) -> int:
    """Move each change of ``active`` to the step where the forwarded commands agree best; returns moves."""
    n = len(active)
    changes = [k for k in range(1, n) if active[k] != active[k - 1]]
    moved = 0
    for i, j in enumerate(changes):
        a, b = active[j - 1], active[j]
        if a not in candidates or b not in candidates:
            continue
        lo = changes[i - 1] if i else 0
        hi = changes[i + 1] if i + 1 < len(changes) else n

        def says(name: str, k: int) -> bool:
            c = candidates[name].get(k)
            return c is not None and k in commands and c == commands[k]

        # contradictions of a change at s: steps before s that only b explains, at/after s that only a explains
        only_b = np.array([says(b, k) and not says(a, k) for k in range(lo, hi)], dtype=int)
        only_a = np.array([says(a, k) and not says(b, k) for k in range(lo, hi)], dtype=int)
        splits = np.arange(1, hi - lo)  # change at lo + split
        if not splits.size:
            continue
        cost = np.cumsum(only_b)[splits - 1] + (only_a.sum() - np.cumsum(only_a)[splits - 1])
        best = int(cost.min())
        if cost[j - lo - 1] == best:
            continue
        s = lo + 1 + int(np.argmin(cost))
        active[lo:hi] = [a] * (s - lo) + [b] * (hi - s)
        changes[i] = s
        moved += 1
    return moved


def active_controller(messages: list[Any], diags: list[Diag], grid: Grid, n: int, logs: np.ndarray,
                      commands: dict[int, float], run: RunStates, problems: list[str]) -> list[str]:
    """Active controller per step: the mux's records by stamp, else the String by receive time, refined."""
    active = [UNKNOWN] * n
    msgs = [(m.log_time_ns, str(m.message.data)) for m in messages
            if m.topic == contract.ACTIVE_CONTROLLER_TOPIC and m.message is not None and run.belongs(m.log_time_ns)]
    msgs.sort(key=lambda r: r[0])
    late = 0
    if msgs and n:
        idx = latest_at_or_before(logs[:n], np.array([r[0] for r in msgs], dtype=np.int64))
        late = int((idx < 0).sum())  # held before the first message too, as for the reference
        for k, i in enumerate(idx):
            words = msgs[max(int(i), 0)][1].split()
            active[k] = words[0] if words else UNKNOWN
    records = []
    for d in diags:
        if contract.KEY_ACTIVE_CONTROLLER in d.values and contract.KEY_ACTIVE_SINCE in d.values:
            since = integer(d.values[contract.KEY_ACTIVE_SINCE])
            if since is not None and d.values[contract.KEY_ACTIVE_CONTROLLER]:
                records.append((since, d.values[contract.KEY_ACTIVE_CONTROLLER].split()[0]))
    exact = np.zeros(n, dtype=bool)
    if records and n:
        records.sort(key=lambda r: r[0])
        step_stamps = np.array([grid.stamp(k) for k in range(n)], dtype=np.int64)
        idx = latest_at_or_before(step_stamps, np.array([r[0] for r in records], dtype=np.int64))
        for k, i in enumerate(idx):
            if i >= 0:
                active[k] = records[i][1]
                exact[k] = True
    elif msgs and n:
        moved = _refine(active, commands, _candidates(messages, grid, run))
        if moved:
            problems.append(f"{moved} controller change(s) received out of step with the states were placed by "
                            "the forwarded commands (the candidate the mux forwarded)")
    if late and not exact[:late].all():
        problems.append(f"the first {contract.ACTIVE_CONTROLLER_TOPIC} was received after {late} steps; its "
                        "controller is assumed before it too (latched value received late)")
    if n and UNKNOWN in active:
        problems.append(f"the active controller is unknown for {active.count(UNKNOWN)} of {n} steps (no "
                        f"{contract.ACTIVE_CONTROLLER_TOPIC} message and no mux record in /diagnostics)")
    return active


# --------------------------------------------------------------------------- events, solves

@dataclass(frozen=True)
class FallbackEvent:
    """One watchdog fallback seen in the bag: at scenario time ``t`` (s; NaN if after the last state)."""

    t: float
    previous: str
    active: str
    reason: str

    def to_json(self) -> dict[str, Any]:
        return {"t": self.t, "from": self.previous, "to": self.active, "reason": self.reason}


def fallback_events(messages: list[Any], diags: list[Diag], grid: Grid, n: int, logs: np.ndarray,
                    run: RunStates) -> list[FallbackEvent]:
    """Fallbacks dated by the mux's stamp in /diagnostics; without mux events, by the String's receive time."""
    mux_events = [d for d in diags if d.name == contract.MUX_STATUS and contract.KEY_EVENT in d.values]
    out: list[FallbackEvent] = []
    if mux_events:
        for d in mux_events:
            if d.values[contract.KEY_EVENT] != contract.EVENT_FALLBACK:
                continue
            k = grid.step_of(integer(d.values.get(contract.KEY_ACTIVE_SINCE, d.values.get(contract.KEY_STAMP))))
            out.append(FallbackEvent(grid.time(k) if k is not None and k <= n else math.nan,
                                     d.values.get(contract.KEY_PREVIOUS, ""),
                                     d.values.get(contract.KEY_ACTIVE_CONTROLLER, "").split(" ")[0],
                                     d.values.get(contract.KEY_REASON, "")))
        return out
    for m in messages:
        if m.topic != contract.ACTIVE_CONTROLLER_TOPIC or m.message is None or not run.belongs(m.log_time_ns):
            continue
        fm = FALLBACK_RE.match(str(m.message.data))
        if fm:
            j = int(np.searchsorted(logs, m.log_time_ns, side="left"))
            out.append(FallbackEvent(grid.time(j) if j <= n else math.nan, fm.group("from").strip(),
                                     fm.group("to"), (fm.group("reason") or "").strip()))
    return sorted(out, key=lambda e: math.inf if math.isnan(e.t) else e.t)


def solve_reports(diags: list[Diag], grid: Grid, n: int) -> tuple[dict[str, np.ndarray], dict[str, list[str]]]:
    """Per controller, solve time (s) and status at each step from the ``solve_time_ms`` reports."""
    solve: dict[str, dict[int, tuple[float, str]]] = {}
    for d in diags:
        if contract.KEY_SOLVE_TIME not in d.values:
            continue
        k = grid.step_of(integer(d.values[contract.KEY_STAMP]) if contract.KEY_STAMP in d.values else d.stamp)
        if k is None or k >= n:
            continue
        ms = number(d.values[contract.KEY_SOLVE_TIME])
        solve.setdefault(controller_of(d.name, d.values), {})[k] = (ms / 1e3, d.values.get(contract.KEY_STATUS, ""))
    times = {name: np.array([per.get(k, (math.nan, ""))[0] for k in range(n)]) for name, per in solve.items()}
    statuses = {name: [per.get(k, (math.nan, ""))[1] for k in range(n)] for name, per in solve.items()}
    return times, statuses


# --------------------------------------------------------------------------- health

@dataclass
class Health:
    """What the simulator's and the mux's /diagnostics say about the run (last value of each counter)."""

    phase: str | None = None
    """The simulator's last phase (None: no simulator status in the bag)."""
    t_sim_s: float = math.nan
    reason: str = ""
    """The simulator's ``reason`` key (why a run failed)."""
    sim_steps: int | None = None
    diverged_at_s: float | None = None
    sim_misses: int = 0
    deadline_misses: int = 0
    stale_answers: int = 0
    mux_holds: int = 0
    zero_flap_steps: int = 0
    fallbacks: int = 0
    rejected_inputs: int = 0
    airspeeds: list[float] = field(default_factory=list)
    """Distinct airspeeds the simulator reported, m/s, in order."""
    sim_values: dict[str, str] = field(default_factory=dict)
    """The last value of each key of the simulator's statuses (its loop latency among them)."""


def health(diags: list[Diag]) -> Health:
    """The run's :class:`Health` from the statuses of the analysed epoch."""
    h = Health()
    sim: dict[str, str] = {}
    mux: dict[str, str] = {}
    rejected: dict[str, int] = {}
    for d in diags:
        if d.name.endswith(contract.SIM_STATUS_SUFFIX):
            sim.update(d.values)
            h.phase = d.values.get(contract.KEY_PHASE) or (d.message.split() or [""])[0]
            speed = number(d.values.get(contract.KEY_AIRSPEED))
            if math.isfinite(speed) and speed not in h.airspeeds:
                h.airspeeds.append(speed)
        elif d.name == contract.MUX_STATUS:
            mux.update(d.values)
        key = next((k for k in (contract.KEY_REJECTED, contract.KEY_REJECTED_ALIAS) if k in d.values), None)
        v = integer(d.values[key]) if key is not None else None
        if v is not None:
            rejected[d.name] = max(rejected.get(d.name, 0), v)
        v = integer(d.values.get(contract.KEY_FALLBACKS))
        if v is not None:
            h.fallbacks = max(h.fallbacks, v)
    count = lambda values, key: max(integer(values.get(key)) or 0, 0)  # noqa: E731
    h.sim_misses, h.deadline_misses = count(sim, contract.KEY_MISSES), count(sim, contract.KEY_DEADLINE_MISSES)
    h.stale_answers = count(sim, contract.KEY_STALE)
    h.mux_holds, h.zero_flap_steps = count(mux, contract.KEY_HELD), count(mux, contract.KEY_ZERO_FLAP)
    h.rejected_inputs = sum(rejected.values())
    h.sim_values = sim
    h.t_sim_s = number(sim.get(contract.KEY_T_SIM))
    h.reason = sim.get(contract.KEY_REASON, "")
    h.sim_steps = integer(sim.get(contract.KEY_STEPS)) if contract.KEY_STEPS in sim else None
    if h.phase == contract.PHASE_DIVERGED:
        at = number(sim.get(contract.KEY_DIVERGED_AT, sim.get(contract.KEY_T_SIM)))
        h.diverged_at_s = at if math.isfinite(at) else None
    return h
