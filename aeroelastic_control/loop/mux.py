"""The flap mux: selects which controller's candidate commands reach the plant.

:class:`MuxCore` is the whole logic, plain Python so that it can be tested
in process; :mod:`aeroelastic_control.ros.mux_node` is the thin ROS adapter (the
only writer of ``/aeroelastic/flap_cmd``).

Rules, per control tick (one state sample, identified by its epoch, the
simulator's reset count, and its stamp):

* The command forwarded for a state is the active controller's candidate
  for that state, forwarded once, as soon as both the state and the
  candidate have arrived (in either order).
* A switch (:meth:`MuxCore.set_active`) takes effect at the next state not
  yet answered: the answer for a state is never mixed from two controllers.
  Unknown names are refused with a reason and nothing changes; so is a
  switch to a controller that is not answering: silent for each of the last
  ``watchdog_steps`` states *and* for ``timeout_s`` of wall time (a standby
  that lags a few states behind on a loaded machine still answers, a dead
  one does not). Before the first state every switch is accepted.
* Watchdog: when the active controller has not answered the current state
  within ``timeout_s`` of wall time, or has missed ``watchdog_steps``
  consecutive states, or answers with a non-finite value, the mux falls back
  to ``fallback`` (forwarding the fallback's answer for the current state if
  it has one) and records a :class:`MuxEvent`. Because every controller runs
  in hot standby, the fallback's answer is normally already there.
* Safe state: when the fallback fails too, the mux holds the last forwarded
  command (event ``hold``, counter :attr:`MuxCore.held`) for up to
  ``watchdog_steps`` states, each after the timeout, then answers every
  further state at once with zero flap (event ``safe``, :data:`ZERO_FLAP`
  in charge, counter :attr:`MuxCore.zero_flap`), so a run never waits a
  timeout per step nor holds a stale command for ever. It leaves the safe
  state at a switch to a controller that answers, or when the fallback
  answers again (event ``fallback``).
* Lockstep (``lockstep=True``, a scenario's ``timing: lockstep``): time is
  the simulator's, which waits for the answer to each state, so no answer
  is late by the wall clock and the watchdog counts steps only. A state is
  missed when the simulator has moved on without its answer (its own
  ``lockstep_timeout_s`` ran out: it held its last command and counted a
  miss, ``sim_misses``); ``watchdog_steps`` missed states in a row mean the
  fallback, and as many more missed by the fallback the safe state (event
  ``hold`` at the first of those; :attr:`MuxCore.held` stays 0, as the
  simulator held, not the mux). ``timeout_s`` and :meth:`MuxCore.on_tick`
  play no part there, so a lockstep run that the simulator never had to
  time out (``sim_misses`` 0) is the in-process run however loaded the
  machine.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

# ZERO_FLAP: the safe state's name in MuxCore.active and in the reports.
from aeroelastic_control.core.contract import MUX_ACTIVE_PARAMETER, ZERO_FLAP
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.validation import positive

RUNTIME_PARAMETERS = (MUX_ACTIVE_PARAMETER, "fallback_controller", "watchdog_steps", "watchdog_timeout_s")
"""Parameters :meth:`MuxCore.configure` can change while the mux runs."""

Key = tuple[int, int]
"""A state's identity: ``(epoch, stamp_ns)``; ordered as the simulator produces them."""


@dataclass(frozen=True)
class MuxEvent:
    """A change of the active controller, a hold, or a refused switch.

    Attributes
    ----------
    kind:
        ``"switch"`` (requested), ``"fallback"`` (watchdog, or the fallback
        answering again after the safe state), ``"hold"`` (the first of a
        stretch of held commands), ``"safe"`` (zero flap from this state on)
        or ``"refused"`` (a switch request that changed nothing).
    previous, active:
        Controller in charge before and after (the same for ``hold`` and ``refused``).
    stamp_ns:
        Stamp of the first state answered by ``active`` (for ``refused``: of the current state).
    reason:
        Human-readable cause (``"requested"``, ``"timeout"``, ``"missed 3 steps"``, ``"non-finite command"``, ...).
    requested:
        The controller a refused switch asked for (empty otherwise).
    """

    kind: str
    previous: str
    active: str
    stamp_ns: int
    reason: str
    requested: str = ""

    @property
    def changes_active(self) -> bool:
        """True when the controller in charge changed (what ``/aeroelastic/active_controller`` announces)."""
        return self.kind in ("switch", "fallback", "safe")

    def describe(self) -> str:
        """Text published on ``/aeroelastic/active_controller`` after a change.

        The active controller's name comes first so that a reader can always
        take the first word; fallbacks and the safe state say so in parentheses.
        """
        if self.kind == "fallback":
            return f"{self.active} (fallback from {self.previous}: {self.reason})"
        if self.kind == "safe":
            return f"{self.active} (safe state: {self.reason})"
        if self.kind == "refused":
            return f"{self.active} (switch to {self.requested} refused: {self.reason})"
        return self.active


def _check_steps(steps: Any) -> int:
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ConfigError(f"watchdog_steps must be an integer >= 1, got {steps!r}")
    return steps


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
        the fallback (>= 1); also the length of a hold before the safe state.
    timeout_s:
        Wall time, s, the active controller has to answer a state (> 0); not used in lockstep.
    lockstep:
        The simulator waits for each answer (``timing: lockstep``): the watchdog counts steps only
        (see the module docstring). False (realtime): the wall-clock timeout as well.

    Attributes
    ----------
    events:
        Changes of the controller in charge, and the start of each hold, in order.
    refusals:
        Refused switch requests (events of kind ``refused``), in order.
    fallbacks, forwarded, held, zero_flap, refused_switches:
        Counters: watchdog fallbacks, commands forwarded, states answered
        with a held command, states answered with zero flap in the safe
        state, switch requests refused.
    """

    def __init__(self, controllers: Sequence[str], active: str, fallback: str, *, watchdog_steps: int = 3,
                 timeout_s: float = 0.25, lockstep: bool = False) -> None:
        self.controllers = tuple(controllers)
        if not self.controllers:
            raise ConfigError("controllers: the mux needs at least one controller")
        if len(set(self.controllers)) != len(self.controllers):
            raise ConfigError(f"controllers: duplicate names in {list(self.controllers)}")
        if ZERO_FLAP in self.controllers:
            raise ConfigError(f"controllers: {ZERO_FLAP!r} is the name of the mux's safe state")
        self._check_name(active, "active_controller")
        self.active = active
        self.watchdog_steps = _check_steps(watchdog_steps)
        self.timeout_s = positive(timeout_s, "watchdog_timeout_s", "s")
        self.lockstep = bool(lockstep)
        self.set_fallback(fallback)
        self.events: list[MuxEvent] = []
        self.refusals: list[MuxEvent] = []
        self.fallbacks = 0
        self.forwarded = 0
        self.held = 0
        self.zero_flap = 0
        self.refused_switches = 0
        self._pending: str | None = None
        self._state: Key | None = None
        self._state_wall = 0.0
        self._now = 0.0
        self._answered: Key | None = None
        self._last_forwarded = 0.0
        self._candidates: dict[str, dict[Key, float]] = {c: {} for c in self.controllers}
        self._last_answer: dict[str, tuple[Key, float]] = {}
        self._recent: deque[Key] = deque(maxlen=self.watchdog_steps)
        self._missed = 0
        self._holding = 0
        self._safe_since: Key | None = None

    def _check_name(self, name: Any, what: str) -> None:
        if name not in self.controllers:
            raise ConfigError(f"{what}: unknown controller {name!r} (known: {', '.join(self.controllers)})")

    # ------------------------------------------------------------------ configuration
    def set_fallback(self, name: str) -> None:
        """Controller the watchdog falls back to; :class:`ConfigError` if unknown."""
        self._check_name(name, "fallback_controller")
        self.fallback = name

    def set_watchdog(self, steps: int | None = None, timeout_s: float | None = None) -> None:
        """Change the watchdog limits (None keeps a value); :class:`ConfigError` naming a bad one.

        Both are checked before either changes.
        """
        steps = _check_steps(steps) if steps is not None else self.watchdog_steps
        timeout_s = positive(timeout_s, "watchdog_timeout_s", "s") if timeout_s is not None else self.timeout_s
        self.watchdog_steps, self.timeout_s = steps, timeout_s
        self._recent = deque(self._recent, maxlen=steps)

    def configure(self, changes: Mapping[str, Any], wall_s: float | None = None) -> tuple[bool, str]:
        """Apply a parameter request as a whole: every change is checked first, then all are applied.

        ``changes`` maps names of :data:`RUNTIME_PARAMETERS` to values. Returns
        ``(accepted, reason)``; a refused request changes nothing (only
        :attr:`refused_switches` counts a refused switch).
        """
        try:
            for name, value in changes.items():
                if name == "watchdog_steps":
                    _check_steps(value)
                elif name == "watchdog_timeout_s":
                    positive(value, "watchdog_timeout_s", "s")
                elif name == "fallback_controller":
                    self._check_name(value, "fallback_controller")
                elif name == "active_controller":
                    if not isinstance(value, str):
                        raise ConfigError(f"active_controller must be a string, got {value!r}")
                elif name not in RUNTIME_PARAMETERS:
                    raise ConfigError(f"{name} cannot change at runtime")
        except ConfigError as exc:
            return False, str(exc)
        if "active_controller" in changes:
            reason = self._switch_refusal(changes["active_controller"], wall_s)
            if reason is not None:
                self._refuse(changes["active_controller"], reason)
                return False, reason
        self.set_watchdog(changes.get("watchdog_steps"), changes.get("watchdog_timeout_s"))
        if "fallback_controller" in changes:
            self.set_fallback(changes["fallback_controller"])
        if "active_controller" in changes:
            self._request(changes["active_controller"])
        return True, "accepted"

    # ------------------------------------------------------------------ requests
    def answering(self, name: str, wall_s: float | None = None) -> tuple[bool, str]:
        """Whether controller ``name`` answers states (see the module docstring); ``(yes, reason if not)``."""
        if self._state is None:
            return True, ""  # no state yet: nobody has had anything to answer
        last = self._last_answer.get(name)
        now = self._now if wall_s is None else wall_s
        if last is not None and (last[0] >= self._recent[0] or now - last[1] <= self.timeout_s):
            return True, ""
        since = f"since stamp {last[0][1]} ns" if last is not None else "any state"
        return False, f"{name} has not answered {since} (dead or not started?)"

    def _switch_refusal(self, name: Any, wall_s: float | None) -> str | None:
        if name not in self.controllers:
            return f"unknown controller {name!r}; known: {', '.join(self.controllers)}"
        if name == self.active:
            return None
        ok, reason = self.answering(name, wall_s)
        return None if ok else reason

    def _refuse(self, name: Any, reason: str) -> None:
        self.refused_switches += 1
        stamp = self._state[1] if self._state is not None else 0
        self.refusals.append(MuxEvent("refused", self.active, self.active, stamp, reason, requested=str(name)))

    def set_active(self, name: str, wall_s: float | None = None) -> tuple[bool, str]:
        """Request a switch; returns ``(accepted, reason)``. Takes effect at the next unanswered state."""
        reason = self._switch_refusal(name, wall_s)
        if reason is not None:
            self._refuse(name, reason)
            return False, reason
        self._request(name)
        return True, "accepted"

    def _request(self, name: str) -> None:
        self._pending = name
        if self._state is not None and self._answered != self._state:
            self._apply_pending(self._state)  # the current state is not answered yet: switch now

    def _apply_pending(self, key: Key) -> None:
        if self._pending is not None:
            if self._pending != self.active:
                self.events.append(MuxEvent("switch", self.active, self._pending, key[1], "requested"))
                self.active = self._pending
            self._pending = None
            self._missed = 0
            self._holding = 0

    def _fall_back(self, key: Key, reason: str) -> None:
        if self.active in (self.fallback, ZERO_FLAP):
            return
        self.events.append(MuxEvent("fallback", self.active, self.fallback, key[1], reason))
        self.active = self.fallback
        self.fallbacks += 1
        self._missed = 0

    # ------------------------------------------------------------------ inputs
    def on_state(self, stamp_ns: int, wall_s: float, epoch: int = 0) -> list[tuple[int, float]]:
        """A new state sample arrived; returns the commands to forward now."""
        key = (epoch, stamp_ns)
        self._now = wall_s
        if self._state is not None and self._answered != self._state:
            self._missed += 1  # the previous state went unanswered by the active controller
            if self.lockstep:
                self._simulator_held(self._state)
        self._state = key
        self._state_wall = wall_s
        self._recent.append(key)
        # Forget candidates for states older than the current one.
        for table in self._candidates.values():
            for k in [k for k in table if k < key]:
                del table[k]
        if self.active != ZERO_FLAP and self._holding >= self.watchdog_steps and \
                key not in self._candidates.get(self.active, {}) and self._pending is None:
            self.events.append(MuxEvent("safe", self.active, ZERO_FLAP, stamp_ns,
                                        f"fallback {self.fallback} not answering"))
            self.active = ZERO_FLAP
            self._safe_since = key
        if self.active == ZERO_FLAP:
            return self._on_state_safe(key)
        self._apply_pending(key)
        if self._missed >= self.watchdog_steps:
            self._fall_back(key, f"missed {self._missed} steps")
        return self._try_forward()

    def _simulator_held(self, key: Key) -> None:
        """Lockstep: the simulator moved on without an answer to state ``key`` (it held its last command).
        With the fallback in charge, that counts towards the safe state as a hold does in realtime."""
        if self.active != self.fallback:
            return
        self._holding += 1
        if self._holding == 1:
            self.events.append(MuxEvent("hold", self.active, self.active, key[1],
                                        f"no answer from {self.active} (the simulator held)"))

    def _on_state_safe(self, key: Key) -> list[tuple[int, float]]:
        """Safe state: leave it for a requested switch or a fallback that answers again, else zero flap now."""
        self._missed = 0
        if self._pending is not None:
            self._apply_pending(key)
            return self._try_forward()
        last = self._last_answer.get(self.fallback)
        if last is not None and self._safe_since is not None and last[0] >= self._safe_since:
            self.events.append(MuxEvent("fallback", ZERO_FLAP, self.fallback, key[1],
                                        f"{self.fallback} answering again"))
            self.active = self.fallback
            self.fallbacks += 1
            self._holding = 0
            self._safe_since = None
            return self._try_forward()
        self.zero_flap += 1
        return self._forward(key, 0.0)

    def on_candidate(self, name: str, stamp_ns: int, beta: float | None, epoch: int = 0,
                     wall_s: float | None = None) -> list[tuple[int, float]]:
        """Controller ``name`` answered state ``(epoch, stamp_ns)`` with ``beta`` (rad; None or NaN = invalid)."""
        if name not in self._candidates:
            return []
        key = (epoch, stamp_ns)
        if wall_s is not None:
            self._now = wall_s
        if beta is None or not math.isfinite(beta):
            if name == self.active and (self._state is None or key >= self._state):
                self._fall_back(key if self._state is None else self._state, "non-finite command")
                return self._try_forward()
            return []
        self._last_answer[name] = (key, self._now)
        if self._state is not None and key < self._state:
            return []  # late answer to a state already superseded
        self._candidates[name][key] = float(beta)
        return self._try_forward()

    def on_tick(self, wall_s: float) -> list[tuple[int, float]]:
        """Periodic wall-clock check of the watchdog timeout (realtime only: in lockstep nothing is late)."""
        self._now = wall_s
        key = self._state
        if key is None or self._answered == key or self.lockstep:
            return []
        if wall_s - self._state_wall < self.timeout_s:
            return []
        if self.active != self.fallback:
            self._fall_back(key, "timeout")
            out = self._try_forward()
            if out:
                return out
        # The fallback has not answered either: hold the last command (then, after watchdog_steps
        # such states, the safe state takes over) so that the plant never waits for ever.
        self.held += 1
        self._holding += 1
        if self._holding == 1:
            self.events.append(MuxEvent("hold", self.active, self.active, key[1],
                                        f"no answer from {self.active}"))
        return self._forward(key, self._last_forwarded)

    def poll(self) -> list[tuple[int, float]]:
        """Commands that can be forwarded now (call after :meth:`set_active`)."""
        return self._try_forward()

    def _try_forward(self) -> list[tuple[int, float]]:
        key = self._state
        if key is None or self._answered == key or self.active == ZERO_FLAP:
            return []
        beta = self._candidates[self.active].get(key)
        if beta is None:
            return []
        self._missed = 0
        self._holding = 0
        return self._forward(key, beta)

    def _forward(self, key: Key, beta: float) -> list[tuple[int, float]]:
        self._answered = key
        self._last_forwarded = beta
        self.forwarded += 1
        return [(key[1], beta)]
