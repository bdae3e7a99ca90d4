"""Identification on the unsteady plant (``plant.aerodynamics: wagner``): kernels of the plant that made the data.

Checked against an independent calculation: the pitch impulse response of the unsteady plant's 8-state
linearisation (Wagner-Jones lags, apparent mass), discretised exactly with the flap held over a step
(``expm`` of the augmented matrix), from steady flow at rest. Order-1 kernels identified on the nonlinear
unsteady plant at 1 deg must match it to about the spring's nonlinearity at that amplitude (measured 0.2-0.7 %
over the shipped schedule up to 26 m/s, 2-18 % above, see below), and miss the quasi-steady plant's by far more
(the mismatch the study measures); the shipped quasi-steady schedule misses the unsteady plant's by 7.5-208 %. Every path labels its kernel file
with the plant it was identified on (``aerodynamics``), the bag path from the simulator's recorded status.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from scipy.linalg import expm

from aeroelastic_control.cli.main import main as cli_main
from aeroelastic_control.ros.run_to_bag import write_run_to_bag
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.scenario import Scenario, load_scenario
from aeroelastic_sim.model import AeroelasticPlant
from aeroelastic_sim.unsteady import WAGNER, Aerodynamics, UnsteadyPlant
from lqr_baseline.controller import LQRController
from volterra_mpc.identification_closed_loop import closed_loop_config, design_model, identify_closed_loop
from volterra_mpc.kernels import KernelSet
from volterra_mpc.schedule import KernelSchedule

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WAGNER_SCHEDULE = os.path.join(ROOT, "config", "kernels", "schedule_wagner")
QS_SCHEDULE = os.path.join(ROOT, "config", "kernels", "schedule")
DT = 0.01


def impulse_response(plant, steps: int, dt: float = DT) -> np.ndarray:
    """Pitch per rad of flap held over step 0, per s (the kernel's sampling), at samples 1..steps: the exact
    zero-order-hold discretisation of ``plant``'s linearisation (its ``A``, ``B``; any number of states)."""
    A, B = plant.linearised().A, plant.linearised().B
    n = A.shape[0]
    M = expm(np.block([[A, B], [np.zeros((1, n + 1))]]) * dt)
    ad, x = M[:n, :n], M[:n, n].copy()
    out = []
    for _ in range(steps):
        out.append(x[1])
        x = ad @ x
    return np.array(out) / dt


def relative_error(kernels: KernelSet, plant) -> float:
    h = kernels.sampled(1, "pitch")
    exact = impulse_response(plant, h.size)
    return float(np.linalg.norm(h - exact) / np.linalg.norm(exact))


@pytest.fixture(scope="module")
def wagner_set():
    """Closed loop at 18 m/s (above both flutter speeds), quick settings, the schedule's memory."""
    config = closed_loop_config(18.0, 1, quick=True, memory_s=0.48, aerodynamics=Aerodynamics(WAGNER))
    return identify_closed_loop(config, lambda plant: LQRController(design_model(plant)))


def test_closed_loop_identification_on_the_unsteady_plant_gives_its_kernels(wagner_set):
    kernels = wagner_set.kernels
    assert kernels.aerodynamics == WAGNER and wagner_set.report["config"]["aerodynamics"] == WAGNER
    assert relative_error(kernels, UnsteadyPlant(18.0)) < 0.02  # the nonlinear spring at 1 deg, less data
    assert relative_error(kernels, AeroelasticPlant(18.0)) > 0.3  # not the quasi-steady plant's (0.52 apart)
    assert all(f["nmse"] <= 1e-2 for f in wagner_set.report["held_out"].values())


def test_shipped_wagner_schedule_is_the_unsteady_plants():
    wagner, quasi = KernelSchedule.load(WAGNER_SCHEDULE), KernelSchedule.load(QS_SCHEDULE)
    speeds = [e.airspeed for e in wagner.entries]
    assert speeds == [e.airspeed for e in quasi.entries] and speeds[0] == 6 and speeds[-1] == 40
    for entry in wagner.entries:
        kernels = KernelSet.load(entry.file, airspeed=entry.airspeed, dt=DT)
        assert kernels.aerodynamics == WAGNER, entry.file
        error = relative_error(kernels, UnsteadyPlant(entry.airspeed))
        # Measured <= 0.7 % up to 26 m/s; 2-18 % at 28-40 m/s, where the unmeasured lag states at a window's start
        # (not among the regressors) correlate with its flap through the feedback (docs/unsteady.md).
        assert error < (0.01 if entry.airspeed <= 26 else 0.25), entry.airspeed
        other = KernelSet.load(os.path.join(QS_SCHEDULE, os.path.basename(entry.file)), airspeed=entry.airspeed,
                               dt=DT)
        mismatch = relative_error(other, UnsteadyPlant(entry.airspeed))  # the quasi-steady schedule: 7.5-208 %
        assert mismatch > 0.05 and error < mismatch / 5, entry.airspeed
    with open(os.path.join(WAGNER_SCHEDULE, "index.yaml"), encoding="utf-8") as fh:
        assert "make_kernel_schedule.py --aerodynamics wagner" in fh.read()  # the command that made it


def test_wagner_schedule_warns_on_the_quasi_steady_plant_and_not_on_its_own():
    path = os.path.join(ROOT, "config", "scenarios", "wagner_mismatch_regulator.yaml")
    assert load_scenario(path, ["active=mpc_wagner"]).build_controller("mpc_wagner") is not None
    own = [w for w in load_scenario(path).warnings if w.startswith("controllers.mpc_wagner")]
    assert own == []
    other = load_scenario(path, ["plant.aerodynamics=quasi_steady"]).warnings
    line = next(w for w in other if w.startswith("controllers.mpc_wagner"))
    assert "kernels identified on the wagner plant are used on plant.aerodynamics quasi_steady" in line


def test_cli_closed_loop_aerodynamics_flag_and_scenario_label_the_file(tmp_path, capsys, cli_json):
    out = tmp_path / "k25.npz"
    report = cli_json("identify", "--airspeed", "25", "--order", "1", "--quick", "--closed-loop", "--memory", "0.48",
                      "--aerodynamics", "wagner", "--out", str(out), "--json")
    assert report["kernels"]["aerodynamics"] == WAGNER
    kernels = KernelSet.load(str(out), airspeed=25.0, dt=DT)
    # The default LQR (a stiffer loop than the demo LQI of the schedule) and quick settings: measured 5.7 %.
    assert kernels.aerodynamics == WAGNER
    assert relative_error(kernels, UnsteadyPlant(25.0)) < min(0.1, relative_error(kernels, AeroelasticPlant(25.0)) / 5)
    # The scenario's plant is the unsteady one: its active LQR holds it, the file says wagner without the flag.
    out2 = tmp_path / "k18.npz"
    scenario = os.path.join(ROOT, "config", "scenarios", "wagner_mismatch_regulator.yaml")
    code = cli_main(["identify", "--airspeed", "18", "--order", "1", "--quick", "--closed-loop", scenario,
                     "--memory", "0.48", "--out", str(out2)])
    assert code == 0, capsys.readouterr().err
    assert KernelSet.load(str(out2)).aerodynamics == WAGNER


def test_from_bag_of_an_unsteady_run_is_labelled_from_the_bag(tmp_path, capsys, cli_json):
    rng = np.random.default_rng(3)
    reference = [{"t": round(0.05 * i, 2), "pitch_deg": float(rng.uniform(-1.0, 1.0))} for i in range(400)]
    doc = {"plant": {"airspeed": 18.0, "flap_limit_deg": 15.0, "aerodynamics": "wagner"}, "duration": 20.0,
           "reference": reference, "controllers": {"lqr": {"type": "lqr"}}, "active": "lqr"}
    bag = tmp_path / "wagner_bag"
    write_run_to_bag(run_in_process(Scenario.from_dict(doc)), bag)
    out = tmp_path / "from_bag.npz"
    assert cli_json("identify", "--from-bag", str(bag), "--closed-loop", "--order", "1", "--quick",
                    "--memory", "0.48", "--out", str(out), "--json")["aerodynamics"] == WAGNER
    kernels = KernelSet.load(str(out), airspeed=18.0, dt=DT)
    assert kernels.aerodynamics == WAGNER
    assert relative_error(kernels, UnsteadyPlant(18.0)) < relative_error(kernels, AeroelasticPlant(18.0)) / 5
    # The flag must agree with what the bag recorded: one line naming it, exit 2.
    code = cli_main(["identify", "--from-bag", str(bag), "--closed-loop", "--order", "1", "--quick",
                     "--aerodynamics", "quasi_steady"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert err.startswith("aeroelastic identify: error: --aerodynamics:") and "recorded on the wagner plant" in err
