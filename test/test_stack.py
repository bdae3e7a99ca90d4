"""End to end: the whole stack as real ROS 2 processes over DDS.

Each test runs ``aeroelastic run SCENARIO --ros`` (sim_node, one process per
controller, flap_mux, recorder_node), then reads the bag back with this
project's reader and with the independent ``rosbags`` library.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from aeroelastic_control.ros import messages as ifc
from aeroelastic_control.analysis.bag_analysis import analyze_bag, compare_metrics
from aeroelastic_control.bag.reader import read_bag
from aeroelastic_control.core import contract
from aeroelastic_control.core.run_status import HEALTH_KEYS
from aeroelastic_control.core.timebase import StepClock
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.scenario import load_scenario
from stack_helpers import (CLI, KILL_TEST_TIMEOUT_S, cpu_hogs, cpu_seconds, demo_variant, kill_node, peer,
                           pids_with, start_ros_run, wait_for_bag_bytes)

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parent.parent
STEP = StepClock.from_seconds(0.01)


def without_timing(metrics: dict) -> dict:
    """Metrics without wall-clock solve times (those differ between any two runs)."""
    return {k: v for k, v in metrics.items() if k != "solve_time_ms"}


def run_ros(scenario: Path, bag: Path, *extra: str, timeout: float = 240.0) -> tuple[subprocess.CompletedProcess, dict]:
    proc = subprocess.run(CLI + ["run", str(scenario), "--ros", "--out", str(bag), "--json", *extra],
                          capture_output=True, text=True, cwd=ROOT, timeout=timeout)
    out = json.loads(proc.stdout) if proc.stdout.strip().startswith("{") else {}
    return proc, out


def test_demo_through_ros_equals_the_in_process_run(demo_run, demo_in_process, tmp_path):
    bag, out, _ = demo_run
    reference = demo_in_process.to_json()
    assert out["steps"] == reference["steps"] == 1000
    # Lockstep: the distributed loop is the in-process loop; metrics (overall and per segment) to 1e-9.
    assert compare_metrics(without_timing(out), without_timing(reference), tol=1e-9) == []
    assert out["solve_time_ms"]["median"] > 0
    assert abs(out["pitch_rmse_deg"] - reference["pitch_rmse_deg"]) <= 1e-9
    assert all(code == 0 for code in out["exit_codes"].values()), out["exit_codes"]
    assert out["fallbacks"] == 0 and out["rejected_inputs"] == 0 and out["bag_problems"] == []
    # A clean run says so: status completed, every health counter zero, no warning.
    assert out["status"] == "completed" and out["diverged_at_s"] is None and out["warnings"] == []
    assert {k: out[k] for k in HEALTH_KEYS[2:]} == dict.fromkeys(HEALTH_KEYS[2:], 0)
    # One run id for the whole run, the one the runner chose and gave every node.
    frames = {m.message.header.frame_id for m in read_bag(bag, topics=[contract.STATE_TOPIC]).messages}
    assert len(out["run_id"]) == 12 and frames == {contract.sim_frame_id(out["run_id"], 0)}
    # `analyze` on the bag, as a user would run it afterwards, gives the same.
    proc = subprocess.run(CLI + ["analyze", str(bag), "--json"], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert compare_metrics(without_timing(json.loads(proc.stdout)), without_timing(reference), tol=1e-9) == []
    # Composed (--compose: the loop's nodes in one stack_container process, one executor): the same, to 1e-9 too;
    # 2 s with the switch at 1 s, so that this costs a few seconds.
    short = demo_variant(tmp_path / "short.yaml", duration=2.0, switches=[{"t": 1.0, "controller": "lqr"}])
    proc, composed = run_ros(short, tmp_path / "composed", "--compose")
    assert proc.returncode == 0, proc.stderr
    expected = run_in_process(load_scenario(str(short))).to_json()
    # The loop in the container; the recorder, not in the loop, stays a process of its own.
    assert composed["exit_codes"] == {contract.STACK_CONTAINER: 0, contract.RECORDER_NODE: 0}
    assert composed["status"] == "completed" and composed["warnings"] == []
    # Inside the container the nodes talk in process (intra_process): each message once, so no answer is
    # stale, no state a repeat, nothing held or missed.
    assert {k: composed[k] for k in HEALTH_KEYS[2:]} == dict.fromkeys(HEALTH_KEYS[2:], 0)
    assert composed["stray_states"] == 0 and composed["rejected_inputs"] == 0
    assert compare_metrics(without_timing(composed), without_timing(expected), tol=1e-9) == []
    assert [s["controller"] for s in composed["segments"]] == ["volterra_mpc", "lqr"]
    assert composed["deadline_misses"] == 0 and set(composed["latency_ms"]) == {"p50", "p99", "max"}
    assert composed["latency_source"] == "simulator_diagnostics"  # the loop's own figure, not the recorder's
    # The recorder kept every message: one per step on each stepped topic (the final state answered too).
    meta = yaml.safe_load((tmp_path / "composed" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    n = composed["steps"]
    assert n == 200 and counts[contract.FLAP_APPLIED_TOPIC] == n
    for topic in (contract.STATE_TOPIC, contract.FLAP_CMD_TOPIC, contract.controller_cmd_topic("lqr"),
                  contract.controller_cmd_topic("volterra_mpc")):
        assert counts[topic] == n + 1, topic


def test_demo_switch_happens_at_the_scheduled_step(demo_run):
    bag, out, _ = demo_run
    segments = [(s["controller"], s["t_start"], s["t_end"]) for s in out["segments"]]
    assert segments == [("volterra_mpc", 0.0, 5.0), ("lqr", 5.0, 10.0)]
    # The mux's own record of the switch: the first state the LQR answered is t = 5.0 s.
    changes = []
    for m in read_bag(bag, topics=[contract.DIAGNOSTICS_TOPIC]).messages:
        for status in m.message.status:
            values = contract.diagnostic_values(status)
            if status.name == "flap_mux" and values.get("event") == "switch":
                changes.append((values["previous"], values["active_controller"], int(values["active_since_ns"])))
    assert changes == [("volterra_mpc", "lqr", 5_000_000_000)]
    # Bumpless: the flap at the switch changes no more than over the steps before it.
    run = analyze_bag(bag)
    flap = np.degrees(run.flap)
    assert abs(flap[500] - flap[499]) <= np.abs(np.diff(flap[400:500])).max() + 1e-6


def test_bag_holds_every_sample_of_the_run(demo_run):
    bag, _, _ = demo_run
    data = read_bag(bag)
    assert data.problems == []
    by_topic: dict[str, list] = {}
    for m in data.messages:
        by_topic.setdefault(m.topic, []).append(m)
    clock = StepClock.from_seconds(0.01)
    steps = lambda topic: [clock.step_of(m.message.header.stamp) for m in by_topic[topic]]  # noqa: E731
    assert steps(contract.STATE_TOPIC) == list(range(1001))
    # Every state is answered, the final one too (its answer is never applied: the run is over).
    assert steps(contract.FLAP_CMD_TOPIC) == list(range(1001))
    assert steps(contract.FLAP_APPLIED_TOPIC) == list(range(1000))
    # Hot standby: both controllers answered every state.
    for name in ("volterra_mpc", "lqr"):
        assert steps(contract.controller_cmd_topic(name)) == list(range(1001)), name
    assert len(by_topic[contract.CLOCK_TOPIC]) >= 1001
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert counts[contract.STATE_TOPIC] == 1001 and counts[contract.FLAP_CMD_TOPIC] == 1001


def test_bag_opens_with_rosbags_and_decodes_to_the_recorded_values(demo_run, demo_in_process):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    bag, _, _ = demo_run
    ours = [m for m in read_bag(bag, topics=[contract.STATE_TOPIC]).messages]
    store = get_typestore(Stores.EMPTY)
    with Reader(bag) as reader:
        # Types only from the schemas stored in the bag: the bag is self-describing.
        for conn in reader.connections:
            store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        conns = [c for c in reader.connections if c.topic == contract.STATE_TOPIC]
        theirs = [store.deserialize_cdr(raw, conn.msgtype) for conn, _, raw in reader.messages(connections=conns)]
        topics = {c.topic for c in reader.connections}
    assert {contract.STATE_TOPIC, contract.FLAP_CMD_TOPIC, contract.FLAP_APPLIED_TOPIC, contract.PITCH_REF_TOPIC,
            contract.ACTIVE_CONTROLLER_TOPIC, contract.CLOCK_TOPIC, contract.DIAGNOSTICS_TOPIC} <= topics
    assert len(theirs) == len(ours) == 1001
    run = demo_in_process
    for k, (a, b) in enumerate(zip(ours, theirs)):
        assert list(b.name) == ["plunge", "pitch"]
        assert b.header.stamp.sec * 10**9 + b.header.stamp.nanosec == k * 10_000_000
        assert list(b.position) == list(a.message.position) and list(b.velocity) == list(a.message.velocity)
        np.testing.assert_allclose([b.position[0], b.position[1], b.velocity[0], b.velocity[1]], run.states[k],
                                   rtol=0, atol=1e-9)


def test_a_lockstep_run_beside_busy_processes_and_a_stalled_controller_equals_the_in_process_run(tmp_path):
    # Two busy processes (one per core of the 2-core reference machine) compete with every node for the CPU, and
    # the active MPC's process is stopped (SIGSTOP) for 0.6 s mid-run, a stall of a loaded machine. In lockstep the
    # result must not depend on either: the mux's watchdog counts steps (a 0.25 s wall-clock watchdog fell back to
    # the LQR here), the MPC's solve budget is iterations (a wall-clock one is cut by the stop), the simulator waits.
    # 12 s simulated, with the switch at 10 s: long enough for the stall injector's reader to be matched while the MPC
    # is in charge (the run does not wait for it; a 3 s run could end before it was).
    from sensor_msgs.msg import JointState

    short = demo_variant(tmp_path / "busy.yaml", duration=12.0, switches=[{"t": 10.0, "controller": "lqr"}])
    bag = tmp_path / "bag"
    seen: list[int] = []
    with cpu_hogs(2) as hogs, peer("stall_injector") as (node, _):
        # There before the run starts (no node joining mid-run), reading the states to time the stop: polled, every
        # waiting state at each look (beside the hogs a callback a state fell behind the run, which then ended before
        # this process had seen state 30).
        poll = ifc.subscribe_polled(node, JointState, contract.STATE_TOPIC,
                                    lambda m: seen.append(STEP.step_of(m.header.stamp)), ifc.reader_qos(ifc.STATE_QOS))
        proc = start_ros_run(short, bag)
        deadline = time.monotonic() + 120
        while not (seen and seen[-1] >= 30):
            assert time.monotonic() < deadline and proc.poll() is None, ("state 30 not seen", seen[-1:], proc.poll())
            while poll() == ifc.TAKE_AT_ONCE:
                pass
            time.sleep(0.002)
        mpc = pids_with(str(short), "__node:=volterra_mpc_controller")
        os.kill(mpc[0], signal.SIGSTOP)
        time.sleep(0.6)
        os.kill(mpc[0], signal.SIGCONT)
        stopped_at = max(seen)
        stdout, stderr = proc.communicate(timeout=240)
        busy = [cpu_seconds(pid) for pid in hogs]
    assert proc.returncode == 0, stderr
    assert stopped_at < 950, stopped_at  # the MPC was in charge (until 10 s) when it stopped
    assert min(busy) > 1.0, busy  # the hogs did compete (CPU time each, s)
    out = json.loads(stdout)
    expected = run_in_process(load_scenario(str(short)))
    assert out["status"] == "completed" and out["fallbacks"] == 0 and out["steps"] == 1200, out["fallback_events"]
    assert {k: out[k] for k in HEALTH_KEYS[2:]} == dict.fromkeys(HEALTH_KEYS[2:], 0), out
    assert compare_metrics(without_timing(out), without_timing(expected.to_json()), tol=1e-9) == []
    states = [contract.state_from_msg(m.message).value for m in read_bag(bag).on(contract.STATE_TOPIC)]
    np.testing.assert_allclose(np.array(states), expected.states, rtol=0, atol=1e-9)


def test_killing_the_active_controller_falls_back_and_the_run_completes(tmp_path):
    # The MPC stays in charge until it dies.
    # The 3 states the dead MPC misses cost one lockstep timeout each: 1.5 s (test_reliability_loop says why).
    scenario = demo_variant(tmp_path / "kill_mpc.yaml", switches=[], duration=20.0,
                            lockstep_timeout_s=KILL_TEST_TIMEOUT_S)
    bag = tmp_path / "bag"
    proc = start_ros_run(scenario, bag)
    wait_for_bag_bytes(bag, proc, 300_000)
    kill_node(scenario, "volterra_mpc_controller")
    stdout, stderr = proc.communicate(timeout=240)
    assert proc.returncode == 0, stderr
    out = json.loads(stdout)
    assert out["steps"] == 2000
    assert out["fallbacks"] == 1
    assert [e["from"] for e in out["fallback_events"]] == ["volterra_mpc"]
    assert [e["to"] for e in out["fallback_events"]] == ["lqr"]
    assert [s["controller"] for s in out["segments"]] == ["volterra_mpc", "lqr"]
    # Lockstep: the mux's watchdog counts steps (the simulator waits), so the fallback came once the simulator
    # had moved on without the dead MPC's answer watchdog_steps (3) times, each after its own lockstep timeout.
    assert out["fallback_events"][0]["reason"] == "missed 3 steps", out["fallback_events"]
    assert out["sim_misses"] == 3 and out["mux_holds"] == 0
    data = read_bag(bag)
    clock = StepClock.from_seconds(0.01)

    def by_step(topic):
        return {clock.step_of(m.message.header.stamp): m.message.position[0] for m in data.messages
                if m.topic == topic}

    commands, lqr = by_step(contract.FLAP_CMD_TOPIC), by_step(contract.controller_cmd_topic("lqr"))
    # The run went on: every state was answered, from the fallback on by the LQR, but the 3 just before it (the
    # simulator held its last command for them: its misses).
    switch_step = round(out["segments"][1]["t_start"] / 0.01)
    assert sorted(commands) == [k for k in range(2001) if not switch_step - 3 <= k < switch_step]
    assert all(commands[k] == lqr[k] for k in range(switch_step, 2001))
    sim = [contract.diagnostic_values(st) for m in data.messages if m.topic == contract.DIAGNOSTICS_TOPIC
           for st in m.message.status if st.name == contract.sim_status_name()]
    assert sim and sim[-1]["misses"] == "3" and sim[-1]["phase"] == "finished"
    run = analyze_bag(bag)
    assert np.abs(np.degrees(run.states[-100:, 1]) - 1.0).max() < 0.05
    assert out["exit_codes"]["volterra_mpc_controller"] != 0
    assert "volterra_mpc_controller exited" in " ".join(out["warnings"])
    # The run completed (the watchdog did its job); the dead node's log is kept and named.
    assert out["status"] == "completed"
    assert any(w.startswith("node logs kept in ") and "volterra_mpc_controller" in w for w in out["warnings"])


def test_recorder_killed_mid_run_leaves_a_bag_readable_to_its_last_chunk(tmp_path):
    scenario = demo_variant(tmp_path / "kill_recorder.yaml", duration=20.0)
    bag = tmp_path / "bag"
    proc = start_ros_run(scenario, bag)
    wait_for_bag_bytes(bag, proc, 300_000)
    kill_node(bag, "recorder_node")
    stdout, stderr = proc.communicate(timeout=120)
    # The recorder is essential: the runner stops the others and says why, then analyses what was recorded.
    assert proc.returncode == 1 and "recorder_node died" in stderr and "Traceback" not in stderr
    out = json.loads(stdout)
    assert out["status"] == "failed" and "recorder_node died" in out["failure"]
    assert 100 < out["steps"] < 2000
    assert any(w.startswith("node logs kept in ") for w in out["warnings"]), out["warnings"]
    assert not (bag / "metadata.yaml").exists()
    data = read_bag(bag)
    assert any("metadata.yaml is missing" in p for p in data.problems), data.problems
    assert any("truncated" in p and "kept the" in p for p in data.problems), data.problems
    states = [m for m in data.messages if m.topic == contract.STATE_TOPIC]
    clock = StepClock.from_seconds(0.01)
    steps = [clock.step_of(m.message.header.stamp) for m in states]
    assert len(steps) > 100 and steps == list(range(len(steps)))  # a gap-free prefix of the run
    # analyze reads what is there and says what is missing, without a traceback.
    # The simulator never reported the end of the run in the bag: status failed, exit 1.
    # A step counts with its state and the flap applied before the next one. The recorder writes what it has
    # taken every drain period, in reception order, so at the kill the states may run ahead of the applied flaps.
    applied = [clock.step_of(m.message.header.stamp) for m in data.messages if m.topic == contract.FLAP_APPLIED_TOPIC]
    assert applied == list(range(len(applied)))
    a = subprocess.run(CLI + ["analyze", str(bag), "--json"], capture_output=True, text=True, cwd=ROOT)
    assert a.returncode == 1 and "Traceback" not in a.stderr
    analysed = json.loads(a.stdout)
    assert analysed["steps"] == min(len(steps) - 1, len(applied)) and analysed["status"] == "failed"
