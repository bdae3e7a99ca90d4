"""The rclpy side of the stack's ROS 2 interface: QoS profiles, stamps and the messages the nodes publish.

What the nodes agree on (topic names, QoS as data, joint names, sender ids,
node names, diagnostics keys) and the decoders of received messages are
plain data in :mod:`aeroelastic_control.core.contract`; this module turns
them into rclpy objects: one :class:`QoSProfile` per profile of the contract
and the constructors of every message the stack publishes. Nodes import
both; the offline tools only the contract.
"""

from __future__ import annotations

from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.callback_groups import CallbackGroup
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String

from aeroelastic_control.bag import cdr
from aeroelastic_control.core import contract
from aeroelastic_control.core.timebase import NS_PER_S
from aeroelastic_control.core.validation import ParameterSpec

# --------------------------------------------------------------------------- QoS


def qos_profile(spec: contract.QosSpec) -> QoSProfile:
    """The rclpy profile of a contract :class:`~aeroelastic_control.core.contract.QosSpec`."""
    return QoSProfile(history=HistoryPolicy[spec.history.upper()], depth=spec.depth,
                      reliability=ReliabilityPolicy[spec.reliability.upper()],
                      durability=DurabilityPolicy[spec.durability.upper()])


STATE_QOS = qos_profile(contract.STATE_QOS)
"""rclpy profile of :data:`aeroelastic_control.core.contract.STATE_QOS`."""
COMMAND_QOS = qos_profile(contract.COMMAND_QOS)
"""rclpy profile of :data:`aeroelastic_control.core.contract.COMMAND_QOS`."""
LATCHED_QOS = qos_profile(contract.LATCHED_QOS)
"""rclpy profile of :data:`aeroelastic_control.core.contract.LATCHED_QOS`."""
CLOCK_QOS = qos_profile(contract.CLOCK_QOS)
"""rclpy profile of :data:`aeroelastic_control.core.contract.CLOCK_QOS`."""
DIAGNOSTICS_QOS = qos_profile(contract.DIAGNOSTICS_QOS)
"""rclpy profile of :data:`aeroelastic_control.core.contract.DIAGNOSTICS_QOS`."""


def reader_qos(offered: QoSProfile) -> QoSProfile:
    """``offered`` with a reader history of :data:`~aeroelastic_control.core.contract.READER_DEPTH` samples."""
    return QoSProfile(history=offered.history, depth=max(offered.depth, contract.READER_DEPTH),
                      reliability=offered.reliability, durability=offered.durability)


def offered_qos_profile(topic: str) -> QoSProfile:
    """The rclpy profile the stack offers on ``topic`` (:func:`~aeroelastic_control.core.contract.offered_qos`);
    the command profile for a topic that is not the stack's."""
    return qos_profile(contract.offered_qos(topic) or contract.COMMAND_QOS)


# --------------------------------------------------------------------------- subscriptions

TAKE_AT_ONCE = 100
"""Most messages a callback of :func:`subscribe_draining` takes at once (then the executor's other work)."""


def take_pending(subscription: Any, with_info: bool = False) -> Iterator[Any]:
    """The messages already waiting in ``subscription``'s reader history (at most :data:`TAKE_AT_ONCE`),
    taken now, as its callback would get them (serialised for a raw subscription); ``with_info``: each as
    (message, its MessageInfo)."""
    for _ in range(TAKE_AT_ONCE):
        with subscription.handle:
            taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
        if taken is None:
            return
        yield (taken[0], taken[1]) if with_info else taken[0]


def offer_waiting(inputs: Iterable[tuple[Any, Callable[[Any, Any], None]]]) -> int:
    """For each (subscription, callback of message and MessageInfo) of ``inputs``, in order: the messages already
    waiting in the subscription's reader history (:func:`take_pending`) to the callback (a
    :meth:`~aeroelastic_control.ros.writer_check.WriterCheck.guard`: an untrusted writer's is still refused and
    counted); returns how many.

    For a node whose answer needs messages of several topics (a controller: the state and the flap applied
    before it): the callback of one takes the others already there, and the node answers in that one turn of
    its executor instead of one turn a message.
    """
    n = 0
    for subscription, callback in inputs:
        for msg, info in take_pending(subscription, with_info=True):
            callback(msg, info)
            n += 1
    return n


def subscribe_draining(node: Any, msg_type: type, topic: str, callback: Callable[[Any], None], qos: QoSProfile,
                       raw: bool = False) -> Any:
    """``node.create_subscription`` whose callback, after the message the executor took, also handles those
    already waiting behind it (:func:`take_pending`), in order.

    rclpy's executor takes one message per subscription per turn, and a turn (rebuilding the wait set of
    every entity of the node) costs more than a message: a reader of every step (the recorder, the
    runner) that falls behind in a burst, as in a fast lockstep run, catches up in one turn instead of one
    turn a message.
    """
    subscription: list[Any] = []

    def on_message(msg: Any) -> None:
        callback(msg)
        for more in take_pending(subscription[0]):
            callback(more)

    subscription.append(node.create_subscription(msg_type, topic, on_message, qos, raw=raw))
    return subscription[0]


class PolledGroup(CallbackGroup):
    """A callback group no executor runs: its subscriptions are never in a wait set (no wake-up per message);
    their owner takes what is waiting when it chooses (:func:`subscribe_polled`)."""

    def can_execute(self, entity: Any) -> bool:
        return False

    def beginning_execution(self, entity: Any) -> bool:
        return False

    def ending_execution(self, entity: Any) -> None:
        pass


def subscribe_polled(node: Any, msg_type: type, topic: str, callback: Callable[..., None], qos: QoSProfile,
                     raw: bool = False, with_info: bool = False) -> Callable[[], int]:
    """A subscription of ``node`` that no executor wakes for; returns ``poll()``, which hands what is waiting in
    its reader history (at most :data:`TAKE_AT_ONCE`) to ``callback``, in order, and returns how many;
    ``with_info``: ``callback(message, its MessageInfo)``.

    For a reader that needs a stream's latest messages only at its own pace, not at each message (the scenario
    runner, between its spins): DDS still delivers every sample into the reader history (give ``qos`` a history
    deep enough for the time between polls), but the process is not woken, and no turn of its executor is
    spent, per message.
    """
    subscription = node.create_subscription(msg_type, topic, callback, qos, raw=raw,  # never called by rclpy
                                            callback_group=PolledGroup())

    def poll() -> int:
        n = 0
        for taken in take_pending(subscription, with_info):
            callback(*taken) if with_info else callback(taken)
            n += 1
        return n

    return poll


def raw_header(data: bytes) -> tuple[int | None, str | None]:
    """(stamp in ns, frame_id) of a serialised message whose type starts with a std_msgs/Header, as a ``raw=True``
    subscription receives it, read from the CDR bytes without deserialising the message (None for what is
    unreadable): for a reader that needs a message's step and run only (the scenario runner)."""
    return cdr.header_stamp_ns(data), cdr.header_frame_id(data)


# --------------------------------------------------------------------------- stamps

def matched_peers(node: Any, endpoint: Any, peers: Sequence[str]) -> int:
    """Endpoints matched with ``endpoint`` that belong to the nodes ``peers`` (:func:`contract.peers_matched`).

    For a publisher its subscribers, for a subscription its publishers; ``node`` is the one that owns it.
    """
    if hasattr(endpoint, "get_subscription_count"):  # a publisher
        matched, graph = endpoint.get_subscription_count(), node.get_subscriptions_info_by_topic
    else:
        matched, graph = endpoint.get_publisher_count(), node.get_publishers_info_by_topic
    if not peers:
        return matched
    return contract.peers_matched(matched, [info.node_name for info in graph(endpoint.topic_name)], peers)


def ns_to_stamp(ns: int) -> Time:
    """builtin_interfaces/Time for a non-negative time in integer nanoseconds."""
    if ns < 0:
        raise ValueError(f"stamps must be >= 0 ns, got {ns}")
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def clock_msg(ns: int) -> Clock:
    """rosgraph_msgs/Clock at ``ns`` nanoseconds."""
    return Clock(clock=ns_to_stamp(ns))


# --------------------------------------------------------------------------- states, flaps, reference

def state_to_msg(x: Sequence[float] | np.ndarray, stamp_ns: int, frame_id: str = "") -> JointState:
    """JointState for the SI state ``x = [h, alpha, hdot, alphadot]`` (m, rad, m/s, rad/s) at ``stamp_ns``."""
    msg = JointState()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.name = list(contract.STATE_JOINTS)
    msg.position = [float(x[0]), float(x[1])]
    msg.velocity = [float(x[2]), float(x[3])]
    return msg


def measurement_to_msg(y: Sequence[float], stamp_ns: int, frame_id: str = "") -> JointState:
    """JointState for a measurement ``y = [h, alpha]`` (m, rad; positions only) at ``stamp_ns``."""
    msg = JointState()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.name = list(contract.STATE_JOINTS)
    msg.position = [float(y[0]), float(y[1])]
    return msg


def flap_to_msg(beta: float, stamp_ns: int, frame_id: str = "") -> JointState:
    """JointState for a flap angle ``beta`` (rad) stamped ``stamp_ns`` (a command: the state it answers)."""
    msg = JointState()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.name = list(contract.FLAP_JOINTS)
    msg.position = [float(beta)]
    return msg


def pitch_ref_msg(pitch_rad: float) -> Float64:
    """std_msgs/Float64 pitch reference, rad."""
    return Float64(data=float(pitch_rad))


def airspeed_msg(airspeed: float) -> Float64:
    """std_msgs/Float64 airspeed, m/s."""
    return Float64(data=float(airspeed))


def gust_msg(gust: float) -> Float64:
    """std_msgs/Float64 vertical gust velocity, m/s (> 0 up)."""
    return Float64(data=float(gust))


def active_controller_msg(name: str) -> String:
    """std_msgs/String naming the active controller."""
    return String(data=name)


# --------------------------------------------------------------------------- diagnostics

def _level(level: int | bytes) -> bytes:
    if isinstance(level, bytes):
        return level
    return bytes([int(level)])


def diagnostic_status(name: str, message: str, values: Mapping[str, Any] | None = None, *,
                      level: int | bytes = contract.OK, hardware_id: str = "") -> DiagnosticStatus:
    """A DiagnosticStatus with ``values`` as key-values (formatted with
    :func:`~aeroelastic_control.core.contract.format_value`).

    Parameters
    ----------
    name:
        Status name, by convention ``"<node name>: <component>"``.
    message:
        One-line human summary.
    values:
        Counters and figures; insertion order is kept.
    level:
        ``contract.OK``, ``WARN``, ``ERROR`` or ``STALE`` (int or the message's byte constants).
    """
    status = DiagnosticStatus()
    status.level = _level(level)
    status.name = name
    status.message = message
    status.hardware_id = hardware_id
    status.values = [KeyValue(key=str(k), value=contract.format_value(v)) for k, v in (values or {}).items()]
    return status


def diagnostic_array(statuses: Iterable[DiagnosticStatus], stamp_ns: int) -> DiagnosticArray:
    """DiagnosticArray holding ``statuses``, stamped ``stamp_ns``."""
    msg = DiagnosticArray()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.status = list(statuses)
    return msg


def declare_parameters(node: Any, table: Mapping[str, ParameterSpec], defaults: Mapping[str, Any] | None = None, *,
                       dynamic_typing: bool = False, read_only_unless_runtime: bool = False) -> dict[str, Any]:
    """Declare every parameter of a node's ``table`` (a default of ``defaults`` over the table's; one already
    declared, from an override of a node that declares those automatically, is kept), with its description;
    returns the values. ``dynamic_typing``: any type accepted (the node's own validation names a wrong one);
    ``read_only_unless_runtime``: a parameter not marked ``runtime`` cannot be set while the node runs."""
    values = {}
    for name, spec in table.items():
        if not node.has_parameter(name):
            descriptor = ParameterDescriptor(description=spec.description, dynamic_typing=dynamic_typing,
                                             read_only=read_only_unless_runtime and not spec.runtime)
            node.declare_parameter(name, (defaults or {}).get(name, spec.default), descriptor)
        values[name] = node.get_parameter(name).value
    return values

