"""DeePC (volterra_mpc/deepc.py): the fundamental-lemma anchor against the exact-model MPC, the data checks, the
status of the initial window, and the scenario run on the nonlinear plant."""

from __future__ import annotations

import json
import math
import os
import subprocess

import numpy as np
import pytest

from aeroelastic_control.analysis.bag_analysis import compare_metrics
from aeroelastic_control.core.errors import ConfigError, DataError
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.result import write_trajectory_csv
from aeroelastic_control.simulation.scenario import Scenario, load_scenario
from aeroelastic_sim.model import AeroelasticPlant
from volterra_mpc.deepc import DeePC
from volterra_mpc.deepc_data import Record, hankel_data, record_for
from volterra_mpc.deepc_settings import DeePCSettings
from volterra_mpc.identification_config import ExcitationConfig
from volterra_mpc.identification_inputs import design_excitation

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HORIZON = 0.5  # s: 50 steps
WEIGHTS = {"w_pitch": 100.0, "w_flap": 1.0}


def linear_tracking(controller: dict, *, rate: float | None = 20.0) -> Scenario:
    """Linear plant (k_alpha2 = 0) at 6 m/s (stable), from rest, a 2 deg pitch step at 0.2 s; a 3 deg flap limit
    and a 20 deg/s rate limit that the step drives both against."""
    return Scenario.from_dict({
        "plant": {"airspeed": 6.0, "nonlinear": False, "dt": 0.01, "flap_limit_deg": 3.0,
                  "flap_rate_limit_deg_s": rate},
        "initial_state": {"pitch_deg": 0.0}, "duration": 3.0,
        "reference": [{"t": 0.0, "pitch_deg": 0.0}, {"t": 0.2, "pitch_deg": 2.0}],
        "controllers": {"c": controller}, "active": "c", "switches": []})


DEEPC = {"type": "deepc", "data": "simulate", "excitation": {"duration": 5.0, "amplitude_deg": 2.0}, "t_ini": 4,
         "horizon": HORIZON, "lambda_g": 0.0, "lambda_y": None, "time_limit": 1.0, **WEIGHTS}


def test_deepc_equals_the_exact_model_mpc_on_noise_free_linear_data():
    """The fundamental lemma (Willems; Coulson et al. 2019, Theorem 5.1): with persistently exciting noise-free data
    of the linear plant, T_ini = 4 >= its lag (2: pitch and plunge observe the 4 states in 2 samples) and no
    regularisation, DeePC's feasible set is the plant's trajectories, so its QP is the exact-model MPC's QP with
    the same cost (pitch at samples 1..N, flap at 0..N-1: the MPC's last node is free and its cost 0) and the
    same flap and rate limits. The reference: the project's own Volterra MPC with ``kernels: exact``, order 1
    (the plant's zero-order-hold discretisation), one node per step, re-solved every step.

    Tolerance: both QPs are solved by OSQP to eps_abs = eps_rel = 1e-5 in degree units, so each command is within
    a few 1e-5 deg of the exact optimum; 1e-4 deg on the flap (measured 1.3e-5) and 1e-6 rad on the pitch (the
    stable closed loop's response to those differences; measured 1.3e-8). The simulator's RK4 step and the MPC's
    matrix exponential differ by about 1e-10 per step, far below."""
    scenario = linear_tracking(DEEPC)
    settings = scenario.controller_settings["c"]
    data = hankel_data(record_for(settings, scenario.plant.plant), settings)
    depth = settings.window_steps + settings.system_order
    assert data.input_rank == depth  # the flap is persistently exciting of order L + n
    assert data.data_rank == settings.window_steps + 4  # rank [U; Y] = m L + n: noise-free data of a 4-state plant
    mpc = {"type": "volterra_mpc", "kernels": "exact", "order": 1, "horizon": HORIZON, "control_horizon": 0.01,
           "node_spacing": 0.01, "first_node": "free", "time_limit": 1.0, **WEIGHTS}
    runs = {name: run_in_process(linear_tracking(c)) for name, c in (("deepc", DEEPC), ("mpc", mpc))}
    for run in runs.values():
        assert set(run.statuses["c"]) == {"ok"}
    flap_deg = {name: np.degrees(run.flap) for name, run in runs.items()}
    assert np.max(np.abs(flap_deg["mpc"])) == pytest.approx(3.0)  # the flap limit is active ...
    assert np.max(np.abs(np.diff(flap_deg["mpc"]))) == pytest.approx(0.2)  # ... and the rate limit (20 deg/s * dt)
    assert np.max(np.abs(flap_deg["deepc"] - flap_deg["mpc"])) < 1e-4
    assert np.max(np.abs(runs["deepc"].states[:, 1] - runs["mpc"].states[:, 1])) < 1e-6


def test_a_flap_record_that_is_not_persistently_exciting_is_one_line_with_the_rank_and_the_length(tmp_path):
    t = np.arange(400) * 0.01
    flap = math.radians(1.0) * np.sin(2.0 * math.pi * t)  # one sine: rank 2 of the depth-58 Hankel matrix
    path = tmp_path / "step.npz"
    np.savez(path, t=t, flap=flap, pitch=np.zeros_like(t), plunge=np.zeros_like(t))
    settings = DeePCSettings(data=str(path), t_ini=4, horizon=HORIZON, path="controllers.d")
    with pytest.raises(DataError, match=r"^controllers\.d\.data: .*rank 2 < 58: not persistently exciting; record "
                                         r"at least 116 samples \(1\.16 s\)"):
        hankel_data(record_for(settings, AeroelasticPlant(6.0)), settings)
    short = DeePCSettings(data="simulate", excitation={"duration": 0.5}, horizon=HORIZON, path="controllers.d")
    with pytest.raises(DataError, match=r"51 samples .* are too few .* at least 116 samples"):
        hankel_data(record_for(short, AeroelasticPlant(6.0)), short)


def test_a_data_file_gives_the_same_hankel_matrices_as_the_record_it_holds(tmp_path):
    simulated = DeePCSettings(data="simulate", excitation={"duration": 3.0}, horizon=0.2)
    record = record_for(simulated, AeroelasticPlant(6.0))
    path = tmp_path / "rec.npz"
    x = record.states
    np.savez(path, t=np.arange(len(x)) * 0.01, flap=record.flap, plunge=x[:, 0], pitch=x[:, 1])
    from_file = DeePCSettings(data=str(path), horizon=0.2)
    a, b = hankel_data(record, simulated), hankel_data(record_for(from_file, None), from_file)
    np.testing.assert_array_equal(a.Y_f, b.Y_f)
    np.testing.assert_array_equal(a.U_p, b.U_p)
    with pytest.raises(DataError, match="t must be uniform on the control step dt = 0.02 s"):
        record_for(DeePCSettings(data=str(path), horizon=0.2, dt=0.02), None)


def test_the_trajectory_csv_of_a_run_is_a_data_file(tmp_path):
    """A run's trajectory CSV (write_trajectory_csv, what `aeroelastic run --csv` writes) read as DeePC's data: the
    same Hankel matrices as the run's own flap and states (to the CSV's repr round trip of deg <-> rad)."""
    flap = design_excitation(ExcitationConfig(amplitude=math.radians(2.0), record_steps=300, n_records=1), 0.01)[0]
    schedule = tmp_path / "flap.csv"
    schedule.write_text("t,flap_deg\n" + "".join(f"{k * 0.01!r},{math.degrees(f)!r}\n" for k, f in enumerate(flap)))
    run = run_in_process(Scenario.from_dict({
        "plant": {"airspeed": 6.0, "nonlinear": False, "dt": 0.01}, "duration": 3.0,
        "controllers": {"ol": {"type": "open_loop", "csv": str(schedule)}}, "active": "ol"}))
    path = tmp_path / "run.csv"
    write_trajectory_csv(run, str(path))
    settings = DeePCSettings(data=str(path), horizon=0.2)
    from_csv = hankel_data(record_for(settings, None), settings)
    own = hankel_data(Record(run.flap, run.states, "run"), settings)
    np.testing.assert_allclose(from_csv.Y_f, own.Y_f, rtol=0, atol=1e-12)
    np.testing.assert_allclose(from_csv.U_f, own.U_f, rtol=0, atol=1e-12)


def test_options_are_checked_once_with_the_key_named():
    with pytest.raises(ConfigError, match=r"controllers\.d\.outputs: unknown output 'yaw'"):
        DeePCSettings(outputs=("pitch", "yaw"), path="controllers.d")
    with pytest.raises(ConfigError, match=r"controllers\.d\.w_plunge: needs plunge among the outputs"):
        DeePCSettings(outputs=("pitch",), w_plunge=1.0, path="controllers.d")
    with pytest.raises(ConfigError, match=r"controllers\.d\.excitation: only with data: simulate"):
        DeePCSettings(data="x.npz", excitation={}, path="controllers.d")
    with pytest.raises(ConfigError, match=r"controllers\.d\.lambda_y: must be > 0"):
        DeePCSettings(lambda_y=0.0, path="controllers.d")


def test_the_initial_window_is_held_until_t_ini_samples_are_measured_then_solved():
    """From a state other than rest the past is unknown: t_ini - 1 held steps (status says why), then solves."""
    run = run_in_process(Scenario.from_dict({
        "plant": {"airspeed": 6.0, "nonlinear": False, "dt": 0.01, "flap_limit_deg": 3.0},
        "initial_state": {"pitch_deg": 3.0}, "duration": 1.0, "controllers": {"c": DEEPC}, "active": "c"}))
    assert run.statuses["c"][:3] == ["fallback_hold"] * 3 and set(run.statuses["c"][3:]) == {"ok"}
    assert np.all(run.flap[:3] == 0.0) and np.max(np.abs(run.flap[3:])) > 0.0


def test_the_deepc_scenario_regulates_the_nonlinear_plant_better_than_open_loop():
    """config/scenarios/deepc_u6_regulator.yaml: regularised DeePC on the nonlinear plant at 6 m/s. Its pitch RMSE
    must lie above the physical limit at 6 m/s (0.526 deg: config/scenarios/u6_regulator_best.yaml) and clearly below
    the open loop's (0.609 deg)."""
    # A generous time limit: the test is about the controller, not this (loaded) machine's speed.
    scenario = load_scenario(os.path.join(ROOT, "config", "scenarios", "deepc_u6_regulator.yaml"),
                             ["controllers.deepc.time_limit=1.0"])
    run = run_in_process(scenario)
    open_loop = run_in_process(load_scenario(os.path.join(ROOT, "config", "scenarios", "u6_open_loop.yaml")))
    assert run.status == "completed"
    assert 0.52 < run.pitch_rmse_deg < 0.97 * open_loop.pitch_rmse_deg


def test_set_airspeed_records_the_simulated_data_again_at_the_new_airspeed():
    """``data: simulate``: a change of 0.05 m/s or less keeps the data; a larger one records them again on the plant
    at the new airspeed (the same Hankel matrices as a DeePC built there) and the QP still solves; above the flutter
    speed the open-loop record diverges and the data stay (status detail says from where)."""
    settings = DeePCSettings(data="simulate", excitation={"duration": 3.0}, horizon=0.2)
    c = DeePC(settings, hankel_data(record_for(settings, AeroelasticPlant(6.0)), settings), AeroelasticPlant(6.0))
    first = c.data
    c.set_airspeed(6.04)
    assert c.data is first and c.data_airspeed == 6.0
    c.set_airspeed(8.0)
    np.testing.assert_array_equal(c.data.Y_f, hankel_data(record_for(settings, AeroelasticPlant(8.0)), settings).Y_f)
    c.reset(np.zeros(4))
    c.update(0.0, np.zeros(4), math.radians(1.0))
    assert c.last_solve.status == "ok"
    c.set_airspeed(20.0)
    assert c.data_airspeed == 8.0 and c.airspeed == 20.0
    c.update(0.01, np.zeros(4), math.radians(1.0))
    assert c.last_solve.detail["data_airspeed_m_s"] == 8.0


def test_a_servo_lag_is_a_warning_deepc_cannot_see_it():
    scenario = load_scenario(os.path.join(ROOT, "config", "scenarios", "deepc_u6_regulator.yaml"),
                             ["plant.flap_lag_s=0.03"])
    assert any("servo lag or delay; DeePC's past is the flap applied" in w for w in scenario.warnings)
    assert load_scenario(os.path.join(ROOT, "config", "scenarios", "deepc_u6_regulator.yaml")).warnings == ()


# --------------------------------------------------------------------------- through ROS
def ros_run_equals_in_process(scenario: str, overrides: list[str], tmp_path) -> dict:
    """``aeroelastic run SCENARIO --ros`` with ``overrides``, lockstep, compared with the in-process run: every metric
    to 1e-9 (set generous time limits: no solve may stop at a load-dependent time). The ROS run's JSON."""
    args = [a for o in overrides for a in ("--set", o)]
    proc = subprocess.run([os.path.join(ROOT, ".venv", "bin", "aeroelastic"), "run", scenario, "--ros", "--out",
                           str(tmp_path / "bag"), "--json", *args], capture_output=True, text=True, cwd=ROOT,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout)
    reference = run_in_process(load_scenario(scenario, overrides)).to_json()
    drop = ("solve_time_ms", "solve_time_ms_by_controller", "wall_s")
    assert compare_metrics({k: v for k, v in out.items() if k not in drop},
                           {k: v for k, v in reference.items() if k not in drop}, tol=1e-9) == []
    assert out["status"] == "completed"
    return out
