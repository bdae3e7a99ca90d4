"""What makes a node process of the separate-process stack cheaper per step (docs/realtime.md, issue 32).

In process, with real rclpy nodes over DDS and real child processes: a polled subscription (the runner's
streams) is never woken for by an executor and hands over what waits, in order; the runner reads a
serialised message's step and run from its header's bytes, as a full deserialisation would give them; every
node process drops rclpy's default QoS event handlers; the mux runs no wall-clock watchdog timer in lockstep;
``--standby-nice`` renices every thread of the standby's process (nothing else) and gives the controller switched to
the runner's niceness back. The lockstep ROS run's equality with the in-process run is test_stack's.
"""

from __future__ import annotations

import os
import sys
import time

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.event_handler import EventHandler  # noqa: E402 - after the importorskip
from rclpy.serialization import serialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from aeroelastic_control.core import contract  # noqa: E402
from aeroelastic_control.ros import messages as ifc  # noqa: E402
from aeroelastic_control.ros.mux_node import FlapMuxNode  # noqa: E402
from aeroelastic_control.ros.node_main import drop_default_event_handlers  # noqa: E402
from aeroelastic_control.rosrun.plan import NodeProcess, StandbyNice, controller_process  # noqa: E402
from stack_helpers import counted, shutdown_executor  # noqa: E402


def test_a_polled_subscription_is_not_woken_for_and_hands_over_what_waits_in_order(ros_context):
    node = rclpy.create_node("polled", context=ros_context)
    got: list[float] = []
    pub = node.create_publisher(Float64, "/polled", 100)
    poll = ifc.subscribe_polled(node, Float64, "/polled", lambda m: got.append(m.data), rclpy.qos.QoSProfile(depth=100))
    executor = rclpy.executors.SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    deadline = time.monotonic() + 20
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    for k in range(30):
        pub.publish(Float64(data=float(k)))
    assert pub.wait_for_all_acked(rclpy.duration.Duration(seconds=20)), "the samples not all in the reader"
    executor.spin_once(timeout_sec=0.2)  # nothing of the executor's reads it
    assert got == []
    assert poll() == 30 and got == [float(k) for k in range(30)]
    assert poll() == 0
    shutdown_executor(executor)
    node.destroy_node()


def test_the_raw_header_of_a_serialised_joint_state_is_its_stamp_and_frame_id():
    # Checked against the message the bytes were made from (rclpy's own serialisation), for a stamp with both
    # seconds and nanoseconds and frame_ids of several lengths (the CDR string's length word and padding).
    for stamp, frame in ((0, ""), (12_345_678_901, "ab12cd34ef56/0"), (10_000_000, "r/17"), (999_999_999, "x")):
        msg = ifc.state_to_msg([0.001, 0.02, 0.0, 0.1], stamp, frame)
        assert ifc.raw_header(serialize_message(msg)) == (stamp, frame)
    assert ifc.raw_header(b"\x00\x01\x00\x00") == (None, None)  # too short: nothing read


def test_the_default_qos_event_handlers_are_dropped_from_a_node_of_the_stack(ros_context):
    # spin_node does this for every node process: two handlers per publisher and subscription, none left among
    # the node's waitables (what an executor visits at every turn).
    mux = FlapMuxNode(context=ros_context)
    endpoints = len([*mux.publishers, *mux.subscriptions])
    assert sum(isinstance(w, EventHandler) for w in mux.waitables) == 2 * endpoints
    assert drop_default_event_handlers([mux]) == 2 * endpoints
    assert not any(isinstance(w, EventHandler) for w in mux.waitables)
    mux.destroy_node()


@pytest.mark.parametrize("timing, runs", [("lockstep", False), ("realtime", True)])
def test_the_mux_runs_its_wall_clock_watchdog_timer_in_realtime_only(ros_context, timing, runs):
    # In lockstep the watchdog counts steps (MuxCore.on_tick does nothing there): no 10 ms timer from the first
    # state on. Its state callback is called directly (the writer check in front of it is writer_check's).
    mux = FlapMuxNode(context=ros_context, parameter_overrides=[rclpy.parameter.Parameter("timing", value=timing)])
    assert mux._watchdog.is_canceled()
    mux._on_state(ifc.state_to_msg([0.0, 0.01, 0.0, 0.0], 0, contract.sim_frame_id("r1", 0)))
    assert mux.gate.run_id == "r1"  # the state was taken
    assert mux._watchdog.is_canceled() is not runs
    mux.destroy_node()


def nice_of_threads(pid: int) -> set[int]:
    """The niceness of every thread of ``pid`` (field 19 of /proc/PID/task/TID/stat), read independently."""
    out = set()
    for tid in os.listdir(f"/proc/{pid}/task"):
        with open(f"/proc/{pid}/task/{tid}/stat", encoding="ascii") as fh:
            out.add(int(fh.read().rsplit(")", 1)[1].split()[16]))
    return out


@pytest.mark.skipif(os.geteuid() != 0, reason="lowering a niceness back needs the privilege (root here)")
def test_standby_nice_follows_the_controller_in_charge_on_every_thread(tmp_path):
    # Two controller processes, a recorder and a mux, with a second thread each (started after the renice: it
    # inherits the main thread's niceness): the controller in standby at base + 7, the active one, the recorder,
    # the mux and the runner (this process) at base; then a switch the other way round.
    code = "import threading, time; threading.Thread(target=time.sleep, args=(60,)).start(); time.sleep(60)"
    procs = [NodeProcess(name, [sys.executable, "-c", code], str(tmp_path / f"{name}.log"), False, role)
             for name, role in ((controller_process("volterra_mpc"), "controller"),
                                (controller_process("lqr"), "controller"), ("recorder_node", "recorder"),
                                ("flap_mux", "mux"))]
    warnings: list[str] = []
    base = os.getpriority(os.PRIO_PROCESS, 0)
    try:
        for p in procs:
            p.start(dict(os.environ))
        off = StandbyNice(None, procs, warnings.append)  # the default: nothing reniced
        off.follow("lqr")
        assert all(nice_of_threads(p.proc.pid) == {base} for p in procs)
        standby = StandbyNice(7, procs, warnings.append)
        standby.follow("lqr")
        deadline = time.monotonic() + 20
        while any(len(os.listdir(f"/proc/{p.proc.pid}/task")) < 2 for p in procs) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert [nice_of_threads(p.proc.pid) for p in procs] == [{base + 7}, {base}, {base}, {base}]
        standby.follow("volterra_mpc")  # a switch: back to the runner's niceness, the other one down
        assert [nice_of_threads(p.proc.pid) for p in procs] == [{base}, {base + 7}, {base}, {base}]
        assert nice_of_threads(os.getpid()) == {base} and warnings == []
    finally:
        for p in procs:
            p.proc.kill()
            p.finish(time.monotonic() + 5)


def test_the_mux_forwards_a_candidate_waiting_behind_its_state_in_one_callback(ros_context):
    # State k and the candidates answering it both waiting when the mux wakes: the executor's first input callback
    # (the state's) takes the candidates too and forwards the active one's (before: one callback each). A candidate
    # of a writer the mux does not trust, waiting among them, is refused and counted.
    topics = (contract.STATE_TOPIC, contract.controller_cmd_topic("volterra_mpc"), contract.controller_cmd_topic("lqr"))
    mux = FlapMuxNode(context=ros_context, parameter_overrides=[
        rclpy.parameter.Parameter("timing", value="lockstep"), rclpy.parameter.Parameter("run_id", value="r1"),
        rclpy.parameter.Parameter("active_controller", value="volterra_mpc"),
        rclpy.parameter.Parameter("trusted_writers", value=[f"{t}=mux_peer" for t in topics])])
    node = rclpy.create_node("mux_peer", context=ros_context)
    rogue = rclpy.create_node("rogue_controller", context=ros_context)
    pubs = [node.create_publisher(JointState, t, ifc.STATE_QOS if t == contract.STATE_TOPIC else ifc.COMMAND_QOS)
            for t in topics]
    rogue_pub = rogue.create_publisher(JointState, topics[1], ifc.COMMAND_QOS)
    forwarded: list[JointState] = []
    node.create_subscription(JointState, contract.FLAP_CMD_TOPIC, forwarded.append, ifc.COMMAND_QOS)
    executor = rclpy.executors.SingleThreadedExecutor(context=ros_context)
    for n in (mux, node, rogue):
        executor.add_node(n)
    deadline = time.monotonic() + 20
    while min(p.get_subscription_count() for p in (*pubs, rogue_pub)) < 1 or mux.cmd_pub.get_subscription_count() < 1:
        assert time.monotonic() < deadline, "the mux and its peers matched"
        executor.spin_once(timeout_sec=0.02)
    calls: list[str] = []
    for subscription, _ in mux._states + mux._candidates:  # count the executor's calls of the input callbacks
        subscription.callback = counted(subscription.callback, subscription.topic_name, calls)
    frame = contract.sim_frame_id("r1", 0)
    pubs[0].publish(ifc.state_to_msg([0.0, 0.01, 0.0, 0.0], 0, frame))
    rogue_pub.publish(ifc.flap_to_msg(0.3, 0, frame))  # the run's frame_id, not the MPC node's writer
    pubs[1].publish(ifc.flap_to_msg(0.1, 0, frame))
    pubs[2].publish(ifc.flap_to_msg(0.2, 0, frame))
    for pub in (*pubs, rogue_pub):
        assert pub.wait_for_all_acked(rclpy.duration.Duration(seconds=10.0))  # all in the mux's reader histories
    while mux.core.forwarded < 1:
        assert time.monotonic() < deadline, "the forward of step 0"
        executor.spin_once(timeout_sec=0.02)
    assert len(calls) == 1, calls
    assert mux.writers.rejected[topics[1]] == 1
    while not forwarded:
        assert time.monotonic() < deadline, "the forwarded command received"
        executor.spin_once(timeout_sec=0.02)
    assert contract.flap_from_msg(forwarded[0]).value == 0.1  # the MPC's, not the rogue's 0.3
    shutdown_executor(executor)
    for n in (mux, node, rogue):
        n.destroy_node()

