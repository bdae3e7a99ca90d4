"""The LQR controller core: state feedback with actuator limits and tracking.

Law, for pitch reference r (rad) and measured SI state x::

    (x_ss, beta_ss) = plant.steady_state(r)         # feed-forward, nonlinear spring included
    beta = beta_ss - K (x - x_ss)                   # tracking: feedforward
    beta = beta_ss - K (x - x_ss) - k_i z           # tracking: integral (LQI)
    z[k+1] = z[k] + dt (alpha[k] - r)               # pitch-error integral, rad s

then saturated at the flap limit and, when there is one, rate-limited
against the flap last applied. The LQI gain ``[K, k_i]`` is the LQR gain of
the plant augmented with ``z`` (see :func:`lqr_baseline.design.augment_integral`);
the integral stops accumulating while the command is saturated in the
direction the error would push it (anti-windup by conditional integration),
so a long saturation does not cause an overshoot afterwards.

The gain is redesigned by :meth:`LQRController.set_airspeed` (a design
takes milliseconds, see ``bench/bench_lqr.py``), so one controller can
follow a changing flight condition.

Scenario options (``controllers.<name>`` with ``type: lqr``)::

    design: discrete            # continuous | discrete | fixed_horizon
    q_method: 1                 # 1: Bryson on all states (Eq. 2.14); 2: pitch only (Eq. 2.15)
    qmax: {plunge: 1.0, pitch_deg: 1.0, plunge_rate: 1.0, pitch_rate_deg_s: 1.0}
    r_pitch_deg: 1.0            # allowed flap deflection, deg: R = 1/r_pitch_deg^2
    horizon: 4.0                # s, only with design: fixed_horizon
    tracking: feedforward       # feedforward | integral
    integral_gain: 100.0        # only with tracking: integral (see LQRConfig.integral_gain)
    Q: [[...4x4...]]            # explicit SI state weight instead of q_method/qmax
    R: 1.0                      # explicit SI flap weight (rad) instead of r_pitch_deg
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from aeroelastic_control.core.controller import BaseController, ControllerContext
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.validation import check_keys, choice, number
from aeroelastic_sim.model import AeroelasticPlant
from lqr_baseline.design import (DEFAULT_HORIZON_S, DEG, DESIGN_KINDS, QMAX_KEYS, LQRDesign, QMax, augment_integral,
                                 as_matrix, bryson_weights, check_weights, design_gain, dlqr, zoh)

TRACKING_MODES: tuple[str, ...] = ("feedforward", "integral")
OPTION_KEYS: tuple[str, ...] = ("design", "q_method", "qmax", "r_pitch_deg", "horizon", "tracking",
                                "integral_gain", "Q", "R")
#: Longest fixed-horizon design, s (the Riccati solution has long converged to the infinite-horizon one by
#: then; a longer one only costs integration time).
MAX_HORIZON_S = 100.0
#: Default weight of the pitch-error integral, 1/(deg s)^2 (see LQRConfig.integral_gain).
DEFAULT_INTEGRAL_GAIN = 100.0


@dataclass(frozen=True)
class LQRConfig:
    """Validated LQR options (the scenario's ``type: lqr`` block).

    Attributes
    ----------
    design:
        ``continuous`` (CARE), ``discrete`` (DARE of the ZOH model at the
        control step) or ``fixed_horizon`` (Riccati differential equation,
        receding-horizon gain).
    q_method:
        1: Bryson's rule on all four states; 2: pitch only. Ignored with ``Q``.
    qmax:
        Largest allowed state excursions (m, deg, m/s, deg/s); with method 2
        only ``pitch_deg`` is used.
    r_pitch_deg:
        Allowed flap deflection, deg: ``R = 1/r_pitch_deg^2`` (deg^-2).
    horizon:
        Fixed-horizon length, s.
    tracking:
        ``feedforward`` (steady-state feed-forward only) or ``integral``
        (feed-forward plus LQI integral action).
    integral_gain:
        Weight of the integrated pitch error in the LQI cost, per (deg s)^2:
        the cost gains ``integral_gain * (int (alpha - r) dt)^2`` with the
        integral in deg s, next to the Bryson weights of the states. Larger
        removes an offset faster (and costs robustness margin).
    Q, R:
        Explicit SI weights (state in m, rad, m/s, rad/s; flap in rad)
        instead of the Bryson options, or None.
    """

    design: str = "discrete"
    q_method: int = 1
    qmax: QMax = field(default_factory=QMax)
    r_pitch_deg: float = 1.0
    horizon: float = DEFAULT_HORIZON_S
    tracking: str = "feedforward"
    integral_gain: float = DEFAULT_INTEGRAL_GAIN
    Q: np.ndarray | None = None
    R: np.ndarray | None = None
    path: str = field(default="lqr", compare=False, repr=False)
    """Dotted option path for error messages."""

    def __post_init__(self) -> None:
        p = self.path
        choice(self.design, f"{p}.design", DESIGN_KINDS)
        choice(self.tracking, f"{p}.tracking", TRACKING_MODES)
        if isinstance(self.q_method, bool) or self.q_method not in (1, 2):
            raise ConfigError(f"{p}.q_method: must be 1 or 2, got {self.q_method!r}")
        number(self.r_pitch_deg, f"{p}.r_pitch_deg", greater=0)
        number(self.horizon, f"{p}.horizon", greater=0, maximum=MAX_HORIZON_S)
        number(self.integral_gain, f"{p}.integral_gain", greater=0)
        if self.Q is not None:
            object.__setattr__(self, "Q", as_matrix(self.Q, f"{p}.Q"))
        if self.R is not None:
            object.__setattr__(self, "R", as_matrix(self.R, f"{p}.R"))
        q, r = self.weights()
        check_weights(q, r, 4, 1, q_name=f"{p}.Q", r_name=f"{p}.R")

    def weights(self) -> tuple[np.ndarray, np.ndarray]:
        """SI ``(Q, R)``: the explicit matrices or Bryson's rule in degrees."""
        q_b, r_b = bryson_weights(self.q_method, self.qmax, self.r_pitch_deg, path=self.path)
        return (q_b if self.Q is None else self.Q), (r_b if self.R is None else self.R)


class LQRController(BaseController):
    """LQR state feedback with feed-forward or integral tracking, at one airspeed at a time.

    Parameters
    ----------
    plant:
        Design model; its linearisation gives the gain and its (nonlinear)
        steady state the feed-forward.
    dt:
        Control step, s.
    config:
        Options (weights, design kind, tracking).
    flap_limit:
        Saturation of the command, rad (``math.inf`` for none).
    flap_rate_limit:
        Rate limit of the command against the flap last applied, rad/s, or None.
    """

    def __init__(self, plant: AeroelasticPlant, dt: float, config: LQRConfig | None = None, *,
                 flap_limit: float = math.radians(15.0), flap_rate_limit: float | None = None) -> None:
        super().__init__(dt)
        self.config = config or LQRConfig()
        if isinstance(flap_limit, bool) or not isinstance(flap_limit, (int, float)) or math.isnan(flap_limit) \
                or flap_limit <= 0:
            raise ConfigError(f"flap_limit must be > 0 rad, got {flap_limit!r}")
        if flap_rate_limit is not None:
            number(flap_rate_limit, "flap_rate_limit", greater=0)
        self.flap_limit = float(flap_limit)
        self.flap_rate_limit = None if flap_rate_limit is None else float(flap_rate_limit)
        self.plant = plant
        self.design = self._design(plant)
        self._z = 0.0
        self._ss_key: float | None = None
        self._ss: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    # ------------------------------------------------------------------ design
    @property
    def integral(self) -> bool:
        """True with LQI integral action."""
        return self.config.tracking == "integral"

    @property
    def integral_state(self) -> float:
        """Accumulated pitch error ``z``, rad s (0 without LQI)."""
        return self._z

    @property
    def K(self) -> np.ndarray:
        """State gain, 1x4 (flap in rad = -K x for the SI state)."""
        return self.design.K[:, :4]

    @property
    def k_integral(self) -> float:
        """Gain on the pitch-error integral (rad of flap per rad s), 0 without LQI."""
        return float(self.design.K[0, 4]) if self.integral else 0.0

    def _design(self, plant: AeroelasticPlant) -> LQRDesign:
        if not isinstance(plant, AeroelasticPlant):
            raise ConfigError(f"plant must be an AeroelasticPlant, got {type(plant).__name__}")
        cfg = self.config
        q, r = cfg.weights()
        A, B = plant.A, plant.B
        if not self.integral:
            design = design_gain(cfg.design, A, B, q, r, dt=self.dt, horizon=cfg.horizon, path=cfg.path)
        else:
            # The integral weight is per (deg s)^2; the SI integral is in rad s.
            q_aug = np.zeros((5, 5))
            q_aug[:4, :4] = q
            q_aug[4, 4] = cfg.integral_gain * DEG ** 2
            if cfg.design == "discrete":
                ad, bd = zoh(A, B, self.dt)
                a_aug, b_aug = augment_integral(ad, bd, discrete=True, dt=self.dt)
                design = dlqr(a_aug, b_aug, q_aug, r, dt=self.dt)
            else:
                a_aug, b_aug = augment_integral(A, B)
                design = design_gain(cfg.design, a_aug, b_aug, q_aug, r, horizon=cfg.horizon, path=cfg.path)
        self._k = tuple(float(v) for v in design.K[0])
        return design

    def set_airspeed(self, airspeed: float) -> None:
        """Redesign the gain (and the feed-forward) for airspeed ``airspeed`` m/s.

        On failure (:class:`ConfigError`) the previous design stays in force.
        The integral state is kept so the switch of gain is bumpless in the
        steady state.
        """
        plant = self.plant.at_airspeed(airspeed)
        old_k = self._k
        try:
            design = self._design(plant)
        except ConfigError:
            self._k = old_k
            raise
        self.plant, self.design = plant, design
        self._ss_key = None

    # ------------------------------------------------------------------ loop
    def _reset(self, state: np.ndarray, t: float) -> None:
        self._z = 0.0
        self._last_cmd: float | None = None
        self._u_free = 0.0
        self._dz = 0.0

    def observe_applied(self, flap: float) -> None:
        """Follow the flap actually applied; with LQI, track it (bumpless transfer).

        When the applied flap is not what this controller commanded (it is in
        hot standby behind another controller, or the actuator limited it
        differently), the integral state is recomputed so that the last
        command would have been the applied flap (conditioning, as in
        bumpless PID transfer), then advanced by the last error. A switch to
        this controller then starts from the flap in force, not from an
        integral wound up against someone else's commands.
        """
        super().observe_applied(flap)
        if not self.integral or self._last_cmd is None or not math.isfinite(flap):
            return
        k_i = self._k[4]
        if flap != self._last_cmd and k_i != 0.0:
            self._z = (self._u_free - flap) / k_i + self._dz

    def _steady(self, reference: float) -> tuple[float, float, float, float, float]:
        if reference != self._ss_key:
            x_ss, beta_ss = self.plant.steady_state(reference)
            self._ss = (float(x_ss[0]), float(x_ss[1]), float(x_ss[2]), float(x_ss[3]), float(beta_ss))
            self._ss_key = reference
        return self._ss

    def _compute(self, t: float, state: np.ndarray, reference: float) -> tuple[float, str, int, dict]:
        h, al, hd, ad = (float(v) for v in state)
        s0, s1, s2, s3, beta_ss = self._steady(reference)
        k = self._k
        # Plain floats: numpy costs microseconds per call on 4-vectors.
        u = beta_ss - (k[0] * (h - s0) + k[1] * (al - s1) + k[2] * (hd - s2) + k[3] * (ad - s3))
        if self.integral:
            u -= k[4] * self._z
        lim = self.flap_limit
        lo, hi = -lim, lim
        if self.flap_rate_limit is not None:
            step = self.flap_rate_limit * self.dt
            lo, hi = max(lo, self.applied - step), min(hi, self.applied + step)
        beta = min(max(u, lo), hi)
        saturated = beta != u
        self._last_cmd = beta
        if self.integral:
            dz = self.dt * (al - reference)
            self._u_free = u + k[4] * self._z  # the command without the integral term
            self._dz = dz
            # Conditional integration: skip the update when the command is held
            # at a limit and the update would push it further past that limit.
            push = -k[4] * dz
            if not (saturated and ((u > hi and push > 0.0) or (u < lo and push < 0.0))):
                self._z += dz
        return beta, "ok", 0, {"saturated": saturated}


# --------------------------------------------------------------------------- scenario factory
def config_from_options(options: Mapping[str, Any], path: str = "lqr") -> LQRConfig:
    """Validate the scenario options of an ``lqr`` controller (see the module docstring).

    Every refusal is a :class:`ConfigError` whose message starts with the
    dotted path of the option (``path.key``).
    """
    opts = check_keys(options, path, OPTION_KEYS)
    design = choice(opts.get("design", "discrete"), f"{path}.design", DESIGN_KINDS)
    tracking = choice(opts.get("tracking", "feedforward"), f"{path}.tracking", TRACKING_MODES)
    if "horizon" in opts and design != "fixed_horizon":
        raise ConfigError(f"{path}.horizon: only used with design fixed_horizon (design is {design})")
    if "integral_gain" in opts and tracking != "integral":
        raise ConfigError(f"{path}.integral_gain: only used with tracking integral (tracking is {tracking})")
    if "Q" in opts and ("q_method" in opts or "qmax" in opts):
        raise ConfigError(f"{path}.Q: give either Q or q_method/qmax, not both")
    if "R" in opts and "r_pitch_deg" in opts:
        raise ConfigError(f"{path}.R: give either R or r_pitch_deg, not both")
    q_method = opts.get("q_method", 1)
    if isinstance(q_method, bool) or q_method not in (1, 2):
        raise ConfigError(f"{path}.q_method: must be 1 or 2, got {q_method!r}")
    qpath = f"{path}.qmax"
    qdoc = check_keys(opts.get("qmax"), qpath, QMAX_KEYS)
    if q_method == 2:
        for key in qdoc:
            if key != "pitch_deg":
                raise ConfigError(f"{qpath}.{key}: not used by q_method 2 (pitch only); remove it")
    qvalues = {key: number(qdoc[key], f"{qpath}.{key}", greater=0) for key in qdoc}
    qmax = QMax(**qvalues, path=qpath)
    kwargs: dict[str, Any] = {}
    if "r_pitch_deg" in opts:
        kwargs["r_pitch_deg"] = number(opts["r_pitch_deg"], f"{path}.r_pitch_deg", greater=0)
    if "horizon" in opts:
        kwargs["horizon"] = number(opts["horizon"], f"{path}.horizon", greater=0)
    if "integral_gain" in opts:
        kwargs["integral_gain"] = number(opts["integral_gain"], f"{path}.integral_gain", greater=0)
    if "Q" in opts:
        kwargs["Q"] = as_matrix(opts["Q"], f"{path}.Q")
    if "R" in opts:
        kwargs["R"] = as_matrix(opts["R"], f"{path}.R")
    return LQRConfig(design=design, q_method=q_method, qmax=qmax, tracking=tracking, path=path, **kwargs)


def from_options(options: Mapping[str, Any], context: ControllerContext) -> LQRController:
    """Build an :class:`LQRController` from scenario options at ``context``'s plant, step and limits."""
    config = config_from_options(options, context.path)
    try:
        return LQRController(context.plant, context.dt, config, flap_limit=context.flap_limit,
                             flap_rate_limit=context.flap_rate_limit)
    except ConfigError as exc:
        msg = str(exc)
        # Design-level errors (stabilisability, Riccati) do not know the path.
        raise ConfigError(msg if msg.startswith(context.path) else f"{context.path}: {msg}") from None


__all__ = ["LQRConfig", "LQRController", "config_from_options", "from_options"]
