"""``recorder_node`` (and ``aeroelastic record``): the stack's topics into a rosbag2-style MCAP bag.

Subscribes, raw (serialised: nothing is decoded and re-encoded, the payloads are written as received; only
the header stamp is read), to every topic of docs/ros_interface.md (``/aeroelastic/*``, ``/clock``,
``/diagnostics``) and to ``/controllers/<name>/flap_cmd`` for the names in
``expected_controllers`` and for any such topic that appears later (the
graph is polled every 0.5 s). Each topic is registered with the QoS profile
its publishers offer, as rosbag2 does.

The subscriptions never wake the process (:func:`~aeroelastic_control.ros.messages.subscribe_polled`: DDS
delivers every sample into a reader history of :data:`~aeroelastic_control.core.contract.READER_DEPTH`
samples, and no executor turn is spent per message): a timer takes what waits on every topic every
``drain_period_s`` (default 0.02 s) and writes it in the order the middleware received it
(:class:`Drain`). Each message's log time is its reception time (the ``received_timestamp`` of its
MessageInfo, system clock, as rosbag2 records it; the time of the take where the middleware gives none),
not the time it was written; the bag's messages are in log-time order on file. Closing (SIGINT, SIGTERM)
takes and writes everything still waiting first.

The bag (:class:`aeroelastic_control.bag.writer.BagWriter`) is chunked and flushed
as it goes: a chunk is finished every ``chunk_interval_s`` (default 0.25 s)
or ``chunk_size`` bytes, so a recorder killed with SIGKILL loses at most the
last chunk (and the messages not drained yet, at most ``drain_period_s``); SIGINT or SIGTERM closes the bag cleanly (summary, footer and
``metadata.yaml``).

Parameters: ``output`` (bag directory, must not exist; default
``rosbag2_<date>_<time>``), ``expected_controllers`` (string array),
``topics`` (string array; empty = all of the stack's), ``chunk_size``
(bytes), ``chunk_interval_s``, ``drain_period_s`` (s, > 0). Diagnostics: a status ``recorder_node`` with
the message count per topic (``state_messages`` for ``/aeroelastic/state``,
which ``aeroelastic run --ros`` waits on) about 5 times a second.
"""

from __future__ import annotations

import bisect
import math
import sys
import time
from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState

from aeroelastic_control.ros import messages as ifc
from aeroelastic_control.bag.schema import message_class
from aeroelastic_control.bag.writer import BagWriter
from aeroelastic_control.core import contract
from aeroelastic_control.core.node_table import RECORDER
from aeroelastic_control.core.validation import ParameterSpec, positive
from aeroelastic_control.core.wiring import Member, topic_types
from aeroelastic_control.ros.node_main import spin_node

STACK_TOPICS: dict[str, type] = {topic: message_class(msg_type) for topic, msg_type in
                                 topic_types(Member(contract.RECORDER_NODE, RECORDER)).items()}
"""The stack's fixed topics and their types, from the node table (controller candidate topics are added by name)."""
NODE_NAME = contract.RECORDER_NODE
PARAMETERS: dict[str, ParameterSpec] = {
    "output": ParameterSpec("", "Bag directory, must not exist (default: rosbag2_<date>-<time>)"),
    "expected_controllers": ParameterSpec([""], "Controllers whose candidate topics are recorded from the start"),
    "topics": ParameterSpec([""], "Topics to record (empty: all of the stack's)"),
    "chunk_size": ParameterSpec(64 * 1024, "A chunk is finished at this size, bytes"),
    "chunk_interval_s": ParameterSpec(0.25, "... or after this wall time, s"),
    "drain_period_s": ParameterSpec(0.02, "What waits on every topic is taken and written this often, s"),
}
"""Its parameters (see the module docstring)."""


def qos_for(topic: str) -> QoSProfile:
    """The QoS the stack's publishers offer on ``topic`` (so the subscription matches and latched
    values arrive), with a reader history deep enough never to drop a sample while catching up."""
    return ifc.reader_qos(ifc.offered_qos_profile(topic))


def received_ns(info: Any) -> int:
    """A sample's reception time, ns on the system clock, from its rclpy MessageInfo (rmw_fastrtps fills
    ``received_timestamp``); now where the middleware gives none (0)."""
    try:
        stamp = int(info["received_timestamp"])
    except (TypeError, KeyError, ValueError):
        stamp = 0
    return stamp if stamp > 0 else time.time_ns()


class Drain:
    """Takes what waits in the reader histories of the polled subscriptions it is given (:meth:`add`) and
    hands it to ``write(topic, data, received_ns)`` in the order the middleware received it.

    A run takes everything waiting on every topic, sorts it by reception time and writes what was received
    before the run began; what arrived while it took (on a topic taken earlier in the run, a later message
    may be received before one taken from the next topic) is kept for the next run, so the writes stay in
    reception order from one run to the next. ``everything`` (closing): that too. Within a topic the takes are in
    the writer's order (a reliable reader delivers in sequence), and a sample's log time is never before the
    topic's previous one: a sample repaired by a retransmission (lost while the reader was still matching, at a
    run's start) is received after later ones that the reader held back for it, and is logged at the time of the
    one before it instead, so that a topic's samples stay in their order in the bag.
    """

    def __init__(self, write: Callable[[str, bytes, int], None]) -> None:
        self.write = write
        self.polls: dict[str, Callable[[], int]] = {}
        """Topic -> the ``poll()`` of its subscription (:func:`~aeroelastic_control.ros.messages.subscribe_polled`)."""
        self.kept: list[tuple[int, int, str, bytes]] = []
        """Taken, not written yet: (received ns, take order, topic, data)."""
        self._order = 0
        self._last: dict[str, int] = {}
        """Topic -> the log time of its last sample taken."""

    def add(self, node: Node, topic: str, msgtype: type, qos: QoSProfile) -> None:
        """Subscribe ``node`` to ``topic`` (raw, polled) for the runs to take."""
        self.polls[topic] = ifc.subscribe_polled(node, msgtype, topic, lambda data, info: self._keep(topic, data, info),
                                                 qos, raw=True, with_info=True)

    def _keep(self, topic: str, data: bytes, info: Any) -> None:
        self._order += 1
        stamp = max(received_ns(info), self._last.get(topic, 0))
        self._last[topic] = stamp
        self.kept.append((stamp, self._order, topic, data))

    def run(self, everything: bool = False) -> int:
        """One run (see the class docstring); returns how many messages were written."""
        cut = time.time_ns()
        for poll in self.polls.values():
            while poll() == ifc.TAKE_AT_ONCE:  # a burst longer than a take
                pass
        self.kept.sort()
        n = len(self.kept) if everything else bisect.bisect_right(self.kept, (cut, math.inf))
        ready, self.kept = self.kept[:n], self.kept[n:]
        for stamp, _, topic, data in ready:
            self.write(topic, data, stamp)
        return n


class RecorderNode(Node):
    def __init__(self, output: str | None = None, topics: list[str] | None = None, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)  # kwargs: rclpy Node options (stack_container gives cli_args)
        ifc.declare_parameters(self, PARAMETERS, {"output": output or time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S"),
                                                  "topics": topics or [""]})
        out = self.get_parameter("output").value
        wanted = [t for t in self.get_parameter("topics").value if t]
        self.only = set(wanted) if wanted else None
        drain_period = positive(self.get_parameter("drain_period_s").value, "parameter 'drain_period_s'", "s")
        self.bag = BagWriter(out, chunk_size=int(self.get_parameter("chunk_size").value),
                             chunk_interval_s=float(self.get_parameter("chunk_interval_s").value),
                             custom_data={"recorded_by": "aeroelastic_control recorder_node"})
        self.counts: dict[str, int] = {}
        self.drain = Drain(self._write)
        for topic, msgtype in STACK_TOPICS.items():
            self._subscribe(topic, msgtype)
        for name in self.get_parameter("expected_controllers").value:
            if name:
                self._subscribe(contract.controller_cmd_topic(name), JointState)
        self.diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS_TOPIC, ifc.DIAGNOSTICS_QOS)
        self.create_timer(drain_period, self.drain.run)
        self.create_timer(0.5, self._discover)
        self.create_timer(0.1, self.bag.flush)
        self.create_timer(0.2, self._publish_diagnostics)
        self.get_logger().info(f"recording {len(self.drain.polls)} topics to {out}")

    def _subscribe(self, topic: str, msgtype: type) -> None:
        if topic in self.drain.polls or (self.only is not None and topic not in self.only):
            return
        self.bag.add_topic(topic, msgtype, qos=contract.offered_qos(topic) or contract.COMMAND_QOS)
        self.counts[topic] = 0
        self.drain.add(self, topic, msgtype, qos_for(topic))

    def _write(self, topic: str, data: bytes, received_ns: int) -> None:
        # As received: nothing decoded, nothing cut; logged at its reception time.
        self.bag.write_serialized(topic, data, log_time_ns=received_ns, exact=True)
        self.counts[topic] += 1

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if contract.controller_of_cmd_topic(topic) is not None and "sensor_msgs/msg/JointState" in types:
                self._subscribe(topic, JointState)

    def _publish_diagnostics(self) -> None:
        self.drain.run()  # the counts of what has arrived until now
        values: dict[str, Any] = {contract.KEY_STATE_MESSAGES: self.counts.get(contract.STATE_TOPIC, 0),
                                  contract.KEY_BAG: str(self.bag.path)}
        values.update({contract.recorded_count_key(t): n for t, n in self.counts.items()})
        status = ifc.diagnostic_status(NODE_NAME, f"recording to {self.bag.path}", values)
        self.diag_pub.publish(ifc.diagnostic_array([status], time.time_ns()))

    def close(self) -> None:
        """Write everything still waiting, then close the bag."""
        self.drain.run(everything=True)
        self.bag.close()


def record(args: list[str] | None = None, output: str | None = None, topics: list[str] | None = None) -> int:
    """Run the recorder until SIGINT/SIGTERM, then close the bag. Returns the exit code."""

    def close(node: RecorderNode) -> None:
        node.close()
        print(f"{NODE_NAME}: bag closed: {node.bag.path}", file=sys.stderr)

    return spin_node(lambda: RecorderNode(output, topics), NODE_NAME, args, on_exit=close)


def main(args: list[str] | None = None) -> int:
    return record(args)


if __name__ == "__main__":
    sys.exit(main())
