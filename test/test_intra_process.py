"""Intra-process delivery between the nodes of a container (aeroelastic_control.ros.intra_process).

Real rclpy nodes on a real executor. The end-to-end check runs in a fresh interpreter (Fast DDS reads its
participant profile once per process, when the first participant is made, so a test process that already
made one could not check it): every message is delivered exactly once, in order, without the DDS copy a
participant that matched its own endpoints would add; raw subscriptions get the serialised message;
matched counts add the local endpoints; a process outside the container still gets everything over DDS.
The order rules (same turn, outside first, answer path first) and the drain's budget (with a clock the test
moves) are checked in process, where the publishers offer best-effort QoS to reliable subscriptions so that
DDS does not deliver them too.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from std_msgs.msg import Float64  # noqa: E402 - after the importorskip

from aeroelastic_control.ros.intra_process import DRAIN_BUDGET_S, IntraProcessBus  # noqa: E402
from stack_helpers import shutdown_executor

ROOT = Path(__file__).resolve().parents[1]

PING_PONG = textwrap.dedent("""
    import json, sys, time
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Float64
    from aeroelastic_control.ros.dds_profile import prepare
    from aeroelastic_control.ros.intra_process import IntraProcessBus

    n, outside = int(sys.argv[1]), int(sys.argv[2])
    profile, why_not = prepare(rclpy.utilities.get_rmw_implementation_identifier(), ignore_local_endpoints=True)
    rclpy.init()
    ping, pong = rclpy.create_node("ping"), rclpy.create_node("pong")
    got = {"pong": [], "ping": [], "raw": [], "depth": 0, "deepest": 0}

    def nested(name, value):
        got["depth"] += 1
        got["deepest"] = max(got["deepest"], got["depth"])
        got[name].append(value)
        if name == "pong":
            pong_pub.publish(Float64(data=value))   # answered from inside a delivery
        got["depth"] -= 1

    ping_pub = ping.create_publisher(Float64, "/ping", 10)
    ping.create_subscription(Float64, "/pong", lambda m: nested("ping", m.data), 10)
    pong_pub = pong.create_publisher(Float64, "/pong", 100)
    pong.create_subscription(Float64, "/ping", lambda m: nested("pong", m.data), 10)
    pong.create_subscription(Float64, "/ping", lambda b: got["raw"].append(deserialize_message(b, Float64).data),
                             10, raw=True)
    bus = IntraProcessBus([ping, pong])
    counts = {"ping_subscribers": ping_pub.get_subscription_count(),
              "pong_publishers": next(ping.subscriptions).get_publisher_count()}
    executor = SingleThreadedExecutor()
    executor.add_node(ping)
    executor.add_node(pong)
    t0 = time.monotonic()   # DDS matching of the outside listener
    while pong_pub.get_subscription_count() < 1 + outside and time.monotonic() - t0 < 20:
        executor.spin_once(0.05)
    for k in range(n):  # the last one published serialised, as rclpy allows
        ping_pub.publish(Float64(data=float(k)) if k < n - 1 else serialize_message(Float64(data=float(k))))
    t0 = time.monotonic()
    while time.monotonic() - t0 < 1.5:
        executor.spin_once(0.05)
    print(json.dumps(dict(got, counts=counts, topics=bus.topics, why_not=why_not, delivered=bus.delivered)))
""")

LISTENER = textwrap.dedent("""
    import sys, time
    import rclpy
    from std_msgs.msg import Float64
    rclpy.init()
    node = rclpy.create_node("outside")
    got = []
    node.create_subscription(Float64, "/pong", lambda m: got.append(m.data), 100)
    t0 = time.monotonic()
    while time.monotonic() - t0 < float(sys.argv[1]) and len(got) < int(sys.argv[2]):
        rclpy.spin_once(node, timeout_sec=0.05)
    print(len(got), sorted(got) == [float(k) for k in range(int(sys.argv[2]))])
""")


def python(script: str, *args: str, env: dict | None = None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", script, *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


def test_every_message_once_in_order_and_an_outside_process_gets_them_too():
    n = 50
    outside = python(LISTENER, "20", str(n))
    proc = python(PING_PONG, str(n), "1")
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    got = json.loads(out)
    assert got["why_not"] == "" and got["topics"] == ["/ping", "/pong"]
    values = [float(k) for k in range(n)]
    # Exactly once each, in order: no DDS copy of a local message besides the bus's (the participant
    # ignores its own endpoints), nothing lost.
    assert got["pong"] == values and got["ping"] == values
    assert got["raw"] == values  # a raw subscription gets the serialised message
    assert got["delivered"] == 3 * n
    # An answer published inside a delivery is queued, not delivered inside it.
    assert got["deepest"] == 1
    # Matched counts add the local endpoints (DDS matches none of them here, and the outside listener
    # publishes nothing).
    assert got["counts"]["ping_subscribers"] == 2       # pong's two /ping subscriptions
    assert got["counts"]["pong_publishers"] == 1        # pong's /pong publisher
    count, in_order = outside.communicate(timeout=60)[0].split()
    assert int(count) == n and in_order == "True"   # over DDS, from the container's publisher


BEST_EFFORT = rclpy.qos.QoSProfile(depth=10, reliability=rclpy.qos.ReliabilityPolicy.BEST_EFFORT)
"""For the publishers of the in-process tests: a reliable subscription does not match it on DDS (incompatible
QoS), so only the bus delivers (this test process's participant matches its own endpoints)."""


def test_a_drain_stops_after_its_budget_and_comes_back(ros_context):
    # In process: the clock moves 0.6 of the budget per delivery, so a drain delivers two messages, leaves
    # the rest queued and triggers the guard condition again.
    now = [0.0]
    node_a, node_b = rclpy.create_node("budget_a", context=ros_context), \
        rclpy.create_node("budget_b", context=ros_context)
    got: list[float] = []

    def on(msg: Float64) -> None:
        got.append(msg.data)
        now[0] += 0.6 * DRAIN_BUDGET_S

    pub = node_a.create_publisher(Float64, "/budget", BEST_EFFORT)
    node_b.create_subscription(Float64, "/budget", on, 10)
    bus = IntraProcessBus([node_a, node_b], clock=lambda: now[0])
    for k in range(5):
        pub.publish(Float64(data=float(k)))
    assert bus.pending == 5 and got == []
    bus.drain()
    assert got == [0.0, 1.0] and bus.pending == 3
    bus.drain()
    bus.drain()
    assert got == [0.0, 1.0, 2.0, 3.0, 4.0] and bus.pending == 0
    node_a.destroy_node()
    node_b.destroy_node()


def test_what_a_timer_publishes_is_delivered_in_the_same_turn_of_the_executor(ros_context):
    # The simulator's tick publishes the state; the controllers must get it as soon as the tick returns,
    # not one turn of the executor (a rebuilt wait set) later through the guard condition.
    node_a, node_b = rclpy.create_node("turn_a", context=ros_context), rclpy.create_node("turn_b", context=ros_context)
    turn, fired, got = [0], [], []
    pub = node_a.create_publisher(Float64, "/turn", BEST_EFFORT)

    def tick() -> None:
        fired.append(turn[0])
        pub.publish(Float64(data=1.0))

    timer = node_a.create_timer(0.01, tick)
    node_b.create_subscription(Float64, "/turn", lambda m: got.append(turn[0]), 10)
    bus = IntraProcessBus([node_a, node_b])
    executor = rclpy.executors.SingleThreadedExecutor(context=ros_context)
    executor.add_node(node_a)
    executor.add_node(node_b)
    while not got and turn[0] < 500:
        executor.spin_once(timeout_sec=1.0)
        turn[0] += 1
    timer.cancel()
    assert got[:1] == fired[:1] and bus.pending == 0  # received in the turn that ran the timer
    shutdown_executor(executor)
    node_a.destroy_node()
    node_b.destroy_node()


def delivered(pub, sub, msg, timeout: float = 20.0) -> None:
    """Publish ``msg`` on the reliable ``pub`` once it and ``sub`` have matched each other, and return when
    ``sub``'s reader has acknowledged it (it is in the reader, not yet taken: nothing here spins)."""
    deadline = time.monotonic() + timeout
    while pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1:
        if time.monotonic() > deadline:
            pytest.fail(f"{pub.topic_name}: writer and reader not matched within {timeout} s")
        time.sleep(0.01)
    pub.publish(msg)
    assert pub.wait_for_all_acked(rclpy.duration.Duration(seconds=timeout)), \
        f"{pub.topic_name}: the sample not acknowledged by the reader within {timeout} s"


def test_a_message_from_outside_already_waiting_comes_before_what_a_callback_publishes(ros_context):
    # The runner publishes a new reference, then resumes the simulator, whose state must reach the
    # controller after that reference: the order of arrival, as on DDS alone. Here the callback that
    # publishes the state is a timer of the node with the reference's subscription (rclpy runs a node's
    # timers before its subscriptions), so without that rule the state would come first.
    outside = rclpy.create_node("order_outside", context=ros_context)  # not on the bus: DDS
    node_a = rclpy.create_node("order_a", context=ros_context)
    node_b = rclpy.create_node("order_b", context=ros_context)
    log: list[str] = []
    armed = [False]
    state_pub = node_a.create_publisher(Float64, "/order_state", BEST_EFFORT)
    ref_pub = outside.create_publisher(Float64, "/order_ref", 10)

    def resume() -> None:
        if armed[0]:
            armed[0] = False
            state_pub.publish(Float64())

    node_b.create_timer(0.01, resume)
    ref_sub = node_b.create_subscription(Float64, "/order_ref", lambda m: log.append("ref"), 10)
    node_b.create_subscription(Float64, "/order_state", lambda m: log.append("state"), 10)
    IntraProcessBus([node_a, node_b])
    executor = rclpy.executors.SingleThreadedExecutor(context=ros_context)
    executor.add_node(node_a)
    executor.add_node(node_b)
    delivered(ref_pub, ref_sub, Float64(data=1.0))  # in node_b's reader, not taken yet (nothing spins)
    armed[0] = True
    for _ in range(100):
        executor.spin_once(timeout_sec=0.05)
        if "state" in log:
            break
    assert log == ["ref", "state"]
    shutdown_executor(executor)
    for node in (outside, node_a, node_b):
        node.destroy_node()


def test_the_answer_path_goes_first(ros_context):
    # A state for two controllers (one slow, in hot standby); the fast one's answer reaches the mux
    # before the slow one takes the state: the `first` topics are delivered before anything queued.
    nodes = [rclpy.create_node(f"first_{k}", context=ros_context) for k in range(3)]
    log: list[str] = []
    state_pub = nodes[0].create_publisher(Float64, "/first_state", BEST_EFFORT)
    answer_pub = nodes[1].create_publisher(Float64, "/first_answer", BEST_EFFORT)
    nodes[1].create_subscription(Float64, "/first_state",
                                 lambda m: (log.append("fast"), answer_pub.publish(Float64())), 10)
    nodes[2].create_subscription(Float64, "/first_state", lambda m: log.append("standby"), 10)
    nodes[0].create_subscription(Float64, "/first_answer", lambda m: log.append("mux"), 10)
    bus = IntraProcessBus(nodes, first=lambda topic: topic == "/first_answer")
    state_pub.publish(Float64())
    bus.drain()
    assert log == ["fast", "mux", "standby"]
    for node in nodes:
        node.destroy_node()


def test_a_draining_subscription_takes_a_burst_in_one_turn(ros_context):
    # interfaces.subscribe_draining (the recorder's and the runner's readers): 30 messages waiting, one
    # turn of the executor handles them all, in order.
    from aeroelastic_control.ros.messages import subscribe_draining

    node = rclpy.create_node("draining", context=ros_context)
    got: list[float] = []
    pub = node.create_publisher(Float64, "/burst", 100)
    sub = subscribe_draining(node, Float64, "/burst", lambda m: got.append(m.data),
                             rclpy.qos.QoSProfile(depth=100))
    executor = rclpy.executors.SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    delivered(pub, sub, Float64(data=0.0))
    for k in range(1, 30):
        pub.publish(Float64(data=float(k)))
    assert pub.wait_for_all_acked(rclpy.duration.Duration(seconds=20)), "the burst not all in the reader"
    executor.spin_once(timeout_sec=1.0)
    assert got == [float(k) for k in range(30)]
    shutdown_executor(executor)
    node.destroy_node()


def test_a_callback_taking_the_message_info_gets_the_writers_gid_local_or_from_outside(ros_context):
    # The loop's nodes check each sample's writer by its GID (writer_check): a local delivery carries the GID
    # of the publisher that sent it, as the graph lists it (what a reader in another process gets from DDS),
    # and one from outside the MessageInfo DDS gave; a one-parameter callback still gets the message alone.
    outside = rclpy.create_node("gid_outside", context=ros_context)  # not on the bus: DDS
    node_a, node_b = rclpy.create_node("gid_a", context=ros_context), rclpy.create_node("gid_b", context=ros_context)
    got: list[tuple[str, bytes | None]] = []
    plain: list[float] = []
    local_pub = node_a.create_publisher(Float64, "/gid_topic", BEST_EFFORT)
    outside_pub = outside.create_publisher(Float64, "/gid_topic", 10)
    node_b.create_subscription(Float64, "/gid_topic", lambda m, info: got.append(
        (m.data, bytes(info["publisher_gid"]["data"]) if info["publisher_gid"] else None)), 10)
    node_b.create_subscription(Float64, "/gid_topic", lambda m: plain.append(m.data), 10)
    IntraProcessBus([node_a, node_b])
    gids = {i.node_name: bytes(i.endpoint_gid) for i in node_b.get_publishers_info_by_topic("/gid_topic")}
    executor = rclpy.executors.SingleThreadedExecutor(context=ros_context)
    executor.add_node(node_a)
    executor.add_node(node_b)
    deadline = time.monotonic() + 20.0
    while outside_pub.get_subscription_count() < 2 and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    outside_pub.publish(Float64(data=2.0))
    local_pub.publish(Float64(data=1.0))
    deadline = time.monotonic() + 10.0
    while len(got) < 2 and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    assert sorted(got) == [(1.0, gids["gid_a"]), (2.0, gids["gid_outside"])] and gids["gid_a"] != gids["gid_outside"]
    assert sorted(plain) == [1.0, 2.0]
    shutdown_executor(executor)
    for node in (outside, node_a, node_b):
        node.destroy_node()
