"""Configuration of ``sim_node``: its parameters, their validation, and the simulator they describe.

No node here: :class:`SimNodeConfig` turns raw parameter values (from the
command line, a parameter file or a scenario file) into a validated
configuration, naming the first bad parameter in a :class:`ConfigError`;
:func:`validate_runtime_change` is the rule for changes while the node runs.
"""

from __future__ import annotations

import math
import re
import uuid
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

from aeroelastic_control.core.actuator import ActuatorDynamics, ActuatorLimits
from aeroelastic_control.core import contract
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.run_status import DEFAULT_PITCH_STOP_DEG
from aeroelastic_control.core.timebase import TIMING_MODES, StepClock, seconds_to_ns
from aeroelastic_control.core.trusted_writers import expected_writers
from aeroelastic_control.core.plant_defaults import PLANT_DEFAULTS
from aeroelastic_control.core.validation import ParameterSpec, boolean, node_names, positive, with_defaults
from aeroelastic_control.simulation.scenario import load_scenario
from aeroelastic_sim.gust import GustSignal
from aeroelastic_sim.simulator import AirspeedProfile, Simulator, as_state
from aeroelastic_sim.model import PlantParameters, check_airspeed
from aeroelastic_sim.sensor import Sensor, SensorSettings
from aeroelastic_sim.stepper import PeerCounts, StepperSettings
from aeroelastic_sim.unsteady import AERODYNAMICS, Aerodynamics, WagnerCoefficients

_RUN_ID = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


def new_run_id() -> str:
    """A fresh run id: 12 hex digits."""
    return uuid.uuid4().hex[:12]


PARAMETERS: dict[str, ParameterSpec] = {
    "airspeed": ParameterSpec(PLANT_DEFAULTS["airspeed"], "Free-stream velocity U, m/s (> 0); may be changed at "
                              "runtime, effective from the next step (it then overrides a scenario's airspeed "
                              "profile for the rest of the run, resets included)", runtime=True),
    "nonlinear": ParameterSpec(PLANT_DEFAULTS["nonlinear"],
                               "true: the polynomial pitch spring of docs/plant.md; false: the linear plant"),
    "aerodynamics": ParameterSpec("quasi_steady", "'quasi_steady' (the thesis's plant) or 'wagner' (Wagner-Jones "
                                                  "lift lags, apparent mass, Kussner gust lags; docs/plant.md; "
                                                  "the lag states are not published)"),
    "initial_state": ParameterSpec(None, "Initial state [h, alpha, hdot, alphadot], SI (m, rad, m/s, rad/s); "
                                         "when not set, initial_pitch_deg is used with the other states 0"),
    "initial_pitch_deg": ParameterSpec(5.0, "Initial pitch, deg, used when initial_state is not set"),
    "dt": ParameterSpec(PLANT_DEFAULTS["dt"], "Step, s (> 0, a whole number of ns); the flap is held over each "
                                              "step"),
    "substeps": ParameterSpec(4, "RK4 sub-steps per step (integer >= 1)"),
    "flap_limit_deg": ParameterSpec(PLANT_DEFAULTS["flap_limit_deg"],
                                    "Flap saturation |beta| <= flap_limit_deg, deg (> 0)"),
    "flap_rate_limit_deg_s": ParameterSpec(PLANT_DEFAULTS["flap_rate_limit_deg_s"],
                                           "Flap rate limit, deg/s; <= 0 means no rate limit"),
    "flap_lag_s": ParameterSpec(0.0, "Servo first-order lag time constant, s (>= 0; 0 = none); "
                                     "/aeroelastic/flap_applied then carries the flap's average over the step"),
    "flap_delay_steps": ParameterSpec(0, "Transport delay of the flap command, whole steps (integer >= 0)"),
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
    "min_measurement_subscribers": ParameterSpec(0, "Start only when this many /aeroelastic/measurement "
                                                    "subscribers are matched (integer >= 0; the state "
                                                    "estimator, when the scenario has a sensor)"),
    "min_clock_subscribers": ParameterSpec(0, "Start only when this many /clock subscribers are matched "
                                              "(integer >= 0; a recorder, to get every tick)"),
    "min_command_publishers": ParameterSpec(1, "Start only when this many /aeroelastic/flap_cmd publishers "
                                               "are matched (integer >= 0)"),
    "peer_nodes": ParameterSpec([""], "Node names whose endpoints count toward the min_* peers (empty "
                                      "strings are ignored; none: every matched endpoint counts), so that "
                                      "another node joining does not start the run before a peer is matched"),
    "trusted_writers": ParameterSpec([""], "'<topic>=<node>' entries: the node whose writer of the topic is "
                                           "taken (default: /aeroelastic/flap_cmd=flap_mux; '=*': any "
                                           "writer); every other writer's commands are rejected"),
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
    "hold_timeout_s": ParameterSpec(30.0, "Lockstep: wall time a hold may last, s (> 0); when no ~/resume "
                                          "comes within it (the runner is gone) the run ends with phase "
                                          "'failed'"),
    "pitch_stop_deg": ParameterSpec(DEFAULT_PITCH_STOP_DEG, "|pitch| beyond which the run stops as diverged, "
                                                            "deg (finite, > 0); a non-finite state stops it too"),
    "run_id": ParameterSpec("", "Identity of this run in the frame_id of every state and applied flap "
                                "('<run_id>/<epoch>'); empty: a new random one (12 hex digits). Commands are "
                                "applied only with the frame_id '<run_id>/flap_mux'"),
}

COMMAND_WRITERS = {contract.FLAP_CMD_TOPIC: contract.MUX_NODE}
"""The simulator's checked input: commands from the mux's writer only (parameter ``trusted_writers``)."""

#: Parameters a scenario file replaces when ``scenario`` is set.
SCENARIO_REPLACES = ("airspeed", "nonlinear", "aerodynamics", "initial_state", "initial_pitch_deg", "dt",
                     "flap_limit_deg", "flap_rate_limit_deg_s", "pitch_stop_deg", "duration_s", "timing", "flap_lag_s",
                     "flap_delay_steps")


def _number(values: Mapping[str, Any], name: str) -> float:
    value = values[name]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"parameter '{name}' must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f"parameter '{name}' must be finite, got {value!r}")
    return value


def _integer(values: Mapping[str, Any], name: str, minimum: int) -> int:
    value = values[name]
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(f"parameter '{name}' must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _boolean(values: Mapping[str, Any], name: str) -> bool:
    return boolean(values[name], f"parameter '{name}'")


def _renamed(exc: ConfigError, name: str) -> ConfigError:
    """The core's error message, prefixed with the node parameter it came from."""
    return ConfigError(f"parameter '{name}': {exc}")


def check_timeout(value: Any, name: str = "lockstep_timeout_s") -> float:
    """Validate a wall-clock timeout, s (finite, > 0)."""
    return positive(value, f"parameter '{name}'", "s")


@dataclass(frozen=True)
class SimNodeConfig:
    """Validated start-up configuration of ``sim_node`` (see :data:`PARAMETERS` for meanings and units)."""

    airspeed: float
    nonlinear: bool
    initial_state: tuple[float, float, float, float]
    clock: StepClock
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
    peer_nodes: tuple[str, ...] = ()
    """Nodes whose endpoints count toward the ``min_*`` peers (empty: every matched endpoint)."""
    command_writers: Mapping[str, str] = field(default_factory=lambda: dict(COMMAND_WRITERS))
    """Topic -> the node whose writer of it is taken (:mod:`aeroelastic_control.core.trusted_writers`)."""
    plant_params: PlantParameters | None = None
    """Full plant parameters from a scenario file (None: SPEC defaults, linear if not ``nonlinear``)."""
    hold_at_steps: frozenset[int] = frozenset()
    """Lockstep: steps before whose state the node holds until ``~/resume``."""
    hold_timeout_s: float = 30.0
    """Lockstep: wall time a hold may last before the run fails, s."""
    pitch_stop_deg: float = DEFAULT_PITCH_STOP_DEG
    """|pitch| beyond which the run stops as diverged, deg."""
    run_id: str = ""
    """This run's identity in frame_ids (never empty once validated)."""
    dynamics: ActuatorDynamics = ActuatorDynamics()
    """The servo's lag and transport delay (parameters ``flap_lag_s``, ``flap_delay_steps``)."""
    airspeed_profile: AirspeedProfile | None = None
    """The scenario's airspeed profile (None: ``airspeed`` throughout)."""
    disturbance: GustSignal | None = None
    """The scenario's vertical gust (``disturbance``, :mod:`aeroelastic_sim.gust`; None: still air)."""
    sensor: SensorSettings | None = None
    """The scenario's encoders (``sensor``; None: no /aeroelastic/measurement)."""
    min_measurement_subscribers: int = 0
    aerodynamics: Aerodynamics = Aerodynamics()
    """The aerodynamics the simulator integrates (parameter ``aerodynamics``; a scenario's Wagner coefficients)."""

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> "SimNodeConfig":
        """Validate raw parameter values (defaults filled in for missing names).

        Raises :class:`ConfigError` naming the first bad parameter.
        """
        merged = with_defaults(values, PARAMETERS)
        plant_params, profile = None, None
        scenario = merged["scenario"]
        if not isinstance(scenario, str):
            raise ConfigError(f"parameter 'scenario' must be a file path, got {scenario!r}")
        if scenario:
            merged, plant_params, profile = _from_scenario(merged)
        holds = merged["hold_at_steps"]
        if isinstance(holds, (str, bytes)) or not isinstance(holds, Sequence) or \
                any(isinstance(k, bool) or not isinstance(k, int) for k in holds):
            raise ConfigError(f"parameter 'hold_at_steps' must be a list of integers, got {holds!r}")
        peers = node_names(merged["peer_nodes"], "peer_nodes")
        writers = expected_writers(COMMAND_WRITERS, merged["trusted_writers"])
        plant = _plant_values(merged)
        clock = plant.pop("clock")
        timing = merged["timing"]
        if timing not in TIMING_MODES:
            raise ConfigError(f"parameter 'timing' must be one of {list(TIMING_MODES)}, got {timing!r}")
        duration = _number(merged, "duration_s")
        if duration < 0.0:
            raise ConfigError(f"parameter 'duration_s' must be >= 0 s (0 = forever), got {duration!r}")
        n_steps = clock.steps_in(duration, "parameter 'duration_s'") or None
        start_timeout = _number(merged, "start_timeout_s")
        if start_timeout < 0.0:
            raise ConfigError(f"parameter 'start_timeout_s' must be >= 0 s (0 = wait forever), got {start_timeout!r}")
        run_id = merged["run_id"]
        if not isinstance(run_id, str) or (run_id and not _RUN_ID.match(run_id)):
            raise ConfigError(f"parameter 'run_id' must be 1-64 letters, digits, '_' or '-' (or empty for a "
                              f"random one), got {run_id!r}")
        return cls(**plant, clock=clock, timing=timing,
                   lockstep_timeout_s=check_timeout(merged["lockstep_timeout_s"]),
                   n_steps=n_steps, exit_on_finish=_boolean(merged, "exit_on_finish"),
                   min_state_subscribers=_integer(merged, "min_state_subscribers", 0),
                   min_command_publishers=_integer(merged, "min_command_publishers", 0),
                   min_applied_subscribers=_integer(merged, "min_applied_subscribers", 0),
                   min_clock_subscribers=_integer(merged, "min_clock_subscribers", 0),
                   start_timeout_s=start_timeout, peer_nodes=peers, command_writers=writers,
                   diagnostics_period_s=check_timeout(merged["diagnostics_period_s"], "diagnostics_period_s"),
                   plant_params=plant_params, hold_at_steps=frozenset(int(k) for k in holds if k >= 0),
                   hold_timeout_s=check_timeout(merged["hold_timeout_s"], "hold_timeout_s"),
                   run_id=run_id or new_run_id(), airspeed_profile=profile,
                   disturbance=merged.get("disturbance"), sensor=merged.get("sensor"),
                   min_measurement_subscribers=_integer(merged, "min_measurement_subscribers", 0),
                   aerodynamics=_aerodynamics(merged))

    def stepper_settings(self) -> StepperSettings:
        """How the node steps (:class:`~aeroelastic_sim.stepper.Stepper`)."""
        peers = PeerCounts(state_subscribers=self.min_state_subscribers,
                           command_publishers=self.min_command_publishers,
                           applied_subscribers=self.min_applied_subscribers,
                           clock_subscribers=self.min_clock_subscribers,
                           measurement_subscribers=self.min_measurement_subscribers)
        return StepperSettings(clock=self.clock, run_id=self.run_id, timing=self.timing,
                               lockstep_timeout_s=self.lockstep_timeout_s, n_steps=self.n_steps,
                               hold_at_steps=self.hold_at_steps, hold_timeout_s=self.hold_timeout_s,
                               min_peers=peers, start_timeout_s=self.start_timeout_s,
                               diagnostics_period_s=self.diagnostics_period_s)

    def make_sensor(self) -> Sensor | None:
        """The scenario's encoders, freshly seeded (None without a sensor section)."""
        return None if self.sensor is None else Sensor(self.sensor)

    def make_simulator(self) -> Simulator:
        """The in-process simulator this node wraps (same plant, step, limits, initial state)."""
        params = self.plant_params or PlantParameters()
        if not self.nonlinear:
            params = params.linear()
        return Simulator(self.aerodynamics.plant(self.airspeed, params), dt=self.clock.dt, substeps=self.substeps,
                         dynamics=self.dynamics,
                         limits=self.limits, initial_state=self.initial_state, pitch_stop_deg=self.pitch_stop_deg,
                         airspeed_profile=self.airspeed_profile, disturbance=self.disturbance)


def _aerodynamics(values: Mapping[str, Any]) -> Aerodynamics:
    """Parameter ``aerodynamics`` with the scenario's Wagner coefficients (``wagner``, not a parameter)."""
    model = values["aerodynamics"]
    if model not in AERODYNAMICS:
        raise ConfigError(f"parameter 'aerodynamics' must be one of {list(AERODYNAMICS)}, got {model!r}")
    return Aerodynamics(model, values.get("wagner") or WagnerCoefficients())


def _initial_state(values: Mapping[str, Any]) -> tuple[float, float, float, float]:
    if values["initial_state"] is None:
        return (0.0, math.radians(_number(values, "initial_pitch_deg")), 0.0, 0.0)
    raw = values["initial_state"]
    if isinstance(raw, (str, bytes)) or not isinstance(raw, Sequence) or \
            any(isinstance(e, bool) or not isinstance(e, (int, float)) for e in raw):
        raise ConfigError(f"parameter 'initial_state' must be 4 numbers [h, alpha, hdot, alphadot] "
                          f"(m, rad, m/s, rad/s), got {raw!r}")
    try:
        return as_state(raw, "parameter 'initial_state'")
    except ConfigError as exc:
        raise ConfigError(str(exc)) from None


def _limits(values: Mapping[str, Any]) -> ActuatorLimits:
    """The flap limits through the rule the scenario check uses (:meth:`ActuatorLimits.from_degrees`)."""
    limit, rate = values["flap_limit_deg"], values["flap_rate_limit_deg_s"]
    if isinstance(rate, (int, float)) and not isinstance(rate, bool) and rate <= 0.0:
        rate = None  # <= 0 means no rate limit
    try:
        ActuatorLimits.from_degrees(limit)
    except ConfigError as exc:
        raise _renamed(exc, "flap_limit_deg") from None
    try:
        return ActuatorLimits.from_degrees(limit, rate)
    except ConfigError as exc:
        raise _renamed(exc, "flap_rate_limit_deg_s") from None


def _dynamics(values: Mapping[str, Any]) -> ActuatorDynamics:
    """The servo's lag and delay (parameters ``flap_lag_s``, ``flap_delay_steps``)."""
    lag = values["flap_lag_s"]
    if isinstance(lag, bool) or not isinstance(lag, (int, float)):
        raise ConfigError(f"parameter 'flap_lag_s' must be a number >= 0 s, got {lag!r}")
    delay = _integer(values, "flap_delay_steps", 0)
    try:
        return ActuatorDynamics(float(lag), delay)
    except ConfigError as exc:
        name, _, rest = str(exc).partition(": ")
        raise ConfigError(f"parameter '{name}': {rest}") from None


def _plant_values(values: Mapping[str, Any]) -> dict[str, Any]:
    """The plant's part of the configuration (airspeed, model, initial state, step, limits, pitch stop)."""
    try:
        airspeed = check_airspeed(values["airspeed"], "parameter 'airspeed'")
    except ConfigError as exc:
        raise ConfigError(str(exc)) from None
    nonlinear = _boolean(values, "nonlinear")
    initial = _initial_state(values)
    clock = StepClock(seconds_to_ns(_number(values, "dt"), "parameter 'dt'"))
    substeps = _integer(values, "substeps", 1)
    limits = _limits(values)
    dynamics = _dynamics(values)
    stop = _number(values, "pitch_stop_deg")
    if stop <= 0.0:
        raise ConfigError(f"parameter 'pitch_stop_deg' must be > 0 deg, got {stop!r}")
    if abs(math.degrees(initial[1])) > stop:
        raise ConfigError(f"parameter 'initial_state': pitch {math.degrees(initial[1]):g} deg is beyond "
                          f"pitch_stop_deg = {stop:g} deg (the run would stop at once)")
    return dict(airspeed=airspeed, nonlinear=nonlinear, initial_state=initial, clock=clock, substeps=substeps,
                limits=limits, pitch_stop_deg=stop, dynamics=dynamics)


def _from_scenario(values: dict[str, Any]) -> tuple[dict[str, Any], PlantParameters, AirspeedProfile | None]:
    """Parameter values with those of :data:`SCENARIO_REPLACES` taken from the scenario file (``airspeed``: the
    one at t = 0), its plant parameters and its airspeed profile."""
    overrides = values["scenario_overrides"]
    if isinstance(overrides, str) or not isinstance(overrides, Sequence) or \
            any(not isinstance(o, str) for o in overrides):
        raise ConfigError(f"parameter 'scenario_overrides' must be a list of strings, got {overrides!r}")
    try:
        sc = load_scenario(values["scenario"], [o for o in overrides if o], warnings=False)
    except ConfigError as exc:
        raise ConfigError(f"parameter 'scenario' ({values['scenario']}): {exc}") from None
    except OSError as exc:
        raise ConfigError(f"parameter 'scenario': cannot read {values['scenario']!r}: {exc}") from None
    out = dict(values)
    out.update(airspeed=sc.plant.airspeed, nonlinear=sc.plant.nonlinear, initial_state=list(sc.initial_state),
               dt=sc.plant.dt, flap_limit_deg=sc.plant.flap_limit_deg,
               flap_rate_limit_deg_s=sc.plant.flap_rate_limit_deg_s or 0.0,
               pitch_stop_deg=sc.plant.pitch_stop_deg, flap_lag_s=sc.plant.flap_lag_s,
               flap_delay_steps=sc.plant.flap_delay_steps,
               # The scenario's own step count (round(duration / dt)), so both runners agree.
               duration_s=sc.steps * sc.plant.dt, timing=sc.timing)
    out["disturbance"] = sc.gust_signal()  # not a parameter: the gust comes from a scenario only
    out["sensor"] = sc.sensor  # nor the sensor
    out.update(aerodynamics=sc.plant.aerodynamics.model, wagner=sc.plant.aerodynamics.wagner)  # nor the coefficients
    return out, sc.plant.params, sc.plant.airspeed_profile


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


