"""Realtime counters in process: the loop's latency from a bag's stamps and receive times, the simulator's own
latency histogram and deadline misses (docs/realtime.md).

The bag is synthetic (written with :class:`BagWriter`, receive times chosen here), so every expected figure is
an independent calculation: numpy's ``inverted_cdf`` percentiles (the nearest-rank definition) of the delays
this test put in.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from aeroelastic_control.ros import messages as ifc
from aeroelastic_control.analysis.bag_analysis import analyze_bag
from aeroelastic_control.bag.writer import BagWriter
from aeroelastic_control.cli.main import main
from aeroelastic_control.core import contract
from aeroelastic_control.core.latency import BIN_MS, LatencyHistogram, display_counts, latency_stats, nearest_rank
from aeroelastic_control.core.report_batch import BATCH_KEYS, MAX_BATCH, ReportBatch, expand
from aeroelastic_control.core.timebase import StepClock
from aeroelastic_sim.simulator import Simulator
from aeroelastic_sim.model import AeroelasticPlant, PlantParameters
from aeroelastic_sim.stepper import PeerCounts, Stepper, StepperSettings

T0 = 1_765_000_000_000_000_000
DT = 10_000_000
N = 400
RUN = "r1"
US = 1_000


def exact(delays_ms: np.ndarray) -> dict[str, float]:
    """Nearest-rank percentiles computed by numpy, not by the code under test."""
    return {"p50": float(np.percentile(delays_ms, 50, method="inverted_cdf")),
            "p99": float(np.percentile(delays_ms, 99, method="inverted_cdf")), "max": float(delays_ms.max())}


@pytest.fixture(scope="module")
def realtime_bag(tmp_path_factory) -> tuple[Path, dict[str, np.ndarray]]:
    """A 4 s realtime run of two controllers in hot standby: random hop delays (integer µs, so the ns receive
    times hold them exactly), the flap applied at the next tick, 7 deadline misses in the final status."""
    return write_realtime_bag(tmp_path_factory.mktemp("rt") / "bag")


def write_realtime_bag(path: Path, final_values: dict | None = None) -> tuple[Path, dict[str, np.ndarray]]:
    """The bag of :func:`realtime_bag` at ``path``; ``final_values``: more keys of the simulator's final status."""
    rng = np.random.default_rng(15)
    to_mpc = rng.integers(300, 2500, N + 1) * US  # state -> candidate: receipt, the solve, publication
    to_lqr = rng.integers(150, 900, N + 1) * US
    to_mux = rng.integers(80, 600, N + 1) * US  # the active candidate -> the forwarded command
    to_mux[37] = 9_000 * US  # one slow step: the max and no percentile below p99
    sim, mux = contract.sim_frame_id(RUN, 0), contract.mux_frame_id(RUN)
    reference = np.radians(0.5 * (np.arange(N + 1) // 50))  # a reference step every 0.5 s, only in the reports
    solve_ms = rng.uniform(0.2, 0.6, N + 1)
    batch = ReportBatch()
    with BagWriter(path) as bag:
        bag.write(contract.PITCH_REF_TOPIC, ifc.pitch_ref_msg(0.0), log_time_ns=T0 - 5 * US)
        start = ifc.diagnostic_status(contract.MUX_STATUS, "mpc", {
            contract.KEY_ACTIVE_CONTROLLER: "mpc", contract.KEY_ACTIVE_SINCE: 0,
            contract.KEY_EVENT: contract.EVENT_START})
        bag.write(contract.DIAGNOSTICS_TOPIC, ifc.diagnostic_array([start], 0), log_time_ns=T0 - 4 * US)
        for k in range(N + 1):
            stamp, tick = k * DT, T0 + k * DT + int(rng.integers(0, 200)) * US
            bag.write(contract.STATE_TOPIC, ifc.state_to_msg((0.0, 0.0, 0.0, 0.0), stamp, sim), log_time_ns=tick)
            bag.write(contract.controller_cmd_topic("lqr"), ifc.flap_to_msg(0.0, stamp, sim),
                      log_time_ns=tick + to_lqr[k])
            bag.write(contract.controller_cmd_topic("mpc"), ifc.flap_to_msg(0.0, stamp, sim),
                      log_time_ns=tick + to_mpc[k])
            bag.write(contract.FLAP_CMD_TOPIC, ifc.flap_to_msg(0.0, stamp, mux),
                      log_time_ns=tick + to_mpc[k] + to_mux[k])
            # The MPC's reports at 10 Hz, as the controller node batches them (and at once for the final state).
            values = {contract.KEY_STAMP: stamp, contract.KEY_SOLVE_TIME: float(solve_ms[k]),
                      contract.KEY_STATUS: "solved", contract.KEY_REFERENCE: float(reference[k])}
            batch.add(values)
            if k % 10 == 9 or k == N:
                status = ifc.diagnostic_status(contract.controller_status_name("mpc"), "solved",
                                               {**values, **batch.take()})
                bag.write(contract.DIAGNOSTICS_TOPIC, ifc.diagnostic_array([status], stamp),
                          log_time_ns=tick + to_mpc[k] + 1)
            if k < N:  # applied at the next tick, with that tick's state
                bag.write(contract.FLAP_APPLIED_TOPIC, ifc.flap_to_msg(0.0, stamp, sim), log_time_ns=T0 + (k + 1) * DT)
        final = ifc.diagnostic_status(contract.sim_status_name(), "finished", {
            contract.KEY_PHASE: contract.PHASE_FINISHED, contract.KEY_TIMING: "realtime", contract.KEY_STEPS: N,
            contract.KEY_MISSES: 0, contract.KEY_DEADLINE_MISSES: 7, contract.KEY_RUN_ID: RUN, **(final_values or {})})
        bag.write(contract.DIAGNOSTICS_TOPIC, ifc.diagnostic_array([final], N * DT), log_time_ns=T0 + N * DT + DT)
    ms = lambda a: a[:N] / 1e6  # noqa: E731  (steps 0..N-1: those whose flap was applied)
    return path, {"latency": ms(to_mpc + to_mux), "state_to_mpc": ms(to_mpc), "state_to_lqr": ms(to_lqr),
                  "candidate_to_mux": ms(to_mux), "reference": reference, "solve_ms": solve_ms[:N]}


def test_nearest_rank_is_a_measured_value():
    # 1..100 ms: the median is the 50th smallest, p99 the 99th (by hand from the definition).
    values = [float(v) for v in range(1, 101)]
    assert nearest_rank(values, 50) == 50.0 and nearest_rank(values, 99) == 99.0 and nearest_rank(values, 100) == 100.0
    assert nearest_rank([4.0], 99) == 4.0 and math.isnan(nearest_rank([], 50))
    stats = latency_stats([3.0, float("nan"), 1.0, 2.0])
    assert (stats.p50, stats.p99, stats.max, stats.count) == (2.0, 3.0, 3.0, 3)


def test_latency_from_the_bag_equals_the_delays_put_in(realtime_bag):
    path, delays = realtime_bag
    run = analyze_bag(path)
    assert run.steps == N and run.problems == []
    out = run.to_json()
    # Receive times are integer ns and the delays integer µs: the percentiles agree to rounding only.
    assert out["latency_ms"] == pytest.approx(exact(delays["latency"]), abs=1e-9)
    assert out["latency_ms"]["max"] == pytest.approx(9.0 + delays["state_to_mpc"][37], abs=1e-9)
    for hop in ("state_to_mpc", "state_to_lqr", "candidate_to_mux"):
        assert out["hops_ms"][hop] == pytest.approx(exact(delays[hop]), abs=1e-9), hop
    # In realtime the flap is applied at the next tick: command -> applied is the margin left in the period.
    margin = out["hops_ms"]["command_to_applied"]
    assert 0 < margin["p50"] < 10.0 and margin["max"] < 10.0
    assert out["deadline_misses"] == 7 and isinstance(out["deadline_misses"], int)


def test_analyze_json_carries_the_counters(realtime_bag, capsys):
    path, delays = realtime_bag
    assert main(["analyze", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["deadline_misses"] == 7
    assert set(out["latency_ms"]) == {"p50", "p99", "max"}
    assert out["latency_ms"]["p99"] == pytest.approx(exact(delays["latency"])["p99"], abs=1e-9)
    assert out["latency_source"] == "bag_receive_times"  # the final status has no latency of the simulator


def test_latency_is_the_simulators_own_where_the_bag_has_it(tmp_path, capsys):
    """The same bag with the simulator's figures in its final status (a composed run: the recorder's view is
    the container's publications after the loop's answer): latency_ms is the simulator's, named by
    latency_source; the hops stay the recorder's. Without timed answers (0 samples, NaN) the recorder's."""
    sim = {contract.KEY_LATENCY_P50: 1.26, contract.KEY_LATENCY_P99: 2.05, contract.KEY_LATENCY_MAX: 4.5,
           contract.KEY_LATENCY_SAMPLES: N, contract.KEY_LATENCY_HISTOGRAM: "<0.5:0 0.5-1:9 1-2:386 2-3:4 3-5:1"}
    path, delays = write_realtime_bag(tmp_path / "sim", sim)
    assert main(["analyze", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["latency_ms"] == {"p50": 1.26, "p99": 2.05, "max": 4.5}
    assert out["latency_source"] == "simulator_diagnostics"
    assert out["hops_ms"]["state_to_mpc"] == pytest.approx(exact(delays["state_to_mpc"]), abs=1e-9)
    assert analyze_bag(path).latency.stats().p99 == pytest.approx(exact(delays["latency"])["p99"], abs=1e-9)
    untimed = {contract.KEY_LATENCY_P50: math.nan, contract.KEY_LATENCY_P99: math.nan,
               contract.KEY_LATENCY_MAX: math.nan, contract.KEY_LATENCY_SAMPLES: 0}
    out = analyze_bag(write_realtime_bag(tmp_path / "untimed", untimed)[0]).to_json()
    assert out["latency_source"] == "bag_receive_times"
    assert out["latency_ms"] == pytest.approx(exact(delays["latency"]), abs=1e-9)


def test_histogram_percentiles_within_one_bin_of_the_exact_ones():
    rng = np.random.default_rng(3)
    values = np.concatenate([rng.gamma(2.0, 0.6, 5000), [37.5, 80.0]])  # ms; one beyond the fine bins
    hist = LatencyHistogram()
    for v in values:
        hist.add(float(v))
    stats, want = hist.stats(), exact(values)
    # The fine bins are BIN_MS wide and report their upper edge: never below the exact value, at most a bin above.
    for key in ("p50", "p99"):
        assert want[key] <= getattr(stats, key) <= want[key] + BIN_MS + 1e-12, key
    assert stats.max == 80.0 and stats.count == len(values)
    assert hist.coarse == display_counts(values) and sum(hist.coarse) == len(values)


def stepper(timing: str) -> Stepper:
    sim = Simulator(AeroelasticPlant(12.5, PlantParameters()), dt=0.01, initial_state=(0.0, 0.01, 0.0, 0.0))
    return Stepper(StepperSettings(clock=StepClock(DT), run_id=RUN, timing=timing, n_steps=50), sim, now=0.0)


def test_simulator_times_each_state_to_its_answer_and_counts_missed_ticks():
    s = stepper("realtime")
    s.on_peers(PeerCounts(), 0.0)  # state 0 published at t = 0
    delays_ms = []
    for k in range(20):
        tick = k * 0.01
        stamp = s.current_ns
        if k % 5 != 4:
            delay = 0.00045 + 0.0001 * k  # 0.45 ms to 2.25 ms, off the bin edges
            s.on_command(contract.mux_frame_id(RUN), stamp, 0.0, "", tick + delay)
            s.on_command(contract.mux_frame_id(RUN), stamp, 0.0, "", tick + 0.009)  # a repeat: not timed
            delays_ms.append(delay * 1e3)
        s.on_tick(tick + 0.01)
        if k % 5 == 4:  # every fifth answer comes 12.5 ms late: a deadline miss, and timed all the same
            s.on_command(contract.mux_frame_id(RUN), stamp, 0.0, "", tick + 0.0125)
            delays_ms.append(12.5)
    values = s.status().values
    assert values["deadline_misses"] == 4 and values["latency_samples"] == 20
    want = exact(np.array(delays_ms))
    # To one fine bin above (1e-9: the tick times here and there differ in the last bits).
    assert want["p50"] - 1e-9 <= values["latency_p50_ms"] <= want["p50"] + BIN_MS + 1e-9
    assert want["p99"] - 1e-9 <= values["latency_p99_ms"] <= want["p99"] + BIN_MS + 1e-9
    assert values["latency_max_ms"] == pytest.approx(want["max"], abs=1e-9)
    assert values["latency_histogram_ms"] == "<0.5:1 0.5-1:4 1-2:8 2-3:3 3-5:0 5-10:0 10-20:4 >=20:0"  # by hand


def test_lockstep_times_the_answer_and_never_misses_a_deadline():
    s = stepper("lockstep")
    s.on_peers(PeerCounts(), 0.0)
    for k in range(10):  # each answer 2 ms after its state; the next state is published on its arrival
        s.on_command(contract.mux_frame_id(RUN), s.current_ns, 0.0, "", 0.002 * (k + 1))
    values = s.status().values
    assert values["deadline_misses"] == 0 and values["latency_samples"] == 10
    assert values["latency_max_ms"] == pytest.approx(2.0, abs=1e-9)


# --------------------------------------------------------------------------- diagnostics at 10 Hz
def test_batched_reports_give_the_analysis_every_answer_exactly(realtime_bag):
    path, written = realtime_bag
    run = analyze_bag(path)
    # One status per 10 answers, yet the exact per-answer records: the reference (found nowhere else in the
    # bag but in the reports) bit for bit, the solve times to the rounding of their ms -> s conversion.
    assert np.array_equal(run.reference, written["reference"])
    np.testing.assert_allclose(run.solve_times["mpc"] * 1e3, written["solve_ms"], rtol=1e-15, atol=0)
    assert run.statuses["mpc"] == ["solved"] * N


def test_a_batch_expands_to_its_answers_in_order():
    batch = ReportBatch()
    records = [{contract.KEY_STAMP: 10 * k, contract.KEY_SOLVE_TIME: 0.1 + k / 3,
                contract.KEY_STATUS: "solved inaccurate", contract.KEY_REFERENCE: -k / 7} for k in range(MAX_BATCH)]
    full = [batch.add(r) for r in records]
    assert full == [False] * (MAX_BATCH - 1) + [True]  # a full batch is published whatever the rate
    values = {contract.KEY_STEPS: "50", **{k: str(v) for k, v in records[-1].items()},
              **batch.take()}
    answers = expand(values)
    assert len(answers) == MAX_BATCH and len(batch) == 0
    for got, want in zip(answers, records):
        # repr of a float reads back as the same float: exact, whatever the digits
        assert int(got[contract.KEY_STAMP]) == want[contract.KEY_STAMP]
        assert float(got[contract.KEY_SOLVE_TIME]) == want[contract.KEY_SOLVE_TIME]
        assert float(got[contract.KEY_REFERENCE]) == want[contract.KEY_REFERENCE]
        assert got[contract.KEY_STATUS] == "solved inaccurate" and got[contract.KEY_STEPS] == "50"
        assert not set(BATCH_KEYS.values()) & set(got)
    unbatched = {contract.KEY_STAMP: "5", contract.KEY_STATUS: "ok"}
    assert expand(unbatched) == [unbatched]


def test_the_run_options_of_the_realtime_loop_need_ros(capsys):
    demo = str(Path(__file__).resolve().parent.parent / "config" / "scenarios" / "demo_switch.yaml")
    for extra, message in ((["--compose"], "--compose needs --ros"), (["--rt-priority", "20"], "--rt-priority needs"),
                           (["--ros", "--rt-priority", "100"], "--rt-priority: must be a SCHED_FIFO priority"),
                           (["--standby-nice", "5"], "--standby-nice: needs --ros"),
                           (["--ros", "--standby-nice", "20"], "--standby-nice: needs --ros and a niceness in 1..19")):
        assert main(["run", demo, *extra]) == 2, extra
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1, err


def test_stack_container_refuses_bad_input_in_one_line(tmp_path, capsys):
    # A plan that is no list, a module that is no node of the stack, and --ros-args rcl refuses (a list mixing
    # an integer and a double): each one line naming it, exit code 2, no traceback, as every node's main().
    from aeroelastic_control.ros import dds_profile
    from aeroelastic_control.ros import stack_container

    bad_plan, plan = tmp_path / "bad.json", tmp_path / "plan.json"
    bad_plan.write_text('{"name": "x"}')
    plan.write_text('[{"name": "x", "module": "os.path", "args": []}]')
    cases = ((["--plan", str(bad_plan)], "must hold a list of nodes"),
             (["--plan", str(plan)], "is not a node of the stack"),
             (["--plan", str(plan), "--ros-args", "-p", "initial_state:=[0, 0.1]"], "stack_container: error:"))
    for args, message in cases:
        assert stack_container.main(args) == 2, args
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1, (args, err)
        assert err.startswith("stack_container: error:") and "Traceback" not in err, err
    # Nothing of the container's Fast DDS profile is left in this process for its later children.
    assert dds_profile.PROFILE_ENV not in os.environ and dds_profile.RUN_PROFILE_ENV not in os.environ
