"""The flap actuator: its limits, the one rule that saturates and rate-limits a flap, and the actuator itself.

The simulator applies :func:`limit_flap` to every command; the controllers apply the same function to
their own answers, so that what they plan and what the plant gets cannot differ by a rule.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass

import numpy as np

from aeroelastic_control.core.errors import ConfigError, short_repr
from aeroelastic_control.core.validation import positive


def finite_command(command: object) -> float | None:
    """A flap command as a float, or None when it is not a finite number (the actuator then holds)."""
    try:
        value = float(command)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def flap_bounds(applied: float, flap_limit: float, flap_rate_limit: float | None = None,
                dt: float = 0.0) -> tuple[float, float]:
    """Interval ``(low, high)`` the next flap may take, rad.

    Parameters
    ----------
    applied:
        Flap applied over the last step, rad.
    flap_limit:
        Saturation |beta| <= flap_limit, rad (``math.inf`` for none).
    flap_rate_limit:
        |d beta/dt| <= flap_rate_limit, rad/s, or None for no rate limit.
    dt:
        Step over which the rate limit applies, s.

    Notes
    -----
    The saturation always holds: when ``applied`` lies so far outside the flap limit that the rate
    limit cannot reach it within one step, both bounds are the nearest flap limit.
    """
    low, high = -flap_limit, flap_limit
    if flap_rate_limit is not None:
        step = flap_rate_limit * dt
        low = min(max(low, applied - step), flap_limit)
        high = max(min(high, applied + step), -flap_limit)
    return low, high


def limit_flap(command: float, applied: float, flap_limit: float, flap_rate_limit: float | None = None,
               dt: float = 0.0) -> float:
    """``command`` (rad) saturated at ``flap_limit`` and rate-limited from ``applied`` over ``dt``.

    The command clipped to :func:`flap_bounds`; a NaN command stays NaN (callers decide what
    replaces it).
    """
    low, high = flap_bounds(applied, flap_limit, flap_rate_limit, dt)
    return min(max(command, low), high)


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
            raise ConfigError(f"flap_limit must be a number in rad, got {short_repr(self.flap_limit)}")
        if math.isnan(self.flap_limit) or self.flap_limit <= 0.0:
            raise ConfigError(f"flap_limit must be > 0 rad, got {short_repr(self.flap_limit)}")
        if self.flap_rate_limit is not None:
            rate = self.flap_rate_limit
            if isinstance(rate, bool) or not isinstance(rate, (int, float)) or math.isnan(rate) or rate <= 0.0:
                raise ConfigError(f"flap_rate_limit must be > 0 rad/s or null, got {short_repr(rate)}")

    @classmethod
    def from_degrees(cls, flap_limit_deg: float = 15.0, flap_rate_limit_deg_s: float | None = None,
                     *, prefix: str = "") -> "ActuatorLimits":
        """Limits given in degrees and degrees per second: the rule every configuration path shares.

        ``flap_limit_deg`` must be finite and > 0; ``flap_rate_limit_deg_s`` finite and > 0, or None for
        no rate limit. A :class:`ConfigError` names the key, prefixed with ``prefix`` (e.g. ``"plant."``).
        """
        lim = positive(flap_limit_deg, f"{prefix}flap_limit_deg", "deg")
        rate = None
        if flap_rate_limit_deg_s is not None:
            rate = math.radians(positive(flap_rate_limit_deg_s, f"{prefix}flap_rate_limit_deg_s", "deg/s"))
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
        self.applied = limit_flap(float(initial), 0.0, self.limits.flap_limit) if math.isfinite(initial) else 0.0

    def apply(self, command: float, dt: float) -> float:
        """Flap actually applied over the next ``dt`` seconds for a commanded ``command`` rad."""
        value = finite_command(command)
        if value is not None:
            self.command = value
        else:
            self.rejected += 1
        beta = limit_flap(self.command, self.applied, self.limits.flap_limit, self.limits.flap_rate_limit, dt)
        self.applied = beta
        return beta


MAX_DELAY_STEPS = 1000
"""Longest transport delay, steps."""


@dataclass(frozen=True)
class ActuatorDynamics:
    """The flap servo's dynamics besides its limits (docs/actuator.md): a transport delay, then the limits,
    then a first-order lag.

    The chain, per step k of ``dt``: the command of step ``k - delay_steps`` (0 before the first) goes
    through :func:`limit_flap` (saturation, and the rate limit against the limited command of the step
    before: the servo's reference ``r_k``, held over the step); the flap then follows ``r_k`` through the
    lag ``tau beta' = r_k - beta``, integrated exactly within the step. With the defaults (no lag, no
    delay) the flap is ``r_k`` held over the step: the actuator of :class:`Actuator` exactly.

    Attributes
    ----------
    lag_s:
        Time constant ``tau`` of the first-order lag, s (>= 0; 0 = none).
    delay_steps:
        Transport delay, whole steps (>= 0; 0 = none).
    """

    lag_s: float = 0.0
    delay_steps: int = 0

    def __post_init__(self) -> None:
        lag = self.lag_s
        if isinstance(lag, bool) or not isinstance(lag, (int, float)) or not math.isfinite(lag) or lag < 0.0:
            raise ConfigError(f"flap_lag_s: must be a finite number >= 0 s, got {short_repr(lag)}")
        delay = self.delay_steps
        if isinstance(delay, bool) or not isinstance(delay, int) or not 0 <= delay <= MAX_DELAY_STEPS:
            raise ConfigError(f"flap_delay_steps: must be a whole number of steps 0..{MAX_DELAY_STEPS}, "
                              f"got {short_repr(delay)}")
        object.__setattr__(self, "lag_s", float(lag))

    @classmethod
    def from_config(cls, lag_s: object = 0.0, delay_steps: object = 0, *, prefix: str = "") -> "ActuatorDynamics":
        """Dynamics from configuration values; a :class:`ConfigError` names ``<prefix>flap_lag_s`` or
        ``<prefix>flap_delay_steps``. A delay given as a float with a whole value (``2.0``) is accepted."""
        if isinstance(delay_steps, float) and delay_steps.is_integer():
            delay_steps = int(delay_steps)
        try:
            return cls(lag_s, delay_steps)  # type: ignore[arg-type]
        except ConfigError as exc:
            raise ConfigError(f"{prefix}{exc}") from None

    @property
    def ideal(self) -> bool:
        """True with neither lag nor delay (the flap is the limited command, held over the step)."""
        return self.lag_s == 0.0 and self.delay_steps == 0

    def lag_factors(self, dt: float) -> tuple[float, float]:
        """``(a, c)`` of the exact lag over one step ``dt`` with the reference held: the flap at the end is
        ``r + a (beta_0 - r)`` and its step average ``r + c (beta_0 - r)``; ``a = exp(-dt/tau)``,
        ``c = (tau/dt)(1 - a)``; ``(0, 0)`` without a lag."""
        if self.lag_s == 0.0:
            return 0.0, 0.0
        a = math.exp(-dt / self.lag_s)
        return a, (self.lag_s / dt) * (-math.expm1(-dt / self.lag_s))

    def average_weights(self, dt: float, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """The step-average flap of steps ``0..steps-1`` as a linear map of the servo references and the lag's
        starting flap: ``avg = W @ r + w0 * beta_0`` (``W`` lower-triangular Toeplitz, shape (steps, steps);
        ``w0`` shape (steps,)). No delay here (shift ``r`` for that)."""
        a, c = self.lag_factors(dt)
        j = np.arange(steps)
        col = np.where(j == 0, 1.0 - c, c * (1.0 - a) * a ** np.maximum(j - 1, 0))
        lag = j[:, None] - j[None, :]
        W = np.where(lag >= 0, col[np.maximum(lag, 0)], 0.0)
        return W, c * a ** j


#: Largest difference between a recovered servo reference and the command expected, rad, still taken as that
#: command (the recovery divides by 1 - c and loses a few ulps).
MATCH_RAD = 1e-9


class ServoTracker:
    """The servo's state as a controller sees it: its pending commands, its reference and its lagged flap.

    Parameters
    ----------
    dynamics:
        The servo's lag and delay.
    dt:
        Step, s.
    """

    def __init__(self, dynamics: ActuatorDynamics, dt: float) -> None:
        self.dynamics = dynamics
        self._a, self._c = dynamics.lag_factors(dt)
        self.reset()

    def reset(self) -> None:
        """At rest: flap 0, nothing pending (zeros in the delay line, as the simulator starts)."""
        self.pending: collections.deque[float] = collections.deque([0.0] * self.dynamics.delay_steps)
        self.reference = 0.0
        """The servo's reference over the last step, rad."""
        self.flap = 0.0
        """The lagged flap now, rad."""
        self.issued: float | None = None  # the command of the last update, not yet observed

    @property
    def anchor(self) -> float:
        """The command the next one is rate-limited against and the plan starts from, rad: the last command
        sent (the newest pending one), or the servo's reference without a delay."""
        return self.pending[-1] if self.pending else self.reference

    def commanded(self, command: float) -> None:
        """The controller answered ``command`` (rad)."""
        self.issued = float(command)

    def applied(self, average: float) -> bool:
        """The simulator reports ``average`` (rad), the flap's average over the last step; returns whether the
        servo followed this controller's commands (False in hot standby, or when the servo limited them)."""
        c = self._c
        reference = (average - c * self.flap) / (1.0 - c)
        self.pending.append(self.issued if self.issued is not None else self.anchor)
        expected = self.pending.popleft()
        followed = abs(reference - expected) <= MATCH_RAD
        if followed:
            reference = expected  # exactly what the simulator computed from it
        self.reference = reference
        self.flap = reference + self._a * (self.flap - reference)
        self.issued = None
        return followed
