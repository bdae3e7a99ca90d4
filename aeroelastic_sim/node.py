"""``sim_node``: the plant simulator as a ROS 2 node (a thin adapter around :class:`Simulator`).

Topics (SPEC.md §3, names and QoS from :mod:`aeroelastic_control.interfaces`):

* publishes ``/aeroelastic/state`` (state k, stamp ``k * dt`` exactly, integer
  ns), ``/aeroelastic/flap_applied`` (the flap held over step k, stamp of
  step k), ``/clock`` (simulation time) and ``/diagnostics`` (status
  ``"sim_node: simulator"``, about once a second and once more at the end);
* subscribes ``/aeroelastic/flap_cmd`` (stamp = the state it answers);
* services ``~/reset`` (std_srvs/Trigger): restart from the initial state at
  t = 0 (parameters such as airspeed keep their current values; counters
  other than ``steps`` keep counting), and ``~/resume`` (see holds below).

Start-up
    The node publishes no state until at least ``min_state_subscribers``
    subscribers of ``/aeroelastic/state`` and ``min_command_publishers``
    publishers of ``/aeroelastic/flap_cmd`` are *matched* with its own
    endpoints (DDS matching, not just graph discovery), so state 0 reaches
    them. It then publishes /clock and state 0 (the initial state). A runner
    sets ``min_state_subscribers`` to every state reader it starts (each
    controller, the mux, the recorder, itself). The other half of the
    contract is the peers': a node that answers states must answer only once
    its own command publisher is matched (``get_subscription_count() >= 1``),
    since the topics are volatile and an answer published before that is lost.

Timing ``lockstep``
    After publishing state k the node waits for a flap command stamped
    ``k * dt``; on arrival it steps, publishes flap_applied (stamp k), then
    /clock and state k+1, and waits again. Commands with any other stamp are
    stale and ignored (counted). If no answer arrives within
    ``lockstep_timeout_s`` of wall time, the last valid command is held for
    the step and a miss is counted. Runs are deterministic (the trajectory is
    the in-process :class:`Simulator`'s, bit for bit) and as fast as the
    controllers answer. With ``hold_at_steps`` the node stops after taking
    step k-1 (flap_applied k-1 is out) and publishes state k only when
    ``~/resume`` is called, so a runner can switch controllers or change the
    reference exactly at step k; no timeout runs while holding, and
    ``~/resume`` is refused (success false, with the reason) when not holding.

Timing ``realtime``
    A wall-clock timer at 1/dt takes one step per tick with the newest valid
    command received (stamp <= current state); a tick at which no answer to
    the current state has arrived counts a deadline miss.

Bad commands (wrong joint names or sizes, non-finite values) are rejected,
counted (``rejected_inputs``) and logged, never integrated; in lockstep a
rejected answer to the current state ends the wait and the last valid
command is held, so the run goes on. With ``duration_s > 0`` the node stops
after that many seconds of simulated time (the last state published is step
``duration_s / dt``, so a 10 s run has 1001 states and 1000 applied flaps)
and publishes nothing more; with ``exit_on_finish`` ``main`` then returns 0.
A state that becomes non-finite (a diverging plant) also ends the run
(phase ``diverged``, diagnostics level ERROR).

Parameters are listed in :data:`PARAMETERS` (with units); a ``scenario``
file, when given, supplies the plant, initial state, duration and timing.
Bad parameter values at start-up print one line naming the parameter and
exit with code 2 (no traceback); bad runtime sets are refused with a reason
and change nothing. ``main`` exits cleanly (code 0) on SIGINT and SIGTERM.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, replace
from typing import Any, Mapping, Sequence

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from diagnostic_msgs.msg import DiagnosticArray  # noqa: I001 - grouped with the other message types

from aeroelastic_control import interfaces as ifc
from aeroelastic_control.errors import ConfigError
from aeroelastic_sim.integrator import ActuatorLimits, Simulator, as_state
from aeroelastic_sim.model import AeroelasticPlant, PlantParameters, check_airspeed

RCLError = _rclpy.RCLError
NODE_NAME = ifc.SIM_NODE
TIMING_MODES = ("lockstep", "realtime")


# --------------------------------------------------------------------------- configuration (no ROS)

@dataclass(frozen=True)
class ParameterSpec:
    """One node parameter: default (None = not set) and description (with units)."""

    default: Any
    description: str
    runtime: bool = False
    """True when the parameter may be changed while the node runs."""


PARAMETERS: dict[str, ParameterSpec] = {
    "airspeed": ParameterSpec(12.5, "Free-stream velocity U, m/s (> 0); may be changed at runtime, "
                                    "effective from the next step", runtime=True),
    "nonlinear": ParameterSpec(True, "true: the polynomial pitch spring of SPEC.md §1; false: the linear plant"),
    "initial_state": ParameterSpec(None, "Initial state [h, alpha, hdot, alphadot], SI (m, rad, m/s, rad/s); "
                                         "when not set, initial_pitch_deg is used with the other states 0"),
    "initial_pitch_deg": ParameterSpec(5.0, "Initial pitch, deg, used when initial_state is not set"),
    "dt": ParameterSpec(0.01, "Step, s (> 0, a whole number of ns); the flap is held over each step"),
    "substeps": ParameterSpec(4, "RK4 sub-steps per step (integer >= 1)"),
    "flap_limit_deg": ParameterSpec(15.0, "Flap saturation |beta| <= flap_limit_deg, deg (> 0)"),
    "flap_rate_limit_deg_s": ParameterSpec(0.0, "Flap rate limit, deg/s; <= 0 means no rate limit"),
    "timing": ParameterSpec("lockstep", "'lockstep' (step when the answer to the current state arrives) "
                                        "or 'realtime' (wall-clock timer at 1/dt)"),
    "lockstep_timeout_s": ParameterSpec(1.0, "Lockstep: wall time to wait for the answer before holding the "
                                             "last command and counting a miss, s (> 0); may be changed at "
                                             "runtime", runtime=True),
    "duration_s": ParameterSpec(0.0, "Simulated time to run, s (a multiple of dt); 0 runs forever"),
    "exit_on_finish": ParameterSpec(False, "Exit the process (code 0) when duration_s has been simulated"),
    "min_state_subscribers": ParameterSpec(1, "Start only when this many /aeroelastic/state subscribers "
                                              "are matched (integer >= 0)"),
    "min_applied_subscribers": ParameterSpec(0, "Start only when this many /aeroelastic/flap_applied "
                                                "subscribers are matched (integer >= 0): its publisher matches "
                                                "on its own, and a lost first sample would stall hot-standby "
                                                "controllers and leave a hole in a recording"),
    "min_clock_subscribers": ParameterSpec(0, "Start only when this many /clock subscribers are matched "
                                              "(integer >= 0; a recorder, to get every tick)"),
    "min_command_publishers": ParameterSpec(1, "Start only when this many /aeroelastic/flap_cmd publishers "
                                               "are matched (integer >= 0)"),
    "start_timeout_s": ParameterSpec(0.0, "Wall time to wait for those peers, s; 0 waits forever, otherwise "
                                          "the node starts anyway after it with a warning"),
    "diagnostics_period_s": ParameterSpec(1.0, "Wall-time period of /diagnostics, s (> 0)"),
    "scenario": ParameterSpec("", "Scenario YAML file (aeroelastic run's format); when set, its plant (airspeed, "
                                  "nonlinear, params, dt, flap limits), initial_state, duration and timing "
                                  "replace the parameters of the same purpose"),
    "scenario_overrides": ParameterSpec([""], "dotted.key=value overrides applied to the scenario file "
                                              "(empty strings are ignored)"),
    "hold_at_steps": ParameterSpec([-1], "Lockstep: steps k before whose state the node holds (state k is "
                                         "published only after a ~/resume call), so that a runner can apply "
                                         "timed events exactly at step k; negative entries are ignored"),
}

#: Parameters a scenario file replaces when ``scenario`` is set.
SCENARIO_REPLACES = ("airspeed", "nonlinear", "initial_state", "initial_pitch_deg", "dt", "flap_limit_deg",
                     "flap_rate_limit_deg_s", "duration_s", "timing")


def _number(values: Mapping[str, Any], name: str) -> float:
    v = values[name]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"parameter '{name}' must be a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise ConfigError(f"parameter '{name}' must be finite, got {v!r}")
    return v


def _integer(values: Mapping[str, Any], name: str, minimum: int) -> int:
    v = values[name]
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise ConfigError(f"parameter '{name}' must be an integer >= {minimum}, got {v!r}")
    return int(v)


def _boolean(values: Mapping[str, Any], name: str) -> bool:
    v = values[name]
    if not isinstance(v, bool):
        raise ConfigError(f"parameter '{name}' must be true or false, got {v!r}")
    return v


def _renamed(exc: ConfigError, name: str) -> ConfigError:
    """The core's error message, prefixed with the node parameter it came from."""
    return ConfigError(f"parameter '{name}': {exc}")


def check_timeout(value: Any, name: str = "lockstep_timeout_s") -> float:
    """Validate a wall-clock timeout, s (finite, > 0)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ConfigError(f"parameter '{name}' must be a finite number > 0 s, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class SimNodeConfig:
    """Validated start-up configuration of ``sim_node`` (see :data:`PARAMETERS` for meanings and units)."""

    airspeed: float
    nonlinear: bool
    initial_state: tuple[float, float, float, float]
    clock: ifc.StepClock
    substeps: int
    limits: ActuatorLimits
    timing: str
    lockstep_timeout_s: float
    n_steps: int | None
    """Steps to run (``duration_s / dt``), None to run forever."""
    exit_on_finish: bool
    min_state_subscribers: int
    min_command_publishers: int
    min_applied_subscribers: int
    min_clock_subscribers: int
    start_timeout_s: float
    diagnostics_period_s: float
    plant_params: PlantParameters | None = None
    """Full plant parameters from a scenario file (None: SPEC defaults, linear if not ``nonlinear``)."""
    hold_at_steps: frozenset[int] = frozenset()
    """Lockstep: steps before whose state the node holds until ``~/resume``."""

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> "SimNodeConfig":
        """Validate raw parameter values (defaults filled in for missing names).

        Raises :class:`ConfigError` naming the first bad parameter.
        """
        unknown = sorted(set(values) - set(PARAMETERS))
        if unknown:
            raise ConfigError(f"unknown parameter '{unknown[0]}'")
        v = {name: spec.default for name, spec in PARAMETERS.items()}
        v.update(values)
        plant_params = None
        scenario = v["scenario"]
        if not isinstance(scenario, str):
            raise ConfigError(f"parameter 'scenario' must be a file path, got {scenario!r}")
        if scenario:
            v, plant_params = _from_scenario(v)
        holds = v["hold_at_steps"]
        if isinstance(holds, (str, bytes)) or not isinstance(holds, Sequence) or \
                any(isinstance(k, bool) or not isinstance(k, int) for k in holds):
            raise ConfigError(f"parameter 'hold_at_steps' must be a list of integers, got {holds!r}")

        try:
            airspeed = check_airspeed(v["airspeed"], "parameter 'airspeed'")
        except ConfigError as exc:
            raise ConfigError(str(exc)) from None
        nonlinear = _boolean(v, "nonlinear")
        if v["initial_state"] is None:
            pitch = _number(v, "initial_pitch_deg")
            initial = (0.0, math.radians(pitch), 0.0, 0.0)
        else:
            raw = v["initial_state"]
            if isinstance(raw, (str, bytes)) or not isinstance(raw, Sequence) or \
                    any(isinstance(e, bool) or not isinstance(e, (int, float)) for e in raw):
                raise ConfigError(f"parameter 'initial_state' must be 4 numbers [h, alpha, hdot, alphadot] "
                                  f"(m, rad, m/s, rad/s), got {raw!r}")
            try:
                initial = as_state(raw, "parameter 'initial_state'")
            except ConfigError as exc:
                raise ConfigError(str(exc)) from None
        clock = ifc.StepClock(ifc.seconds_to_ns(_number(v, "dt"), "parameter 'dt'"))
        substeps = _integer(v, "substeps", 1)
        limit = _number(v, "flap_limit_deg")
        if limit <= 0.0:
            raise ConfigError(f"parameter 'flap_limit_deg' must be > 0 deg, got {limit!r}")
        rate = _number(v, "flap_rate_limit_deg_s")
        limits = ActuatorLimits.from_degrees(limit, rate if rate > 0.0 else None)
        timing = v["timing"]
        if timing not in TIMING_MODES:
            raise ConfigError(f"parameter 'timing' must be one of {list(TIMING_MODES)}, got {timing!r}")
        timeout = check_timeout(v["lockstep_timeout_s"])
        duration = _number(v, "duration_s")
        if duration < 0.0:
            raise ConfigError(f"parameter 'duration_s' must be >= 0 s (0 = forever), got {duration!r}")
        n_steps = clock.steps_in(duration, "parameter 'duration_s'") or None
        start_timeout = _number(v, "start_timeout_s")
        if start_timeout < 0.0:
            raise ConfigError(f"parameter 'start_timeout_s' must be >= 0 s (0 = wait forever), got {start_timeout!r}")
        period = check_timeout(v["diagnostics_period_s"], "diagnostics_period_s")
        return cls(airspeed=airspeed, nonlinear=nonlinear, initial_state=initial, clock=clock,
                   substeps=substeps, limits=limits, timing=timing, lockstep_timeout_s=timeout,
                   n_steps=n_steps, exit_on_finish=_boolean(v, "exit_on_finish"),
                   min_state_subscribers=_integer(v, "min_state_subscribers", 0),
                   min_command_publishers=_integer(v, "min_command_publishers", 0),
                   min_applied_subscribers=_integer(v, "min_applied_subscribers", 0),
                   min_clock_subscribers=_integer(v, "min_clock_subscribers", 0),
                   start_timeout_s=start_timeout, diagnostics_period_s=period, plant_params=plant_params,
                   hold_at_steps=frozenset(int(k) for k in holds if k >= 0))

    def make_simulator(self) -> Simulator:
        """The in-process simulator this node wraps (same plant, step, limits, initial state)."""
        params = self.plant_params or PlantParameters()
        if not self.nonlinear:
            params = params.linear()
        return Simulator(AeroelasticPlant(self.airspeed, params), dt=self.clock.dt, substeps=self.substeps,
                         limits=self.limits, initial_state=self.initial_state)


def _from_scenario(values: dict[str, Any]) -> tuple[dict[str, Any], PlantParameters]:
    """Parameter values with those of :data:`SCENARIO_REPLACES` taken from the scenario file."""
    # Imported here: the scenario module is only needed when a scenario is given.
    from aeroelastic_control.scenario import load_scenario

    overrides = values["scenario_overrides"]
    if isinstance(overrides, str) or not isinstance(overrides, Sequence) or \
            any(not isinstance(o, str) for o in overrides):
        raise ConfigError(f"parameter 'scenario_overrides' must be a list of strings, got {overrides!r}")
    try:
        sc = load_scenario(values["scenario"], [o for o in overrides if o])
    except ConfigError as exc:
        raise ConfigError(f"parameter 'scenario' ({values['scenario']}): {exc}") from None
    except OSError as exc:
        raise ConfigError(f"parameter 'scenario': cannot read {values['scenario']!r}: {exc}") from None
    out = dict(values)
    out.update(airspeed=sc.plant.airspeed, nonlinear=sc.plant.nonlinear, initial_state=list(sc.initial_state),
               dt=sc.plant.dt, flap_limit_deg=sc.plant.flap_limit_deg,
               flap_rate_limit_deg_s=sc.plant.flap_rate_limit_deg_s or 0.0,
               # The scenario's own step count (round(duration / dt)), so both runners agree.
               duration_s=sc.steps * sc.plant.dt, timing=sc.timing)
    return out, sc.plant.params


def validate_runtime_change(name: str, value: Any) -> str | None:
    """Reason why setting parameter ``name`` to ``value`` at runtime is refused, or None if allowed."""
    if name == "use_sim_time":
        if value is True:
            return "use_sim_time must stay false: sim_node is the source of /clock and runs on wall time"
        return None
    spec = PARAMETERS.get(name)
    if spec is None:
        return None  # not ours (e.g. qos overrides); rclpy applies its own rules
    if not spec.runtime:
        return f"parameter '{name}' cannot be changed at runtime; restart sim_node to change it"
    try:
        if name == "airspeed":
            check_airspeed(value, "parameter 'airspeed'")
        elif name == "lockstep_timeout_s":
            check_timeout(value)
    except ConfigError as exc:
        return str(exc)
    return None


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
    """Flap commands rejected (wrong names or sizes, non-finite values)."""
    deadline_misses: int = 0
    """Realtime ticks at which the answer to the current state had not arrived."""
    stale: int = 0
    """Valid commands ignored because their stamp answered no current state."""
    resets: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


# --------------------------------------------------------------------------- the node

class SimNode(Node):
    """The simulator node; see the module docstring for the contract."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        values = {}
        for name, spec in PARAMETERS.items():
            # Dynamic typing so that "-p airspeed:=12" (an integer) is accepted and
            # every type error is reported by our validation, naming the parameter.
            descriptor = ParameterDescriptor(description=spec.description, dynamic_typing=True,
                                             read_only=not spec.runtime)
            values[name] = self.declare_parameter(name, spec.default, descriptor).value
        if self.get_parameter("use_sim_time").value:
            raise ConfigError("parameter 'use_sim_time' must be false: sim_node is the source of /clock")
        self.config = SimNodeConfig.from_parameters(values)
        self.step_clock = self.config.clock
        self.sim = self.config.make_simulator()
        self.counters = SimCounters()
        self.phase = "waiting"  # waiting -> running (<-> holding) -> finished | diverged; reset: -> running
        self.done = Future()
        """Completed when the run is finished and ``exit_on_finish`` is set."""
        self._command = 0.0  # last valid command, rad (what is held on a miss or rejection)
        self._answered = False  # realtime: the answer to the current state has arrived
        self._started_wall = 0.0
        self._last_warn: dict[str, float] = {}

        self._state_pub = self.create_publisher(JointState, ifc.STATE_TOPIC, ifc.STATE_QOS)
        self._applied_pub = self.create_publisher(JointState, ifc.FLAP_APPLIED_TOPIC, ifc.STATE_QOS)
        self._clock_pub = self.create_publisher(Clock, ifc.CLOCK_TOPIC, ifc.CLOCK_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, ifc.DIAGNOSTICS_TOPIC, ifc.DIAGNOSTICS_QOS)
        self._cmd_sub = self.create_subscription(JointState, ifc.FLAP_CMD_TOPIC, self._on_command, ifc.COMMAND_QOS)
        self._reset_srv = self.create_service(Trigger, "~/reset", self._on_reset)
        self._resume_srv = self.create_service(Trigger, "~/resume", self._on_resume)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self._step_timer = None  # lockstep timeout, or the realtime tick
        self._wait_started = time.monotonic()
        # Matching is polled: rclpy has no matched-event callback on every RMW, and 10 ms is short
        # against the ~0.5 s a peer process needs to start.
        self._wait_timer = self.create_timer(0.01, self._poll_peers)
        self._diag_timer = self.create_timer(self.config.diagnostics_period_s, self._publish_diagnostics)
        c = self.config
        self.get_logger().info(
            f"{c.timing}, dt = {c.clock.dt} s, U = {c.airspeed} m/s, {'nonlinear' if c.nonlinear else 'linear'}, "
            f"x0 = {list(c.initial_state)}, flap limit {math.degrees(c.limits.flap_limit):g} deg, rate limit "
            f"{'none' if c.limits.flap_rate_limit is None else f'{math.degrees(c.limits.flap_rate_limit):g} deg/s'}"
            f", duration {'forever' if c.n_steps is None else f'{c.n_steps} steps'}; waiting for "
            f"{c.min_state_subscribers} state subscriber(s) and {c.min_command_publishers} command publisher(s)")
        if values["scenario"]:
            self.get_logger().info(f"plant, initial state, duration and timing from {values['scenario']} (ignoring "
                                   f"the node parameters {', '.join(SCENARIO_REPLACES)})")
        if c.hold_at_steps and c.timing != "lockstep":
            self.get_logger().warning("hold_at_steps is ignored in realtime timing")

    # ------------------------------------------------------------------ start-up

    def _poll_peers(self) -> None:
        subs = self._state_pub.get_subscription_count()
        pubs = self._cmd_sub.get_publisher_count()
        c = self.config
        applied_subs = self._applied_pub.get_subscription_count()
        clock_subs = self._clock_pub.get_subscription_count()
        if subs >= c.min_state_subscribers and pubs >= c.min_command_publishers and \
                applied_subs >= c.min_applied_subscribers and clock_subs >= c.min_clock_subscribers:
            self._start()
        elif c.start_timeout_s > 0 and time.monotonic() - self._wait_started > c.start_timeout_s:
            self.get_logger().warning(f"starting without all peers after {c.start_timeout_s} s: {subs} state "
                                      f"subscriber(s), {pubs} command publisher(s) matched")
            self._start()

    def _start(self) -> None:
        self._wait_timer.cancel()
        self.destroy_timer(self._wait_timer)
        self.phase = "running"
        self._started_wall = time.monotonic()
        if self.config.timing == "lockstep":
            self._step_timer = self.create_timer(self.config.lockstep_timeout_s, self._on_timeout)
        else:
            self._step_timer = self.create_timer(self.step_clock.dt, self._on_tick)
        self.get_logger().info("peers matched, started")
        self._publish_state()

    # ------------------------------------------------------------------ stepping

    def _publish_state(self) -> None:
        """Publish /clock and the current state (clock first: sim-time users see the time before the sample)."""
        ns = self.step_clock.ns(self.sim.step_index)
        self._clock_pub.publish(ifc.clock_msg(ns))
        self._state_pub.publish(ifc.state_to_msg(self.sim.state, ns))
        self._answered = False

    def _advance(self, command: float) -> None:
        """Take one step with ``command`` (a valid rad value) and publish its results."""
        k = self.sim.step_index
        applied = self.sim.step(command)
        self.counters.steps += 1
        self.counters.total_steps += 1
        self._applied_pub.publish(ifc.flap_to_msg(applied, self.step_clock.ns(k)))
        if not all(math.isfinite(v) for v in self.sim.state):
            # A diverged plant (e.g. the linear plant above flutter for a long run) cannot be
            # integrated further; stop rather than publish non-finite states nobody can use.
            self.get_logger().error(f"state became non-finite at t = {self.sim.t:.6g} s: {list(self.sim.state)}")
            self._finish("diverged")
            return
        if self.config.timing == "lockstep" and self.sim.step_index in self.config.hold_at_steps:
            # Hold before publishing state k: nobody can answer it yet, so no timeout either.
            self.phase = "holding"
            self._step_timer.cancel()
            return
        self._release()

    def _release(self) -> None:
        """Publish the current state and continue (or finish)."""
        self._publish_state()
        if self.config.n_steps is not None and self.sim.step_index >= self.config.n_steps:
            self._finish()
        elif self.config.timing == "lockstep":
            self._step_timer.reset()  # the timeout counts from the publication of the new state

    def _on_command(self, msg: JointState) -> None:
        if self.phase != "running":
            return
        decoded = ifc.flap_from_msg(msg)
        current = self.step_clock.ns(self.sim.step_index)
        if not decoded.ok:
            self.counters.rejected_inputs += 1
            self._warn("rejected", f"rejected flap command (stamp {decoded.stamp_ns} ns): {decoded.reason}; "
                                   f"holding {self._command!r} rad")
            if decoded.stamp_ns == current:
                if self.config.timing == "lockstep":
                    self._advance(self._command)
                else:
                    self._answered = True
            return
        if decoded.stamp_ns == current:
            self._command = decoded.value
            if self.config.timing == "lockstep":
                self._advance(decoded.value)
            else:
                self._answered = True
        elif self.config.timing == "realtime" and decoded.stamp_ns < current:
            # A late answer is still the controller's newest word: hold it from the next tick.
            self._command = decoded.value
        else:
            self.counters.stale += 1

    def _on_timeout(self) -> None:
        if self.phase != "running":
            return
        self.counters.misses += 1
        self._warn("miss", f"no answer to the state at t = {self.sim.t:.6g} s within "
                           f"{self.config.lockstep_timeout_s} s; holding {self._command!r} rad")
        self._advance(self._command)

    def _on_tick(self) -> None:
        if self.phase != "running":
            return
        if not self._answered:
            self.counters.deadline_misses += 1
        self._advance(self._command)

    def _finish(self, phase: str = "finished") -> None:
        self.phase = phase
        if self._step_timer is not None:
            self._step_timer.cancel()
        self._diag_timer.cancel()
        wall = time.monotonic() - self._started_wall
        c = self.counters
        self.get_logger().info(
            f"{phase}: {c.steps} steps ({self.sim.t:.6g} s simulated) in {wall:.3f} s wall "
            f"({c.steps / wall if wall > 0 else math.inf:.0f} steps/s); misses {c.misses}, "
            f"rejected {c.rejected_inputs}, deadline misses {c.deadline_misses}, stale {c.stale}")
        self._publish_diagnostics()
        if self.config.exit_on_finish:
            # Reliable delivery of the last samples before the process goes away.
            for pub in (self._state_pub, self._applied_pub, self._clock_pub, self._diag_pub):
                pub.wait_for_all_acked(Duration(seconds=1.0))
            self.done.set_result(True)

    # ------------------------------------------------------------------ services, parameters, diagnostics

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.sim.reset()
        self._command = 0.0
        self.counters.steps = 0
        self.counters.resets += 1
        if self.phase in ("finished", "diverged", "holding"):
            self.phase = "running"
            self._diag_timer.reset()
        if self.phase == "running":
            self._step_timer.reset()
            self._started_wall = time.monotonic()
            self._publish_state()
        response.success = True
        response.message = f"restarted from the initial state {list(self.sim.state)} at t = 0"
        self.get_logger().info(response.message)
        return response

    def _on_resume(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """Publish the held state (see ``hold_at_steps``); refused when not holding."""
        if self.phase != "holding":
            response.success = False
            response.message = f"not holding ({self.phase} at step {self.sim.step_index})"
            return response
        self.phase = "running"
        response.success = True
        response.message = f"resumed at step {self.sim.step_index}"
        self._release()
        return response

    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            reason = validate_runtime_change(p.name, p.value)
            if reason is not None:
                self.get_logger().warning(f"refused: {reason}")
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: list[Parameter]) -> None:
        for p in params:
            if p.name == "airspeed":
                self.sim.set_airspeed(float(p.value))
                self.get_logger().info(f"airspeed = {float(p.value)} m/s from step {self.sim.step_index}")
            elif p.name == "lockstep_timeout_s" and self.config.timing == "lockstep":
                self.config = replace(self.config, lockstep_timeout_s=float(p.value))
                if self._step_timer is not None:
                    self._step_timer.timer_period_ns = int(float(p.value) * ifc.NS_PER_S)
                    if self.phase == "running":
                        self._step_timer.reset()

    def status_values(self) -> dict[str, Any]:
        """Key-values of the diagnostics status."""
        values: dict[str, Any] = {"phase": self.phase, "timing": self.config.timing,
                                  "t_sim_s": self.sim.t, "step": self.sim.step_index}
        values.update(self.counters.as_dict())
        values["airspeed_m_s"] = self.sim.plant.airspeed
        values["flap_applied_rad"] = self.sim.actuator.applied
        return values

    def _publish_diagnostics(self) -> None:
        c = self.counters
        trouble = c.misses + c.rejected_inputs + c.deadline_misses
        level = ifc.ERROR if self.phase == "diverged" else ifc.WARN if trouble else ifc.OK
        message = {"waiting": "waiting for peers"}.get(self.phase, self.phase)
        if trouble:
            message += f" ({c.misses} misses, {c.rejected_inputs} rejected, {c.deadline_misses} deadline misses)"
        status = ifc.diagnostic_status(ifc.sim_status_name(self.get_name()), message, self.status_values(),
                                       level=level, hardware_id="aeroelastic_sim")
        self._diag_pub.publish(ifc.diagnostic_array([status], self.get_clock().now().nanoseconds))

    def _warn(self, key: str, text: str) -> None:
        """Log a warning at most once a second per kind (a broken controller must not flood the log)."""
        now = time.monotonic()
        if now - self._last_warn.get(key, -math.inf) >= 1.0:
            self._last_warn[key] = now
            self.get_logger().warning(text)


# --------------------------------------------------------------------------- entry point

def main(args: Sequence[str] | None = None) -> int:
    """Run ``sim_node``; returns the exit code (0, or 2 for a bad parameter or argument)."""
    argv = list(sys.argv if args is None else args)
    try:
        with rclpy.init(args=argv):
            try:
                node = SimNode()
            except ConfigError as exc:
                print(f"{NODE_NAME}: error: {exc}", file=sys.stderr)
                return 2
            try:
                rclpy.spin_until_future_complete(node, node.done)
            finally:
                node.destroy_node()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass  # Ctrl-C or SIGTERM: rclpy's signal handler shut the context down
    except RCLError as exc:
        # rcl refuses malformed arguments (e.g. "-p initial_state:=[0, 0.1]" mixes int and
        # double) before any node exists: a user error, reported like ours.
        if "pars" not in str(exc):
            raise
        print(f"{NODE_NAME}: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
