"""The readers gate of the nodes that answer states (aeroelastic_control.ros.readers_gate): their ``~/ready``
service and the runner's wait for it, in this process with real rclpy nodes."""

from __future__ import annotations

import time

import pytest
import rclpy
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from aeroelastic_control.ros import messages as ifc
from aeroelastic_control.ros.controller_node import ControllerNode
from aeroelastic_control.core import contract
from aeroelastic_control.ros.readers_gate import RetryTimer
from aeroelastic_control.rosrun.runner import RunFailed, RunnerNode
from aeroelastic_control.rosrun.plan import controller_process
from aeroelastic_control.simulation.scenario import load_scenario

from stack_helpers import DEMO, controller_node_with_peer, shutdown_executor, spin_until


def test_ready_says_whether_the_answers_readers_are_matched_and_a_waiting_state_is_answered_at_once():
    # The runner releases state 0 only when every controller's ~/ready says success (its own, DDS-side view
    # of its command readers can lag the graph by a second). A state that came before the readers were
    # matched is answered at the first tick after they are: with applied_wait_s at 60 s, waiting for that
    # would fail this test.
    scenario = load_scenario(str(DEMO))
    with controller_node_with_peer(Parameter("peer_nodes", value=["controller_test_peer"]),
                            Parameter("applied_wait_s", value=60.0)) as (node, peer, executor):
        ready = peer.create_client(Trigger, contract.service_name(node.get_name(), contract.READY_SERVICE))
        state_pub = peer.create_publisher(JointState, contract.STATE_TOPIC, ifc.STATE_QOS)
        spin_until(executor, lambda: ready.service_is_ready() and state_pub.get_subscription_count() >= 1, 30.0,
                   "the node's ready service and state reader")

        def ask() -> Trigger.Response:
            future = ready.call_async(Trigger.Request())
            spin_until(executor, future.done, 30.0, "the ready service's answer")
            return future.result()

        reply = ask()
        assert not reply.success
        assert reply.message == "waiting for readers of /controllers/volterra_mpc/flap_cmd: 0 of 1 matched"
        assert not node._retry.running  # nothing to answer: no timer, the node blocks in its executor
        state_pub.publish(ifc.state_to_msg(scenario.initial_state, 0, contract.sim_frame_id("r1", 0)))
        deadline = time.monotonic() + 0.3
        while time.monotonic() < deadline:  # the state arrives and waits: nobody would get its answer
            executor.spin_once(timeout_sec=0.02)
        assert node._retry.running  # retried every 10 ms while it waits
        answers: list[JointState] = []
        peer.create_subscription(JointState, contract.controller_cmd_topic("volterra_mpc"), answers.append,
                                 ifc.COMMAND_QOS)
        spin_until(executor, lambda: answers, 10.0, "the answer to the waiting state 0")
        assert contract.flap_from_msg(answers[0]).stamp_ns == 0
        assert not node._retry.running  # answered: nothing waits, the timer is off again
        reply = ask()
        assert reply.success and reply.message == "ready"


def test_the_runner_waits_for_every_controller_to_say_ready():
    # The runner's node spins with rclpy's global executor (the default context), as in a run.
    rclpy.init()
    try:
        runner = RunnerNode(load_scenario(str(DEMO)), "r1")
        name = controller_process("volterra_mpc")
        mpc = ControllerNode("volterra_mpc", "volterra_mpc", cli_args=["--ros-args", "-r", f"__node:={name}"],
                             parameter_overrides=[Parameter("scenario", value=str(DEMO)),
                                                  Parameter("run_id", value="r1"),
                                                  Parameter("peer_nodes", value=["nobody"])])
        rclpy.get_global_executor().add_node(mpc)
        ready = runner._ready_asks[name][0]
        deadline = time.monotonic() + 30.0
        while not ready.service_is_ready() and time.monotonic() < deadline:
            runner.spin_once(0.02)
        # Its readers ("nobody") never come: asked and asked again, it stays on the list, and so does the LQR,
        # which has no node at all; the wait for the start names them.
        for _ in range(30):
            missing = runner.not_ready()
            runner.spin_once(0.02)
        assert missing == [f"{name} (its readers)", f"{controller_process('lqr')} (its readers)"]
        with pytest.raises(RunFailed, match=rf"nodes not ready after 0.5 s: {name} \(its readers\), "):
            runner.wait_until_ready(["volterra_mpc", "lqr"], 0.5, [])
        # Needing no reader, it is ready at once.
        mpc.set_parameters([Parameter("min_command_subscribers", value=0)])
        deadline = time.monotonic() + 10.0
        while f"{name} (its readers)" in runner.not_ready() and time.monotonic() < deadline:
            runner.spin_once(0.02)
        assert runner.not_ready() == [f"{controller_process('lqr')} (its readers)"]
        rclpy.get_global_executor().remove_node(mpc)
        mpc.destroy_node()
        runner.destroy_node()
    finally:
        rclpy.shutdown()


def test_the_runner_releases_state_0_only_once_the_graph_has_settled():
    # The simulator's node appears 0.6 s in, with a topic (as a simulator let through its start gate): the
    # wait does not end in the 0.4 s quiet before it, and ends 0.4 s after the graph last changed.
    from std_msgs.msg import Float64

    rclpy.init()
    try:
        runner = RunnerNode(load_scenario(str(DEMO)), "r1")
        made: list[float] = []
        joiner: list = []

        def join() -> None:
            if not made:
                joiner.append(rclpy.create_node(contract.SIM_NODE))
                joiner[0].create_publisher(Float64, "/late_topic", 10)
                made.append(time.monotonic())

        runner.create_timer(0.6, join)
        start = time.monotonic()
        runner.wait_graph_settled(0.4, 10.0)
        end = time.monotonic()
        assert made and made[0] - start >= 0.59
        assert "/late_topic" in dict(runner.get_topic_names_and_types())
        assert end - made[0] >= 0.4 - 0.06  # quiet for 0.4 s after the change (the poll is every 50 ms)
        joiner[0].destroy_node()
        runner.destroy_node()
    finally:
        rclpy.shutdown()


def test_a_retry_timer_runs_only_while_something_waits():
    # A node at real-time priority must block in its executor when it has nothing to do: the retry timer's
    # calls, counted over real spins, stop when nothing waits and start again when something does.
    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("retry_timer_test", context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    waiting, calls = [False], []
    try:
        executor.add_node(node)
        retry = RetryTimer(node, 0.01, lambda: calls.append(time.monotonic()), lambda: waiting[0])

        def spin(seconds: float) -> int:
            before, deadline = len(calls), time.monotonic() + seconds
            while time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.02)
            return len(calls) - before

        assert spin(0.3) == 0 and not retry.running  # created off
        retry.update()
        assert spin(0.3) == 0  # still nothing waits
        waiting[0] = True
        retry.update()
        assert retry.running and spin(0.3) >= 3  # 10 ms period: 30 due, 3 even on a loaded machine
        waiting[0] = False
        spin(0.05)  # the next call sees nothing waiting and turns the timer off
        assert not retry.running and spin(0.3) == 0
    finally:
        shutdown_executor(executor)
        node.destroy_node()
        rclpy.shutdown(context=context)
