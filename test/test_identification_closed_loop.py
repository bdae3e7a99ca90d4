"""Closed-loop identification: the plant's kernels from data taken while a controller holds it.

Checked against physics and independent calculations, not against pinned outputs:

* a linear plant identified in closed loop gives the exact zero-order-hold expansion of its linearisation
  (:class:`volterra_mpc.models.ExactVolterraModel`) up to the basis' own representation error: no closed-loop
  bias without noise;
* on the nonlinear plant the order-1 kernels differ from that expansion by about the spring's nonlinearity
  at the excitation amplitude, and predict held-out closed-loop inputs (fresh seeds, windows from measured
  states) with pitch NMSE <= 1e-2 at 18, 25 and 30 m/s (the envelope study's target, docs/identification.md); order 2 does better;
* open-loop identification above the flutter speed exits 2 with one line pointing to ``--closed-loop``;
* a bag recorded in closed loop (an LQR tracking a random-step reference, no added excitation) gives kernels
  that predict as well.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from aeroelastic_control.cli.main import main as cli_main
from aeroelastic_control.core.controller import BaseController
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.ros.run_to_bag import write_run_to_bag
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.scenario import Scenario
from aeroelastic_sim.model import AeroelasticPlant, PlantParameters, flutter_speed
from lqr_baseline.controller import LQRController
from volterra_mpc.identification_closed_loop import (closed_loop_config, default_memory_s, identify_closed_loop,
                                                     identify_closed_loop_from_records, open_loop_problem,
                                                     run_closed_loop, validate_closed_loop)
from volterra_mpc.identification_inputs import design_excitation
from volterra_mpc.kernels import KernelSet
from volterra_mpc.models import ExactVolterraModel
from volterra_mpc.predictor import nodal_interpolation

DT = 0.01


@pytest.fixture(scope="module")
def order1_sets():
    """Order-1 closed-loop sets (quick settings, default memory) at 18, 25 and 30 m/s, by airspeed."""
    return {u: identify_closed_loop(closed_loop_config(u, 1, quick=True), LQRController) for u in (18.0, 25.0, 30.0)}


def _exact_expansion(kernels: KernelSet, params: PlantParameters) -> tuple[np.ndarray, np.ndarray]:
    """(h1 (2, M), V0 (2, M, 4)) at samples 1..M of the plant's exact order-1 expansion (ZOH, linearisation)."""
    m = kernels.memory_steps["v0"]
    exact = ExactVolterraModel(AeroelasticPlant(kernels.airspeed, params), kernels.dt,
                               nodal_interpolation(m, 1, with_end=True), 1)  # one node per step: flap per step
    unit_flap = np.zeros(m + 1)
    unit_flap[0] = 1.0  # flap 1 rad held over step 0 only
    p = exact.prepare(np.zeros(4)).evaluate(unit_flap)
    v0 = np.zeros((2, m, 4))
    for s in range(4):
        free = exact.prepare(np.eye(4)[s]).evaluate(np.zeros(m + 1))
        v0[:, :, s] = np.stack([free.pitch, free.plunge])
    return np.stack([p.pitch, p.plunge]), v0


def _identified(kernels: KernelSet) -> tuple[np.ndarray, np.ndarray]:
    """(h1 (2, M), V0 (2, M, 4)) of an order-1 set at samples/lags 1..M."""
    return np.stack([kernels.bases[0] @ kernels.coefficients[0][o] for o in range(2)]), kernels.v0[:, 1:, :]


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


# ---------------------------------------------------------------------------- acceptance: held-out NMSE
@pytest.mark.parametrize("airspeed", [18.0, 25.0, 30.0])
def test_order1_closed_loop_sets_predict_held_out_inputs(order1_sets, airspeed):
    result = order1_sets[airspeed]
    assert airspeed > flutter_speed()  # the open-loop plant diverges here: only closed loop can identify it
    held_out = result.report["held_out"]
    assert set(held_out) == {"draws", "chirp"}
    for kind, figures in held_out.items():
        # The target: pitch NMSE <= 1e-2 over windows (the MPC's horizon, default memory) from
        # measured states, fresh excitation seeds, same peak (1 deg) as training.
        assert figures["nmse"] <= 1e-2, (airspeed, kind, figures)
        assert figures["windows"] >= 2 * 20
    kernels = result.kernels
    assert kernels.memory_s["v0"] == pytest.approx(default_memory_s(AeroelasticPlant(airspeed)))
    assert not kernels.fading_memory and kernels.validation["closed_loop"]


def test_order2_set_at_18_is_better_than_order1(order1_sets):
    order2 = identify_closed_loop(closed_loop_config(18.0, 2, quick=True), LQRController)
    order1 = order1_sets[18.0]
    for kind in ("draws", "chirp"):
        # Same validation excitations (same seeds and design); the quadratic spring is what order 2 adds,
        # so it must do clearly better (measured ~8x (draws) and ~14x (chirp) lower), not marginally.
        assert order2.report["held_out"][kind]["nmse"] < order1.report["held_out"][kind]["nmse"] / 3.0, kind


# ---------------------------------------------------------------------------- independent calculation
def test_linear_plant_is_identified_without_closed_loop_bias():
    params = PlantParameters().linear()
    kernels = identify_closed_loop(closed_loop_config(18.0, 1, quick=True, params=params), LQRController,
                                   validate_kinds=("chirp",)).kernels
    h_exact, v0_exact = _exact_expansion(kernels, params)
    h_id, v0_id = _identified(kernels)
    basis = kernels.bases[0]
    for o in range(2):
        # The only error left is the chosen basis' representation of the true kernel (its least-squares
        # projection, computed here) plus RK4-vs-exact ZOH (~1e-8): a closed-loop bias would show as much more.
        projection = basis @ np.linalg.lstsq(basis, h_exact[o], rcond=None)[0]
        representation = _relative(projection, h_exact[o])
        assert representation < 1e-3
        assert _relative(h_id[o], h_exact[o]) <= 1.5 * representation + 1e-6, o
        for s in range(4):
            # V0 is free per sample (no basis): only the kernel's basis error leaks into it (measured <= 1e-5).
            assert _relative(v0_id[o, :, s], v0_exact[o, :, s]) < 1e-4, (o, s)


def test_identified_order1_kernels_match_the_exact_linear_expansion(order1_sets):
    kernels = order1_sets[18.0].kernels
    h_exact, v0_exact = _exact_expansion(kernels, PlantParameters())
    h_id, v0_id = _identified(kernels)
    # The nonlinear plant's best order-1 model at the excitation amplitude is not its linearisation: the
    # quadratic spring's moment relative to the linear one is k2 |alpha| / k1 = 5 |alpha|/rad, 4.4 % at 0.5 deg
    # of pitch (about the peaks of these records). 3 % is below that and far above the linear-plant case
    # (5e-5, test above); measured 1.1-1.3 %.
    for o in range(2):
        assert _relative(h_id[o], h_exact[o]) < 0.03, o
        for s in range(4):
            assert _relative(v0_id[o, :, s], v0_exact[o, :, s]) < 0.03, (o, s)


def test_records_variant_fits_the_same_kernels_as_the_simulator_pipeline(order1_sets):
    config = closed_loop_config(18.0, 1, quick=True)
    plant = AeroelasticPlant(18.0)
    controller = LQRController(plant)
    exc = config.excitation
    records = run_closed_loop(plant, controller, design_excitation(exc, DT, n_records=exc.n_records + 1), DT)
    kernels = identify_closed_loop_from_records(records, config)
    direct = order1_sets[18.0].kernels
    # The same data but another split for basis selection: the kernels agree to well within the nonlinear
    # bias above (3 %), and predict held-out closed-loop inputs as well (within a factor 1.5).
    h_id, _ = _identified(kernels)
    h_direct, _ = _identified(direct)
    assert _relative(h_id[0], h_direct[0]) < 0.01
    figures = validate_closed_loop(kernels, plant, controller, config)[1]
    for kind, f in figures.items():
        assert f["nmse"] <= 1.5 * order1_sets[18.0].report["held_out"][kind]["nmse"], kind


# ---------------------------------------------------------------------------- failures
class _NoFlap(BaseController):
    """Flap 0 whatever the state: does not hold the plant above flutter."""

    def _reset(self, state, t):
        pass

    def _compute(self, t, state, reference):
        return 0.0, "ok", 0, {}


def test_a_controller_that_does_not_hold_the_plant_is_a_config_error():
    with pytest.raises(ConfigError, match="closed loop diverged"):
        identify_closed_loop(closed_loop_config(18.0, 1, quick=True), lambda plant: _NoFlap(DT))


def test_open_loop_identification_above_flutter_exits_2_with_one_line(capsys, tmp_path):
    code = cli_main(["identify", "--airspeed", "14.5", "--order", "1", "--out", str(tmp_path / "k.npz")])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert f"flutter speed ({flutter_speed():.2f} m/s" in err and "--closed-loop" in err
    assert not (tmp_path / "k.npz").exists()
    # The rule is the flutter mode's growth over the 4 s open-loop window (> x2), from the linearisation:
    # 13.5 m/s (x21, held-out chirp NMSE 0.46 open loop) is refused, the thesis's 12.5 m/s (x1.4) is not.
    assert open_loop_problem(AeroelasticPlant(13.5), 4.0) is not None
    assert open_loop_problem(AeroelasticPlant(12.5), 4.0) is None


# ---------------------------------------------------------------------------- bags and the command line
def test_closed_loop_bag_gives_kernels_that_predict(tmp_path, cli_json):
    rng = np.random.default_rng(3)
    # An LQR tracking a random-step reference (a new level every 0.05 s): the reference, not an added
    # excitation, is what makes the flap more than -K x here, as on a testbed run.
    reference = [{"t": round(0.05 * i, 2), "pitch_deg": float(rng.uniform(-1.0, 1.0))} for i in range(600)]
    doc = {"plant": {"airspeed": 18.0, "flap_limit_deg": 15.0}, "duration": 30.0, "reference": reference,
           "controllers": {"lqr": {"type": "lqr"}}, "active": "lqr"}
    bag = tmp_path / "closed_loop_bag"
    write_run_to_bag(run_in_process(Scenario.from_dict(doc)), bag)
    out = tmp_path / "from_bag.npz"
    report = cli_json("identify", "--from-bag", str(bag), "--closed-loop", "--order", "1", "--quick",
                      "--out", str(out), "--json")
    assert report["closed_loop"] and report["airspeed_m_s"] == 18.0
    for kind, figures in report["held_out"].items():
        # Validated as the simulator-made sets are (closed loop, fresh excitations); measured 1.7e-3 / 5.2e-3.
        assert figures["nmse"] <= 1e-2, kind
    kernels = KernelSet.load(str(out), airspeed=18.0, dt=DT)
    h_exact, _ = _exact_expansion(kernels, PlantParameters())
    assert _relative(_identified(kernels)[0][0], h_exact[0]) < 0.05  # the nonlinear bias, as above, less data


def test_cli_closed_loop_with_the_default_lqr_writes_a_kernel_set(tmp_path, cli_json):
    out = tmp_path / "k30.npz"
    report = cli_json("identify", "--airspeed", "30", "--order", "1", "--quick", "--closed-loop", "--memory", "0.4",
                      "--excitation-deg", "0.5", "--out", str(out), "--json")
    kernels = KernelSet.load(str(out), airspeed=30.0, dt=DT)
    assert kernels.memory_s["v0"] == pytest.approx(0.4)
    assert math.degrees(kernels.training_amplitude) == pytest.approx(0.5)
    # Shorter memory and half the amplitude than the acceptance sets: smaller nonlinear error, so the same bound.
    assert all(f["nmse"] <= 1e-2 for f in report["held_out"].values())
