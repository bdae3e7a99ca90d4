"""The physical limit at the edge of the envelope (issue 31): infeasibility, the edge, and an independent solver.

- 48 m/s from 5 deg with |flap| <= 15 deg: ``aeroelastic limit`` says ``infeasible`` (a status, not a number),
  backed by a proof (:mod:`aeroelastic_sim.null_controllable`), and the proof is sound where a bounded optimum
  exists (40 m/s).
- :func:`aeroelastic_control.studies.limit_edge.limit_edge` brackets the edge between a feasible and an infeasible airspeed.
- A second transcription (CasADi: multiple shooting, the simulator's RK4, IPOPT's interior point from zero flap)
  agrees with ``limit``'s sequential QPs in OSQP to 0.5 %.
- 29 m/s under 100 deg/s, where zero flap, the LQR, the rate-free optimum tracked by it and the shipped schedule's
  MPC all diverge: the start is the run of an MPC on the exact plant's order-2 expansion, and the limit agrees with
  IPOPT's (heavy).
- 30 m/s under 100 deg/s, where that MPC diverges too: multiple shooting from zero flap and zero states
  (:mod:`aeroelastic_control.studies.limit_shooting`) finds the limit, and it agrees with IPOPT's.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from aeroelastic_control.cli.main import main
from aeroelastic_control.studies.limit_edge import _at, limit_edge
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.studies.physical_limit import limit_of_scenario, model_mpc_scenario, problem_from_scenario
from aeroelastic_control.simulation.scenario import load_scenario
from aeroelastic_sim.model import AeroelasticPlant
from aeroelastic_sim.metrics import SUPPRESSED_PITCH_DEG, pitch_rmse_deg, tail_error_deg
from aeroelastic_sim.null_controllable import pitch_bound_proof
from aeroelastic_sim.simulator import Simulator

ENVELOPE = "config/scenarios/envelope_u30_regulator.yaml"  # 5 deg, reference 0, |flap| <= 15 deg, 10 s


def test_at_48_m_s_the_limit_says_infeasible_with_a_proof(capsys):
    # The proof costs one eigen-decomposition and a quadrature (no optimisation): in the unstable pair's
    # coordinates the flap (|u| <= 15 deg) and the spring's nonlinear moment (within its range while |pitch| stays
    # in the band) cannot cancel the 5 deg start's projection along some direction, so the pair grows at least as
    # exp(15.5 t). Any flap history, not just the ones a solver tries.
    code = main(["limit", ENVELOPE, "--set", "plant.airspeed=48", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["status"] == "infeasible" and out["limit_pitch_rmse_deg"] is None
    assert "keeps |pitch| <= 45.0 deg" in out["infeasible_reason"]  # the whole band (issue 31: 11.2 deg once)
    assert {"control_effort_deg", "iterations", "converged", "flap_deg"} <= set(out)  # the old keys stay


def test_the_proof_is_sound_where_a_bounded_optimum_exists():
    # 40 m/s: the limit finds a bounded run (0.959 deg); its pitch stays within 15 deg, so no proof may claim
    # that band. A proof that is too bold (a sign slip in the support function) would.
    scenario = load_scenario(ENVELOPE, ["plant.airspeed=40"])
    result = limit_of_scenario(scenario)
    assert result.status == "optimal" and abs(result.pitch_rmse_deg - 0.959) <= 0.005 * 0.959
    peak = float(np.max(np.abs(result.states[:, 1])))
    proof = pitch_bound_proof(AeroelasticPlant(40.0, scenario.plant.params), np.array(scenario.initial_state),
                              math.radians(15.0))
    assert proof is None or math.radians(proof.pitch_bound_deg) < peak
    # On the linear plant the proof is of the whole band (nothing of the spring to bound) from 44 m/s.
    linear = load_scenario(ENVELOPE, ["plant.airspeed=48", "plant.nonlinear=false"]).plant
    assert pitch_bound_proof(AeroelasticPlant(48.0, linear.params), np.array(scenario.initial_state),
                             math.radians(15.0)).pitch_bound_deg == 45.0


def test_the_edge_lies_between_a_feasible_and_a_proved_infeasible_airspeed():
    # A coarse bracket (tolerance 8 m/s: two limits, 40 and 48 m/s) keeps the test cheap; the bisection itself is
    # the same loop at any tolerance.
    edge = limit_edge(load_scenario(ENVELOPE), 40.0, 48.0, tol=8.0)
    assert edge.status == "edge" and edge.airspeed_m_s == 40.0 and edge.proved_above_m_s == 48.0
    assert abs(edge.limit_pitch_rmse_deg - 0.959) <= 0.005 * 0.959
    assert [p[1] for p in edge.points] == ["infeasible", "optimal"]


def casadi_limit(problem, max_iter: int = 500) -> float:
    """The same problem transcribed independently: multiple shooting in CasADi over the states and flaps, one RK4
    step of the plant's own ODE (``derivative_tuple`` evaluated on CasADi symbols) per sub-step, as many as the
    simulator's, zero-order hold; the cost sum (alpha_k - r_k)^2; box and rate bounds; IPOPT from zero flap and
    zero states (an infeasible start: only the converged solution satisfies the dynamics). Returns the RMSE, deg."""
    ca = pytest.importorskip("casadi")
    plant, n, dt, m = problem.plant, problem.steps, problem.dt, problem.substeps
    x, u = ca.MX.sym("x", 4), ca.MX.sym("u")
    f = ca.Function("f", [x, u], [ca.vertcat(*plant.derivative_tuple(tuple(x[i] for i in range(4)), u))])
    h, xk = dt / m, x
    for _ in range(m):
        k1 = f(xk, u)
        k2 = f(xk + 0.5 * h * k1, u)
        k3 = f(xk + 0.5 * h * k2, u)
        k4 = f(xk + h * k3, u)
        xk = xk + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    step = ca.Function("step", [x, u], [xk]).map(n)
    opti = ca.Opti()
    X, U = opti.variable(4, n + 1), opti.variable(1, n)
    opti.subject_to(X[:, 0] == problem.x0)
    opti.subject_to(X[:, 1:] == step(X[:, :-1], U))
    lim = problem.limits.flap_limit
    opti.subject_to(opti.bounded(-lim, U, lim))
    if problem.limits.flap_rate_limit is not None:
        r = problem.limits.flap_rate_limit * dt
        opti.subject_to(opti.bounded(-r, ca.horzcat(U[:, :1], ca.diff(U, 1, 1)), r))
    opti.minimize(ca.sumsqr(X[1, :] - problem.reference[None, :]))
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "max_iter": max_iter, "tol": 1e-10})
    solution = opti.solve()
    # IPOPT's own objective: above the flutter speed an open-loop re-run of its flap would part from its states
    # (its 1e-10 defects grow as exp(8.8 t) at 30 m/s), so the figure is that of its transcription's trajectory.
    pitch = np.asarray(solution.value(X))[1]
    return math.degrees(math.sqrt(np.mean((pitch - problem.reference) ** 2)))


@pytest.mark.parametrize("sets", [("plant.airspeed=30", "duration=2")])
def test_the_limit_agrees_with_ipopt_on_a_short_case(sets):
    scenario = load_scenario(ENVELOPE, list(sets))
    ours = limit_of_scenario(scenario)
    theirs = casadi_limit(problem_from_scenario(scenario))
    assert ours.converged
    # 0.5 %: both are local optima of the same non-convex problem from different starts and methods.
    assert abs(ours.pitch_rmse_deg - theirs) <= 0.005 * theirs, (ours.pitch_rmse_deg, theirs)


@pytest.mark.heavy
@pytest.mark.parametrize("sets", [("plant.airspeed=40",), ("plant.flap_rate_limit_deg_s=100",)])
def test_the_limit_agrees_with_ipopt_at_the_edge(sets):
    # 40 m/s, and 30 m/s under 100 deg/s (multiple shooting's limit), over the whole 10 s (1000 steps; IPOPT takes
    # 20 s to minutes on the loaded machine: heavy).
    scenario = load_scenario(ENVELOPE, list(sets))
    ours = limit_of_scenario(scenario)
    theirs = casadi_limit(problem_from_scenario(scenario), max_iter=3000)
    assert abs(ours.pitch_rmse_deg - theirs) <= 0.005 * theirs, (ours.pitch_rmse_deg, theirs)


def test_the_model_mpc_start_flies_the_same_case_with_the_exact_expansion_alone():
    # The start of last resort changes the controller only: plant, start, reference, duration and limits are the
    # case's (the limit's problem of both is the same), the MPC reads the true state, re-solves every step.
    scenario = load_scenario(ENVELOPE, ["plant.airspeed=29", "plant.flap_rate_limit_deg_s=100"])
    start = model_mpc_scenario(scenario)
    assert list(start.controllers) == ["limit_start"] and start.active == "limit_start" and not start.switches
    options = start.controllers["limit_start"]
    assert options["kernels"] == "exact" and options["order"] == 2
    assert options["node_spacing"] == options["control_horizon"] == scenario.plant.dt
    assert start.sensor is None and start.state_sources == {"limit_start": "true"}
    a, b = problem_from_scenario(scenario), problem_from_scenario(start)
    assert a.plant.airspeed == b.plant.airspeed == 29.0 and a.limits == b.limits
    assert np.array_equal(a.x0, b.x0) and np.array_equal(a.reference, b.reference)


def _rerun_admissible_and_suppressed(scenario, result) -> np.ndarray:
    """The pitch (rad) of ``result``'s flap run on a fresh simulator, after checking (not trusting the solver's
    projection) that the flap keeps |flap| <= 15 deg and the 100 deg/s rate, and that the run is brought back
    (|pitch| < 0.05 deg over the last 2 s)."""
    flap_deg = np.degrees(result.flap)
    assert np.max(np.abs(flap_deg)) <= 15.0 + 1e-9
    assert np.max(np.abs(np.diff(np.concatenate([[0.0], flap_deg])))) <= 100.0 * 0.01 + 1e-9
    problem = problem_from_scenario(scenario)
    sim = Simulator(problem.plant, dt=problem.dt, substeps=problem.substeps, initial_state=problem.x0)
    pitch = [sim.state[1]]
    for u in result.flap:
        sim.step(float(u))
        pitch.append(sim.state[1])
    pitch = np.array(pitch)
    assert tail_error_deg(np.arange(pitch.size) * problem.dt, pitch) < SUPPRESSED_PITCH_DEG
    return pitch


@pytest.mark.heavy
def test_at_29_m_s_under_100_deg_s_the_limit_starts_from_an_mpc_on_the_exact_expansion():
    # Every other start diverges there (the shipped schedule's MPC at 0.7 s); the exact order-2 MPC holds the wing.
    # The optimum from it is an admissible flap (checked here, not by the solver's projection) whose run on a fresh
    # simulator is bounded and brought back, better than its start, and IPOPT's optimum of the second transcription
    # (from zero flap and zero states) within 0.5 %: both local optima of a non-convex problem. Over the case's first
    # 4 s (400 steps: 30 s of our solve and 4 s of IPOPT's, against 70 s and minutes over the whole 10 s, whose
    # 0.9238854 against IPOPT's 0.9238833 docs/where_mpc_wins.md records); the same starts diverge and hold there.
    scenario = load_scenario(ENVELOPE, ["plant.airspeed=29", "plant.flap_rate_limit_deg_s=100", "duration=4"])
    start = run_in_process(model_mpc_scenario(scenario))
    assert start.status == "completed" and start.diverged_at_s is None
    ours = limit_of_scenario(scenario)
    _rerun_admissible_and_suppressed(scenario, ours)
    assert ours.pitch_rmse_deg < start.pitch_rmse_deg
    theirs = casadi_limit(problem_from_scenario(scenario), max_iter=3000)
    assert abs(ours.pitch_rmse_deg - theirs) <= 0.005 * theirs, (ours.pitch_rmse_deg, theirs)


@pytest.mark.parametrize("args, start", [
    ([ENVELOPE, "--time-limit", "0"], "--time-limit: must be > 0"),
    ([ENVELOPE, "--time-limit", "soon"], "--time-limit: expected a number"),
    ([ENVELOPE, "--edge", "--min", "abc"], "--min: expected a number"),
    ([ENVELOPE, "--edge", "--min", "40", "--max", "35"], "--max: must be above --min (40)"),
    ([ENVELOPE, "--edge", "--tol", "nan"], "--tol: must be finite"),
])
def test_bad_edge_and_time_limit_flags_are_one_line_exit_2(capsys, args, start):
    assert main(["limit", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"aeroelastic limit: error: {start}"), err


def test_an_infeasible_case_writes_no_csv(capsys, tmp_path):
    out = tmp_path / "run.csv"
    assert main(["limit", ENVELOPE, "--set", "plant.airspeed=48", "--csv", str(out)]) == 0
    captured = capsys.readouterr()
    assert "status                infeasible" in captured.out and not out.exists()
    assert "not written: the case is infeasible" in captured.err


#: IPOPT's optimum of the second transcription at 30 m/s under 100 deg/s (``casadi_limit(problem, max_iter=3000)``,
#: its default options), deg: 18 s at a load average of 5; pinned so that the cheap test below needs no IPOPT (the
#: heavy test above solves it again). IPOPT relaxes every bound by 1e-8 (its ``bound_relax_factor``), and this
#: optimum rides the rate limit for about 100 steps: with ``bound_relax_factor: 0`` it is 1.4215108, our figure to
#: 1e-8 (measured at the same commit).
IPOPT_U30_RATE100_DEG = 1.4214620


def test_at_30_m_s_under_100_deg_s_the_limit_is_found_by_multiple_shooting():
    # Every start and both MPC runs diverge there (issue 31); multiple shooting needs no start. Checked here, not by
    # the solver: the flap is admissible, its run on a fresh simulator is bounded, brought back and has the
    # returned RMSE, and IPOPT's optimum (pinned above) is within 0.5 % (measured 3.4e-5 apart). The flap is the
    # returned array itself: above the flutter speed an open-loop re-run parts from a flap off by round-off as
    # exp(8.8 t) (the JSON's flap_deg, converted back to rad, diverges at 4.4 s).
    scenario = load_scenario(ENVELOPE, ["plant.flap_rate_limit_deg_s=100"])
    messages: list[str] = []
    ours = limit_of_scenario(scenario, progress=messages.append)
    assert ours.status == "optimal"
    assert "  every run diverges: multiple shooting from zero flap and zero states" in messages
    pitch = _rerun_admissible_and_suppressed(scenario, ours)
    assert np.max(np.abs(np.degrees(pitch))) < 9.0  # the optimum swings to 8.75 deg on its way back
    assert ours.pitch_rmse_deg == pitch_rmse_deg(pitch, problem_from_scenario(scenario).reference)
    theirs = IPOPT_U30_RATE100_DEG
    assert abs(ours.pitch_rmse_deg - theirs) <= 0.005 * theirs, (ours.pitch_rmse_deg, theirs)


def test_the_edge_moves_the_document_with_the_airspeed():
    # The closed-loop starts build their runs from the scenario's document: the edge's airspeed must be in it.
    scenario = load_scenario(ENVELOPE, ["plant.flap_rate_limit_deg_s=100"])
    moved = _at(scenario, 44.0)
    assert moved.plant.airspeed == 44.0 and model_mpc_scenario(moved).plant.airspeed == 44.0
    assert moved.plant.limits == scenario.plant.limits and np.array_equal(moved.initial_state, scenario.initial_state)


def test_a_closed_loop_start_whose_flap_diverges_on_the_case_is_skipped():
    # The plant moved to 44 m/s but not the document (as the edge did before): the exact-expansion MPC then flies
    # 30 m/s and completes, and its flap on the 44 m/s case diverges at 0.41 s. It used to be the start (a
    # RuntimeError out of `limit --edge`); now it is no start, and multiple shooting finds the limit: 1.3496 deg,
    # IPOPT 1.3495781 (casadi_limit at 44 m/s, measured at this commit) within 0.5 %.
    scenario = load_scenario(ENVELOPE)
    stale = replace(scenario, plant=replace(scenario.plant, airspeed=44.0))
    messages: list[str] = []
    result = limit_of_scenario(stale, progress=messages.append)
    assert "  every run diverges: multiple shooting from zero flap and zero states" in messages
    assert result.status == "optimal" and abs(result.pitch_rmse_deg - 1.3495781) <= 0.005 * 1.3495781
