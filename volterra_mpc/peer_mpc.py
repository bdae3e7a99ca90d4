"""Controller type ``peer_mpc`` (node ``peer_mpc_node``): the Volterra MPC flown on a data-driven peer's model
(issue 30, docs/peers.md).

``model: FILE`` names a model file of ``aeroelastic identify --model subspace|koopman|sindy|narx``
(:mod:`volterra_mpc.peer_file`); ``model_type`` (optional) insists on its type. Everything else is the Volterra
MPC's own object (:class:`volterra_mpc.controller.VolterraMPC`): cost, weights, horizon, node spacing,
constraints, solver, fallbacks and status, with the same option keys (:data:`volterra_mpc.settings.OPTION_KEYS`)
but the kernels' own (``kernels``, ``order``, ``pad_to``, ``adapt``) and the options that need the plant's own
expansion beside the model (``offset_free``, ``gust_preview``, ``actuator_model``). A lifted linear model
(subspace, koopman) is the order-1 condensed QP; a polynomial field (sindy) and a NARX model (narx) take the
Gauss-Newton path. A NARX model's past (its lags) is the samples this controller measured and the flaps applied
(in hot standby too: ``observe_applied``), so a switch to it finds its past in place.

The model describes the airspeed it was identified at, which must be the plant's (one line otherwise); a
change of airspeed during a run keeps the model (status detail ``kernel_airspeed_m_s`` says which it is).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Mapping

import numpy as np

from aeroelastic_control.core.controller import ControllerContext
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.validation import check_keys, choice, resolve_file
from volterra_mpc.conditioning import prediction_warnings
from volterra_mpc.controller import VolterraMPC, settings_from_context
from volterra_mpc.models import plan_interpolation
from volterra_mpc.peer_file import ModelFile, load_model_file
from volterra_mpc.peer_fit import MODEL_TYPES
from volterra_mpc.settings import OPTION_KEYS, MPCSettings

#: MPC options a peer model does not take: the kernels' own, and those needing the plant's Volterra expansion.
EXCLUDED = ("kernels", "order", "pad_to", "adapt", "offset_free", "gust_preview", "actuator_model")
#: The option keys of ``peer_mpc``.
PEER_KEYS = ("model", "model_type") + tuple(k for k in OPTION_KEYS if k not in EXCLUDED)


class PeerMPC(VolterraMPC):
    """:class:`VolterraMPC` on a peer's model file; the model stays at its own airspeed (see the module docstring)."""

    def __init__(self, settings: MPCSettings, file: ModelFile, plant: Any) -> None:
        self.model_file = file
        super().__init__(settings, file.model.prediction(plan_interpolation(settings)), plant)
        self.kernel_airspeed = file.airspeed

    def _reset(self, state: np.ndarray, t: float) -> None:
        super()._reset(state, t)
        self._previous: np.ndarray | None = None  # the state of the last update (a NARX model's next past sample)
        if hasattr(self.model, "reset_past"):
            self.model.reset_past(state)

    def set_airspeed(self, airspeed: float) -> None:
        """Follow the plant's airspeed for the reference's steady state and the terminal cost; keep the model."""
        u = float(airspeed)
        if not math.isfinite(u) or u <= 0.0:
            raise ValueError(f"airspeed must be finite and > 0 m/s, got {airspeed!r}")
        if u != self.airspeed:
            self.plant = self.plant.at_airspeed(u)
            self.airspeed = u

    def _solve(self, x: np.ndarray, ref_deg: float, ref_rad: float) -> Any:
        # A plan a learned model diverges under is a non-finite prediction: the MPC reports the failed solve.
        with np.errstate(over="ignore", invalid="ignore"):
            return super()._solve(x, ref_deg, ref_rad)

    def _compute(self, t: float, state: np.ndarray, reference: float) -> tuple[float, str, int, dict]:
        if hasattr(self.model, "observe"):
            if self._previous is not None:  # the last sample, and the flap applied over the step since
                self.model.observe(self._previous, self.applied)
            self._previous = np.array(state, dtype=float)
        beta, status, iterations, detail = super()._compute(t, state, reference)
        detail["model"] = self.model_file.kind
        return beta, status, iterations, detail


def _options(options: Mapping[str, Any], context: ControllerContext) -> tuple[dict[str, Any], ModelFile]:
    """The MPC options (with the model's order) and the model file, checked."""
    path = context.path
    for key in EXCLUDED:
        if isinstance(options, Mapping) and key in options:
            raise ConfigError(f"{path}.{key}: not an option of a peer_mpc controller (the model file is its "
                              f"prediction; options: {', '.join(PEER_KEYS)})")
    opts = dict(check_keys(options, path, PEER_KEYS, required=("model",)))
    kind = opts.pop("model_type", None)
    if kind is not None:
        kind = choice(kind, f"{path}.model_type", MODEL_TYPES)
    file_name = resolve_file(opts.pop("model"), f"{path}.model", context.base_dir)
    file = load_model_file(file_name, f"{path}.model", airspeed=context.plant.airspeed, dt=context.dt, kind=kind)
    order = 1 if file.kind in ("subspace", "koopman") else 2
    return {**opts, "kernels": "exact", "order": order}, file


def validate(options: Mapping[str, Any], context: ControllerContext) -> tuple[MPCSettings, ModelFile]:
    """The MPC settings and the model file of a ``peer_mpc`` controller; errors name ``context.path.<key>``."""
    opts, file = _options(options, context)
    return settings_from_context(opts, context), file


def build(settings: tuple[MPCSettings, ModelFile], context: ControllerContext) -> PeerMPC:
    """A :class:`PeerMPC` from validated settings (a wall-time budget only in a realtime run, as the MPC)."""
    mpc, file = settings
    realtime = bool(getattr(context, "realtime", False))
    if mpc.realtime != realtime:
        mpc = replace(mpc, realtime=realtime)
    return PeerMPC(mpc, file, context.plant)


def from_options(options: Mapping[str, Any], context: ControllerContext) -> PeerMPC:
    """:func:`build` of :func:`validate`."""
    return build(validate(options, context), context)


def config_warnings(settings: tuple[MPCSettings, ModelFile], context: ControllerContext) -> list[str]:
    """The MPC's conditioning checks on the model's sensitivity at rest (:mod:`volterra_mpc.conditioning`)."""
    mpc, file = settings
    with np.errstate(all="ignore"):
        model = file.model.prediction(plan_interpolation(mpc))
        d_pitch = model.prepare(np.zeros(4)).evaluate(np.zeros(mpc.n_nodes)).d_pitch
    out = prediction_warnings(context.plant, mpc.horizon, d_pitch)
    if getattr(context, "flap_lag", 0.0) > 0.0 or getattr(context, "flap_delay_steps", 0) > 0:
        out.append("the plant has a servo lag or delay; a peer model predicts from the flap applied, not through "
                   "the servo (identify it from records through the same servo)")
    return out
