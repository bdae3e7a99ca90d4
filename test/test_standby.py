"""Hot standby: every controller answers every state and follows the applied flap, so switches are bumpless.

In-process, on the demo scenario (12.5 m/s, 1 deg reference from 5 deg).
The ROS end-to-end test checks the same through the real mux.
"""


import numpy as np
import pytest

from aeroelastic_control.runner import run_in_process
from aeroelastic_control.scenario import load_scenario, package_root

DEMO = f"{package_root()}/config/scenarios/demo_switch.yaml"


def _jump(overrides):
    result = run_in_process(load_scenario(DEMO, overrides))
    k = result.scenario.step_of(result.scenario.switches[0].t)
    flap = np.degrees(result.flap)
    return abs(flap[k] - flap[k - 1]), np.abs(np.diff(flap[max(k - 100, 0):k])).max(), result


def test_mpc_to_lqr_switch_is_bumpless():
    # The LQI integrator in standby is conditioned on the applied flap: at the switch the
    # LQR's command is the flap in force (to the step-to-step change of a settled loop).
    jump, before, result = _jump([])
    assert jump <= max(before, 1e-3) + 1e-6
    assert [s.controller for s in result.segments] == ["volterra_mpc", "lqr"]
    assert result.segments[1].pitch_rmse_deg < 0.01


@pytest.mark.parametrize("t_switch", [1.0, 5.0])
def test_lqr_to_mpc_switch_is_bumpless(t_switch):
    # The standby MPC re-plans from the measured state and conditions its integral's
    # reference shift on the applied flap: at the switch it commands the flap in force.
    # (Without the conditioning the jump was 10 deg; with the shift merely reset, 1.4 deg.)
    jump, before, result = _jump(["active=lqr", "switches.0.controller=volterra_mpc", f"switches.0.t={t_switch}"])
    assert jump <= max(before, 1e-3) + 1e-6
    pitch = np.degrees(result.states[-200:, 1])
    assert np.ptp(pitch) < 0.02 and abs(pitch.mean() - 1.0) < 0.01


def test_conditioning_gives_way_to_bounds():
    # Deep in the transient the MPC's own answer is at the flap limit: no shift makes it the
    # applied flap, the shift restarts from 0, and the loop still settles after the switch.
    _, _, result = _jump(["active=lqr", "switches.0.controller=volterra_mpc", "switches.0.t=0.3"])
    pitch = np.degrees(result.states[-200:, 1])
    assert np.ptp(pitch) < 0.02 and abs(pitch.mean() - 1.0) < 0.01
    assert np.all(np.abs(np.degrees(result.flap)) <= 15.0 + 1e-9)


def test_standby_controllers_answer_every_step():
    result = run_in_process(load_scenario(DEMO))
    for name, times in result.solve_times.items():
        assert np.all(np.isfinite(times)), name
        assert len(result.statuses[name]) == result.steps
