"""Offline analysis of a recorded run: rebuild the trajectory from a bag and compute its metrics (docs/metrics.md).

:func:`analyze_bag` reads a bag (:mod:`aeroelastic_control.bag.reader`; a
damaged bag is analysed as far as it can be read, the damage is listed in
``problems``), rebuilds the run step by step (:mod:`aeroelastic_control.analysis.rebuild`,
:mod:`aeroelastic_control.analysis.step_labels`) and computes the same metrics, with
the same functions, as the in-process runner (``aeroelastic_sim.metrics`` and
:func:`aeroelastic_control.simulation.result.segments_of`), so that ``aeroelastic
analyze`` on the bag of a run prints what ``aeroelastic run`` printed.
:func:`aeroelastic_control.ros.run_to_bag.write_run_to_bag` does the reverse
for an in-process :class:`~aeroelastic_control.simulation.result.RunResult`. Nothing
here imports ROS: messages are decoded from the definitions the bag stores
(:mod:`aeroelastic_control.bag.cdr`), names and keys come from
:mod:`aeroelastic_control.core.contract`.

Conventions the publishers follow (the recorder, simulator, controller
nodes and flap mux) — this is the contract the analysis reads
-----------------------------------------------------------------------------

Which states
    The simulator stamps its states and applied flaps ``"<run_id>/<epoch>"``
    in ``header.frame_id``. The run analysed is the run id most states carry
    (``""`` in bags recorded before run ids); states of any other sender are
    counted (``stray_states``) and ignored. A reset starts a new epoch of the
    same run id: the last epoch is analysed (``resets`` counts the others),
    and unstamped or epoch-less records received before the last state of
    the earlier epochs are left out.

Steps and stamps
    Step ``k`` is identified by the header stamp of its state sample on
    ``/aeroelastic/state`` (``k * dt`` in integer ns from the first stamp);
    ``dt`` is the most common stamp difference. The flap of step ``k`` is the
    ``/aeroelastic/flap_applied`` message stamped like state ``k`` (the flap
    held from state k to state k+1); the command of step k is the mux's
    ``/aeroelastic/flap_cmd`` with that stamp. Samples are matched to steps by
    stamp only, never by the order or time of reception. A run of ``n`` steps
    has states ``0..n`` and flaps ``0..n-1``; samples missing inside the run
    (a damaged chunk of the bag) are holes: the metrics cover the recorded
    samples, the status is ``failed`` (data incomplete) and the holes are
    reported; a bag that ends early is a shorter run.

Receive time
    Messages without a stamp (``pitch_ref``, ``active_controller``) are
    placed by their receive time where no stamped record covers a step: a
    value applies from the first state sample received at or after it; both
    topics are latched, so the first value received also holds for the
    samples before it (a late-matched recorder; reported). The pitch
    reference has no other source; a change of ``active_controller`` is then
    moved to the step where the forwarded commands equal the new
    controller's candidates (``/controllers/<name>/flap_cmd``, stamped).

Pitch reference
    Per state sample, in this order of preference: (1) a ``/diagnostics``
    status with keys ``stamp_ns`` and ``pitch_ref_rad`` (the reference a
    controller used for the state with that stamp — exact, race-free);
    (2) the latest ``/aeroelastic/pitch_ref`` (std_msgs/Float64, rad)
    received at or before that state; (3) 0 when the bag has neither (reported).

Active controller
    Per step, in this order of preference: (1) ``/diagnostics`` statuses
    carrying ``active_controller`` and ``active_since_ns`` (the mux, at each
    change: "from the state stamped ``active_since_ns`` on, the forwarded
    commands come from ``active_controller``" — exact; ``zero_flap`` is the
    mux's safe state); (2) ``/aeroelastic/active_controller`` (std_msgs/String)
    by receive time, refined by the candidates: its first word is the name.
    Segments are split at each change of name (``runner.segments_of``).

Fallbacks
    A watchdog fallback is a mux status with ``event`` = ``fallback`` in
    ``/diagnostics``, dated by its ``active_since_ns`` stamp; in a bag without
    mux events, an ``/aeroelastic/active_controller`` text of the form
    ``"<to> (fallback from <from>: <reason>)"`` dated by receive time.
    ``fallbacks`` is the number of those, or the largest cumulative
    ``fallbacks`` value in any ``/diagnostics`` status if that is larger.

Health
    ``status`` comes from the simulator's last status: phase ``finished`` ->
    ``completed``, ``diverged`` -> ``diverged`` (``diverged_at_s``; the
    metrics cover the samples before, as in process), anything else, or no
    final status -> ``failed``; ``failed`` too when the bag lacks steps the
    simulator took (damage). A bag without any simulator status (recorded by
    hand, outside this stack) cannot say whether the run ended at its last
    recorded step: ``unknown`` when its steps are intact (exit 0), ``failed``
    when it is damaged. The counters are the last values in the bag:
    ``sim_misses`` (sim ``misses``), ``deadline_misses``, ``stale_answers``
    (sim ``stale``), ``mux_holds`` (mux ``held``), ``zero_flap_steps`` (mux
    ``zero_flap``). ``rejected_inputs``: each node reports its own cumulative
    count (``rejected`` is accepted too); the largest value per status name,
    summed over names.

Airspeed
    ``airspeeds`` (and ``airspeed_m_s``: its first and last value) are the values of
    ``/aeroelastic/airspeed`` received during the run, in order of reception; in a bag without that
    topic, the ``airspeed_m_s`` values of the simulator's statuses.

Latency
    ``latency_ms`` (p50, p99, max, ms): the simulator's own loop latency
    (state published -> the mux's answer received) from its last status,
    where the bag has it; else state k received -> the mux's command for step
    k received, by the recorder. ``latency_source`` says which
    (``simulator_diagnostics`` or ``bag_receive_times``). ``hops_ms`` (the
    chain hop by hop) are always from the header stamps and receive times
    (:mod:`aeroelastic_control.analysis.latency`); ``deadline_misses`` is the
    simulator's count (0 in lockstep).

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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from aeroelastic_control.analysis import plotting
from aeroelastic_control.analysis import step_labels as labels
from aeroelastic_control.analysis import rebuild
from aeroelastic_control.analysis.latency import RunLatency, run_latency, simulator_latency
from aeroelastic_control.analysis.png_digest import digest_of, stamp_png
from aeroelastic_control.bag.reader import Bag, read_bag
from aeroelastic_control.core import contract
from aeroelastic_control.core.errors import DataError
from aeroelastic_control.core.run_status import COMPLETED, DIVERGED, FAILED, HEALTH_KEYS, UNKNOWN, exit_code
from aeroelastic_control.analysis.step_labels import FallbackEvent
from aeroelastic_control.simulation.result import RunResult, Segment, TrajectoryMetrics, segments_of
from aeroelastic_sim.metrics import control_effort_deg, pitch_rmse_deg


@dataclass
class BagRun(TrajectoryMetrics):
    """A run rebuilt from a bag. Angles in rad, times in s; arrays as in :class:`RunResult`.

    Samples missing inside the run (bag damage) are NaN in ``states`` and
    ``flap``; the metrics then cover the recorded samples only.
    """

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
    """Receive-time span of the analysed state samples, s."""
    problems: list[str] = field(default_factory=list)
    """Damage of the bag and gaps in the run, as sentences."""
    status: str = COMPLETED
    """How the run ended (:mod:`aeroelastic_control.core.run_status`; see the module docstring)."""
    diverged_at_s: float | None = None
    sim_misses: int = 0
    deadline_misses: int = 0
    mux_holds: int = 0
    stale_answers: int = 0
    zero_flap_steps: int = 0
    stray_states: int = 0
    """State messages of the bag that are not the analysed run's."""
    resets: int = 0
    malformed_messages: int = 0
    """Messages of the analysed topics that did not decode (counted, never used)."""
    lost_messages: int | None = 0
    """Messages the bag lost to damage (None: an unknown number)."""
    missing_samples: int = 0
    """State samples and applied flaps missing inside the run."""
    dt_s: float = 0.0
    airspeeds: list[float] = field(default_factory=list)
    """Airspeeds the simulator published on ``/aeroelastic/airspeed`` during the run (m/s, each change, in
    order), or in bags without that topic the distinct airspeeds its diagnostics reported; empty if neither."""
    latency: RunLatency | None = None
    """The loop's latencies per step from the receive times (:mod:`aeroelastic_control.analysis.latency`)."""
    aerodynamics: str | None = None
    """The simulator's ``plant.aerodynamics`` from its diagnostics (``quasi_steady``, ``wagner``), None in a bag
    that does not record it (written before the key existed)."""

    @property
    def exit_code(self) -> int:
        """Exit code of ``aeroelastic analyze`` for this run (:data:`run_status.EXIT_CODES`)."""
        return exit_code(self.status)

    @property
    def pitch_rmse_deg(self) -> float:
        ok = np.isfinite(self.states[:, 1])
        return pitch_rmse_deg(self.states[ok, 1], self.reference[ok])

    @property
    def control_effort_deg(self) -> float:
        return control_effort_deg(self.flap[np.isfinite(self.flap)])

    @property
    def segments(self) -> list[Segment]:
        if self.steps == 0:
            return []
        segments = segments_of(self.t, self.states[:, 1], self.reference, self.flap, self.active)
        if not self.missing_samples:
            return segments
        out = []
        for s in segments:  # the same stretches, each over its recorded samples
            stop = s.k_end + 1 if s.k_end == self.steps else s.k_end
            pitch, ref, flap = self.states[s.k_start:stop, 1], self.reference[s.k_start:stop], self.flap[s.k_start:s.k_end]
            out.append(Segment(s.controller, s.k_start, s.k_end, s.t_start, s.t_end,
                               pitch_rmse_deg(pitch[np.isfinite(pitch)], ref[np.isfinite(pitch)]),
                               control_effort_deg(flap[np.isfinite(flap)])))
        return out

    def to_json(self) -> dict[str, Any]:
        """Metrics with the keys of ``aeroelastic run --json``, the run's health and the bag's problems."""
        return {
            **self.metrics_json(),
            **{key: getattr(self, key) for key in HEALTH_KEYS},
            "zero_flap_steps": self.zero_flap_steps,
            "stray_states": self.stray_states,
            "rejected_inputs": self.rejected_inputs,
            "resets": self.resets,
            "malformed_messages": self.malformed_messages,
            "lost_messages": self.lost_messages,
            "missing_samples": self.missing_samples,
            "fallbacks": self.fallbacks,
            "fallback_events": [e.to_json() for e in self.fallback_events],
            **(self.latency or RunLatency(np.zeros(0))).to_json(),
            "bag": str(self.path),
            "bag_problems": list(self.problems),
        }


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
        If the bag cannot be read at all.
    DataError
        If it holds no readable state sample.
    """
    bag = source if isinstance(source, Bag) else read_bag(source)
    problems = list(bag.problems)
    msgs = bag.messages
    try:
        run = rebuild.select_states(msgs, problems)
    except DataError as exc:
        raise DataError(f"bag {str(bag.path)!r} {exc}") from None
    grid = rebuild.step_grid(run, problems)
    diags, bad_diags = labels.diagnostics(msgs, run)
    health = labels.health(diags)
    filters = rebuild.sender_filters(msgs, run)  # (applied flaps, commands): the run's simulator's and mux's only
    applied, commands = _flaps(msgs, grid, run, filters, problems)
    n, missing = _run_extent(grid, applied, health, problems)
    foreign = applied.foreign + commands.foreign
    if foreign:
        problems.append(f"{foreign} flap messages from another sender than the run's simulator and mux were ignored")
    logs = rebuild.log_times(grid, n)
    nan4 = np.full(4, math.nan)
    present = [grid.states[k] for k in range(n + 1) if k in grid.states]
    active_problems: list[str] = []  # said after the reference's, as before the reference needed the active
    active = labels.active_controller(msgs, diags, grid, n, logs, commands.values, run, active_problems)
    reference = labels.reference(msgs, diags, grid, n, logs, run, problems, active)
    problems += active_problems
    events = labels.fallback_events(msgs, diags, grid, n, logs, run)
    solve_times, statuses = labels.solve_reports(diags, grid, n)
    latency = run_latency(msgs, grid, run, n, active, *filters, simulator=simulator_latency(health.sim_values))
    status, diverged_at = _status(health, n, missing, bag.lost_messages, problems)
    result = BagRun(
        path=bag.path, t=np.array([grid.time(k) for k in range(n + 1)]),
        states=np.array([grid.states[k].x if k in grid.states else nan4 for k in range(n + 1)]),
        flap=rebuild.finite_or_nan(applied.values, n), command=rebuild.finite_or_nan(commands.values, n),
        reference=reference, active=active, solve_times=solve_times, statuses=statuses,
        rejected_inputs=health.rejected_inputs, fallback_events=events, fallbacks=max(len(events), health.fallbacks),
        wall_s=(present[-1].log - present[0].log) / 1e9, problems=problems, status=status,
        diverged_at_s=diverged_at, sim_misses=health.sim_misses, deadline_misses=health.deadline_misses,
        mux_holds=health.mux_holds, stale_answers=health.stale_answers, zero_flap_steps=health.zero_flap_steps,
        stray_states=run.stray, resets=run.resets,
        malformed_messages=run.malformed + applied.malformed + commands.malformed + bad_diags,
        lost_messages=bag.lost_messages, missing_samples=missing, dt_s=grid.dt_ns / 1e9,
        airspeeds=_airspeeds(msgs, run) or list(health.airspeeds), latency=latency,
        aerodynamics=health.sim_values.get(contract.KEY_AERODYNAMICS) or None)
    result.estimates = rebuild.estimates_by_step(msgs, grid, run, n)  # with a sensor: the run's estimation
    result.estimator_held = rebuild.estimator_held(diags)
    return result


def _airspeeds(msgs: list[Any], run: rebuild.RunStates) -> list[float]:
    """The distinct values of ``/aeroelastic/airspeed`` received during the run, in order (m/s)."""
    out: list[float] = []
    for m in msgs:
        if m.topic == contract.AIRSPEED_TOPIC and m.message is not None and run.belongs(m.log_time_ns):
            decoded = contract.airspeed_from_msg(m.message)
            if decoded.ok and (not out or decoded.value != out[-1]):
                out.append(decoded.value)
    return out


def _flaps(msgs: list[Any], grid: rebuild.Grid, run: rebuild.RunStates, filters: tuple[Callable[[str], bool], ...],
           problems: list[str]) -> tuple[rebuild.Flaps, rebuild.Flaps]:
    """The applied flaps and the mux's forwarded commands by step (the commands stand in for absent flaps), each
    from its sender (``filters``: :func:`~aeroelastic_control.analysis.rebuild.sender_filters`)."""
    accept_applied, accept_command = filters
    applied = rebuild.flaps_by_step(msgs, contract.FLAP_APPLIED_TOPIC, grid, accept_applied, run.belongs)
    commands = rebuild.flaps_by_step(msgs, contract.FLAP_CMD_TOPIC, grid, accept_command, run.belongs,
                                     last_wins=run.resets > 0)
    if not applied.values and commands.values:
        problems.append(f"no {contract.FLAP_APPLIED_TOPIC} in the bag: the commands of {contract.FLAP_CMD_TOPIC} "
                        "are used as the applied flap (saturation and rate limit not accounted for)")
        applied.values = dict(commands.values)
    return applied, commands


def _run_extent(grid: rebuild.Grid, applied: rebuild.Flaps, health: labels.Health,
                problems: list[str]) -> tuple[int, int]:
    """Steps of the run (up to a divergence, down to the last state with a flap before it) and samples missing."""
    stop = None
    if health.diverged_at_s is not None and grid.dt_ns > 0:
        stop = round((health.diverged_at_s * 1e9 - grid.stamp0) / grid.dt_ns)
    n, missing_states, missing_flaps = rebuild.run_length(grid, applied.values, stop)
    if n < grid.last and (stop is None or n < stop - 1):
        problems.append(f"the last {grid.last - n} state samples (from t = {grid.time(n + 1):.6g} s) have no "
                        f"applied flap before them and were ignored (the bag ends early?)")
    missing = len(missing_states) + len(missing_flaps)
    if missing:
        problems.append(rebuild.describe_holes(grid, n, missing_states, missing_flaps))
    return n, missing


def _status(health: labels.Health, n: int, missing: int, lost: int | None,
            problems: list[str]) -> tuple[str, float | None]:
    """``status`` and ``diverged_at_s`` of the run (see "Health" in the module docstring)."""
    if health.phase == contract.PHASE_DIVERGED:
        return DIVERGED, health.diverged_at_s
    if health.phase is None:
        if not missing and lost == 0:
            return UNKNOWN, None  # intact steps, but nothing says the run ended at the last of them
        problems.append("no simulator status in /diagnostics, and the bag is damaged: status failed (data "
                        "incomplete)")
        return FAILED, None
    if health.phase == contract.PHASE_FINISHED:
        if missing or (health.sim_steps is not None and n < health.sim_steps):
            took = f"{health.sim_steps} steps" if health.sim_steps is not None else "the run"
            problems.append(f"the simulator finished {took} but the bag holds {n} steps with {missing} samples "
                            "missing: status failed (data incomplete)")
            return FAILED, None
        return COMPLETED, None
    at = f" at t = {health.t_sim_s:g} s" if math.isfinite(health.t_sim_s) else ""
    if health.phase == contract.PHASE_FAILED:
        problems.append(f"the simulator stopped the run as failed{at}: {health.reason or 'no reason given'}")
    else:
        problems.append(f"the simulator never reported the end of the run (its last phase: "
                        f"{health.phase or 'not given'}{at}): status failed")
    return FAILED, None


# --------------------------------------------------------------------------- plot

def _title(run: BagRun | RunResult, title: str | None) -> str:
    return title or f"pitch RMSE {run.pitch_rmse_deg:.3f} deg, control effort {run.control_effort_deg:.3f} deg"


def plot_data(run: BagRun | RunResult, *, title: str | None = None) -> dict[str, Any]:
    """What :func:`run_figure` draws, as plain data (the arrays in deg, the segments, the fallbacks, the title):
    its digest is the PNG's (:func:`plot_run`)."""
    return {"t": np.asarray(run.t, dtype=float), "pitch_deg": np.degrees(run.states[:, 1]),
            "reference_deg": np.degrees(run.reference), "flap_deg": np.degrees(run.flap),
            "segments": [[s.controller, float(s.t_start), float(s.t_end)] for s in run.segments],
            "fallbacks": [float(e.t) for e in getattr(run, "fallback_events", []) if math.isfinite(e.t)],
            "title": _title(run, title)}


def run_figure(run: BagRun | RunResult, *, title: str | None = None) -> Any:
    """The matplotlib figure of :func:`plot_run`, titled and laid out, not written (nor closed)."""
    t = np.asarray(run.t)
    fig, pitch_ax, flap_ax = plotting.trajectory_figure(figsize=(9, 5.5))
    plotting.plot_pitch(pitch_ax, t, np.degrees(run.states[:, 1]), label="pitch", color="C0")
    plotting.plot_reference(pitch_ax, t, np.degrees(run.reference), label="reference", linewidth=1,
                            drawstyle="steps-post")
    plotting.plot_flap(flap_ax, t, np.degrees(run.flap), color="C3", label="flap applied")
    plotting.shade_segments((pitch_ax, flap_ax), [(s.controller, s.t_start, s.t_end) for s in run.segments])
    plotting.mark_times((pitch_ax, flap_ax), [e.t for e in getattr(run, "fallback_events", []) if math.isfinite(e.t)])
    plotting.finish_trajectory_axes(pitch_ax, flap_ax, legend_fontsize=8)
    fig.suptitle(_title(run, title), fontsize=10)
    fig.tight_layout()
    return fig


def plot_run(run: BagRun | RunResult, path: str | os.PathLike[str], *, title: str | None = None) -> None:
    """PNG of pitch and reference (deg) and applied flap (deg) against time, controller segments shaded.

    Watchdog fallbacks (of a :class:`BagRun`) are dotted red lines. A ``.png`` carries the digest of what it
    draws (:func:`plot_data`, :func:`~aeroelastic_control.analysis.png_digest.stamp_png`), so a committed plot
    shows when it is stale. Errors of writing the file (``OSError``) propagate.
    """
    plotting.save_figure(run_figure(run, title=title), path, dpi=110)
    if os.fspath(path).lower().endswith(".png"):
        stamp_png(os.fspath(path), digest_of(plot_data(run, title=title)))


def compare_metrics(a: Mapping[str, Any], b: Mapping[str, Any], *, tol: float = 1e-9,
                    keys: Sequence[str] = ("pitch_rmse_deg", "control_effort_deg", "peak_pitch_deg",
                                           "suppressed", "steps", "rejected_inputs")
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
