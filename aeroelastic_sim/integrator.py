"""Fixed-step simulation of the plant with a zero-order-hold flap, and the actuator.

The flap is held constant over each control step ``dt`` (SPEC.md §2) and the
state is advanced with classical RK4 on ``substeps`` equal sub-steps. With
the defaults (dt = 0.01 s, 4 sub-steps) the trajectory stays within 1e-6 deg
of a tight-tolerance adaptive solution over 10 s at 6 and 12.5 m/s (see
``test/test_integrator.py``), well inside the 1e-4 deg the project requires.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from aeroelastic_control.errors import ConfigError
from aeroelastic_sim.model import AeroelasticPlant

State = tuple[float, float, float, float]


def _check_positive(value: float, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ConfigError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v <= 0.0:
        raise ConfigError(f"{name} must be finite and > 0, got {value!r}")
    return v


def as_state(x: Sequence[float] | np.ndarray, name: str = "state") -> State:
    """Validate a 4-element SI state ``[h, alpha, hdot, alphadot]`` and return it as floats."""
    arr = np.asarray(x, dtype=float).reshape(-1)
    if arr.shape != (4,):
        raise ConfigError(f"{name} must have 4 elements [h, alpha, hdot, alphadot], got shape {np.shape(x)}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} must be finite, got {arr.tolist()}")
    return (float(arr[0]), float(arr[1]), float(arr[2]), float(arr[3]))


def rk4_step(f: Callable[[State, float], State], x: State, beta: float, dt: float, substeps: int) -> State:
    """Advance ``x`` by ``dt`` seconds with ``beta`` held, RK4 on ``substeps`` sub-steps."""
    h = dt / substeps
    h2 = 0.5 * h
    h6 = h / 6.0
    x0, x1, x2, x3 = x
    for _ in range(substeps):
        k1 = f((x0, x1, x2, x3), beta)
        k2 = f((x0 + h2 * k1[0], x1 + h2 * k1[1], x2 + h2 * k1[2], x3 + h2 * k1[3]), beta)
        k3 = f((x0 + h2 * k2[0], x1 + h2 * k2[1], x2 + h2 * k2[2], x3 + h2 * k2[3]), beta)
        k4 = f((x0 + h * k3[0], x1 + h * k3[1], x2 + h * k3[2], x3 + h * k3[3]), beta)
        x0 += h6 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
        x1 += h6 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
        x2 += h6 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
        x3 += h6 * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])
    return (x0, x1, x2, x3)


@dataclass(frozen=True)
class ActuatorLimits:
    """Flap actuator limits.

    Attributes
    ----------
    flap_limit:
        Saturation |beta| <= flap_limit, rad (> 0; ``math.inf`` for none).
    flap_rate_limit:
        |d beta/dt| <= flap_rate_limit, rad/s, or None for no rate limit.
    """

    flap_limit: float = math.radians(15.0)
    flap_rate_limit: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.flap_limit, bool) or not isinstance(self.flap_limit, (int, float)):
            raise ConfigError(f"flap_limit must be a number in rad, got {self.flap_limit!r}")
        if math.isnan(self.flap_limit) or self.flap_limit <= 0.0:
            raise ConfigError(f"flap_limit must be > 0 rad, got {self.flap_limit!r}")
        if self.flap_rate_limit is not None:
            rate = self.flap_rate_limit
            if isinstance(rate, bool) or not isinstance(rate, (int, float)) or math.isnan(rate) or rate <= 0.0:
                raise ConfigError(f"flap_rate_limit must be > 0 rad/s or null, got {rate!r}")

    @classmethod
    def from_degrees(cls, flap_limit_deg: float = 15.0, flap_rate_limit_deg_s: float | None = None) -> "ActuatorLimits":
        """Limits given in degrees and degrees per second."""
        if isinstance(flap_limit_deg, bool) or not isinstance(flap_limit_deg, (int, float)) \
                or math.isnan(flap_limit_deg) or flap_limit_deg <= 0.0:
            raise ConfigError(f"flap_limit_deg must be > 0, got {flap_limit_deg!r}")
        lim = float(flap_limit_deg)
        rate = None
        if flap_rate_limit_deg_s is not None:
            rate = math.radians(_check_positive(flap_rate_limit_deg_s, "flap_rate_limit_deg_s"))
        return cls(math.radians(lim), rate)


class Actuator:
    """Saturation and optional rate limit on the flap; rejects non-finite commands.

    A non-finite command is never passed on: the last valid command is held
    and :attr:`rejected` counts it.
    """

    def __init__(self, limits: ActuatorLimits | None = None, initial: float = 0.0) -> None:
        self.limits = limits or ActuatorLimits()
        self.rejected = 0
        self.reset(initial)

    def reset(self, initial: float = 0.0) -> None:
        """Restart with the flap at ``initial`` rad (clipped); counters are kept."""
        self.command = 0.0
        self.applied = self._saturate(float(initial)) if math.isfinite(initial) else 0.0

    def _saturate(self, beta: float) -> float:
        lim = self.limits.flap_limit
        return min(max(beta, -lim), lim)

    def apply(self, command: float, dt: float) -> float:
        """Flap actually applied over the next ``dt`` seconds for a commanded ``command`` rad."""
        try:
            value = float(command)
        except (TypeError, ValueError):
            value = math.nan
        if math.isfinite(value):
            self.command = value
        else:
            self.rejected += 1
        beta = self._saturate(self.command)
        rate = self.limits.flap_rate_limit
        if rate is not None:
            step = rate * dt
            beta = min(max(beta, self.applied - step), self.applied + step)
        self.applied = beta
        return beta


@dataclass
class Simulator:
    """The plant advanced in fixed steps with the flap held over each step.

    Parameters
    ----------
    plant:
        The plant (airspeed and parameters); may be replaced between steps
        (:meth:`set_airspeed`) to change the flight condition.
    dt:
        Control/output step, s.
    substeps:
        RK4 sub-steps per ``dt``.
    limits:
        Actuator limits.
    """

    plant: AeroelasticPlant
    dt: float = 0.01
    substeps: int = 4
    limits: ActuatorLimits = field(default_factory=ActuatorLimits)
    initial_state: Sequence[float] = (0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        self.dt = _check_positive(self.dt, "dt")
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, int) or self.substeps < 1:
            raise ConfigError(f"substeps must be an integer >= 1, got {self.substeps!r}")
        self.initial_state = as_state(self.initial_state, "initial_state")
        self.actuator = Actuator(self.limits)
        self.reset()

    def reset(self, state: Sequence[float] | None = None) -> None:
        """Restart from ``state`` (default: the initial state) at t = 0, flap 0."""
        self.state: State = as_state(state, "state") if state is not None else self.initial_state
        self.step_index = 0
        self.actuator.reset(0.0)

    @property
    def t(self) -> float:
        """Simulation time of the current state, s (``step_index * dt``)."""
        return self.step_index * self.dt

    @property
    def rejected(self) -> int:
        """Number of non-finite flap commands rejected so far."""
        return self.actuator.rejected

    def set_airspeed(self, airspeed: float) -> None:
        """Change the flight condition; takes effect from the next step."""
        self.plant = self.plant.at_airspeed(airspeed)

    def step(self, command: float) -> float:
        """Apply ``command`` (rad) through the actuator for one step; returns the applied flap."""
        beta = self.actuator.apply(command, self.dt)
        self.state = rk4_step(self.plant.derivative_tuple, self.state, beta, self.dt, self.substeps)
        self.step_index += 1
        return beta

    def simulate(self, flap: Sequence[float] | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Run from the current state over the flap sequence (rad, one per step).

        Returns ``(states, applied)``: states of shape (n+1, 4) including the
        start, applied flap of shape (n,).
        """
        n = len(flap)
        states = np.empty((n + 1, 4))
        applied = np.empty(n)
        states[0] = self.state
        for i in range(n):
            applied[i] = self.step(flap[i])
            states[i + 1] = self.state
        return states, applied


def simulate_open_loop(plant: AeroelasticPlant, x0: Sequence[float], flap: Sequence[float] | np.ndarray,
                       dt: float = 0.01, *, limits: ActuatorLimits | None = None,
                       substeps: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Convenience: states (n+1, 4) and applied flap (n,) for a flap sequence from ``x0``."""
    sim = Simulator(plant, dt=dt, substeps=substeps, limits=limits or ActuatorLimits(math.inf),
                    initial_state=x0)
    return sim.simulate(flap)
