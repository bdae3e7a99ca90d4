"""The flap actuator: its limits, the one rule that saturates and rate-limits a flap, and the actuator itself.

The simulator applies :func:`limit_flap` to every command; the controllers apply the same function to
their own answers, so that what they plan and what the plant gets cannot differ by a rule.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from aeroelastic_control.core.errors import ConfigError, short_repr
from aeroelastic_control.core.validation import positive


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
        try:
            value = float(command)
        except (TypeError, ValueError):
            value = math.nan
        if math.isfinite(value):
            self.command = value
        else:
            self.rejected += 1
        beta = limit_flap(self.command, self.applied, self.limits.flap_limit, self.limits.flap_rate_limit, dt)
        self.applied = beta
        return beta
