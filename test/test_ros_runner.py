"""The runner's own node (aeroelastic_control.rosrun.runner.RunnerNode), in this process with real rclpy nodes.

The end-to-end behaviour of ``aeroelastic run --ros`` is in test_stack, test_reliability_*; the start-up gates
are in test_readers_gate.
"""

from __future__ import annotations

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState

from aeroelastic_control.ros import messages as ifc
from aeroelastic_control.core import contract
from aeroelastic_control.rosrun.runner import RunnerNode
from aeroelastic_control.simulation.scenario import load_scenario

from stack_helpers import DEMO, spin_until


def test_a_recorder_short_of_states_at_the_end_is_a_warning_naming_the_counts():
    # A bag that lost the run's last states (a stream stalled behind a lost sample, its writer gone) and the
    # simulator's reports with them reads as a shorter completed run: the runner, which saw every state,
    # says so. The recorder here reports 3 of the 5 states this runner received; its counts do not move.
    scenario = load_scenario(str(DEMO))
    warnings: list[str] = []
    rclpy.init()
    try:
        runner = RunnerNode(scenario, "r1", warn=warnings.append)
        peer = rclpy.create_node("recorder_peer")
        states = peer.create_publisher(JointState, contract.STATE_TOPIC, ifc.STATE_QOS)
        diagnostics = peer.create_publisher(DiagnosticArray, contract.DIAGNOSTICS_TOPIC, ifc.DIAGNOSTICS_QOS)
        executor = runner  # its spin_once spins the global executor, the runner in it, and takes the polled streams
        readers = [s for s in runner.subscriptions
                   if s.topic_name in (contract.STATE_TOPIC, contract.DIAGNOSTICS_TOPIC)]
        assert len(readers) == 2, [s.topic_name for s in runner.subscriptions]
        # Both sides of each match: the peer's writers see the runner's readers, and the runner's readers
        # see the peer's writers (a reliable sample sent before the reader matched may wait a heartbeat).
        spin_until(executor, lambda: states.get_subscription_count() >= 1 and
                   diagnostics.get_subscription_count() >= 1 and
                   all(s.get_publisher_count() >= 1 for s in readers), 30.0, "the runner's readers matched")
        for k in range(5):
            states.publish(ifc.state_to_msg(scenario.initial_state, runner.clock.ns(k),
                                            contract.sim_frame_id("r1", 0)))
        report = ifc.diagnostic_status(contract.RECORDER_STATUS, "recording",
                                       {contract.KEY_STATE_MESSAGES: 3})
        diagnostics.publish(ifc.diagnostic_array([report], 0))
        spin_until(executor, lambda: runner.states_seen == 5 and runner.recorded_states == 3, 10.0,
                   "the states and the recorder's report")
        runner.wait_for_recorder(0.3)
        assert warnings == ["the recorder has 3 of the 5 states this runner received (its counts stopped "
                            "moving for 0.3 s): the bag ends early"]
        peer.destroy_node()
        runner.destroy_node()
    finally:
        rclpy.shutdown()
