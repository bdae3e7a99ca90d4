"""``flap_mux``: the only writer of ``/aeroelastic/flap_cmd`` (ROS adapter around :class:`MuxCore`).

Parameters
    ``controllers`` (string array: names whose ``/controllers/<name>/flap_cmd``
    it listens to), ``active_controller`` (switch at runtime:
    ``ros2 param set /flap_mux active_controller lqr`` or ``aeroelastic
    switch lqr``; unknown names, and controllers that have stopped
    answering, are refused with the reason), ``fallback_controller``
    (default ``lqr``), ``watchdog_steps`` (default 3), ``watchdog_timeout_s``
    (default 0.25 s of wall time; realtime only); fixed at start: ``timing``
    (``realtime``, the default: the wall-clock watchdog as well; ``lockstep``:
    the simulator waits for each answer, so the watchdog counts steps only,
    see :mod:`aeroelastic_control.loop.mux`; ``run --ros`` gives the scenario's), ``run_id`` (the simulator
    run to follow; default empty: the first valid state's), ``dt`` (the
    step, s; states off its grid are ignored; default 0: not checked) and
    ``max_steps`` (states beyond it are ignored; default 0: unknown),
    ``trusted_writers`` (see "Which writers count"). A
    parameter request is checked as a whole before anything changes: a
    refused request changes nothing.

Which states count
    Those :class:`aeroelastic_control.loop.standby.StateGate` takes: decoded, from
    the simulator run locked on to (its frame_id ``"<run_id>/<epoch>"``),
    not a repeat. Others are ignored, counted (``stray_states``; malformed
    ones in ``rejected_inputs``) and logged at most once a second. Candidates
    carry the frame_id of the state they answer; those of another run are
    ignored (``stray_candidates``).

Which writers count
    States from the simulator's writer (node ``sim_node``), each controller's
    candidates from that controller's (node ``<name>_controller``), by their
    DDS GIDs learned from the graph at each topic's first message
    (:mod:`aeroelastic_control.ros.writer_check`); ``trusted_writers``
    (``'<topic>=<node>'`` entries, ``'<topic>=*'``: any writer) names others.
    Messages of any other writer, one copying the run's frame_ids included,
    are dropped and counted in ``rejected_inputs``.

Publishes
    ``/aeroelastic/flap_cmd`` (stamp = the state it answers, frame_id
    ``"<run_id>/flap_mux"``: the simulator applies nothing else),
    ``/aeroelastic/active_controller`` (latched; the active name first, then
    ``(fallback from X: reason)`` after a watchdog fallback, or
    ``zero_flap (safe state: fallback lqr not answering)``) and
    ``/diagnostics``: one status ``flap_mux`` per change of the active
    controller, hold and refused switch, with keys ``event`` (switch |
    fallback | hold | safe | refused), ``previous``, ``active_controller``
    and ``active_since_ns`` (the stamp of the first state the new controller
    answers: what the bag analysis uses to split segments exactly;
    ``zero_flap`` in the safe state), ``reason``, ``requested``, and the
    counters ``fallbacks``, ``forwarded``, ``held``, ``zero_flap``,
    ``refused_switches``, ``stray_states``, ``stray_candidates``,
    ``rejected_inputs``; the same with ``event`` = ``periodic`` about once a second
    and within 0.1 s of a change of a counter (forwarded excepted).
"""

from __future__ import annotations

import functools
import math
import sys
import time
from typing import Any, Callable

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from diagnostic_msgs.msg import DiagnosticArray

from aeroelastic_control.ros import messages as ifc
from aeroelastic_control.core import contract
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.timebase import TIMING_MODES, seconds_to_ns, Throttle
from aeroelastic_control.core.trusted_writers import expected_writers
from aeroelastic_control.core.validation import ParameterSpec
from aeroelastic_control.loop.mux import MuxCore, MuxEvent
from aeroelastic_control.ros.node_main import spin_node
from aeroelastic_control.loop.standby import StateGate
from aeroelastic_control.ros.writer_check import WriterCheck

NODE_NAME = contract.MUX_NODE


def _state_gate(dt: Any, max_steps: Any, run_id: Any) -> StateGate:
    """The state gate for the mux's start-up parameters; :class:`ConfigError` naming a bad one."""
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt < 0:
        raise ConfigError(f"parameter 'dt' must be a step in s (> 0), or 0 for unchecked, got {dt!r}")
    if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 0:
        raise ConfigError(f"parameter 'max_steps' must be an integer >= 0 (0: unknown), got {max_steps!r}")
    if not isinstance(run_id, str):
        raise ConfigError(f"parameter 'run_id' must be a string, got {run_id!r}")
    dt_ns = seconds_to_ns(dt, "parameter 'dt'") if dt > 0 else None
    return StateGate(dt_ns, run_id=run_id, max_step=max_steps or None)


def _lockstep(timing: Any) -> bool:
    """Parameter ``timing``: True for ``lockstep``; :class:`ConfigError` naming it unless lockstep or realtime."""
    if timing not in TIMING_MODES:
        raise ConfigError(f"parameter 'timing' must be one of {list(TIMING_MODES)}, got {timing!r}")
    return timing == "lockstep"


def mux_writers(controllers: list[str], entries: Any) -> dict[str, str]:
    """The writers the mux takes its inputs from: states from the simulator, each controller's candidates
    from that controller's node (``<name>_controller``, as a run names it); parameter ``trusted_writers``
    over them."""
    defaults = {contract.STATE_TOPIC: contract.SIM_NODE}
    defaults.update({contract.controller_cmd_topic(n): contract.run_controller_node(n) for n in controllers})
    return expected_writers(defaults, entries)


PARAMETERS: dict[str, ParameterSpec] = {
    "controllers": ParameterSpec(["volterra_mpc", "lqr"], "The controllers whose candidates it forwards"),
    "active_controller": ParameterSpec("lqr", "The controller in charge (changes at runtime switch)"),
    "fallback_controller": ParameterSpec("lqr", "The one it falls back to when the active one is silent"),
    "watchdog_steps": ParameterSpec(3, "Lockstep: steps without a candidate before the fallback"),
    "watchdog_timeout_s": ParameterSpec(0.25, "Realtime: wall time without a candidate before the fallback, s"),
    "timing": ParameterSpec("realtime", "'lockstep' or 'realtime', as the simulator's"),
    "run_id": ParameterSpec("", "The simulator run to follow (empty: the first valid state's)"),
    "dt": ParameterSpec(0.0, "The step, s (0: states are not checked against a grid)"),
    "max_steps": ParameterSpec(0, "The run's steps (0: unknown)"),
    "trusted_writers": ParameterSpec([""], "'<topic>=<node>' entries: other writers of an input to take ('=*': any)"),
}
"""Its parameters (see the module docstring)."""


class FlapMuxNode(Node):
    """The flap mux node (see the module docstring); the selection logic is :class:`MuxCore`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)  # kwargs: rclpy Node options (stack_container gives cli_args)
        ifc.declare_parameters(self, PARAMETERS)
        names = list(self.get_parameter("controllers").value)
        for name in names:
            contract.controller_cmd_topic(name)
        self.core = MuxCore(names, self.get_parameter("active_controller").value,
                            self.get_parameter("fallback_controller").value,
                            watchdog_steps=self.get_parameter("watchdog_steps").value,
                            timeout_s=float(self.get_parameter("watchdog_timeout_s").value),
                            lockstep=_lockstep(self.get_parameter("timing").value))
        self.gate = _state_gate(self.get_parameter("dt").value, self.get_parameter("max_steps").value,
                               self.get_parameter("run_id").value)
        self.stray_candidates = 0
        self._published_events = 0
        self._published_refusals = 0
        self._last_stamp = 0
        self._warnings = Throttle()
        self.cmd_pub = self.create_publisher(JointState, contract.FLAP_CMD_TOPIC, ifc.COMMAND_QOS)
        self.active_pub = self.create_publisher(String, contract.ACTIVE_CONTROLLER_TOPIC, ifc.LATCHED_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS_TOPIC, ifc.DIAGNOSTICS_QOS)
        # Each input from its own writer only (the simulator's, each controller's): writer_check.
        self.writers = WriterCheck(self, mux_writers(names, self.get_parameter("trusted_writers").value))
        # A state, or a candidate, is handled with the states and candidates already waiting (_on_input).
        self._states: list[tuple[Any, Callable[[Any, Any], None]]] = []
        self._candidates: list[tuple[Any, Callable[[Any, Any], None]]] = []
        inputs = [(contract.STATE_TOPIC, self._on_state, ifc.STATE_QOS, self._states)]
        inputs += [(contract.controller_cmd_topic(name), functools.partial(self._on_candidate, name), ifc.COMMAND_QOS,
                    self._candidates) for name in names]
        for topic, handle, qos, group in inputs:
            guarded = self.writers.guard(topic, handle, self._warn)
            group.append((self.create_subscription(JointState, topic, functools.partial(self._on_input, guarded),
                                                   ifc.reader_qos(qos)), guarded))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        # The watchdog's 10 ms timer runs from the first state on, in realtime timing only: a mux waiting for
        # one takes no CPU, and in lockstep the watchdog counts steps (MuxCore.on_tick does nothing there).
        self._watchdog = self.create_timer(0.01, self._on_timer, autostart=False)
        self.create_timer(0.1, self._publish_periodic)
        self._periodic_sent: tuple = ()
        self._periodic_wall = 0.0
        self.active_pub.publish(ifc.active_controller_msg(self.core.active))
        self.get_logger().info(f"flap mux: controllers {names}, active {self.core.active}, "
                               f"fallback {self.core.fallback}")

    @property
    def rejected(self) -> int:
        """Inputs rejected: malformed states, and messages of writers that are not the expected ones."""
        return self.gate.malformed + self.writers.total_rejected

    def _on_set_parameters(self, changes: list[Parameter]) -> SetParametersResult:
        ok, reason = self.core.configure({p.name: p.value for p in changes}, time.monotonic())
        self._publish_events()
        if not ok:
            self.get_logger().warning(f"{'switch ' if 'active_controller' in {p.name for p in changes} else ''}"
                                   f"refused: {reason}")
            return SetParametersResult(successful=False, reason=reason)
        self._forward(self.core.poll())
        return SetParametersResult(successful=True)

    def _forward(self, commands: list[tuple[int, float]]) -> None:
        frame = contract.mux_frame_id(self.gate.run_id or "")
        for stamp, beta in commands:
            self.cmd_pub.publish(ifc.flap_to_msg(beta, stamp, frame))
        self._publish_events()

    def _on_input(self, handle: Callable[[Any, Any], None], msg: JointState, info: Any) -> None:
        """A state or a candidate, with the states and candidates already waiting: one turn of the executor, not
        one a message. The states waiting behind a state come after it; those waiting when a candidate comes are
        handled before it (it answers one of them, or a later one)."""
        if handle is not self._states[0][1]:
            ifc.offer_waiting(self._states)
        handle(msg, info)
        ifc.offer_waiting(self._states + self._candidates)

    def _on_state(self, msg: JointState) -> None:
        decoded = contract.state_from_msg(msg)
        verdict = self.gate.admit(contract.parse_sim_frame_id(msg.header.frame_id), decoded.stamp_ns, decoded.reason)
        if not verdict.accepted:
            self._warn("malformed" if verdict.malformed else "stray",
                       f"ignored state (frame_id {msg.header.frame_id!r}): {verdict.reason} "
                       f"({self.gate.stray} stray, {self.gate.malformed} malformed so far)")
            return
        self._last_stamp = decoded.stamp_ns
        if self._watchdog.is_canceled() and not self.core.lockstep:
            self._watchdog.reset()
        self._forward(self.core.on_state(decoded.stamp_ns, time.monotonic(), verdict.epoch))

    def _on_candidate(self, name: str, msg: JointState) -> None:
        frame = contract.parse_sim_frame_id(msg.header.frame_id)
        if msg.header.frame_id == "":
            epoch = self.gate.epoch or 0  # a tool that does not say: taken as answering the current epoch
        elif frame is not None and self.gate.accepts_applied(frame):
            epoch = frame[1]
        else:
            self.stray_candidates += 1
            self._warn("candidate", f"ignored {name} candidate of another run (frame_id {msg.header.frame_id!r})")
            return
        decoded = contract.flap_from_msg(msg)
        self._forward(self.core.on_candidate(name, decoded.stamp_ns, decoded.value if decoded.ok else None,
                                             epoch, time.monotonic()))

    def _on_timer(self) -> None:
        self._forward(self.core.on_tick(time.monotonic()))

    def _warn(self, key: str, text: str) -> None:
        """Log a warning at most once a second per kind (a flood of stray messages must not flood the log)."""
        if self._warnings.allows(key, time.monotonic()):
            self.get_logger().warning(text)

    def _status_values(self, event: MuxEvent | None) -> dict[str, Any]:
        """Key-values of a diagnostics status: about ``event``, or the periodic one (None)."""
        core = self.core
        changes = [e for e in core.events if e.changes_active]
        last_change = changes[-1].stamp_ns if changes else 0
        return {contract.KEY_EVENT: event.kind if event else contract.EVENT_PERIODIC, contract.KEY_ACTIVE: core.active,
                contract.KEY_ACTIVE_CONTROLLER: event.active if event else core.active,
                contract.KEY_ACTIVE_SINCE: event.stamp_ns if event and event.kind != "refused" else last_change,
                contract.KEY_PREVIOUS: event.previous if event else core.active,
                contract.KEY_STAMP: event.stamp_ns if event else self._last_stamp,
                contract.KEY_REASON: event.reason if event else "",
                contract.KEY_REQUESTED: event.requested if event else "",
                contract.KEY_FALLBACKS: core.fallbacks, contract.KEY_FORWARDED: core.forwarded,
                contract.KEY_HELD: core.held, contract.KEY_ZERO_FLAP: core.zero_flap,
                contract.KEY_REFUSED_SWITCHES: core.refused_switches, contract.KEY_STRAY_STATES: self.gate.stray,
                contract.KEY_STRAY_CANDIDATES: self.stray_candidates, contract.KEY_REJECTED: self.rejected,
                contract.KEY_RUN_ID: self.gate.run_id or ""}

    def _publish_event(self, event: MuxEvent) -> None:
        if event.changes_active:
            self.active_pub.publish(ifc.active_controller_msg(event.describe()))
        log = self.get_logger().info if event.kind == "switch" else self.get_logger().warn
        if event.kind == "refused":
            log(f"refused: switch to {event.requested} at stamp {event.stamp_ns} ns ({event.reason})")
        else:
            log(f"{event.kind}: {event.previous} -> {event.active} at stamp {event.stamp_ns} ns ({event.reason})")
        level = contract.ERROR if event.kind == "safe" else contract.OK if event.kind == "switch" else contract.WARN
        status = ifc.diagnostic_status(NODE_NAME, f"{event.kind}: {event.describe()}", self._status_values(event),
                                       level=level)
        self.diag_pub.publish(ifc.diagnostic_array([status], event.stamp_ns))

    def _publish_events(self) -> None:
        while self._published_events < len(self.core.events):
            self._published_events += 1
            self._publish_event(self.core.events[self._published_events - 1])
        while self._published_refusals < len(self.core.refusals):
            self._published_refusals += 1
            self._publish_event(self.core.refusals[self._published_refusals - 1])

    def _publish_periodic(self) -> None:
        """The counters about once a second, and within 0.1 s of any change (the last ones reach the bag)."""
        c = self.core
        counters = (c.active, c.fallbacks, c.held, c.zero_flap, c.refused_switches, self.gate.stray,
                    self.rejected, self.stray_candidates, self.gate.run_id)
        now = time.monotonic()
        if counters == self._periodic_sent and now - self._periodic_wall < 1.0:
            return
        self._periodic_sent, self._periodic_wall = counters, now
        status = ifc.diagnostic_status(NODE_NAME, f"active: {self.core.active}", self._status_values(None))
        self.diag_pub.publish(ifc.diagnostic_array([status], self._last_stamp))


def main(args: list[str] | None = None) -> int:
    return spin_node(FlapMuxNode, NODE_NAME, args)


if __name__ == "__main__":
    sys.exit(main())
