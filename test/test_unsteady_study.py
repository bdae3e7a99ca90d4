"""The mismatch study on the unsteady plant (report section "On a plant nobody designed on", issue 28).

* Acceptance (slow: 7 MPC runs and 7 limits): the Volterra MPC on the kernel schedule identified from the
  unsteady plant (``config/kernels/schedule_wagner``) within 1.05x of that plant's physical limit at every study
  airspeed up to 25 m/s and within 1.10x at 30 m/s (regulator from 5 deg, 10 s, |flap| <= 15 deg). The limit is
  whole-run optimal control of the same exact plant: nothing does better, so the ratio is >= 1 up to the limit's
  own convergence tolerance (checked too).
* The study's limit start (the quasi-steady LQI's flap) gives ``aeroelastic limit``'s own value where that
  converges (18 m/s; slow: two limits, 30-60 s on the loaded machine).
* Bad input: one line naming the key, exit 2 (or a warning for the mismatch the study flies on purpose).
"""

from __future__ import annotations

import os

import pytest

from aeroelastic_control.cli.main import main as cli_main
from aeroelastic_control.studies.physical_limit import limit_of_scenario
from aeroelastic_control.report.unsteady_plant import (ACCEPTANCE, FULL_GRID, Grid, acceptance_lines, limit_job,
                                                        run_study, scenario, table_lines)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
REGULATOR = os.path.join(ROOT, "config", "scenarios", "wagner_mismatch_regulator.yaml")


@pytest.mark.heavy
def test_study_limit_start_gives_the_limit_commands_value():
    study = limit_job(("regulator", "ideal", 18.0))
    own = limit_of_scenario(scenario("regulator", "ideal", 18.0, "lqr"))
    assert study.status == "completed" and own.converged
    assert study.pitch_rmse_deg == pytest.approx(own.pitch_rmse_deg, abs=1e-6)  # measured 4e-10 deg apart


def test_study_variants_are_the_cases_they_say():
    rate = scenario("tracking", "rate100", 25.0, "mpc_wagner")
    assert rate.plant.flap_rate_limit_deg_s == 100.0 and rate.plant.aerodynamics.model == "wagner"
    assert rate.plant.airspeed == 25.0 and rate.active == "mpc_wagner" and list(rate.controllers) == ["mpc_wagner"]
    noisy = scenario("regulator", "noise", 12.5, "lqr_plant")
    assert noisy.sensor is not None and noisy.controllers["lqr_plant"]["state_source"] == "estimate"
    assert scenario("regulator", "ideal", 6.0, "open_loop").active is None


@pytest.mark.heavy
def test_mpc_on_the_unsteady_plants_kernels_is_within_the_acceptance_of_its_limit():
    grid = Grid(FULL_GRID.airspeeds, ("regulator",), ("ideal",), ("mpc_wagner",))
    result = run_study(1, None, grid)
    for u in grid.airspeeds:
        run, limit = result.row("regulator", "ideal", u, "mpc_wagner"), result.limit("regulator", "ideal", u)
        assert run.status == "completed" and limit.status == "completed", (u, run.status, limit.status)
        ratio = run.pitch_rmse_deg / limit.pitch_rmse_deg
        bound = next(b for top, b in ACCEPTANCE if u <= top)
        # Measured 1.001-1.020 over the grid; the limit converges to 1e-6 relative, so >= 1 - 1e-5.
        assert 1.0 - 1e-5 <= ratio <= bound, (u, ratio)
    lines = acceptance_lines(result)
    assert len(lines) == len(grid.airspeeds) and all(line.endswith(": met") for line in lines)
    assert len(table_lines(result, "regulator", "ideal")) == 2 + len(grid.airspeeds)


# ---------------------------------------------------------------------------- bad input
def test_unknown_aerodynamics_is_one_line_naming_the_key(capsys, cli_error):
    cli_error("run", REGULATOR, "--set", "plant.aerodynamics=theodorsen", contains=("plant.aerodynamics",))
    cli_error("limit", REGULATOR, "--set", "plant.aerodynamics=unsteady", contains=("plant.aerodynamics",))
    with pytest.raises(SystemExit) as exc:  # argparse's choices: its own one-line usage error, exit 2
        cli_main(["identify", "--airspeed", "18", "--order", "1", "--aerodynamics", "theodorsen"])
    assert exc.value.code == 2 and "--aerodynamics" in capsys.readouterr().err


@pytest.mark.parametrize("key, value, needle", [
    ("eps1", "-0.0455", "plant.wagner.eps1: must be > 0 (the lag's pole"),
    ("eps2", "0", "plant.wagner.eps2: must be > 0"),
    ("psi1", "0.9", "plant.wagner.psi2: psi1 + psi2"),
])
def test_a_wagner_set_that_is_not_stable_is_one_line_naming_the_key(cli_error, key, value, needle):
    cli_error("run", REGULATOR, "--set", f"plant.wagner.{key}={value}", contains=(needle,))


def test_quasi_steady_kernels_on_the_unsteady_plant_warn_in_one_line(capsys):
    assert cli_main(["run", REGULATOR, "--set", "active=mpc", "--set", "duration=0.05", "--json"]) == 0
    warnings = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert len(warnings) == 1 and warnings[0].startswith(
        "aeroelastic run: warning: controllers.mpc: kernels identified on the quasi_steady plant are used on "
        "plant.aerodynamics wagner (model mismatch"), warnings
