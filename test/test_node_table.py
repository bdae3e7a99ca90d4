"""The node table (core/node_table.py) against the real nodes, and the --ros plan's gates derived from it.

Every node of the table is built in process with rclpy (the classes the executables run), and what it really
publishes and subscribes (topic and type, and the QoS its writers offer) and the parameters it declares are
compared with its table entry: a node that gains a topic or a parameter without the table fails here.
"""

from __future__ import annotations

import os
import socket
from pathlib import Path

import pytest
import rclpy
from rclpy.parameter import Parameter

from aeroelastic_control.core import contract
from aeroelastic_control.core import node_table as nt
from aeroelastic_control.core import wiring
from aeroelastic_control.core.registry import CONTROLLER_TYPES
from aeroelastic_control.rosrun.plan import (NodeProcess, controller_process, gate_parameters, into_container,
                                             plan_nodes, run_members, simulator_process)
from aeroelastic_control.simulation.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SENSED = ROOT / "config" / "scenarios" / "wins_sensor_u12p5.yaml"
DEMO = ROOT / "config" / "scenarios" / "demo_switch.yaml"
ROS_OWN = {"/rosout", "/parameter_events"}
"""What rclpy gives every node (not the stack's)."""
ROS_OWN_PARAMETERS = {"use_sim_time", "start_type_description_service"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def type_name(cls: type) -> str:
    return f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"


def endpoints(endpoints_of_node) -> dict[str, str]:
    return {e.topic_name: type_name(e.msg_type) for e in endpoints_of_node if e.topic_name not in ROS_OWN}


def check_node(node, member: wiring.Member) -> None:
    """``node``'s real publishers, subscriptions and parameters against ``member``'s entry."""
    name = member.entry.role
    assert endpoints(node.publishers) == wiring.topic_types(member, publishes=True), name
    assert endpoints(node.subscriptions) == wiring.topic_types(member), name
    for pub in node.publishers:
        ep = wiring.topics_of(member, member.entry.publishes).get(pub.topic_name)
        if ep is not None:
            spec, qos = getattr(contract, ep.qos), pub.qos_profile
            assert (qos.depth, qos.durability.name.lower(), qos.reliability.name.lower()) == \
                (spec.depth, spec.durability, spec.reliability), (name, pub.topic_name)
    declared = {p for p in node._parameters if p not in ROS_OWN_PARAMETERS and not p.startswith("options.")}
    assert declared == set(member.entry.parameters()), name


def test_every_node_publishes_subscribes_and_declares_what_its_table_entry_says(tmp_path):
    scenario = load_scenario(str(SENSED))
    on_estimate = next(n for n in scenario.controllers if scenario.state_sources.get(n) == "estimate")
    everyone = frozenset({nt.ALWAYS, nt.WITH_SENSOR})
    rclpy.init()
    built = []
    try:
        def build(entry: nt.NodeEntry, *args, **params):
            node = nt.node_class(entry)(*args, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
            built.append(node)
            return node

        sensed = {"scenario": str(SENSED)}
        checks = [
            (build(nt.SIMULATOR, **sensed), wiring.Member("sim_node", nt.SIMULATOR, (), everyone)),
            (build(nt.CONTROLLER, "lqr", "lqr"), 
             wiring.Member("lqr", nt.CONTROLLER, ("lqr",), everyone | {nt.ON_TRUE_STATE})),
            (build(nt.CONTROLLER, scenario.controllers[on_estimate]["type"], on_estimate, controller_name=on_estimate,
                   **sensed), wiring.Member(on_estimate, nt.CONTROLLER, (on_estimate,), everyone | {nt.ON_ESTIMATE})),
            (build(nt.ESTIMATOR, **sensed), wiring.Member("estimator", nt.ESTIMATOR, (), everyone)),
            (build(nt.MUX, controllers=["lqr", "b"]), wiring.Member("mux", nt.MUX, ("lqr", "b"), everyone)),
            (build(nt.RECORDER, output=str(tmp_path / "bag"), expected_controllers=["lqr", "b"]),
             wiring.Member("recorder", nt.RECORDER, ("lqr", "b"), everyone)),
        ]
        for node, member in checks:
            check_node(node, member)
        # The live view: its latched topics from the start, a sample stream only while a client watches it.
        view = build(nt.LIVE_VIEW, port=free_port())
        view_member = wiring.Member("live_view", nt.LIVE_VIEW, (), everyone)
        assert endpoints(view.publishers) == wiring.topic_types(view_member, publishes=True)
        table = wiring.topic_types(view_member)
        assert endpoints(view.subscriptions) == {t: table[t] for t in table if contract.offered_qos(t) ==
                                                 contract.LATCHED_QOS}
        assert set(view._parameters) - ROS_OWN_PARAMETERS == set(nt.LIVE_VIEW.parameters())
        # The runner: with the demo's switch (a lockstep event) it reads the applied flap and the candidates too.
        demo = tuple(load_scenario(str(DEMO)).controllers)
        for overrides, conditions in (([], {nt.ALWAYS, nt.WITH_LOCKSTEP_EVENTS}), (["switches=[]"], {nt.ALWAYS})):
            runner = nt.node_class(nt.RUNNER)(load_scenario(str(DEMO), overrides), "r1")
            built.append(runner)
            member = wiring.Member("r", nt.RUNNER, demo, frozenset(conditions))
            assert endpoints(runner.publishers) == wiring.topic_types(member, publishes=True)
            assert endpoints(runner.subscriptions) == wiring.topic_types(member)
    finally:
        for node in built:
            if hasattr(node, "close"):
                node.close()
            node.destroy_node()
        rclpy.shutdown()


def test_every_executable_module_has_the_main_and_the_class_the_table_names():
    import importlib

    for entry in (*nt.NODES, nt.CONTROLLER, nt.RUNNER):
        module = importlib.import_module(entry.module)
        assert callable(getattr(module, "main", None)) or entry is nt.RUNNER or entry is nt.CONTROLLER, entry.module
        assert callable(nt.node_class(entry)), entry.node_class
    for ctype in CONTROLLER_TYPES.values():
        assert callable(importlib.import_module(ctype.node_module).main)


def test_the_plans_gates_are_the_readers_named_by_hand(tmp_path):
    # An independent count, by hand, from the nodes' docstrings: the demo's two controllers (both on the true
    # state) are read by the mux, the recorder and the runner; the state by both controllers, the mux, the
    # recorder and the runner (the live view is never waited for).
    scenario = load_scenario(str(DEMO))
    members = run_members(scenario)
    sim = next(m for m in members if m.entry is nt.SIMULATOR)
    counts, peers = wiring.gates(sim, members)
    controllers = [controller_process(n) for n in scenario.controllers]
    assert counts == {"min_state_subscribers": 5, "min_applied_subscribers": 4, "min_clock_subscribers": 1,
                      "min_command_publishers": 1}
    assert set(peers) == {*controllers, contract.MUX_NODE, contract.RECORDER_NODE, contract.RUNNER_NODE}
    first = next(m for m in members if m.entry is nt.CONTROLLER)
    assert gate_parameters(first, members) == {
        "min_command_subscribers": 3, "peer_nodes": [contract.RECORDER_NODE, contract.MUX_NODE, contract.RUNNER_NODE]}
    # Without timed events the runner reads neither the applied flap nor the candidates (only the states).
    members = run_members(load_scenario(str(DEMO), ["switches=[]"]))
    sim = next(m for m in members if m.entry is nt.SIMULATOR)
    assert wiring.gates(sim, members)[0] == {"min_state_subscribers": 5, "min_applied_subscribers": 3,
                                             "min_clock_subscribers": 1, "min_command_publishers": 1}
    first = next(m for m in members if m.entry is nt.CONTROLLER)
    assert gate_parameters(first, members) == {
        "min_command_subscribers": 2, "peer_nodes": [contract.RECORDER_NODE, contract.MUX_NODE]}


def test_the_simulator_has_its_role_in_the_plan_separate_and_composed(tmp_path):
    scenario = load_scenario(str(DEMO))
    procs = plan_nodes(scenario, str(DEMO), [], str(tmp_path / "bag"), str(tmp_path), "r1", live_port=8765)
    assert simulator_process(procs).name == contract.SIM_NODE and procs[-1].name == contract.SIM_NODE
    # Not by its place: a plan in another order still finds it.
    shuffled = [procs[-1], *procs[:-1]]
    assert simulator_process(shuffled) is procs[-1]
    container = into_container(procs, str(tmp_path))
    assert simulator_process(container).name == contract.STACK_CONTAINER
    assert {p.role for p in procs} == {"recorder", "controller", "mux", "live_view", "simulator"}
    assert isinstance(procs[0], NodeProcess) and os.path.basename(procs[0].log_path) == "recorder_node.log"
