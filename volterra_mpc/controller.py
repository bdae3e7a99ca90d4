"""Volterra-series model predictive control of the pitch (thesis §3.3, chapters 4-5).

Each solve minimises the discrete cost (thesis Eq. 3.16, plus the optional
plunge term of Eq. 3.12 and a terminal cost)

    J = sum_{k=0}^{N} dt [ w_pitch (alpha_k - alpha_ref)^2 + w_plunge h_k^2 + w_flap beta_k^2 ]
        + terminal_cost * (x_N - x_ref)' P (x_N - x_ref)

over the cost horizon T_H = N dt, with the pitch and plunge predicted by a
Volterra model of order 1, 2 or 3 (Eq. 3.17) from the *measured* state
(V0) and the planned flap. Units inside the cost: pitch in degrees, plunge
in millimetres, flap in degrees, so that the weights of the thesis
(w_alpha = 100, w_beta = 0 ... 40) keep their meaning and the problem is
well scaled for OSQP.

The flap plan is parameterised by nodal values every dT_D seconds,
linearly interpolated to the step dt; node 0 is the flap over the first
step. ``first_node: hold`` pins node 0 to the flap currently applied (the
plan then starts where the actuator is, which keeps the command continuous
across re-solves; an independent reproduction matched the thesis tables
only this way); ``free`` leaves it to the optimiser (rate-limited from the
applied flap when a rate limit is set). The first T_C seconds of each plan
are applied, then the problem is solved again from the measured state.

Beyond the thesis:

* ``integral``: offset-free tracking. The pitch reference given to the
  optimiser is shifted by the integral of the measured tracking error times
  this gain (1/s), so that model error (the nonlinear spring, a wrong
  k_alpha2) leaves no steady offset. The shift is bounded (anti-windup).
* ``terminal_cost``: a factor on ``(x_N - x_ref)' P (x_N - x_ref)`` with P
  the discrete Riccati solution of the linearised plant for the same
  weights; the terminal state is reconstructed from the last three
  predicted pitch and plunge samples (any Volterra model predicts only the
  outputs). It stands in for the cost beyond the horizon, which matters at
  the flutter speed where the free response never fades.
* ``control_horizon`` equal to dt re-solves every step (use ``first_node:
  free``: a pinned first node would freeze the command).

Solver: order 1 is a QP with a constant Hessian, set up once in OSQP and
only updated (gradient, bounds) per solve; orders 2-3 use Gauss-Newton with
OSQP sub-problems warm-started from the shifted previous plan
(:mod:`volterra_mpc.optimizer`). When a solve fails (any OSQP status but
solved / solved inaccurate, time limit, a non-finite prediction) the
controller keeps applying its previous plan, shifted, reports
``fallback_shifted_plan`` and solves again at the next step. Every command
is finite and within the flap bound and rate limit.

Prediction models: a kernel set file (:mod:`volterra_mpc.kernels`, used
through :class:`volterra_mpc.predictor.Predictor`), or ``kernels: exact``,
the exact Volterra expansion of the scenario's own plant
(:class:`ExactVolterraModel`: order 1 is the zero-order-hold response of
the linearisation; orders 2-3 add the second- and third-order terms of the
polynomial pitch spring). The exact model is the reference the identified
kernels are checked against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Mapping, Protocol

import numpy as np
import scipy.linalg

from aeroelastic_control.core.controller import BaseController, ControllerContext
from aeroelastic_control.core.errors import ConfigError
from volterra_mpc.optimizer import NodalProblem, Solution, SolverSettings

DEG = 180.0 / math.pi
RAD = math.pi / 180.0
MM = 1000.0
FIRST_NODE_MODES = ("hold", "free")
#: Scenario option keys of a ``volterra_mpc`` controller (the scenario schema in README.md).
OPTION_KEYS = ("kernels", "order", "horizon", "control_horizon", "node_spacing", "w_pitch", "w_flap", "w_plunge",
               "first_node", "pad_to", "integral", "terminal_cost", "time_limit")
#: Largest horizon (and kernel padding) in steps, and largest number of plan nodes: the prediction
#: tables grow as steps x nodes (x basis size), so these keep a controller within a few hundred MB.
MAX_HORIZON_STEPS = 2000
MAX_NODES = 201
#: Bound on the integral's reference shift, deg (anti-windup).
INTEGRAL_LIMIT_DEG = 5.0


def _steps(value: float, dt: float, name: str) -> int:
    n = int(round(value / dt))
    if n < 1 or abs(n * dt - value) > 1e-6 * max(1.0, value):
        raise ConfigError(f"{name}: {value} s is not a whole number (>= 1) of steps of dt = {dt} s")
    return n


# =========================================================================== configuration
@dataclass(frozen=True)
class MPCConfig:
    """Validated configuration of :class:`VolterraMPC` (SI units unless stated).

    Attributes
    ----------
    dt:
        Control step, s.
    order:
        Volterra model order 1..3 (V0+V1, +V2, +V3).
    horizon:
        Cost horizon T_H, s (a whole number of node spacings).
    control_horizon:
        Part of each plan applied before the next solve, T_C, s (dt <= T_C <= T_H).
    node_spacing:
        Control discretisation dT_D, s (a whole number of steps).
    w_pitch, w_flap, w_plunge:
        Cost weights on the pitch error (deg^2 s), the flap (deg^2 s) and
        the plunge (mm^2 s); all >= 0, w_pitch + w_plunge > 0.
    first_node:
        ``"hold"`` or ``"free"`` (see module docstring).
    pad_to:
        Kernel padding target, s, or None (thesis §5.3.4).
    integral:
        Integral gain of the offset-free tracking, 1/s, or None.
    terminal_cost:
        Factor on the Riccati terminal cost, or None.
    flap_limit:
        |beta| <= flap_limit, rad.
    flap_rate_limit:
        |dbeta/dt| <= flap_rate_limit, rad/s, or None.
    """

    dt: float = 0.01
    order: int = 1
    horizon: float = 4.0
    control_horizon: float = 2.0
    node_spacing: float = 0.25
    w_pitch: float = 100.0
    w_flap: float = 0.0
    w_plunge: float = 0.0
    first_node: str = "hold"
    pad_to: float | None = None
    integral: float | None = None
    terminal_cost: float | None = None
    flap_limit: float = math.radians(15.0)
    flap_rate_limit: float | None = None

    def __post_init__(self) -> None:
        def num(name: str, *, minimum: float | None = None, greater: float | None = None,
                optional: bool = False) -> None:
            v = getattr(self, name)
            if v is None and optional:
                return
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"{name}: expected a finite number, got {v!r}")
            if minimum is not None and v < minimum:
                raise ConfigError(f"{name}: must be >= {minimum}, got {v!r}")
            if greater is not None and v <= greater:
                raise ConfigError(f"{name}: must be > {greater}, got {v!r}")
            object.__setattr__(self, name, float(v))

        num("dt", greater=0.0)
        if isinstance(self.order, bool) or self.order not in (1, 2, 3):
            raise ConfigError(f"order: must be 1, 2 or 3, got {self.order!r}")
        for name in ("horizon", "control_horizon", "node_spacing"):
            num(name, greater=0.0)
        for name in ("w_pitch", "w_flap", "w_plunge"):
            num(name, minimum=0.0)
        if self.w_pitch + self.w_plunge <= 0.0:
            raise ConfigError("w_pitch: w_pitch and w_plunge cannot both be 0 (nothing to control)")
        if self.first_node not in FIRST_NODE_MODES:
            raise ConfigError(f"first_node: must be one of {', '.join(FIRST_NODE_MODES)}, got {self.first_node!r}")
        num("pad_to", greater=0.0, optional=True)
        num("integral", minimum=0.0, optional=True)
        num("terminal_cost", minimum=0.0, optional=True)
        num("flap_limit", greater=0.0)
        num("flap_rate_limit", greater=0.0, optional=True)
        n = _steps(self.horizon, self.dt, "horizon")
        if n > MAX_HORIZON_STEPS:
            raise ConfigError(f"horizon: {self.horizon:g} s is {n} steps of dt = {self.dt:g} s; at most "
                              f"{MAX_HORIZON_STEPS} steps")
        if self.pad_to is not None and self.pad_to / self.dt > MAX_HORIZON_STEPS:
            raise ConfigError(f"pad_to: {self.pad_to:g} s is {self.pad_to / self.dt:.3g} steps of dt = {self.dt:g} s; "
                              f"at most {MAX_HORIZON_STEPS} steps")
        m = _steps(self.node_spacing, self.dt, "node_spacing")
        c = _steps(self.control_horizon, self.dt, "control_horizon")
        if n % m:
            raise ConfigError(f"horizon: {self.horizon} s is not a whole number of node_spacing = "
                              f"{self.node_spacing} s")
        if n // m + 1 > MAX_NODES:
            raise ConfigError(f"node_spacing: {self.node_spacing:g} s over the {self.horizon:g} s horizon gives "
                              f"{n // m + 1} nodes; at most {MAX_NODES}")
        if c > n:
            raise ConfigError(f"control_horizon: {self.control_horizon} s exceeds the horizon ({self.horizon} s)")
        if self.first_node == "hold" and c == 1:
            raise ConfigError("first_node: 'hold' with control_horizon = dt would pin every command to the flap "
                              "already applied; use first_node: free to re-solve every step")

    @property
    def horizon_steps(self) -> int:
        return int(round(self.horizon / self.dt))

    @property
    def control_steps(self) -> int:
        return int(round(self.control_horizon / self.dt))

    @property
    def node_steps(self) -> int:
        return int(round(self.node_spacing / self.dt))

    @property
    def n_nodes(self) -> int:
        return self.horizon_steps // self.node_steps + 1


def interpolation_matrix(horizon_steps: int, node_steps: int) -> np.ndarray:
    """Linear interpolation from nodes to the flap at samples 0..N, shape (N + 1, N / node_steps + 1).

    Row j is the flap over step j (j < N); row N is the last node (only the
    flap term of the cost uses it).
    """
    n_nodes = horizon_steps // node_steps + 1
    j = np.arange(horizon_steps + 1) / node_steps
    lower = np.minimum(np.floor(j).astype(int), n_nodes - 1)
    frac = j - lower
    P = np.zeros((horizon_steps + 1, n_nodes))
    P[np.arange(horizon_steps + 1), lower] = 1.0 - frac
    upper = np.minimum(lower + 1, n_nodes - 1)
    P[np.arange(horizon_steps + 1), upper] += frac
    return P


# =========================================================================== prediction models
class PredictionContext(Protocol):
    def evaluate(self, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(pitch rad, plunge m, d pitch/d nodes, d plunge/d nodes) at samples 1..N for nodes in rad."""


class PredictionModel(Protocol):
    order: int
    horizon_steps: int
    n_nodes: int

    def prepare(self, x0: np.ndarray) -> PredictionContext:
        """Fix the measured state (SI) of one solve."""


class ExactVolterraModel:
    """The exact Volterra expansion of the plant, to order 1-3, for a nodal flap plan.

    With ``x' = A x + B beta + e s(alpha)`` (``s = k2 alpha^2 + k3 alpha^3``
    the nonlinear spring moment, ``e`` its acceleration per N m), expanding
    in powers of the amplitude of (x0, beta) gives

        x1' = A x1 + B beta,  x1(0) = x0     (order 1: V0 + V1)
        x2' = A x2 + e k2 alpha1^2            (order 2)
        x3' = A x3 + e (2 k2 alpha1 alpha2 + k3 alpha1^3)   (order 3)

    each from rest. The flap is held over each step (zero-order hold, exact);
    the forcing of x2 and x3 is taken piecewise linear between samples
    (first-order hold, error O(dt^2)). Unlike the thesis's Eq. 3.17, the
    expansion keeps the cross terms between the initial state and the flap.

    Parameters
    ----------
    plant:
        :class:`aeroelastic_sim.model.AeroelasticPlant` (its A, B and spring).
    dt:
        Step, s.
    P:
        Node interpolation, shape (N + 1, n_nodes) (:func:`interpolation_matrix`);
        rows 0..N-1 are used.
    order:
        1, 2 or 3.
    """

    def __init__(self, plant: Any, dt: float, P: np.ndarray, order: int) -> None:
        self.order = int(order)
        N = P.shape[0] - 1
        self.horizon_steps, self.n_nodes = N, P.shape[1]
        A, B = np.asarray(plant.A, float), np.asarray(plant.B, float).reshape(4, 1)
        p = plant.params
        mass = np.array([[p.m, p.m * p.b * p.x_alpha], [p.m * p.b * p.x_alpha, p.I_alpha]])
        e = np.zeros((4, 1))
        e[2:, 0] = np.linalg.solve(mass, np.array([0.0, -1.0]))
        self._k2 = p.k_alpha[1] if len(p.k_alpha) > 1 else 0.0
        self._k3 = p.k_alpha[2] if len(p.k_alpha) > 2 else 0.0
        # ZOH for the flap, FOH for the spring forcing, from one augmented exponential.
        M = np.zeros((7, 7))
        M[:4, :4], M[:4, 4:5], M[:4, 5:6], M[5, 6] = A, B, e, 1.0
        E = scipy.linalg.expm(M * dt)
        Ad, Bd, Ga, Gb = E[:4, :4], E[:4, 4], E[:4, 5], E[:4, 6]
        g0, g1 = Ga - Gb / dt, Gb / dt
        powers = np.empty((N + 1, 4, 4))
        powers[0] = np.eye(4)
        for k in range(1, N + 1):
            powers[k] = Ad @ powers[k - 1]
        C = np.array([[0.0, 1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]])  # pitch, plunge
        self._free = np.einsum("oi,kij->okj", C, powers)  # (2, N+1, 4): C Ad^k
        markov = np.einsum("okj,j->ok", self._free[:, :N], Bd)  # markov[:, i] = C Ad^i Bd
        m0 = np.einsum("okj,j->ok", self._free[:, :N], g0)
        m1 = np.einsum("okj,j->ok", self._free[:, :N], g1)
        n_idx = np.arange(1, N + 1)[:, None]
        j_idx = np.arange(N)[None, :]
        lag = n_idx - 1 - j_idx
        mask = lag >= 0
        lagc = np.where(mask, lag, 0)
        toe = np.where(mask[None], markov[:, lagc], 0.0)  # (2, N, N): output n from flap j
        self._G = toe @ P[:N]  # (2, N, n_nodes)
        # The spring forcing enters through a lower-triangular Toeplitz map:
        # output n = sum_{j<=n} c[n-j] q[j], c[L] = m0[L-1] + m1[L] (FOH
        # weights of the forcing sample at the start and the end of a step).
        # It is applied as one FFT convolution with the kernel's transform
        # precomputed, which keeps an order-3 evaluation well under 1 ms.
        c = np.zeros((2, N + 1))
        c[:, 1:] += m0
        c[:, :N] += m1
        self._nfft = 1 << int(math.ceil(math.log2(2 * N + 2)))
        self._cf = np.fft.rfft(c, self._nfft, axis=1)  # (2, nfft/2+1)

    def forcing_response(self, q: np.ndarray, outputs: tuple[int, ...] = (0, 1)) -> np.ndarray:
        """Response at samples 1..N of each output in ``outputs`` to spring forcing ``q`` at samples 0..N.

        ``q`` has shape (N + 1, k) (columns handled independently); the result
        has shape (len(outputs), N, k).
        """
        N = self.horizon_steps
        qf = np.fft.rfft(q, self._nfft, axis=0)  # (nfft/2+1, k)
        out = np.fft.irfft(self._cf[list(outputs)][:, :, None] * qf[None], self._nfft, axis=1)
        return out[:, 1:N + 1]

    def prepare(self, x0: np.ndarray) -> "_ExactContext":
        return _ExactContext(self, np.asarray(x0, dtype=float))


class _ExactContext:
    def __init__(self, model: ExactVolterraModel, x0: np.ndarray) -> None:
        self.m = model
        self.free = model._free @ x0  # (2, N+1)

    def evaluate(self, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        m = self.m
        y1 = self.free[:, 1:] + m._G @ nodes  # (2, N)
        y = y1.copy()
        J = m._G.copy()
        if m.order >= 2 and (m._k2 != 0.0 or m._k3 != 0.0):
            a1 = np.concatenate(([self.free[0, 0]], y1[0]))  # pitch at samples 0..N
            G1 = np.vstack([np.zeros((1, m.n_nodes)), m._G[0]])  # d a1 / d nodes
            # Forcing and its Jacobian side by side: one convolution per output.
            q = [m._k2 * a1 * a1]
            dq = [(2.0 * m._k2 * a1)[:, None] * G1]
            if m.order >= 3:
                both = m.forcing_response(np.column_stack([q[0], dq[0]]), (0,))[0]
                a2 = np.concatenate(([0.0], both[:, 0]))
                da2 = np.vstack([np.zeros((1, m.n_nodes)), both[:, 1:]])
                q.append(2.0 * m._k2 * a1 * a2 + m._k3 * a1 ** 3)
                dq.append(2.0 * m._k2 * (a2[:, None] * G1 + a1[:, None] * da2)
                          + (3.0 * m._k3 * a1 * a1)[:, None] * G1)
            resp = m.forcing_response(np.column_stack([sum(q), sum(dq)]))
            y = y + resp[:, :, 0]
            J = J + resp[:, :, 1:]
        return y[0], y[1], J[0], J[1]


class KernelVolterraModel:
    """Volterra prediction from an identified kernel set, specialised for the MPC's nodal plan.

    Eq. 3.17 as the thesis prints it: V0 from the measured state plus the
    Volterra response of the planned flap from rest. The basis of every
    order is projected onto the node interpolation once (``g_r[t, i, q]``:
    basis function i filtered over node q's hat function, at sample t), as
    :class:`volterra_mpc.predictor.Predictor` does, and the per-solve work
    is then plain matrix products: the third-order term is one
    ``(N, N3^2) x (N3^2, 2 N3)`` product, with no per-call ``einsum``
    planning and no filtering at all when the state changes. That keeps an
    order-3 evaluation with its Jacobian near 0.3 ms at 17 nodes (the
    generic ``Predictor``: about 1 ms to prepare plus 0.6 ms to evaluate),
    which the 1 ms order-3 solve target needs. ``Predictor`` is the
    reference this is tested against.
    """

    def __init__(self, kernels: Any, P: np.ndarray, order: int) -> None:
        from volterra_mpc.basis import filter_bank

        N = P.shape[0] - 1
        self.order = int(order)
        self.horizon_steps, self.n_nodes = N, P.shape[1]
        self.kernels = kernels
        v0 = np.asarray(kernels.v0, dtype=float)  # (2, M0+1, 4)
        free = np.zeros((2, N, 4))
        m = min(N, v0.shape[1] - 1)
        free[:, :m] = v0[:, 1:m + 1]  # zero beyond the V0 memory (padding)
        self._free = free
        n = self.n_nodes
        self._g: list[np.ndarray] = []
        self._g2d: list[np.ndarray] = []
        self._k1 = np.zeros((2, N, n))
        for r in range(1, self.order + 1):
            basis = np.asarray(kernels.bases[r - 1], dtype=float)
            nb = basis.shape[1]
            g = np.empty((N, nb, n))
            for q in range(n):
                g[:, :, q] = filter_bank(P[:N, q], basis)[1:]
            coeff = np.asarray(kernels.coefficients[r - 1], dtype=float)
            if r == 1:
                self._k1 = np.einsum("oi,tiq->otq", coeff, g)
                self._g.append(g)
                self._g2d.append(g.reshape(N * nb, n))
                continue
            self._g.append(g)
            self._g2d.append(g.reshape(N * nb, n))  # for one matrix-vector product per evaluation
            if r == 2:
                # (N2, 2 N2): z C2[o] for both outputs in one product.
                self._c2 = np.concatenate([coeff[0], coeff[1]], axis=1)
            else:
                # (N3^2, 2 N3): (z z') C3[o] for both outputs.
                self._c3 = np.concatenate([coeff[0].reshape(nb * nb, nb), coeff[1].reshape(nb * nb, nb)], axis=1)

    def prepare(self, x0: np.ndarray) -> "_KernelContext":
        return _KernelContext(self, self._free @ np.asarray(x0, dtype=float))


class _KernelContext:
    def __init__(self, model: KernelVolterraModel, constant: np.ndarray) -> None:
        self.m = model
        self.constant = constant  # (2, N)

    def evaluate(self, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        m = self.m
        y = self.constant + m._k1 @ nodes
        J = m._k1.copy()
        for r in range(2, m.order + 1):
            g = m._g[r - 1]  # (N, nb, n)
            nb = g.shape[1]
            z = (m._g2d[r - 1] @ nodes).reshape(-1, nb)  # (N, nb)
            if r == 2:
                w = (z @ m._c2).reshape(-1, 2, nb)  # C2[o] z_t
                grad = 2.0 * w  # d(z'Cz)/dz
            else:
                zz = (z[:, :, None] * z[:, None, :]).reshape(-1, nb * nb)
                w = (zz @ m._c3).reshape(-1, 2, nb)  # C3[o] z z per sample
                grad = 3.0 * w  # C3 fully symmetric
            y = y + (w * z[:, None, :]).sum(axis=2).T
            # J[o, t, q] += sum_i grad[t, o, i] g[t, i, q]
            J = J + np.matmul(grad, g).transpose(1, 0, 2)
        return y[0], y[1], J[0], J[1]


def load_kernel_model(path: str, plant: Any, config: MPCConfig, P: np.ndarray, where: str) -> KernelVolterraModel:
    """A kernel-set model from ``path``, checked against the running dt, airspeed, order and horizon."""
    from volterra_mpc.kernels import KernelSet

    try:
        kernels = KernelSet.load(path, dt=config.dt, airspeed=plant.airspeed)
    except ConfigError as exc:
        raise ConfigError(f"{where}.kernels: {exc}") from None
    if kernels.order < config.order:
        raise ConfigError(f"{where}.order: {config.order} needs kernels up to order {config.order}, but "
                          f"{path} has order {kernels.order}")
    kernels = kernels.truncated(config.order)
    if config.pad_to is not None:
        try:
            kernels = kernels.padded(config.pad_to)
        except ConfigError as exc:
            raise ConfigError(f"{where}.pad_to: {exc}") from None
    memory = kernels.memory_steps
    shortest = min(memory[k] for k in memory)
    if config.horizon_steps > shortest:
        # The thesis's rule (§5.3.2): the horizon cannot exceed the memory of
        # the kernels; padding (§5.3.4) is what lifts it.
        raise ConfigError(f"{where}.horizon: {config.horizon} s exceeds the shortest kernel memory of {path} "
                          f"({shortest * config.dt:g} s; memories {kernels.memory_s}); pad the kernels "
                          f"(pad_to) or shorten the horizon")
    try:
        return KernelVolterraModel(kernels, P, config.order)
    except ConfigError as exc:
        raise ConfigError(f"{where}.kernels: {exc}") from None


# =========================================================================== the controller
class VolterraMPC(BaseController):
    """Volterra-series MPC (see the module docstring). All interface quantities SI.

    Parameters
    ----------
    config:
        Validated :class:`MPCConfig`.
    model:
        Prediction model for the config's horizon and nodes
        (:class:`ExactVolterraModel` or :class:`KernelVolterraModel`).
    plant:
        Design plant, for the steady state of a pitch reference and the
        terminal cost (its linearisation).
    settings:
        Solver settings; the time limit is capped at 0.8 dt unless
        ``allow_slow`` (offline studies).
    allow_slow:
        Keep a time limit above the control period (not real-time).
    """

    def __init__(self, config: MPCConfig, model: PredictionModel, plant: Any,
                 settings: SolverSettings | None = None, *, allow_slow: bool = False) -> None:
        super().__init__(config.dt)
        self.config = config
        self.model = model
        self.plant = plant
        if model.horizon_steps != config.horizon_steps or model.n_nodes != config.n_nodes:
            raise ConfigError("model horizon or nodes do not match the configuration")
        s = settings or SolverSettings()
        if s.time_limit > 0.8 * config.dt and not allow_slow:
            s = replace(s, time_limit=0.8 * config.dt)
        if config.control_steps == 1 and s.line_search and s.gn_max_iter == SolverSettings.gn_max_iter:
            # Re-solving every step: one real-time iteration per step (see SolverSettings.line_search).
            s = replace(s, gn_max_iter=1, line_search=False)
        self.settings = s
        N = config.horizon_steps
        self._P = interpolation_matrix(N, config.node_steps)  # (N+1, n_nodes)
        lim_deg = config.flap_limit * DEG
        rate = None if config.flap_rate_limit is None else config.flap_rate_limit * DEG
        self.problem = NodalProblem(config.n_nodes, lim_deg,
                                    node_step=None if rate is None else rate * config.node_spacing,
                                    first_step=None if rate is None else rate * config.dt,
                                    hold=config.first_node == "hold", settings=s)
        dt = config.dt
        self._sw = math.sqrt(config.w_pitch * dt)
        self._sh = math.sqrt(config.w_plunge * dt)
        self._sf = math.sqrt(config.w_flap * dt)
        self._terminal = self._terminal_factor() if config.terminal_cost else None
        self._flap_rows = self._sf * self._P if config.w_flap > 0 else np.zeros((0, config.n_nodes))
        self._linear = model.order == 1
        if self._linear:
            with np.errstate(over="ignore", invalid="ignore"):  # absurd kernels: reported by config_warnings
                self._setup_linear()
        self._reset(np.zeros(4), 0.0)

    def config_warnings(self) -> list[str]:
        """Why this controller's solves may fail whatever the state (see :mod:`volterra_mpc.conditioning`)."""
        from volterra_mpc.conditioning import prediction_warnings

        with np.errstate(all="ignore"):
            if self._linear:
                jac = self._lin_Jp
            else:
                zero = np.zeros(self.config.n_nodes)
                jac = self._outputs(self.model.prepare(np.zeros(4)), zero)[2]
        return prediction_warnings(self.plant, self.config.horizon, jac)

    # ------------------------------------------------------------------ set-up
    def _terminal_factor(self) -> np.ndarray:
        """Rows L' (4 x 4) with L L' = terminal_cost * P, P the DARE solution in (mm, deg, mm/s, deg/s)."""
        c = self.config
        M = np.zeros((5, 5))
        M[:4, :4] = np.asarray(self.plant.A, float)
        M[:4, 4] = np.asarray(self.plant.B, float).ravel()
        E = scipy.linalg.expm(M * c.dt)
        T = np.diag([MM, DEG, MM, DEG])
        Ad = T @ E[:4, :4] @ np.linalg.inv(T)
        Bd = (T @ E[:4, 4] * RAD).reshape(4, 1)
        Q = c.dt * np.diag([c.w_plunge, c.w_pitch, 0.0, 0.0]) + 1e-9 * np.eye(4)
        R = np.array([[c.dt * max(c.w_flap, 1e-3 * c.w_pitch)]])
        Pm = scipy.linalg.solve_discrete_are(Ad, Bd, Q, R)
        Pm = 0.5 * (Pm + Pm.T) * float(c.terminal_cost)
        L = np.linalg.cholesky(Pm + 1e-12 * np.eye(4))
        return L.T

    def _terminal_state_map(self) -> np.ndarray:
        """S (4 x 6): state (mm, deg, mm/s, deg/s) at N from [h_{N-2}, h_{N-1}, h_N, a_{N-2}, a_{N-1}, a_N]."""
        dt = self.config.dt
        d = np.array([1.0, -4.0, 3.0]) / (2.0 * dt)  # second-order backward difference
        S = np.zeros((4, 6))
        S[0, 2] = 1.0
        S[1, 5] = 1.0
        S[2, 0:3] = d
        S[3, 3:6] = d
        return S

    def _rows(self, pitch_deg: np.ndarray, plunge_mm: np.ndarray, Jp: np.ndarray, Jh: np.ndarray,
              z: np.ndarray, ref_deg: float, xref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residual vector and Jacobian (w.r.t. nodes in deg) of the whole cost."""
        res = [self._sw * (pitch_deg - ref_deg)]
        jac = [self._sw * Jp]
        if self._sh > 0:
            res.append(self._sh * plunge_mm)
            jac.append(self._sh * Jh)
        if self._flap_rows.shape[0]:
            res.append(self._flap_rows @ z)
            jac.append(self._flap_rows)
        if self._terminal is not None:
            S = self._terminal_state_map()
            y = np.concatenate([plunge_mm[-3:], pitch_deg[-3:]])
            Jy = np.vstack([Jh[-3:], Jp[-3:]])
            res.append(self._terminal @ (S @ y - xref))
            jac.append(self._terminal @ S @ Jy)
        return np.concatenate(res), np.vstack(jac)

    def _outputs(self, ctx: PredictionContext, z_deg: np.ndarray) -> tuple[np.ndarray, ...]:
        p, h, Jp, Jh = ctx.evaluate(z_deg * RAD)
        # d(deg)/d(deg) = d(rad)/d(rad); plunge in mm per deg of flap.
        return p * DEG, h * MM, Jp, Jh * (MM * RAD)

    def _setup_linear(self) -> None:
        """Order 1: residual r = a(x0, ref) + R z with R constant; precompute R, the free response and H."""
        n = self.config.n_nodes
        zero = np.zeros(n)
        ctx0 = self.model.prepare(np.zeros(4))
        p0, h0, Jp, Jh = self._outputs(ctx0, zero)
        free = []
        for s in range(4):
            x = np.zeros(4)
            x[s] = 1.0
            ps, hs, _, _ = self._outputs(self.model.prepare(x), zero)
            free.append((ps - p0, hs - h0))
        self._lin_p0, self._lin_h0 = p0, h0
        self._lin_Fp = np.column_stack([f[0] for f in free])  # deg per SI state unit
        self._lin_Fh = np.column_stack([f[1] for f in free])
        self._lin_Jp, self._lin_Jh = Jp, Jh
        _, R = self._rows(p0, h0, Jp, Jh, zero, 0.0, np.zeros(4))
        self._lin_R = R
        self._lin_H = 2.0 * (R.T @ R)

    # ------------------------------------------------------------------ life cycle
    def _reset(self, state: np.ndarray, t: float) -> None:
        self._plan: np.ndarray | None = None   # flap (rad) at steps 0..N of the current plan
        self._plan_z: np.ndarray | None = None  # its nodes, deg
        self._idx = 0                           # next step of the plan to apply
        self._retry = False
        self._integral = 0.0                    # reference shift, deg
        self._last_command: float | None = None  # what the last update returned, rad
        self._last_solve_inputs: tuple[np.ndarray, float, float] | None = None  # (state, ref deg, ref rad)
        self.last_solution: Solution | None = None
        self.solves = 0
        self.failures = 0

    def _xref(self, ref_rad: float) -> np.ndarray:
        if self._terminal is None:
            return np.zeros(4)
        xs, _ = self.plant.steady_state(ref_rad)
        return np.array([xs[0] * MM, xs[1] * DEG, 0.0, 0.0])

    def _warm(self) -> np.ndarray:
        """The previous plan shifted to now, sampled at the new nodes (deg)."""
        c = self.config
        if self._plan is None:
            return np.full(c.n_nodes, self.applied * DEG)
        idx = np.minimum(self._idx + np.arange(c.n_nodes) * c.node_steps, len(self._plan) - 1)
        return self._plan[idx] * DEG

    def _solve(self, x: np.ndarray, ref_deg: float, ref_rad: float) -> Solution:
        applied = self.applied * DEG
        warm = self._warm()
        xref = self._xref(ref_rad)
        if self._linear:
            p = self._lin_p0 + self._lin_Fp @ x
            h = self._lin_h0 + self._lin_Fh @ x
            zero = np.zeros(self.config.n_nodes)
            a, _ = self._rows(p, h, self._lin_Jp, self._lin_Jh, zero, ref_deg, xref)
            return self.problem.solve_qp(self._lin_H, 2.0 * (self._lin_R.T @ a), applied, warm=warm)
        ctx = self.model.prepare(x)

        def residual(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            p, h, Jp, Jh = self._outputs(ctx, z)
            return self._rows(p, h, Jp, Jh, z, ref_deg, xref)

        return self.problem.solve_gauss_newton(residual, applied, warm)

    def _safe(self, u: float) -> float:
        """``u`` inside the flap bound and the rate limit from the applied flap (finite)."""
        c = self.config
        if not math.isfinite(u):
            u = self.applied
        if c.flap_rate_limit is not None:
            step = c.flap_rate_limit * c.dt
            u = min(max(u, self.applied - step), self.applied + step)
        return min(max(u, -c.flap_limit), c.flap_limit)

    def observe_applied(self, flap: float) -> None:
        """Follow the flap actually applied; in hot standby, stay ready to take over.

        When the applied flap is not what this controller commanded, another
        controller is in charge (or the actuator limited the command): the
        current plan no longer describes the flap in force, so the next
        update re-plans from the measured state and the applied flap. With
        ``integral``, the reference shift is conditioned on the applied flap,
        as a standby PI controller's integrator is: it is set to the shift at
        which the last solve would have commanded the flap in force. The
        first command is affine in the shift while no bound is active, so one
        more solve at a slightly different shift gives it (a secant step);
        where a bound is active the shift restarts from 0 instead. A switch
        to this controller then starts at the flap in force, not from an
        integral wound up against someone else's commands.
        """
        last = self._last_command
        standby = last is not None and math.isfinite(flap) and flap != last
        if standby and self.config.integral:
            self._integral = self._conditioned_shift(flap, last)
        super().observe_applied(flap)
        if standby:
            self._idx = self.config.control_steps  # re-plan at the next update

    def _conditioned_shift(self, flap: float, last: float) -> float:
        """The reference shift (deg) at which the last solve would have commanded ``flap`` (rad)."""
        if self._last_solve_inputs is None:
            return 0.0
        state, ref_deg, reference = self._last_solve_inputs
        lim = self.config.flap_limit * (1.0 - 1e-6)
        if abs(last) >= lim:
            return 0.0
        probe = 1e-3  # deg: small enough to keep the same active set
        sol = self._solve(state, ref_deg + self._integral + probe, reference)
        if not sol.usable or sol.z is None:
            return 0.0
        probed = float((self._P[0] @ sol.z) * RAD)
        slope = (probed - last) / probe  # rad of flap per deg of shift
        if abs(probed) >= lim or abs(slope) < 1e-9:
            return 0.0
        shift = self._integral + (flap - last) / slope
        return shift if abs(shift) <= INTEGRAL_LIMIT_DEG else 0.0

    def _compute(self, t: float, state: np.ndarray, reference: float) -> tuple[float, str, int, dict]:
        beta, status, iterations, detail = self._compute_plan(t, state, reference)
        self._last_command = beta
        return beta, status, iterations, detail

    def _compute_plan(self, t: float, state: np.ndarray, reference: float) -> tuple[float, str, int, dict]:
        c = self.config
        ref_deg = reference * DEG
        if c.integral:
            self._integral += c.integral * c.dt * (ref_deg - state[1] * DEG)
            self._integral = min(max(self._integral, -INTEGRAL_LIMIT_DEG), INTEGRAL_LIMIT_DEG)
        status, iterations = "ok", 0
        detail: dict[str, Any] = {"solved": False}
        if self._plan is None or self._idx >= c.control_steps or self._retry:
            self._last_solve_inputs = (state, ref_deg, reference)
            sol = self._solve(state, ref_deg + self._integral, reference)
            self.last_solution = sol
            self.solves += 1
            iterations = sol.iterations
            detail = {"solved": True, "qp_solves": sol.qp_solves, "cost": sol.cost, "osqp": sol.osqp_status,
                      "solver_status": sol.status}
            if sol.usable:
                assert sol.z is not None
                self._plan_z = sol.z
                self._plan = (self._P @ sol.z) * RAD
                self._idx = 0
                self._retry = False
                status = "ok" if sol.status == "ok" else "solved_inaccurate"
            else:
                self.failures += 1
                self._retry = True
                status = "fallback_shifted_plan" if self._plan is not None else "fallback_hold"
        if self._plan is None:
            u = self.applied
        else:
            u = float(self._plan[min(self._idx, len(self._plan) - 1)])
            self._idx += 1
        return self._safe(u), status, iterations, detail


# =========================================================================== scenario factory
def from_options(options: Mapping[str, Any], context: ControllerContext) -> VolterraMPC:
    """Build a :class:`VolterraMPC` from scenario options; errors name ``context.path``.

    Keys: ``kernels`` (file, or ``exact`` for the plant's own expansion;
    required), ``order`` (1-3, default 1), ``horizon`` (T_H s, 4),
    ``control_horizon`` (T_C s, 2), ``node_spacing`` (dT_D s, 0.25),
    ``w_pitch`` (100), ``w_flap`` (0), ``w_plunge`` (0, per mm^2),
    ``first_node`` (hold | free, hold), ``pad_to`` (s or null),
    ``integral`` (gain 1/s or null), ``terminal_cost`` (factor or null),
    ``time_limit`` (wall-time budget of one solve, s; default 0.8 dt, the
    real-time setting; offline studies such as the thesis tables give a
    longer one so that their numbers do not depend on the machine's load).
    """
    from aeroelastic_control.core.validation import check_keys, choice, integer, number, resolve_file

    path = context.path
    opts = check_keys(options, path, OPTION_KEYS, required=("kernels",))

    def opt_number(key: str, default: float | None, **kw: Any) -> float | None:
        value = opts.get(key, default)
        if value is None:
            return None
        return number(value, f"{path}.{key}", **kw)

    order = integer(opts.get("order", 1), f"{path}.order", minimum=1, maximum=3)
    first = choice(opts.get("first_node", "hold"), f"{path}.first_node", FIRST_NODE_MODES)
    values = dict(
        dt=context.dt, order=order,
        horizon=opt_number("horizon", 4.0, greater=0.0),
        control_horizon=opt_number("control_horizon", 2.0, greater=0.0),
        node_spacing=opt_number("node_spacing", 0.25, greater=0.0),
        w_pitch=opt_number("w_pitch", 100.0, minimum=0.0),
        w_flap=opt_number("w_flap", 0.0, minimum=0.0),
        w_plunge=opt_number("w_plunge", 0.0, minimum=0.0),
        first_node=first,
        pad_to=opt_number("pad_to", None, greater=0.0),
        integral=opt_number("integral", None, minimum=0.0),
        terminal_cost=opt_number("terminal_cost", None, minimum=0.0),
        flap_limit=context.flap_limit if math.isfinite(context.flap_limit) else math.radians(90.0),
        flap_rate_limit=context.flap_rate_limit,
    )
    try:
        config = MPCConfig(**values)
    except ConfigError as exc:
        raise ConfigError(f"{path}.{exc}") from None
    P = interpolation_matrix(config.horizon_steps, config.node_steps)
    kernels = opts["kernels"]
    if kernels == "exact":
        model: PredictionModel = ExactVolterraModel(context.plant, config.dt, P, order)
    else:
        file = resolve_file(kernels, f"{path}.kernels", context.base_dir)
        model = load_kernel_model(file, context.plant, config, P, path)
    limit = opt_number("time_limit", None, greater=0.0)
    if limit is None:
        return VolterraMPC(config, model, context.plant)
    return VolterraMPC(config, model, context.plant, SolverSettings(time_limit=limit), allow_slow=True)
