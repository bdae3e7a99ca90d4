"""The recorder node in process (real rclpy nodes over DDS, a real bag on disk): its polled subscriptions are
drained by a timer, every message is written with its reception time as log time, in that order, a burst longer
than a take is written whole, closing writes what still waits, its diagnostics count what it wrote, and a
controller's candidate topic that appears later is found and recorded. The end-to-end checks (a whole run's bag,
a recorder killed mid-run, ``aeroelastic record`` and SIGINT) are test_stack's, test_bag_foxglove's and
test_stack_tools'.
"""

from __future__ import annotations

import time

import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402 - after the importorskip
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from aeroelastic_control.bag.reader import read_bag  # noqa: E402
from aeroelastic_control.core import contract  # noqa: E402
from aeroelastic_control.core.errors import ConfigError  # noqa: E402
from aeroelastic_control.ros import messages as ifc  # noqa: E402
from aeroelastic_control.ros.recorder_node import Drain, RecorderNode  # noqa: E402
from stack_helpers import shutdown_executor  # noqa: E402

DT_NS = 10_000_000
TOPICS = [contract.STATE_TOPIC, contract.FLAP_APPLIED_TOPIC]


class Stack:
    """A recorder of ``topics`` and a node publishing states and applied flaps as the simulator does, on one
    executor that only the test spins."""

    def __init__(self, context, bag, topics=TOPICS, **parameters) -> None:
        overrides = [Parameter(name, value=value) for name, value in parameters.items()]
        self.recorder = RecorderNode(str(bag), topics, context=context, parameter_overrides=overrides)
        self.node = rclpy.create_node("fake_sim", context=context)
        self.state_pub = self.node.create_publisher(JointState, contract.STATE_TOPIC, ifc.STATE_QOS)
        self.applied_pub = self.node.create_publisher(JointState, contract.FLAP_APPLIED_TOPIC, ifc.STATE_QOS)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=context)
        self.executor.add_node(self.recorder)
        self.executor.add_node(self.node)
        self.spin_until(lambda: self.state_pub.get_subscription_count() and self.applied_pub.get_subscription_count(),
                        "the recorder's readers matched")

    def spin_until(self, condition, what: str, timeout: float = 20.0) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            assert time.monotonic() < deadline, what
            self.executor.spin_once(timeout_sec=0.01)

    def publish(self, steps: range) -> list[int]:
        """State k then applied flap k for each step; the wall time (ns) just before each state is published,
        once every sample is in the recorder's reader histories."""
        before = []
        for k in steps:
            before.append(time.time_ns())
            self.state_pub.publish(ifc.state_to_msg([0.0, 0.01 * k, 0.0, 0.0], k * DT_NS, "run/0"))
            self.applied_pub.publish(ifc.flap_to_msg(0.001 * k, k * DT_NS, "run/0"))
        for pub in (self.state_pub, self.applied_pub):
            assert pub.wait_for_all_acked(rclpy.duration.Duration(seconds=20)), "not every sample reached the reader"
        return before

    def close(self):
        self.recorder.close()
        shutdown_executor(self.executor)
        self.recorder.destroy_node()
        self.node.destroy_node()
        return read_bag(self.recorder.bag.path)


def test_a_drain_writes_a_burst_whole_with_the_reception_times_as_log_times_in_order(ros_context, tmp_path):
    stack = Stack(ros_context, tmp_path / "bag", drain_period_s=0.02)
    n = 3 * ifc.TAKE_AT_ONCE + 7  # longer than a take on each topic
    before = stack.publish(range(n))
    delivered = time.time_ns()  # every sample was in the reader histories by now
    assert stack.recorder.counts == {t: 0 for t in TOPICS}  # nothing has spun: nothing taken yet
    time.sleep(0.05)
    stack.spin_until(lambda: stack.recorder.counts[contract.FLAP_APPLIED_TOPIC] == n, "the drain wrote the burst")
    assert stack.recorder.counts == {t: n for t in TOPICS}
    bag = stack.close()
    assert bag.problems == []
    logs = [m.log_time_ns for m in bag.messages]
    assert len(logs) == 2 * n and logs == sorted(logs)  # on file in log-time order
    for topic in TOPICS:
        got = [m for m in bag.messages if m.topic == topic]
        assert [m.publish_time_ns for m in got] == [k * DT_NS for k in range(n)]  # every step, in order
        # Received after its publish began and before the burst was acknowledged: the reception time, not the
        # time of the write (which came after the 50 ms sleep, later than `delivered`).
        assert all(b <= m.log_time_ns <= delivered for b, m in zip(before, got))


def test_closing_writes_what_still_waits(ros_context, tmp_path):
    stack = Stack(ros_context, tmp_path / "bag", drain_period_s=3600.0)  # not spun after the publish: no drain but closing
    stack.publish(range(150))
    bag = stack.close()
    assert bag.problems == [] and (tmp_path / "bag" / "metadata.yaml").exists()
    for topic in TOPICS:
        assert [m.publish_time_ns for m in bag.messages if m.topic == topic] == [k * DT_NS for k in range(150)]


def test_its_diagnostics_count_what_it_wrote_and_a_later_candidate_topic_is_recorded(ros_context, tmp_path):
    stack = Stack(ros_context, tmp_path / "bag", topics=None)
    reports: list[dict[str, str]] = []
    stack.node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS_TOPIC,
                                   lambda m: reports.extend({v.key: v.value for v in s.values} for s in m.status
                                                            if s.name == contract.RECORDER_NODE), ifc.DIAGNOSTICS_QOS)
    stack.publish(range(40))
    stack.spin_until(lambda: reports and reports[-1].get(contract.KEY_STATE_MESSAGES) == "40",
                     "a report counting the 40 states")
    late = contract.controller_cmd_topic("late_one")
    candidates = stack.node.create_publisher(JointState, late, ifc.COMMAND_QOS)
    stack.spin_until(lambda: candidates.get_subscription_count(), "the recorder found the candidate topic")
    candidates.publish(ifc.flap_to_msg(0.002, 5 * DT_NS, "run/0"))
    stack.spin_until(lambda: stack.recorder.counts[late] == 1, "the candidate recorded")
    bag = stack.close()
    assert [m.publish_time_ns for m in bag.messages if m.topic == late] == [5 * DT_NS]


def test_a_drain_period_that_is_not_a_positive_time_is_refused_naming_it(ros_context, tmp_path):
    for value in (0.0, -1.0):
        with pytest.raises(ConfigError, match="parameter 'drain_period_s'"):
            RecorderNode(str(tmp_path / "bag"), context=ros_context,
                         parameter_overrides=[Parameter("drain_period_s", value=value)])
        assert not (tmp_path / "bag").exists()  # refused before the bag is created


def test_a_repaired_sample_keeps_its_topics_order_and_log_times_never_go_back() -> None:
    """A reliable reader delivers a topic in the writer's order; a sample repaired by a retransmission (lost while
    the reader was matching) is received after later ones that were held for it. Taken in that order with those
    reception times, the topic's samples are written in their order, each logged no earlier than the one before
    (sorting by reception time alone wrote the repaired ones last: a fresh clone's record test saw states 7.. before
    0..6). Another topic's sample goes between them by its own reception time."""
    written: list[tuple[str, bytes, int]] = []
    drain = Drain(lambda topic, data, stamp: written.append((topic, data, stamp)))
    for topic, data, received in [("/s", b"0", 300), ("/s", b"1", 310), ("/s", b"7", 100), ("/c", b"c", 305),
                                  ("/s", b"8", 320)]:
        drain._keep(topic, data, {"received_timestamp": received})
    assert drain.run(everything=True) == 5
    assert [d for t, d, _ in written if t == "/s"] == [b"0", b"1", b"7", b"8"]
    assert [stamp for t, _, stamp in written if t == "/s"] == [300, 310, 310, 320]
    assert [d for _, d, _ in written] == [b"0", b"c", b"1", b"7", b"8"]

