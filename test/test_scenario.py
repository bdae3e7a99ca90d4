"""Scenario files, the in-process runner and the ``aeroelastic run``/``modes`` CLI."""

import copy
import csv
import json
import math
import os

import numpy as np
import pytest
import yaml

from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.scenario import Scenario, apply_override, load_scenario
from aeroelastic_sim.simulator import Simulator
from aeroelastic_sim.metrics import control_effort_deg, pitch_rmse_deg
from aeroelastic_sim.model import AeroelasticPlant
from cli_in_process import run_cli

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENARIOS = os.path.join(ROOT, "config", "scenarios")

SWITCHING = {
    "plant": {"airspeed": 12.5, "nonlinear": True},
    "initial_state": {"pitch_deg": 5.0},
    "duration": 4.0,
    "reference": [{"t": 0.0, "pitch_deg": 0.0}, {"t": 2.0, "pitch_deg": 1.0}],
    "controllers": {
        "up": {"type": "open_loop", "flap": [{"t": 0.0, "flap_deg": 2.0}]},
        "down": {"type": "open_loop", "flap": [{"t": 0.0, "flap_deg": -1.0}, {"t": 3.0, "flap_deg": -3.0}]},
    },
    "active": "up",
    "switches": [{"t": 1.5, "controller": "down"}, {"t": 3.25, "controller": None}],
}


def cli(*args, cwd=ROOT):
    """``aeroelastic ARGS`` in this process (:func:`cli_in_process.run_cli`: a subprocess would spend seconds on
    imports; test_reliability_inprocess runs the exit code of a process)."""
    return run_cli(*args, cwd=cwd)


@pytest.mark.parametrize("name, expected", [
    ("u12p5_open_loop.yaml", 3.272), ("u12p5_open_loop_linear.yaml", 4.418),
    ("u6_open_loop.yaml", 0.609), ("u6_open_loop_linear.yaml", 0.626)])
def test_shipped_open_loop_scenarios_reproduce_spec_through_cli(name, expected):
    proc = cli("run", os.path.join(SCENARIOS, name), "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert round(out["pitch_rmse_deg"], 3) == expected
    assert out["control_effort_deg"] == 0.0 and out["steps"] == 1000 and out["solve_time_ms"] is None
    assert [s["controller"] for s in out["segments"]] == ["open_loop"]


def test_switch_produces_segments_with_the_right_boundaries(tmp_path):
    scenario = Scenario.from_dict(copy.deepcopy(SWITCHING))
    result = run_in_process(scenario)
    segs = result.segments
    assert [(s.controller, s.t_start, s.t_end) for s in segs] == [
        ("up", 0.0, 1.5), ("down", 1.5, 3.25), ("open_loop", 3.25, 4.0)]
    flap = np.degrees(result.flap)
    np.testing.assert_allclose(flap[:150], 2.0)
    np.testing.assert_allclose(flap[150:300], -1.0)
    np.testing.assert_allclose(flap[300:325], -3.0)
    np.testing.assert_allclose(flap[325:], 0.0)
    # Independent check: the same flap sequence straight through the simulator.
    sim = Simulator(AeroelasticPlant(12.5), initial_state=[0, math.radians(5), 0, 0])
    states, applied = sim.simulate(result.command)
    np.testing.assert_array_equal(states, result.states)
    ref = np.where(np.arange(401) * 0.01 >= 2.0 - 1e-9, math.radians(1.0), 0.0)
    assert segs[0].pitch_rmse_deg == pytest.approx(pitch_rmse_deg(states[:150, 1], ref[:150]), rel=1e-12)
    assert segs[1].control_effort_deg == pytest.approx(control_effort_deg(applied[150:325]), rel=1e-12)
    assert segs[2].pitch_rmse_deg == pytest.approx(pitch_rmse_deg(states[325:, 1], ref[325:]), rel=1e-12)
    assert result.pitch_rmse_deg == pytest.approx(pitch_rmse_deg(states[:, 1], ref), rel=1e-12)
    # The same run through the CLI, with the trajectory CSV.
    path = tmp_path / "switch.yaml"
    path.write_text(yaml.safe_dump(SWITCHING))
    traj = tmp_path / "traj.csv"
    proc = cli("run", str(path), "--json", "--in-process", "--trajectory", str(traj))
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert [(s["controller"], s["t_start"], s["t_end"]) for s in out["segments"]] == [
        ("up", 0.0, 1.5), ("down", 1.5, 3.25), ("open_loop", 3.25, 4.0)]
    assert out["solve_time_ms"]["median"] >= 0.0
    with open(traj, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["t", "plunge", "pitch_deg", "plunge_rate", "pitch_rate_deg_s", "flap_deg",
                             "pitch_ref_deg", "controller"]
    assert len(rows) == 401
    assert float(rows[200]["pitch_ref_deg"]) == pytest.approx(1.0)
    assert rows[151]["controller"] == "down" and float(rows[151]["flap_deg"]) == pytest.approx(-1.0)
    assert float(rows[400]["pitch_deg"]) == pytest.approx(math.degrees(states[400, 1]), rel=1e-15)


def test_set_overrides_including_list_items():
    doc = copy.deepcopy(SWITCHING)
    apply_override(doc, "reference.1.pitch_deg=0.5")
    apply_override(doc, "plant.airspeed=6")
    apply_override(doc, "controllers.up.flap.0.flap_deg=-2.5")
    s = Scenario.from_dict(doc)
    assert s.reference[1][1] == pytest.approx(math.radians(0.5))
    assert s.plant.airspeed == 6.0
    with pytest.raises(ConfigError, match=r"reference.7: no list item"):
        apply_override(doc, "reference.7.t=1")
    with pytest.raises(ConfigError, match="expected dotted.key=value"):
        apply_override(doc, "plant.airspeed")


@pytest.mark.parametrize("override, match", [
    ("plant.airspeedd=3", r"^plant.airspeedd: unknown key"),
    ("durration=3", r"^durration: unknown key"),
    ("plant.airspeed=fast", r"^plant.airspeed: expected a number"),
    ("plant.airspeed=-1", r"^plant.airspeed: must be > 0"),
    ("plant.nonlinear=3", r"^plant.nonlinear: expected true or false"),
    ("plant.dt=0", r"^plant.dt: must be > 0"),
    ("plant.params.c_alfa=1", r"plant.params.c_alfa: unknown plant parameter"),
    ("plant.flap_rate_limit_deg_s=-5", r"^plant.flap_rate_limit_deg_s: must be > 0"),
    ("initial_state.pitch=5", r"^initial_state.pitch: unknown key"),
    ("duration=0.005", r"^duration: .*not a whole number of steps"),
    ("reference.1.t=0", r"^reference.1.t: times must increase"),
    ("reference.0.pitch_deg=[1]", r"^reference.0.pitch_deg: expected a number"),
    ("reference=3", r"^reference: expected a list"),
    ("active=lqr", r"^active: unknown controller 'lqr'"),
    ("switches.0.controller=mpc", r"^switches.0.controller: unknown controller"),
    ("switches.0.t=9", r"^switches.0.t: 9.0 s is not before the end"),
    ("controllers.up.type=pid", r"^controllers.up.type: must be one of"),
    ("controllers.up.flapp=1", r"^controllers.up.flapp: unknown key"),
    ("controllers.up.flap.0.flap_deg=x", r"^controllers.up.flap.0.flap_deg: expected a number"),
    ("controllers.up.csv=missing.csv", r"controllers.up: give exactly one"),
    ("timing=fast", r"^timing: must be one of lockstep, realtime"),
    ("lockstep_timeout_s=0", r"^lockstep_timeout_s: must be > 0"),
    ("lockstep_timeout_s=x", r"^lockstep_timeout_s: expected a number"),
    ("plant.flap_limit_deg=.inf", r"^plant.flap_limit_deg: must be finite"),
    ("plant.flap_rate_limit_deg_s=.inf", r"^plant.flap_rate_limit_deg_s: must be finite"),
    ("plant.pitch_stop_deg=0", r"^plant.pitch_stop_deg: must be > 0"),
    ("plant.pitch_stop_deg=.inf", r"^plant.pitch_stop_deg: must be finite"),
    ("initial_state.pitch_deg=1.0e+6", r"^initial_state.pitch_deg: 1e\+06 deg is beyond plant.pitch_stop_deg = 45"),
    ("initial_state.pitch_deg=50.0", r"^initial_state.pitch_deg: 50 deg is beyond plant.pitch_stop_deg"),
])
def test_bad_scenarios_are_refused_with_the_dotted_path(override, match):
    doc = copy.deepcopy(SWITCHING)
    apply_override(doc, override)
    with pytest.raises(ConfigError, match=match):
        Scenario.from_dict(doc)


def test_missing_csv_file_is_refused(tmp_path):
    doc = copy.deepcopy(SWITCHING)
    doc["controllers"]["up"] = {"type": "open_loop", "csv": "nope.csv"}
    with pytest.raises(ConfigError, match=r"^controllers.up.csv: file not found: nope.csv"):
        Scenario.from_dict(doc, base_dir=str(tmp_path))


def test_open_loop_csv_schedule(tmp_path):
    (tmp_path / "flap.csv").write_text("t,flap_deg\n0.0,1.0\n0.5,-2.0\n")
    doc = copy.deepcopy(SWITCHING)
    doc["controllers"] = {"ol": {"type": "open_loop", "csv": "flap.csv"}}
    doc["active"], doc["switches"], doc["duration"] = "ol", [], 1.0
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(doc))
    result = run_in_process(load_scenario(str(path)))
    np.testing.assert_allclose(np.degrees(result.flap[:50]), 1.0)
    np.testing.assert_allclose(np.degrees(result.flap[50:]), -2.0)
    (tmp_path / "flap.csv").write_text("t,flap\n0.0,1.0\n")
    with pytest.raises(ConfigError, match=r"controllers.ol.csv: .*columns t,flap_deg"):
        load_scenario(str(path))


def test_cli_usage_errors_exit_2_without_traceback(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(SWITCHING))
    for args, needle in [
        (("run", str(path), "--set", "plant.airspeedd=3"), "plant.airspeedd: unknown key"),
        (("run", str(tmp_path / "nope.yaml")), "scenario file not found"),
        (("run", str(path), "--set", "controllers.up.type=pid"), "controllers.up.type"),
        (("run",), "the following arguments are required"),
        (("modes", "--airspeed", "0"), "--airspeed must be finite and > 0"),
        (("modes", "--airspeed", "6", "--param", "m=-1"), "'m' must be > 0"),
        (("frobnicate",), "invalid choice"),
    ]:
        proc = cli(*args)
        assert proc.returncode == 2, (args, proc.stdout, proc.stderr)
        assert needle in proc.stderr
        assert "Traceback" not in proc.stderr
    (tmp_path / "bad.yaml").write_text("plant: [1, 2\n")
    proc = cli("run", str(tmp_path / "bad.yaml"))
    assert proc.returncode == 2 and "not valid YAML" in proc.stderr and "Traceback" not in proc.stderr


def test_modes_cli_json():
    proc = cli("modes", "--airspeed", "12.5", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert [[round(v, 3) for v in e] for e in out["eigenvalues"]] == [
        [0.088, 13.898], [0.088, -13.898], [-5.237, 9.421], [-5.237, -9.421]]
    assert out["modes"][0]["settling_or_doubling_time_s"] == pytest.approx(7.92, abs=0.01)
    assert set(out["modes"][0]) >= {"frequency_rad_s", "damping_ratio", "settling_or_doubling_time_s"}
    assert out["flutter_speed"] == pytest.approx(12.37, abs=0.005)
    text = cli("modes", "--airspeed", "6")
    assert text.returncode == 0 and "flutter speed" in text.stdout
