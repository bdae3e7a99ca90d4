"""Offline analysis of a recorded run: rebuild the trajectory from a bag and compute SPEC §2 metrics.

:func:`analyze_bag` reads a bag (:mod:`aeroelastic_control.bag`; a damaged
bag is analysed as far as it can be read, the damage is listed in
``problems``), rebuilds the run step by step and computes the same metrics,
with the same functions, as the in-process runner (``aeroelastic_sim.metrics``
and :func:`aeroelastic_control.runner.segments_of`), so that ``aeroelastic
analyze`` on the bag of a run prints what ``aeroelastic run`` printed.
:func:`write_run_to_bag` does the reverse for an in-process
:class:`~aeroelastic_control.runner.RunResult`: it writes the messages the
ROS stack would have published.

Conventions the publishers follow (the recorder, simulator, controller
nodes and flap mux) — this is the contract the analysis reads
-----------------------------------------------------------------------------

Steps and stamps
    Step ``k`` is identified by the header stamp of its state sample on
    ``/aeroelastic/state`` (``k * dt`` in integer ns from the first stamp);
    ``dt`` is the most common stamp difference. The flap of step ``k`` is the
    ``/aeroelastic/flap_applied`` message stamped like state ``k`` (the flap
    held from state k to state k+1); the command of step k is the
    ``/aeroelastic/flap_cmd`` with that stamp. A run of ``n`` steps has
    states ``0..n`` and flaps ``0..n-1``; a gap ends the analysed stretch
    (reported). If the stamps start again from a lower value (simulator
    reset), the last run in the bag is analysed (reported).

Log time
    Messages without a stamp (``pitch_ref``, ``active_controller``) are
    placed by their log time (receive time): a value applies from the first
    state sample whose log time is at or after its own. Both topics are
    latched, so the first value received also holds for the samples before
    it (a late-matched recorder; reported).

Pitch reference
    Per state sample, in this order of preference: (1) a ``/diagnostics``
    status with keys ``stamp_ns`` and ``pitch_ref_rad`` (the reference a
    controller used for the state with that stamp — exact, race-free);
    (2) the latest ``/aeroelastic/pitch_ref`` (std_msgs/Float64, rad)
    received at or before that state; (3) 0 when the bag has neither (reported).

Active controller
    Per step, in this order of preference: (1) ``/diagnostics`` statuses
    carrying ``active_controller`` and ``active_since_ns`` (the mux, at each
    change and whenever it likes: "from the state stamped
    ``active_since_ns`` on, the forwarded commands come from
    ``active_controller``" — exact); (2) ``/aeroelastic/active_controller``
    (std_msgs/String) by log time: its first word is the controller name.
    Segments are split at each change of name (``runner.segments_of``).

Fallbacks
    A watchdog fallback is an ``/aeroelastic/active_controller`` message of
    the form ``"<to> (fallback from <from>: <reason>)"`` (what
    ``mux.MuxEvent.describe`` writes); ``fallbacks`` is the number of those,
    or the largest cumulative ``fallbacks`` value in any ``/diagnostics``
    status if that is larger (e.g. a latched message lost before recording).

Rejected inputs
    Each node reports its own cumulative count under ``rejected_inputs``
    (``rejected`` is accepted too) in its ``/diagnostics`` status; the
    analysis takes the largest value seen per status name and sums over names.

Solve times and statuses
    A status with ``solve_time_ms`` (and ``status``; ``nan`` or an empty
    value when no solve happened) reports one solve of one controller: the
    controller is the ``controller`` key if present, else the status name
    ``controllers/<name>`` (or ``<name>: ...``, with a ``_node`` suffix
    dropped); the step is the ``stamp_ns`` key if present, else the array's
    header stamp. ``solve_time_ms`` of the report is the statistics of the
    active controller's solve per step, as ``aeroelastic run`` computes it.
"""

from __future__ import annotations

import math
import os
import re
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from aeroelastic_control import interfaces as ifc
from aeroelastic_control.bag import Bag, BagWriter, read_bag
from aeroelastic_control.errors import ConfigError
from aeroelastic_control.runner import RunResult, TrajectoryMetrics

UNKNOWN = "unknown"
"""Controller name of steps for which the bag says nothing about the active controller."""

FALLBACK_RE = re.compile(r"^\s*(?P<to>\S+)\s+\(fallback from (?P<from>[^:)]+?)(?::\s*(?P<reason>.*))?\)\s*$")
"""An ``/aeroelastic/active_controller`` text announcing a watchdog fallback."""

KEY_STAMP = "stamp_ns"
KEY_REFERENCE = "pitch_ref_rad"
KEY_ACTIVE = "active_controller"
KEY_ACTIVE_SINCE = "active_since_ns"
KEY_FALLBACKS = "fallbacks"
KEY_REJECTED = "rejected_inputs"
KEY_REJECTED_ALIAS = "rejected"
KEY_SOLVE_TIME = "solve_time_ms"
KEY_STATUS = "status"
KEY_CONTROLLER = "controller"


@dataclass(frozen=True)
class FallbackEvent:
    """One watchdog fallback seen in the bag: at scenario time ``t`` (s; NaN if after the last state)."""

    t: float
    previous: str
    active: str
    reason: str

    def to_json(self) -> dict[str, Any]:
        return {"t": self.t, "from": self.previous, "to": self.active, "reason": self.reason}


@dataclass
class BagRun(TrajectoryMetrics):
    """A run rebuilt from a bag. Angles in rad, times in s; arrays as in :class:`RunResult`."""

    path: Path
    t: np.ndarray
    """Sample times from the state stamps, (n+1,)."""
    states: np.ndarray
    """(n+1, 4)."""
    flap: np.ndarray
    """Flap applied over each step, (n,)."""
    command: np.ndarray
    """Flap commanded by the mux for each step (NaN where not recorded), (n,)."""
    reference: np.ndarray
    """(n+1,)."""
    active: list[str]
    """(n,)."""
    solve_times: dict[str, np.ndarray]
    """Per controller, solve time at each step, s (NaN where not reported)."""
    statuses: dict[str, list[str]]
    """Per controller, status at each step (``""`` where not reported)."""
    rejected_inputs: int
    fallbacks: int
    fallback_events: list[FallbackEvent]
    wall_s: float
    """Log-time span of the analysed state samples, s."""
    problems: list[str] = field(default_factory=list)
    """Damage of the bag and gaps in the run, as sentences."""

    def to_json(self) -> dict[str, Any]:
        """Metrics with the keys of ``aeroelastic run --json`` plus fallbacks and the bag's problems."""
        return {
            **self.metrics_json(),
            "fallbacks": self.fallbacks,
            "fallback_events": [e.to_json() for e in self.fallback_events],
            "bag": str(self.path),
            "bag_problems": list(self.problems),
        }


# --------------------------------------------------------------------------- helpers

def _number(text: str) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def _integer(text: str) -> int | None:
    try:
        return int(text)
    except (TypeError, ValueError):
        v = _number(text)
        return int(v) if math.isfinite(v) else None


def _controller_of(status_name: str, values: Mapping[str, str]) -> str:
    if values.get(KEY_CONTROLLER):
        return values[KEY_CONTROLLER]
    name = status_name.strip()
    if name.startswith("controllers/"):
        name = name[len("controllers/"):]
    name = name.split(":")[0].strip().split("/")[-1]
    return name[: -len("_node")] if name.endswith("_node") else name


def _latest_at_or_before(times: np.ndarray, event_times: np.ndarray) -> np.ndarray:
    """For each of ``times``, the index of the last event with time <= it (-1 if none). Stable for ties."""
    return np.searchsorted(event_times, times, side="right") - 1


@dataclass
class _State:
    log: int
    stamp: int
    x: np.ndarray


def _diag_statuses(bag: Bag) -> list[tuple[int, int, Any]]:
    """(log time, header stamp, DiagnosticStatus) of every decoded /diagnostics status, in file order."""
    out: list[tuple[int, int, Any]] = []
    for m in bag.messages:
        if m.topic == ifc.DIAGNOSTICS_TOPIC and m.message is not None:
            stamp = ifc.stamp_to_ns(m.message.header.stamp)
            for status in m.message.status:
                out.append((m.log_time_ns, stamp, status))
    return out


# --------------------------------------------------------------------------- analysis

def analyze_bag(source: str | os.PathLike[str] | Bag) -> BagRun:
    """Rebuild the run recorded in a bag and compute its metrics (see the module docstring).

    Parameters
    ----------
    source:
        Bag directory, ``.mcap`` file, or an already read :class:`Bag`.

    Raises
    ------
    BagError
        If the bag cannot be opened.
    ConfigError
        If it holds no readable state sample.
    """
    bag = source if isinstance(source, Bag) else read_bag(source)
    problems = list(bag.problems)

    # ---- states (the step grid)
    raw_states: list[_State] = []
    bad = 0
    for m in bag.messages:
        if m.topic != ifc.STATE_TOPIC or m.message is None:
            continue
        d = ifc.state_from_msg(m.message)
        if not d.ok:
            bad += 1
            continue
        raw_states.append(_State(m.log_time_ns, d.stamp_ns, d.value))  # type: ignore[arg-type]
    if bad:
        problems.append(f"{bad} state messages were malformed and ignored")
    if not raw_states:
        raise ConfigError(f"bag {str(bag.path)!r} holds no readable {ifc.STATE_TOPIC} message: nothing to analyse")
    # A simulator reset restarts the stamps: analyse the last run.
    restarts = [i for i in range(1, len(raw_states)) if raw_states[i].stamp < raw_states[i - 1].stamp]
    start = restarts[-1] if restarts else 0
    if restarts:
        problems.append(f"the state stamps restart {len(restarts)} time(s) (simulator reset); the last run "
                        f"({len(raw_states) - start} samples) is analysed")
    run_states = raw_states[start:]
    first_log_of_run = run_states[0].log
    by_stamp: dict[int, _State] = {}
    for s in run_states:
        by_stamp.setdefault(s.stamp, s)  # keep the first sample of a stamp
    stamps = sorted(by_stamp)
    stamp0 = stamps[0]
    if len(stamps) >= 2:
        dt_ns = Counter(np.diff(stamps).tolist()).most_common(1)[0][0]
    else:
        dt_ns = 0
    n_states = 1
    if dt_ns > 0:
        while stamp0 + n_states * dt_ns in by_stamp:
            n_states += 1
        if n_states < len(stamps):
            problems.append(f"state samples missing after t = {(stamp0 + (n_states - 1) * dt_ns) / 1e9:.6g} s; "
                            f"analysed up to there ({len(stamps) - n_states} later samples ignored)")

    def step_of(stamp: int) -> int | None:
        if dt_ns <= 0:
            return 0 if stamp == stamp0 else None
        q, r = divmod(stamp - stamp0, dt_ns)
        return q if r == 0 and q >= 0 else None

    # ---- flaps (only messages logged during the analysed run)
    def flaps_on(topic: str) -> dict[int, float]:
        out: dict[int, float] = {}
        for m in bag.messages:
            if m.topic != topic or m.message is None or m.log_time_ns < first_log_of_run:
                continue
            d = ifc.flap_from_msg(m.message)
            if d.ok:
                k = step_of(d.stamp_ns)
                if k is not None:
                    out[k] = float(d.value)  # type: ignore[arg-type]
        return out

    applied = flaps_on(ifc.FLAP_APPLIED_TOPIC)
    commands = flaps_on(ifc.FLAP_CMD_TOPIC)
    if not applied and commands:
        problems.append(f"no {ifc.FLAP_APPLIED_TOPIC} in the bag: the commands of {ifc.FLAP_CMD_TOPIC} are used as "
                        "the applied flap (saturation and rate limit not accounted for)")
        applied = dict(commands)
    n = 0
    while n < n_states - 1 and n in applied:
        n += 1
    if n < n_states - 1:
        problems.append(f"applied flap missing for step {n} (t = {(stamp0 + n * dt_ns) / 1e9:.6g} s); "
                        f"analysed {n} steps of the {n_states - 1} recorded")
    grid = [by_stamp[stamp0 + k * dt_ns] for k in range(n + 1)]
    state_logs = np.array([s.log for s in grid], dtype=np.int64)
    t = np.array([(stamp0 + k * dt_ns) / 1e9 for k in range(n + 1)])
    states = np.array([s.x for s in grid])
    flap = np.array([applied[k] for k in range(n)])
    command = np.array([commands.get(k, math.nan) for k in range(n)])

    diags = _diag_statuses(bag)

    # ---- reference
    reference = np.zeros(n + 1)
    ref_msgs = [(m.log_time_ns, float(m.message.data)) for m in bag.messages
                if m.topic == ifc.PITCH_REF_TOPIC and m.message is not None and math.isfinite(float(m.message.data))]
    covered = np.zeros(n + 1, dtype=bool)
    exact_ref = np.zeros(n + 1, dtype=bool)
    late_ref = 0
    if ref_msgs:
        ref_msgs.sort(key=lambda r: r[0])  # stable: equal log times keep file order
        idx = _latest_at_or_before(state_logs, np.array([r[0] for r in ref_msgs], dtype=np.int64))
        # A latched value received after the first samples (late discovery) held before it too.
        late_ref = int((idx < 0).sum())
        for k, i in enumerate(idx):
            reference[k] = ref_msgs[max(int(i), 0)][1]
            covered[k] = True
    for _, header_stamp, status in diags:
        values = ifc.diagnostic_values(status)
        if KEY_REFERENCE in values and KEY_STAMP in values:
            stamp = _integer(values[KEY_STAMP])
            value = _number(values[KEY_REFERENCE])
            k = step_of(stamp) if stamp is not None else None
            if k is not None and k <= n and math.isfinite(value):
                reference[k] = value
                covered[k] = True
                exact_ref[k] = True
    if late_ref and not exact_ref[:late_ref].all():
        problems.append(f"the first {ifc.PITCH_REF_TOPIC} was received after {late_ref} state samples; its value "
                        "is assumed before it too (latched value received late)")
    if not covered.all():
        missing = int((~covered).sum())
        problems.append(f"no pitch reference recorded for {missing} of {n + 1} state samples (first at "
                        f"t = {t[int(np.argmin(covered))]:.6g} s): 0 rad assumed there")

    # ---- active controller
    active: list[str] = [UNKNOWN] * n
    act_msgs = [(m.log_time_ns, str(m.message.data)) for m in bag.messages
                if m.topic == ifc.ACTIVE_CONTROLLER_TOPIC and m.message is not None]
    act_msgs.sort(key=lambda r: r[0])
    fallback_events: list[FallbackEvent] = []
    late_act = 0
    if act_msgs:
        idx = _latest_at_or_before(state_logs[:n], np.array([r[0] for r in act_msgs], dtype=np.int64))
        late_act = int((idx < 0).sum())  # held before the first message too, as for the reference
        for k, i in enumerate(idx):
            words = act_msgs[max(int(i), 0)][1].split()
            active[k] = words[0] if words else UNKNOWN
        for log, text in act_msgs:
            fm = FALLBACK_RE.match(text)
            if fm:
                j = int(np.searchsorted(state_logs, log, side="left"))
                t_event = float(t[j]) if j <= n else math.nan
                fallback_events.append(FallbackEvent(t_event, fm.group("from").strip(), fm.group("to"),
                                                     (fm.group("reason") or "").strip()))
    mux_records: list[tuple[int, str]] = []
    for _, _, status in diags:
        values = ifc.diagnostic_values(status)
        if KEY_ACTIVE in values and KEY_ACTIVE_SINCE in values:
            since = _integer(values[KEY_ACTIVE_SINCE])
            if since is not None and values[KEY_ACTIVE]:
                mux_records.append((since, values[KEY_ACTIVE].split()[0]))
    exact_act = np.zeros(n, dtype=bool)
    if mux_records:
        mux_records.sort(key=lambda r: r[0])
        step_stamps = np.array([stamp0 + k * dt_ns for k in range(n)], dtype=np.int64)
        idx = _latest_at_or_before(step_stamps, np.array([r[0] for r in mux_records], dtype=np.int64))
        for k, i in enumerate(idx):
            if i >= 0:
                active[k] = mux_records[i][1]
                exact_act[k] = True
    if late_act and not exact_act[:late_act].all():
        problems.append(f"the first {ifc.ACTIVE_CONTROLLER_TOPIC} was received after {late_act} steps; its "
                        "controller is assumed before it too (latched value received late)")
    if n and UNKNOWN in active:
        problems.append(f"the active controller is unknown for {active.count(UNKNOWN)} of {n} steps (no "
                        f"{ifc.ACTIVE_CONTROLLER_TOPIC} message and no mux record in /diagnostics)")

    # ---- counters from /diagnostics
    rejected_by_name: dict[str, int] = {}
    fallbacks_diag = 0
    solve: dict[str, dict[int, tuple[float, str]]] = {}
    for _, header_stamp, status in diags:
        values = ifc.diagnostic_values(status)
        key = KEY_REJECTED if KEY_REJECTED in values else KEY_REJECTED_ALIAS if KEY_REJECTED_ALIAS in values else None
        if key is not None:
            v = _integer(values[key])
            if v is not None:
                rejected_by_name[status.name] = max(rejected_by_name.get(status.name, 0), v)
        if KEY_FALLBACKS in values:
            v = _integer(values[KEY_FALLBACKS])
            if v is not None:
                fallbacks_diag = max(fallbacks_diag, v)
        if KEY_SOLVE_TIME in values:
            stamp = _integer(values[KEY_STAMP]) if KEY_STAMP in values else header_stamp
            k = step_of(stamp) if stamp is not None else None
            if k is None or k >= n:
                continue
            ms = _number(values[KEY_SOLVE_TIME])
            solve.setdefault(_controller_of(status.name, values), {})[k] = (ms / 1e3, values.get(KEY_STATUS, ""))
    solve_times = {name: np.array([per.get(k, (math.nan, ""))[0] for k in range(n)]) for name, per in solve.items()}
    statuses = {name: [per.get(k, (math.nan, ""))[1] for k in range(n)] for name, per in solve.items()}

    wall = (int(state_logs[-1]) - int(state_logs[0])) / 1e9
    return BagRun(path=bag.path, t=t, states=states, flap=flap, command=command, reference=reference,
                  active=active, solve_times=solve_times, statuses=statuses,
                  rejected_inputs=sum(rejected_by_name.values()),
                  fallbacks=max(len(fallback_events), fallbacks_diag), fallback_events=fallback_events,
                  wall_s=wall, problems=problems)


# --------------------------------------------------------------------------- plot

def plot_run(run: BagRun | RunResult, path: str | os.PathLike[str], *, title: str | None = None) -> None:
    """PNG of pitch and reference (deg) and applied flap (deg) against time, controller segments shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(run.t)
    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(9, 5.5))
    ax1.plot(t, np.degrees(run.states[:, 1]), label="pitch", color="C0")
    ax1.plot(t, np.degrees(run.reference), label="reference", color="k", linestyle="--", linewidth=1,
             drawstyle="steps-post")
    if len(run.flap):
        # The flap is held over each step: draw it as a step function that ends at the last sample.
        ax2.step(t, np.degrees(np.append(run.flap, run.flap[-1])), where="post", color="C3", label="flap applied")
    ax1.set_ylabel("pitch (deg)")
    ax2.set_ylabel("flap (deg)")
    ax2.set_xlabel("time (s)")
    colours = {}
    palette = ["#dbe9f6", "#fde2c8", "#d9f0d3", "#eadcf2", "#f6d5d5", "#e8e8e8"]
    for seg in run.segments:
        c = colours.setdefault(seg.controller, palette[len(colours) % len(palette)])
        for ax in (ax1, ax2):
            ax.axvspan(seg.t_start, seg.t_end, color=c, alpha=0.8, linewidth=0, zorder=0)
        ax1.text(seg.t_start, 1.01, f" {seg.controller}", transform=ax1.get_xaxis_transform(), fontsize=8,
                 va="bottom", ha="left")
    for e in getattr(run, "fallback_events", []):
        if math.isfinite(e.t):
            for ax in (ax1, ax2):
                ax.axvline(e.t, color="r", linestyle=":", linewidth=1)
    ax1.legend(loc="upper right", fontsize=8)
    ax2.legend(loc="upper right", fontsize=8)
    ax1.grid(True, alpha=0.3)
    ax2.grid(True, alpha=0.3)
    fig.suptitle(title or f"pitch RMSE {run.pitch_rmse_deg:.3f} deg, control effort {run.control_effort_deg:.3f} deg",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(os.fspath(path), dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------- run -> bag

_US = 1_000


def write_run_to_bag(result: RunResult, path: str | os.PathLike[str], *, start_ns: int | None = None,
                     diagnostics: bool = True, chunk_size: int = 32 * 1024) -> Path:
    """Write an in-process run as the messages the ROS stack would have published and recorded.

    Per step ``k`` (log times ``start_ns + k * dt`` plus a few µs, in the
    stack's causal order): a changed ``active_controller`` and ``pitch_ref``,
    ``/clock``, the state, each controller's ``/diagnostics`` solve report
    (``stamp_ns``, ``solve_time_ms``, ``status``, ``rejected_inputs``,
    ``pitch_ref_rad``), the mux's change record (``active_controller``,
    ``active_since_ns``, ``fallbacks``), ``flap_cmd`` and ``flap_applied``;
    then the final state and a simulator status with ``rejected_inputs``.

    Parameters
    ----------
    result:
        The run.
    path:
        Bag directory to create (must not exist).
    start_ns:
        Log time of the first state, ns since the epoch (default: now).
    diagnostics:
        Write the ``/diagnostics`` messages (without them the analysis has to
        fall back on log-time placement and has no solve times).

    Returns
    -------
    Path
        The bag directory.
    """
    n = result.steps
    if result.scenario is not None:
        dt = result.scenario.plant.dt
    elif len(result.t) >= 2:
        dt = float(result.t[1] - result.t[0])
    else:
        dt = 0.01
    dt_ns = ifc.seconds_to_ns(dt)
    base0 = time.time_ns() if start_ns is None else int(start_ns)
    fallbacks = 0
    with BagWriter(path, chunk_size=chunk_size) as bag:
        for k in range(n + 1):
            stamp = k * dt_ns
            base = base0 + stamp
            if k < n and (k == 0 or result.active[k] != result.active[k - 1]):
                bag.write(ifc.ACTIVE_CONTROLLER_TOPIC, ifc.active_controller_msg(result.active[k]),
                          log_time_ns=base + 1 * _US)
            if k == 0 or result.reference[k] != result.reference[k - 1]:
                bag.write(ifc.PITCH_REF_TOPIC, ifc.pitch_ref_msg(float(result.reference[k])),
                          log_time_ns=base + 2 * _US)
            bag.write(ifc.CLOCK_TOPIC, ifc.clock_msg(stamp), log_time_ns=base + 5 * _US)
            bag.write(ifc.STATE_TOPIC, ifc.state_to_msg(result.states[k], stamp), log_time_ns=base + 10 * _US)
            if k == n:
                break
            if diagnostics:
                reports = []
                for name, times in result.solve_times.items():
                    t_s = float(times[k])
                    reports.append(ifc.diagnostic_status(
                        f"controllers/{name}", result.statuses[name][k],
                        {KEY_STAMP: stamp, KEY_SOLVE_TIME: t_s * 1e3, KEY_STATUS: result.statuses[name][k],
                         KEY_REJECTED: 0, KEY_REFERENCE: float(result.reference[k])}))
                for status in reports:  # one array per controller node, as each node publishes its own
                    bag.write(ifc.DIAGNOSTICS_TOPIC, ifc.diagnostic_array([status], stamp), log_time_ns=base + 20 * _US)
                if k == 0 or result.active[k] != result.active[k - 1]:
                    mux = ifc.diagnostic_status("flap_mux", result.active[k],
                                                {KEY_ACTIVE: result.active[k], KEY_ACTIVE_SINCE: stamp,
                                                 KEY_FALLBACKS: fallbacks, "event": "switch" if k else "start"})
                    bag.write(ifc.DIAGNOSTICS_TOPIC, ifc.diagnostic_array([mux], stamp), log_time_ns=base + 25 * _US)
            bag.write(ifc.FLAP_CMD_TOPIC, ifc.flap_to_msg(float(result.command[k]), stamp), log_time_ns=base + 30 * _US)
            bag.write(ifc.FLAP_APPLIED_TOPIC, ifc.flap_to_msg(float(result.flap[k]), stamp),
                      log_time_ns=base + 40 * _US)
        if diagnostics:
            sim = ifc.diagnostic_status("sim_node: simulator", "finished",
                                        {"steps": n, KEY_REJECTED: result.rejected_inputs})
            bag.write(ifc.DIAGNOSTICS_TOPIC, ifc.diagnostic_array([sim], n * dt_ns),
                      log_time_ns=base0 + n * dt_ns + 50 * _US)
    return Path(path)


def compare_metrics(a: Mapping[str, Any], b: Mapping[str, Any], *, tol: float = 1e-9,
                    keys: Sequence[str] = ("pitch_rmse_deg", "control_effort_deg", "steps", "rejected_inputs")
                    ) -> list[str]:
    """Differences between two metrics dicts (``run --json`` vs ``analyze --json``) beyond ``tol``, as sentences.

    Compares ``keys``, the segments (controller, t_start, t_end, RMSE, CE)
    and ``solve_time_ms`` when both have it. An empty list means they agree.
    """
    out: list[str] = []

    def close(x: Any, y: Any) -> bool:
        if isinstance(x, (int, float)) and isinstance(y, (int, float)):
            if math.isnan(x) and math.isnan(y):
                return True
            return abs(float(x) - float(y)) <= tol * max(1.0, abs(float(x)))
        return x == y

    for key in keys:
        if not close(a.get(key), b.get(key)):
            out.append(f"{key}: {a.get(key)!r} != {b.get(key)!r}")
    sa, sb = a.get("segments") or [], b.get("segments") or []
    if len(sa) != len(sb):
        out.append(f"segments: {len(sa)} != {len(sb)}")
    for i, (x, y) in enumerate(zip(sa, sb)):
        for key in ("controller", "t_start", "t_end", "pitch_rmse_deg", "control_effort_deg"):
            if not close(x.get(key), y.get(key)):
                out.append(f"segments[{i}].{key}: {x.get(key)!r} != {y.get(key)!r}")
    ta, tb = a.get("solve_time_ms"), b.get("solve_time_ms")
    if ta is not None and tb is not None:
        for key in ("median", "p99", "max"):
            if not close(ta.get(key), tb.get(key)):
                out.append(f"solve_time_ms.{key}: {ta.get(key)!r} != {tb.get(key)!r}")
    return out
