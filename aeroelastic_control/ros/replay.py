"""``aeroelastic replay``: republish a bag's messages with their recorded timing, and /clock.

Messages are published as recorded (their CDR bytes, not re-encoded), each
at its recorded receive time relative to the first message, scaled by
``1 / rate``, in step order: the messages of the stack's step-bearing topics
(/clock, states, candidate and forwarded commands, applied flaps) are put in
the order of their header stamps (state ``k``, then the answers to it, then
the flap applied over step ``k``), whatever order the recorder received them
in; the others keep their place relative to the states by receive time.

Where they are published
    Under a prefix by default (``--prefix /replay``: ``/aeroelastic/state``
    goes to ``/replay/aeroelastic/state``), so that a replay never feeds a
    live loop by accident; ``--remap FROM:=TO`` names a topic's target
    explicitly and ``--prefix ''`` keeps the recorded names. Publishing onto
    the stack's own topics (:func:`is_stack_topic`: ``/aeroelastic/*``,
    ``/controllers/*``, ``/clock``, ``/diagnostics``, the inputs of a live
    loop and of its recording) is refused while a simulator is running in the
    domain (a publisher on ``/aeroelastic/state`` or a node named
    ``sim_node``) unless ``force`` is given.

``/clock`` is republished as recorded when the bag has it; otherwise it is
generated from the stamps of the state messages, so that nodes with
``use_sim_time`` follow the replayed run (it goes under the prefix too). A
controller node can thus be run against a recorded state stream, or a live
plot can watch a past run.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any, Callable, Mapping, Sequence

from aeroelastic_control.bag.reader import read_bag
from aeroelastic_control.bag.schema import message_class
from aeroelastic_control.bag.cdr import header_frame_id
from aeroelastic_control.core import contract
from aeroelastic_control.core.errors import ConfigError

_STEP_RANK = {contract.CLOCK_TOPIC: 0, contract.STATE_TOPIC: 1, contract.FLAP_CMD_TOPIC: 3,
              contract.FLAP_APPLIED_TOPIC: 4}
"""Order within one step of the stack's step-bearing topics; candidate commands rank 2."""

DISCOVERY_S = 4.0
"""Wall time given to graph discovery before checking the domain for a running simulator, s: longer than Fast
DDS's default 3 s between a participant's announcements, since a simulator that missed this node's first
ones is found only at its next (3.0 s missed a running simulator once in a full slow pass)."""


def is_stack_topic(topic: str) -> bool:
    """True for the topics a live stack reads or records: ``/aeroelastic/*``, ``/controllers/*``, /clock, /diagnostics."""
    return topic.startswith((contract.STACK_TOPICS_PREFIX, contract.CONTROLLER_TOPICS_PREFIX)) \
        or topic in (contract.CLOCK_TOPIC, contract.DIAGNOSTICS_TOPIC)


def parse_remaps(items: Sequence[str]) -> dict[str, str]:
    """``["FROM:=TO", ...]`` -> ``{FROM: TO}``; ConfigError naming ``--remap`` for a malformed item."""
    out: dict[str, str] = {}
    for item in items:
        src, sep, dst = item.partition(":=")
        if not sep or not src.startswith("/") or not dst.startswith("/"):
            raise ConfigError(f"--remap {item!r}: expected FROM:=TO with absolute topic names (/a/b:=/c/d)")
        out[src] = dst
    return out


def target_topics(topics: Sequence[str], *, prefix: str = "/replay", remap: Mapping[str, str] | None = None
                  ) -> dict[str, str]:
    """Where each recorded topic is published: its remap target, else ``prefix + topic``.

    Raises
    ------
    ConfigError
        For a malformed prefix (must be empty or an absolute name without a
        trailing ``/``), a remap of a topic not replayed, or two topics mapped
        onto one name.
    """
    remap = dict(remap or {})
    if prefix and (not prefix.startswith("/") or prefix.endswith("/") or " " in prefix):
        raise ConfigError(f"--prefix {prefix!r}: must be '' or an absolute name such as /replay (no trailing /)")
    unknown = sorted(set(remap) - set(topics))
    if unknown:
        raise ConfigError(f"--remap: {', '.join(unknown)} not among the replayed topics ({', '.join(sorted(topics))})")
    out = {t: remap.get(t, prefix + t) for t in topics}
    seen: dict[str, str] = {}
    for src, dst in out.items():
        if dst in seen:
            raise ConfigError(f"--remap: {seen[dst]} and {src} would both be published on {dst}")
        seen[dst] = src
    return out


def _stamped(m: Any) -> bool:
    return m.topic in _STEP_RANK or contract.controller_of_cmd_topic(m.topic) is not None


def step_order(messages: Sequence[Any]) -> list[tuple[int, Any]]:
    """Messages in step order with their due receive times (see the module docstring).

    Each stamped message sorts by (era, header stamp, rank in the step); an
    era is one (run id, epoch) of the simulator's frame_id, in order of first
    appearance, a command taking the era of the last state received before it.
    Unstamped messages go just before the next stamped message received after
    them. Due times are the running maximum of the receive times in the new
    order, so the pacing follows the recording and never goes back.
    """
    by_log = sorted(messages, key=lambda m: m.log_time_ns)
    eras: dict[Any, int] = {}
    era = 0
    keyed: list[tuple[tuple, Any]] = []
    pending: list[Any] = []
    for i, m in enumerate(by_log):
        if not _stamped(m):
            pending.append((i, m))
            continue
        if m.topic in (contract.STATE_TOPIC, contract.FLAP_APPLIED_TOPIC):
            ident = contract.parse_sim_frame_id(header_frame_id(m.data) or "")
            era = eras.setdefault(ident, len(eras)) if m.topic == contract.STATE_TOPIC or ident in eras else era
        rank = _STEP_RANK.get(m.topic, 2)
        key = (era, m.publish_time_ns, rank, i)
        keyed.extend(((*key[:3], -1, j), p) for j, p in pending)
        pending = []
        keyed.append((key, m))
    keyed.extend(((math.inf, 0, 0, -1, j), p) for j, p in pending)
    keyed.sort(key=lambda km: km[0])
    out: list[tuple[int, Any]] = []
    due = None
    for _, m in keyed:
        due = m.log_time_ns if due is None else max(due, m.log_time_ns)
        out.append((due, m))
    return out


def simulator_running(node: Any, settle_s: float = DISCOVERY_S) -> bool:
    """True when the domain has a publisher on /aeroelastic/state or a node named sim_node (after discovery)."""
    import rclpy  # ROS only while replaying: the rest of this module runs without it

    t0 = time.monotonic()
    while True:
        if node.count_publishers(contract.STATE_TOPIC) > 0 or contract.SIM_NODE in node.get_node_names():
            return True
        if time.monotonic() - t0 >= settle_s:
            return False
        rclpy.spin_once(node, timeout_sec=0.05)


def replay(bag_path: str, *, rate: float = 1.0, topics: Sequence[str] | None = None,
           progress: Callable[[int, int], None] | None = None, settle_s: float = 3.0, prefix: str = "/replay",
           remap: Mapping[str, str] | None = None, force: bool = False) -> int:
    """Replay ``bag_path``; returns the number of messages published.

    Up to ``settle_s`` of wall time is left after creating the publishers so
    that subscribers match before the first message (volatile topics would
    lose it); the replay starts as soon as every topic has a subscriber.

    Raises
    ------
    ConfigError
        For bad options, an empty bag, or stack topics as targets while a
        simulator is running (without ``force``).
    """
    if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
        raise ConfigError(f"--rate must be finite and > 0, got {rate!r}")
    # ROS only once the options are checked: the rest of this module (and its tests) runs without it
    import rclpy
    from rclpy.duration import Duration

    from aeroelastic_control.ros import messages as ifc  # rclpy's QoS profiles and messages, as above
    from aeroelastic_control.ros.node_main import destroy_node  # as above: it imports rclpy

    bag = read_bag(bag_path, topics=topics or None, decode=False)
    for problem in bag.problems:
        print(f"aeroelastic replay: warning: {problem}", file=sys.stderr)
    if topics:
        unknown = sorted(set(topics) - set(bag.topics))
        if unknown:
            raise ConfigError(f"--topics: {', '.join(unknown)} not in the bag (it has: {', '.join(sorted(bag.topics))})")
    if not bag.messages:
        raise ConfigError(f"{bag_path}: no messages to replay")
    selected = {name: info for name, info in bag.topics.items() if not topics or name in topics}
    make_clock = contract.CLOCK_TOPIC not in selected  # /clock as recorded when replayed, else from the state stamps
    targets = target_topics([*selected, *([contract.CLOCK_TOPIC] if make_clock else [])], prefix=prefix, remap=remap)
    protected = sorted(dst for dst in targets.values() if is_stack_topic(dst))
    messages = step_order(bag.messages)
    with rclpy.init(args=[]):
        node = rclpy.create_node(contract.REPLAY_NODE)
        try:
            if protected and not force and simulator_running(node):
                raise ConfigError(f"a simulator is running in this ROS domain: refusing to publish onto "
                                  f"{', '.join(protected)} (use --prefix or --remap, or --force)")
            pubs = {name: node.create_publisher(message_class(info.msgtype), targets[name],
                                                ifc.offered_qos_profile(name))
                    for name, info in selected.items()}
            clock_pub = node.create_publisher(message_class("rosgraph_msgs/msg/Clock"), targets[contract.CLOCK_TOPIC],
                                              ifc.CLOCK_QOS) if make_clock else None
            _wait_for_subscribers(node, list(pubs.values()), settle_s)
            t0_bag, t0_wall = messages[0][0], time.monotonic()
            for i, (due_ns, m) in enumerate(messages):
                due = t0_wall + (due_ns - t0_bag) / 1e9 / rate
                while (wait := due - time.monotonic()) > 0:
                    rclpy.spin_once(node, timeout_sec=min(wait, 0.01))
                if clock_pub is not None and m.topic == contract.STATE_TOPIC:
                    clock_pub.publish(ifc.clock_msg(m.publish_time_ns))
                pubs[m.topic].publish(m.data)
                if progress is not None:
                    progress(i + 1, len(messages))
            for pub in pubs.values():
                pub.wait_for_all_acked(Duration(seconds=1.0))
        finally:
            destroy_node(node)
    return len(messages)


def _wait_for_subscribers(node: Any, pubs: list[Any], settle_s: float) -> None:
    """Volatile topics deliver only to readers already matched: wait (up to ``settle_s``) until every topic
    has one, and at least a moment for the rest of a reader's endpoints."""
    import rclpy  # ROS only while replaying: the rest of this module runs without it

    t0 = time.monotonic()
    while time.monotonic() - t0 < settle_s:
        rclpy.spin_once(node, timeout_sec=0.01)
        if all(p.get_subscription_count() > 0 for p in pubs) and time.monotonic() - t0 > 0.3:
            break
