"""The one small interface every controller core implements.

The in-process runner and the generic ROS controller node both drive a
controller only through this interface, so neither knows which controller
it holds. Controllers are plain Python: no ROS imports.

Life cycle::

    c = SomeController(...)              # configuration validated here
    c.reset(state, t)                    # before the first update
    beta = c.update(t, state, reference) # one call per control step, rad
    c.observe_applied(beta_applied)      # the flap the actuator really applied
    c.last_solve                         # SolveInfo of the last update

``observe_applied`` is how a controller in hot standby follows the flap that
another controller commanded, so that a switch to it is bumpless.

Optional: ``c.set_airspeed(U)`` (m/s). A controller that has it follows a
changing flight condition: the in-process runner and the controller node call
it, through :class:`AirspeedFollower`, before the update of every state whose
step is taken at another airspeed than the last one told (at most once per
step; the order is ``observe_applied`` of step k-1, ``set_airspeed`` of step
k, ``update`` of state k). A controller without it is not told, and keeps the
model it was built with.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Protocol, Sequence, runtime_checkable

import numpy as np

from aeroelastic_control.core.errors import ConfigError


@dataclass(frozen=True)
class SolveInfo:
    """What a controller reports about its last update.

    Attributes
    ----------
    time_s:
        Wall time of the update, s (None before the first).
    status:
        ``"ok"`` or a short machine-readable reason (``"fallback_shifted_plan"``,
        ``"invalid_state"``, ...): anything but ``"ok"`` means the command is a
        safe substitute, not the controller's regular answer.
    iterations:
        Solver iterations (0 for explicit laws).
    detail:
        Free-form extra information (solver status text, cost, ...).
    """

    time_s: float | None = None
    status: str = "ok"
    iterations: int = 0
    detail: Mapping[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"


@runtime_checkable
class Controller(Protocol):
    """Interface of a controller core. All quantities SI (rad, rad/s, m, s)."""

    dt: float
    """Control step, s."""

    def reset(self, state: Sequence[float], t: float = 0.0) -> None:
        """Restart from ``state`` ([h, alpha, hdot, alphadot]) at time ``t`` (flap 0 applied)."""

    def update(self, t: float, state: Sequence[float], reference: float) -> float:
        """Flap command (rad) for measured ``state`` at time ``t`` and pitch reference (rad)."""

    def observe_applied(self, flap: float) -> None:
        """The flap (rad) actually applied over the step that follows the last update."""

    @property
    def last_solve(self) -> SolveInfo:
        """Report of the last :meth:`update`."""


class AirspeedFollower:
    """Tells a controller the plant's airspeed when it changes (see the module docstring).

    Parameters
    ----------
    airspeed:
        The airspeed (m/s) the controller was built for.
    """

    def __init__(self, airspeed: float) -> None:
        self.airspeed = float(airspeed)
        """The airspeed last told (or built for), m/s."""

    def set_if_changed(self, controller: Any, airspeed: float) -> bool:
        """Call ``controller.set_airspeed(airspeed)`` if ``airspeed`` differs from the last one told and the
        controller has that method; returns whether the airspeed changed."""
        if airspeed == self.airspeed:
            return False
        setter = getattr(controller, "set_airspeed", None)
        if setter is not None:
            setter(float(airspeed))  # an error leaves the airspeed last told as it was
        self.airspeed = float(airspeed)
        return True


class StepSchedule:
    """A value a controller node uses for the state of step k: the airspeed it tells its controller, the pitch
    reference it answers with.

    By default the scenario's own: ``at_step(k)`` (its airspeed profile or constant airspeed; its reference
    steps), known from the state's stamp alone, so it is exact whatever the order in which the latched topic's
    messages (``/aeroelastic/airspeed``, ``/aeroelastic/pitch_ref``) and the states arrive, and whatever a hot
    standby's lag (it answers state k after the value of a later step has arrived): equal to the in-process
    run's. A value from the topic (or the node's parameter) that the scenario never gives at any step
    (``is_scheduled(value)`` false: the simulator's ``airspeed`` parameter was changed at runtime, a user
    published a reference, the node runs without the simulator's scenario) is an override: from then on every
    state is answered with the latest value received (from the next state answered, so not step-exact).

    Parameters
    ----------
    at_step:
        The scenario's value of step k.
    is_scheduled:
        Whether a value is the scenario's at some step.
    """

    def __init__(self, at_step: Callable[[int], float], is_scheduled: Callable[[float], bool]) -> None:
        self._at_step = at_step
        self._is_scheduled = is_scheduled
        self.override: float | None = None
        """The overriding value (None: the scenario's)."""

    def offer(self, value: float) -> bool:
        """A value from the topic; returns whether it overrides (or keeps overriding) the scenario's."""
        if self.override is None and self._is_scheduled(value):
            return False
        self.override = float(value)
        return True

    def at_step(self, k: int) -> float:
        """The value to use for the state of step ``k``."""
        return self.override if self.override is not None else self._at_step(k)


def finite_vector(values: Sequence[float] | np.ndarray, n: int) -> np.ndarray | None:
    """``values`` as a float array of ``n``, or None when they are malformed or not all finite."""
    try:
        arr = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return None
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        return None
    return arr


def check_state(state: Sequence[float] | np.ndarray) -> np.ndarray | None:
    """The state as a float array of 4, or None when it is malformed or not finite.

    Controllers use this to turn bad measurements into a held safe command
    with status ``"invalid_state"`` rather than an exception in the loop.
    """
    return finite_vector(state, 4)


class BaseController:
    """Helpers shared by controller cores: timing, the applied flap, safe holds.

    Subclasses implement :meth:`_reset` and :meth:`_compute` (the latter
    returns ``(flap_rad, status, iterations, detail)``). The base class
    validates the measured state, times the update, replaces a non-finite
    answer by the last applied flap and records :class:`SolveInfo`.
    """

    def __init__(self, dt: float) -> None:
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
            raise ConfigError(f"dt must be finite and > 0 s, got {dt!r}")
        self.dt = float(dt)
        self.applied = 0.0
        self._last = SolveInfo()

    @property
    def last_solve(self) -> SolveInfo:
        return self._last

    def reset(self, state: Sequence[float], t: float = 0.0) -> None:
        self.applied = 0.0
        self._last = SolveInfo()
        self._reset(np.asarray(state, dtype=float), float(t))

    def observe_applied(self, flap: float) -> None:
        if math.isfinite(flap):
            self.applied = float(flap)

    def update(self, t: float, state: Sequence[float], reference: float) -> float:
        start = time.perf_counter()
        x = check_state(state)
        if x is None or not math.isfinite(reference):
            self._last = SolveInfo(time.perf_counter() - start, "invalid_state", 0,
                                   {"reason": "state or reference not finite or not 4 values"})
            return self.applied
        beta, status, iterations, detail = self._compute(float(t), x, float(reference))
        if not math.isfinite(beta):
            beta, status = self.applied, "non_finite_output"
        self._last = SolveInfo(time.perf_counter() - start, status, iterations, detail)
        return float(beta)

    def _reset(self, state: np.ndarray, t: float) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def _compute(self, t: float, state: np.ndarray, reference: float) -> tuple[float, str, int, dict]:
        raise NotImplementedError  # pragma: no cover - interface


#: A factory builds a controller from its scenario options. Arguments:
#: ``(options, context)`` where ``context`` is a :class:`ControllerContext`.
ControllerFactory = Callable[[Mapping[str, Any], "ControllerContext"], Controller]


@dataclass(frozen=True)
class ControllerContext:
    """What a controller factory may use from the scenario besides its own options.

    Attributes
    ----------
    plant:
        The design model: an :class:`aeroelastic_sim.model.AeroelasticPlant`
        at the scenario's airspeed, with the scenario's parameters.
    dt:
        Control step, s.
    flap_limit:
        Flap saturation, rad.
    flap_rate_limit:
        Flap rate limit, rad/s, or None.
    path:
        Dotted scenario path of the controller's options (for error messages),
        e.g. ``"controllers.lqr"``.
    base_dir:
        Directory that relative file names in options are resolved against.
    flap_lag:
        The servo's first-order lag time constant, s (0: none; docs/actuator.md).
    flap_delay_steps:
        The flap command's transport delay, whole steps (0: none).
    realtime:
        The run is paced by the wall clock (a ``timing: realtime`` ROS run): only then may a
        controller cut its work at a wall-time budget (the MPC's ``time_limit``). False (in
        process, lockstep): its answers must not depend on the machine's load.
    simulated_plant:
        The plant the simulator integrates (``plant.aerodynamics``): ``plant`` itself on the quasi-steady
        plant, an :class:`aeroelastic_sim.unsteady.UnsteadyPlant` on the unsteady one; None: ``plant``.
    """

    plant: Any
    dt: float
    flap_limit: float
    flap_rate_limit: float | None
    path: str
    base_dir: str = "."
    flap_lag: float = 0.0
    flap_delay_steps: int = 0
    realtime: bool = False
    simulated_plant: Any = None
