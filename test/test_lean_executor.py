"""ros/lean_executor.LeanExecutor: rclpy's executor semantics with a kept wait set and direct callbacks.

Real rclpy nodes over DDS in this process (the test's ROS domain and a context of its own, conftest.py), and one
child process for Ctrl-C. Each test checks one thing the executor must still do as rclpy's default executor
does: deliver messages (raw, with MessageInfo), run timers (TimerInfo, cancel, reset), answer services and
parameter requests, run guard conditions, never run a PolledGroup, see entities created while it spins, stop at
a future, propagate a callback's exception, stop on SIGINT, and deliver a scripted stream in rclpy's order.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time

import pytest

rclpy = pytest.importorskip("rclpy")

from rcl_interfaces.msg import SetParametersResult  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from rclpy.subscription import MessageInfo  # noqa: E402
from rclpy.timer import TimerInfo  # noqa: E402
from std_msgs.msg import Int32  # noqa: E402
from std_srvs.srv import SetBool  # noqa: E402

from aeroelastic_control.ros.lean_executor import LeanExecutor  # noqa: E402
from aeroelastic_control.ros.messages import subscribe_polled  # noqa: E402
from aeroelastic_control.ros.node_main import destroy_node  # noqa: E402

KEEP_ALL = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


@pytest.fixture
def lean(ros_context):
    """A LeanExecutor on the test's context; its nodes destroyed (without hanging) and it shut down after."""
    executor = LeanExecutor(context=ros_context)
    yield executor
    for node in executor.get_nodes():
        destroy_node(node, executor)
    executor.shutdown()


def node(context, name: str):
    return rclpy.create_node(name, context=context)


def spin_until(executor, done, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not done():
        assert time.monotonic() < deadline, "timed out"
        executor.spin_once(timeout_sec=0.05)


def matched(executor, publisher, n: int = 1) -> None:
    spin_until(executor, lambda: publisher.get_subscription_count() >= n)


def test_subscriptions_deliver_messages_raw_and_with_their_message_info(ros_context, lean):
    talker, listener = node(ros_context, "lean_talker"), node(ros_context, "lean_listener")
    lean.add_node(talker)
    lean.add_node(listener)
    pub = talker.create_publisher(Int32, "lean_numbers", KEEP_ALL)
    plain, raw, infos = [], [], []
    listener.create_subscription(Int32, "lean_numbers", lambda m: plain.append(m.data), KEEP_ALL)
    listener.create_subscription(Int32, "lean_numbers", lambda m: raw.append(m), KEEP_ALL, raw=True)
    listener.create_subscription(Int32, "lean_numbers", lambda m, info: infos.append((m.data, info)), KEEP_ALL)
    matched(lean, pub, 3)
    for k in range(20):
        pub.publish(Int32(data=k))
    spin_until(lean, lambda: len(plain) == len(raw) == len(infos) == 20)
    assert plain == list(range(20))
    assert all(isinstance(m, bytes) for m in raw)  # serialised CDR, as rclpy hands a raw subscription
    assert [deserialize_message(m, Int32).data for m in raw] == list(range(20))
    assert [d for d, _ in infos] == list(range(20))
    assert all(isinstance(info, dict) and info["publication_sequence_number"] > 0 for _, info in infos)
    assert MessageInfo  # the TypedDict rclpy documents for the second argument


def test_timers_run_with_their_timer_info_and_stop_when_cancelled_until_reset(ros_context, lean):
    n = node(ros_context, "lean_timers")
    lean.add_node(n)
    ticks, infos = [], []
    timer = n.create_timer(0.01, lambda: ticks.append(time.monotonic()))

    def with_info(info) -> None:
        infos.append(info)

    with_info.__annotations__["info"] = TimerInfo  # the class itself: rclpy's rule compares it, not its name

    n.create_timer(0.01, with_info)
    spin_until(lean, lambda: len(ticks) >= 5 and len(infos) >= 5)
    assert all(isinstance(i, TimerInfo) and i.actual_call_time.nanoseconds >= i.expected_call_time.nanoseconds
               for i in infos)
    timer.cancel()
    counted = len(ticks)
    end = time.monotonic() + 0.3
    while time.monotonic() < end:
        lean.spin_once(timeout_sec=0.05)
    assert len(ticks) == counted and len(infos) > 5  # the cancelled one never ran; the other one did
    timer.reset()
    spin_until(lean, lambda: len(ticks) >= counted + 3)


def test_a_parameter_set_through_a_parameter_client_reaches_the_node_and_its_callback(ros_context, lean):
    server, client_node = node(ros_context, "lean_param_server"), node(ros_context, "lean_param_client")
    lean.add_node(server)
    lean.add_node(client_node)
    server.declare_parameter("active_controller", "lqr")
    seen = []

    def check(params):
        seen.extend((p.name, p.value) for p in params)
        return SetParametersResult(successful=all(p.value != "nobody" for p in params), reason="unknown")

    server.add_on_set_parameters_callback(check)
    client = AsyncParameterClient(client_node, "lean_param_server")
    spin_until(lean, lambda: client.services_are_ready())
    future = client.set_parameters([Parameter("active_controller", value="volterra_mpc")])
    lean.spin_until_future_complete(future, timeout_sec=10)
    assert future.done() and future.result().results[0].successful
    assert server.get_parameter("active_controller").value == "volterra_mpc"
    refused = client.set_parameters([Parameter("active_controller", value="nobody")])
    lean.spin_until_future_complete(refused, timeout_sec=10)
    assert not refused.result().results[0].successful
    assert server.get_parameter("active_controller").value == "volterra_mpc"
    assert seen == [("active_controller", "volterra_mpc"), ("active_controller", "nobody")]


def test_a_service_answers_a_client_and_a_guard_condition_runs_its_callback(ros_context, lean):
    n = node(ros_context, "lean_service")
    lean.add_node(n)
    n.create_service(SetBool, "lean_set", lambda req, resp: setattr(resp, "message", f"got {req.data}") or resp)
    client = n.create_client(SetBool, "lean_set")
    spin_until(lean, client.service_is_ready)
    future = client.call_async(SetBool.Request(data=True))
    lean.spin_until_future_complete(future, timeout_sec=10)
    assert future.result().message == "got True"
    fired = []
    guard = n.create_guard_condition(lambda: fired.append(1))
    guard.trigger()
    spin_until(lean, lambda: fired)
    lean.spin_once(timeout_sec=0.1)
    assert fired == [1]  # once per trigger


def test_a_polled_subscription_is_never_run_by_the_executor(ros_context, lean):
    n = node(ros_context, "lean_polled")
    lean.add_node(n)
    pub = n.create_publisher(Int32, "lean_polled_topic", KEEP_ALL)
    got, ticks = [], []
    poll = subscribe_polled(n, Int32, "lean_polled_topic", got.append, KEEP_ALL)
    n.create_timer(0.01, lambda: ticks.append(1))
    matched(lean, pub)
    for k in range(5):
        pub.publish(Int32(data=k))
    spin_until(lean, lambda: len(ticks) >= 20)
    assert got == []  # 20 turns, and the executor never took one
    assert poll() == 5 and [m.data for m in got] == list(range(5))


def test_entities_created_and_destroyed_while_spinning_are_seen(ros_context, lean):
    n = node(ros_context, "lean_growing")
    lean.add_node(n)
    pub = n.create_publisher(Int32, "lean_late", KEEP_ALL)
    got, subs = [], []

    def once(msg: Int32) -> None:
        got.append(msg.data)
        n.destroy_subscription(subs[0])  # destroyed by its own callback: never called again

    def add() -> None:  # a subscription created by a callback, as the recorder does for a new topic
        if not subs:
            subs.append(n.create_subscription(Int32, "lean_late", once, KEEP_ALL))

    n.create_timer(0.01, add)
    spin_until(lean, lambda: pub.get_subscription_count() == 1)
    for k in range(3):
        pub.publish(Int32(data=k))
    spin_until(lean, lambda: got)
    end = time.monotonic() + 0.3
    while time.monotonic() < end:
        lean.spin_once(timeout_sec=0.05)
    assert got == [0] and pub.get_subscription_count() == 0


def test_spin_until_future_complete_stops_at_the_future_or_the_timeout(ros_context, lean):
    n = node(ros_context, "lean_future")
    lean.add_node(n)
    future = lean.create_future()
    ticks = []

    def tick() -> None:
        ticks.append(1)
        if len(ticks) == 3:
            future.set_result("done")

    n.create_timer(0.01, tick)
    lean.spin_until_future_complete(future)
    assert future.result() == "done" and len(ticks) == 3  # not one tick more
    never = lean.create_future()
    start = time.monotonic()
    lean.spin_until_future_complete(never, timeout_sec=0.3)
    assert not never.done() and time.monotonic() - start >= 0.3 and len(ticks) > 3


def test_an_exception_in_a_callback_propagates_out_of_spin(ros_context, lean):
    n = node(ros_context, "lean_raising")
    lean.add_node(n)
    pub = n.create_publisher(Int32, "lean_raise", KEEP_ALL)
    failure = ValueError("the core failed")

    def fail(msg: Int32) -> None:
        raise failure

    n.create_subscription(Int32, "lean_raise", fail, KEEP_ALL)
    matched(lean, pub)
    pub.publish(Int32(data=1))
    with pytest.raises(ValueError) as raised:
        lean.spin()
    assert raised.value is failure
    timer_failure = RuntimeError("the timer failed")
    n.create_timer(0.01, lambda: (_ for _ in ()).throw(timer_failure))
    with pytest.raises(RuntimeError) as raised:
        lean.spin()
    assert raised.value is timer_failure


def _stream(executor, context, name: str) -> list:
    """What a receiver of three topics takes, in order, of a stream already in its readers' histories."""
    receiver = node(context, name)
    got = []
    for k in range(3):
        receiver.create_subscription(Int32, f"lean_order_{k}", lambda m, k=k: got.append((k, m.data)), KEEP_ALL)
    receiver.create_timer(0.5, lambda: got.append(("timer", None)))
    executor.add_node(receiver)
    return got


def test_a_scripted_stream_is_delivered_in_the_default_executors_order(ros_context, lean):
    talker = node(ros_context, "lean_order_talker")
    pubs = [talker.create_publisher(Int32, f"lean_order_{k}", KEEP_ALL) for k in range(3)]
    default = SingleThreadedExecutor(context=ros_context)
    try:
        got_default = _stream(default, ros_context, "lean_order_default")
        got_lean = _stream(lean, ros_context, "lean_order_lean")
        deadline = time.monotonic() + 10
        while any(p.get_subscription_count() < 2 for p in pubs):
            assert time.monotonic() < deadline
            time.sleep(0.05)
        script = [0, 0, 1, 2, 2, 2, 0, 1, 1, 0, 2, 1, 0, 0, 0, 2]
        for i, k in enumerate(script):
            pubs[k].publish(Int32(data=i))
        time.sleep(1.0)  # every sample in both receivers' histories before either takes one
        spin_until(default, lambda: len([g for g in got_default if g[0] != "timer"]) == len(script))
        spin_until(lean, lambda: len([g for g in got_lean if g[0] != "timer"]) == len(script))
        # both: the timer first (due after the 1 s wait), then one message of each ready topic per wait
        assert got_lean == got_default
        assert got_lean[0] == ("timer", None) and sorted(d for _, d in got_lean[1:]) == list(range(len(script)))
    finally:
        for n in default.get_nodes():
            destroy_node(n, default)
        default.shutdown()
        talker.destroy_node()


CTRL_C = textwrap.dedent("""
    import sys
    from rclpy.node import Node
    from aeroelastic_control.ros.node_main import spin_node

    class Ticking(Node):
        def __init__(self):
            super().__init__("lean_ticking")
            self.ticks = 0
            self.create_timer(0.01, self._tick)
            print("spinning", flush=True)

        def _tick(self):
            self.ticks += 1

    sys.exit(spin_node(Ticking, "lean_ticking"))
""")


def test_ctrl_c_ends_a_node_spun_by_spin_node_promptly_and_quietly(tmp_path):
    script = tmp_path / "ticking.py"
    script.write_text(CTRL_C)
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "spinning"
        time.sleep(1.0)  # spinning on its two timers
        proc.send_signal(signal.SIGINT)
        start = time.monotonic()
        code = proc.wait(timeout=10)
        assert time.monotonic() - start < 5
    finally:
        if proc.poll() is None:
            proc.kill()
    assert code == 0 and "Traceback" not in proc.stderr.read()
