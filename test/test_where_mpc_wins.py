""""Where MPC wins" (docs/where_mpc_wins.md): the targets on actuator limits, against the computed physical limit.

At the flutter speed (12.5 m/s, 5 deg initial pitch, reference 0, 10 s) with the flap limited to 3 deg or its rate
to 100 deg/s, the Volterra MPC must come within 2 % of the physical limit (the issue's acceptance: 1.02 x), and
the limit itself must be the independently computed 0.622 and 0.561 within 0.5 % (their three printed digits,
+-0.1 %, and a local optimum a little off). The limit comes from ``aeroelastic limit`` (whole-run optimal
control of the exact plant), not from a quoted number, so a controller "beating" it would expose a bug in either.
"""

from __future__ import annotations

import os

import pytest

from aeroelastic_control.report.where_mpc_wins import case_files, run_wins, wins_markdown

ACCEPTANCE = {"wins_flap3": 0.622, "wins_rate100": 0.561}


@pytest.fixture(scope="module")
def wins():
    files = [os.path.join("config", "scenarios", f"{name}.yaml") for name in ACCEPTANCE]
    return run_wins(jobs=1, files=files)


@pytest.mark.parametrize("case", sorted(ACCEPTANCE))
def test_the_mpc_is_within_2_percent_of_the_physical_limit(wins, case):
    limit = wins.limits[case].pitch_rmse_deg
    assert limit is not None and abs(limit - ACCEPTANCE[case]) <= 0.005 * ACCEPTANCE[case]
    mpc = wins.run(case, "volterra_mpc")
    assert mpc.status == "completed"
    assert limit <= mpc.pitch_rmse_deg <= 1.02 * limit
    # No controller beats the limit (it is the best any admissible flap sequence can do).
    assert all(r.pitch_rmse_deg >= limit for r in wins.runs if r.case == case and r.status == "completed")


def test_the_lqr_is_worse_on_both_and_diverges_under_the_rate_limit(wins):
    # The table: the demo's LQI is 18 % off at 3 deg and diverges at 100 deg/s (pitch beyond the stop);
    # the anti-windup LQI (the servo in its design) does not diverge, and stays above the limit.
    assert wins.run("wins_flap3", "lqr").pitch_rmse_deg > 1.1 * wins.limits["wins_flap3"].pitch_rmse_deg
    assert wins.run("wins_rate100", "lqr").status.startswith("diverged at ")
    aw = wins.run("wins_rate100", "lqr_aw")
    assert aw.status == "completed" and aw.pitch_rmse_deg > wins.limits["wins_rate100"].pitch_rmse_deg


def test_the_section_prints_every_run_with_its_ratio_to_the_limit(wins):
    lines = wins_markdown(wins)
    rows = [line for line in lines if line.startswith("| ") and not line.startswith("| case")]
    assert len(rows) == len(wins.runs) == 6  # 2 cases x (volterra_mpc, lqr, lqr_aw)
    mpc_row = next(line for line in rows if "`wins_rate100`" in line)
    cells = [c.strip() for c in mpc_row.strip("|").split("|")]
    run = wins.run("wins_rate100", "volterra_mpc")
    assert cells[1] == "volterra_mpc" and cells[2] == f"{run.pitch_rmse_deg:.3f}"
    assert cells[5] == f"{run.pitch_rmse_deg / wins.limits['wins_rate100'].pitch_rmse_deg:.3f}"
    # Peak |pitch| of a regulator run from 5 deg is at least the initial 5 deg.
    assert run.peak_pitch_deg >= 5.0


def test_the_study_finds_the_actuator_limit_cases():
    names = {os.path.splitext(os.path.basename(p))[0] for p in case_files()}
    assert {"wins_flap3", "wins_flap2", "wins_rate100", "wins_rate50", "wins_rate25"} <= names
