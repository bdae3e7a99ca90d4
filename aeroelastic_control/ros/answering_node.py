"""The shape both answering nodes share: a controller's node and the state estimator.

An answering node takes the simulator's stream (states, or measurements), answers each once the flap applied
before it is known (:class:`aeroelastic_control.loop.standby.StandbyCore`, driving an
:class:`~aeroelastic_control.loop.standby.Answerer`), tells its answerer the airspeed of each step (the
scenario's, or an override from ``/aeroelastic/airspeed`` the scenario never gives), holds its answers until
their readers are matched (:class:`~aeroelastic_control.ros.readers_gate.ReadersGate`, the timer retrying while
a state waits, forcing the oldest after ``applied_wait_s``), and reports on ``/diagnostics`` either at once or
at a rate (the latest answer's keys, with a batch of every answer's when the node batches), the final step's at
once. Warnings are throttled to one a second per kind. What differs (the answer's topic and message, the report's
keys, how a stream message is decoded) is the subclass's: :class:`~aeroelastic_control.ros.controller_node.ControllerNode`,
:class:`~aeroelastic_control.ros.estimator_node.StateEstimatorNode`.
"""

from __future__ import annotations

import functools
import time
from typing import Any, Callable, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from aeroelastic_control.core import contract
from aeroelastic_control.core.controller import AirspeedFollower, StepSchedule
from aeroelastic_control.core.report_batch import DEFAULT_RATE_HZ, ReportBatch
from aeroelastic_control.core.timebase import Throttle
from aeroelastic_control.core.validation import ParameterSpec
from aeroelastic_control.loop.standby import Answer, Answerer, PendingState, StandbyCore, StateGate
from aeroelastic_control.ros import messages as ifc
from aeroelastic_control.ros.readers_gate import ReadersGate, RetryTimer
from aeroelastic_control.ros.writer_check import WriterCheck

ANSWERING_PARAMETERS: dict[str, ParameterSpec] = {
    "scenario": ParameterSpec("", "Scenario file (aeroelastic run's format) the node takes its run from"),
    "scenario_overrides": ParameterSpec([""], "dotted.key=value overrides of the scenario (as aeroelastic run --set)"),
    "run_id": ParameterSpec("", "The simulator run to follow (empty: the first valid state's)"),
    "peer_nodes": ParameterSpec([""], "The nodes whose readers count for the start-up gate (empty: any)"),
    "applied_wait_s": ParameterSpec(0.2, "Answer a state without the previous applied flap after this wall time, s"),
    "diagnostics_rate_hz": ParameterSpec(DEFAULT_RATE_HZ, "Rate of the /diagnostics reports, Hz (<= 0: each answer)"),
    "trusted_writers": ParameterSpec([""], "'<topic>=<node>' entries: other writers of an input to take ('=*': any)"),
}
"""The parameters every answering node takes (its own table adds to them)."""
RETRY_PERIOD_S = 0.01
"""Period of the retry timer while a state waits (for its readers, or for the applied flap), s."""


class AnsweringNode(Node):
    """Base of the answering nodes (see the module docstring); subclasses call the ``_start_*`` steps in their
    ``__init__`` and implement :meth:`_publish`."""

    def _start_answering(self, answerer: Answerer, gate: StateGate, built_airspeed: float,
                         at_step: Callable[[int], float], is_scheduled: Callable[[float], bool]) -> None:
        """The core, the airspeed it tells the answerer and the warning throttle."""
        self.follower = AirspeedFollower(built_airspeed)
        self.airspeed = StepSchedule(at_step, is_scheduled)
        self.core = StandbyCore(answerer, gate, before_update=self._tell_airspeed)
        self.rejected_values = 0
        """Latched values (reference, airspeed) that did not decode."""
        self._warnings = Throttle()

    def _start_reporting(self, publisher: Any, min_readers: Callable[[], int], peers: Sequence[str],
                         status_name: str, rate: float, batched: bool, max_step: int | None) -> None:
        """Answers on ``publisher`` once ``min_readers()`` of ``peers`` read it; /diagnostics at ``rate`` Hz
        (<= 0: each answer at once), with every answer's keys in a batch when ``batched``; the report of the
        answer to ``max_step`` at once."""
        self.answer_pub = publisher
        self.readers = ReadersGate(self, publisher, peers, min_readers)
        self.diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS_TOPIC, ifc.DIAGNOSTICS_QOS)
        self._status_name = status_name
        self._every = rate <= 0
        self._batch = ReportBatch() if batched and not self._every else None
        self._max_step = max_step
        self._pending_report: tuple[str, dict[str, Any], bytes, int] | None = None
        """The latest answer's status (message, keys, level, stamp), not published yet."""
        self._batch_warn = False  # an answer of the batch was not ok
        if not self._every:
            self.create_timer(1.0 / rate, self._flush_report)

    def _start_inputs(self, writers: WriterCheck, stream_topic: str, on_stream: Callable[[JointState], None],
                      applied_wait: Callable[[], float]) -> None:
        """Subscriptions to the airspeed, the applied flap and the stream answered (``on_stream`` offers a stream
        message to the core), each of the last two from its own writer only; a message of either is offered with
        those of both already waiting behind it (:meth:`_on_input`), then the core answers once."""
        self.writers = writers
        self._applied_wait = applied_wait
        self.create_subscription(Float64, contract.AIRSPEED_TOPIC, self._on_airspeed, ifc.LATCHED_QOS)
        self._inputs: list[tuple[Any, Callable[[Any, Any], None]]] = []
        """(subscription, its writer-guarded offer): the applied flaps', then the stream's."""
        for topic, offer in ((contract.FLAP_APPLIED_TOPIC, self._offer_applied), (stream_topic, on_stream)):
            guarded = writers.guard(topic, offer, self._warn)
            # Deep reader histories: a standby that falls behind catches up, it never skips a state.
            subscription = self.create_subscription(JointState, topic, functools.partial(self._on_input, guarded),
                                                    ifc.reader_qos(ifc.STATE_QOS))
            self._inputs.append((subscription, guarded))
        self._retry = RetryTimer(self, RETRY_PERIOD_S, self._on_timer, lambda: self.core.waiting_since() is not None)

    def _on_input(self, offer: Callable[[Any, Any], None], msg: JointState, info: Any) -> None:
        """An applied flap or a stream message: offered, with the applied flaps and stream messages already
        waiting (the simulator publishes state k and the flap applied over step k-1 back to back, and state k is
        answered only with both), then the core answers what it can: one turn of the executor, not one a
        message."""
        offer(msg, info)
        ifc.offer_waiting(self._inputs)
        self._answer_ready(force=False)

    @property
    def rejected(self) -> int:
        """Malformed inputs: stream messages, applied flaps and latched values that did not decode, and messages of
        writers not trusted."""
        return self.core.rejected + self.rejected_values + self.writers.total_rejected

    # ------------------------------------------------------------------ inputs
    def _on_airspeed(self, msg: Float64) -> None:
        decoded = contract.airspeed_from_msg(msg)
        if not decoded.ok:
            self.rejected_values += 1
            self._warn("airspeed", f"rejected airspeed: {decoded.reason}")
            return
        overriding = self.airspeed.override is not None
        if self.airspeed.offer(decoded.value) and not overriding:
            self.get_logger().info(f"airspeed {decoded.value:g} m/s from {contract.AIRSPEED_TOPIC} is not the "
                                   "scenario's at any step: following the topic from now on")

    def _tell_airspeed(self, answerer: Answerer, pending: PendingState) -> None:
        """Before the answer to ``pending``: the airspeed of its step."""
        self.follower.set_if_changed(answerer.airspeed_target, self.airspeed.at_step(pending.step))

    def _offer_applied(self, msg: JointState) -> None:
        decoded = contract.flap_from_msg(msg)
        frame = contract.parse_sim_frame_id(msg.header.frame_id)
        if not self.core.offer_applied(frame, decoded.stamp_ns, decoded.value if decoded.ok else None):
            self._warn("applied", f"ignored applied flap (stamp {decoded.stamp_ns} ns, frame_id "
                                  f"{msg.header.frame_id!r}): {decoded.reason or 'not from the simulator run'}")

    def _on_timer(self) -> None:
        # Retries: a state that came before the readers were matched is answered at the first tick after they
        # are (not applied_wait_s later), one whose applied flap has not come is forced after that.
        since = self.core.waiting_since()
        if since is not None:
            self._answer_ready(force=time.monotonic() - since > self._applied_wait())

    def _warn(self, key: str, text: str) -> None:
        """Log a warning at most once a second per kind (a flood of stray messages must not flood the log)."""
        if self._warnings.allows(key, time.monotonic()):
            self.get_logger().warning(text)

    # ------------------------------------------------------------------ answers
    def _answer_ready(self, force: bool) -> None:
        """Answer what the core can answer now (see :meth:`StandbyCore.answers`) and publish it."""
        # An answer published before its readers are matched is lost on a volatile topic; hold it until they
        # are (the timer retries, while a state waits).
        if self.readers.is_open():
            for answer in self.core.answers(force):
                self._publish(answer)
        self._retry.update()

    def _publish(self, answer: Answer) -> None:
        """Publish ``answer`` and :meth:`_report` it."""
        raise NotImplementedError

    def _report(self, answer: Answer, values: dict[str, Any]) -> None:
        """The status of ``answer`` (its keys ``values``): at once, or batched until the next report."""
        level = contract.OK if answer.info.ok else contract.WARN
        self._pending_report = (answer.info.status, values, level, answer.stamp_ns)
        full = False
        if self._batch is not None:
            self._batch_warn = self._batch_warn or not answer.info.ok
            full = self._batch.add(values)
        if self._every or full or (self._max_step is not None and answer.state.step >= self._max_step):
            self._flush_report()

    def _flush_report(self) -> None:
        """Publish the latest answer's status (with the batch's keys), if there is one not published yet."""
        if self._pending_report is None or (self._batch is not None and not len(self._batch)):
            return
        message, values, level, stamp = self._pending_report
        if self._batch is not None:
            values = {**values, **self._batch.take()}
            level = contract.WARN if self._batch_warn else level
            self._batch_warn = False
        self._pending_report = None
        status = ifc.diagnostic_status(self._status_name, message, values, level=level)
        self.diag_pub.publish(ifc.diagnostic_array([status], stamp))
