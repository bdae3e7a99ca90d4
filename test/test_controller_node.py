"""The controller node (aeroelastic_control.ros.controller_node), run in this process with a real rclpy peer."""

from __future__ import annotations

import math

from sensor_msgs.msg import JointState

from aeroelastic_control.ros import messages as ifc
from aeroelastic_control.core import contract
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.scenario import load_scenario

from stack_helpers import DEMO, mpc_node_with_peer, spin_until


def test_state_0_before_any_reference_is_answered_with_the_scenarios_reference_at_t0():
    # The runner publishes the reference at start (latched), but on DDS it can reach a controller after
    # the simulator's first states (it did in a composed run: the MPC answered states 0-2 for a reference
    # of 0, and the run left the in-process one). With no /aeroelastic/pitch_ref at all, the node must
    # answer state 0 as the in-process runner does: with the scenario's reference at t = 0 (1 deg here).
    scenario = load_scenario(str(DEMO))
    assert scenario.reference_at(0.0) == math.radians(1.0) and scenario.active == "volterra_mpc"
    expected = run_in_process(scenario).command[0]
    with mpc_node_with_peer() as (node, peer, executor):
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

