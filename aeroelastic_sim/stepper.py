"""The simulator's stepping as a plain state machine: start-up, lockstep, realtime, holds, resets. No ROS here.

``sim_node`` is a thin adapter around :class:`Stepper`: each ROS callback becomes one event (peers matched, a
flap command decoded with its frame_id, a timer that fired, a service call, a parameter change), given the wall
time, and the node carries out, in order, the actions the event returns:
publish a state, an applied flap, the airspeed or the gust (:class:`PublishState`,
:class:`PublishApplied`, :class:`PublishAirspeed`, :class:`PublishGust`), (re)start or stop one of its timers
(:class:`StartTimer`, :class:`StopTimer`), log a line (:class:`Log`), end the run (:class:`Finish`). Everything
the node reports on /diagnostics comes from :meth:`Stepper.status`.

Phases (:class:`Phase`)::

    waiting --peers matched (or start timeout)--> running (holding instead when 0 is in hold_at_steps, lockstep)
    running --step k-1 taken, k in hold_at_steps (lockstep)--> holding --resume--> running
    holding --hold_timeout_s without resume--> failed
    running --the run's last step--> finished
    running --a state beyond pitch_stop_deg or not finite--> diverged
    any phase but waiting --reset--> running, in a new epoch

Which flap commands count: the simulator applies commands from the flap mux
only: from its writer (the DDS GID the node learns: :mod:`aeroelastic_control.core.trusted_writers`) with
the frame_id ``"<run_id>/flap_mux"`` of this run's id (:attr:`StepperSettings.mux_frame_id`).
Anything else on ``/aeroelastic/flap_cmd`` (a second writer, a replayed bag,
a test tool) is rejected and counted, and never ends the lockstep wait for
the current step (:func:`classify_command`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from enum import Enum
from typing import Any, Union

from aeroelastic_control.core import contract
from aeroelastic_control.core.latency import LatencyHistogram
from aeroelastic_control.core.timebase import TIMING_MODES, StepClock, Throttle
from aeroelastic_sim.simulator import Simulator
from aeroelastic_sim.sensor import Sensor
from aeroelastic_sim.unsteady import plant_aerodynamics


# --------------------------------------------------------------------------- command verdicts
FOREIGN = "foreign"
"""Not from this run's mux: rejected, counted in ``rejected_inputs`` and ``foreign_commands``."""
MALFORMED = "malformed"
"""From the mux but undecodable (wrong names or sizes, non-finite): rejected; for the current step it ends the
wait with the last valid command held."""
CURRENT = "current"
"""A valid answer to the current state."""
LATE = "late"
"""Realtime: a valid answer to an earlier state, the controller's newest word (held from the next tick)."""
STALE = "stale"
"""A valid answer to no current state: ignored (counted in ``stale``)."""


def classify_command(frame_id: str, mux_frame: str, decoded_ok: bool, stamp_ns: int, current_ns: int,
                     realtime: bool) -> str:
    """What a flap command is to the simulator: :data:`FOREIGN`, :data:`MALFORMED`, :data:`CURRENT`,
    :data:`LATE` or :data:`STALE`.

    Parameters
    ----------
    frame_id:
        The command's header frame_id.
    mux_frame:
        The frame_id the mux of this run stamps on what it forwards.
    decoded_ok:
        Whether the message decoded (names, sizes, finite value).
    stamp_ns, current_ns:
        The command's stamp and the current state's, ns.
    realtime:
        Realtime timing (late answers are still taken) rather than lockstep.
    """
    if frame_id != mux_frame:
        return FOREIGN
    if not decoded_ok:
        return MALFORMED
    if stamp_ns == current_ns:
        return CURRENT
    if realtime and stamp_ns < current_ns:
        return LATE
    return STALE


@dataclass
class SimCounters:
    """Counters reported on /diagnostics (cumulative over resets, except ``steps``)."""

    steps: int = 0
    """Steps taken since start or the last reset."""
    total_steps: int = 0
    """Steps taken since start."""
    misses: int = 0
    """Lockstep timeouts (the last valid command was held for the step)."""
    rejected_inputs: int = 0
    """Flap commands rejected (not from this run's mux, wrong names or sizes, non-finite values)."""
    foreign_commands: int = 0
    """Of those, commands not from this run's mux (another writer on the topic)."""
    deadline_misses: int = 0
    """Realtime ticks at which the answer to the current state had not arrived."""
    stale: int = 0
    """Valid commands ignored because their stamp answered no current state."""
    resets: int = 0

    def count(self, verdict: str) -> None:
        """Count a command judged by :func:`classify_command`."""
        if verdict in (FOREIGN, MALFORMED):
            self.rejected_inputs += 1
        if verdict == FOREIGN:
            self.foreign_commands += 1
        elif verdict == STALE:
            self.stale += 1



# --------------------------------------------------------------------------- phases, timers, actions
class Phase(Enum):
    """Where the run is; the value is what /diagnostics says (key ``phase``)."""

    WAITING = contract.PHASE_WAITING
    """Not started: waiting until the peers are matched."""
    RUNNING = contract.PHASE_RUNNING
    HOLDING = contract.PHASE_HOLDING
    """Lockstep: step k-1 taken, state k not published until ``resume``."""
    FINISHED = contract.PHASE_FINISHED
    DIVERGED = contract.PHASE_DIVERGED
    FAILED = contract.PHASE_FAILED
    """A hold outlasted ``hold_timeout_s`` (the runner that should resume it is gone)."""

    @property
    def over(self) -> bool:
        """True for the phases that end a run (finished, diverged, failed)."""
        return self in (Phase.FINISHED, Phase.DIVERGED, Phase.FAILED)


class Timer(Enum):
    """The adapter's wall-clock timers; each one's expiry is one event of :class:`Stepper`."""

    PEER_POLL = "peer_poll"
    """Polls the matched peers (:meth:`Stepper.on_peers`) until the run starts."""
    STEP_TIMEOUT = "step_timeout"
    """Lockstep: no answer within ``lockstep_timeout_s`` of the state (:meth:`Stepper.on_timeout`)."""
    TICK = "tick"
    """Realtime: one step per ``dt`` of wall time (:meth:`Stepper.on_tick`)."""
    HOLD_TIMEOUT = "hold_timeout"
    """A hold without ``resume`` (:meth:`Stepper.on_hold_timeout`)."""
    DIAGNOSTICS = "diagnostics"
    """Periodic /diagnostics (the adapter publishes :meth:`Stepper.status`)."""


@dataclass(frozen=True)
class PublishState:
    """Publish /clock at ``stamp_ns``, then state ``step`` with ``frame_id`` (``"<run_id>/<epoch>"``)."""

    step: int
    stamp_ns: int
    state: tuple[float, float, float, float]
    """SI state [h, alpha, hdot, alphadot]."""
    frame_id: str


@dataclass(frozen=True)
class PublishAirspeed:
    """Publish the airspeed of the steps from the next state on (m/s): before the first state of a run or an
    epoch, before each state whose step is taken at another airspeed than the last one published (an airspeed
    profile), and at once when the ``airspeed`` parameter changes."""

    airspeed: float


@dataclass(frozen=True)
class PublishGust:
    """Publish the vertical gust velocity at the time of state ``step`` (m/s), just before that state (only
    when the simulator has a disturbance)."""

    step: int
    gust: float


@dataclass(frozen=True)
class PublishMeasurement:
    """Publish the sensor's measurement of state ``step`` (plunge m, pitch rad), with its stamp and frame_id,
    just before that state (only when the simulator has a sensor)."""

    step: int
    stamp_ns: int
    measurement: tuple[float, float]
    frame_id: str


@dataclass(frozen=True)
class PublishApplied:
    """Publish the flap held over step ``step`` (stamp of that step), rad."""

    step: int
    stamp_ns: int
    flap: float
    frame_id: str


@dataclass(frozen=True)
class StartTimer:
    """(Re)start ``timer`` from now with ``period_s`` of wall time."""

    timer: Timer
    period_s: float


@dataclass(frozen=True)
class StopTimer:
    timer: Timer


@dataclass(frozen=True)
class Log:
    """One log line; ``level`` is ``info``, ``warning`` or ``error``."""

    level: str
    text: str


@dataclass(frozen=True)
class Finish:
    """The run is over with ``phase``: publish the final diagnostics (and exit, with ``exit_on_finish``)."""

    phase: Phase


Action = Union[PublishState, PublishApplied, PublishAirspeed, PublishGust, PublishMeasurement, StartTimer, StopTimer,
               Log, Finish]


@dataclass(frozen=True)
class Reply:
    """Answer to a service call (reset, resume) and what to do."""

    success: bool
    message: str
    actions: list[Action]


@dataclass(frozen=True)
class Status:
    """What the simulator reports on /diagnostics."""

    level: bytes
    """:data:`contract.OK`, :data:`contract.WARN` or :data:`contract.ERROR`."""
    message: str
    values: dict[str, Any]


@dataclass(frozen=True)
class PeerCounts:
    """Endpoints matched with the simulator's own (or the least it waits for)."""

    state_subscribers: int = 1
    command_publishers: int = 1
    applied_subscribers: int = 0
    clock_subscribers: int = 0
    measurement_subscribers: int = 0

    def covers(self, needed: "PeerCounts") -> bool:
        """True when every count reaches the one in ``needed``."""
        return (self.state_subscribers >= needed.state_subscribers
                and self.command_publishers >= needed.command_publishers
                and self.applied_subscribers >= needed.applied_subscribers
                and self.clock_subscribers >= needed.clock_subscribers
                and self.measurement_subscribers >= needed.measurement_subscribers)


@dataclass(frozen=True)
class StepperSettings:
    """How the simulator steps (the stepping part of ``sim_node``'s configuration)."""

    clock: StepClock
    """Step and stamps (state k is stamped ``k * dt_ns`` exactly)."""
    run_id: str
    """This run's identity: in the frame_id of every state and applied flap, and of the commands applied."""
    timing: str = "lockstep"
    """``lockstep`` or ``realtime``."""
    lockstep_timeout_s: float = 1.0
    """Lockstep: wall time to wait for the answer before holding the last command, s."""
    n_steps: int | None = None
    """Steps to run, None to run forever."""
    hold_at_steps: frozenset[int] = frozenset()
    """Lockstep: steps k before whose state the simulator holds until ``resume``."""
    hold_timeout_s: float = 30.0
    """Wall time a hold may last before the run fails, s."""
    min_peers: PeerCounts = field(default_factory=PeerCounts)
    """Peers to wait for before state 0 is published."""
    start_timeout_s: float = 0.0
    """Wall time to wait for the peers, s; 0 waits forever, otherwise the run starts anyway after it."""
    diagnostics_period_s: float = 1.0
    """Wall-time period of /diagnostics, s."""

    @property
    def lockstep(self) -> bool:
        return self.timing == "lockstep"

    @property
    def mux_frame_id(self) -> str:
        """The frame_id of the commands the simulator applies (this run's mux)."""
        return contract.mux_frame_id(self.run_id)


# --------------------------------------------------------------------------- the state machine
class Stepper:
    """The simulator's stepping (see the module docstring); every event returns the actions to carry out.

    Parameters
    ----------
    settings:
        How to step.
    sim:
        The simulator it steps (owned from now on: nothing else steps or resets it).
    now:
        Wall time at construction, s (any monotonic clock; the start timeout counts from it).
    """

    def __init__(self, settings: StepperSettings, sim: Simulator, now: float, sensor: Sensor | None = None) -> None:
        self.settings = settings
        self.sim = sim
        self.sensor = sensor
        """The encoders (None: no measurement is published); each state published is measured once."""
        self.counters = SimCounters()
        self.phase = Phase.WAITING
        self.epoch = 0
        """Counts resets: states and applied flaps carry ``"<run_id>/<epoch>"``."""
        self.failure = ""
        """Why the run failed (phase failed); empty otherwise."""
        self.command = 0.0
        """The last valid command, rad: what is held on a miss or a rejected answer."""
        self._answered = False  # realtime: the answer to the current state has arrived
        self.latency = LatencyHistogram()
        """Wall time from publishing each state to receiving the mux's valid answer to it, ms (all epochs)."""
        self._published: dict[int, float] = {}  # stamp -> wall time of the recent states not yet answered
        self._published_airspeed: float | None = None  # the last PublishAirspeed's value
        self._created_wall = now
        self._started_wall = now
        self._warnings = Throttle()

    # ------------------------------------------------------------------ start-up
    def on_peers(self, matched: PeerCounts, now: float) -> list[Action]:
        """The peers matched now; starts the run when they are enough or the start timeout has passed."""
        if self.phase is not Phase.WAITING:
            return []
        if matched.covers(self.settings.min_peers):
            return self._start(now)
        timeout = self.settings.start_timeout_s
        if timeout > 0 and now - self._created_wall > timeout:
            return [Log("warning", f"starting without all peers after {timeout} s: {matched.state_subscribers} "
                                   f"state subscriber(s), {matched.command_publishers} command publisher(s) "
                                   f"matched")] + self._start(now)
        return []

    def _start(self, now: float) -> list[Action]:
        self._started_wall = now
        if self.settings.lockstep and 0 in self.settings.hold_at_steps:
            # Hold before state 0 too: a runner that started this node with the others resumes it once
            # they can all answer (not only read states).
            self.phase = Phase.HOLDING
            return [StopTimer(Timer.PEER_POLL), Log("info", "peers matched, holding before state 0"),
                    StartTimer(Timer.HOLD_TIMEOUT, self.settings.hold_timeout_s)]
        self.phase = Phase.RUNNING
        return [StopTimer(Timer.PEER_POLL), self._step_timer(), Log("info", "peers matched, started"),
                *self._publish_state(now)]

    # ------------------------------------------------------------------ stepping
    @property
    def frame_id(self) -> str:
        """frame_id of this run's states and applied flaps now: ``"<run_id>/<epoch>"``."""
        return contract.sim_frame_id(self.settings.run_id, self.epoch)

    @property
    def current_ns(self) -> int:
        """Stamp of the current state, ns."""
        return self.settings.clock.ns(self.sim.step_index)

    def on_command(self, frame_id: str, stamp_ns: int, value: float | None, reason: str,
                   now: float, trusted: bool = True) -> list[Action]:
        """A flap command arrived: its header frame_id and stamp, its value (rad; None if it did not decode,
        with the reason); ``trusted``: from the mux's own writer (its DDS GID), not one copying its frame_id."""
        if self.phase is not Phase.RUNNING:
            return []
        realtime = not self.settings.lockstep
        verdict = classify_command(frame_id, self.settings.mux_frame_id, value is not None, stamp_ns,
                                   self.current_ns, realtime) if trusted else FOREIGN
        self.counters.count(verdict)
        if verdict == FOREIGN:
            # Not this run's mux: never applied, and it does not end the wait for the mux's answer.
            who = "a writer that is not the mux's, " if not trusted else ""
            return self._warn("foreign", now, f"rejected flap command from {who}frame_id {frame_id!r} (only "
                                              f"{self.settings.mux_frame_id!r} is applied); "
                                              f"{self.counters.foreign_commands} so far")
        actions: list[Action] = []
        if verdict == MALFORMED:
            actions += self._warn("rejected", now, f"rejected flap command (stamp {stamp_ns} ns): {reason}; "
                                                   f"holding {self.command!r} rad")
        elif verdict in (CURRENT, LATE):
            # A late answer (realtime) is still the controller's newest word: held from the next tick.
            self.command = float(value)  # type: ignore[arg-type]
            published = self._published.pop(stamp_ns, None)  # the first answer to a state is timed, late or not
            if published is not None:
                self.latency.add((now - published) * 1e3)
        else:
            return []  # stale
        if stamp_ns == self.current_ns:
            if realtime:
                self._answered = True
            else:
                actions += self._advance(self.command, now)
        return actions

    def on_timeout(self, now: float) -> list[Action]:
        """Lockstep: no answer to the current state within ``lockstep_timeout_s``; the last command is held."""
        if self.phase is not Phase.RUNNING:
            return []
        self.counters.misses += 1
        return self._warn("miss", now, f"no answer to the state at t = {self.sim.t:.6g} s within "
                                       f"{self.settings.lockstep_timeout_s} s; holding {self.command!r} rad") \
            + self._advance(self.command, now)

    def on_tick(self, now: float) -> list[Action]:
        """Realtime: one step with the newest valid command; a deadline miss if the current state is unanswered."""
        if self.phase is not Phase.RUNNING:
            return []
        if not self._answered:
            self.counters.deadline_misses += 1
        return self._advance(self.command, now)

    def _advance(self, command: float, now: float) -> list[Action]:
        """Take one step with ``command`` (a valid value, rad): publish its results, then hold, go on or finish."""
        k = self.sim.step_index
        applied = self.sim.step(command)
        self.counters.steps += 1
        self.counters.total_steps += 1
        if self.sim.diverged:
            # Beyond pitch_stop_deg (or not finite) the model means nothing: stop, and publish neither
            # that state nor the flap that led to it (a run keeps the samples before the stop).
            text = (f"diverged: the state at t = {self.sim.t:.6g} s is beyond pitch_stop_deg = "
                    f"{self.sim.pitch_stop_deg:g} deg or not finite: {list(self.sim.state)}")
            return [Log("error", text)] + self._finish(Phase.DIVERGED, now)
        actions: list[Action] = [PublishApplied(k, self.settings.clock.ns(k), applied, self.frame_id)]
        if self.settings.lockstep and self.sim.step_index in self.settings.hold_at_steps:
            # Hold before publishing state k: nobody can answer it yet, so no lockstep timeout either;
            # a hold that lasts hold_timeout_s (the runner is gone) ends the run as failed.
            self.phase = Phase.HOLDING
            return actions + [StopTimer(Timer.STEP_TIMEOUT),
                              StartTimer(Timer.HOLD_TIMEOUT, self.settings.hold_timeout_s)]
        return actions + self._release(now)

    def _release(self, now: float) -> list[Action]:
        """Publish the current state and go on (or finish after the run's last step)."""
        actions: list[Action] = self._publish_state(now)
        n_steps = self.settings.n_steps
        if n_steps is not None and self.sim.step_index >= n_steps:
            actions += self._finish(Phase.FINISHED, now)
        elif self.settings.lockstep:
            actions.append(self._step_timer())  # the timeout counts from the publication of the new state
        return actions

    def _publish_state(self, now: float) -> list[Action]:
        """The current state, after the airspeed of its step when that is new (see :class:`PublishAirspeed`)."""
        self._answered = False
        self._published[self.current_ns] = now
        if len(self._published) > 100:  # states never answered (1 s at 100 Hz) are not timed
            del self._published[min(self._published)]
        state = PublishState(self.sim.step_index, self.current_ns, tuple(self.sim.state), self.frame_id)
        gust = [] if self.sim.disturbance is None else [PublishGust(self.sim.step_index, self.sim.gust)]
        if self.sensor is not None:
            gust.append(PublishMeasurement(self.sim.step_index, self.current_ns, self.sensor.measure(self.sim.state),
                                           self.frame_id))
        return [*self._airspeed_news(), *gust, state]

    def _airspeed_news(self) -> list[Action]:
        airspeed = self.sim.airspeed
        if airspeed == self._published_airspeed:
            return []
        self._published_airspeed = airspeed
        return [PublishAirspeed(airspeed)]

    def _step_timer(self) -> StartTimer:
        """The lockstep timeout or the realtime tick, (re)started."""
        if self.settings.lockstep:
            return StartTimer(Timer.STEP_TIMEOUT, self.settings.lockstep_timeout_s)
        return StartTimer(Timer.TICK, self.settings.clock.dt)

    def _finish(self, phase: Phase, now: float) -> list[Action]:
        self.phase = phase
        wall = now - self._started_wall
        c = self.counters
        rate = c.steps / wall if wall > 0 else math.inf
        summary = (f"{phase.value}: {c.steps} steps ({self.sim.t:.6g} s simulated) in {wall:.3f} s wall "
                   f"({rate:.0f} steps/s); misses {c.misses}, rejected {c.rejected_inputs}, deadline misses "
                   f"{c.deadline_misses}, stale {c.stale}")
        return [StopTimer(Timer.STEP_TIMEOUT), StopTimer(Timer.TICK), StopTimer(Timer.HOLD_TIMEOUT),
                StopTimer(Timer.DIAGNOSTICS), Log("info", summary), Finish(phase)]

    # ------------------------------------------------------------------ holds and resets
    def on_hold_timeout(self, now: float) -> list[Action]:
        """The hold has lasted ``hold_timeout_s`` without ``resume``: the run fails."""
        actions: list[Action] = [StopTimer(Timer.HOLD_TIMEOUT)]
        if self.phase is not Phase.HOLDING:
            return actions
        self.failure = (f"held before step {self.sim.step_index} for {self.settings.hold_timeout_s:g} s without "
                        f"~/resume (the runner is gone?)")
        return actions + [Log("error", f"failed: {self.failure}")] + self._finish(Phase.FAILED, now)

    def resume(self, now: float) -> Reply:
        """Publish the held state (see ``hold_at_steps``); refused when not holding."""
        if self.phase is not Phase.HOLDING:
            return Reply(False, f"not holding ({self.phase.value} at step {self.sim.step_index})", [])
        self.phase = Phase.RUNNING
        message = f"resumed at step {self.sim.step_index}"
        return Reply(True, message, [StopTimer(Timer.HOLD_TIMEOUT)] + self._release(now))

    def reset(self, now: float) -> Reply:
        """Restart from the initial state at t = 0 in a new epoch (the explicit reset event consumers restart on).

        Counters other than ``steps`` keep counting; a run that was over runs again. Before the start
        (phase waiting) the run only moves to the new epoch.
        """
        self.sim.reset()
        if self.sensor is not None:
            self.sensor.reset()
        self.command = 0.0
        self._published.clear()  # the new epoch's stamps start again at 0
        self.counters.steps = 0
        self.counters.resets += 1
        self.epoch += 1
        self.failure = ""
        actions: list[Action] = [StopTimer(Timer.HOLD_TIMEOUT)]
        if self.phase.over or self.phase is Phase.HOLDING:
            self.phase = Phase.RUNNING
            actions.append(StartTimer(Timer.DIAGNOSTICS, self.settings.diagnostics_period_s))
        if self.phase is Phase.RUNNING:
            self._started_wall = now
            self._published_airspeed = None  # consumers restart on the new epoch: tell them again
            actions += [self._step_timer(), *self._publish_state(now)]
        message = f"restarted from the initial state {list(self.sim.state)} at t = 0"
        return Reply(True, message, actions + [Log("info", message)])

    # ------------------------------------------------------------------ runtime parameters
    def set_airspeed(self, airspeed: float) -> list[Action]:
        """A new airspeed (m/s, already validated), effective from the next step and published at once
        (before the run starts: with state 0); it overrides a scenario's airspeed profile from then on."""
        self.sim.set_airspeed(airspeed)
        log = Log("info", f"airspeed = {airspeed} m/s from step {self.sim.step_index}")
        return [log] if self.phase is Phase.WAITING else [*self._airspeed_news(), log]

    def set_lockstep_timeout(self, seconds: float) -> list[Action]:
        """A new lockstep timeout (s, already validated); it counts from now when a state is waiting."""
        if not self.settings.lockstep:
            return []
        self.settings = replace(self.settings, lockstep_timeout_s=seconds)
        return [self._step_timer()] if self.phase is Phase.RUNNING else []

    # ------------------------------------------------------------------ reporting
    def status(self) -> Status:
        """The diagnostics status now: level, message and key-values."""
        c = self.counters
        trouble = c.misses + c.rejected_inputs + c.deadline_misses
        if self.phase in (Phase.DIVERGED, Phase.FAILED):
            level = contract.ERROR
        else:
            level = contract.WARN if trouble else contract.OK
        message = "waiting for peers" if self.phase is Phase.WAITING else self.phase.value
        if self.failure:
            message += f": {self.failure}"
        if trouble:
            message += f" ({c.misses} misses, {c.rejected_inputs} rejected, {c.deadline_misses} deadline misses)"
        return Status(level, message, self.status_values())

    def status_values(self) -> dict[str, Any]:
        """Key-values of the diagnostics status."""
        c = self.counters
        return {contract.KEY_PHASE: self.phase.value, contract.KEY_TIMING: self.settings.timing,
                contract.KEY_T_SIM: self.sim.t, contract.KEY_STEP: self.sim.step_index,
                contract.KEY_STEPS: c.steps, contract.KEY_TOTAL_STEPS: c.total_steps, contract.KEY_MISSES: c.misses,
                contract.KEY_REJECTED: c.rejected_inputs, contract.KEY_FOREIGN_COMMANDS: c.foreign_commands,
                contract.KEY_DEADLINE_MISSES: c.deadline_misses, contract.KEY_STALE: c.stale,
                contract.KEY_RESETS: c.resets,
                contract.KEY_DIVERGED_AT: self.sim.diverged_at_s if self.phase is Phase.DIVERGED else None,
                contract.KEY_RUN_ID: self.settings.run_id, contract.KEY_EPOCH: self.epoch,
                contract.KEY_REASON: self.failure, contract.KEY_AIRSPEED: self.sim.plant.airspeed,
                contract.KEY_AERODYNAMICS: plant_aerodynamics(self.sim.plant),
                contract.KEY_FLAP_APPLIED: self.sim.actuator.applied, **self.latency_values()}

    def latency_values(self) -> dict[str, Any]:
        """The latency keys of the diagnostics status (see :attr:`latency`; percentiles to ``BIN_MS``)."""
        stats = self.latency.stats()
        return {contract.KEY_LATENCY_P50: stats.p50, contract.KEY_LATENCY_P99: stats.p99,
                contract.KEY_LATENCY_MAX: stats.max, contract.KEY_LATENCY_SAMPLES: stats.count,
                contract.KEY_LATENCY_HISTOGRAM: self.latency.text()}

    def _warn(self, kind: str, now: float, text: str) -> list[Action]:
        """A warning, at most once a second per kind (a broken controller must not flood the log)."""
        return [Log("warning", text)] if self._warnings.allows(kind, now) else []
