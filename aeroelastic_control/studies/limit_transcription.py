"""The transcription of the physical limit's problem (:mod:`aeroelastic_control.studies.physical_limit`): the exact run of
a flap sequence, the RK4 step's exact tangent batched over the steps, and the damped Gauss-Newton QP of one
sequential-QP iteration in multiple-shooting form (OSQP, set up once and updated), with the actuator's limits."""

from __future__ import annotations

from typing import TYPE_CHECKING, Callable

import numpy as np
import osqp
import scipy.sparse as sp

from aeroelastic_control.core import osqp_solve
from aeroelastic_sim.simulator import Simulator
from aeroelastic_sim.model import AeroelasticPlant
from aeroelastic_sim.null_controllable import nonlinear_direction
from aeroelastic_sim.unsteady import UnsteadyPlant

if TYPE_CHECKING:  # the problem's type only: physical_limit imports this module
    from aeroelastic_control.studies.physical_limit import LimitProblem

Progress = Callable[[str], None]


def _quiet(_: str) -> None:
    pass


# ---------------------------------------------------------------------------- the exact run and its tangent
def simulate(problem: LimitProblem, flap: np.ndarray) -> np.ndarray:
    """States (N + 1, :attr:`LimitProblem.states`) of the simulator run of ``flap`` (applied through the actuator,
    which passes an admissible sequence unchanged): the mechanical states, then the plant's lag states."""
    sim = _simulator(problem)
    states = np.empty((flap.size + 1, problem.states))
    states[0] = sim.state + sim.aero_state
    for k, u in enumerate(flap):
        sim.step(float(u))
        states[k + 1] = sim.state + sim.aero_state
    return states


def _simulator(problem: LimitProblem) -> Simulator:
    gust = {} if problem.disturbance is None else {"disturbance": problem.disturbance}
    return Simulator(problem.plant, dt=problem.dt, substeps=problem.substeps, limits=problem.limits,
                     initial_state=problem.x0, pitch_stop_deg=1e9, **gust)


def _spring_terms(plant: AeroelasticPlant | UnsteadyPlant) -> tuple[np.ndarray, np.ndarray]:
    """The nonlinear spring's acceleration direction ``e`` (one entry per state) and its coefficients ``c_i`` of
    ``alpha^(i+1)`` (the plant's ``k_alpha[1:]``), so that ``f(x, u) = A x + B u + e * sum c_i alpha^(i+1)``."""
    coeffs = np.asarray(plant.params.k_alpha[1:], dtype=float)
    if coeffs.size == 0 or not np.any(coeffs):
        return np.zeros(plant.A.shape[0]), np.zeros(0)
    return nonlinear_direction(plant), coeffs


def step_jacobians(problem: LimitProblem, states: np.ndarray, flap: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact Jacobians of the RK4 step at each step k: ``A_k = dx_{k+1}/dx_k`` (N, n, n) and
    ``B_k = dx_{k+1}/du_k`` (N, n), by the RK4 tangent batched over the steps (n = :attr:`LimitProblem.states`)."""
    _, A, B = step_tangents(problem, states, flap)
    return A, B


def step_tangents(problem: LimitProblem, states: np.ndarray,
                  flap: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The RK4 step from each ``states[k]`` (k < N) under ``flap[k]``, batched over the steps: the states it reaches
    (N, n), as the simulator's step from there would, and its exact Jacobians ``A_k`` (N, n, n) and ``B_k`` (N, n)
    (:func:`step_jacobians`). ``states`` need not be a run: multiple shooting's states are free variables, and
    ``reached[k] - states[k + 1]`` is its defect."""
    plant = problem.plant
    A, B = plant.A, plant.B[:, 0]
    ns = problem.states
    e, c = _spring_terms(plant)
    powers = np.arange(2, c.size + 2)

    n = flap.size
    h = problem.dt / problem.substeps
    gust = _stage_gusts(problem, n)  # (N, 2 substeps + 1) m/s at every half sub-step, or None

    def f(X: np.ndarray, u: np.ndarray, stage: int) -> np.ndarray:
        out = X @ A.T + u[:, None] * B
        if gust is not None:
            out += np.outer(gust[:, stage], problem.plant.G[:, 0])
        if c.size:
            out += np.outer((X[:, 1:2] ** powers) @ c, e)
        return out

    def jac(X: np.ndarray) -> np.ndarray:
        J = np.broadcast_to(A, (X.shape[0], ns, ns)).copy()
        if c.size:
            slope = (X[:, 1:2] ** (powers - 1)) @ (c * powers)
            J[:, :, 1] += slope[:, None] * e
        return J

    Bu = np.zeros((ns, ns + 1))
    Bu[:, ns] = B
    X = np.array(states[:-1], dtype=float)
    D = np.zeros((n, ns, ns + 1))
    D[:, :, :ns] = np.eye(ns)
    for j in range(problem.substeps):
        K1 = f(X, flap, 2 * j)
        D1 = jac(X) @ D + Bu
        X2, DX2 = X + 0.5 * h * K1, D + 0.5 * h * D1
        K2 = f(X2, flap, 2 * j + 1)
        D2 = jac(X2) @ DX2 + Bu
        X3, DX3 = X + 0.5 * h * K2, D + 0.5 * h * D2
        K3 = f(X3, flap, 2 * j + 1)
        D3 = jac(X3) @ DX3 + Bu
        X4, DX4 = X + h * K3, D + h * D3
        K4 = f(X4, flap, 2 * j + 2)
        D4 = jac(X4) @ DX4 + Bu
        X = X + h / 6.0 * (K1 + 2.0 * K2 + 2.0 * K3 + K4)
        D = D + h / 6.0 * (D1 + 2.0 * D2 + 2.0 * D3 + D4)
    return X, D[:, :, :ns], D[:, :, ns]


def _stage_gusts(problem: LimitProblem, n: int) -> np.ndarray | None:
    """The gust (m/s) at every half sub-step of each step, as the simulator feeds it to RK4's stages."""
    if problem.disturbance is None:
        return None
    h2 = problem.dt / problem.substeps / 2.0
    offsets = tuple(i * h2 for i in range(2 * problem.substeps + 1))
    return np.array([problem.disturbance.step_values(k, offsets) for k in range(n)], dtype=float)


# ---------------------------------------------------------------------------- one QP
class _StepQP:
    """The damped Gauss-Newton QP of one iteration, in ``z = (dx_1 .. dx_N, du_0 .. du_{N-1})``.

    Its sparsity never changes (dynamics rows, flap bounds, rate rows), so OSQP is set up once and each
    iteration only updates the values: the symbolic factorisation is reused.
    """

    def __init__(self, problem: LimitProblem, eps: float, progress: Progress = _quiet) -> None:
        self.problem = problem
        self.progress = progress
        self.n = n = problem.steps
        self.ns = ns = problem.states
        self.nx = nx = ns * n
        k = np.arange(n)
        i = np.arange(ns)
        # Dynamics: dx_{k+1} - A_k dx_k - B_k du_k = 0 (dx_0 = 0: the initial state is given).
        eye_r = (ns * k[:, None] + i).ravel()
        a_r = np.broadcast_to((ns * k[1:, None, None] + i[:, None]), (n - 1, ns, ns)).ravel()
        a_c = np.broadcast_to((ns * (k[1:, None, None] - 1) + i[None, :]), (n - 1, ns, ns)).ravel()
        b_r = eye_r
        b_c = np.repeat(nx + k, ns)
        rows = [eye_r, a_r, b_r, nx + k]
        cols = [eye_r, a_c, b_c, nx + k]
        # Rows: dynamics 0..ns n-1, flap bounds ns n..(ns+1) n-1, rates u_k - u_{k-1} (ns+1) n..(ns+2) n-1.
        if problem.limits.flap_rate_limit is not None:
            rows += [nx + n + k, nx + n + k[1:]]
            cols += [nx + k, nx + k[1:] - 1]
        self._rows, self._cols = np.concatenate(rows), np.concatenate(cols)
        self._m = nx + n + (n if problem.limits.flap_rate_limit is not None else 0)
        self.solver: osqp.OSQP | None = None
        self.eps = eps

    def _constraint_matrix(self, Ak: np.ndarray, Bk: np.ndarray) -> sp.csc_matrix:
        n = self.n
        vals = [np.ones(self.nx), -Ak[1:].ravel(), -Bk.ravel(), np.ones(n)]
        if self.problem.limits.flap_rate_limit is not None:
            vals += [np.ones(n), -np.ones(n - 1)]
        return sp.csc_matrix((np.concatenate(vals), (self._rows, self._cols)), shape=(self._m, self.nx + n))

    def solve(self, flap: np.ndarray, residual: np.ndarray, Ak: np.ndarray, Bk: np.ndarray,
              damping: float) -> tuple[np.ndarray, np.ndarray] | None:
        """The flap step (N,) and the state step it predicts (N + 1, n states), or None when OSQP finds no
        solution."""
        n, nx, ns, problem = self.n, self.nx, self.ns, self.problem
        # Cost: sum over samples 1..N of (res_k + d alpha_k)^2, plus damping |du|^2 (sample 0 is fixed).
        diag = np.zeros(nx + n)
        diag[1:nx:ns] = 2.0
        diag[nx:] = 2.0 * damping
        q = np.zeros(nx + n)
        q[1:nx:ns] = 2.0 * residual[1:]
        lim = problem.limits.flap_limit
        lower, upper = [np.zeros(nx), -lim - flap], [np.zeros(nx), lim - flap]
        if problem.limits.flap_rate_limit is not None:
            step = problem.limits.flap_rate_limit * problem.dt
            moved = np.diff(np.concatenate([[0.0], flap]))
            lower.append(-step - moved)
            upper.append(step - moved)
        P, A = sp.diags(diag, format="csc"), self._constraint_matrix(Ak, Bk)
        l, u = np.concatenate(lower), np.concatenate(upper)
        if self.solver is None:
            self.solver = osqp.OSQP()
            self.solver.setup(P, q, A, l, u, eps_abs=self.eps, eps_rel=self.eps, max_iter=100_000, polishing=True,
                              verbose=False)
            self.progress(f"  {n} steps: each iteration solves a QP of {nx + n} variables, {A.shape[0]} constraints "
                          f"and {A.nnz} constraint nonzeros; solving the first")
        else:
            self.solver.update(q=q, l=l, u=u, Px=P.data, Ax=A.data)
        result = osqp_solve.solve(self.solver)  # Ctrl-C during it: KeyboardInterrupt, never a failed step
        if result.info.status not in ("solved", "solved inaccurate") or result.x is None:
            return None
        dx = np.vstack([np.zeros((1, ns)), np.asarray(result.x[:nx], dtype=float).reshape(n, ns)])
        return np.asarray(result.x[nx:], dtype=float), dx


def _admissible(problem: LimitProblem, flap: np.ndarray) -> np.ndarray:
    """``flap`` moved onto the actuator's limits (OSQP's solutions violate them by up to its tolerance)."""
    lim = problem.limits.flap_limit
    out = np.clip(flap, -lim, lim)
    if problem.limits.flap_rate_limit is not None:
        step = problem.limits.flap_rate_limit * problem.dt
        previous = 0.0
        for k in range(out.size):
            out[k] = min(max(out[k], previous - step), previous + step)
            previous = out[k]
    return out
