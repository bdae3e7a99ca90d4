"""The flap mux: selects which controller's candidate commands reach the plant.

:class:`MuxCore` is the whole logic, plain Python so that it can be tested
in process; :mod:`aeroelastic_control.mux_node` is the thin ROS adapter (the
only writer of ``/aeroelastic/flap_cmd``).

Rules, per control tick (one state sample, identified by its stamp):

* The command forwarded for a state is the active controller's candidate
  stamped with that state's stamp, forwarded once, as soon as both the
  state and the candidate have arrived (in either order).
* A switch (:meth:`MuxCore.set_active`) takes effect at the next state not
  yet answered: the answer for a state is never mixed from two controllers.
  Unknown names are refused with a reason and nothing changes.
* Watchdog: when the active controller has not answered the current state
  within ``timeout_s`` of wall time, or has missed ``watchdog_steps``
  consecutive states, or answers with a non-finite value, the mux falls back
  to ``fallback`` (forwarding the fallback's answer for the current state if
  it has one) and records a :class:`MuxEvent`. Because every controller runs
  in hot standby, the fallback's answer is normally already there.
* When the fallback itself is the one failing, the mux holds the last
  forwarded command (``hold``) for that state: something safe, never nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from aeroelastic_control.errors import ConfigError


@dataclass(frozen=True)
class MuxEvent:
    """A change of the active controller.

    Attributes
    ----------
    kind:
        ``"switch"`` (requested), ``"fallback"`` (watchdog) or ``"hold"``.
    previous, active:
        Controller names before and after.
    stamp_ns:
        Stamp of the first state answered by ``active``.
    reason:
        Human-readable cause (``"requested"``, ``"timeout"``, ``"missed 3 steps"``, ``"non-finite command"``).
    """

    kind: str
    previous: str
    active: str
    stamp_ns: int
    reason: str

    def describe(self) -> str:
        """Text published on ``/aeroelastic/active_controller`` after a change.

        The active controller's name comes first so that a reader can always
        take the first word; fallbacks say so in parentheses.
        """
        if self.kind == "fallback":
            return f"{self.active} (fallback from {self.previous}: {self.reason})"
        return self.active


class MuxCore:
    """Selection logic of the flap mux.

    Parameters
    ----------
    controllers:
        Names of the controllers whose candidates the mux listens to.
    active:
        Controller active at start.
    fallback:
        Controller the watchdog falls back to (must be in ``controllers``).
    watchdog_steps:
        Consecutive states the active controller may leave unanswered before
        the fallback (>= 1).
    timeout_s:
        Wall time, s, the active controller has to answer a state (> 0).
    """

    def __init__(self, controllers: Sequence[str], active: str, fallback: str, *, watchdog_steps: int = 3,
                 timeout_s: float = 0.25) -> None:
        self.controllers = tuple(controllers)
        if not self.controllers:
            raise ConfigError("controllers: the mux needs at least one controller")
        if len(set(self.controllers)) != len(self.controllers):
            raise ConfigError(f"controllers: duplicate names in {list(self.controllers)}")
        self._check_name(active, "active_controller")
        self.active = active
        self.set_fallback(fallback)
        self.set_watchdog(watchdog_steps, timeout_s)
        self.events: list[MuxEvent] = []
        self.fallbacks = 0
        self.forwarded = 0
        self.held = 0
        self._pending: str | None = None
        self._state_stamp: int | None = None
        self._state_wall: float = 0.0
        self._answered: int | None = None
        self._last_forwarded = 0.0
        self._candidates: dict[str, dict[int, float]] = {c: {} for c in self.controllers}
        self._missed = 0

    def _check_name(self, name: str, what: str) -> None:
        if name not in self.controllers:
            raise ConfigError(f"{what}: unknown controller {name!r} (known: {', '.join(self.controllers)})")

    # ------------------------------------------------------------------ configuration
    def set_fallback(self, name: str) -> None:
        """Controller the watchdog falls back to; :class:`ConfigError` if unknown."""
        self._check_name(name, "fallback_controller")
        self.fallback = name

    def set_watchdog(self, steps: int | None = None, timeout_s: float | None = None) -> None:
        """Change the watchdog limits (None keeps a value); :class:`ConfigError` naming a bad one."""
        if steps is not None:
            if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
                raise ConfigError(f"watchdog_steps must be an integer >= 1, got {steps!r}")
            self.watchdog_steps = steps
        if timeout_s is not None:
            if isinstance(timeout_s, bool) or not isinstance(timeout_s, (int, float)) or not (timeout_s > 0) \
                    or not math.isfinite(timeout_s):
                raise ConfigError(f"watchdog_timeout_s must be finite and > 0 s, got {timeout_s!r}")
            self.timeout_s = float(timeout_s)

    # ------------------------------------------------------------------ requests
    def set_active(self, name: str) -> tuple[bool, str]:
        """Request a switch; returns ``(accepted, reason)``. Takes effect at the next unanswered state."""
        if name not in self.controllers:
            return False, f"unknown controller {name!r}; known: {', '.join(self.controllers)}"
        self._pending = name
        if self._state_stamp is not None and self._answered != self._state_stamp:
            self._apply_pending(self._state_stamp)  # the current state is not answered yet: switch now
        return True, "accepted"

    def _apply_pending(self, stamp: int) -> None:
        if self._pending is not None:
            if self._pending != self.active:
                self.events.append(MuxEvent("switch", self.active, self._pending, stamp, "requested"))
                self.active = self._pending
            self._pending = None
            self._missed = 0

    def _fall_back(self, stamp: int, reason: str) -> None:
        if self.active == self.fallback:
            return
        self.events.append(MuxEvent("fallback", self.active, self.fallback, stamp, reason))
        self.active = self.fallback
        self.fallbacks += 1
        self._missed = 0

    # ------------------------------------------------------------------ inputs
    def on_state(self, stamp_ns: int, wall_s: float) -> list[tuple[int, float]]:
        """A new state sample arrived; returns the commands to forward now."""
        if self._state_stamp is not None and self._answered != self._state_stamp:
            self._missed += 1  # the previous state went unanswered by the active controller
        self._state_stamp = stamp_ns
        self._state_wall = wall_s
        self._apply_pending(stamp_ns)
        if self._missed >= self.watchdog_steps:
            self._fall_back(stamp_ns, f"missed {self._missed} steps")
        # Forget candidates for states older than the current one.
        for table in self._candidates.values():
            for s in [s for s in table if s < stamp_ns]:
                del table[s]
        return self._try_forward()

    def on_candidate(self, name: str, stamp_ns: int, beta: float | None) -> list[tuple[int, float]]:
        """Controller ``name`` answered state ``stamp_ns`` with ``beta`` (rad; None or NaN = invalid)."""
        if name not in self._candidates:
            return []
        if beta is None or not math.isfinite(beta):
            if name == self.active and (self._state_stamp is None or stamp_ns >= self._state_stamp):
                self._fall_back(stamp_ns, "non-finite command")
                return self._try_forward()
            return []
        if self._state_stamp is not None and stamp_ns < self._state_stamp:
            return []  # late answer to a state already superseded
        self._candidates[name][stamp_ns] = float(beta)
        return self._try_forward()

    def on_tick(self, wall_s: float) -> list[tuple[int, float]]:
        """Periodic wall-clock check of the watchdog timeout."""
        if self._state_stamp is None or self._answered == self._state_stamp:
            return []
        if wall_s - self._state_wall < self.timeout_s:
            return []
        stamp = self._state_stamp
        if self.active != self.fallback:
            self._fall_back(stamp, "timeout")
            out = self._try_forward()
            if out:
                return out
        # The fallback has not answered either: hold the last command so the plant never waits forever.
        self.held += 1
        self.events.append(MuxEvent("hold", self.active, self.active, stamp, "no answer from fallback"))
        return self._forward(stamp, self._last_forwarded)

    def poll(self) -> list[tuple[int, float]]:
        """Commands that can be forwarded now (call after :meth:`set_active`)."""
        return self._try_forward()

    def _try_forward(self) -> list[tuple[int, float]]:
        stamp = self._state_stamp
        if stamp is None or self._answered == stamp:
            return []
        beta = self._candidates[self.active].get(stamp)
        if beta is None:
            return []
        self._missed = 0
        return self._forward(stamp, beta)

    def _forward(self, stamp: int, beta: float) -> list[tuple[int, float]]:
        self._answered = stamp
        self._last_forwarded = beta
        self.forwarded += 1
        return [(stamp, beta)]
