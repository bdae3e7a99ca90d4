"""The stack's tools against real nodes: parameter files, ``switch``, ``record``, ``replay``, Ctrl-C, launch file."""

from __future__ import annotations

import ast
import importlib
import json
import math
import runpy
import signal
import subprocess

import numpy as np
import pytest
import setuptools
import yaml

from aeroelastic_control.ros import messages as ifc
from aeroelastic_control.bag.reader import read_bag
from aeroelastic_control.core import contract
from aeroelastic_control.core.controller import ControllerContext
from aeroelastic_control.core.registry import CONTROLLER_TYPES
from aeroelastic_control.core.timebase import StepClock
from aeroelastic_sim.model import AeroelasticPlant
from lqr_baseline.controller import from_options as lqr_from_options

from stack_helpers import CLI, DEMO, ROOT, demo_variant, peer, pids_with, spin_until, start_ros_run, wait_for_bag_bytes

PARAMS = ROOT / "config" / "params"


# --------------------------------------------------------------------------- launch file (no ROS needed)
def setup_arguments(monkeypatch) -> dict:
    """The keyword arguments setup.py passes to ``setuptools.setup`` (setup.py run, nothing built)."""
    captured: dict = {}
    monkeypatch.setattr(setuptools, "setup", lambda **kwargs: captured.update(kwargs))
    monkeypatch.chdir(ROOT)
    runpy.run_path(str(ROOT / "setup.py"))
    return captured


def test_setup_installs_a_node_executable_for_every_controller_type(monkeypatch):
    scripts = dict(s.split(" = ") for s in setup_arguments(monkeypatch)["entry_points"]["console_scripts"])
    for name, entry in CONTROLLER_TYPES.items():
        assert scripts[entry.node_executable] == f"{entry.node_module}:main", name
        assert callable(importlib.import_module(entry.node_module).main), name
    assert scripts["aeroelastic"] == "aeroelastic_control.cli.main:main"


def test_launch_file_starts_installed_executables_with_existing_parameter_files(monkeypatch):
    # The launch file starts the nodes of the node table's LAUNCH_PARAMETER_FILES (it imports it: the launch
    # system is not installed here, so the file is read, not run).
    from aeroelastic_control.core.node_table import LAUNCH_PARAMETER_FILES

    tree = ast.parse((ROOT / "launch" / "stack.launch.py").read_text())
    assert any(isinstance(n, ast.ImportFrom) and n.module == "aeroelastic_control.core.node_table" and
               [a.name for a in n.names] == ["LAUNCH_PARAMETER_FILES"] for n in tree.body)
    setup = (ROOT / "setup.py").read_text()
    scripts = {s.split(" = ")[0] for s in setup_arguments(monkeypatch)["entry_points"]["console_scripts"]}
    assert set(LAUNCH_PARAMETER_FILES) == {"sim_node", "lqr_node", "volterra_mpc_node", "flap_mux", "recorder_node"}
    for exe, param_file in LAUNCH_PARAMETER_FILES.items():
        assert exe in scripts, exe
        doc = yaml.safe_load((PARAMS / param_file).read_text())
        assert list(doc) == [exe] and "ros__parameters" in doc[exe], param_file
    # data_files installs config/params and launch/ into the share directory the launch file reads.
    assert '"share/" + package_name + "/config/params"' in setup and '"share/" + package_name + "/launch"' in setup


# --------------------------------------------------------------------------- helpers


def call(executor, future, timeout: float = 10.0):
    spin_until(executor, future.done, timeout, "a service answer")
    return future.result()


# --------------------------------------------------------------------------- a node from its parameter file
@pytest.mark.slow
def test_lqr_node_from_its_parameter_file_answers_as_the_core_and_validates_changes(ros_process):
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    # The test's node plays the simulator: the controller takes states and applied flaps from its writers.
    node_proc = ros_process("lqr_node", "--ros-args", "--params-file", str(PARAMS / "lqr.yaml"), "-p",
                            f"trusted_writers:=[{contract.STATE_TOPIC}=test_peer, "
                            f"{contract.FLAP_APPLIED_TOPIC}=test_peer]",
                            name="lqr_node")
    options = yaml.safe_load((PARAMS / "lqr.yaml").read_text())["lqr_node"]["ros__parameters"]["options"]
    context = ControllerContext(plant=AeroelasticPlant(12.5), dt=0.01, flap_limit=math.radians(15.0),
                                flap_rate_limit=None, path="options")
    x0 = np.array([0.0, math.radians(1.05), 0.0, 0.0])  # near the 1 deg equilibrium: no saturation
    x1 = np.array([0.0, math.radians(1.03), 0.001, 0.01])
    ref = math.radians(1.0)
    answers: dict[int, float] = {}
    diags: list[dict] = []
    with peer() as (node, executor):
        state_pub = node.create_publisher(JointState, contract.STATE_TOPIC, ifc.STATE_QOS)
        applied_pub = node.create_publisher(JointState, contract.FLAP_APPLIED_TOPIC, ifc.STATE_QOS)
        ref_pub = node.create_publisher(Float64, contract.PITCH_REF_TOPIC, ifc.LATCHED_QOS)
        node.create_subscription(JointState, contract.controller_cmd_topic("lqr"),
                                 lambda m: answers.__setitem__(contract.flap_from_msg(m).stamp_ns, m.position[0]),
                                 ifc.COMMAND_QOS)
        node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS_TOPIC,
                                 lambda m: diags.extend(contract.diagnostic_values(s) for s in m.status
                                                        if s.name == "controllers/lqr"), ifc.DIAGNOSTICS_QOS)
        ref_pub.publish(ifc.pitch_ref_msg(ref))
        spin_until(executor, lambda: state_pub.get_subscription_count() >= 1 and
                   node.count_publishers(contract.controller_cmd_topic("lqr")) >= 1, 30, "lqr_node")
        # The latched reference in the node's reader before the state is sent (a reliable sample is acknowledged
        # once in the reader's history): the node's executor takes it in an earlier turn than the state, or in
        # the same turn, first (rclpy takes a node's ready subscriptions in the order they were created, and
        # the reference's comes before the state's). The answer's pitch_ref_rad below shows which one it used.
        assert ref_pub.wait_for_all_acked(__import__("rclpy").duration.Duration(seconds=10)), \
            "the pitch reference not acknowledged by lqr_node within 10 s"
        state_pub.publish(ifc.state_to_msg(x0, 0))
        spin_until(executor, lambda: 0 in answers, 10, "the answer to state 0")
        core = lqr_from_options(options, context)
        core.reset(x0, 0.0)
        assert answers[0] == core.update(0.0, x0, ref)
        assert abs(answers[0]) < math.radians(14.0)  # not at the limit, so a changed design shows
        spin_until(executor, lambda: diags, 10, "diagnostics")
        assert diags[0]["status"] == "ok" and float(diags[0]["solve_time_ms"]) >= 0.0
        assert float(diags[0]["pitch_ref_rad"]) == ref

        params = AsyncParameterClient(node, "lqr_node")
        assert params.wait_for_services(timeout_sec=10)
        bad = call(executor, params.set_parameters([Parameter("options.r_pitch_deg", Parameter.Type.DOUBLE, -1.0)]))
        assert not bad.results[0].successful and "r_pitch_deg" in bad.results[0].reason
        good = call(executor, params.set_parameters([Parameter("options.r_pitch_deg", Parameter.Type.DOUBLE, 10.0)]))
        assert good.results[0].successful, good.results[0].reason
        applied_pub.publish(ifc.flap_to_msg(answers[0], 0))
        state_pub.publish(ifc.state_to_msg(x1, 10_000_000))
        spin_until(executor, lambda: 10_000_000 in answers, 10, "the answer to state 1")
        core2 = lqr_from_options({**options, "r_pitch_deg": 10.0}, context)
        core2.reset(x0, 0.0)
        core2.observe_applied(answers[0])
        assert answers[10_000_000] == core2.update(0.01, x1, ref)
        assert answers[10_000_000] != core.update(0.01, x1, ref)
    assert node_proc.stop() == 0


# --------------------------------------------------------------------------- aeroelastic switch
@pytest.mark.slow
def test_switch_cli_sets_the_mux_parameter_and_refuses_unknown_names(ros_process):
    mux = ros_process("flap_mux", "--ros-args", "-p", "controllers:=[volterra_mpc, lqr]",
                      "-p", "active_controller:=volterra_mpc", name="flap_mux")
    ok = subprocess.run(CLI + ["switch", "lqr", "--timeout", "30"], capture_output=True, text=True, cwd=ROOT)
    assert ok.returncode == 0, ok.stderr
    assert "active controller: lqr" in ok.stdout
    bad = subprocess.run(CLI + ["switch", "pid", "--timeout", "30"], capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and "unknown controller 'pid'" in bad.stderr and "Traceback" not in bad.stderr
    none = subprocess.run(CLI + ["switch", "lqr", "--mux", "no_such_mux", "--timeout", "1"], capture_output=True,
                          text=True, cwd=ROOT)
    assert none.returncode == 1 and "no parameter service of node 'no_such_mux'" in none.stderr
    from rclpy.parameter_client import AsyncParameterClient

    with peer() as (node, executor):
        client = AsyncParameterClient(node, "flap_mux")
        assert client.wait_for_services(timeout_sec=10)
        values = call(executor, client.get_parameters(["active_controller"])).values
        assert values[0].string_value == "lqr"
    assert mux.stop() == 0
    assert "switch refused: unknown controller 'pid'" in mux.output


# --------------------------------------------------------------------------- aeroelastic record
def recorder_has_the_run(states: int, applied: int, timeout: float = 30.0) -> None:
    """Until the recorder's diagnostics count ``states`` states and ``applied`` applied flaps (every 0.2 s)."""
    from diagnostic_msgs.msg import DiagnosticArray

    counts: list[dict] = []
    with peer("recorder_watch") as (node, executor):
        node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS_TOPIC,
                                 lambda m: counts.extend(contract.diagnostic_values(s) for s in m.status
                                                         if s.name == contract.RECORDER_STATUS), ifc.DIAGNOSTICS_QOS)
        applied_key = contract.recorded_count_key(contract.FLAP_APPLIED_TOPIC)
        try:
            spin_until(executor, lambda: counts and counts[-1].get(contract.KEY_STATE_MESSAGES) == str(states) and
                       counts[-1].get(applied_key) == str(applied), timeout,
                       f"the recorder's count of {states} states and {applied} applied flaps")
        except pytest.fail.Exception as exc:
            last = counts[-1] if counts else {}
            pytest.fail(f"{exc}; its last report: {last.get(contract.KEY_STATE_MESSAGES)} states, "
                        f"{last.get(applied_key)} applied flaps")


@pytest.mark.slow
def test_record_cli_records_a_live_stack_and_sigint_closes_the_bag(ros_process, tmp_path):
    bag = tmp_path / "live"
    recorder = subprocess.Popen(CLI + ["record", "--out", str(bag)], cwd=ROOT, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        sim = ros_process("sim_node", "--ros-args", "-p", "timing:=realtime", "-p", "duration_s:=1.0",
                          "-p", "exit_on_finish:=true", "-p", "min_state_subscribers:=1",
                          # the recorder's reader of the applied flap too: it matches on its own, and a run started
                          # before it was (a loaded machine) lost the first samples (the count stayed below 100)
                          "-p", "min_applied_subscribers:=1",
                          "-p", "min_command_publishers:=0", name="sim_node")
        assert sim.wait(60) == 0, sim.output
        recorder_has_the_run(101, 100)
        recorder.send_signal(signal.SIGINT)
        _, err = recorder.communicate(timeout=30)
    finally:
        if recorder.poll() is None:
            recorder.kill()
    assert recorder.returncode == 0, err
    assert "bag closed" in err
    assert (bag / "metadata.yaml").exists()
    data = read_bag(bag)
    assert data.problems == []
    clock = StepClock.from_seconds(0.01)
    states = [clock.step_of(m.message.header.stamp) for m in data.messages if m.topic == contract.STATE_TOPIC]
    assert states == list(range(101))
    applied = [m for m in data.messages if m.topic == contract.FLAP_APPLIED_TOPIC]
    assert len(applied) == 100


# --------------------------------------------------------------------------- aeroelastic replay
@pytest.mark.slow
def test_replay_runs_a_controller_node_against_a_recorded_state_stream(demo_run, ros_process):
    """The LQR of the demo ran in hot standby all along; a fresh lqr_node fed the replayed
    states, applied flaps and reference answers every state exactly as the recorded one did."""
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    bag, _, _ = demo_run
    ros_process("lqr_node", "--ros-args", "-p", f"scenario:={DEMO}", "-p", "scenario_controller:=lqr",
                "-p", "controller_name:=lqr_replay", "-r", "__node:=lqr_replay", "-p",  # fed by the replay's writers
                f"trusted_writers:=[{contract.STATE_TOPIC}={contract.REPLAY_NODE}, "
                f"{contract.FLAP_APPLIED_TOPIC}={contract.REPLAY_NODE}]", name="lqr_replay")
    recorded = {contract.flap_from_msg(m.message).stamp_ns: m.message.position[0]
                for m in read_bag(bag, topics=[contract.controller_cmd_topic("lqr")]).messages}
    answers: dict[int, float] = {}
    clocks: list[int] = []
    with peer() as (node, executor):
        node.create_subscription(JointState, contract.controller_cmd_topic("lqr_replay"),
                                 lambda m: answers.__setitem__(contract.flap_from_msg(m).stamp_ns, m.position[0]),
                                 ifc.reader_qos(ifc.COMMAND_QOS))
        node.create_subscription(Clock, contract.CLOCK_TOPIC, lambda m: clocks.append(contract.stamp_to_ns(m.clock)),
                                 ifc.reader_qos(ifc.CLOCK_QOS))
        spin_until(executor, lambda: node.count_publishers(contract.controller_cmd_topic("lqr_replay")) >= 1 and
                   node.count_subscribers(contract.STATE_TOPIC) >= 1, 30, "lqr_replay")
        replay = subprocess.Popen(CLI + ["replay", str(bag), "--rate", "4", "--prefix", "", "--topics",
                                         contract.STATE_TOPIC, contract.FLAP_APPLIED_TOPIC, contract.PITCH_REF_TOPIC],
                                  cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        spin_until(executor, lambda: replay.poll() is not None and len(answers) >= 1001 and len(clocks) >= 1001,
                   120, "the replay")
        out, err = replay.communicate()
    assert replay.returncode == 0, err
    assert "replayed" in out
    assert sorted(answers) == sorted(recorded) and len(answers) == 1001
    assert max(abs(answers[s] - recorded[s]) for s in recorded) == 0.0
    # /clock is generated from the state stamps when the bag's own /clock is not replayed.
    assert clocks[:3] == [0, 10_000_000, 20_000_000] and len(clocks) == 1001


# --------------------------------------------------------------------------- Ctrl-C of a ROS run
@pytest.mark.slow
def test_ctrl_c_stops_every_node_closes_the_bag_and_reports_what_ran(tmp_path):
    scenario = demo_variant(tmp_path / "long_run.yaml", duration=60.0)
    bag = tmp_path / "bag"
    proc = start_ros_run(scenario, bag)
    wait_for_bag_bytes(bag, proc, 200_000)
    proc.send_signal(signal.SIGINT)  # what Ctrl-C in the terminal does (to the runner)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert (bag / "metadata.yaml").exists()  # the recorder was stopped with SIGINT: a closed bag
    metrics = json.loads(out)
    data = read_bag(bag)
    counts = {name: info.count for name, info in data.topics.items()}
    # An undamaged bag (the analysis may still note that the run did not reach its end).
    assert 0 < metrics["steps"] < 6000 and data.problems == [], (metrics, counts, err)
    assert metrics["status"] == "interrupted"
    assert pids_with(str(scenario)) == []  # no node left behind
