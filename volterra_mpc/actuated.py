"""The MPC's prediction through the flap servo's lag and transport delay (docs/actuator.md).

With ``actuator_model`` on (the default when the plant has a lag or a delay), the plan is the *command*
and the Volterra model's input is the flap the servo makes of it. The chain is the simulator's
(:class:`aeroelastic_control.core.actuator.ActuatorDynamics`): the command of step ``k - d`` becomes
the servo's reference ``r_k`` (the rate limit and saturation act on it, so the plan's own flap and
rate constraints are the plant's, shifted by the delay), and the flap follows ``r_k`` through the
first-order lag. The kernels (exact or identified) are from the flap held over a step to the outputs;
the model's input is the flap's *step average* (what the simulator reports as applied), a linear
function of the references and the lag's starting flap::

    avg = W @ r + w0 * beta_0,   r_j = pending[j] (j < d),  r_j = plan[j - d] (j >= d)

so the input is affine in the nodes: ``avg = (W S P) nodes + W E pending + w0 beta_0``. The known part
is carried by ``d + 1`` extra, pinned "nodes" whose interpolation columns are ``W E`` and ``w0``: the
prediction model is built once on the augmented interpolation ``[W S P, W E, w0]`` (the filtering of the
bases, the expensive part, happens once), and every solve evaluates it at ``[nodes, pending, beta_0]``,
keeping the Jacobian's plan columns. Cross terms of orders 2-3 between the known and the planned input
are therefore exact in the model. Replacing the flap's shape within a step by its average is the one
approximation (the plant sees the exponential; its first moment within a step is what is dropped).

:class:`aeroelastic_control.core.actuator.ServoTracker` follows the servo's state from the flaps the simulator reports: the reference of
each step is recovered from the reported average and the lag's flap at its start (exact: the lag is
linear), and the pending commands are the controller's own last ``d`` commands.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from aeroelastic_control.core.actuator import ActuatorDynamics
from volterra_mpc.models import PredictionModel, plan_interpolation, prediction_model
from volterra_mpc.predictor import Prediction
from volterra_mpc.settings import MPCSettings

def augmented_interpolation(P: np.ndarray, dynamics: ActuatorDynamics, dt: float) -> np.ndarray:
    """``[W S P, W E, w0]`` (see the module docstring): the step-average flap at steps 0..N-1 per node, per
    pending command and per unit of the lag's starting flap; shape (N + 1, n_nodes + d + 1), row N a copy
    of row N - 1 (the models use rows 0..N-1)."""
    N, n = P.shape[0] - 1, P.shape[1]
    d = min(dynamics.delay_steps, N)
    W, w0 = dynamics.average_weights(dt, N)
    shifted = np.zeros((N, n))
    shifted[d:] = P[:N - d]
    pending = np.zeros((N, dynamics.delay_steps))
    pending[np.arange(d), np.arange(d)] = 1.0
    rows = np.hstack([W @ shifted, W @ pending, w0[:, None]])
    return np.vstack([rows, rows[-1:]])


class ActuatedModel:
    """A prediction model whose input is the command, through the servo (see the module docstring).

    Parameters
    ----------
    settings:
        The MPC settings (horizon, nodes, step, lag and delay).
    plant:
        The design plant (for ``kernels: exact``).
    kernels:
        The kernel set in force (None: the settings' file or the exact expansion).
    """

    def __init__(self, settings: MPCSettings, plant: Any, kernels: Any = None) -> None:
        self.dynamics = ActuatorDynamics(settings.flap_lag, settings.flap_delay_steps)
        P = augmented_interpolation(plan_interpolation(settings), self.dynamics, settings.dt)
        self.inner = prediction_model(settings, plant, interpolation=P, kernels=kernels)
        self.order = self.inner.order
        self.horizon_steps = self.inner.horizon_steps
        self.n_nodes = settings.n_nodes
        self.kernels = getattr(self.inner, "kernels", None)
        self._known = np.zeros(self.dynamics.delay_steps + 1)

    def set_actuator_state(self, pending: Any, flap: float) -> None:
        """The servo at the next solve: the pending commands (the references of steps 0..d-1, rad, oldest
        first) and the lagged flap now (rad)."""
        known = np.empty(self.dynamics.delay_steps + 1)
        known[:-1] = list(pending)
        known[-1] = flap
        self._known = known

    def prepare(self, x0: np.ndarray) -> "_ActuatedContext":
        return _ActuatedContext(self.inner.prepare(x0), self._known.copy(), self.n_nodes)


class _ActuatedContext:
    """:class:`ActuatedModel` at one measured state and servo state."""

    def __init__(self, inner: Any, known: np.ndarray, n_nodes: int) -> None:
        self.inner = inner
        self.known = known
        self.n = n_nodes

    def evaluate(self, nodes: np.ndarray) -> Prediction:
        p = self.inner.evaluate(np.concatenate([np.asarray(nodes, dtype=float), self.known]))
        n = self.n
        return Prediction(p.pitch, p.plunge, p.d_pitch[:, :n], p.d_plunge[:, :n])


def model_for(settings: MPCSettings, plant: Any, kernels: Any = None) -> PredictionModel:
    """The prediction model of ``settings``: through the servo (:class:`ActuatedModel`) when
    ``settings.actuated``, else :func:`volterra_mpc.models.prediction_model` itself."""
    if settings.actuated:
        return ActuatedModel(settings, plant, kernels)  # type: ignore[return-value]
    return prediction_model(settings, plant, kernels=kernels)
