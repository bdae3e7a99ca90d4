"""The rollout of a learned discrete map along a flap plan and its Jacobian, in vectorised numpy (issue 30,
docs/peers.md): what the SINDy and NARX peers' predictions evaluate at each Gauss-Newton iteration of the MPC.

A model is a map ``s+ = step(s, u)`` of an ``n``-dimensional state (SINDy: the state in the cost's units and one
RK4 step; NARX: the window of past outputs and flaps) that can be evaluated on many (s, u) at once, with its
Jacobians ``A = d s+ / d s`` and ``B = d s+ / d u`` (:class:`BatchedMap`). Rolling it out step by step is a
Python loop of N steps (400 for the 4 s horizons): 0.1-0.4 ms a step. Instead the whole trajectory is solved
at once by Newton's method on the residuals ``r_k = s_{k+1} - step(s_k, u_k)``, k = 0..N-1: each iteration
evaluates the map on every step at once and solves the block-bidiagonal linear system
``d_{k+1} = A_k d_k - r_k`` (a banded triangular solve, LAPACK). From a nearby guess (the last trajectory)
it converges quadratically, to residuals below :data:`TOLERANCE` of each state component's size, in 1-3
iterations; that is the step-by-step rollout to rounding. If it does not converge (a guess far away, a model
that diverges under the plan) the step-by-step rollout is used, so the answer is always the rollout's.

The Jacobian of the trajectory with respect to the plan's nodes is the same banded system with the right-hand
side ``B_k P_k`` (``P`` the plan's interpolation of the nodes): the sensitivity ``S_{k+1} = A_k S_k + B_k P_k``
of the forward rollout, exact for the discrete map.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from scipy.linalg.lapack import dtbtrs

#: Newton stops when every residual is below this times (1 + the largest value of its state component).
TOLERANCE = 1e-12
#: Newton iterations before the step-by-step rollout is used instead.
MAX_NEWTON = 12
#: Groups of neighbouring nodes whose sensitivity is solved from their own first step (:func:`sensitivity`).
SENSITIVITY_GROUPS = 6


class BatchedMap(Protocol):
    """A discrete map evaluated on many (state, flap) pairs at once."""

    n_state: int

    def step_batch(self, S: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(s+, A, B)`` for each row of S (shape (K, n)) and u (K,): shapes (K, n), (K, n, n), (K, n)."""


def banded(A: np.ndarray) -> np.ndarray:
    """LAPACK's lower band storage (``ab[i - j, j] = M[i, j]``, bandwidth 2n - 1) of the block-bidiagonal matrix M
    with identity diagonal blocks and ``-A_k`` (k = 1..N-1) below them: unknowns d_1..d_N, row block k for
    d_{k+1}. Entry (r, c) of block k sits at offset n + r - c, column n (k - 1) + c."""
    N, n, _ = A.shape
    ab = np.zeros((2 * n, N, n))
    ab[0] = 1.0
    for c in range(n):
        ab[n - c:2 * n - c, :N - 1, c] = -A[1:, :, c].T
    return ab.reshape(2 * n, N * n)


def solve_recurrence(A: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``d_1..d_N`` of ``d_{k+1} = A_k d_k + rhs_k`` (k = 0..N-1) from ``d_0 = 0``; rhs shape (N, n) or
    (N, n, m): a triangular banded solve (LAPACK ``dtbtrs``: unit diagonal, no pivoting)."""
    N, n, _ = A.shape
    d, info = dtbtrs(banded(A), rhs.reshape(N * n, -1), uplo="L", diag="U")
    if info != 0:  # pragma: no cover - a unit-diagonal triangular system is never singular
        raise np.linalg.LinAlgError(f"dtbtrs info {info}")
    return d.reshape(rhs.shape)


def rollout_loop(model: BatchedMap, s0: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The step-by-step rollout: states s_0..s_N (N + 1, n) and the Jacobians A_k, B_k along it."""
    N = len(u)
    S = np.empty((N + 1, model.n_state))
    A = np.empty((N, model.n_state, model.n_state))
    B = np.empty((N, model.n_state))
    S[0] = s0
    for k in range(N):
        nxt, a, b = model.step_batch(S[k:k + 1], u[k:k + 1])
        S[k + 1], A[k], B[k] = nxt[0], a[0], b[0]
    return S, A, B


def rollout(model: BatchedMap, s0: np.ndarray, u: np.ndarray,
            guess: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """States s_0..s_N of the map from ``s0`` under the flaps ``u`` (N,), the Jacobians along them, and the Newton
    iterations taken (-1: the step-by-step rollout was used). ``guess``: a trajectory (N + 1, n) near the answer."""
    N = len(u)
    S = np.empty((N + 1, model.n_state))
    if guess is not None and guess.shape == S.shape and np.all(np.isfinite(guess)):
        S[:] = guess
    else:
        S[:] = s0
    S[0] = s0
    with np.errstate(over="ignore", invalid="ignore"):
        for iteration in range(MAX_NEWTON):
            nxt, A, B = model.step_batch(S[:-1], u)
            residual = S[1:] - nxt
            worst = float(np.max(np.abs(residual) / (1.0 + np.max(np.abs(S), axis=0))))
            if not np.isfinite(worst):
                break
            if worst <= TOLERANCE:
                return S, A, B, iteration
            S[1:] += solve_recurrence(A, -residual)
    S, A, B = rollout_loop(model, np.asarray(s0, dtype=float), u)
    return S, A, B, -1


def sensitivity(A: np.ndarray, B: np.ndarray, P: np.ndarray, groups: int = SENSITIVITY_GROUPS) -> np.ndarray:
    """d s_{k+1} / d nodes for k = 0..N-1, shape (N, n, n_nodes), where the flap over step k is ``P[k] @ nodes``.

    A node moves no flap before the first step its interpolation reaches, and its column of the sensitivity is 0
    before that. So the nodes are solved in ``groups`` of neighbours, each only from the first step any of them
    reaches: the trailing part of the same banded system (about 40 % less work than all nodes from step 0).
    """
    N, n, _ = A.shape
    S = np.zeros((N, n, P.shape[1]))
    reached = np.flatnonzero(np.any(P != 0.0, axis=0))
    first = np.argmax(P != 0.0, axis=0)  # the first step each node moves
    ab = banded(A)
    for columns in np.array_split(reached, min(groups, len(reached))):
        k0 = int(first[columns].min())
        rhs = (B[k0:, :, None] * P[k0:, None, columns]).reshape((N - k0) * n, len(columns))
        d, info = dtbtrs(ab[:, k0 * n:], rhs, uplo="L", diag="U")
        if info != 0:  # pragma: no cover - a unit-diagonal triangular system is never singular
            raise np.linalg.LinAlgError(f"dtbtrs info {info}")
        S[k0:, :, columns] = d.reshape(N - k0, n, len(columns))
    return S
