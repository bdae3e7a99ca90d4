"""Offline tools under faults: receive order, stray and malformed states, resets, health, damaged bags,
bad paths, and identification from bags (the bags are real MCAP files written by the project's writer)."""

from __future__ import annotations

import json
import math
import os
import random
import subprocess
import sys
from argparse import Namespace
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

from aeroelastic_control.ros import messages as ifc
from aeroelastic_control.analysis.bag_analysis import analyze_bag, compare_metrics
from aeroelastic_control.bag.reader import BagMessage, read_bag
from aeroelastic_control.bag.schema import BagError
from aeroelastic_control.bag.writer import BagWriter
from aeroelastic_control.cli.main import main
from aeroelastic_control.core import contract
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.run_status import HEALTH_KEYS
from aeroelastic_control.ros.replay import is_stack_topic, parse_remaps, step_order, target_topics
from aeroelastic_control.ros.run_to_bag import write_run_to_bag
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.result import RunResult
from aeroelastic_control.simulation.scenario import Scenario
from cli_in_process import run_cli

ROOT = Path(__file__).resolve().parent.parent
CLI = [sys.executable, "-m", "aeroelastic_control.cli"]
T0 = 1_765_000_000_000_000_000
DT = 10_000_000
MS = 1_000_000
RUN_ID = "demo1"


@pytest.fixture(scope="module")
def demo(demo_in_process: RunResult) -> RunResult:
    """The demo scenario run in process (MPC, then LQR from 5 s): 1000 steps (conftest's, run once a session)."""
    return demo_in_process


@pytest.fixture(scope="module")
def demo_bag(demo: RunResult, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("demo") / "demo"
    write_run_to_bag(demo, path, start_ns=T0, run_id=RUN_ID)
    return path


@pytest.fixture(scope="module")
def demo_bag_nodiag(demo: RunResult, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("demo_nodiag") / "demo"
    write_run_to_bag(demo, path, start_ns=T0, run_id=RUN_ID, diagnostics=False)
    return path


def _rewrite(src: Path, dst: Path, edit: Callable[[list[BagMessage]], list[tuple[BagMessage, int]]]) -> Path:
    """Copy a bag through ``edit`` (the messages in file order -> (message, new log time) in the new order)."""
    bag = read_bag(src, decode=False)
    with BagWriter(dst) as out:
        for name, info in bag.topics.items():
            out.add_topic(name, info.msgtype)
        for m, log in edit(bag.messages):
            if m.topic not in out.topics:
                out.add_topic(m.topic, m.msgtype)
            out.write_serialized(m.topic, m.data, log_time_ns=log, publish_time_ns=m.publish_time_ns)
    return dst


def _raw(topic: str, msg: object, log: int) -> BagMessage:
    from rclpy.serialization import serialize_message

    stamp = contract.stamp_to_ns(msg.header.stamp) if hasattr(msg, "header") else log  # type: ignore[attr-defined]
    return BagMessage(topic, "", log, stamp, 0, serialize_message(msg))


def _in_receive_order(pairs: list[tuple[BagMessage, int]]) -> list[tuple[BagMessage, int]]:
    return sorted(pairs, key=lambda p: p[1])  # a recorder writes what it receives, as it receives it


def _strict_json(text: str) -> dict:
    def refuse(name: str) -> None:
        raise ValueError(f"non-strict JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


def _assert_same_run(expected: RunResult, path: Path) -> None:
    got = analyze_bag(path)
    assert got.steps == expected.steps == 1000
    assert compare_metrics(expected.to_json(), got.to_json(), tol=1e-12) == []
    assert np.array_equal(got.states, expected.states) and np.array_equal(got.flap, expected.flap)
    assert np.array_equal(got.command, expected.command)
    assert got.active == expected.active and np.array_equal(got.reference, expected.reference)


# --------------------------------------------------------------------------- receive order

def test_reordered_and_delayed_first_messages_change_nothing(demo: RunResult, demo_bag: Path,
                                                             tmp_path: Path) -> None:
    """The step-0 flap_applied received before the t = 0 state, state 0 delayed 30 ms, the first 300 messages
    jittered by up to 5 ms: still 1000 steps and the same metrics, trajectory, reference and segments."""
    rng = random.Random(7)

    def edit(msgs: list[BagMessage]) -> list[tuple[BagMessage, int]]:
        state0 = next(m for m in msgs if m.topic == contract.STATE_TOPIC and m.publish_time_ns == 0)
        out = []
        for i, m in enumerate(msgs):
            log = m.log_time_ns + (rng.randrange(5 * MS) if i < 300 else 0)
            if m is state0:
                log = m.log_time_ns + 30 * MS
            elif m.topic == contract.FLAP_APPLIED_TOPIC and m.publish_time_ns == 0:
                log = state0.log_time_ns - 1_000  # 1 us before the t = 0 state
            elif m.topic in (contract.PITCH_REF_TOPIC, contract.ACTIVE_CONTROLLER_TOPIC) and m.publish_time_ns < T0 + DT:
                log = m.log_time_ns + 30 * MS
            out.append((m, log))
        return _in_receive_order(out)

    _assert_same_run(demo, _rewrite(demo_bag, tmp_path / "reordered", edit))


def test_switch_received_late_is_placed_by_stamps_without_diagnostics(demo: RunResult, demo_bag_nodiag: Path,
                                                                      tmp_path: Path) -> None:
    """No /diagnostics: the String announcing the switch at 5 s received 30 ms late, and the first
    messages jittered, still give the switch at 5.00 s (the forwarded commands are the new controller's)."""
    rng = random.Random(3)

    def edit(msgs: list[BagMessage]) -> list[tuple[BagMessage, int]]:
        out = []
        for i, m in enumerate(msgs):
            log = m.log_time_ns + (rng.randrange(3 * MS) if i < 200 else 0)
            if m.topic == contract.ACTIVE_CONTROLLER_TOPIC and m.log_time_ns > T0 + 100 * DT:
                log = m.log_time_ns + 30 * MS
            out.append((m, log))
        return _in_receive_order(out)

    path = _rewrite(demo_bag_nodiag, tmp_path / "late_switch", edit)
    got = analyze_bag(path)
    assert [(s.controller, s.t_start) for s in got.segments] == [("volterra_mpc", 0.0), ("lqr", 5.0)]
    assert compare_metrics(demo.to_json(), got.to_json(), tol=1e-12, keys=("pitch_rmse_deg", "steps")) == []


def test_three_message_bag_with_the_flap_received_first(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "three") as bag:
        bag.write(contract.FLAP_APPLIED_TOPIC, ifc.flap_to_msg(0.01, 0, "r/0"), log_time_ns=T0 + 9_000)
        bag.write(contract.STATE_TOPIC, ifc.state_to_msg([0, 0.02, 0, 0], 0, "r/0"), log_time_ns=T0 + 10_000)
        bag.write(contract.STATE_TOPIC, ifc.state_to_msg([0, 0.01, 0, 0], DT, "r/0"), log_time_ns=T0 + DT)
    r = analyze_bag(tmp_path / "three")
    assert r.steps == 1 and list(r.flap) == [0.01]
    assert r.pitch_rmse_deg == pytest.approx(math.degrees(math.sqrt((0.02 ** 2 + 0.01 ** 2) / 2)), rel=1e-12)


def _small_run(path: Path, n: int = 10, *, diag: Callable[[BagWriter], None] | None = None,
               frame: str = "r/0", final: dict | None = None) -> Path:
    """A bag of n steps; ``final`` = the simulator's last status values (None: no simulator status)."""
    with BagWriter(path) as bag:
        bag.write(contract.ACTIVE_CONTROLLER_TOPIC, ifc.active_controller_msg("volterra_mpc"), log_time_ns=T0)
        for k in range(n + 1):
            bag.write(contract.STATE_TOPIC, ifc.state_to_msg([0.0, 0.001 * k, 0.0, 0.0], k * DT, frame),
                      log_time_ns=T0 + 100 + k * DT)
            if k < n:
                bag.write(contract.FLAP_APPLIED_TOPIC, ifc.flap_to_msg(0.0, k * DT, frame), log_time_ns=T0 + 200 + k * DT)
        if diag is not None:
            diag(bag)
        if final is not None:
            sim = ifc.diagnostic_status(contract.sim_status_name(), final.get("phase", ""), final)
            bag.write(contract.DIAGNOSTICS_TOPIC, ifc.diagnostic_array([sim], 0), log_time_ns=T0 + (n + 5) * DT)
    return path


def test_fallback_is_dated_by_the_mux_stamp(tmp_path: Path) -> None:
    """The mux fell back at state 5; its String and its status were received three states later."""
    def diag(bag: BagWriter) -> None:
        late = T0 + 100 + 8 * DT + 1
        bag.write(contract.ACTIVE_CONTROLLER_TOPIC,
                  ifc.active_controller_msg("lqr (fallback from volterra_mpc: timeout)"), log_time_ns=late)
        s = ifc.diagnostic_status("flap_mux", "fallback", {"event": "fallback", "previous": "volterra_mpc",
                                                           "active_controller": "lqr", "active_since_ns": 5 * DT,
                                                           "reason": "timeout", "fallbacks": 1})
        bag.write(contract.DIAGNOSTICS_TOPIC, ifc.diagnostic_array([s], 5 * DT), log_time_ns=late + 1)

    r = analyze_bag(_small_run(tmp_path / "fb", diag=diag, final={"phase": "finished", "steps": 10}))
    assert [e.to_json() for e in r.fallback_events] == [{"t": 0.05, "from": "volterra_mpc", "to": "lqr",
                                                         "reason": "timeout"}]
    assert r.active == ["volterra_mpc"] * 5 + ["lqr"] * 5 and r.fallbacks == 1


# --------------------------------------------------------------------------- whose states

def test_a_stray_state_at_step_300_is_counted_and_ignored(demo: RunResult, demo_bag: Path, tmp_path: Path) -> None:
    """A second publisher's well-formed state with stamp 0 (and one with the old empty frame_id) after state 300."""
    def edit(msgs: list[BagMessage]) -> list[tuple[BagMessage, int]]:
        out = []
        for m in msgs:
            out.append((m, m.log_time_ns))
            if m.topic == contract.STATE_TOPIC and m.publish_time_ns == 300 * DT:
                for frame in ("intruder/0", ""):
                    stray = _raw(contract.STATE_TOPIC, ifc.state_to_msg([0.0, 0.5, 0.0, 0.0], 0, frame), m.log_time_ns)
                    out.append((stray, m.log_time_ns + 1))
        return out

    path = _rewrite(demo_bag, tmp_path / "stray", edit)
    _assert_same_run(demo, path)
    r = analyze_bag(path)
    assert r.to_json()["stray_states"] == 2 and r.resets == 0


def test_malformed_messages_are_counted_never_used(demo: RunResult, demo_bag: Path, tmp_path: Path) -> None:
    """A state with bad joint names stamped 1e15 ns, a NaN applied flap for step 7 received before the real one,
    and a well-formed state of the run stamped far beyond it."""
    def edit(msgs: list[BagMessage]) -> list[tuple[BagMessage, int]]:
        out = []
        for m in msgs:
            if m.topic == contract.FLAP_APPLIED_TOPIC and m.publish_time_ns == 7 * DT:
                nan = _raw(contract.FLAP_APPLIED_TOPIC, ifc.flap_to_msg(math.nan, 7 * DT, f"{RUN_ID}/0"), m.log_time_ns)
                out.append((nan, m.log_time_ns - 1))
            out.append((m, m.log_time_ns))
            if m.topic == contract.STATE_TOPIC and m.publish_time_ns == 300 * DT:
                bad = ifc.state_to_msg([0.0, 0.5, 0.0, 0.0], 10**15, f"{RUN_ID}/0")
                bad.name = ["pitch", "pitch"]
                out.append((_raw(contract.STATE_TOPIC, bad, m.log_time_ns), m.log_time_ns + 1))
                far = ifc.state_to_msg([0.0, 0.5, 0.0, 0.0], 10**15, f"{RUN_ID}/0")
                out.append((_raw(contract.STATE_TOPIC, far, m.log_time_ns), m.log_time_ns + 2))
        return out

    path = _rewrite(demo_bag, tmp_path / "malformed", edit)
    _assert_same_run(demo, path)
    r = analyze_bag(path)
    assert r.malformed_messages == 2
    assert any("far beyond the run" in p for p in r.problems)


def test_a_reset_is_a_new_epoch_and_the_last_one_is_analysed(demo: RunResult, tmp_path: Path) -> None:
    """Epoch 0 ran 300 steps (then a reset), epoch 1 is the whole demo: 1000 steps of epoch 1, resets 1."""
    first = RunResult(t=demo.t[:301], states=demo.states[:301], flap=demo.flap[:300], command=demo.command[:300],
                      reference=demo.reference[:301], active=demo.active[:300],
                      solve_times={k: v[:300] for k, v in demo.solve_times.items()},
                      statuses={k: v[:300] for k, v in demo.statuses.items()}, rejected_inputs=0, wall_s=1.0,
                      interrupted=True, scenario=demo.scenario)
    write_run_to_bag(first, tmp_path / "e0", start_ns=T0, run_id=RUN_ID, epoch=0)
    write_run_to_bag(demo, tmp_path / "e1", start_ns=T0 + 20 * 10**9, run_id=RUN_ID, epoch=1)
    e1 = read_bag(tmp_path / "e1", decode=False).messages

    def edit(msgs: list[BagMessage]) -> list[tuple[BagMessage, int]]:
        # the mux answered epoch 0's last state (step 300) before the reset
        end = msgs[-1].log_time_ns
        answer = _raw(contract.FLAP_CMD_TOPIC, ifc.flap_to_msg(0.1, 300 * DT, contract.mux_frame_id(RUN_ID)), end)
        return [(m, m.log_time_ns) for m in msgs] + [(answer, end + 1)] + [(m, m.log_time_ns) for m in e1]

    path = _rewrite(tmp_path / "e0", tmp_path / "both", edit)
    _assert_same_run(demo, path)
    r = analyze_bag(path)
    assert r.resets == 1 and r.stray_states == 0 and r.status == "completed"


# --------------------------------------------------------------------------- health

def test_json_carries_every_health_key_and_is_strict(demo_bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["analyze", str(demo_bag), "--json"]) == 0
    out = _strict_json(capsys.readouterr().out)
    assert set(HEALTH_KEYS) | {"zero_flap_steps", "stray_states", "rejected_inputs", "lost_messages"} <= set(out)
    assert out["status"] == "completed" and out["diverged_at_s"] is None and out["steps"] == 1000
    assert all(out[k] == 0 for k in ("sim_misses", "deadline_misses", "mux_holds", "stale_answers",
                                     "zero_flap_steps", "stray_states", "lost_messages"))


def test_degraded_run_shows_its_counters(demo_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The simulator's misses, deadline misses and stale answers and the mux's holds and zero-flap answers."""
    def edit(msgs: list[BagMessage]) -> list[tuple[BagMessage, int]]:
        end = msgs[-1].log_time_ns
        mux = ifc.diagnostic_status("flap_mux", "active: lqr", {"event": "periodic", "held": 7, "zero_flap": 4,
                                                                "active_controller": "lqr",
                                                                "active_since_ns": 500 * DT})
        sim = ifc.diagnostic_status(contract.sim_status_name(), "finished", {
            "phase": "finished", "steps": 1000, "misses": 6175, "deadline_misses": 2, "stale": 3})
        return [(m, m.log_time_ns) for m in msgs] + [
            (_raw(contract.DIAGNOSTICS_TOPIC, ifc.diagnostic_array([mux], 1000 * DT), end), end + 1),
            (_raw(contract.DIAGNOSTICS_TOPIC, ifc.diagnostic_array([sim], 1000 * DT), end), end + 2)]

    path = _rewrite(demo_bag, tmp_path / "degraded", edit)
    assert main(["analyze", str(path), "--json"]) == 0
    out = _strict_json(capsys.readouterr().out)
    assert (out["sim_misses"], out["deadline_misses"], out["stale_answers"], out["mux_holds"],
            out["zero_flap_steps"]) == (6175, 2, 3, 7, 4)
    assert main(["analyze", str(path)]) == 0
    text = capsys.readouterr().out
    assert "sim misses      6175" in text and "mux holds       7" in text and "zero flap steps 4" in text


def test_diverged_run_reports_when_and_exits_3(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The simulator stopped at the state of step 10 (beyond the pitch stop): the metrics cover what came before."""
    path = _small_run(tmp_path / "div", 10, final={"phase": "diverged", "diverged_at_s": 0.1, "steps": 10})
    r = analyze_bag(path)
    assert (r.status, r.diverged_at_s, r.steps) == ("diverged", 0.1, 9)
    assert main(["analyze", str(path), "--json"]) == 3
    out = _strict_json(capsys.readouterr().out)
    assert out["status"] == "diverged" and out["diverged_at_s"] == 0.1


def test_diverged_in_process_run_analyses_to_the_same_metrics(tmp_path: Path) -> None:
    """The linear plant far above the flutter speed crosses the pitch stop: a ROS run's bag is analysed like it."""
    scenario = Scenario.from_dict({"plant": {"airspeed": 20.0, "nonlinear": False, "pitch_stop_deg": 20.0},
                                   "initial_state": {"pitch_deg": 5.0}, "duration": 10.0, "controllers": {},
                                   "active": None})
    result = run_in_process(scenario)
    assert result.status == "diverged"
    write_run_to_bag(result, tmp_path / "div", start_ns=T0, run_id="r")
    got = analyze_bag(tmp_path / "div")
    assert (got.status, got.steps) == ("diverged", result.steps)
    assert got.diverged_at_s == pytest.approx(result.diverged_at_s, abs=1e-12)
    assert compare_metrics(result.to_json(), got.to_json(), tol=1e-12) == []


@pytest.mark.parametrize("final, status", [(None, "unknown"), ({"phase": "finished", "steps": 10}, "completed"),
                                           ({"phase": "running", "steps": 4}, "failed"),
                                           ({"phase": "finished", "steps": 20}, "failed"),
                                           ({"steps": 10}, "failed")])
def test_status_without_a_final_message(tmp_path: Path, final: dict | None, status: str,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    """No simulator status at all: unknown (intact steps, exit 0); a last phase other than finished, or fewer
    steps than the simulator took: failed, exit 1."""
    path = _small_run(tmp_path / "b", 10, final=final)
    assert analyze_bag(path).status == status
    assert main(["analyze", str(path)]) == (1 if status == "failed" else 0)


@pytest.mark.parametrize("n", [1, 10, 3000])
def test_a_bag_recorded_by_hand_is_not_called_completed(tmp_path: Path, n: int,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    """Whatever its length, a bag without any status of the simulator (``ros2 bag record`` of a stack run by
    hand) cannot show that the run ended at its last step: status unknown in the JSON and in the summary, a
    warning saying why, exit 0; its metrics are still those of the recorded steps."""
    path = _small_run(tmp_path / "hand", n)
    assert main(["analyze", str(path), "--json"]) == 0
    captured = capsys.readouterr()
    out = _strict_json(captured.out)
    assert (out["status"], out["steps"], out["missing_samples"]) == ("unknown", n, 0)
    # pitch 0.001 k rad, reference 0: the RMSE over states 0..n by hand
    want = math.degrees(0.001) * math.sqrt(sum(k * k for k in range(n + 1)) / (n + 1))
    assert out["pitch_rmse_deg"] == pytest.approx(want, rel=1e-12)
    assert "status unknown" in captured.err and "no status of the simulator" in captured.err
    assert main(["analyze", str(path)]) == 0
    assert "unknown" in capsys.readouterr().out.split("status", 1)[1].splitlines()[0]


def test_old_bag_without_the_new_keys_still_analyses(tmp_path: Path) -> None:
    """A bag of before run ids and phases: empty frame_ids, a simulator status saying only 'finished'."""
    with BagWriter(tmp_path / "old") as bag:
        for k in range(6):
            bag.write(contract.STATE_TOPIC, ifc.state_to_msg([0.0, 0.01, 0.0, 0.0], k * DT), log_time_ns=T0 + k * DT)
            if k < 5:
                bag.write(contract.FLAP_APPLIED_TOPIC, ifc.flap_to_msg(0.0, k * DT), log_time_ns=T0 + k * DT + 5)
        sim = ifc.diagnostic_status("sim_node: simulator", "finished", {"steps": 5, "rejected_inputs": 0})
        bag.write(contract.DIAGNOSTICS_TOPIC, ifc.diagnostic_array([sim], 0), log_time_ns=T0 + 6 * DT)
    r = analyze_bag(tmp_path / "old")
    assert (r.steps, r.status, r.stray_states, r.resets) == (5, "completed", 0, 0)


# --------------------------------------------------------------------------- damaged bags

def test_one_flipped_bit_loses_one_chunk_and_says_the_data_is_incomplete(
        demo: RunResult, demo_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = bytearray((demo_bag / "demo_0.mcap").read_bytes())
    data[len(data) * 12 // 100] ^= 0x04
    (tmp_path / "flip").mkdir()
    (tmp_path / "flip" / "flip_0.mcap").write_bytes(bytes(data))
    r = analyze_bag(tmp_path / "flip")
    assert r.steps == 1000 and 0 < r.missing_samples < 200
    assert r.status == "failed" and r.lost_messages and r.lost_messages > 0
    assert any("corrupt data at byte" in p and "CRC mismatch" in p for p in r.problems), r.problems
    ok = np.isfinite(r.states[:, 1])
    assert np.array_equal(r.states[ok], demo.states[ok])  # every sample kept is the run's
    assert main(["analyze", str(tmp_path / "flip"), "--json"]) == 1
    captured = capsys.readouterr()
    out = _strict_json(captured.out)
    assert out["status"] == "failed" and out["lost_messages"] == r.lost_messages
    assert "Traceback" not in captured.err


@pytest.mark.parametrize("name", ["../outside.mcap", "/tmp/outside.mcap", "sub/../../outside.mcap"])
def test_metadata_naming_a_file_outside_the_bag_is_refused(demo_bag: Path, tmp_path: Path, name: str,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "evil"
    bag.mkdir()
    (tmp_path / "outside.mcap").write_bytes((demo_bag / "demo_0.mcap").read_bytes())
    text = (demo_bag / "metadata.yaml").read_text().replace("- demo_0.mcap", f"- {name}")
    assert name in text
    (bag / "metadata.yaml").write_text(text)
    with pytest.raises(BagError, match="outside the bag directory"):
        read_bag(bag)
    assert main(["analyze", str(bag)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "outside the bag directory" in err


def test_unreadable_bags_are_one_line_errors(tmp_path: Path) -> None:
    """A file that cannot be read (I/O error even for root; permissions when not root), garbage, no .mcap."""
    (tmp_path / "io").mkdir()
    os.symlink("/proc/self/mem", tmp_path / "io" / "io_0.mcap")
    (tmp_path / "garbage").mkdir()
    (tmp_path / "garbage" / "garbage_0.mcap").write_bytes(os.urandom(4096))
    (tmp_path / "empty").mkdir()
    cases = [tmp_path / "io", tmp_path / "garbage", tmp_path / "empty"]
    if os.geteuid() != 0:
        (tmp_path / "perm").mkdir()
        (tmp_path / "perm" / "perm_0.mcap").write_bytes(b"\x89MCAP0\r\n")
        os.chmod(tmp_path / "perm" / "perm_0.mcap", 0)
        cases.append(tmp_path / "perm")
    for path in cases:
        for command in (["analyze", str(path)], ["identify", "--order", "1", "--from-bag", str(path)]):
            proc = run_cli(*command, cwd=ROOT)
            assert proc.returncode == 2, (path, proc.stderr)
            assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr, proc.stderr


# --------------------------------------------------------------------------- bad output paths

@pytest.mark.parametrize("force", [[], ["--force"]])
def test_identify_out_is_a_directory_fails_before_any_work(tmp_path: Path, force: list[str]) -> None:
    proc = run_cli("identify", "--airspeed", "6", "--order", "1", "--out", str(tmp_path), *force, cwd=ROOT)
    assert proc.returncode == 2 and "--out" in proc.stderr and "is a directory" in proc.stderr
    assert "simulating" not in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path.parent / f"{tmp_path.name}.tmp").exists()


def test_record_out_under_a_regular_file_names_out(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x")
    proc = run_cli("record", "--out", str(tmp_path / "file" / "bag"), cwd=ROOT)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1
    assert "--out" in proc.stderr and "is a file" in proc.stderr


# --------------------------------------------------------------------------- identification from bags

@pytest.fixture(scope="module")
def flutter_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    scenario = Scenario.from_dict({"plant": {"airspeed": 12.5}, "initial_state": {"pitch_deg": 1.0},
                                   "duration": 1.0, "controllers": {}, "active": None})
    path = tmp_path_factory.mktemp("flutter") / "u12p5"
    write_run_to_bag(run_in_process(scenario), path, start_ns=T0, run_id="r")
    return path


def test_identify_from_bag_refuses_an_airspeed_the_bag_was_not_recorded_at(flutter_bag: Path) -> None:
    proc = run_cli("identify", "--airspeed", "6", "--order", "1", "--from-bag", str(flutter_bag),
                   "--out", str(flutter_bag.parent / "k.npz"), cwd=ROOT)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "--airspeed 6 m/s does not match" in proc.stderr and "12.5 m/s" in proc.stderr
    assert not (flutter_bag.parent / "k.npz").exists()


def test_identify_from_bag_takes_the_bags_airspeed_and_dt(flutter_bag: Path) -> None:
    from aeroelastic_control.studies.identify import _flight_condition, _read_bags

    runs = _read_bags([str(flutter_bag)])
    assert _flight_condition(Namespace(airspeed=None), runs) == (12.5, 0.01)
    assert _flight_condition(Namespace(airspeed=12.5), runs) == (12.5, 0.01)
    with pytest.raises(ConfigError, match="does not match"):
        _flight_condition(Namespace(airspeed=12.0), runs)


def test_identify_above_the_flutter_speed_open_loop_is_a_one_line_error(tmp_path: Path) -> None:
    out = tmp_path / "k.npz"
    proc = run_cli("identify", "--airspeed", "14.5", "--order", "1", "--out", str(out), cwd=ROOT)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("aeroelastic identify: error:")
    assert "above the flutter speed (12.37 m/s" in last and "--closed-loop" in last
    assert not out.exists()


# --------------------------------------------------------------------------- replay

def test_replay_topic_mapping() -> None:
    topics = ["/aeroelastic/state", "/aeroelastic/flap_applied", "/clock", "/diagnostics"]
    assert target_topics(topics) == {t: "/replay" + t for t in topics}
    assert target_topics(topics, prefix="") == {t: t for t in topics}
    mapped = target_topics(topics, remap=parse_remaps(["/aeroelastic/state:=/test/state"]))
    assert mapped["/aeroelastic/state"] == "/test/state" and mapped["/clock"] == "/replay/clock"
    for bad in (["state:=/x"], ["/a/b"], ["/a:=x"]):
        with pytest.raises(ConfigError, match="--remap"):
            parse_remaps(bad)
    with pytest.raises(ConfigError, match="both be published on /replay/clock"):
        target_topics(topics, remap={"/diagnostics": "/replay/clock"})
    with pytest.raises(ConfigError, match="--prefix"):
        target_topics(topics, prefix="replay")
    assert all(is_stack_topic(t) for t in topics + ["/controllers/lqr/flap_cmd", "/aeroelastic/flap_cmd"])
    assert not any(is_stack_topic(target_topics(topics)[t]) for t in topics)


def test_replay_order_follows_the_stamps(demo_bag: Path) -> None:
    """Reversed receive order within each step still replays state k, the answers to it, then flap k."""
    msgs = read_bag(demo_bag, decode=False).messages
    raced = [BagMessage(m.topic, m.msgtype, T0 + 10**9 - i if i < 60 else m.log_time_ns, m.publish_time_ns,
                        m.sequence, m.data) for i, m in enumerate(msgs)]
    ordered = [m for _, m in step_order(raced)]
    stamped = [(m.publish_time_ns, m.topic) for m in ordered if m.topic in (contract.STATE_TOPIC, contract.FLAP_APPLIED_TOPIC)]
    assert stamped == sorted(stamped, key=lambda st: (st[0], st[1] != contract.STATE_TOPIC))
    dues = [due for due, _ in step_order(raced)]
    assert dues == sorted(dues)


@pytest.mark.slow
def test_replay_into_a_domain_with_a_running_simulator(ros_process, tmp_path: Path) -> None:
    """Onto the live topics: refused (one line, exit 2). Under the default /replay prefix: the replayed states
    reach /replay/aeroelastic/state and not one reaches the live loop's /aeroelastic/state."""
    import time

    import rclpy
    from sensor_msgs.msg import JointState

    with BagWriter(tmp_path / "old") as bag:
        for k in range(50):
            bag.write(contract.STATE_TOPIC, ifc.state_to_msg([0.0, 0.01, 0.0, 0.0], k * DT, "replayed/0"),
                      log_time_ns=T0 + k * DT)
            bag.write(contract.FLAP_APPLIED_TOPIC, ifc.flap_to_msg(0.0, k * DT, "replayed/0"), log_time_ns=T0 + k * DT + 5)
    sim = ros_process("sim_node", "--ros-args", "-p", "timing:=realtime", "-p", "min_state_subscribers:=1",
                      "-p", "min_command_publishers:=0", "-p", "run_id:=live", name="sim_node")
    live: list[str] = []
    replayed: list[str] = []
    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("replay_probe", context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)

    def spin_until(condition: Callable[[], bool], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            assert time.monotonic() < deadline, f"timed out waiting for {what}"
            executor.spin_once(timeout_sec=0.02)

    try:
        node.create_subscription(JointState, contract.STATE_TOPIC, lambda m: live.append(m.header.frame_id),
                                 ifc.reader_qos(ifc.STATE_QOS))
        node.create_subscription(JointState, "/replay" + contract.STATE_TOPIC,
                                 lambda m: replayed.append(m.header.frame_id), ifc.reader_qos(ifc.STATE_QOS))
        spin_until(lambda: len(live) >= 5, 60, "the live simulator's states")
        refused = subprocess.run(CLI + ["replay", str(tmp_path / "old"), "--prefix", ""], capture_output=True,
                                 text=True, cwd=ROOT, timeout=120)
        assert refused.returncode == 2 and refused.stderr.count("\n") == 1, refused.stderr
        assert "a simulator is running" in refused.stderr and "/aeroelastic/state" in refused.stderr
        proc = subprocess.Popen(CLI + ["replay", str(tmp_path / "old"), "--rate", "5"], cwd=ROOT,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        spin_until(lambda: proc.poll() is not None and len(replayed) >= 50, 120, "the prefixed replay")
        out, err = proc.communicate()
        assert proc.returncode == 0, err
        spin_until(lambda: len(live) >= 10, 30, "more live states")
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    assert set(replayed) == {"replayed/0"} and len(replayed) == 50
    assert "replayed/0" not in live and all(f.startswith("live/") for f in live)
    assert sim.stop() == 0
