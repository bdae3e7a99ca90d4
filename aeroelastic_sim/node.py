"""``sim_node``: the plant simulator as a ROS 2 node (a thin adapter around :class:`Simulator`).

Topics (docs/ros_interface.md, names and QoS from :mod:`aeroelastic_control.interfaces`):

* publishes ``/aeroelastic/state`` (state k, stamp ``k * dt`` exactly, integer
  ns), ``/aeroelastic/flap_applied`` (the flap held over step k, stamp of
  step k), both with frame_id ``"<run_id>/<epoch>"``, ``/clock`` (simulation
  time) and ``/diagnostics`` (status ``"sim_node: simulator"``, about once a
  second and once more at the end);
* subscribes ``/aeroelastic/flap_cmd`` (stamp = the state it answers) and
  applies only the flap mux's commands for this run (frame_id
  ``"<run_id>/flap_mux"``); anything else there is rejected and counted
  (``rejected_inputs`` and ``foreign_commands``) and never ends a lockstep
  wait, so a second writer cannot drive the plant;
* services ``~/reset`` (std_srvs/Trigger): restart from the initial state at
  t = 0 (parameters such as airspeed keep their current values; counters
  other than ``steps`` keep counting) in a new epoch (the explicit reset
  event consumers restart on), and ``~/resume`` (see holds below).

Identity
    ``run_id`` (parameter; default: 12 random hex digits) names this run in
    every frame_id; ``epoch`` starts at 0 and counts resets. Consumers
    (:class:`aeroelastic_control.standby.StateGate`) ignore states of any
    other run, so a replayed bag or a second simulator cannot corrupt a live loop.

Start-up
    The node publishes no state until at least ``min_state_subscribers``
    subscribers of ``/aeroelastic/state`` and ``min_command_publishers``
    publishers of ``/aeroelastic/flap_cmd`` are *matched* with its own
    endpoints (DDS matching, not just graph discovery), so state 0 reaches
    them. It then publishes /clock and state 0 (the initial state). A runner
    sets ``min_state_subscribers`` to every state reader it starts (each
    controller, the mux, the recorder, itself). The other half of the
    contract is the peers': a node that answers states must answer only once
    its own command publisher is matched (``get_subscription_count() >= 1``),
    since the topics are volatile and an answer published before that is lost.

Timing ``lockstep``
    After publishing state k the node waits for a flap command stamped
    ``k * dt``; on arrival it steps, publishes flap_applied (stamp k), then
    /clock and state k+1, and waits again. Commands with any other stamp are
    stale and ignored (counted). If no answer arrives within
    ``lockstep_timeout_s`` of wall time, the last valid command is held for
    the step and a miss is counted. Runs are deterministic (the trajectory is
    the in-process :class:`Simulator`'s, bit for bit) and as fast as the
    controllers answer. With ``hold_at_steps`` the node stops after taking
    step k-1 (flap_applied k-1 is out) and publishes state k only when
    ``~/resume`` is called, so a runner can switch controllers or change the
    reference exactly at step k; no lockstep timeout runs while holding, and
    ``~/resume`` is refused (success false, with the reason) when not holding.
    A hold that lasts ``hold_timeout_s`` (30 s) without ``~/resume`` (the
    runner died) ends the run with phase ``failed``, the reason in the final
    diagnostics (``reason``), and ``main`` returns 1 with ``exit_on_finish``.

Timing ``realtime``
    A wall-clock timer at 1/dt takes one step per tick with the newest valid
    command received (stamp <= current state); a tick at which no answer to
    the current state has arrived counts a deadline miss.

Bad commands (wrong joint names or sizes, non-finite values) are rejected,
counted (``rejected_inputs``) and logged, never integrated; in lockstep a
rejected answer to the current state ends the wait and the last valid
command is held, so the run goes on. With ``duration_s > 0`` the node stops
after that many seconds of simulated time (the last state published is step
``duration_s / dt``, so a 10 s run has 1001 states and 1000 applied flaps)
and publishes nothing more; with ``exit_on_finish`` ``main`` then returns 0.
A step whose state is not finite or has ``|pitch| > pitch_stop_deg`` (45
deg by default, or the scenario's ``plant.pitch_stop_deg``; beyond it the
model means nothing) also ends the run: phase ``diverged``, diagnostics
level ERROR with ``diverged_at_s``; neither that state nor the flap that
led to it is published (no non-finite state ever is), and ``main`` returns 0
with ``exit_on_finish`` (the run's outcome is in the diagnostics).

Diagnostics keys: ``phase`` (waiting, running, holding, finished, diverged,
failed), ``timing``, ``t_sim_s``, ``step``, the counters of
:class:`aeroelastic_sim.stepper.SimCounters` (``steps``, ``total_steps``,
``misses``, ``rejected_inputs``, ``foreign_commands``, ``deadline_misses``,
``stale``, ``resets``), ``diverged_at_s`` (empty unless diverged),
``run_id``, ``epoch``, ``reason`` (why it failed), ``airspeed_m_s``,
``flap_applied_rad``.

Parameters are listed in :data:`aeroelastic_sim.sim_config.PARAMETERS` (with units); a ``scenario``
file, when given, supplies the plant, initial state, duration and timing.
Bad parameter values at start-up print one line naming the parameter and
exit with code 2 (no traceback); bad runtime sets are refused with a reason
and change nothing. ``main`` exits cleanly (code 0) on SIGINT and SIGTERM.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import replace
from typing import Any, Sequence

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from diagnostic_msgs.msg import DiagnosticArray  # noqa: I001 - grouped with the other message types

from aeroelastic_control import interfaces as ifc
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.timebase import NS_PER_S
from aeroelastic_sim import stepper
from aeroelastic_sim.sim_config import (PARAMETERS, SCENARIO_REPLACES, TIMING_MODES, ParameterSpec,  # noqa: F401
                                        SimNodeConfig, check_timeout, validate_runtime_change)
from aeroelastic_sim.stepper import SimCounters

NODE_NAME = ifc.SIM_NODE


# --------------------------------------------------------------------------- the node

class SimNode(Node):
    """The simulator node; see the module docstring for the contract."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        values = {}
        for name, spec in PARAMETERS.items():
            # Dynamic typing so that "-p airspeed:=12" (an integer) is accepted and
            # every type error is reported by our validation, naming the parameter.
            descriptor = ParameterDescriptor(description=spec.description, dynamic_typing=True,
                                             read_only=not spec.runtime)
            values[name] = self.declare_parameter(name, spec.default, descriptor).value
        if self.get_parameter("use_sim_time").value:
            raise ConfigError("parameter 'use_sim_time' must be false: sim_node is the source of /clock")
        self.config = SimNodeConfig.from_parameters(values)
        self.step_clock = self.config.clock
        self.sim = self.config.make_simulator()
        self.counters = SimCounters()
        # waiting -> running (<-> holding) -> finished | diverged | failed; reset: -> running
        self.phase = "waiting"
        self.epoch = 0  # counts resets: the frame_id of every state and applied flap is "<run_id>/<epoch>"
        self._mux_frame = ifc.mux_frame_id(self.config.run_id)
        self._failure = ""  # why the run failed (phase failed)
        self.done = Future()
        """Completed when the run is finished and ``exit_on_finish`` is set."""
        self._command = 0.0  # last valid command, rad (what is held on a miss or rejection)
        self._answered = False  # realtime: the answer to the current state has arrived
        self._started_wall = 0.0
        self._last_warn: dict[str, float] = {}

        self._state_pub = self.create_publisher(JointState, ifc.STATE_TOPIC, ifc.STATE_QOS)
        self._applied_pub = self.create_publisher(JointState, ifc.FLAP_APPLIED_TOPIC, ifc.STATE_QOS)
        self._clock_pub = self.create_publisher(Clock, ifc.CLOCK_TOPIC, ifc.CLOCK_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, ifc.DIAGNOSTICS_TOPIC, ifc.DIAGNOSTICS_QOS)
        self._cmd_sub = self.create_subscription(JointState, ifc.FLAP_CMD_TOPIC, self._on_command, ifc.COMMAND_QOS)
        self._reset_srv = self.create_service(Trigger, "~/reset", self._on_reset)
        self._resume_srv = self.create_service(Trigger, "~/resume", self._on_resume)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self._step_timer = None  # lockstep timeout, or the realtime tick
        self._wait_started = time.monotonic()
        # Matching is polled: rclpy has no matched-event callback on every RMW, and 10 ms is short
        # against the ~0.5 s a peer process needs to start.
        self._wait_timer = self.create_timer(0.01, self._poll_peers)
        self._diag_timer = self.create_timer(self.config.diagnostics_period_s, self._publish_diagnostics)
        self._hold_timer = self.create_timer(self.config.hold_timeout_s, self._on_hold_timeout)
        self._hold_timer.cancel()
        c = self.config
        self.get_logger().info(
            f"{c.timing}, dt = {c.clock.dt} s, U = {c.airspeed} m/s, {'nonlinear' if c.nonlinear else 'linear'}, "
            f"x0 = {list(c.initial_state)}, flap limit {math.degrees(c.limits.flap_limit):g} deg, rate limit "
            f"{'none' if c.limits.flap_rate_limit is None else f'{math.degrees(c.limits.flap_rate_limit):g} deg/s'}"
            f", duration {'forever' if c.n_steps is None else f'{c.n_steps} steps'}, run id {c.run_id}; waiting for "
            f"{c.min_state_subscribers} state subscriber(s) and {c.min_command_publishers} command publisher(s)")
        if values["scenario"]:
            self.get_logger().info(f"plant, initial state, duration and timing from {values['scenario']} (ignoring "
                                   f"the node parameters {', '.join(SCENARIO_REPLACES)})")
        if c.hold_at_steps and c.timing != "lockstep":
            self.get_logger().warning("hold_at_steps is ignored in realtime timing")

    # ------------------------------------------------------------------ start-up

    def _poll_peers(self) -> None:
        subs = self._state_pub.get_subscription_count()
        pubs = self._cmd_sub.get_publisher_count()
        c = self.config
        applied_subs = self._applied_pub.get_subscription_count()
        clock_subs = self._clock_pub.get_subscription_count()
        if subs >= c.min_state_subscribers and pubs >= c.min_command_publishers and \
                applied_subs >= c.min_applied_subscribers and clock_subs >= c.min_clock_subscribers:
            self._start()
        elif c.start_timeout_s > 0 and time.monotonic() - self._wait_started > c.start_timeout_s:
            self.get_logger().warning(f"starting without all peers after {c.start_timeout_s} s: {subs} state "
                                      f"subscriber(s), {pubs} command publisher(s) matched")
            self._start()

    def _start(self) -> None:
        self._wait_timer.cancel()
        self.destroy_timer(self._wait_timer)
        self.phase = "running"
        self._started_wall = time.monotonic()
        if self.config.timing == "lockstep":
            self._step_timer = self.create_timer(self.config.lockstep_timeout_s, self._on_timeout)
        else:
            self._step_timer = self.create_timer(self.step_clock.dt, self._on_tick)
        self.get_logger().info("peers matched, started")
        self._publish_state()

    # ------------------------------------------------------------------ stepping

    @property
    def frame_id(self) -> str:
        """frame_id of this run's states and applied flaps now: ``"<run_id>/<epoch>"``."""
        return ifc.sim_frame_id(self.config.run_id, self.epoch)

    def _publish_state(self) -> None:
        """Publish /clock and the current state (clock first: sim-time users see the time before the sample)."""
        ns = self.step_clock.ns(self.sim.step_index)
        self._clock_pub.publish(ifc.clock_msg(ns))
        self._state_pub.publish(ifc.state_to_msg(self.sim.state, ns, self.frame_id))
        self._answered = False

    def _advance(self, command: float) -> None:
        """Take one step with ``command`` (a valid rad value) and publish its results."""
        k = self.sim.step_index
        applied = self.sim.step(command)
        self.counters.steps += 1
        self.counters.total_steps += 1
        if self.sim.diverged:
            # Beyond pitch_stop_deg (or not finite) the model means nothing: stop, and publish neither
            # that state nor the flap that led to it (a run keeps the samples before the stop).
            self.get_logger().error(f"diverged: the state at t = {self.sim.t:.6g} s is beyond pitch_stop_deg = "
                                    f"{self.config.pitch_stop_deg:g} deg or not finite: {list(self.sim.state)}")
            self._finish("diverged")
            return
        self._applied_pub.publish(ifc.flap_to_msg(applied, self.step_clock.ns(k), self.frame_id))
        if self.config.timing == "lockstep" and self.sim.step_index in self.config.hold_at_steps:
            # Hold before publishing state k: nobody can answer it yet, so no lockstep timeout either;
            # a hold that lasts hold_timeout_s (the runner is gone) ends the run as failed.
            self.phase = "holding"
            self._step_timer.cancel()
            self._hold_timer.reset()
            return
        self._release()

    def _on_hold_timeout(self) -> None:
        self._hold_timer.cancel()
        if self.phase != "holding":
            return
        self._failure = (f"held before step {self.sim.step_index} for {self.config.hold_timeout_s:g} s without "
                         f"~/resume (the runner is gone?)")
        self.get_logger().error(f"failed: {self._failure}")
        self._finish("failed")

    def _release(self) -> None:
        """Publish the current state and continue (or finish)."""
        self._publish_state()
        if self.config.n_steps is not None and self.sim.step_index >= self.config.n_steps:
            self._finish()
        elif self.config.timing == "lockstep":
            self._step_timer.reset()  # the timeout counts from the publication of the new state

    def _on_command(self, msg: JointState) -> None:
        if self.phase != "running":
            return
        decoded = ifc.flap_from_msg(msg)
        current = self.step_clock.ns(self.sim.step_index)
        realtime = self.config.timing == "realtime"
        verdict = stepper.classify_command(msg.header.frame_id, self._mux_frame, decoded.ok, decoded.stamp_ns,
                                           current, realtime)
        self.counters.count(verdict)
        if verdict == stepper.FOREIGN:
            # Not this run's mux: never applied, and it does not end the wait for the mux's answer.
            self._warn("foreign", f"rejected flap command from frame_id {msg.header.frame_id!r} (only "
                                  f"{self._mux_frame!r} is applied); {self.counters.foreign_commands} so far")
            return
        if verdict == stepper.MALFORMED:
            self._warn("rejected", f"rejected flap command (stamp {decoded.stamp_ns} ns): {decoded.reason}; "
                                   f"holding {self._command!r} rad")
            value = self._command
        elif verdict in (stepper.CURRENT, stepper.LATE):
            # A late answer (realtime) is still the controller's newest word: held from the next tick.
            value = self._command = decoded.value
        else:
            return  # stale
        if decoded.stamp_ns == current:
            if realtime:
                self._answered = True
            else:
                self._advance(value)

    def _on_timeout(self) -> None:
        if self.phase != "running":
            return
        self.counters.misses += 1
        self._warn("miss", f"no answer to the state at t = {self.sim.t:.6g} s within "
                           f"{self.config.lockstep_timeout_s} s; holding {self._command!r} rad")
        self._advance(self._command)

    def _on_tick(self) -> None:
        if self.phase != "running":
            return
        if not self._answered:
            self.counters.deadline_misses += 1
        self._advance(self._command)

    def _finish(self, phase: str = "finished") -> None:
        self.phase = phase
        if self._step_timer is not None:
            self._step_timer.cancel()
        self._hold_timer.cancel()
        self._diag_timer.cancel()
        wall = time.monotonic() - self._started_wall
        c = self.counters
        self.get_logger().info(
            f"{phase}: {c.steps} steps ({self.sim.t:.6g} s simulated) in {wall:.3f} s wall "
            f"({c.steps / wall if wall > 0 else math.inf:.0f} steps/s); misses {c.misses}, "
            f"rejected {c.rejected_inputs}, deadline misses {c.deadline_misses}, stale {c.stale}")
        self._publish_diagnostics()
        if self.config.exit_on_finish:
            # Reliable delivery of the last samples before the process goes away.
            for pub in (self._state_pub, self._applied_pub, self._clock_pub, self._diag_pub):
                pub.wait_for_all_acked(Duration(seconds=1.0))
            self.done.set_result(phase)

    # ------------------------------------------------------------------ services, parameters, diagnostics

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.sim.reset()
        self._command = 0.0
        self.counters.steps = 0
        self.counters.resets += 1
        self.epoch += 1  # the explicit reset event: consumers restart on the new epoch
        self._failure = ""
        self._hold_timer.cancel()
        if self.phase in ("finished", "diverged", "failed", "holding"):
            self.phase = "running"
            self._diag_timer.reset()
        if self.phase == "running":
            self._step_timer.reset()
            self._started_wall = time.monotonic()
            self._publish_state()
        response.success = True
        response.message = f"restarted from the initial state {list(self.sim.state)} at t = 0"
        self.get_logger().info(response.message)
        return response

    def _on_resume(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """Publish the held state (see ``hold_at_steps``); refused when not holding."""
        if self.phase != "holding":
            response.success = False
            response.message = f"not holding ({self.phase} at step {self.sim.step_index})"
            return response
        self.phase = "running"
        self._hold_timer.cancel()
        response.success = True
        response.message = f"resumed at step {self.sim.step_index}"
        self._release()
        return response

    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            reason = validate_runtime_change(p.name, p.value)
            if reason is not None:
                self.get_logger().warning(f"refused: {reason}")
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: list[Parameter]) -> None:
        for p in params:
            if p.name == "airspeed":
                self.sim.set_airspeed(float(p.value))
                self.get_logger().info(f"airspeed = {float(p.value)} m/s from step {self.sim.step_index}")
            elif p.name == "lockstep_timeout_s" and self.config.timing == "lockstep":
                self.config = replace(self.config, lockstep_timeout_s=float(p.value))
                if self._step_timer is not None:
                    self._step_timer.timer_period_ns = int(float(p.value) * NS_PER_S)
                    if self.phase == "running":
                        self._step_timer.reset()

    def status_values(self) -> dict[str, Any]:
        """Key-values of the diagnostics status."""
        values: dict[str, Any] = {"phase": self.phase, "timing": self.config.timing,
                                  "t_sim_s": self.sim.t, "step": self.sim.step_index}
        values.update(self.counters.as_dict())
        values["diverged_at_s"] = self.sim.diverged_at_s if self.phase == "diverged" else None
        values["run_id"] = self.config.run_id
        values["epoch"] = self.epoch
        values["reason"] = self._failure
        values["airspeed_m_s"] = self.sim.plant.airspeed
        values["flap_applied_rad"] = self.sim.actuator.applied
        return values

    def _publish_diagnostics(self) -> None:
        c = self.counters
        trouble = c.misses + c.rejected_inputs + c.deadline_misses
        level = ifc.ERROR if self.phase in ("diverged", "failed") else ifc.WARN if trouble else ifc.OK
        message = {"waiting": "waiting for peers"}.get(self.phase, self.phase)
        if self._failure:
            message += f": {self._failure}"
        if trouble:
            message += f" ({c.misses} misses, {c.rejected_inputs} rejected, {c.deadline_misses} deadline misses)"
        status = ifc.diagnostic_status(ifc.sim_status_name(self.get_name()), message, self.status_values(),
                                       level=level, hardware_id="aeroelastic_sim")
        self._diag_pub.publish(ifc.diagnostic_array([status], self.get_clock().now().nanoseconds))

    def _warn(self, key: str, text: str) -> None:
        """Log a warning at most once a second per kind (a broken controller must not flood the log)."""
        now = time.monotonic()
        if now - self._last_warn.get(key, -math.inf) >= 1.0:
            self._last_warn[key] = now
            self.get_logger().warning(text)


# --------------------------------------------------------------------------- entry point

def main(args: Sequence[str] | None = None) -> int:
    """Run ``sim_node``; returns the exit code (0; 1 if the run failed; 2 for a bad parameter or argument)."""
    argv = list(sys.argv if args is None else args)
    try:
        with rclpy.init(args=argv):
            try:
                node = SimNode()
            except ConfigError as exc:
                print(f"{NODE_NAME}: error: {exc}", file=sys.stderr)
                return 2
            try:
                rclpy.spin_until_future_complete(node, node.done)
            finally:
                node.destroy_node()
            if node.done.done() and node.done.result() == "failed":
                return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass  # Ctrl-C or SIGTERM: rclpy's signal handler shut the context down
    except RuntimeError as exc:
        # rcl refuses malformed arguments (e.g. "-p initial_state:=[0, 0.1]" mixes int and
        # double) before any node exists (rclpy raises its RCLError, a RuntimeError): a user
        # error, reported like ours.
        if "pars" not in str(exc):
            raise
        print(f"{NODE_NAME}: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
