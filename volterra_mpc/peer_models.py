"""The data-driven peers' prediction models for the MPC (issue 30, docs/peers.md): a learned model flown by the
same :class:`volterra_mpc.controller.VolterraMPC` as the Volterra kernels, through the same
:class:`volterra_mpc.models.PredictionModel` interface (``prepare(x0)`` with the measured state, SI; then
``evaluate(nodes)``: pitch and plunge at samples 1..N and their Jacobian with respect to the plan's nodes).

Two shapes cover the peers:

* :class:`LiftedLinear`: ``z+ = A z + B u``, ``y = C z`` with ``z = lift(x)``: the subspace (N4SID) model, its
  state a linear map of the measured state, and the Koopman model (EDMDc), its state the observables of the
  measured state. The prediction is affine in the nodes, so the MPC solves the order-1 condensed QP (a
  constant Hessian, set up once in OSQP); the free response comes from the lifted state, which for a
  nonlinear lift is not affine in the measured state (:attr:`LiftedLinearPrediction.affine_in_state` False:
  the controller then evaluates it each solve instead of from per-state tables).
* :class:`PolynomialField`: ``x' = Xi theta(x, u)``, a polynomial vector field (SINDy with control), integrated
  by RK4 with the flap held over each step. Nonlinear in the nodes: the MPC's Gauss-Newton path linearises it
  along the plan at each iteration (the forward sensitivity of the RK4 rollout, exact for the discrete map), the
  rollout solved over the whole horizon at once (:mod:`volterra_mpc.peer_rollout`). The NARX model
  (:mod:`volterra_mpc.peer_narx`) takes the same path.

Units: the models work in the cost's units (state in mm, deg, mm/s, deg/s; flap in deg; outputs pitch deg
and plunge mm) and convert to and from SI at the interface. Time convention of the MPC: the flap ``u_j`` of the
plan (``P[j] @ nodes``) is held over step j, the prediction is the output at samples 1..N.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np

from aeroelastic_control.core.units import DEG, MM
from volterra_mpc.peer_rollout import rollout, sensitivity
from volterra_mpc.predictor import Prediction

#: Scale of each state component into the cost's units (mm, deg, mm/s, deg/s).
STATE_SCALE = np.array([MM, DEG, MM, DEG])
#: Output rows of the state in the cost's units: (pitch deg, plunge mm).
OUTPUT_ROWS = (1, 0)
#: From the outputs in the cost's units to SI (pitch rad, plunge m).
OUTPUT_TO_SI = np.array([1.0 / DEG, 1.0 / MM])


# =========================================================================== polynomial features
@dataclass(frozen=True)
class Monomials:
    """Monomials ``prod_i v_i ** powers[j, i]`` of a vector v, and their Jacobian (the library of SINDy and of
    the Koopman model's polynomial observables; ``powers`` in pysindy's ``PolynomialLibrary.powers_`` layout)."""

    powers: np.ndarray
    """Exponents, shape (n_features, n_variables), integers >= 0."""

    def __post_init__(self) -> None:
        p = np.asarray(self.powers, dtype=int)
        object.__setattr__(self, "powers", p)
        object.__setattr__(self, "_degree", int(p.max(initial=0)))
        n = p.shape[1]
        # d/dv_i: coefficient p[:, i] and the exponents with p[:, i] lowered by one (0 where p[:, i] = 0).
        object.__setattr__(self, "_lowered", [np.where(np.arange(n) == i, np.maximum(p - 1, 0), p) for i in range(n)])

    @property
    def n_features(self) -> int:
        return self.powers.shape[0]

    def _table(self, v: np.ndarray) -> np.ndarray:
        """``v_i ** k`` for k = 0..degree, shape (degree + 1, n_variables)."""
        return np.asarray(v, dtype=float)[None, :] ** np.arange(self._degree + 1)[:, None]

    def values(self, v: np.ndarray) -> np.ndarray:
        """Features of one vector, shape (n_features,)."""
        table = self._table(v)
        cols = np.arange(self.powers.shape[1])
        return np.prod(table[self.powers, cols], axis=1)

    def batch(self, V: np.ndarray) -> np.ndarray:
        """Features of each row of V, shape (rows, n_features)."""
        V = np.asarray(V, dtype=float)
        return np.prod(V[:, None, :] ** self.powers[None, :, :], axis=2)

    def jacobian(self, v: np.ndarray) -> np.ndarray:
        """d features / d v, shape (n_features, n_variables)."""
        table = self._table(v)
        cols = np.arange(self.powers.shape[1])
        out = np.empty(self.powers.shape, dtype=float)
        for i, lowered in enumerate(self._lowered):
            out[:, i] = self.powers[:, i] * np.prod(table[lowered, cols], axis=1)
        return out


def monomial_powers(n_variables: int, degree: int, *, bias: bool) -> np.ndarray:
    """Every exponent vector of total degree 1..degree (and 0 with ``bias``), in pysindy's order (by degree,
    then lexicographic with the first variable's exponent highest): the identity comes first after the bias."""
    rows: list[tuple[int, ...]] = [(0,) * n_variables] if bias else []
    for total in range(1, degree + 1):
        level: list[tuple[int, ...]] = []

        def extend(prefix: tuple[int, ...], left: int) -> None:
            if len(prefix) == n_variables - 1:
                level.append(prefix + (left,))
                return
            for k in range(left, -1, -1):
                extend(prefix + (k,), left - k)

        extend((), total)
        rows.extend(level)
    return np.array(rows, dtype=int).reshape(-1, n_variables)


@dataclass(frozen=True)
class TensorPolynomial:
    """A polynomial map of degree <= 3, ``f(w) = c0 + C1 w + C2 (w w) + C3 (w w w)`` with symmetric tensors, so that
    f and its Jacobian (``C1 + 2 C2 w + 3 C3 (w w)``) at many points are a few matrix products (the SINDy field,
    the NARX model's one-step map)."""

    c0: np.ndarray
    """Shape (m,)."""
    c1: np.ndarray
    """Shape (m, n)."""
    c2: np.ndarray
    """Shape (m, n, n)."""
    c3: np.ndarray
    """Shape (m, n, n, n)."""

    @classmethod
    def of(cls, coefficients: np.ndarray, powers: np.ndarray) -> "TensorPolynomial":
        """``coefficients @ monomials(w)`` (``coefficients`` (m, n_features), ``powers`` (n_features, n))."""
        powers = np.asarray(powers, dtype=int)
        m, n = coefficients.shape[0], powers.shape[1]
        if int(powers.sum(axis=1).max(initial=0)) > 3:
            raise ValueError("a polynomial of degree at most 3")
        tensors = [np.zeros((m,) + (n,) * d) for d in range(4)]
        for j, p in enumerate(powers):
            indices = [i for i in range(n) for _ in range(p[i])]
            perms = set(itertools.permutations(indices))
            for perm in perms:
                tensors[len(indices)][(slice(None),) + perm] += coefficients[:, j] / len(perms)
        return cls(*tensors)

    def __post_init__(self) -> None:
        m, n = self.c1.shape
        # The flattened forms: rows (output, variable) of the Jacobian's parts, and the map's.
        object.__setattr__(self, "_c2rows", self.c2.reshape(m * n, n))
        object.__setattr__(self, "_c2flat", self.c2.reshape(m, n * n))
        object.__setattr__(self, "_c3rows", self.c3.reshape(m * n, n * n))
        object.__setattr__(self, "_c3flat", self.c3.reshape(m, n ** 3))
        object.__setattr__(self, "_cubic", bool(np.any(self.c3)))

    def values(self, W: np.ndarray) -> np.ndarray:
        """f at each row of W (K, n), shape (K, m)."""
        K = len(W)
        WW = (W[:, :, None] * W[:, None, :]).reshape(K, -1)
        f = self.c0 + W @ self.c1.T + WW @ self._c2flat.T
        if self._cubic:
            f = f + (WW[:, :, None] * W[:, None, :]).reshape(K, -1) @ self._c3flat.T
        return f

    def jacobian(self, W: np.ndarray) -> np.ndarray:
        """d f / d w at each row of W, shape (K, m, n)."""
        K, (m, n) = len(W), self.c1.shape
        J = self.c1[None] + 2.0 * (W @ self._c2rows.T).reshape(K, m, n)
        if self._cubic:
            WW = (W[:, :, None] * W[:, None, :]).reshape(K, n * n)
            J = J + 3.0 * (WW @ self._c3rows.T).reshape(K, m, n)
        return J


# =========================================================================== lifted linear models
@dataclass(frozen=True)
class Lift:
    """The lifted state ``z`` of a measured state x (SI): ``z = T (x * STATE_SCALE)`` (``linear``), the monomials
    of ``s = x * STATE_SCALE / scale`` (``polynomial``; the first 4 features are then s), or s followed by the
    Gaussian radial basis functions ``exp(-|s - c_i|^2 / (2 width^2))`` of the ``centers`` (``rbf``)."""

    kind: str
    """``linear``, ``polynomial`` or ``rbf``."""
    matrix: np.ndarray | None = None
    """``linear``: T, shape (n_z, 4)."""
    monomials: Monomials | None = None
    """``polynomial``: the observables."""
    scale: np.ndarray | None = None
    """``polynomial``, ``rbf``: the state's scale in the cost's units (the record's spread), shape (4,)."""
    centers: np.ndarray | None = None
    """``rbf``: the centres in the scaled state, shape (n_centers, 4)."""
    width: float = 1.0
    """``rbf``: the Gaussians' width in the scaled state."""

    @property
    def affine(self) -> bool:
        """Whether z is affine in x (then so is the prediction's free response)."""
        if self.kind == "rbf":
            return False
        return self.kind == "linear" or int(self.monomials.powers.sum(axis=1).max()) <= 1

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self.batch(np.asarray(x, dtype=float)[None, :])[0]

    def batch(self, X: np.ndarray) -> np.ndarray:
        """z of each row of X (SI), shape (rows, n_z)."""
        V = np.asarray(X, dtype=float) * STATE_SCALE
        if self.kind == "linear":
            return V @ self.matrix.T
        if self.kind == "polynomial":
            return self.monomials.batch(V / self.scale)
        S = V / self.scale
        distance2 = np.sum((S[:, None, :] - self.centers[None, :, :]) ** 2, axis=2)
        return np.hstack([S, np.exp(-0.5 * distance2 / self.width ** 2)])


@dataclass(frozen=True)
class LiftedLinear:
    """``z+ = A z + B u``, ``y = C z``, ``z = lift(x)``: u the flap in deg, y = [pitch deg, plunge mm]."""

    A: np.ndarray
    B: np.ndarray
    """Shape (n_z,)."""
    C: np.ndarray
    """Shape (2, n_z)."""
    lift: Lift

    def simulate(self, x0: np.ndarray, flap_deg: np.ndarray) -> np.ndarray:
        """Outputs (pitch deg, plunge mm) at samples 1..len(flap), shape (len, 2)."""
        z = self.lift(x0)
        out = np.empty((len(flap_deg), 2))
        for k, u in enumerate(flap_deg):
            z = self.A @ z + self.B * u
            out[k] = self.C @ z
        return out

    def prediction(self, P: np.ndarray) -> "LiftedLinearPrediction":
        """The MPC's prediction model over the node interpolation ``P`` (shape (N + 1, n_nodes))."""
        return LiftedLinearPrediction(self, P)


class LiftedLinearPrediction:
    """:class:`LiftedLinear` as a :class:`volterra_mpc.models.PredictionModel` (order 1: the condensed QP)."""

    order = 1

    def __init__(self, model: LiftedLinear, P: np.ndarray) -> None:
        N = P.shape[0] - 1
        self.horizon_steps, self.n_nodes = N, P.shape[1]
        self.model = model
        self.affine_in_state = model.lift.affine
        A, B, C = np.asarray(model.A, float), np.asarray(model.B, float).reshape(-1), np.asarray(model.C, float)
        free = np.empty((N + 1, 2, A.shape[0]))  # C A^n, n = 0..N
        power = np.eye(A.shape[0])
        for n in range(N + 1):
            free[n] = C @ power
            power = A @ power
        self._free = free[1:]  # samples 1..N
        markov = free[:N] @ B  # (N, 2): output at lag i + 1 per unit flap, C A^i B
        lag = np.arange(N)[:, None] - np.arange(N)[None, :]  # sample n + 1 from the flap over step j: lag n - j
        toeplitz = np.where((lag >= 0)[:, :, None], markov[np.maximum(lag, 0)], 0.0)  # (N, N, 2)
        flap_response = np.einsum("njo,jq->onq", toeplitz, P[:N])  # (2, N, n_nodes), per deg of node
        self._jacobian = flap_response * (OUTPUT_TO_SI[:, None, None] * DEG)  # SI per rad of node

    def prepare(self, x0: np.ndarray) -> "_LinearContext":
        free = (self._free @ self.model.lift(x0)).T * OUTPUT_TO_SI[:, None]  # (2, N) SI
        return _LinearContext(free, self._jacobian)


class _LinearContext:
    def __init__(self, free: np.ndarray, jacobian: np.ndarray) -> None:
        self.free, self.jacobian = free, jacobian

    def evaluate(self, nodes: np.ndarray) -> Prediction:
        y = self.free + self.jacobian @ np.asarray(nodes, dtype=float)
        return Prediction(y[0], y[1], self.jacobian[0], self.jacobian[1])


# =========================================================================== polynomial vector field (SINDy)
@dataclass(frozen=True)
class PolynomialField:
    """``v' = coefficients @ theta([v, u])``, v the state in the cost's units, u the flap in deg, integrated by
    RK4 over each step of ``dt`` (``substeps`` RK4 steps per step) with the flap held."""

    coefficients: np.ndarray
    """Shape (4, n_features)."""
    monomials: Monomials
    """theta, over the 5 variables (h, alpha, hdot, alphadot, flap) in the cost's units."""
    dt: float
    substeps: int = 1

    def __post_init__(self) -> None:
        if self.monomials.powers.shape[1] != 5:
            raise ValueError("a polynomial field of the 5 variables (state, flap)")
        object.__setattr__(self, "_poly", TensorPolynomial.of(self.coefficients, self.monomials.powers))

    def derivative(self, v: np.ndarray, u: float) -> np.ndarray:
        """``v'`` at (v, u)."""
        return self._poly.values(np.append(v, u)[None, :])[0]

    def jacobian(self, v: np.ndarray, u: float) -> np.ndarray:
        """d v' / d (v, u), shape (4, 5)."""
        return self._poly.jacobian(np.append(v, u)[None, :])[0]

    def step(self, v: np.ndarray, u: float) -> np.ndarray:
        """The state one step later (``substeps`` RK4 steps with the flap held)."""
        h = self.dt / self.substeps
        for _ in range(self.substeps):
            k1 = self.derivative(v, u)
            k2 = self.derivative(v + 0.5 * h * k1, u)
            k3 = self.derivative(v + 0.5 * h * k2, u)
            k4 = self.derivative(v + h * k3, u)
            v = v + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        return v

    # ------------------------------------------------------------------ many steps at once (peer_rollout)
    n_state = 4
    output_rows = OUTPUT_ROWS

    def initial_state(self, x0: np.ndarray) -> np.ndarray:
        """The map's state at the measured state x0 (SI): the state in the cost's units."""
        return np.asarray(x0, dtype=float) * STATE_SCALE

    def step_batch(self, V: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One RK4 step (``substeps`` of them) from each row of V with the flap u held, and d v+ / d v (K, 4, 4)
        and d v+ / d u (K, 4): :meth:`step` on every row at once."""
        h = self.dt / self.substeps
        u = np.asarray(u, dtype=float)[:, None]
        v = np.asarray(V, dtype=float)
        D = np.broadcast_to(np.eye(4, 5), (len(v), 4, 5)).copy()
        for substep in range(self.substeps):
            stages, k = [], []
            for c in (0.0, 0.5, 0.5, 1.0):
                vi = v if not k else v + c * h * k[-1]
                Wi = np.hstack([vi, u])
                stages.append(Wi)
                k.append(self._poly.values(Wi))
            J = self._poly.jacobian(np.vstack(stages)).reshape(4, len(v), 4, 5)  # every stage's d v' / d (v, u)
            d, total = None, np.zeros_like(D)
            for i, (c, weight) in enumerate(zip((0.0, 0.5, 0.5, 1.0), (1.0, 2.0, 2.0, 1.0))):
                if d is None and substep == 0:
                    d = J[0].copy()  # D is [I 0] here: J_v D + J_u e_u is J itself (the same numbers, no product)
                else:
                    d = J[i, :, :, :4] @ (D if d is None else D + c * h * d)
                    d[:, :, 4] += J[i, :, :, 4]
                total += weight * d
            D = D + h / 6.0 * total
            v = v + h / 6.0 * (k[0] + 2 * k[1] + 2 * k[2] + k[3])
        return v, D[:, :, :4], D[:, :, 4]

    def simulate(self, x0: np.ndarray, flap_deg: np.ndarray) -> np.ndarray:
        """Outputs (pitch deg, plunge mm) at samples 1..len(flap), shape (len, 2)."""
        v = np.asarray(x0, dtype=float) * STATE_SCALE
        out = np.empty((len(flap_deg), 2))
        for k, u in enumerate(flap_deg):
            v = self.step(v, float(u))
            out[k] = v[list(OUTPUT_ROWS)]
        return out

    def prediction(self, P: np.ndarray) -> "PolynomialFieldPrediction":
        return PolynomialFieldPrediction(self, P)


class PolynomialFieldPrediction:
    """:class:`PolynomialField` as a :class:`volterra_mpc.models.PredictionModel`: a nonlinear prediction, so the
    MPC takes its Gauss-Newton path (``order`` 2), each iteration linearised along the plan. The rollout and its
    Jacobian are solved over the whole horizon at once (:mod:`volterra_mpc.peer_rollout`), from the last
    trajectory as the guess."""

    order = 2

    def __init__(self, model: "PolynomialField | Any", P: np.ndarray) -> None:
        self.horizon_steps, self.n_nodes = P.shape[0] - 1, P.shape[1]
        self.model = model
        self._P = np.asarray(P, dtype=float)[:-1]
        self._last: np.ndarray | None = None  # the last trajectory solved (N + 1, n): the next one's guess

    def prepare(self, x0: np.ndarray) -> "MapContext":
        return MapContext(self, self.model.initial_state(np.asarray(x0, dtype=float)))

    def guess(self, s0: np.ndarray) -> np.ndarray | None:
        """The last trajectory, shifted by the steps (0..10) whose state is nearest ``s0``, as a Newton guess."""
        last = self._last
        if last is None:
            return None
        shift = int(np.argmin(np.sum((last[:11] - s0) ** 2, axis=1)))
        return np.concatenate([last[shift:], np.repeat(last[-1:], shift, axis=0)])


class MapContext:
    """One solve's prediction of a :class:`volterra_mpc.peer_rollout.BatchedMap` model from the state ``s0``."""

    def __init__(self, prediction: PolynomialFieldPrediction, s0: np.ndarray) -> None:
        self.prediction, self.s0 = prediction, s0
        self._guess = prediction.guess(s0)

    def evaluate(self, nodes: np.ndarray) -> Prediction:
        pr = self.prediction
        flap = pr._P @ (np.asarray(nodes, dtype=float) * DEG)  # deg over steps 0..N-1
        rows = list(pr.model.output_rows)
        # A plan the model diverges under gives a non-finite prediction, which the MPC reports (a failed solve).
        with np.errstate(over="ignore", invalid="ignore"):
            S, A, B, _ = rollout(pr.model, self.s0, flap, self._guess)
            J = sensitivity(A, B, pr._P)[:, rows].transpose(1, 0, 2)  # (2, N, n_nodes), deg per deg
        if np.all(np.isfinite(S)):
            self._guess = pr._last = S
        y = S[1:, rows].T * OUTPUT_TO_SI[:, None]
        J = J * (OUTPUT_TO_SI[:, None, None] * DEG)
        return Prediction(y[0], y[1], J[0], J[1])
