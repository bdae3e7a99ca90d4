"""The physical limit (whole-run optimal control of the exact plant) against values computed independently.

The five reference values (12.5 m/s from 5 deg over 10 s with the flap limited to 15 deg and to 3 deg, and
with the flap rate limited to 100 and 50 deg/s; 6 m/s tracking 1 deg over 8 s) come from whole-run optimisations made outside this code; they are the limits the
report and the scenario files quote. The tolerance is 0.5 %: the reference values are given to three digits
(+-0.1 %) and a local optimum of this non-convex problem a little off theirs would still be within it.
"""

from __future__ import annotations

import json
import math
import os
import resource
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from aeroelastic_control.cli.main import main
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.paths import package_root
from aeroelastic_control.studies.physical_limit import (MAX_STEPS, LimitProblem, limit_of_scenario, max_steps,
                                                problem_from_scenario, simulate, solve_limit, step_jacobians)
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.scenario import load_scenario
from aeroelastic_sim.simulator import rk4_step, rk4_step_lagged_vector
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



GUST = "disturbance={type: one_minus_cosine, w_m_s: 1.0, gradient_m: 5.0, t_start: 0.5}"


def test_the_tangent_in_a_known_gust_is_the_simulators():
    pytest.importorskip("aeroelastic_sim.gust")
    p = problem(REGULATOR, "initial_state.pitch_deg=0", GUST)
    assert p.disturbance is not None
    flap = np.random.default_rng(1).uniform(-0.1, 0.1, p.steps)
    states = simulate(p, flap)
    _, B = step_jacobians(p, states, flap)
    eps = 1e-6
    for k in (45, 60, 80):  # inside the gust (0.5 s to 1.3 s)
        moved = flap.copy()
        moved[k] += eps
        # A one-sided difference of the simulator run: exact to O(eps) times the second derivative (~1e-6).
        numeric = (simulate(p, moved)[k + 1] - states[k + 1]) / eps
        assert np.max(np.abs(numeric - B[k])) <= 1e-5
    # The gust moves the pitch: the state the tangent is taken along is the gust's, not still air's.
    still = problem(REGULATOR, "initial_state.pitch_deg=0")
    assert np.max(np.abs(simulate(still, flap)[:, 1] - states[:, 1])) > 1e-3


def test_the_limit_in_a_known_gust_is_below_what_the_flap_limit_allows_without_it():
    pytest.importorskip("aeroelastic_sim.gust")
    # With 3 deg of flap the gust (which needs ~5 deg to cancel) cannot be cancelled: a positive limit, and
    # a run of the returned flap reproduces it.
    p = problem(REGULATOR, "initial_state.pitch_deg=0", "plant.flap_limit_deg=3", GUST)
    result = solve_limit(p)
    assert result.converged and result.pitch_rmse_deg > 0.01
    assert result.pitch_rmse_deg == pitch_rmse_deg(simulate(p, result.flap)[:, 1], p.reference)
    # Zero flap is admissible: the limit is below the open loop in the same gust.
    assert result.pitch_rmse_deg < pitch_rmse_deg(simulate(p, np.zeros(p.steps))[:, 1], p.reference)


def test_the_command_prints_the_limit_as_json(capsys):
    code = main(["limit", REGULATOR, "--set", "plant.flap_rate_limit_deg_s=100", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    assert {"limit_pitch_rmse_deg", "control_effort_deg", "iterations", "converged", "flap_deg"} <= set(out)
    assert abs(out["limit_pitch_rmse_deg"] - 0.561) <= 0.005 * 0.561 and out["converged"] is True
    assert len(out["flap_deg"]) == 1000 and abs(out["flap_deg"][0]) <= 1.0 + 1e-9  # 100 deg/s over 10 ms


@pytest.mark.parametrize("args, start", [
    ([REGULATOR, "--set", "plant.flap_rate_limit_deg_s=-3"], "plant.flap_rate_limit_deg_s: "),
    ([REGULATOR, "--max-iterations", "0"], "--max-iterations: "),
    ([REGULATOR, "--csv", "/nonexistent-dir/x.csv"], "--csv /nonexistent-dir/x.csv: "),
    (["no-such-scenario.yaml"], "scenario file not found"),
])
def test_bad_input_is_one_line_exit_2(capsys, args, start):
    assert main(["limit", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"aeroelastic limit: error: {start}")


def test_a_case_without_a_bounded_start_is_refused_in_one_line(capsys):
    # 32 m/s under 100 deg/s over 3 s: zero flap, the LQR run, the rate-free optimum tracked under the rate limit,
    # the scenario's own MPC and the exact expansion's all diverge, and multiple shooting converges only with its
    # flap 0.58 deg past the limits (IPOPT declares the 10 s case infeasible; the rate-aware proof: from 36.1 m/s); the
    # command says so rather than print a figure that is no limit. (30 m/s, refused before, is solved now:
    # test_limit_edge.py.)
    code = main(["limit", "config/scenarios/envelope_u30_regulator.yaml", "--set", "plant.airspeed=32",
                 "--set", "plant.flap_rate_limit_deg_s=100", "--set", "duration=3"])
    err = capsys.readouterr().err.splitlines()
    assert code == 2 and err[-1].startswith("aeroelastic limit: error: plant: no admissible start")
    assert err[-1].endswith("and multiple shooting finds no bounded run")
    assert any("exceeds the actuator's limits by 0.58 deg" in line for line in err)


def test_above_the_flutter_speed_the_limit_starts_from_a_stabilised_run():
    # 18 m/s: zero flap diverges; the envelope's quoted limit 0.551 (computed earlier in this project) within 0.5 %.
    result = limit_of_scenario(load_scenario("config/scenarios/envelope_u18_regulator.yaml"))
    assert result.converged and abs(result.pitch_rmse_deg - 0.551) <= 0.005 * 0.551


# --------------------------------------------------------------------------- Ctrl-C and the size bound
BIN = os.path.join(os.path.dirname(sys.executable), "aeroelastic")
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}


class Limit:
    """``aeroelastic limit ARGS --json`` in a subprocess (SIGINT at its default, as a terminal's foreground job
    has it), its stdout and stderr read as they come."""

    def __init__(self, *args: str, preexec=None) -> None:
        def child() -> None:
            signal.signal(signal.SIGINT, signal.SIG_DFL)  # a background `make test &` starts with it ignored
            if preexec is not None:
                preexec()

        self.proc = subprocess.Popen([BIN, "limit", *args, "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, env=ENV, cwd=package_root(), preexec_fn=child)
        self.out: list[str] = []
        self.err: list[str] = []
        self.readers = [threading.Thread(target=lambda s=s, d=d: d.extend(iter(s.readline, "")), daemon=True)
                        for s, d in ((self.proc.stdout, self.out), (self.proc.stderr, self.err))]
        for reader in self.readers:
            reader.start()

    def wait_for(self, marker: str, timeout: float = 240.0) -> bool:
        """Whether a line of stderr holding ``marker`` came before the process ended (or ``timeout``)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if any(marker in line for line in list(self.err)):
                return True
            if self.proc.poll() is not None:
                break
            time.sleep(0.02)
        return any(marker in line for line in list(self.err))

    def finish(self, timeout: float) -> int:
        try:
            code = self.proc.wait(timeout)
        finally:
            self.proc.kill()
            self.proc.wait()
            for reader in self.readers:
                reader.join(10)
        return code


@pytest.mark.parametrize("args, marker", [
    # 20,000 steps: after a few seconds of set-up the first QP solve takes seconds; the line is printed just
    # before it starts, so the signal lands inside OSQP's solve (where OSQP has the SIGINT handler).
    (("config/scenarios/u6_regulator_best.yaml", "--set", "duration=200"), "solving the first"),
    # 25 m/s under 100 deg/s: every start diverges and the scenario's MPC runs in process for a start; a
    # Ctrl-C during that run (which ends as an interrupted run) was reported as "no admissible start", exit 2.
    (("config/scenarios/envelope_u25_regulator.yaml", "--set", "plant.flap_rate_limit_deg_s=100"),
     "starting from a run of the scenario's controller"),
])
def test_ctrl_c_stops_the_limit_with_130_and_stdout_empty_or_json(args, marker):
    limit = Limit(*args)
    assert limit.wait_for(marker), "".join(limit.err)
    time.sleep(0.2)
    limit.proc.send_signal(signal.SIGINT)
    sent = time.monotonic()
    code = limit.finish(timeout=60)
    # Exit within a second or two of the signal; 10 s only tells a stop from a run going on to its end.
    assert time.monotonic() - sent < 10.0
    out, err = "".join(limit.out), "".join(limit.err)
    assert code == 130, err
    assert err.splitlines()[-1] == "aeroelastic limit: interrupted"
    assert "Solver interrupted" not in out
    if out.strip():  # nothing, or JSON: never a figure that claims convergence after the Ctrl-C
        assert json.loads(out).get("converged") is not True


@pytest.mark.parametrize("duration, steps", [(MAX_STEPS * 0.01 + 0.01, MAX_STEPS + 1), (100_000, 10_000_000)])
def test_a_case_too_long_is_refused_before_anything_of_its_size_is_allocated(duration, steps):
    # 600 MB of address space: enough for the interpreter and its libraries (a refusal peaks at 0.13 GB
    # resident), far from the 0.8 GB one iteration at the bound takes, let alone the 70 GB of 1e7 steps.
    def small_address_space() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (600 * 2**20, 600 * 2**20))

    limit = Limit("config/scenarios/u6_regulator_best.yaml", "--set", f"duration={duration:.2f}",
                  preexec=small_address_space)
    code = limit.finish(timeout=120)
    err = "".join(limit.err)
    assert code == 2 and limit.out == [] and err.count("\n") == 1, err
    assert err.startswith(f"aeroelastic limit: error: duration: {duration:g} s is {steps} steps of plant.dt = 0.01 s;")
    assert f"at most {MAX_STEPS} steps" in err


# ---------------------------------------------------------------------------- on the unsteady plant
WAGNER = "config/scenarios/wagner_u12p5_regulator.yaml"
NO_LAGS = ("plant.aerodynamics=wagner", "plant.wagner={psi1: 0, psi2: 0, apparent_mass: false, kussner: false}")


def test_on_the_unsteady_plant_the_tangent_carries_the_lag_states():
    p = problem(WAGNER, "duration=3")
    assert p.states == 8 and p.substeps == 8  # the simulator's sub-steps on this plant
    flap = np.random.default_rng(0).uniform(-0.1, 0.1, p.steps)
    states = simulate(p, flap)
    A, B = step_jacobians(p, states, flap)
    f, eps = p.plant.derivative_tuple, 1e-6

    def step(x, u):
        return np.array(rk4_step_lagged_vector(f, tuple(x), u, u, math.inf, p.dt, p.substeps))

    for k in (0, 150, 299):
        assert np.array_equal(step(states[k], flap[k]), states[k + 1])  # the states are the simulator's, lags too
        numeric_a = np.column_stack([(step(states[k] + eps * e, flap[k]) - step(states[k] - eps * e, flap[k]))
                                     / (2 * eps) for e in np.eye(8)])
        numeric_b = (step(states[k], flap[k] + eps) - step(states[k], flap[k] - eps)) / (2 * eps)
        assert np.max(np.abs(numeric_a - A[k])) <= 1e-7 and np.max(np.abs(numeric_b - B[k])) <= 1e-7


def test_with_the_lags_and_apparent_mass_off_the_unsteady_limit_is_the_quasi_steady_one():
    # The same plant (test_unsteady.py: to round-off) with four inert lag states in the QP and 8 RK4 sub-steps
    # in place of 4 (1e-7 deg apart): the limit agrees to the solver's tolerance (1e-7 of the cost), here 1e-6.
    quasi = solve_limit(problem(REGULATOR))
    unsteady_problem = problem(REGULATOR, *NO_LAGS)
    assert unsteady_problem.states == 8
    unsteady = solve_limit(unsteady_problem)
    assert quasi.converged and unsteady.converged
    assert abs(unsteady.pitch_rmse_deg - quasi.pitch_rmse_deg) <= 1e-6 * quasi.pitch_rmse_deg
    assert abs(quasi.pitch_rmse_deg - 0.529) <= 0.005 * 0.529


def test_on_the_unsteady_plant_nothing_does_better_than_the_limit():
    # 12.5 m/s, where the unsteady plant is stable open loop: zero flap and the LQRs' flaps are all admissible flap
    # sequences of this case, so the limit is below them (it is 0.535 deg, the LQRs 0.600, the open loop 0.841);
    # the figure is that of a simulator run of the returned flap on this plant.
    p = problem(WAGNER)
    result = solve_limit(p)
    assert result.converged
    assert result.pitch_rmse_deg == pitch_rmse_deg(simulate(p, result.flap)[:, 1], p.reference)
    open_loop = run_in_process(load_scenario(WAGNER, ["active=null"]))
    assert result.pitch_rmse_deg < open_loop.pitch_rmse_deg
    for design_model in ("quasi_steady", "plant"):  # the LQR on either design model (0.5995, 0.6000 deg)
        lqr = run_in_process(load_scenario(WAGNER, [f"controllers.lqr.design_model={design_model}"]))
        assert result.pitch_rmse_deg < lqr.pitch_rmse_deg < open_loop.pitch_rmse_deg
        assert lqr.pitch_rmse_deg == pitch_rmse_deg(simulate(p, lqr.flap)[:, 1], p.reference)  # the same case


def test_on_the_unsteady_plant_the_step_bound_is_that_of_the_same_memory():
    bound = max_steps(8)
    assert bound == MAX_STEPS * 25 // 81 and max_steps(4) == MAX_STEPS
    with pytest.raises(ConfigError, match=rf"^duration: .* at most {bound} steps \(its QP holds 9 variables"):
        problem(WAGNER, f"duration={(bound + 1) * 0.01:.2f}")
