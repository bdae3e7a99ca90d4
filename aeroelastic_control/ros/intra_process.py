"""Intra-process delivery between the nodes of one ``stack_container`` (rclpy has none of its own).

rclcpp's component containers hand a message from a publisher to a subscription of the same process
without DDS; rclpy does not, so in a container every message between two of its nodes was serialised,
written to DDS, woken up for by the executor, taken and deserialised again, at about 0.2-1 ms of Python a
hop (docs/realtime.md). :class:`IntraProcessBus` does what rclcpp's intra-process manager does, for the
nodes of one container:

* a publisher whose topic has subscriptions in the container queues the *same message object* for each
  of them (a raw subscription gets it serialised); the messages of the stack are built for each
  publication and never changed after it;
* every publisher of the container still publishes on DDS (the recorder, the runner and a live view are
  other processes and get every message as before), in publication order, but at the end of the drain:
  a DDS publication to readers in other processes costs 0.02-0.3 ms (it wakes them), and the loop's
  answer no longer waits for the recorder's copies (a tick's state, flap and clock took 0.4-0.6 ms to
  publish, p99 1-2 ms);
* the queue is drained as soon as the executor's callback that published returns (or, for a message
  published elsewhere, from a guard condition the bus triggers), in publication order (a callback that
  publishes appends behind what is queued, so nothing recurses), for at most :data:`DRAIN_BUDGET_S` of
  wall time at a time, so timers, services and DDS messages from outside (``ros2 param set``, a
  reference, the runner's resume) still get the executor between drains. Two refinements of the order,
  neither of which changes the order of the messages a node receives: the readers of one message are
  served quickest first (by what a delivery to each has cost lately: the mux and a controller of a few
  microseconds before a Volterra MPC in hot standby), and messages of the ``first`` topics (the loop's
  answer path) before anything else queued; messages from outside already waiting are delivered before
  the container's own (arrival order);
* the DDS participant ignores its own endpoints (Fast DDS's ``fastdds.ignore_local_endpoints``, set by
  :func:`aeroelastic_control.ros.dds_profile.prepare`), so a local subscription does not receive the DDS copy of
  a local message as well; counts of matched endpoints (``get_subscription_count``, ``get_publisher_count``)
  add the local ones, so the nodes' peer matching (the simulator waits for its peers, a controller for its
  mux) is unchanged. The graph (``get_*_info_by_topic``) lists local endpoints either way.

A subscription whose callback takes the ``MessageInfo`` too (the loop's nodes check each input's writer
GID: :mod:`aeroelastic_control.ros.writer_check`) gets, for a local message, the GID of the publisher that
published it (from the graph, which lists local endpoints), and for one from outside the MessageInfo DDS
gave: the writer check is the same in a container as between processes.

Delivery is exactly once, in order, without loss (the queue has no depth limit; the stack's nodes answer
each message in a few milliseconds at most), whatever the QoS: the stack's QoS are compatible by design.
Without Fast DDS (another RMW), or when the user gives Fast DDS a profile file of their own, the property
cannot be set and :func:`~aeroelastic_control.ros.dds_profile.prepare` says so: the container then runs on DDS
alone, as before.
"""

from __future__ import annotations

import collections
import inspect
import time
from typing import Any, Callable, Iterable

from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message

from aeroelastic_control.ros.messages import take_pending

COST_WEIGHT = 0.1
"""Weight of the latest delivery in a subscription's cost (a moving average over about ten messages)."""
DRAIN_BUDGET_S = 0.005
"""Longest drain of the queue at a time, s: half a 100 Hz period, so nothing else waits longer for the
executor (in lockstep the loop would otherwise run inside one drain for the whole run)."""


class IntraProcessBus:
    """Local delivery between ``nodes`` (built, not yet spinning), for every topic that has both a
    publisher and a subscription among them, and the DDS publications of all of them after each drain; see
    the module docstring.

    ``first(topic)``: messages of that topic are delivered before any other message queued (the answer path
    of a loop: a controller's command reaches the mux, and the mux's the simulator, before a controller in
    hot standby takes the state). ``clock`` is the wall clock of the drain budget (a parameter for the
    tests).
    """

    def __init__(self, nodes: Iterable[Node], first: Callable[[str], bool] = lambda topic: False,
                 clock: Callable[[], float] = time.monotonic) -> None:
        nodes = list(nodes)
        subscriptions: dict[str, list[Any]] = collections.defaultdict(list)
        for node in nodes:
            for sub in node.subscriptions:
                subscriptions[sub.topic_name].append(sub)
        publishers = [pub for node in nodes for pub in node.publishers]
        owner = {pub: node for node in nodes for pub in node.publishers}
        self._first: collections.deque[tuple[Any, Any, Any]] = collections.deque()
        self._queue: collections.deque[tuple[Any, Any, Any]] = collections.deque()
        """The (subscription, message, its MessageInfo) to deliver: :attr:`_first` (the ``first`` topics), then
        this, in order."""
        self._clock = clock
        self._busy = False
        """In a drain or in a callback of the executor's that drains when it returns."""
        self.delivered = 0
        """Messages handed to local subscriptions so far."""
        self._outgoing: list[tuple[Callable[[Any], None], Any]] = []
        """DDS publications waiting for the end of the drain: (the publisher's own publish, message)."""
        self.topics = sorted({pub.topic_name for pub in publishers if pub.topic_name in subscriptions})
        """The topics delivered in process."""
        self._guard = nodes[0].create_guard_condition(self.drain)
        self._subscriptions = [sub for node in nodes for sub in node.subscriptions]
        """In the executor's order (node by node, each in creation order), for :meth:`_from_outside`."""
        self._with_info = {sub for sub in self._subscriptions if takes_info(sub.callback)}
        """The subscriptions whose callback takes the MessageInfo too (the writer checks of the loop's nodes)."""
        self._cost = dict.fromkeys(self._subscriptions, 0.0)
        """Wall time a delivery to each subscription has taken lately, s (moving average, :data:`COST_WEIGHT`)."""
        local_publishers = collections.Counter(pub.topic_name for pub in publishers)
        for pub in publishers:
            queue = self._first if first(pub.topic_name) else self._queue
            self._wrap_publisher(pub, subscriptions.get(pub.topic_name, []), queue, owner[pub])
        for topic, subs in subscriptions.items():
            for sub in subs:
                self._wrap_subscription(sub, local_publishers[topic])
        for node in nodes:
            for entity in (*node.timers, *node.services, *node.subscriptions):
                entity.callback = self._then_drain(entity.callback, entity in self._with_info)

    def _wrap_publisher(self, pub: Any, subscriptions: list[Any], queue: collections.deque, node: Node) -> None:
        dds_publish, dds_count, msg_type = pub.publish, pub.get_subscription_count, pub.msg_type
        info: list[dict] = []  # the MessageInfo of its local deliveries: its own writer GID, from the graph

        def publish(msg: Any) -> None:
            if isinstance(msg, bytes):  # published serialised (rclpy allows it)
                typed, raw = deserialize_message(msg, msg_type), msg
            elif isinstance(msg, msg_type):
                typed, raw = msg, None
            else:
                dds_publish(msg)  # rclpy's own TypeError, now
            self._outgoing.append((dds_publish, msg))
            if not info:
                info.append(local_info(node, pub.topic_name))
            # Of the same type (a participant refuses another type on a topic); the quickest reader first.
            for sub in sorted(subscriptions, key=self._cost.__getitem__):
                if sub.raw and raw is None:
                    raw = serialize_message(typed)
                queue.append((sub, raw if sub.raw else typed, info[0]))
            if not self._busy:
                self._guard.trigger()

        pub.publish = publish
        pub.get_subscription_count = lambda: dds_count() + len(subscriptions)

    @staticmethod
    def _wrap_subscription(sub: Any, local_publishers: int) -> None:
        if local_publishers:
            dds_count = sub.get_publisher_count
            sub.get_publisher_count = lambda: dds_count() + local_publishers

    def _then_drain(self, callback: Callable[..., Any], with_info: bool = False) -> Callable[..., Any]:
        """``callback`` for the executor: what it publishes is delivered as soon as it returns, in the same
        turn of the executor, not one turn (a rebuilt wait set, ~0.3 ms) later through the guard condition.
        Called from a drain (a local delivery), it is just called. ``with_info``: a subscription's callback
        taking the MessageInfo, which the executor passes only to a callback of two parameters."""
        def run(*args: Any) -> Any:
            if self._busy:
                return callback(*args)
            self._busy = True
            try:
                return callback(*args)
            finally:
                self._busy = False
                self.drain()

        return (lambda msg, info: run(msg, info)) if with_info else run

    def _from_outside(self) -> list[tuple[Any, Any]]:
        """The messages from outside the container already waiting in the nodes' DDS readers, taken now,
        subscription by subscription in the executor's order (to be delivered before what is queued).

        What arrived first is handled first, as on DDS alone: the runner publishes a new reference (and
        waits until it is acknowledged), then calls the simulator's ``~/resume``; the state that call
        publishes must reach the controllers after that reference, not before it (a lockstep run equals
        the in-process one only so).
        """
        return [(sub, msg, info) for sub in self._subscriptions for msg, info in take_pending(sub, with_info=True)]

    def drain(self) -> None:
        """Deliver what came from outside (:meth:`_from_outside`), then the queued messages in order, for
        at most :data:`DRAIN_BUDGET_S`; then publish on DDS what the nodes published meanwhile, in order; if
        messages are left, trigger the guard condition again (the executor comes back after the rest of its
        work)."""
        self._busy = True
        deadline = self._clock() + DRAIN_BUDGET_S
        try:
            if self.pending:
                self._queue.extendleft(reversed(self._from_outside()))
            while self.pending:
                sub, msg, info = (self._first or self._queue).popleft()
                self.delivered += 1
                start = self._clock()
                if sub in self._with_info:
                    sub.callback(msg, info)
                else:
                    sub.callback(msg)
                now = self._clock()
                self._cost[sub] += COST_WEIGHT * (now - start - self._cost[sub])
                if now > deadline:
                    break
        finally:
            self._busy = False
            outgoing, self._outgoing = self._outgoing, []
            for dds_publish, msg in outgoing:
                dds_publish(msg)
            if self.pending:
                self._guard.trigger()

    @property
    def pending(self) -> int:
        """Messages queued and not yet delivered."""
        return len(self._first) + len(self._queue)


def takes_info(callback: Callable[..., Any]) -> bool:
    """Whether rclpy hands ``callback`` the MessageInfo too: it cannot be called with the message alone but
    can with two arguments (rclpy's own rule, ``Subscription.callback``)."""
    try:
        inspect.signature(callback).bind(object())
        return False
    except TypeError:
        return True


def local_info(node: Node, topic: str) -> dict:
    """The MessageInfo of a local delivery from ``node``'s writer of ``topic``: its GID (the graph's, as a
    reader in another process would get it with the sample; None if the node has more than one writer there,
    which the stack's nodes never have), so that a writer check judges a local sample as a DDS one."""
    mine = [bytes(i.endpoint_gid) for i in node.get_publishers_info_by_topic(topic)
            if i.node_name == node.get_name() and i.node_namespace == node.get_namespace()]
    gid = mine[0] if len(mine) == 1 else None
    return {"source_timestamp": 0, "received_timestamp": 0, "publication_sequence_number": None,
            "reception_sequence_number": None,
            "publisher_gid": None if gid is None else {"implementation_identifier": "intra_process", "data": gid}}
