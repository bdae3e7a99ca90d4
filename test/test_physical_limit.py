"""The physical limit (whole-run optimal control of the exact plant) against values computed independently.

The five reference values (12.5 m/s from 5 deg over 10 s with the flap limited to 15 deg and to 3 deg, and
with the flap rate limited to 100 and 50 deg/s; 6 m/s tracking 1 deg over 8 s) come from whole-run optimisations made outside this code; they are the limits the
report and the scenario files quote. The tolerance is 0.5 %: the reference values are given to three digits
(+-0.1 %) and a local optimum of this non-convex problem a little off theirs would still be within it.
"""

from __future__ import annotations

import numpy as np
import pytest

from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.physical_limit import (LimitProblem, problem_from_scenario, simulate, solve_limit,
                                                step_jacobians)
from aeroelastic_control.scenario import load_scenario
from aeroelastic_sim.integrator import rk4_step
from aeroelastic_sim.metrics import pitch_rmse_deg

REGULATOR = "config/scenarios/u12p5_regulator_best.yaml"
TRACKING = "config/scenarios/u6_tracking_best.yaml"


def problem(path: str, *sets: str) -> LimitProblem:
    return problem_from_scenario(load_scenario(path, list(sets)))


def test_step_jacobians_are_the_rk4_steps_derivatives():
    p = problem(REGULATOR)
    flap = np.random.default_rng(0).uniform(-0.1, 0.1, p.steps)
    states = simulate(p, flap)
    A, B = step_jacobians(p, states, flap)
    f = p.plant.derivative_tuple
    eps = 1e-6
    for k in (0, 300, 999):
        step = lambda x, u: np.array(rk4_step(f, tuple(x), u, p.dt, p.substeps))  # noqa: E731
        numeric_a = np.column_stack([(step(states[k] + eps * e, flap[k]) - step(states[k] - eps * e, flap[k]))
                                     / (2 * eps) for e in np.eye(4)])
        numeric_b = (step(states[k], flap[k] + eps) - step(states[k], flap[k] - eps)) / (2 * eps)
        # Central differences are exact to O(eps^2) times the third derivative: 1e-8 of entries of order 10.
        assert np.max(np.abs(numeric_a - A[k])) <= 1e-7
        assert np.max(np.abs(numeric_b - B[k])) <= 1e-7


@pytest.mark.parametrize("sets, expected", [((), 0.529), (("plant.flap_limit_deg=3",), 0.622)])
def test_the_regulator_limit_at_the_flutter_speed(sets, expected):
    p = problem(REGULATOR, *sets)
    result = solve_limit(p)
    assert result.converged
    assert abs(result.pitch_rmse_deg - expected) <= 0.005 * expected
    # The figure is the simulator's run of the returned flap, within the actuator's limits.
    assert np.max(np.abs(result.flap)) <= p.limits.flap_limit
    assert result.pitch_rmse_deg == pitch_rmse_deg(simulate(p, result.flap)[:, 1], p.reference)


def test_the_tracking_limit_at_6_m_s():
    result = solve_limit(problem(TRACKING))
    assert result.converged and abs(result.pitch_rmse_deg - 0.135) <= 0.005 * 0.135


@pytest.mark.parametrize("rate, expected", [(100, 0.561), (50, 0.577)])
def test_the_regulator_limit_under_a_flap_rate_limit(rate, expected):
    p = problem(REGULATOR, f"plant.flap_rate_limit_deg_s={rate}")
    result = solve_limit(p)
    assert result.converged
    assert abs(result.pitch_rmse_deg - expected) <= 0.005 * expected
    # The returned flap keeps the rate (to rounding: it is moved onto the limits after each step) and starts
    # from the flap at rest, as the actuator does.
    moves = np.abs(np.diff(np.concatenate([[0.0], result.flap])))
    assert np.max(moves) <= p.limits.flap_rate_limit * p.dt * (1 + 1e-12)
    assert result.pitch_rmse_deg == pitch_rmse_deg(simulate(p, result.flap)[:, 1], p.reference)


def test_an_airspeed_profile_is_refused():
    with pytest.raises(ConfigError, match=r"^plant\.airspeed: "):
        problem(REGULATOR, "plant.airspeed=[{t: 0, U: 10}, {t: 5, U: 12}]")

