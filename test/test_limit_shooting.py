"""Multiple shooting for the physical limit (:mod:`aeroelastic_control.studies.limit_shooting`): its parts against
independent calculations, and its limit against the sequential QPs' where both have a start.

- The batched RK4 step from free states reaches what the simulator's step reaches (the defects are then those of
  the dynamics, nothing of the transcription).
- The interior-point QP against OSQP (another method, another code) on random QPs of the same form.
- The limit by multiple shooting from zero (interior-point QPs, states free) against the limit by the sequential
  QPs on exactly simulated runs (OSQP, from the LQR's run): two methods, one optimum, on a rate limit, the
  unsteady plant's lag states and a known gust.
"""

from __future__ import annotations

import numpy as np
import osqp
import pytest
import scipy.sparse as sp

from aeroelastic_control.simulation.scenario import load_scenario
from aeroelastic_control.studies.limit_shooting import interior_point_qp, multiple_shooting
from aeroelastic_control.studies.limit_transcription import simulate, step_tangents
from aeroelastic_control.studies.physical_limit import (LimitSettings, problem_from_scenario, shooting_limit,
                                                        solve_limit)

REGULATOR = "config/scenarios/u12p5_regulator_best.yaml"
WAGNER = "config/scenarios/wagner_u12p5_regulator.yaml"
GUST = ["initial_state.pitch_deg=0", "disturbance={type: one_minus_cosine, w_m_s: 1.0, gradient_m: 5.0}",
        "plant.flap_limit_deg=3"]


@pytest.mark.parametrize("path, sets", [(REGULATOR, ["duration=2"]), (WAGNER, ["duration=1"]),
                                        (REGULATOR, GUST + ["duration=2"])])
def test_the_batched_step_from_free_states_reaches_the_simulators_next_state(path, sets):
    problem = problem_from_scenario(load_scenario(path, sets))
    flap = np.random.default_rng(1).uniform(-0.05, 0.05, problem.steps)
    run = simulate(problem, flap)
    reached, A, B = step_tangents(problem, run, flap)
    # The same RK4 stages in another order of operations: equal to round-off (states of order 0.1).
    assert np.max(np.abs(reached - run[1:])) <= 1e-12
    assert A.shape == (problem.steps, problem.states, problem.states) and B.shape == (problem.steps, problem.states)


def _random_qp(seed: int):
    """A QP of the shooting QP's form: diagonal PSD cost (some variables free of cost), equality rows that fix a
    chain, inequality rows on a part of the variables."""
    rng = np.random.default_rng(seed)
    n, me, mi = 30, 12, 24
    p_diag = np.where(rng.random(n) < 0.3, 0.0, rng.uniform(0.5, 2.0, n))
    p_diag[:me] = 0.0  # variables that only the equalities pin
    P = sp.diags(p_diag + 1e-6, format="csc")
    Aeq = sp.csc_matrix(np.hstack([np.eye(me), rng.normal(size=(me, n - me))]))
    G = sp.csc_matrix(np.hstack([np.zeros((mi, me)), rng.normal(size=(mi, n - me))]))
    return P, rng.normal(size=n), Aeq, rng.normal(size=me), G, rng.uniform(0.1, 1.0, mi)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_interior_point_qp_agrees_with_osqp(seed):
    P, q, Aeq, beq, G, h = _random_qp(seed)
    z, _, converged = interior_point_qp(P, q, Aeq, beq, G, h)
    solver = osqp.OSQP()
    solver.setup(P, q, sp.vstack([Aeq, G], format="csc"), np.concatenate([beq, np.full(h.size, -np.inf)]),
                 np.concatenate([beq, h]), eps_abs=1e-10, eps_rel=1e-10, max_iter=200_000, polishing=True,
                 verbose=False)
    theirs = solver.solve().x
    assert converged
    # Both to 1e-9-1e-10 residuals; the QP strictly convex (P > 0): one solution.
    assert np.max(np.abs(z - theirs)) <= 1e-6, np.max(np.abs(z - theirs))
    assert np.max(np.abs(Aeq @ z - beq)) <= 1e-8 and np.max(G @ z - h) <= 1e-8


CASES = [(REGULATOR, ["plant.flap_rate_limit_deg_s=50"]),  # the rate rows: 0.5774 deg
         (WAGNER, ["duration=3"])]                          # the unsteady plant's four lag states: 0.9760 deg


def _agree(path: str, sets: list[str]) -> None:
    problem = problem_from_scenario(load_scenario(path, sets))
    ours, theirs = shooting_limit(problem), solve_limit(problem)
    assert ours.converged and theirs.converged
    # Each stops when J moves by less than 1e-7 of it; measured 2e-7 - 4e-6 apart (relative): 1e-5.
    assert abs(ours.pitch_rmse_deg - theirs.pitch_rmse_deg) <= 1e-5 * theirs.pitch_rmse_deg, \
        (ours.pitch_rmse_deg, theirs.pitch_rmse_deg)
    # The figure is that of a simulator run of an admissible flap.
    assert np.max(np.abs(ours.flap)) <= problem.limits.flap_limit + 1e-12
    if problem.limits.flap_rate_limit is not None:
        moved = np.abs(np.diff(np.concatenate([[0.0], ours.flap])))
        assert np.max(moved) <= problem.limits.flap_rate_limit * problem.dt + 1e-12
    assert np.array_equal(simulate(problem, ours.flap), ours.states)


@pytest.mark.parametrize("path, sets", CASES)
def test_multiple_shooting_reaches_the_sequential_qps_limit(path, sets):
    _agree(path, sets)


@pytest.mark.heavy
def test_multiple_shooting_reaches_the_sequential_qps_limit_with_a_known_gust():
    _agree(REGULATOR, GUST)  # 0.1630 deg; the gust at every RK4 stage of the batched step


def test_a_time_limit_stops_the_shooting_unconverged():
    problem = problem_from_scenario(load_scenario(REGULATOR, []))
    run = multiple_shooting(problem, LimitSettings(time_limit_s=1e-9), lambda _: None)
    assert run is not None and run.iterations == 0 and not run.converged
