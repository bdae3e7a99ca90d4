"""The controller node (aeroelastic_control.ros.controller_node), run in this process with a real rclpy peer."""

from __future__ import annotations

import math

from rclpy.duration import Duration
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from aeroelastic_control.ros import messages as ifc
from aeroelastic_control.core import contract
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.scenario import load_scenario

from stack_helpers import DEMO, controller_node_with_peer, counted, spin_until


def test_state_0_before_any_reference_is_answered_with_the_scenarios_reference_at_t0():
    # The runner publishes the reference at start (latched), but on DDS it can reach a controller after
    # the simulator's first states (it did in a composed run: the MPC answered states 0-2 for a reference
    # of 0, and the run left the in-process one). With no /aeroelastic/pitch_ref at all, the node must
    # answer state 0 as the in-process runner does: with the scenario's reference at t = 0 (1 deg here).
    scenario = load_scenario(str(DEMO))
    assert scenario.reference_at(0.0) == math.radians(1.0) and scenario.active == "volterra_mpc"
    expected = run_in_process(scenario).command[0]
    with controller_node_with_peer() as (node, peer, executor):
        answers: list[JointState] = []
        peer.create_subscription(JointState, contract.controller_cmd_topic("volterra_mpc"), answers.append,
                                 ifc.COMMAND_QOS)
        state_pub = peer.create_publisher(JointState, contract.STATE_TOPIC, ifc.STATE_QOS)
        spin_until(executor, lambda: state_pub.get_subscription_count() >= 1 and
                   node.cmd_pub.get_subscription_count() >= 1, 30.0, "the node and its peer matched")
        state_pub.publish(ifc.state_to_msg(scenario.initial_state, 0, contract.sim_frame_id("r1", 0)))
        spin_until(executor, lambda: answers, 30.0, "the answer to state 0")
        answer = contract.flap_from_msg(answers[0])
        assert answer.ok and answer.stamp_ns == 0
        # The same code on the same state and reference: equal to the last bit (with a reference of 0 it is
        # 7e-5 deg off, within OSQP's tolerance of the bound, and the closed loop then drifts apart).
        assert answer.value == expected



PEERS = DEMO.parent / "peers_u6_switch.yaml"


def test_a_lagging_standby_answers_each_state_with_its_steps_reference_not_a_later_one():
    # A hot standby behind the loop has states k.. queued when the runner publishes the reference of a later step
    # (the every-peer ROS run: DeePC answered states 105-149 with the 1 deg of step 150, and its warm starts left
    # the in-process run's). Here the reference of step 150 arrives before states 0-3: the node must answer them
    # with the scenario's reference of their steps (0), as the same controller does in process; a value the
    # scenario never gives (0.5 deg) overrides the scenario's from then on.
    scenario = load_scenario(str(PEERS))
    assert scenario.reference_at_step(3) == 0.0 and scenario.reference_at_step(150) == math.radians(1.0)
    x = [0.0, math.radians(5.0), 0.0, 0.0]
    applied = [0.01, -0.02, 0.03]
    core = scenario.build_controller("subspace")
    core.reset(x, 0.0)
    expected = []
    for k, ref in enumerate([0.0, 0.0, 0.0, 0.0, math.radians(0.5)]):
        expected.append(core.update(k * 0.01, x, ref))
        if k < len(applied):
            core.observe_applied(applied[k])
        else:
            core.observe_applied(expected[-1])
    with controller_node_with_peer(ctype="peer_mpc", name="subspace", scenario=PEERS,
                            trusted=(contract.STATE_TOPIC, contract.FLAP_APPLIED_TOPIC)) as (node, peer, executor):
        answers: list[JointState] = []
        peer.create_subscription(JointState, contract.controller_cmd_topic("subspace"), answers.append,
                                 ifc.COMMAND_QOS)
        state_pub = peer.create_publisher(JointState, contract.STATE_TOPIC, ifc.STATE_QOS)
        applied_pub = peer.create_publisher(JointState, contract.FLAP_APPLIED_TOPIC, ifc.STATE_QOS)
        ref_pub = peer.create_publisher(Float64, contract.PITCH_REF_TOPIC, ifc.LATCHED_QOS)
        spin_until(executor, lambda: state_pub.get_subscription_count() >= 1 and ref_pub.get_subscription_count() >= 1
                   and node.cmd_pub.get_subscription_count() >= 1, 30.0, "the node and its peer matched")
        frame = contract.sim_frame_id("r1", 0)
        ref_pub.publish(ifc.pitch_ref_msg(math.radians(1.0)))  # step 150's, before the states of steps 0-3
        assert ref_pub.wait_for_all_acked(Duration(seconds=10.0))  # in the node's reader history: then taken
        for _ in range(20):
            executor.spin_once(timeout_sec=0.01)
        assert node.references.override is None  # a value the scenario gives: no override
        for k in range(4):
            state_pub.publish(ifc.state_to_msg(x, k * 10_000_000, frame))
            if k < len(applied):
                applied_pub.publish(ifc.flap_to_msg(applied[k], k * 10_000_000, frame))
        spin_until(executor, lambda: len(answers) >= 4, 30.0, "the answers to states 0-3")
        assert [contract.flap_from_msg(a).value for a in answers[:4]] == expected[:4]
        ref_pub.publish(ifc.pitch_ref_msg(math.radians(0.5)))
        spin_until(executor, lambda: node.references.override is not None, 30.0, "the override taken")
        applied_pub.publish(ifc.flap_to_msg(expected[3], 3 * 10_000_000, frame))
        state_pub.publish(ifc.state_to_msg(x, 4 * 10_000_000, frame))
        spin_until(executor, lambda: len(answers) >= 5, 30.0, "the answer to state 4")
        assert contract.flap_from_msg(answers[4]).value == expected[4]


def test_a_state_whose_applied_flap_waits_behind_it_is_answered_in_one_callback_and_a_strays_is_refused():
    # The simulator publishes state k and the flap applied over step k-1 back to back; state k is answered only with
    # both. Both already waiting when the node wakes: the executor's first input callback takes the other too and
    # answers (before: one callback each, the answer in the second). An applied flap of a writer the node does not
    # trust, waiting among them, is still refused and counted.
    with controller_node_with_peer(ctype="lqr", name="lqr",
                                   trusted=(contract.STATE_TOPIC, contract.FLAP_APPLIED_TOPIC)) as (node, peer, executor):
        answers: list[JointState] = []
        peer.create_subscription(JointState, contract.controller_cmd_topic("lqr"), answers.append, ifc.COMMAND_QOS)
        state_pub = peer.create_publisher(JointState, contract.STATE_TOPIC, ifc.STATE_QOS)
        applied_pub = peer.create_publisher(JointState, contract.FLAP_APPLIED_TOPIC, ifc.STATE_QOS)
        rogue = rclpy_node(peer, "rogue_sim")
        rogue_pub = rogue.create_publisher(JointState, contract.FLAP_APPLIED_TOPIC, ifc.STATE_QOS)
        spin_until(executor, lambda: min(p.get_subscription_count() for p in (state_pub, applied_pub, rogue_pub)) >= 1
                   and node.cmd_pub.get_subscription_count() >= 1, 30.0, "the node and its peers matched")
        calls: list[str] = []
        for subscription, _ in node._inputs:  # count the executor's calls of the input callbacks
            subscription.callback = counted(subscription.callback, subscription.topic_name, calls)
        frame = contract.sim_frame_id("r1", 0)
        x = [0.0, math.radians(2.0), 0.0, 0.0]
        state_pub.publish(ifc.state_to_msg(x, 0, frame))
        spin_until(executor, lambda: answers, 30.0, "the answer to state 0")
        calls.clear()
        state_pub.publish(ifc.state_to_msg(x, 10_000_000, frame))
        rogue_pub.publish(ifc.flap_to_msg(0.3, 0, frame))  # the run's frame_id, but not the simulator's writer
        applied_pub.publish(ifc.flap_to_msg(contract.flap_from_msg(answers[0]).value, 0, frame))
        for pub in (state_pub, rogue_pub, applied_pub):
            assert pub.wait_for_all_acked(Duration(seconds=10.0))  # all three in the node's reader histories
        spin_until(executor, lambda: node.core.steps == 2, 30.0, "the answer to state 1")
        assert len(calls) == 1, calls
        assert node.writers.rejected[contract.FLAP_APPLIED_TOPIC] == 1 and node.rejected == 1
        spin_until(executor, lambda: len(answers) == 2, 30.0, "the answer to state 1 received")
        assert contract.flap_from_msg(answers[1]).stamp_ns == 10_000_000


def rclpy_node(peer, name: str):
    """Another node in ``peer``'s context (destroyed with the context)."""
    import rclpy

    return rclpy.create_node(name, context=peer.context)

