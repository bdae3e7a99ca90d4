"""Offset-free tracking for the Volterra MPC: a disturbance state estimated from the prediction error.

The standard offset-free formulation (Muske & Badgwell 2002, Pannocchia & Rawlings 2003): the model
is augmented by a constant disturbance ``d``, an estimator keeps ``d`` such that the model predicts
what the plant did, and the MPC predicts with ``d`` held over its horizon. At a steady state of the
closed loop the estimator's innovation is zero, so the augmented model holds the measured state still
under the applied flap, and the MPC (which weighs the pitch error only) sees no reason to move: the
steady pitch is the reference, whatever the model error that ``d`` absorbs. Unlike integral action
(``integral``: a reference shift by the integrated error), ``d`` only grows when the *model* is wrong,
not while the pitch is still on its way to the reference, so the transient is the nominal MPC's.

The disturbance. ``d = (F, M)``: a constant generalised force on the plunge equation (N, along +h)
and moment on the pitch equation (N m, along +alpha), ``x' = A x + B beta + E d`` with
``E = [0; mass^-1]``: two disturbances for the two measured outputs (pitch and plunge), so that a
zero innovation pins both accelerations (the linear plant's steady state is then exact, whatever
constant force and moment a gust, a flap bias or the nonlinear spring add). Its effect on the
prediction, ``R(n) d`` at samples ``n = 1..N`` (pitch rad, plunge m, from rest, ``d`` held), is the
design plant's linear response (:class:`DisturbanceResponse`), added to the Volterra prediction as the
gust preview adds the gust's (:func:`volterra_mpc.gust_preview.with_offset`; with ``kernels: exact``
it enters the free response, so the orders 2-3 spring terms see it).

The estimator. Each update sees the state it is given (measured or estimated: it never looks at the
plant) and remembers the last ``window`` steps: the state at the window's start and the flaps
actually applied since (:meth:`DisturbanceEstimator.observe`). The prediction model itself, over the
window with one node per step (:func:`window_model`), predicts the pitch and plunge of every sample
of the window from that start and those flaps, plus ``R d`` with the current estimate; the
prediction error ``e`` (pitch in deg, plunge in mm: the cost's units) gives the least-squares
correction ``delta = argmin |e - R_w delta|^2`` and the estimate moves by a share of it::

    d <- d + (1 - exp(-dt / time_constant)) * delta

a first-order filter of the window's least-squares disturbance with time constant ``time_constant``.
The flaps are those the plant was given (also while another controller is in charge: the estimate
stays warm in hot standby). A gap in the updates (a rejected, non-finite state) restarts the window;
the estimate is kept.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.units import DEG, MM
from aeroelastic_control.core.validation import check_keys, number
from aeroelastic_sim.model import load_input, zoh
from volterra_mpc.gust_preview import with_offset

#: Output scales of the least-squares fit: pitch rad -> deg, plunge m -> mm (the MPC cost's units).
OUTPUT_SCALE = np.array([DEG, MM])


@dataclass(frozen=True)
class OffsetFreeSettings:
    """Settings of the disturbance estimator (the MPC's ``offset_free:`` option); validated on construction."""

    time_constant: float = 0.2
    """Time constant of the estimate's first-order filter, s (> 0): how fast it follows a new disturbance."""
    window: float = 0.2
    """Length of the prediction-error window, s (a whole number of steps, at most the horizon)."""
    path: str = field(default="volterra_mpc.offset_free", compare=False, repr=False)
    """Dotted option path that error messages start with (``controllers.<name>.offset_free``)."""

    def __post_init__(self) -> None:
        p = self.path
        object.__setattr__(self, "time_constant", number(self.time_constant, f"{p}.time_constant", greater=0.0))
        object.__setattr__(self, "window", number(self.window, f"{p}.window", greater=0.0))

    @classmethod
    def from_option(cls, value: Any, path: str) -> "OffsetFreeSettings | None":
        """The ``offset_free`` option: ``true`` (the defaults), ``false`` / null (off, None), or a mapping of
        :data:`OFFSET_FREE_KEYS`; errors name ``path`` (``controllers.<name>.offset_free``)."""
        if value is None or value is False or isinstance(value, OffsetFreeSettings):
            return value or None
        if value is True:
            return cls(path=path)
        if isinstance(value, Mapping):
            return cls(**dict(check_keys(value, path, OFFSET_FREE_KEYS)), path=path)
        raise ConfigError(f"{path}: expected true, false or a mapping of {', '.join(OFFSET_FREE_KEYS)}, "
                          f"got {value!r}")

    def window_steps(self, dt: float, horizon_steps: int) -> int:
        """The window in steps of ``dt``: a whole number >= 1, at most ``horizon_steps``."""
        n = int(round(self.window / dt))
        if n < 1 or abs(n * dt - self.window) > 1e-6 * max(1.0, self.window):
            raise ConfigError(f"{self.path}.window: {self.window} s is not a whole number (>= 1) of steps of "
                              f"dt = {dt} s")
        if n > horizon_steps:
            raise ConfigError(f"{self.path}.window: {self.window:g} s exceeds the horizon "
                              f"({horizon_steps * dt:g} s)")
        return n


#: Keys of the ``offset_free:`` mapping: the fields of :class:`OffsetFreeSettings` but the path.
OFFSET_FREE_KEYS: tuple[str, ...] = ("time_constant", "window")


class DisturbanceResponse:
    """``R`` (2, N, 2): pitch (rad) and plunge (m) at samples 1..N per unit of each disturbance held from rest.

    The design plant's linearisation, zero-order hold (exact for a constant disturbance).
    """

    def __init__(self, plant: Any, dt: float, steps: int) -> None:
        Ad, Ed = zoh(plant.A, load_input(plant.params), dt)  # per N of plunge force, per N m of pitch moment
        x = np.zeros((4, 2))
        R = np.empty((2, int(steps), 2))
        for n in range(int(steps)):
            x = Ad @ x + Ed
            R[0, n], R[1, n] = x[1], x[0]  # outputs in (pitch, plunge) order
        self.airspeed = float(plant.airspeed)
        self.R = R

    def offset(self, d: np.ndarray, steps: int | None = None) -> np.ndarray:
        """(2, steps): pitch (rad) and plunge (m) at samples 1..steps for the disturbance ``d`` (N, N m)."""
        R = self.R if steps is None else self.R[:, :steps]
        return R @ np.asarray(d, dtype=float)


def window_interpolation(steps: int) -> np.ndarray:
    """One node per step over ``steps`` (identity, with the end row): the flap applied is the plan."""
    P = np.zeros((steps + 1, steps + 1))
    P[np.arange(steps + 1), np.arange(steps + 1)] = 1.0
    return P


class DisturbanceEstimator:
    """The disturbance state ``d = (F N, M N m)`` of the offset-free formulation (see the module docstring).

    Parameters
    ----------
    settings:
        :class:`OffsetFreeSettings`.
    dt:
        Control step, s.
    window_steps:
        The window in steps (:meth:`OffsetFreeSettings.window_steps`).
    """

    def __init__(self, settings: OffsetFreeSettings, dt: float, window_steps: int) -> None:
        self.settings = settings
        self.dt = float(dt)
        self.window_steps = int(window_steps)
        self.gain = 1.0 - math.exp(-self.dt / settings.time_constant)
        self.model: Any = None
        self.response: DisturbanceResponse | None = None
        self._solve_map: np.ndarray | None = None
        self.reset()

    def reset(self) -> None:
        """Forget the window and the estimate (a new run)."""
        self.estimate = np.zeros(2)
        """Current disturbance: plunge force N, pitch moment N m."""
        self.innovation_rms = float("nan")
        """RMS of the last window's prediction error with the estimate before the update (pitch deg, plunge mm)."""
        self._window: deque[tuple[np.ndarray, float]] = deque(maxlen=self.window_steps)
        self._last: tuple[float, np.ndarray] | None = None  # (t, state) of the last update

    def set_model(self, model: Any, response: DisturbanceResponse) -> None:
        """The prediction model over the window (:func:`window_model`) and the disturbance's response over the
        horizon (its first ``window`` samples are the window's); the window and the estimate are kept."""
        w = self.window_steps
        self.model, self.response = model, response
        Rw = (response.R[:, :w, :] * OUTPUT_SCALE[:, None, None]).reshape(2 * w, 2)
        self._solve_map = np.linalg.pinv(Rw)  # least squares: (2, 2w)

    def follow(self, model: Any, settings: Any, plant: Any, build: Callable[..., Any],
               response: DisturbanceResponse | None = None) -> None:
        """Follow the MPC's prediction model ``model`` (new kernels, a new airspeed): the window model is its
        kernels (or the exact expansion of ``plant``) over the window, one node per step, not through the servo
        (it is fed the flaps applied), built by ``build`` (:func:`volterra_mpc.models.prediction_model`) with
        ``settings``; when only the kernels changed (same bases), they are swapped into the current one.
        ``response``: the disturbance's response over the new horizon (None: kept)."""
        kernels = getattr(model, "kernels", None)
        old = self.model
        if response is None and kernels is not None and hasattr(old, "with_kernels"):
            try:
                self.set_model(old.with_kernels(kernels), self.response)
                return
            except ConfigError:  # other bases: build it again
                pass
        window = window_interpolation(self.window_steps)
        self.set_model(build(settings, plant, interpolation=window, kernels=kernels), response or self.response)

    def observe(self, t: float, state: np.ndarray, applied_flap: float) -> None:
        """The state of the update at ``t`` (s) and the flap applied over the step before it (rad); when the
        window is full, the estimate moves toward the window's least-squares disturbance."""
        last = self._last
        if last is not None and abs(t - last[0] - self.dt) <= 1e-6 * self.dt and math.isfinite(applied_flap):
            self._window.append((last[1], float(applied_flap)))
        elif last is not None:
            self._window.clear()  # a gap (or a restart): the window starts again from this state
        self._last = (float(t), np.array(state, dtype=float))
        if len(self._window) == self.window_steps and self.model is not None:
            self._update(state)

    def _update(self, state: np.ndarray) -> None:
        w = self.window_steps
        start = self._window[0][0]
        flaps = np.array([u for _, u in self._window] + [self._window[-1][1]])
        measured = np.array([[s[1], s[0]] for s, _ in list(self._window)[1:]] + [[state[1], state[0]]]).T
        assert self.response is not None and self._solve_map is not None
        ctx = with_offset(self.model.prepare(start), self.response.offset(self.estimate, w))
        with np.errstate(over="ignore", invalid="ignore"):
            p = ctx.evaluate(flaps)
            error = (measured - np.vstack([p.pitch, p.plunge])) * OUTPUT_SCALE[:, None]
        if not np.all(np.isfinite(error)):
            return  # a prediction that blew up: keep the last estimate
        self.innovation_rms = float(np.sqrt(np.mean(error ** 2)))
        self.estimate = self.estimate + self.gain * (self._solve_map @ error.reshape(-1))

    def offset(self, steps: int) -> np.ndarray:
        """(2, steps): the current estimate's pitch (rad) and plunge (m) over the horizon, samples 1..steps."""
        assert self.response is not None
        return self.response.offset(self.estimate, steps)

    def diagnostics(self) -> dict[str, float]:
        """The estimate and the last innovation, for the controller's status detail."""
        return {"disturbance_force_n": float(self.estimate[0]), "disturbance_moment_nm": float(self.estimate[1]),
                "disturbance_innovation_rms": self.innovation_rms}
