"""Scenario files: one YAML document describes one run.

Keys (a contract other tools rely on: keys may be added, never renamed)::

    plant: {airspeed: 12.5, nonlinear: true, params: {}, dt: 0.01,
            flap_limit_deg: 15, flap_rate_limit_deg_s: null,
            pitch_stop_deg: 45,                   # |pitch| beyond which a run stops as diverged
            flap_lag_s: 0, flap_delay_steps: 0,   # servo lag time constant, s (>= 0), and transport delay,
                                                  # whole steps (>= 0); 0 = none (docs/actuator.md)
            aerodynamics: quasi_steady,           # quasi_steady (the thesis) | wagner (docs/plant.md)
            wagner: null}                         # wagner only: {psi1: 0.165, eps1: 0.0455, psi2: 0.335,
                                                  #  eps2: 0.3, apparent_mass: true, kussner: true}
        # airspeed, m/s: a number, or a piecewise-linear profile over the run, constant after its last
        # point: [{t: 0, U: 10}, {t: 60, U: 25}] (t in s, the first 0, strictly increasing; U > 0)
    initial_state: {plunge: 0.0, pitch_deg: 5.0, plunge_rate: 0.0, pitch_rate_deg_s: 0.0}
    duration: 10.0
    reference: [{t: 0.0, pitch_deg: 0.0}]     # piecewise-constant pitch reference
    controllers: {}                           # name -> {type: open_loop | lqr | volterra_mpc, ...}
    active: null                              # controller that starts; null = open loop (flap 0)
    switches: []                              # [{t: 5.0, controller: lqr}]
    timing: lockstep                          # lockstep | realtime (used by --ros runs)
    fallback: null                            # the mux's watchdog fallback (--ros); null: lqr if defined,
                                              # else the active controller
    name: ""                                  # optional plain name [A-Za-z0-9_.-] (names the bag directory)
    lockstep_timeout_s: null                  # --ros, lockstep: the simulator's wait for each answer, s (> 0);
                                              # null: 2 s (rosrun/plan.py says why; a test of a dead node lowers it)
    disturbance: null                         # a vertical gust (docs/gust.md):
        # {type: one_minus_cosine, w_m_s: 1.0, gradient_m: 5.0, t_start: 0.0}
        # {type: dryden, sigma_m_s: 0.5, length_m: 10.0, seed: 0}
    description: ""
    sensor: null                              # pitch and plunge encoders (docs/estimation.md):
        # {pitch_noise_deg: 0.05, plunge_noise_m: 1.0e-4, pitch_quantisation_deg: null,
        #  plunge_quantisation_m: null, delay_steps: 0, seed: 1}
    estimator: null                           # the Kalman filter's noise model (only with a sensor):
        # {process_noise_moment_n_m: 0.05, process_noise_gust_m_s: 0, process_noise: null,
        #  measurement_noise: null, initial_covariance: null}

Every controller may say ``state_source: true | estimate`` (default ``estimate`` when the scenario has a
``sensor`` section, else ``true``): whether it is given the true state or the state estimate of the
Kalman filter fed by the sensor (:mod:`aeroelastic_sim.estimator`; LQR + estimate is the LQG baseline).

An airspeed profile is followed by the simulator step by step: step k (from t_k = k dt to t_k + dt) is
taken at the profile's airspeed at t_k (:meth:`Scenario.airspeed_at_step`), and every controller with a
``set_airspeed`` is told that airspeed before it answers state k (in process and over ROS alike).
:attr:`Scenario.plant` describes the plant at t = 0 (what the controllers are designed for).

Everything is validated when the scenario is built, before a run starts:
unknown keys, wrong types, out-of-range values and missing files raise
:class:`ConfigError` whose message starts with the key's dotted path
(``plant.airspeed``, ``reference.1.t``, ``controllers.mpc.order``).
Units: seconds, metres, degrees where a key says ``_deg``; internally SI.
"""

from __future__ import annotations

import copy
import importlib
import math
import os
import re
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

from aeroelastic_control.core import safe_yaml
from aeroelastic_control.core.actuator import ActuatorDynamics, ActuatorLimits
from aeroelastic_control.core.controller import Controller, ControllerContext
from aeroelastic_control.core.dotted import set_key
from aeroelastic_control.core.errors import ConfigError, short_repr
from aeroelastic_control.core.paths import read_text_file
from aeroelastic_control.core.plant_defaults import PLANT_DEFAULTS
from aeroelastic_control.core.registry import CONTROLLER_TYPES
from aeroelastic_control.core.run_status import DEFAULT_PITCH_STOP_DEG
from aeroelastic_control.core.timebase import TIMING_MODES
from aeroelastic_control.core.validation import boolean, check_keys, choice, number, sequence
from aeroelastic_sim.gust import Disturbance, GustSignal, disturbance_from_options
from aeroelastic_sim.simulator import AirspeedProfile, MAX_PROFILE_POINTS
from aeroelastic_sim.estimator import EstimatorSettings, KalmanEstimator
from aeroelastic_sim.model import AeroelasticPlant, PlantParameters, check_airspeed
from aeroelastic_sim.sensor import Sensor, SensorSettings
from aeroelastic_sim.unsteady import Aerodynamics, UnsteadyPlant

MAX_STEPS = 10_000_000
"""Most steps a run may have (``duration / plant.dt``): an in-process run keeps every sample in memory."""
MAX_SCENARIO_BYTES = 16 * 1024 * 1024
"""Largest scenario file read, bytes."""
_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
_RUN_NAME_RE = re.compile(r"^[A-Za-z0-9_.-]{1,100}$")
_TOP_KEYS = ("plant", "initial_state", "duration", "reference", "controllers", "active", "switches", "timing",
             "fallback", "name", "description", "disturbance", "sensor", "estimator", "lockstep_timeout_s")
_PLANT_KEYS = ("airspeed", "nonlinear", "params", "dt", "flap_limit_deg", "flap_rate_limit_deg_s", "pitch_stop_deg",
               "flap_lag_s", "flap_delay_steps", "aerodynamics", "wagner")
_STATE_KEYS = ("plunge", "pitch_deg", "plunge_rate", "pitch_rate_deg_s")
#: Values of a controller's ``state_source`` option: the true state, or the Kalman filter's estimate.
STATE_SOURCES = ("true", "estimate")


# --------------------------------------------------------------------------- the scenario
@dataclass(frozen=True)
class PlantConfig:
    """Plant section of a scenario (validated)."""

    airspeed: float
    """Free-stream velocity at t = 0, m/s."""
    nonlinear: bool
    params: PlantParameters
    """Full parameter set (already linear when ``nonlinear`` is false)."""
    dt: float
    """Simulation output and control step, s."""
    flap_limit_deg: float
    flap_rate_limit_deg_s: float | None
    pitch_stop_deg: float = DEFAULT_PITCH_STOP_DEG
    """|pitch| beyond which the simulator stops the run as diverged, deg."""
    airspeed_profile: AirspeedProfile | None = None
    """The airspeed over the run when ``plant.airspeed`` is a profile that changes (None: constant)."""
    flap_lag_s: float = 0.0
    """Servo lag time constant, s (0: none; docs/actuator.md)."""
    flap_delay_steps: int = 0
    """Transport delay of the flap command, steps (0: none)."""
    aerodynamics: Aerodynamics = field(default_factory=Aerodynamics)
    """The aerodynamics the simulator integrates (``plant.aerodynamics``; :mod:`aeroelastic_sim.unsteady`)."""

    @property
    def dynamics(self) -> ActuatorDynamics:
        """The servo's lag and delay (what the simulator applies after the limits)."""
        return ActuatorDynamics(self.flap_lag_s, self.flap_delay_steps)

    @property
    def plant(self) -> AeroelasticPlant:
        """The quasi-steady plant at t = 0: what the controllers and the estimator are designed on, whatever
        ``aerodynamics`` the simulator integrates."""
        return AeroelasticPlant(self.airspeed, self.params)

    @property
    def simulated_plant(self) -> AeroelasticPlant | UnsteadyPlant:
        """The plant the simulator integrates at t = 0 (:attr:`plant` unless ``aerodynamics`` is unsteady)."""
        return self.aerodynamics.plant(self.airspeed, self.params)

    @property
    def limits(self) -> ActuatorLimits:
        return ActuatorLimits.from_degrees(self.flap_limit_deg, self.flap_rate_limit_deg_s)


@dataclass(frozen=True)
class Switch:
    t: float
    """Scenario time of the switch, s; it takes effect at the first step at or after t."""
    controller: str | None


@dataclass(frozen=True)
class Scenario:
    """One validated run description. Build with :meth:`from_dict` or :func:`load_scenario`."""

    plant: PlantConfig
    initial_state: tuple[float, float, float, float]
    """SI state [h, alpha, hdot, alphadot]."""
    duration: float
    """s."""
    reference: tuple[tuple[float, float], ...]
    """(t in s, pitch in rad), strictly increasing t; the reference is 0 before the first entry."""
    controllers: Mapping[str, Mapping[str, Any]]
    """name -> options as given (with ``type``)."""
    active: str | None
    switches: tuple[Switch, ...]
    timing: str = "lockstep"
    fallback: str | None = None
    """Controller the ROS mux falls back to when the active one fails (None: see :mod:`ros_runner`)."""
    name: str = ""
    description: str = ""
    base_dir: str = "."
    raw: Mapping[str, Any] = field(default_factory=dict, repr=False, compare=False)
    """The document the scenario was built from (after ``--set`` overrides)."""
    controller_settings: Mapping[str, Any] = field(default_factory=dict, repr=False, compare=False)
    """name -> the validated settings of that controller (its type's ``validate``), what ``build_controller``
    builds from."""
    warnings: tuple[str, ...] = field(default=(), compare=False)
    """One line each: what the check found suspicious but not wrong (e.g. an ill-conditioned MPC
    prediction); ``aeroelastic run`` prints them to stderr."""
    disturbance: Disturbance | None = None
    """The vertical gust of the run (``disturbance``; None: still air)."""
    sensor: SensorSettings | None = None
    """The encoders (``sensor``; None: the controllers read the true state)."""
    estimator_settings: EstimatorSettings | None = None
    """The Kalman filter's settings (``estimator``; None without a sensor)."""
    state_sources: Mapping[str, str] = field(default_factory=dict, compare=False)
    """name -> ``true`` or ``estimate``: the state each controller is given."""
    lockstep_timeout_s: float | None = None
    """``--ros`` lockstep: the simulator's wait for each answer, s (None: the run's default)."""

    def build_sensor(self) -> Sensor | None:
        """A fresh sensor of the run (None without a ``sensor`` section)."""
        return None if self.sensor is None else Sensor(self.sensor)

    def build_estimator(self) -> KalmanEstimator | None:
        """A fresh state estimator for the plant at t = 0 (None without a ``sensor`` section)."""
        if self.estimator_settings is None:
            return None
        return KalmanEstimator(self.plant.plant, self.plant.dt, self.estimator_settings)

    def gust_signal(self) -> GustSignal | None:
        """The run's gust over time (a fresh signal, the same bits each time; None: still air). The 1-cosine
        gust is crossed at the airspeed at its start, the Dryden filter is that of the airspeed at t = 0."""
        d = self.disturbance
        if d is None:
            return None
        profile = self.plant.airspeed_profile
        t = getattr(d, "t_start", 0.0)
        airspeed = self.plant.airspeed if profile is None else profile.at(t)
        return d.signal(airspeed, self.plant.dt)

    @property
    def steps(self) -> int:
        """Number of control steps, ``round(duration / dt)``."""
        return int(round(self.duration / self.plant.dt))

    def airspeed_at_step(self, k: int) -> float:
        """Airspeed of step ``k`` (held from state k to state k+1), m/s: the profile at ``k * dt``."""
        profile = self.plant.airspeed_profile
        return self.plant.airspeed if profile is None else profile.at_step(k, self.plant.dt)

    def airspeed_is_scheduled(self, airspeed: float) -> bool:
        """True when ``airspeed`` (m/s) is exactly :meth:`airspeed_at_step` of some step."""
        profile = self.plant.airspeed_profile
        return airspeed == self.plant.airspeed if profile is None else profile.gives(airspeed, self.plant.dt)

    def step_of(self, t: float) -> int:
        """First step index whose time is at or after ``t`` (1e-9 s tolerance against rounding)."""
        return int(math.ceil(t / self.plant.dt - 1e-6))

    def reference_at(self, t: float) -> float:
        """Pitch reference (rad) at scenario time ``t``."""
        value = 0.0
        for t_i, r_i in self.reference:
            if t + 1e-9 >= t_i:
                value = r_i
            else:
                break
        return value

    def reference_at_step(self, k: int) -> float:
        """Pitch reference (rad) of the state of step ``k`` (:meth:`reference_at` its time, as the in-process run)."""
        return self.reference_at(k * self.plant.dt)

    def reference_is_scheduled(self, value: float) -> bool:
        """True when ``value`` (rad) is exactly the reference of some step (a value of :attr:`reference`, or 0 before
        its first entry)."""
        return value in {r for _, r in self.reference} or (value == 0.0 and self.reference_at(0.0) == 0.0)

    def active_schedule(self) -> list[str | None]:
        """Name of the active controller for each step (None = open loop, flap 0)."""
        out: list[str | None] = []
        current = self.active
        pending = list(self.switches)
        for k in range(self.steps):
            while pending and self.step_of(pending[0].t) <= k:
                current = pending.pop(0).controller
            out.append(current)
        return out

    def context(self, name: str, realtime: bool = False) -> ControllerContext:
        """What controller ``name``'s factory gets besides its options (``realtime``: a run paced by the wall
        clock, see :class:`ControllerContext`)."""
        return ControllerContext(plant=self.plant.plant, dt=self.plant.dt,
                                 flap_limit=math.radians(self.plant.flap_limit_deg),
                                 flap_rate_limit=(None if self.plant.flap_rate_limit_deg_s is None
                                                  else math.radians(self.plant.flap_rate_limit_deg_s)),
                                 path=f"controllers.{name}", base_dir=self.base_dir,
                                 flap_lag=self.plant.flap_lag_s, flap_delay_steps=self.plant.flap_delay_steps,
                                 realtime=realtime, simulated_plant=self.plant.simulated_plant)

    def build_controller(self, name: str, realtime: bool = False) -> Controller:
        """A fresh controller ``name`` built from its validated settings; ``realtime``: for a run paced by the
        wall clock (a realtime ROS run; in process and in lockstep no answer may depend on it)."""
        build = controller_entry(self.controllers[name]["type"], "build", f"controllers.{name}.type")
        controller = build(self.controller_settings[name], self.context(name, realtime))
        preview = getattr(controller, "set_disturbance_preview", None)
        signal = self.gust_signal()
        if preview is not None and signal is not None:
            preview(signal.at)  # the known gust ahead (used only by a controller whose options ask for it)
        return controller

    def build_controllers(self) -> dict[str, Controller]:
        """Fresh instances of every controller of the scenario, in file order."""
        return {name: self.build_controller(name) for name in self.controllers}

    @classmethod
    def from_dict(cls, data: Any, base_dir: str = ".", *, warnings: bool = True) -> "Scenario":
        """Validate a scenario document (see module docstring) and build it; ``warnings=False`` skips working
        out the controllers' warnings (a document only checked, never run: they cost a prediction model)."""
        doc = check_keys(data, "", _TOP_KEYS)
        plant = _plant_config(doc.get("plant"))
        x0 = _initial_state(doc.get("initial_state"), plant.pitch_stop_deg)
        duration = _duration(doc.get("duration", 10.0), plant.dt)
        reference = _reference(doc.get("reference", [{"t": 0.0, "pitch_deg": 0.0}]))
        controllers = _controllers(doc.get("controllers") or {})
        active = _controller_name(doc.get("active"), "active", controllers)
        switches = _switches(doc.get("switches"), duration, controllers)
        timing = choice(doc.get("timing", "lockstep"), "timing", TIMING_MODES)
        fallback = _controller_name(doc.get("fallback"), "fallback", controllers)
        name, description = _run_name(doc)
        scenario = cls(plant, x0, duration, reference, controllers, active, switches, timing, fallback, name,
                       description, os.path.abspath(base_dir), copy.deepcopy(dict(doc)))
        settings, notes = _controller_settings(scenario, warnings)
        object.__setattr__(scenario, "disturbance", disturbance_from_options(doc.get("disturbance")))
        object.__setattr__(scenario, "controller_settings", settings)
        object.__setattr__(scenario, "warnings", notes)
        sensor, estimator = _sensor_and_estimator(doc)
        object.__setattr__(scenario, "sensor", sensor)
        object.__setattr__(scenario, "estimator_settings", estimator)
        object.__setattr__(scenario, "state_sources", _state_sources(controllers, sensor is not None))
        timeout = doc.get("lockstep_timeout_s")
        if timeout is not None:
            object.__setattr__(scenario, "lockstep_timeout_s", number(timeout, "lockstep_timeout_s", greater=0.0))
        return scenario


def _reference(section: Any) -> tuple[tuple[float, float], ...]:
    """The ``reference`` list as (t in s, pitch in rad), times strictly increasing."""
    reference: list[tuple[float, float]] = []
    for i, item in enumerate(sequence(section, "reference")):
        entry = check_keys(item, f"reference.{i}", ("t", "pitch_deg"), ("t", "pitch_deg"))
        t_i = number(entry["t"], f"reference.{i}.t", minimum=0.0)
        if reference and t_i <= reference[-1][0]:
            raise ConfigError(f"reference.{i}.t: times must increase strictly, got {t_i} after {reference[-1][0]}")
        reference.append((t_i, math.radians(number(entry["pitch_deg"], f"reference.{i}.pitch_deg",
                                                   minimum=-90.0, maximum=90.0))))
    return tuple(reference)


def _controllers(section: Any) -> dict[str, Mapping[str, Any]]:
    """The ``controllers`` mapping: names usable as ROS topic names, each with a known ``type``."""
    if not isinstance(section, Mapping):
        raise ConfigError(f"controllers: expected a mapping of names to options, got {short_repr(section)}")
    controllers: dict[str, Mapping[str, Any]] = {}
    for name, options in section.items():
        path = f"controllers.{name}"
        if not isinstance(name, str) or not _NAME_RE.match(name):
            raise ConfigError(f"{path}: controller names must match [A-Za-z][A-Za-z0-9_]* (they become ROS "
                              "topic names)")
        if not isinstance(options, Mapping):
            raise ConfigError(f"{path}: expected a mapping with a 'type' key, got {short_repr(options)}")
        if "type" not in options:
            raise ConfigError(f"{path}.type: missing required key (one of {', '.join(CONTROLLER_TYPES)})")
        choice(options["type"], f"{path}.type", tuple(CONTROLLER_TYPES))
        controllers[name] = dict(options)
    return controllers


def _controller_name(value: Any, path: str, controllers: Mapping[str, Any]) -> str | None:
    """A controller of the scenario, or None (open loop)."""
    if value is None:
        return None
    if value not in controllers:
        known = ", ".join(controllers) or "none defined"
        raise ConfigError(f"{path}: unknown controller {short_repr(value)} (controllers: {known}; null = open loop)")
    return value


def _switches(section: Any, duration: float, controllers: Mapping[str, Any]) -> tuple[Switch, ...]:
    """The ``switches`` list: times strictly increasing and before the end of the run."""
    switches: list[Switch] = []
    for i, item in enumerate(sequence(section, "switches")):
        entry = check_keys(item, f"switches.{i}", ("t", "controller"), ("t", "controller"))
        t_i = number(entry["t"], f"switches.{i}.t", minimum=0.0)
        if t_i >= duration:
            raise ConfigError(f"switches.{i}.t: {t_i} s is not before the end of the run ({duration} s)")
        if switches and t_i <= switches[-1].t:
            raise ConfigError(f"switches.{i}.t: times must increase strictly, got {t_i} after {switches[-1].t}")
        switches.append(Switch(t_i, _controller_name(entry["controller"], f"switches.{i}.controller", controllers)))
    return tuple(switches)


def _sensor_and_estimator(doc: Mapping[str, Any]) -> tuple[SensorSettings | None, EstimatorSettings | None]:
    """The ``sensor`` and ``estimator`` sections (an estimator needs a sensor)."""
    if doc.get("sensor") is None:
        if doc.get("estimator") is not None:
            raise ConfigError("estimator: needs a sensor section (the filter estimates from the measurements)")
        return None, None
    sensor = SensorSettings.from_options(doc["sensor"], "sensor")
    return sensor, EstimatorSettings.from_options(doc.get("estimator"), sensor, "estimator")


def _state_sources(controllers: Mapping[str, Mapping[str, Any]], has_sensor: bool) -> dict[str, str]:
    """Each controller's ``state_source`` (default ``estimate`` with a sensor, ``true`` without)."""
    out = {}
    for name, options in controllers.items():
        source = options.get("state_source", "estimate" if has_sensor else "true")
        source = "true" if source is True else source  # YAML reads a bare true as the boolean
        choice(source, f"controllers.{name}.state_source", STATE_SOURCES)
        if source == "estimate" and not has_sensor:
            raise ConfigError(f"controllers.{name}.state_source: 'estimate' needs a sensor section (nothing "
                              "is measured to estimate from)")
        out[name] = source
    return out


def _run_name(doc: Mapping[str, Any]) -> tuple[str, str]:
    """``name`` (a plain name: it names the run's bag directory) and ``description``."""
    name = doc.get("name", "") or ""
    description = doc.get("description", "") or ""
    for key, value in (("name", name), ("description", description)):
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected text, got {short_repr(value)}")
    if name and (not _RUN_NAME_RE.match(name) or name in (".", "..")):
        raise ConfigError(f"name: {short_repr(name)} is not a plain name (letters, digits, '_', '.', '-'; it "
                          "names the run's bag directory)")
    return name, description


def _controller_settings(scenario: Scenario, warnings: bool = True) -> tuple[dict[str, Any], tuple[str, ...]]:
    """Every controller's validated settings (refused before a run, not mid-run; nothing is built) and, with
    ``warnings``, what the settings already tell will go wrong (one line each)."""
    settings: dict[str, Any] = {}
    notes: list[str] = []
    for name, options in scenario.controllers.items():
        where, context = f"controllers.{name}.type", scenario.context(name)
        ctype = options["type"]
        settings[name] = controller_entry(ctype, "validate", where)(
            {k: v for k, v in options.items() if k not in ("type", "state_source")}, context)
        warn = controller_entry(ctype, "config_warnings", where, required=False) if warnings else None
        notes += [f"controllers.{name}: {w}" for w in (warn(settings[name], context) if warn else ())]
    return settings, tuple(notes)


def _plant_config(section: Any) -> PlantConfig:
    """The ``plant`` section, validated."""
    p = check_keys(section, "plant", _PLANT_KEYS)
    airspeed, profile = _airspeed(p.get("airspeed", PLANT_DEFAULTS["airspeed"]))
    nonlinear = boolean(p.get("nonlinear", PLANT_DEFAULTS["nonlinear"]), "plant.nonlinear")
    params = PlantParameters.from_overrides(p.get("params") or {}, path="plant.params")
    if not nonlinear:
        params = params.linear()
    dt = number(p.get("dt", PLANT_DEFAULTS["dt"]), "plant.dt", greater=0.0, maximum=1.0)
    flap_limit = number(p.get("flap_limit_deg", PLANT_DEFAULTS["flap_limit_deg"]), "plant.flap_limit_deg", greater=0.0)
    rate = p.get("flap_rate_limit_deg_s")
    rate = None if rate is None else number(rate, "plant.flap_rate_limit_deg_s", greater=0.0)
    ActuatorLimits.from_degrees(flap_limit, rate, prefix="plant.")  # the rule sim_node applies too
    pitch_stop = number(p.get("pitch_stop_deg", DEFAULT_PITCH_STOP_DEG), "plant.pitch_stop_deg", greater=0.0)
    dynamics = ActuatorDynamics.from_config(p.get("flap_lag_s", 0.0), p.get("flap_delay_steps", 0), prefix="plant.")
    aerodynamics = Aerodynamics.from_options(p.get("aerodynamics"), p.get("wagner"), "plant")
    return PlantConfig(airspeed, nonlinear, params, dt, flap_limit, rate, pitch_stop, profile,
                       dynamics.lag_s, dynamics.delay_steps, aerodynamics)


def _airspeed(value: Any) -> tuple[float, AirspeedProfile | None]:
    """``plant.airspeed``: a number, or a profile ``[{t, U}, ...]``; the airspeed at t = 0 and the profile (None
    when the airspeed never changes)."""
    if not isinstance(value, (list, tuple)):
        return check_airspeed(number(value, "plant.airspeed", greater=0.0), "plant.airspeed"), None
    if not 1 <= len(value) <= MAX_PROFILE_POINTS:
        raise ConfigError(f"plant.airspeed: a profile has 1 to {MAX_PROFILE_POINTS} points, got {len(value)}")
    points: list[tuple[float, float]] = []
    for i, item in enumerate(value):
        entry = check_keys(item, f"plant.airspeed.{i}", ("t", "U"), ("t", "U"))
        t_i = number(entry["t"], f"plant.airspeed.{i}.t", minimum=0.0)
        if i == 0 and t_i != 0.0:
            raise ConfigError(f"plant.airspeed.0.t: a profile starts at t = 0, got {short_repr(entry['t'])}")
        if points and t_i <= points[-1][0]:
            raise ConfigError(f"plant.airspeed.{i}.t: times must increase strictly, got {t_i:g} after "
                              f"{points[-1][0]:g}")
        u_i = number(entry["U"], f"plant.airspeed.{i}.U", greater=0.0)
        points.append((t_i, check_airspeed(u_i, f"plant.airspeed.{i}.U")))
    profile = AirspeedProfile(tuple(points))
    return profile.initial, (None if profile.constant else profile)


def _initial_state(section: Any, pitch_stop_deg: float) -> tuple[float, float, float, float]:
    """The ``initial_state`` section as an SI state; a pitch beyond the stop is refused (the run would end at once)."""
    s = check_keys(section, "initial_state", _STATE_KEYS)
    pitch_deg = number(s.get("pitch_deg", 0.0), "initial_state.pitch_deg")
    if abs(pitch_deg) > pitch_stop_deg:
        raise ConfigError(f"initial_state.pitch_deg: {pitch_deg:g} deg is beyond plant.pitch_stop_deg "
                          f"= {pitch_stop_deg:g} deg (the run would stop at once)")
    return (number(s.get("plunge", 0.0), "initial_state.plunge"), math.radians(pitch_deg),
            number(s.get("plunge_rate", 0.0), "initial_state.plunge_rate"),
            math.radians(number(s.get("pitch_rate_deg_s", 0.0), "initial_state.pitch_rate_deg_s")))


def _duration(value: Any, dt: float) -> float:
    """``duration``, s: a whole number of steps, at most :data:`MAX_STEPS` of them."""
    duration = number(value, "duration", greater=0.0)
    if duration / dt > MAX_STEPS:
        raise ConfigError(f"duration: {duration:g} s is {duration / dt:.3g} steps of plant.dt = {dt:g} s; a run "
                          f"has at most {MAX_STEPS} steps")
    if abs(duration / dt - round(duration / dt)) > 1e-6:
        raise ConfigError(f"duration: {duration} s is not a whole number of steps of plant.dt = {dt} s")
    return duration


def controller_entry(ctype: str, attr: str, path: str, *, required: bool = True):
    """Function ``attr`` (``validate``, ``build``, ``config_warnings``) of controller type ``ctype``'s module
    (None when it has none and ``required`` is false).

    The types and their modules are :data:`aeroelastic_control.core.registry.CONTROLLER_TYPES`; a module
    provides ``validate(options, context) -> settings`` (checks only, nothing built), ``build(settings,
    context) -> Controller`` and, if it can tell from the settings alone that the controller will not
    control well, ``config_warnings(settings, context)``. It is imported only when a scenario uses its type.
    """
    entry = CONTROLLER_TYPES.get(ctype)
    if entry is None:
        raise ConfigError(f"{path}: unknown controller type {short_repr(ctype)} (known: {', '.join(CONTROLLER_TYPES)})")
    try:
        module = importlib.import_module(entry.module)
    except ModuleNotFoundError as exc:
        raise ConfigError(f"{path}: controller type {short_repr(ctype)} is not available in this installation "
                          f"({exc.name} missing)") from None
    return getattr(module, attr) if required else getattr(module, attr, None)


# --------------------------------------------------------------------------- files and overrides
def apply_override(doc: dict, assignment: str) -> None:
    """Apply ``dotted.key=value`` (value parsed as YAML; list items by index) to ``doc`` in place."""
    if "=" not in assignment:
        raise ConfigError(f"--set {short_repr(assignment)}: expected dotted.key=value")
    key, text = assignment.split("=", 1)
    if not key.strip() or any(not part for part in key.strip().split(".")):
        raise ConfigError(f"--set {short_repr(assignment)}: empty key")
    set_key(doc, key, safe_yaml.load(text, f"--set {key}: value") if text.strip() else None)


def load_document(path: str) -> dict:
    """The YAML document of a scenario file (a mapping); any unreadable file is a one-line ConfigError."""
    if os.path.isdir(path):
        raise ConfigError(f"{path}: is a directory, not a scenario file")
    if not os.path.isfile(path):
        raise ConfigError(f"scenario file not found: {path}")
    text = read_text_file(path, path, "scenario file", MAX_SCENARIO_BYTES)
    doc = safe_yaml.load(text, path)
    if doc is None:
        doc = {}
    if not isinstance(doc, dict):
        raise ConfigError(f"{path}: a scenario must be a mapping at top level, got {type(doc).__name__}")
    return doc


def load_scenario(path: str, overrides: Sequence[str] = (), *, warnings: bool = True) -> Scenario:
    """Read, override (``dotted.key=value`` strings) and validate a scenario file; ``warnings=False``: as
    :meth:`Scenario.from_dict` (the ROS nodes, which do not report them, skip their cost)."""
    doc = load_document(path)
    for assignment in overrides:
        apply_override(doc, assignment)
    return Scenario.from_dict(doc, base_dir=os.path.dirname(os.path.abspath(path)), warnings=warnings)
