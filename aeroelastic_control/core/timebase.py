"""Simulation time in integer nanoseconds, and the exact mapping between step index and stamp.

Step ``k`` of a run with step ``dt_ns`` has the stamp ``k * dt_ns`` exactly, so a stamp identifies a
step without floating-point comparison (:class:`StepClock`). Durations given in seconds must be whole
numbers of nanoseconds (:func:`seconds_to_ns`). No ROS here: the conversions to and from message
stamps are in :mod:`aeroelastic_control.ros.messages`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from aeroelastic_control.core.errors import ConfigError

NS_PER_S = 1_000_000_000
#: How a run is paced: ``lockstep`` (the simulator waits for each answer; equal to the in-process run) or
#: ``realtime`` (by the wall clock, a step every dt; a late answer is a deadline miss).
TIMING_MODES = ("lockstep", "realtime")


def seconds_to_ns(seconds: Any, name: str = "dt", *, allow_zero: bool = False) -> int:
    """Convert a duration in s to integer nanoseconds, refusing values that are not whole ns.

    Parameters
    ----------
    seconds:
        Duration, s (finite, > 0, or >= 0 with ``allow_zero``).
    name:
        Parameter name used in the error message.

    Raises
    ------
    ConfigError
        If the value is not a number, not finite, out of range, or not a
        whole number of nanoseconds (e.g. 1e-10 s), because stamps must be
        exact multiples of it.
    """
    if isinstance(seconds, bool) or not isinstance(seconds, (int, float, np.integer, np.floating)):
        raise ConfigError(f"{name} must be a number in s, got {seconds!r}")
    value = float(seconds)
    if not math.isfinite(value) or value < 0.0 or (value == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ConfigError(f"{name} must be finite and {bound} s, got {seconds!r}")
    exact = value * NS_PER_S
    ns = round(exact)
    # The product carries a rounding error of about 1e-16 relative; anything
    # larger means the duration really is not a whole number of nanoseconds.
    if abs(exact - ns) > max(1e-3, 1e-12 * abs(exact)):
        raise ConfigError(f"{name} must be a whole number of nanoseconds, got {seconds!r} s")
    return int(ns)


def ns_to_seconds(ns: int) -> float:
    """Integer nanoseconds to s (correctly rounded: ``10_000_000`` gives exactly ``0.01``)."""
    return ns / NS_PER_S


@dataclass(frozen=True)
class StepClock:
    """Exact mapping between step index and stamp for a fixed step.

    Attributes
    ----------
    dt_ns:
        Step length, integer ns (> 0).
    """

    dt_ns: int

    def __post_init__(self) -> None:
        if isinstance(self.dt_ns, bool) or not isinstance(self.dt_ns, int) or self.dt_ns <= 0:
            raise ConfigError(f"dt_ns must be an integer > 0, got {self.dt_ns!r}")

    @classmethod
    def from_seconds(cls, dt: float, name: str = "dt") -> "StepClock":
        """Clock for a step of ``dt`` s (must be a whole number of ns)."""
        return cls(seconds_to_ns(dt, name))

    @property
    def dt(self) -> float:
        """Step length, s, as the float closest to ``dt_ns`` ns (what the integrator uses)."""
        return ns_to_seconds(self.dt_ns)

    def ns(self, step: int) -> int:
        """Stamp of step ``step`` in ns: ``step * dt_ns`` exactly."""
        return step * self.dt_ns

    def time(self, step: int) -> float:
        """Simulation time of step ``step``, s (float, for reports only)."""
        return ns_to_seconds(step * self.dt_ns)

    def step_of(self, stamp: Any) -> int | None:
        """Step index of a stamp, or None if it is not an exact multiple of ``dt_ns``.

        ``stamp`` is integer ns or a message stamp (anything with integer ``sec`` and ``nanosec``,
        such as builtin_interfaces/Time).
        """
        ns = stamp if isinstance(stamp, int) else int(stamp.sec) * NS_PER_S + int(stamp.nanosec)
        if ns < 0 or ns % self.dt_ns:
            return None
        return ns // self.dt_ns

    def steps_in(self, duration: float, name: str = "duration_s") -> int:
        """Number of whole steps in ``duration`` s (must be a multiple of dt)."""
        d_ns = seconds_to_ns(duration, name, allow_zero=True)
        if d_ns % self.dt_ns:
            raise ConfigError(f"{name} must be a whole number of steps of {self.dt} s, got {duration!r}")
        return d_ns // self.dt_ns


class Throttle:
    """At most one event per ``period_s`` of wall time per kind (a flood of stray messages must not flood a log).

    ``allows(kind, now)`` says whether an event of ``kind`` may pass at ``now`` (s, any monotonic clock; the
    caller gives it, so a pure core stays testable) and, if so, counts it as the last one.
    """

    def __init__(self, period_s: float = 1.0) -> None:
        self.period_s = period_s
        self._last: dict[str, float] = {}

    def would_allow(self, kind: str, now: float) -> bool:
        """Whether an event of ``kind`` may pass at ``now``, without counting it (a period <= 0 passes all)."""
        return now - self._last.get(kind, -math.inf) >= self.period_s

    def allows(self, kind: str, now: float) -> bool:
        if not self.would_allow(kind, now):
            return False
        self._last[kind] = now
        return True
