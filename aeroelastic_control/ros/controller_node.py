"""One ROS adapter for every controller core: ``lqr_node``, ``volterra_mpc_node``, ``open_loop_node``.

The node knows nothing about the controller it holds: it builds it through
the scenario, from the controller types of :data:`aeroelastic_control.core.registry.CONTROLLER_TYPES`,
and drives it through the :class:`~aeroelastic_control.core.controller.Controller`
interface, exactly as the in-process runner does.

Topics
    subscribes ``/aeroelastic/state``, ``/aeroelastic/flap_applied``,
    ``/aeroelastic/pitch_ref`` (latched; see "Reference" below; 0 without a
    scenario file until a value arrives) and
    ``/aeroelastic/airspeed`` (latched; see "Airspeed" below); publishes
    ``/controllers/<controller_name>/flap_cmd`` stamped with the state it
    answers (and that state's frame_id, ``"<run_id>/<epoch>"``, so the mux
    can tell an answer to a state before a reset from one after it), and
    ``/diagnostics`` at ``diagnostics_rate_hz`` (default 10 Hz; <= 0: once per
    answered state), each status holding the answers since the last one in its
    batch keys (:mod:`aeroelastic_control.core.report_batch`; the batch of the
    scenario's final state goes out at once), and the latest answer's keys (status name
    ``controllers/<controller_name>``, keys ``stamp_ns``, ``solve_time_ms``,
    ``status``, ``pitch_ref_rad`` (the reference this answer used), ``iterations``,
    ``rejected_inputs``, ``steps``, ``not_ok``, ``command_rad``, ``stray_states``,
    ``stray_applied``, ``epoch``, ``airspeed_m_s`` (the airspeed last told to the controller);
    the keys :mod:`aeroelastic_control.analysis.bag_analysis` reads).

State source
    parameter ``state_source``: ``true`` reads ``/aeroelastic/state``, ``estimate`` the state estimator's
    ``/aeroelastic/state_estimate`` instead (same format, stamps and frame_ids); empty (the default): the
    scenario's ``state_source`` of this controller (``estimate`` when the scenario has a ``sensor``). Fixed
    while the node runs.

Which writers count
    States from the simulator's writer (node ``sim_node``; with ``state_source: estimate``, estimates from
    the estimator's, ``state_estimator``) and applied flaps from the simulator's, by their DDS GIDs learned
    from the graph at each topic's first message (:mod:`aeroelastic_control.ros.writer_check`); parameter
    ``trusted_writers`` (``'<topic>=<node>'`` entries, ``'<topic>=*'``: any writer; fixed) names others, e.g.
    ``aeroelastic_replay`` for a replayed bag. Any other writer's messages, one copying the run's frame_id
    included, are dropped and counted in ``rejected_inputs``.

Which states count
    Only the simulator's, as :class:`aeroelastic_control.loop.standby.StateGate`
    rules: decoded, on the step grid (and within the scenario's run when a
    scenario is given), from the run locked on to (parameter ``run_id``, or
    the first valid state's), not a repeat of a step already taken. A new
    epoch of the run (the simulator's reset service) restarts the
    controller. Ignored states are counted (``stray_states``) and logged at
    most once a second; applied flaps of another run likewise (``stray_applied``).

Hot standby
    Every controller node answers every state, active or not, and before
    answering state k it is told the flap actually applied over step k-1
    (``observe_applied``), so an inactive controller follows the plant as if
    it had been in charge and a switch to it is bumpless. State k is
    answered only once the applied flap of step k-1 has arrived (or after
    ``applied_wait_s``, default 0.2 s, without it, e.g. when replaying a bag
    that has none):
    that ordering is what makes a ROS run equal the in-process one. The
    ordering is :class:`aeroelastic_control.loop.standby.StandbyCore` (no ROS).

Airspeed
    Before answering the state of step k, a controller with ``set_airspeed``
    is told the airspeed of step k when it differs from the last one told
    (:class:`~aeroelastic_control.core.controller.AirspeedFollower`, as in
    process). That airspeed is the scenario's at step k (its airspeed
    profile, or its constant airspeed), taken from the state's stamp, so it
    is step-exact and a ROS run equals the in-process one whatever order the
    topics arrive in. ``/aeroelastic/airspeed`` is for what the scenario does
    not know: a value the scenario never gives at any step (the simulator's
    ``airspeed`` parameter changed at runtime, or a node started without
    the simulator's scenario) overrides it, and from then on each state is
    answered at the latest value received (applied from the next state
    answered, not step-exact); so does a runtime change of this node's own
    ``airspeed`` parameter (:class:`~aeroelastic_control.core.controller.StepSchedule`).
    A controller without ``set_airspeed`` is not told and keeps its model.

Reference
    State k is answered with the scenario's pitch reference of step k, by
    the same rule (:class:`~aeroelastic_control.core.controller.StepSchedule`):
    ``/aeroelastic/pitch_ref`` (which the runner publishes at each step the
    scenario changes it) overrides it only with a value the scenario never
    gives, from the next state received on. So a hot standby that lags
    behind the loop answers each earlier state with that state's reference,
    not with a later one that reached it first.

Service
    ``~/ready`` (std_srvs/Trigger): whether the candidates' readers are
    matched yet (:mod:`aeroelastic_control.ros.readers_gate`).

Parameters
    ``controller_name`` (topic name; default from the executable),
    ``min_command_subscribers`` (answer only once this many readers of the
    candidate topic are matched; default 1), ``run_id`` (the simulator run
    to follow; default empty: the first valid state's),
    ``scenario`` + optional ``scenario_controller`` and ``scenario_overrides``
    (``dotted.key=value`` strings, as ``aeroelastic run --set``): take the
    plant and this controller's options from a scenario file (what
    ``aeroelastic run --ros`` does); otherwise ``airspeed``, ``nonlinear``, ``dt``, ``flap_limit_deg``,
    ``flap_rate_limit_deg_s`` (<= 0: none) and ``options.<key>`` (the
    controller's scenario options, nested keys dotted, e.g.
    ``options.qmax.pitch_deg``), loadable from a ``config/params/*.yaml`` file.
    Any parameter change rebuilds and validates the controller in the
    set-parameters callback; an invalid change is refused with the reason
    (``airspeed`` alone is applied in place when the controller supports
    ``set_airspeed``, keeping its state).
"""

from __future__ import annotations

import math
import time
from typing import Any, Mapping

from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from aeroelastic_control.ros import messages as ifc
from aeroelastic_control.core import contract
from aeroelastic_control.core.controller import AirspeedFollower, Controller, StepSchedule
from aeroelastic_control.core.dotted import unflatten
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.plant_defaults import PLANT_DEFAULTS
from aeroelastic_control.core.timebase import StepClock
from aeroelastic_control.core.trusted_writers import expected_writers
from aeroelastic_control.core.validation import ParameterSpec, node_names, rate_hz
from aeroelastic_control.ros.node_main import spin_node
from aeroelastic_control.ros.answering_node import ANSWERING_PARAMETERS, AnsweringNode
from aeroelastic_control.ros.writer_check import WriterCheck
from aeroelastic_control.simulation.scenario import Scenario, load_scenario
from aeroelastic_control.loop.standby import Answer, ControllerAnswerer, StateGate
from aeroelastic_sim.model import check_airspeed

PLANT_PARAMETERS: dict[str, Any] = PLANT_DEFAULTS
"""The plant parameters of a node without a scenario file, and their defaults."""
PARAMETERS: dict[str, ParameterSpec] = {
    **ANSWERING_PARAMETERS,
    "controller_name": ParameterSpec("", "Its name in the topics (default: from the executable)"),
    "scenario_controller": ParameterSpec("", "The scenario's controller it runs (default: controller_name)"),
    "min_command_subscribers": ParameterSpec(1, "Answer only once this many readers of the candidates are matched"),
    "state_source": ParameterSpec("", "true or estimate (empty: the scenario's for this controller)"),
    **{key: ParameterSpec(value, f"Plant without a scenario file: {key}") for key, value in PLANT_PARAMETERS.items()},
}
"""Its parameters (besides ``options.<key>``, the controller's options without a scenario file)."""


def controller_writers(state_topic: str, entries: Any) -> dict[str, str]:
    """The writers a controller takes its inputs from: the simulator's states (or the estimator's estimates)
    and applied flaps; parameter ``trusted_writers`` over them."""
    source = contract.ESTIMATOR_NODE if state_topic == contract.STATE_ESTIMATE_TOPIC else contract.SIM_NODE
    return expected_writers({state_topic: source, contract.FLAP_APPLIED_TOPIC: contract.SIM_NODE}, entries)


def scenario_for(ctype: str, name: str, plant: Mapping[str, Any], options: Mapping[str, Any]) -> Scenario:
    """A one-controller scenario from node parameters (validates everything)."""
    rate = plant["flap_rate_limit_deg_s"]
    doc = {
        "plant": {"airspeed": plant["airspeed"], "nonlinear": plant["nonlinear"], "dt": plant["dt"],
                  "flap_limit_deg": plant["flap_limit_deg"],
                  "flap_rate_limit_deg_s": rate if rate and rate > 0 else None},
        "duration": plant["dt"],
        "controllers": {name: {"type": ctype, **options}},
        "active": name,
    }
    return Scenario.from_dict(doc)


class ControllerNode(AnsweringNode):
    """Generic controller node (see module docstring)."""

    def __init__(self, ctype: str, default_name: str, **kwargs: Any) -> None:
        # kwargs: further rclpy Node options (stack_container gives each node its cli_args)
        super().__init__(contract.controller_node_name(default_name), allow_undeclared_parameters=True,
                         automatically_declare_parameters_from_overrides=True, **kwargs)
        self.ctype = ctype
        ifc.declare_parameters(self, PARAMETERS, {"controller_name": default_name})
        self.controller_name = self.get_parameter("controller_name").value
        contract.controller_cmd_topic(self.controller_name)  # validates the name
        run_id = self.get_parameter("run_id").value
        if not isinstance(run_id, str):
            raise ConfigError(f"parameter 'run_id' must be a string, got {run_id!r}")
        controller, self.scenario = self._build(self._current_parameters())
        self.state_source = self._state_source()
        clock = StepClock.from_seconds(self.scenario.plant.dt)
        # The run's length is known only from a scenario file (a parameter-built one is a single step).
        max_step = self.scenario.steps if self.get_parameter("scenario").value else None
        self._start_answering(ControllerAnswerer(controller), StateGate(clock.dt_ns, run_id=run_id, max_step=max_step),
                              self.scenario.plant.airspeed, lambda k: self.scenario.airspeed_at_step(k),
                              lambda value: self.scenario.airspeed_is_scheduled(value))
        self.add_on_set_parameters_callback(self._on_set_parameters)

        # The reference of step k is the scenario's (the runner publishes the same values at their steps, but on
        # DDS a value may reach this node before or after a state, and a lagging standby takes a later value
        # before earlier states): /aeroelastic/pitch_ref only overrides it with a value the scenario never gives.
        self.references = StepSchedule(self.scenario.reference_at_step, self.scenario.reference_is_scheduled)
        self.not_ok = 0
        peers = node_names(self.get_parameter("peer_nodes").value, "peer_nodes")
        self.cmd_pub = self.create_publisher(JointState, contract.controller_cmd_topic(self.controller_name),
                                             ifc.COMMAND_QOS)
        rate = rate_hz(self.get_parameter("diagnostics_rate_hz").value, "diagnostics_rate_hz", "every answer")
        self._start_reporting(self.cmd_pub, lambda: self.get_parameter("min_command_subscribers").value, peers,
                              contract.controller_status_name(self.controller_name), rate, batched=True,
                              max_step=max_step)
        self.create_subscription(Float64, contract.PITCH_REF_TOPIC, self._on_reference, ifc.LATCHED_QOS)
        # The true state, or the state estimator's estimate of it (same format, stamps and frame_ids); each
        # input from its own writer only (the simulator's, the estimator's): writer_check.
        state_topic = contract.STATE_ESTIMATE_TOPIC if self.state_source == "estimate" else contract.STATE_TOPIC
        writers = WriterCheck(self, controller_writers(state_topic, self.get_parameter("trusted_writers").value))
        self._start_inputs(writers, state_topic, self._on_state, lambda: self.get_parameter("applied_wait_s").value)
        self.get_logger().info(f"{ctype} controller '{self.controller_name}' ready, publishing on "
                               f"{contract.controller_cmd_topic(self.controller_name)}")

    @property
    def controller(self) -> Controller:
        """The controller core in use."""
        return self.core.answerer.controller

    # ------------------------------------------------------------------ parameters
    def _current_parameters(self) -> dict[str, Any]:
        return {name: p.value for name, p in self.get_parameters_by_prefix("").items()}

    def _build(self, params: Mapping[str, Any]) -> tuple[Controller, Scenario]:
        scenario_file = params.get("scenario") or ""
        if scenario_file:
            overrides = [o for o in (params.get("scenario_overrides") or []) if o]
            scenario = load_scenario(scenario_file, overrides, warnings=False)
            entry = params.get("scenario_controller") or params["controller_name"]
            if entry not in scenario.controllers:
                raise ConfigError(f"parameter 'scenario_controller': {entry!r} is not a controller of "
                                  f"{scenario_file} (has: {', '.join(scenario.controllers)})")
            if scenario.controllers[entry]["type"] != self.ctype:
                raise ConfigError(f"parameter 'scenario_controller': {entry!r} in {scenario_file} is of type "
                                  f"{scenario.controllers[entry]['type']!r}, this node runs {self.ctype!r}")
            # A solve's wall-time budget only in a realtime run: in lockstep the simulator waits for the answer.
            return scenario.build_controller(entry, realtime=scenario.timing == "realtime"), scenario
        plant = {key: params[key] for key in PLANT_PARAMETERS}
        options = unflatten(params, "options")
        name = params["controller_name"]
        scenario = scenario_for(self.ctype, name, plant, options)
        return scenario.build_controller(name, realtime=True), scenario  # no scenario: its timing is unknown

    def _state_source(self) -> str:
        """Parameter ``state_source`` (``true`` or ``estimate``); empty: the scenario's for this controller."""
        value = self.get_parameter("state_source").value
        if value == "" or value is None:
            entry = self.get_parameter("scenario_controller").value or self.controller_name
            return self.scenario.state_sources.get(entry, "true")
        value = "true" if value is True else value
        if value not in ("true", "estimate"):
            raise ConfigError(f"parameter 'state_source' must be true or estimate, got {value!r}")
        return value

    def _on_set_parameters(self, changes: list[Parameter]) -> SetParametersResult:
        params = self._current_parameters()
        for p in changes:
            params[p.name] = p.value
        names = {p.name for p in changes}
        fixed = sorted(names & {"controller_name", "dt", "run_id", "state_source", "diagnostics_rate_hz",
                                "trusted_writers"})
        if fixed:
            return SetParametersResult(successful=False,
                                       reason=f"{', '.join(fixed)} cannot change while the node runs")
        try:
            if names == {"airspeed"} and hasattr(self.controller, "set_airspeed"):
                airspeed = check_airspeed(params["airspeed"], "parameter 'airspeed'")
                self.follower.set_if_changed(self.controller, airspeed)
                self.airspeed.override = airspeed
                return SetParametersResult(successful=True)
            controller, scenario = self._build(params)
        except (ConfigError, ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.core.replace_answerer(ControllerAnswerer(controller))
        self.scenario = scenario
        self.follower = AirspeedFollower(scenario.plant.airspeed)  # what the new controller is built for
        self.get_logger().info(f"parameters {sorted(names)} changed: controller rebuilt")
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ inputs
    def _on_reference(self, msg: Float64) -> None:
        decoded = contract.pitch_ref_from_msg(msg)
        if decoded.ok:
            overriding = self.references.override is not None
            if self.references.offer(decoded.value) and not overriding:
                self.get_logger().info(f"pitch reference {decoded.value:g} rad from {contract.PITCH_REF_TOPIC} is not "
                                       "the scenario's at any step: following the topic from now on")
        else:
            self.rejected_values += 1
            self._warn("reference", f"rejected pitch reference: {decoded.reason}")

    def _on_state(self, msg: JointState) -> None:
        """Offer a state to the core (the base answers: :meth:`AnsweringNode._on_input`)."""
        decoded = contract.state_from_msg(msg)
        # The reference of the state's step goes with it (an override: the one in force when it arrived).
        reference = self.references.at_step(max(decoded.stamp_ns, 0) // self.core.gate.dt_ns)
        verdict = self.core.offer_state(contract.parse_sim_frame_id(msg.header.frame_id), decoded.stamp_ns,
                                        decoded.value, decoded.reason, time.monotonic(), reference)
        if not verdict.accepted:
            self._warn("malformed" if verdict.malformed else "stray",
                       f"ignored state (frame_id {msg.header.frame_id!r}): {verdict.reason} "
                       f"({self.core.stray_states} stray so far)")

    # ------------------------------------------------------------------ the control step
    def _publish(self, answer: Answer) -> None:
        info = answer.info
        if not info.ok:
            self.not_ok += 1
        frame = contract.sim_frame_id(self.core.gate.run_id or "", answer.state.epoch)
        self.cmd_pub.publish(ifc.flap_to_msg(answer.value, answer.stamp_ns, frame))
        solve_ms = info.time_s * 1e3 if info.time_s is not None else math.nan
        values = {contract.KEY_STAMP: answer.stamp_ns, contract.KEY_SOLVE_TIME: solve_ms,
                  contract.KEY_STATUS: info.status, contract.KEY_REFERENCE: answer.state.reference,
                  contract.KEY_ITERATIONS: info.iterations, contract.KEY_REJECTED: self.rejected,
                  contract.KEY_STEPS: self.core.steps, contract.KEY_NOT_OK: self.not_ok,
                  contract.KEY_COMMAND: answer.value, contract.KEY_STRAY_STATES: self.core.stray_states,
                  contract.KEY_STRAY_APPLIED: self.core.stray_applied, contract.KEY_EPOCH: answer.state.epoch,
                  contract.KEY_AIRSPEED: self.follower.airspeed}
        self._report(answer, values)


def run(ctype: str, default_name: str, args: list[str] | None = None) -> int:
    """Entry point shared by the controller executables."""
    return spin_node(lambda: ControllerNode(ctype, default_name), contract.controller_node_name(default_name), args)
