"""Offline analysis: a bag of a run reproduces the run's metrics; the bag conventions; the CLI."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from aeroelastic_control.ros import messages as ifc
from aeroelastic_control.analysis.bag_analysis import analyze_bag, compare_metrics, plot_run
from aeroelastic_control.bag.writer import BagWriter
from aeroelastic_control.cli.main import main
from aeroelastic_control.core import contract
from aeroelastic_control.core.errors import DataError
from aeroelastic_control.ros.run_to_bag import write_run_to_bag
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.result import RunResult, segments_of
from aeroelastic_control.simulation.scenario import Scenario
from aeroelastic_sim.metrics import control_effort_deg, pitch_rmse_deg

T0 = 1_765_000_000_000_000_000
DT = 10_000_000


def _switching_scenario(**extra: object) -> Scenario:
    """12.5 m/s, two flap schedules switched twice, a reference step between the switches."""
    doc = {
        "plant": {"airspeed": 12.5, "dt": 0.01},
        "initial_state": {"pitch_deg": 5.0},
        "duration": 3.0,
        "reference": [{"t": 0.0, "pitch_deg": 0.0}, {"t": 1.25, "pitch_deg": 1.0}],
        "controllers": {"a": {"type": "open_loop", "flap": [{"t": 0.0, "flap_deg": 2.0}]},
                        "b": {"type": "open_loop",
                              "flap": [{"t": 0.0, "flap_deg": -3.0}, {"t": 2.0, "flap_deg": 1.0}]}},
        "active": "a",
        "switches": [{"t": 1.0, "controller": "b"}, {"t": 2.5, "controller": "a"}],
    }
    doc.update(extra)
    return Scenario.from_dict(doc)


@pytest.fixture(scope="module")
def run() -> RunResult:
    return run_in_process(_switching_scenario())


def _assert_reproduces(result: RunResult, path: Path, *, solve_times: bool = True) -> None:
    expected = result.to_json()
    got = analyze_bag(path)
    assert got.problems == []
    assert compare_metrics(expected, got.to_json(), tol=1e-9) == []
    # not just the metrics: the whole trajectory comes back bit for bit
    assert np.array_equal(got.states, result.states)
    assert np.array_equal(got.flap, result.flap)
    assert np.array_equal(got.command, result.command)
    assert np.array_equal(got.reference, result.reference)
    assert got.active == result.active
    assert np.allclose(got.t, result.t, rtol=0, atol=1e-12)
    assert got.rejected_inputs == result.rejected_inputs
    assert got.fallbacks == 0
    if solve_times:
        assert got.to_json()["solve_time_ms"] == pytest.approx(expected["solve_time_ms"], rel=1e-9)
        assert got.to_json()["not_ok_steps"] == expected["not_ok_steps"]
    else:
        assert got.to_json()["solve_time_ms"] is None


def test_analyze_reproduces_in_process_metrics(run: RunResult, tmp_path: Path) -> None:
    """write_run_to_bag + analyze == RunResult.to_json() to 1e-9: overall, per segment, solve times."""
    assert [s.controller for s in run.segments] == ["a", "b", "a"]
    write_run_to_bag(run, tmp_path / "run", start_ns=T0)
    _assert_reproduces(run, tmp_path / "run")


def test_log_time_placement_without_diagnostics(run: RunResult, tmp_path: Path) -> None:
    """Without the exact /diagnostics records, pitch_ref and active_controller placed by log time agree too."""
    write_run_to_bag(run, tmp_path / "run", start_ns=T0, diagnostics=False)
    _assert_reproduces(run, tmp_path / "run", solve_times=False)


def test_analyze_reproduces_an_lqr_run(tmp_path: Path) -> None:
    lqr = {"type": "lqr"}
    scenario = _switching_scenario(controllers={"lqr": lqr, "hold": {"type": "open_loop",
                                                                      "flap": [{"t": 0.0, "flap_deg": 0.0}]}},
                                   active="lqr", switches=[{"t": 1.5, "controller": "hold"}], duration=2.0)
    result = run_in_process(scenario)
    write_run_to_bag(result, tmp_path / "lqr", start_ns=T0)
    _assert_reproduces(result, tmp_path / "lqr")


def _state(k: int, pitch: float) -> object:
    return ifc.state_to_msg([0.0, pitch, 0.0, 0.0], k * DT)


def test_fallbacks_rejections_and_switch_alignment(tmp_path: Path) -> None:
    """The String/diagnostics conventions: fallback text, cumulative counters, first state at or after a change."""
    n = 10
    with BagWriter(tmp_path / "fb") as bag:
        bag.write(contract.ACTIVE_CONTROLLER_TOPIC, ifc.active_controller_msg("volterra_mpc"), log_time_ns=T0)
        bag.write(contract.PITCH_REF_TOPIC, ifc.pitch_ref_msg(0.01), log_time_ns=T0)
        for k in range(n + 1):
            base = T0 + 100 + k * DT
            bag.write(contract.STATE_TOPIC, _state(k, 0.001 * k), log_time_ns=base)
            if k == n:
                break
            if k == 4:  # the fallback is received after state 4: it applies from state 5
                bag.write(contract.ACTIVE_CONTROLLER_TOPIC,
                          ifc.active_controller_msg("lqr (fallback from volterra_mpc: timeout)"), log_time_ns=base + 1)
            if k == 6:  # a reference change received exactly with state 7 applies to state 7
                bag.write(contract.PITCH_REF_TOPIC, ifc.pitch_ref_msg(0.02), log_time_ns=base + DT)
            bag.write(contract.FLAP_APPLIED_TOPIC, ifc.flap_to_msg(0.01 * k, k * DT), log_time_ns=base + 5)
        sim = ifc.diagnostic_status("sim_node: simulator", "running", {"rejected_inputs": 1})
        sim2 = ifc.diagnostic_status("sim_node: simulator", "finished", {"phase": "finished", "rejected_inputs": 3})
        ctrl = ifc.diagnostic_status("controllers/lqr", "ok", {"rejected_inputs": 2, "stamp_ns": 0})
        mux = ifc.diagnostic_status("flap_mux", "lqr", {"fallbacks": 1})
        for i, s in enumerate((sim, ctrl, sim2, mux)):
            bag.write(contract.DIAGNOSTICS_TOPIC, ifc.diagnostic_array([s], 0), log_time_ns=T0 + 10 * n * DT + i)
    r = analyze_bag(tmp_path / "fb")
    assert r.problems == []
    assert r.steps == n and r.status == "completed"
    assert r.active == ["volterra_mpc"] * 5 + ["lqr"] * 5
    assert [(s.controller, s.t_start, s.t_end) for s in r.segments] == [("volterra_mpc", 0.0, 0.05),
                                                                      ("lqr", 0.05, 0.1)]
    assert list(r.reference) == [0.01] * 7 + [0.02] * 4
    assert r.fallbacks == 1
    assert [e.to_json() for e in r.fallback_events] == [{"t": 0.05, "from": "volterra_mpc", "to": "lqr",
                                                         "reason": "timeout"}]
    assert r.rejected_inputs == 3 + 2  # largest cumulative count per node, summed over nodes
    pitch = np.array([0.001 * k for k in range(n + 1)])
    assert r.pitch_rmse_deg == pitch_rmse_deg(pitch, r.reference)
    assert r.control_effort_deg == control_effort_deg([0.01 * k for k in range(n)])


def test_mux_records_take_precedence_over_log_time(tmp_path: Path) -> None:
    """A mux status with active_since_ns places a switch exactly, whatever the String's log time says."""
    with BagWriter(tmp_path / "m") as bag:
        bag.write(contract.ACTIVE_CONTROLLER_TOPIC, ifc.active_controller_msg("a"), log_time_ns=T0)
        for k in range(7):
            bag.write(contract.STATE_TOPIC, _state(k, 0.0), log_time_ns=T0 + 10 + k * DT)
            if k < 6:
                bag.write(contract.FLAP_APPLIED_TOPIC, ifc.flap_to_msg(0.0, k * DT), log_time_ns=T0 + 20 + k * DT)
        # raced: the String arrives after state 3 was recorded, but the mux switched at state 3
        bag.write(contract.ACTIVE_CONTROLLER_TOPIC, ifc.active_controller_msg("b"), log_time_ns=T0 + 15 + 3 * DT)
        for since, name in ((0, "a"), (3 * DT, "b")):
            s = ifc.diagnostic_status("flap_mux", name, {"active_controller": name, "active_since_ns": since})
            bag.write(contract.DIAGNOSTICS_TOPIC, ifc.diagnostic_array([s], since), log_time_ns=T0 + 30 + since)
    r = analyze_bag(tmp_path / "m")
    assert r.active == ["a"] * 3 + ["b"] * 3
    assert "no pitch reference recorded for 7 of 7" in r.problems[0]  # and 0 rad is used


def test_truncated_bag_is_analysed_up_to_the_damage(run: RunResult, tmp_path: Path) -> None:
    write_run_to_bag(run, tmp_path / "run", start_ns=T0, chunk_size=4096)
    data = (tmp_path / "run" / "run_0.mcap").read_bytes()
    (tmp_path / "cut").mkdir()
    (tmp_path / "cut" / "cut_0.mcap").write_bytes(data[: len(data) * 2 // 3])
    r = analyze_bag(tmp_path / "cut")
    assert 0 < r.steps < run.steps
    assert any("truncated at byte" in p for p in r.problems)
    n = r.steps
    # metrics of the prefix, by the same definitions as the runner
    assert r.pitch_rmse_deg == pitch_rmse_deg(run.states[: n + 1, 1], run.reference[: n + 1])
    assert r.control_effort_deg == control_effort_deg(run.flap[:n])
    expected = segments_of(run.t[: n + 1], run.states[: n + 1, 1], run.reference[: n + 1], run.flap[:n],
                           run.active[:n])
    assert compare_metrics({"segments": [s.to_json() for s in expected]},
                           {"segments": [s.to_json() for s in r.segments]}, keys=()) == []


def test_no_state_is_a_data_error(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "e") as bag:
        bag.write(contract.PITCH_REF_TOPIC, ifc.pitch_ref_msg(0.0), log_time_ns=T0)
    with pytest.raises(DataError, match="holds no readable /aeroelastic/state message"):
        analyze_bag(tmp_path / "e")


# --------------------------------------------------------------------------- CLI

def test_cli_analyze_json_and_plot(run: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    write_run_to_bag(run, tmp_path / "run", start_ns=T0)
    png = tmp_path / "plot.png"
    assert main(["analyze", str(tmp_path / "run"), "--json", "--plot", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert compare_metrics(run.to_json(), out) == []
    assert {"pitch_rmse_deg", "control_effort_deg", "segments", "fallbacks", "rejected_inputs",
            "solve_time_ms"} <= set(out)
    assert set(out["solve_time_ms"]) == {"median", "p99", "max"}
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the table form names every segment
    assert main(["analyze", str(tmp_path / "run")]) == 0
    text = capsys.readouterr().out
    assert "pitch RMSE" in text and "fallbacks       0" in text and text.count("\na ") == 2


def test_cli_missing_or_bad_bag_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["analyze", str(tmp_path / "nope")]) == 2
    assert f"aeroelastic analyze: error: bag not found: '{tmp_path / 'nope'}'" in capsys.readouterr().err
    (tmp_path / "x.mcap").write_text("hello")
    assert main(["analyze", str(tmp_path / "x.mcap")]) == 2
    assert "not an MCAP file" in capsys.readouterr().err


def test_cli_damaged_bag_warns_and_analyses(run: RunResult, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    write_run_to_bag(run, tmp_path / "run", start_ns=T0, chunk_size=4096)
    data = (tmp_path / "run" / "run_0.mcap").read_bytes()
    (tmp_path / "run" / "run_0.mcap").write_bytes(data[: len(data) // 2])
    # the simulator's final status is in the lost half: the run's end is unknown, status failed (exit 1)
    assert main(["analyze", str(tmp_path / "run"), "--json"]) == 1
    captured = capsys.readouterr()
    assert "aeroelastic analyze: warning:" in captured.err and "truncated at byte" in captured.err
    out = json.loads(captured.out)
    assert 0 < out["steps"] < run.steps and out["status"] == "failed"
    assert out["bag_problems"] and math.isfinite(out["pitch_rmse_deg"])


def test_plot_of_an_in_process_result(run: RunResult, tmp_path: Path) -> None:
    plot_run(run, tmp_path / "r.png")
    assert (tmp_path / "r.png").stat().st_size > 10_000


def test_latched_values_received_late_hold_before_them(tmp_path: Path) -> None:
    """A recorder that matched the latched publishers late still gets the right reference and controller."""
    with BagWriter(tmp_path / "late") as bag:
        for k in range(5):
            bag.write(contract.STATE_TOPIC, _state(k, 0.0), log_time_ns=T0 + k * DT)
            if k == 2:
                bag.write(contract.ACTIVE_CONTROLLER_TOPIC, ifc.active_controller_msg("lqr"), log_time_ns=T0 + k * DT + 1)
                bag.write(contract.PITCH_REF_TOPIC, ifc.pitch_ref_msg(0.5), log_time_ns=T0 + k * DT + 1)
            if k < 4:
                bag.write(contract.FLAP_APPLIED_TOPIC, ifc.flap_to_msg(0.0, k * DT), log_time_ns=T0 + k * DT + 2)
    r = analyze_bag(tmp_path / "late")
    assert r.active == ["lqr"] * 4
    assert list(r.reference) == [0.5] * 5
    assert len(r.problems) == 2
    assert "the first /aeroelastic/pitch_ref was received after 3 state samples" in r.problems[0]
    assert "the first /aeroelastic/active_controller was received after 3 steps" in r.problems[1]


def test_the_active_controllers_record_of_the_reference_wins_over_a_lagging_standbys():
    """A hot standby lagging behind the loop answers state k after the new reference (taking effect at k + 2)
    arrived, and records state k with it; the active controller records k with the reference in force. The bag's
    reference of k is the active one's (the every-peer ROS run's bag read 0.80-0.82 deg against 0.7951 in process
    when the standbys' records won)."""
    from aeroelastic_control.analysis import step_labels as labels
    from aeroelastic_control.analysis.rebuild import Grid, RunStates
    from aeroelastic_control.core import contract

    dt_ns, n = 10_000_000, 4
    grid = Grid(stamp0=0, dt_ns=dt_ns, states={})
    run = RunStates(run_id="r", epoch=0, by_stamp={})

    def record(controller: str, k: int, ref: float) -> labels.Diag:
        return labels.Diag(0, k * dt_ns, f"{controller}_controller", "", {
            contract.KEY_STAMP: str(k * dt_ns), contract.KEY_REFERENCE: repr(ref), contract.KEY_CONTROLLER: controller})

    # File order: the active controller's records first, the standby's (late) after them.
    diags = [record("mpc", k, 0.0 if k < 3 else 0.1) for k in range(n + 1)] + [record("lqr", 1, 0.1)]
    logs = np.arange(n + 1, dtype=np.int64) * dt_ns
    active = ["mpc"] * n
    problems: list[str] = []
    ref = labels.reference([], diags, grid, n, logs, run, problems, active)
    assert list(ref) == [0.0, 0.0, 0.0, 0.1, 0.1] and not problems
    # Without the active controller known, the last record read wins (the standby's: the defect's reading).
    assert list(labels.reference([], diags, grid, n, logs, run, [], None))[1] == 0.1
