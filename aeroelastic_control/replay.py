"""``aeroelastic replay``: republish a bag's messages with their recorded timing, and /clock.

Messages are published as recorded (their CDR bytes, not re-encoded) on
their topics, each at its recorded receive time relative to the first
message, scaled by ``1 / rate``. ``/clock`` is republished as recorded when
the bag has it; otherwise it is generated from the stamps of the state
messages, so that nodes with ``use_sim_time`` follow the replayed run. A
controller node can thus be run against a recorded state stream
(``--topics /aeroelastic/state /aeroelastic/flap_applied /aeroelastic/pitch_ref``),
or a live plot can watch a past run.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Callable, Sequence

from aeroelastic_control.errors import ConfigError


def replay(bag_path: str, *, rate: float = 1.0, topics: Sequence[str] | None = None,
           progress: Callable[[int, int], None] | None = None, settle_s: float = 3.0) -> int:
    """Replay ``bag_path``; returns the number of messages published.

    Up to ``settle_s`` of wall time is left after creating the publishers so
    that subscribers match before the first message (volatile topics would
    lose it); the replay starts as soon as every topic has a subscriber.
    """
    if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
        raise ConfigError(f"--rate must be finite and > 0, got {rate!r}")
    import rclpy
    from rclpy.duration import Duration

    from aeroelastic_control import interfaces as ifc
    from aeroelastic_control.bag import default_qos, message_class, read_bag

    bag = read_bag(bag_path, topics=topics or None, decode=False)
    for problem in bag.problems:
        print(f"aeroelastic replay: warning: {problem}", file=sys.stderr)
    if topics:
        unknown = sorted(set(topics) - set(bag.topics))
        if unknown:
            raise ConfigError(f"--topics: {', '.join(unknown)} not in the bag (it has: {', '.join(sorted(bag.topics))})")
    messages = sorted(bag.messages, key=lambda m: m.log_time_ns)
    if not messages:
        raise ConfigError(f"{bag_path}: no messages to replay")
    selected = {name: info for name, info in bag.topics.items() if not topics or name in topics}
    # /clock as recorded when it is replayed, else generated from the state stamps.
    make_clock = ifc.CLOCK_TOPIC not in selected
    with rclpy.init(args=[]):
        node = rclpy.create_node("aeroelastic_replay")
        try:
            pubs = {name: node.create_publisher(message_class(info.msgtype), name,
                                                default_qos(name) or ifc.COMMAND_QOS)
                    for name, info in selected.items()}
            clock_pub = node.create_publisher(message_class("rosgraph_msgs/msg/Clock"), ifc.CLOCK_TOPIC,
                                              ifc.CLOCK_QOS) if make_clock else None
            # Volatile topics deliver only to readers already matched: wait (up to settle_s) until
            # every topic has one, and at least a moment for the rest of a reader's endpoints.
            t0 = time.monotonic()
            while time.monotonic() - t0 < settle_s:
                rclpy.spin_once(node, timeout_sec=0.01)
                matched = all(p.get_subscription_count() > 0 for p in pubs.values())
                if matched and time.monotonic() - t0 > 0.3:
                    break
            t0_bag = messages[0].log_time_ns
            t0_wall = time.monotonic()
            for i, m in enumerate(messages):
                due = t0_wall + (m.log_time_ns - t0_bag) / 1e9 / rate
                while True:
                    wait = due - time.monotonic()
                    if wait <= 0:
                        break
                    rclpy.spin_once(node, timeout_sec=min(wait, 0.01))
                if clock_pub is not None and m.topic == ifc.STATE_TOPIC:
                    clock_pub.publish(ifc.clock_msg(m.publish_time_ns))
                pubs[m.topic].publish(m.data)
                if progress is not None:
                    progress(i + 1, len(messages))
            for pub in pubs.values():
                pub.wait_for_all_acked(Duration(seconds=1.0))
        finally:
            node.destroy_node()
    return len(messages)
