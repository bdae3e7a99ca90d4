"""Gust preview for the Volterra MPC: the known gust ahead in the prediction (docs/gust.md).

A vertical gust ``w_g`` is the plant's second input (``x' = A x + B beta + G w_g``,
:attr:`aeroelastic_sim.model.AeroelasticPlant.G`). With the gust ahead known (an upstream vane or lidar; in
a run, the scenario's ``disturbance`` handed to the controller as a function of time), the prediction
gains the gust's response: with ``kernels: exact`` it is the plant's response to the second input (added to
the order-1 response, so the orders 2-3 spring terms see it too); with identified kernels, which have no
gust kernel, it is the exact linear gust response of the design plant's linearisation (added to the
prediction; an approximation of the same order as the kernels' own).

:class:`GustResponse` is that linear response: outputs (pitch, plunge) at samples 1..N from the gust at
samples 0..N, the gust taken piecewise linear between samples (first-order hold: exact for a
piecewise-linear gust, error O(dt^2) otherwise). :class:`GustPreviewer` puts it into a controller's
prediction before each solve.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Callable

import numpy as np
import scipy.linalg

from aeroelastic_control.core.units import DEG, MM
from volterra_mpc.predictor import Prediction

#: Airspeed change (m/s) past which the gust response is rebuilt for the controller's plant.
REBUILD_M_S = 0.05


class GustResponse:
    """Linear response of (pitch rad, plunge m) at samples 1..N to the gust (m/s) at samples 0..N, from rest.

    Parameters
    ----------
    plant:
        The design plant (its ``A`` and gust input ``G``).
    dt:
        Step, s.
    horizon_steps:
        N.
    """

    def __init__(self, plant: Any, dt: float, horizon_steps: int) -> None:
        N = int(horizon_steps)
        self.airspeed, self.horizon_steps = float(plant.airspeed), N
        M = np.zeros((6, 6))
        M[:4, :4], M[:4, 4], M[4, 5] = np.asarray(plant.A, float), np.asarray(plant.G, float).ravel(), 1.0
        E = scipy.linalg.expm(M * dt)
        Ad, start, ramp = E[:4, :4], E[:4, 4], E[:4, 5] / dt
        C = np.array([[0.0, 1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]])  # pitch, plunge
        m0, m1 = np.empty((2, N)), np.empty((2, N))
        g0, g1 = start - ramp, ramp  # x_{k+1} = Ad x_k + g0 w_k + g1 w_{k+1}
        for i in range(N):
            m0[:, i], m1[:, i] = C @ g0, C @ g1
            g0, g1 = Ad @ g0, Ad @ g1
        self._m0, self._m1 = m0, m1

    def __call__(self, gust: np.ndarray) -> np.ndarray:
        """(2, N): pitch (rad) and plunge (m) at samples 1..N for the gust at samples 0..N (m/s)."""
        N = self.horizon_steps
        w = np.asarray(gust, dtype=float)
        out = np.empty((2, N))
        for o in range(2):
            out[o] = np.convolve(self._m0[o], w[:N])[:N] + np.convolve(self._m1[o], w[1:N + 1])[:N]
        return out


class _OffsetContext:
    """A prediction context with an additive, plan-independent output offset (any other model)."""

    def __init__(self, inner: Any, offset: np.ndarray) -> None:
        self.inner, self.offset = inner, offset

    def evaluate(self, nodes: np.ndarray) -> Prediction:
        p = self.inner.evaluate(nodes)
        return Prediction(p.pitch + self.offset[0], p.plunge + self.offset[1], p.d_pitch, p.d_plunge)


def with_offset(ctx: Any, offset: np.ndarray) -> Any:
    """``ctx`` with the gust response ``offset`` (2, N) added to its order-1 part.

    The exact expansion's context (its free response ``free``, samples 0..N, feeds the orders 2-3 terms)
    and the kernel model's (``free_response``, samples 1..N) take it in their free response; any other
    context gets it added to its prediction, or to that of the context it wraps (``inner``: the servo model's)."""
    inner = getattr(ctx, "inner", None)
    if inner is not None and hasattr(inner, "evaluate"):
        ctx.inner = with_offset(inner, offset)
        return ctx
    free = getattr(ctx, "free", None)
    if isinstance(free, np.ndarray) and free.shape == (2, offset.shape[1] + 1):
        ctx.free = free.copy()
        ctx.free[:, 1:] += offset
        return ctx
    free_response = getattr(ctx, "free_response", None)
    if isinstance(free_response, np.ndarray) and free_response.shape == offset.shape:
        ctx.free_response = free_response + offset
        return ctx
    return _OffsetContext(ctx, offset)


class PreviewModel:
    """A prediction model whose ``prepare`` adds the current gust response; everything else is the model's."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.offset: np.ndarray | None = None

    def __getattr__(self, name: str) -> Any:
        if name == "inner":  # not set yet (a copy being built): no recursion
            raise AttributeError(name)
        return getattr(self.inner, name)

    def prepare(self, x0: np.ndarray) -> Any:
        ctx = self.inner.prepare(x0)
        return ctx if self.offset is None else with_offset(ctx, self.offset)


class GustPreviewer:
    """The gust ahead, put into a :class:`volterra_mpc.controller.VolterraMPC`'s prediction before a solve.

    Parameters
    ----------
    preview:
        ``preview(t)``: the gust velocity (m/s) at time t (s) of the run.
    """

    def __init__(self, preview: Callable[[float], float]) -> None:
        self.preview = preview
        self._response: GustResponse | None = None
        self._still: Any = None  # the controller's order-1 table in still air
        self._mine: Any = None  # the table with the gust, last put in place

    def gust_ahead(self, t: float, dt: float, steps: int) -> np.ndarray:
        """The gust at samples 0..steps from time ``t`` (s), m/s."""
        return np.array([self.preview(t + j * dt) for j in range(steps + 1)])

    def response(self, plant: Any, dt: float, steps: int) -> GustResponse:
        """The gust response of ``plant`` over ``steps`` (rebuilt when the airspeed or the horizon changes)."""
        r = self._response
        if r is None or r.horizon_steps != steps or abs(r.airspeed - float(plant.airspeed)) > REBUILD_M_S:
            r = self._response = GustResponse(plant, dt, steps)
        return r

    def apply(self, controller: Any, t: float) -> np.ndarray:
        """Put the response to the gust ahead of time ``t`` into ``controller``'s prediction; returns it (2, N)."""
        s = controller.settings
        N = s.horizon_steps
        offset = self.response(controller.plant, s.dt, N)(self.gust_ahead(t, s.dt, N))
        linear = controller._linear
        if linear is not None:  # order 1: the fixed tables, with the gust in the prediction at rest
            if linear is not self._mine:
                self._still = linear
            self._mine = replace(self._still, pitch_at_rest=self._still.pitch_at_rest + offset[0] * DEG,
                                 plunge_at_rest=self._still.plunge_at_rest + offset[1] * MM)
            controller._linear = self._mine
        else:
            if not isinstance(controller.model, PreviewModel):
                controller.model = PreviewModel(controller.model)
            controller.model.offset = offset
        return offset
