"""``state_estimator``: the Kalman filter as a ROS 2 node (thin adapter around :mod:`aeroelastic_sim.estimator`).

The filter is the scenario's (:meth:`Scenario.build_estimator`: the ``sensor`` and ``estimator`` sections),
the same object the in-process runner uses, driven in the same order: before the estimate of step k it is
told the flap applied over step k-1 (``observe_applied``) and the airspeed of step k (``set_airspeed``, when
it changes), then updated with the measurement of step k. The ordering and the gating are every answering
node's (:class:`aeroelastic_control.ros.answering_node.AnsweringNode`: a :class:`~aeroelastic_control.loop.standby.StateGate`
on the measurements' frame_id ``"<run_id>/<epoch>"``: a new epoch restarts the filter), so a lockstep run
equals the in-process one.

Topics
    subscribes ``/aeroelastic/measurement`` (the simulator's encoders), ``/aeroelastic/flap_applied`` and
    ``/aeroelastic/airspeed`` (latched; only a value the scenario never gives overrides the scenario's
    airspeed of each step, as in the controller node); publishes ``/aeroelastic/state_estimate`` (the state
    message's format, stamp and frame_id of the measurement it answers: what controllers with
    ``state_source: estimate`` read) and ``/diagnostics`` at ``diagnostics_rate_hz`` (default 10 Hz; <= 0: once
    per estimate), the latest estimate's status, and the one of the run's final step at once (status
    ``state_estimator``,
    keys ``stamp_ns``, ``status`` (``ok``, ``held_non_finite_measurement``, ``no_finite_measurement_yet``),
    ``estimate_std``, ``covariance``, ``update_time_ms``, ``held_measurements``, ``steps``,
    ``rejected_inputs`` (measurements that did not decode or are not finite, bad applied flaps and airspeeds:
    each with a warning, at most one a second per kind; a non-finite measurement of the run is still taken for
    its step, the estimate held on it), ``stray_states``, ``epoch``, ``airspeed_m_s``).

Service
    ``~/ready`` (std_srvs/Trigger): whether the estimate's readers are matched yet
    (:mod:`aeroelastic_control.ros.readers_gate`).

Parameters
    ``scenario`` (required: a scenario file with a ``sensor`` section) and ``scenario_overrides``,
    ``run_id`` (the simulator run to follow; empty: the first valid measurement's),
    ``min_estimate_subscribers`` (publish only once this many readers of the estimate are matched; default
    1), ``peer_nodes`` (the nodes that count for it; empty: any), ``applied_wait_s`` (estimate a measurement
    without the previous applied flap after this wall time, s; default 0.2), ``diagnostics_rate_hz``. A
    scenario without a sensor
    section, like any bad parameter, is refused at start with one line naming it (exit code 2).
"""

from __future__ import annotations

import sys
import time
from typing import Any, Sequence

import numpy as np
from sensor_msgs.msg import JointState

from aeroelastic_control.ros import messages as ifc
from aeroelastic_control.core import contract
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.timebase import StepClock
from aeroelastic_control.core.trusted_writers import expected_writers
from aeroelastic_control.core.validation import ParameterSpec, node_names, rate_hz
from aeroelastic_control.ros.node_main import spin_node
from aeroelastic_control.ros.answering_node import ANSWERING_PARAMETERS, AnsweringNode
from aeroelastic_control.simulation.scenario import load_scenario
from aeroelastic_control.loop.standby import Answer, EstimatorAnswerer, StateGate
from aeroelastic_control.ros.writer_check import WriterCheck

NODE_NAME = contract.ESTIMATOR_NODE
ESTIMATOR_WRITERS = {contract.MEASUREMENT_TOPIC: contract.SIM_NODE, contract.FLAP_APPLIED_TOPIC: contract.SIM_NODE}
"""Its inputs' writers: the simulator's (parameter ``trusted_writers``, ``'<topic>=<node>'`` entries, over them);
any other writer's messages are counted in ``rejected_inputs`` and dropped."""
PARAMETERS: dict[str, ParameterSpec] = {
    **ANSWERING_PARAMETERS,
    "min_estimate_subscribers": ParameterSpec(1, "Publish only once this many readers of the estimate are matched"),
}


class StateEstimatorNode(AnsweringNode):
    """The state estimator node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)  # kwargs: rclpy Node options (a container gives cli_args)
        params = ifc.declare_parameters(self, PARAMETERS)
        scenario_file, run_id, min_readers = params["scenario"], params["run_id"], params["min_estimate_subscribers"]
        overrides = [o for o in params["scenario_overrides"] if o]
        peers = node_names(params["peer_nodes"], "peer_nodes")
        rate = rate_hz(params["diagnostics_rate_hz"], "diagnostics_rate_hz", "every estimate")
        if not isinstance(scenario_file, str) or not scenario_file:
            raise ConfigError("parameter 'scenario': a scenario file with a sensor section is required")
        if not isinstance(run_id, str):
            raise ConfigError(f"parameter 'run_id' must be a string, got {run_id!r}")
        if isinstance(min_readers, bool) or not isinstance(min_readers, int) or min_readers < 0:
            raise ConfigError(f"parameter 'min_estimate_subscribers' must be an integer >= 0, got {min_readers!r}")
        try:
            scenario = load_scenario(scenario_file, overrides, warnings=False)
        except ConfigError as exc:
            raise ConfigError(f"parameter 'scenario' ({scenario_file}): {exc}") from None
        estimator = scenario.build_estimator()
        if estimator is None:
            raise ConfigError(f"parameter 'scenario': {scenario_file} has no sensor section (nothing to estimate "
                              "from)")
        self.scenario = scenario
        self.estimator = estimator
        gate = StateGate(StepClock.from_seconds(scenario.plant.dt).dt_ns, run_id=run_id, max_step=scenario.steps)
        self._start_answering(EstimatorAnswerer(estimator), gate, scenario.plant.airspeed, scenario.airspeed_at_step,
                              scenario.airspeed_is_scheduled)
        self.estimate_pub = self.create_publisher(JointState, contract.STATE_ESTIMATE_TOPIC, ifc.STATE_QOS)
        self._start_reporting(self.estimate_pub, lambda: min_readers, peers, NODE_NAME, rate, batched=False,
                              max_step=scenario.steps)
        # Measurements and applied flaps from the simulator's writer only (writer_check).
        writers = WriterCheck(self, expected_writers(ESTIMATOR_WRITERS, params["trusted_writers"]))
        self._start_inputs(writers, contract.MEASUREMENT_TOPIC, self._on_measurement, lambda: params["applied_wait_s"])
        self.get_logger().info(f"estimating from {contract.MEASUREMENT_TOPIC} ({scenario_file}), publishing on "
                               f"{contract.STATE_ESTIMATE_TOPIC}")

    def _on_measurement(self, msg: JointState) -> None:
        """Offer a measurement to the core (the base answers: :meth:`AnsweringNode._on_input`)."""
        decoded = contract.measurement_from_msg(msg)
        verdict = self.core.offer_state(contract.parse_sim_frame_id(msg.header.frame_id), decoded.stamp_ns,
                                        decoded.value, decoded.reason, time.monotonic(), 0.0)
        if not verdict.accepted or verdict.malformed:  # a non-finite measurement is taken for its step (held)
            self._warn("malformed" if verdict.malformed else "stray",
                       f"{'rejected' if verdict.malformed else 'ignored'} measurement (frame_id "
                       f"{msg.header.frame_id!r}): {verdict.reason} ({self.rejected} rejected so far)")

    def _publish(self, answer: Answer) -> None:
        info = answer.info
        covariance = info.detail["covariance"]
        frame = contract.sim_frame_id(self.core.gate.run_id or "", answer.state.epoch)
        self.estimate_pub.publish(ifc.state_to_msg(answer.value, answer.stamp_ns, frame))
        values = {contract.KEY_STAMP: answer.stamp_ns, contract.KEY_STATUS: info.status,
                  contract.KEY_ESTIMATE_STD: " ".join(repr(float(v)) for v in np.sqrt(np.abs(np.diag(covariance)))),
                  contract.KEY_COVARIANCE: " ".join(repr(float(v)) for v in covariance.ravel()),
                  contract.KEY_UPDATE_TIME: (info.time_s or 0.0) * 1e3,
                  contract.KEY_ESTIMATOR_HELD: info.detail["held"],
                  contract.KEY_STEPS: self.core.steps, contract.KEY_REJECTED: self.rejected,
                  contract.KEY_STRAY_STATES: self.core.stray_states, contract.KEY_EPOCH: answer.state.epoch,
                  contract.KEY_AIRSPEED: self.follower.airspeed}
        self._report(answer, values)


def main(args: Sequence[str] | None = None) -> int:
    """Run ``state_estimator``; returns the exit code (0; 2 for a bad parameter or argument)."""
    return spin_node(StateEstimatorNode, NODE_NAME, args)


if __name__ == "__main__":
    sys.exit(main())
