"""``flap_mux``: the only writer of ``/aeroelastic/flap_cmd`` (ROS adapter around :class:`MuxCore`).

Parameters
    ``controllers`` (string array: names whose ``/controllers/<name>/flap_cmd``
    it listens to), ``active_controller`` (switch at runtime:
    ``ros2 param set /flap_mux active_controller lqr`` or ``aeroelastic
    switch lqr``; unknown names are refused with the reason),
    ``fallback_controller`` (default ``lqr``), ``watchdog_steps`` (default 3),
    ``watchdog_timeout_s`` (default 0.25 s of wall time).

Publishes
    ``/aeroelastic/flap_cmd`` (stamp = the state it answers),
    ``/aeroelastic/active_controller`` (latched; the active name first, then
    ``(fallback from X: reason)`` after a watchdog fallback) and
    ``/diagnostics``: one status ``flap_mux`` per change of the active
    controller, with keys ``event`` (switch | fallback | hold), ``previous``,
    ``active_controller`` and ``active_since_ns`` (the stamp of the first
    state the new controller answers: what the bag analysis uses to split
    segments exactly), ``reason``, ``fallbacks``, ``forwarded``, ``held``,
    and the same counters about once a second with ``event`` = ``periodic``.
"""

from __future__ import annotations

import sys
import time

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from diagnostic_msgs.msg import DiagnosticArray

from aeroelastic_control import interfaces as ifc
from aeroelastic_control.errors import ConfigError
from aeroelastic_control.mux import MuxCore, MuxEvent
from aeroelastic_control.node_main import spin_node

NODE_NAME = "flap_mux"


class FlapMuxNode(Node):
    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self.declare_parameter("controllers", ["volterra_mpc", "lqr"])
        self.declare_parameter("active_controller", "lqr")
        self.declare_parameter("fallback_controller", "lqr")
        self.declare_parameter("watchdog_steps", 3)
        self.declare_parameter("watchdog_timeout_s", 0.25)
        names = list(self.get_parameter("controllers").value)
        for name in names:
            ifc.controller_cmd_topic(name)
        self.core = MuxCore(names, self.get_parameter("active_controller").value,
                            self.get_parameter("fallback_controller").value,
                            watchdog_steps=self.get_parameter("watchdog_steps").value,
                            timeout_s=float(self.get_parameter("watchdog_timeout_s").value))
        self._published_events = 0
        self._last_stamp = 0
        self.cmd_pub = self.create_publisher(JointState, ifc.FLAP_CMD_TOPIC, ifc.COMMAND_QOS)
        self.active_pub = self.create_publisher(String, ifc.ACTIVE_CONTROLLER_TOPIC, ifc.LATCHED_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, ifc.DIAGNOSTICS_TOPIC, ifc.DIAGNOSTICS_QOS)
        self.create_subscription(JointState, ifc.STATE_TOPIC, self._on_state, ifc.reader_qos(ifc.STATE_QOS))
        for name in names:
            self.create_subscription(JointState, ifc.controller_cmd_topic(name),
                                     lambda msg, n=name: self._on_candidate(n, msg), ifc.reader_qos(ifc.COMMAND_QOS))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.create_timer(0.01, self._on_timer)
        self.create_timer(1.0, self._publish_periodic)
        self.active_pub.publish(ifc.active_controller_msg(self.core.active))
        self.get_logger().info(f"flap mux: controllers {names}, active {self.core.active}, "
                               f"fallback {self.core.fallback}")

    def _on_set_parameters(self, changes: list[Parameter]) -> SetParametersResult:
        for p in changes:
            if p.name == "active_controller":
                ok, reason = self.core.set_active(p.value) if isinstance(p.value, str) else (
                    False, f"active_controller must be a string, got {p.value!r}")
                if not ok:
                    self.get_logger().warn(f"switch refused: {reason}")
                    return SetParametersResult(successful=False, reason=reason)
            else:
                try:
                    if p.name == "watchdog_timeout_s":
                        self.core.set_watchdog(timeout_s=p.value)
                    elif p.name == "watchdog_steps":
                        self.core.set_watchdog(steps=p.value)
                    elif p.name == "fallback_controller":
                        self.core.set_fallback(p.value)
                    else:
                        return SetParametersResult(successful=False, reason=f"{p.name} cannot change at runtime")
                except ConfigError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
        self._forward(self.core.poll())
        return SetParametersResult(successful=True)

    def _forward(self, commands: list[tuple[int, float]]) -> None:
        for stamp, beta in commands:
            self.cmd_pub.publish(ifc.flap_to_msg(beta, stamp))
        self._publish_events()

    def _on_state(self, msg: JointState) -> None:
        decoded = ifc.state_from_msg(msg)
        self._last_stamp = decoded.stamp_ns
        self._forward(self.core.on_state(decoded.stamp_ns, time.monotonic()))

    def _on_candidate(self, name: str, msg: JointState) -> None:
        decoded = ifc.flap_from_msg(msg)
        self._forward(self.core.on_candidate(name, decoded.stamp_ns, decoded.value if decoded.ok else None))

    def _on_timer(self) -> None:
        self._forward(self.core.on_tick(time.monotonic()))

    def _values(self, event: MuxEvent | None) -> dict:
        c = self.core
        last = c.events[-1].stamp_ns if c.events else 0
        values = {"event": event.kind if event else "periodic", "active": c.active,
                  "active_controller": event.active if event else c.active,
                  "active_since_ns": event.stamp_ns if event else last,
                  "previous": event.previous if event else c.active,
                  "stamp_ns": event.stamp_ns if event else self._last_stamp,
                  "reason": event.reason if event else "", "fallbacks": c.fallbacks, "forwarded": c.forwarded,
                  "held": c.held}
        return values

    def _publish_events(self) -> None:
        while self._published_events < len(self.core.events):
            event = self.core.events[self._published_events]
            self._published_events += 1
            if event.kind != "hold":
                self.active_pub.publish(ifc.active_controller_msg(event.describe()))
            log = self.get_logger().warn if event.kind != "switch" else self.get_logger().info
            log(f"{event.kind}: {event.previous} -> {event.active} at stamp {event.stamp_ns} ns ({event.reason})")
            level = ifc.OK if event.kind == "switch" else ifc.WARN
            status = ifc.diagnostic_status(NODE_NAME, f"{event.kind}: {event.describe()}", self._values(event),
                                           level=level)
            self.diag_pub.publish(ifc.diagnostic_array([status], event.stamp_ns))

    def _publish_periodic(self) -> None:
        status = ifc.diagnostic_status(NODE_NAME, f"active: {self.core.active}", self._values(None))
        self.diag_pub.publish(ifc.diagnostic_array([status], self._last_stamp))


def main(args: list[str] | None = None) -> int:
    return spin_node(FlapMuxNode, NODE_NAME, args)


if __name__ == "__main__":
    sys.exit(main())
