"""``aeroelastic identify --model ...`` (volterra_mpc/peer_identify.py) and the ``peer_mpc`` controller from its model
file: the file's metadata, the shipped Koopman scenario, the one-line refusals, and the ROS run with the Volterra
MPC in hot standby."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from aeroelastic_control.ros.run_to_bag import write_run_to_bag
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.scenario import Scenario, load_scenario
from test_deepc import ros_run_equals_in_process
from test_reliability_inprocess import assert_one_line_error, cli
from volterra_mpc.identification_config import ExcitationConfig
from volterra_mpc.identification_inputs import design_excitation
from volterra_mpc.peer_file import load_model_file

pytest.importorskip("nfoursid")
pytest.importorskip("pysindy")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
KOOPMAN = os.path.join(ROOT, "config", "scenarios", "koopman_u6_regulator.yaml")
DEEPC = os.path.join(ROOT, "config", "scenarios", "deepc_u6_regulator.yaml")
PEER_SWITCH = os.path.join(ROOT, "config", "scenarios", "peers_u6_switch.yaml")
#: Its controllers, in the order they are in charge.
PEER_SWITCH_CONTROLLERS = ("subspace", "koopman", "sindy", "narx", "deepc", "mpc")
#: The physical limit of the 6 m/s regulator case and the open loop's pitch RMSE, deg (test_deepc's numbers:
#: config/scenarios/u6_regulator_best.yaml is 0.528, the open loop u6_open_loop.yaml 0.609).
PHYSICAL_LIMIT_U6_DEG = 0.526
OPEN_LOOP_U6_DEG = 0.609


def test_identify_writes_the_model_file_with_its_record_and_held_out_report(tmp_path):
    """``identify --model sindy``: the file's metadata names the type, airspeed, dt, the record (source, length),
    the package versions and the held-out NMSE by kind; a ``peer_mpc`` controller loads it at that airspeed."""
    out = tmp_path / "sindy.npz"
    proc = cli("identify", "--model", "sindy", "--airspeed", "6", "--record-s", "5", "--out", out, "--json")
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    file = load_model_file(str(out), "m", airspeed=6.0, dt=0.01, kind="sindy")
    meta = file.metadata
    assert meta["type"] == report["type"] == "sindy" and meta["airspeed_m_s"] == 6.0 and meta["dt_s"] == 0.01
    assert meta["record_samples"] == 501 and meta["source"].startswith("simulated (5 s, 5 deg, seed 0)")
    assert set(meta["held_out_nmse"]) == {"draws", "chirp", "step"}
    # The quasi-steady plant is a polynomial field of degree 2: SINDYc predicts its 1 s windows to well below 1 %.
    assert max(meta["held_out_nmse"].values()) < 1e-2
    assert meta["package_versions"]["pysindy"].startswith("2.1")


def test_a_model_identified_on_the_unsteady_plant_says_so(tmp_path):
    """``identify --model subspace --aerodynamics wagner``: the file's metadata names the plant it was fitted on
    (it said ``quasi_steady``: the unsteady plant has no ``aerodynamics`` attribute to read)."""
    out = tmp_path / "subspace.npz"
    proc = cli("identify", "--model", "subspace", "--airspeed", "6", "--record-s", "3", "--aerodynamics", "wagner",
               "--out", out, "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["aerodynamics"] == "wagner"
    assert load_model_file(str(out), "m", airspeed=6.0, dt=0.01, kind="subspace").metadata["aerodynamics"] == "wagner"


def test_a_bag_is_a_record_for_every_peer(tmp_path):
    """``--from-bag``: a run's bag (5 s of the identification's random flap through the open-loop controller at
    6 m/s) is the record: the model file names the bag, its length and airspeed; two bags are refused."""
    flap = design_excitation(ExcitationConfig(amplitude=math.radians(5.0), record_steps=500, n_records=1), 0.01)[0]
    csv = tmp_path / "flap.csv"
    csv.write_text("t,flap_deg\n" + "".join(f"{k * 0.01!r},{math.degrees(f)!r}\n" for k, f in enumerate(flap)))
    bag = tmp_path / "excitation"
    write_run_to_bag(run_in_process(Scenario.from_dict({
        "plant": {"airspeed": 6.0, "flap_limit_deg": 90.0}, "duration": 5.0,
        "controllers": {"excite": {"type": "open_loop", "csv": str(csv)}}, "active": "excite"})), bag)
    out = tmp_path / "koopman.npz"
    proc = cli("identify", "--model", "koopman", "--from-bag", bag, "--out", out)
    assert proc.returncode == 0, proc.stderr
    meta = load_model_file(str(out), "m", airspeed=6.0, dt=0.01).metadata
    assert meta["source"] == str(bag) and meta["record_samples"] == 501
    assert max(meta["held_out_nmse"].values()) < 0.05
    assert_one_line_error(cli("identify", "--model", "koopman", "--from-bag", bag, bag),
                          "--from-bag: a koopman model is fitted to one record; give one bag, got 2")


def test_above_the_flutter_speed_a_peer_is_identified_in_closed_loop(tmp_path):
    """12.5 m/s (above the flutter speed, 12.37 m/s): the open-loop record diverges, so ``--closed-loop`` records
    with an LQR holding the plant and 1 deg peak flap added to its command; the held-out windows are closed-loop too.
    The N4SID model of the record predicts the applied flap's response to well below 1 % (measured 5e-5 with 10 s)."""
    out = tmp_path / "subspace.npz"
    proc = cli("identify", "--model", "subspace", "--airspeed", "12.5", "--closed-loop", "--record-s", "5",
               "--out", out, "--json")
    assert proc.returncode == 0, proc.stderr
    meta = load_model_file(str(out), "m", airspeed=12.5).metadata
    assert meta["source"].startswith("closed loop (5 s, 1 deg added") and meta["held_out"]["closed_loop"] is True
    assert max(meta["held_out_nmse"].values()) < 1e-2
    assert_one_line_error(cli("identify", "--model", "subspace", "--airspeed", "14.5"),
                          "--airspeed: airspeed 14.5 m/s is above the flutter speed", "add --closed-loop")


def test_the_koopman_scenario_regulates_between_the_physical_limit_and_the_open_loop():
    """config/scenarios/koopman_u6_regulator.yaml (the shipped EDMDc model of degree 2, the MPC of
    u6_regulator_best): measured 0.531 deg, the Volterra MPC 0.528, the physical limit 0.526."""
    run = run_in_process(load_scenario(KOOPMAN))
    assert run.status == "completed" and set(run.statuses["koopman"]) == {"ok"}
    assert PHYSICAL_LIMIT_U6_DEG < run.pitch_rmse_deg < 1.02 * PHYSICAL_LIMIT_U6_DEG < OPEN_LOOP_U6_DEG


def test_bad_model_input_is_one_line_exit_2(tmp_path, cli_error):
    # One refusal as a process (the exit code and stderr of the real command), the rest in this process.
    assert_one_line_error(cli("identify", "--model", "narmax", "--airspeed", "6"),
                          "--model narmax: unknown model type; expected one of volterra, subspace, koopman, sindy, "
                          "narx, deepc")

    cli_error("identify", "--model", "koopman", "--airspeed", "6", "--record-s", "0.2", "--degree", "3",
              contains=("a koopman (degree 3) model needs a finite record of at least 72 samples", "got 21"))
    cli_error("identify", "--model", "subspace", "--airspeed", "6", "--observables", "rbf",
              contains=("--observables: only with --model koopman",))
    cli_error("identify", "--model", "deepc", "--airspeed", "6", "--record-s", "0.5",
              contains=("51 samples (0.51 s) are too few", "needs at least 116 samples (1.16 s)"))
    cli_error("run", KOOPMAN, "--in-process", "--set", "plant.airspeed=12.5",
              contains=("controllers.koopman.model:", "identified at 6 m/s, the plant flies at 12.5 m/s"))
    cli_error("run", KOOPMAN, "--in-process", "--set", "controllers.koopman.model_type=sindy",
              contains=("controllers.koopman.model:", "a koopman model, not the sindy model asked for"))
    cli_error("run", KOOPMAN, "--in-process", "--set", "controllers.koopman.model=../kernels/u6_order1.npz",
              contains=("controllers.koopman.model:", "not a peer model"))
    cli_error("run", KOOPMAN, "--in-process", "--set", "controllers.koopman.model=../kernels/u6_narx2.npz",
              contains=("controllers.koopman.model:", "a narx model, not the koopman model asked for"))
    # DeePC on a record that is not persistently exciting (one sine: rank 2): the rank and the length needed.
    t = np.arange(400) * 0.01
    sine = tmp_path / "sine.npz"
    np.savez(sine, t=t, flap=np.radians(np.sin(2.0 * np.pi * t)), pitch=np.zeros_like(t), plunge=np.zeros_like(t))
    cli_error("run", DEEPC, "--in-process", "--set", f"controllers.deepc.data={sine}", "--set",
              "controllers.deepc.excitation=null",
              contains=("controllers.deepc.data:", "has rank 2 < 60: not persistently exciting; record at least "
                        "120 samples (1.2 s)"))


@pytest.mark.slow
def test_every_peer_through_ros_in_hot_standby_equals_the_in_process_run(tmp_path):
    """The demo's layout with every peer: config/scenarios/peers_u6_switch.yaml, the MPC on the subspace, Koopman,
    SINDy and NARX models (peer_mpc_node each), deepc_node and volterra_mpc_node, each its own process, all computing
    every step (hot standby); the mux hands the flap to each peer in turn, a second each, and to the Volterra MPC at
    5 s. Lockstep, so the distributed run is the in-process run to 1e-9: every metric, by controller and by segment
    (generous time limits: no solve may stop at a load-dependent time). One ROS run for all of them."""
    overrides = [f"controllers.{name}.time_limit=0.5" for name in PEER_SWITCH_CONTROLLERS]
    out = ros_run_equals_in_process(PEER_SWITCH, overrides, tmp_path)
    assert out["steps"] == 600
    assert [s["controller"] for s in out["segments"]] == list(PEER_SWITCH_CONTROLLERS)
    # Every model-based controller solved every step (DeePC holds its first t_ini - 1 from the 5 deg initial state).
    assert all(out["not_ok_steps"][name] == 0 for name in PEER_SWITCH_CONTROLLERS if name != "deepc")
