"""Multiple shooting for the physical limit: the start that needs no trajectory to start from.

:func:`aeroelastic_control.studies.physical_limit.solve_limit` iterates on exactly simulated runs, so it needs a
flap history whose run stays bounded. Above the flutter speed under a flap-rate limit there may be none among its
starts although a bounded optimum exists: 30 m/s from 5 deg under 100 deg/s (issue 31), where zero flap, the LQR,
the rate-free optimum tracked by it and two MPCs all diverge, and where the optimum (1.4215 deg) is a flap riding
its rate limit for three swings, another trajectory than the optima of the neighbouring cases, so that no
continuation from them reaches it. :func:`multiple_shooting` needs no such run: the states ``x_1 .. x_N`` are
variables beside the flaps, and the dynamics are constraints that hold only at the solution, as in IPOPT's
multiple shooting from zero (``test/test_limit_edge.py::casadi_limit``), by a different method:

* Gauss-Newton on the run's metric ``sum (alpha_k - r_k)^2``, from zero flap and zero states (``x_0`` the case's).
  Each iteration linearises the RK4 step at every ``(x_k, u_k)`` (:func:`~aeroelastic_control.studies.limit_transcription.step_tangents`:
  the step's end and its exact tangent, batched) and solves the QP in the steps ``(du, dx)``: the linearised
  dynamics ``dx_{k+1} = A_k dx_k + B_k du_k + d_k`` with the defect ``d_k = F(x_k, u_k) - x_{k+1}``, so that a
  full step closes the defects but for the nonlinear spring's second-order part, and the flap and rate limits on
  ``u + du``. Full steps: the spring's nonlinearity is mild at the pitch of these runs, and the iteration
  converged in 4-12 steps on the cases measured (defects 1e-12 or less).
* The flap limits of each QP are elastic (an exact L1 penalty :data:`ELASTIC_WEIGHT` per rad of violation): above
  the flutter speed the linearisation at an iterate of large defects may have no flap within the limits that
  keeps its unstable mode bounded, so that the QP's states would be astronomically large (e^88 over 10 s at
  30 m/s: numerically infeasible, as OSQP found it in an earlier attempt, docs/where_mpc_wins.md); with the
  penalty every QP has a moderate solution, and the violation vanishes as the defects do.
* Each QP is solved by :func:`interior_point_qp`: a primal-dual interior point (Mehrotra's predictor-corrector),
  one sparse LU factorisation (SuperLU) of the KKT system per iteration, 13-25 iterations. An interior point
  copes with the chain of unstable steps where OSQP's first-order iterations crawled.

The result is the converged flaps and states (:class:`ShootingRun`);
:func:`~aeroelastic_control.studies.physical_limit.limit_of_scenario` moves the flaps onto the limits, runs them
through the simulator stabilised by the LQR along the states found, and reports that run: a metric of a real run,
as every limit it reports. Measured (2-core machine, shooting alone): 30 m/s under 100 deg/s 1.4215108 deg, 8
iterations, 3.5 s (IPOPT 1.4214620 with its bounds relaxed by 1e-8, 1.4215108 without); 29 m/s under 100 deg/s
0.9238854, 6 iterations, 2.4 s (IPOPT 0.9238833); 40 m/s 0.9589273, 1.2 s.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from aeroelastic_control.studies.limit_transcription import simulate, step_tangents

if TYPE_CHECKING:  # the problem's type only: physical_limit imports this module
    from aeroelastic_control.studies.physical_limit import LimitProblem, LimitSettings

Progress = Callable[[str], None]

ELASTIC_WEIGHT = 1e3
"""Cost (units of J, rad^2) per rad by which a QP's flap or rate row is exceeded: far above the multipliers of the
limits at a feasible iterate (an exact penalty: a QP with a solution within the limits has that one), and low
enough that the interior point converges where the QP is nearly infeasible (1e4 did not, within 80 iterations)."""
DAMPING = 1e-8
"""Weight on the squared flap step (units of J per rad^2): only makes each QP strictly convex in the flaps (a flap
that moves no pitch, late in the run); at the solution the step, and so this term, is zero."""
DEFECT_TOLERANCE = 1e-10
"""Converged when every defect (SI) is below this and the cost moved by less than the settings' tolerance."""
VIOLATION_TOLERANCE = 1e-9
"""Most excess (rad) of the converged flap over its limits: the interior point's tolerance; moving the flap onto
the limits then changes its run by round-off."""
DIVERGED_PITCH = math.radians(60.0)
"""An iterate whose |pitch| passes this (rad) anywhere is taken as lost (the starts' bound)."""


@dataclass(frozen=True)
class ShootingRun:
    """The result of :func:`multiple_shooting`."""

    flap: np.ndarray
    """Flap over each step, rad, (N,): within the limits up to the elastic penalty's remainder."""
    states: np.ndarray
    """States at each sample, (N + 1, n): the RK4 steps of ``flap`` up to ``defect``."""
    iterations: int
    converged: bool
    defect: float
    """Largest defect of the last linearisation, SI."""
    violation: float
    """Largest excess of ``flap`` over the flap and rate limits, rad: the elastic penalty's remainder, which stays
    where no flap within the limits keeps the linearised run bounded (no bounded run found)."""


def multiple_shooting(problem: LimitProblem, settings: LimitSettings, progress: Progress,
                      t0: float | None = None) -> ShootingRun | None:
    """Gauss-Newton multiple shooting from zero flap and zero states (module docstring); None when an iterate
    leaves the pitch bound or is not finite."""
    t0 = time.perf_counter() if t0 is None else t0
    n = problem.steps
    states = np.zeros((n + 1, problem.states))
    states[0] = simulate(problem, np.zeros(0))[0]  # x_0 with the lag states of steady flow, as the runs start
    flap = np.zeros(n)
    cost, defect, converged, iterations = math.inf, math.inf, False, 0
    while iterations < settings.max_iterations and not converged:
        if settings.time_limit_s is not None and time.perf_counter() - t0 > settings.time_limit_s:
            progress(f"  multiple shooting: time limit {settings.time_limit_s:g} s reached after {iterations} "
                     "iterations")
            break
        iterations += 1
        du, dx, defect, qp_iterations = _step(problem, states, flap)
        flap, states = flap + du, states + dx
        if not (np.all(np.isfinite(states)) and np.max(np.abs(states[:, 1])) < DIVERGED_PITCH):
            progress(f"  multiple shooting: iteration {iterations} left the pitch bound")
            return None
        previous, cost = cost, _cost(problem, states)
        progress(f"  multiple shooting: iteration {iterations}: defect {defect:.1e}, "
                 f"RMSE {math.degrees(math.sqrt(cost / (n + 1))):.6f} deg ({qp_iterations} interior-point iterations)")
        converged = defect < DEFECT_TOLERANCE and abs(previous - cost) <= settings.tolerance * cost
    violation = _violation(problem, flap)
    if violation > VIOLATION_TOLERANCE:
        progress(f"  multiple shooting: its flap exceeds the actuator's limits by {math.degrees(violation):.2g} deg "
                 "(the elastic limits' remainder): no bounded run within them found")
    return ShootingRun(flap, states, iterations, converged and violation <= VIOLATION_TOLERANCE, defect, violation)


def _violation(problem: LimitProblem, flap: np.ndarray) -> float:
    excess = [np.abs(flap) - problem.limits.flap_limit, np.zeros(1)]
    if problem.limits.flap_rate_limit is not None:
        excess.append(np.abs(np.diff(np.concatenate([[0.0], flap]))) - problem.limits.flap_rate_limit * problem.dt)
    return float(max(np.max(e) for e in excess))


def _cost(problem: LimitProblem, states: np.ndarray) -> float:
    err = states[:, 1] - problem.reference
    return float(err @ err)


def _step(problem: LimitProblem, states: np.ndarray,
          flap: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, int]:
    """One Gauss-Newton step: ``(du, dx, largest defect before it, interior-point iterations)``."""
    n, ns = problem.steps, problem.states
    reached, A, B = step_tangents(problem, states, flap)
    defect = reached - states[1:]
    nv = ns + 1                                  # variables per step: u_k, then x_{k+1}
    iu = np.arange(n) * nv
    ix = iu[:, None] + 1 + np.arange(ns)
    rows = np.arange(n * ns).reshape(n, ns)
    # Dynamics rows: dx_{k+1} - A_k dx_k - B_k du_k = d_k (dx_0 = 0: the initial state is given).
    Aeq = sp.csc_matrix((np.concatenate([np.ones(n * ns), -B.ravel(), -A[1:].ravel()]),
                         (np.concatenate([rows.ravel(), rows.ravel(),
                                          np.broadcast_to(rows[1:, :, None], (n - 1, ns, ns)).ravel()]),
                          np.concatenate([ix.ravel(), np.repeat(iu, ns),
                                          np.broadcast_to(ix[:-1, None, :], (n - 1, ns, ns)).ravel()]))),
                        shape=(n * ns, n * nv))
    G, h, elastic = _limit_rows(problem, flap, iu, n * nv)
    p_diag, q = np.zeros(n * nv + elastic), np.zeros(n * nv + elastic)
    p_diag[ix[:, 1]] = 2.0
    q[ix[:, 1]] = 2.0 * (states[1:, 1] - problem.reference[1:])
    p_diag[iu] = 2.0 * DAMPING
    q[n * nv:] = ELASTIC_WEIGHT
    Aeq = sp.hstack([Aeq, sp.csc_matrix((n * ns, elastic))], format="csc")
    z, iterations, _ = interior_point_qp(sp.diags(p_diag, format="csc"), q, Aeq, defect.ravel(), G, h)
    dx = np.vstack([np.zeros((1, ns)), z[ix]])
    return z[iu], dx, float(np.max(np.abs(defect))), iterations


def _limit_rows(problem: LimitProblem, flap: np.ndarray, iu: np.ndarray,
                width: int) -> tuple[sp.csc_matrix, np.ndarray, int]:
    """The elastic flap and rate rows ``G z <= h`` on ``u + du`` with their slacks ``e >= 0`` (one per step for the
    flap, one per step for the rate), placed after the ``width`` shooting variables; returns G, h and the number
    of slacks."""
    n, lim = flap.size, problem.limits.flap_limit
    k = np.arange(n)
    du = sp.csr_matrix((np.ones(n), (k, iu)), shape=(n, width))
    blocks, bounds = [du, -du], [lim - flap, lim + flap]
    if problem.limits.flap_rate_limit is not None:
        step = problem.limits.flap_rate_limit * problem.dt
        moved = np.diff(np.concatenate([[0.0], flap]))
        rate = sp.csr_matrix((np.concatenate([np.ones(n), -np.ones(n - 1)]),
                              (np.concatenate([k, k[1:]]), np.concatenate([iu, iu[:-1]]))), shape=(n, width))
        blocks += [rate, -rate]
        bounds += [step - moved, step + moved]
    slacks = len(blocks) // 2 * n
    eye = sp.eye(slacks, format="csr")
    pair = sp.vstack([eye[i * n:(i + 1) * n] for i in range(slacks // n) for _ in range(2)])  # e of each row pair
    G = sp.bmat([[sp.vstack(blocks), -pair], [None, -eye]], format="csc")
    return G, np.concatenate(bounds + [np.zeros(slacks)]), slacks


def interior_point_qp(P: sp.csc_matrix, q: np.ndarray, Aeq: sp.csc_matrix, beq: np.ndarray, G: sp.csc_matrix,
                      h: np.ndarray, tolerance: float = 1e-9,
                      max_iterations: int = 80) -> tuple[np.ndarray, int, bool]:
    """``min 1/2 z'Pz + q'z`` subject to ``Aeq z = beq`` and ``G z <= h`` (P positive semi-definite, the KKT system
    non-singular): a primal-dual interior point with Mehrotra's predictor-corrector, the KKT system reduced to
    ``[[P + G' W G, Aeq'], [Aeq, 0]]`` and factorised once per iteration by SuperLU; the starting point is CVXOPT's
    (the least-squares solution with unit weights, slacks and multipliers shifted into the interior). Returns the
    last iterate, the iterations and whether every residual and the duality measure fell below ``tolerance``."""
    nz, m = P.shape[0], G.shape[0]
    Gt = G.T.tocsc()

    def factor(weights: np.ndarray) -> spla.SuperLU:
        return spla.splu(sp.bmat([[P + Gt @ sp.diags(weights) @ G, Aeq.T], [Aeq, None]], format="csc"))

    start = factor(np.ones(m)).solve(np.concatenate([-q + Gt @ h, beq]))
    z, y = start[:nz], start[nz:]
    s = h - G @ z
    lam = -s
    s = s + (1.0 - s.min()) if s.min() <= 0.0 else s
    lam = lam + (1.0 - lam.min()) if lam.min() <= 0.0 else lam
    for iteration in range(max_iterations):
        r_dual, r_eq, r_ineq = P @ z + q + Aeq.T @ y + Gt @ lam, Aeq @ z - beq, G @ z + s - h
        mu = float(s @ lam) / m
        if max(np.max(np.abs(r_dual)), np.max(np.abs(r_eq)), np.max(np.abs(r_ineq)), mu) < tolerance:
            return z, iteration, True
        lu = factor(lam / s)

        def direction(r_comp: np.ndarray) -> tuple[np.ndarray, ...]:
            sol = lu.solve(np.concatenate([-r_dual - Gt @ ((r_comp + lam * r_ineq) / s), -r_eq]))
            dz = sol[:nz]
            return dz, sol[nz:], -r_ineq - G @ dz, (r_comp + lam * r_ineq + lam * (G @ dz)) / s

        dz, dy, ds, dlam = direction(-s * lam)
        alpha = min(_to_boundary(s, ds), _to_boundary(lam, dlam))
        sigma = (float((s + alpha * ds) @ (lam + alpha * dlam)) / m / mu) ** 3
        dz, dy, ds, dlam = direction(-s * lam + sigma * mu - ds * dlam)
        alpha = min(1.0, 0.99 * min(_to_boundary(s, ds), _to_boundary(lam, dlam)))
        z, y, s, lam = z + alpha * dz, y + alpha * dy, s + alpha * ds, lam + alpha * dlam
    return z, max_iterations, False


def _to_boundary(v: np.ndarray, dv: np.ndarray) -> float:
    """The longest step (at most 1) along ``dv`` that keeps ``v`` non-negative."""
    neg = dv < 0
    return min(1.0, float(np.min(-v[neg] / dv[neg]))) if np.any(neg) else 1.0
