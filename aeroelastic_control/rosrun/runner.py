"""``aeroelastic run --ros``: the same scenario file, as real ROS 2 processes over DDS.

Every node runs as its own process: ``sim_node``, one controller node per
scenario controller (``lqr_node``, ``volterra_mpc_node``, ``open_loop_node``),
``flap_mux`` and ``recorder_node``. Each node reads the same scenario file
(and the same ``--set`` overrides) through its ``scenario`` parameter, so
the configuration cannot differ from an in-process run. Every node started
for one run gets the same ``run_id`` parameter (12 hex digits, new for each
run); the simulator stamps it on its states, and the runner (like the other
nodes) ignores states and applied flaps of any other run.

Lockstep determinism
    The simulator steps only when the answer to the current state arrives,
    and each controller answers state k only after it has seen the flap applied over step k-1, so the loop is
    the in-process loop, distributed. All nodes start at once, the simulator's process waiting at its start
    gate, its imports done, until every controller's answers reach the mux, the recorder and the runner (and
    each says so on ``~/ready``): it is the one DDS participant that joins an established graph. It then holds
    before state 0 (step 0 is in its ``hold_at_steps``) until the initial reference is acknowledged and the
    graph, with it, has settled, so that nobody answers state 0 late or with another reference. Every process of
    the run has the run's Fast DDS profile, which announces a participant more often
    (:mod:`aeroelastic_control.ros.dds_profile`). Timed events (controller switches, reference changes) must
    take effect exactly at their step: the runner gives the simulator the event steps as ``hold_at_steps``; the
    simulator stops before publishing such a state, the runner then switches through the mux's parameter service
    (exactly as ``ros2 param set /flap_mux active_controller ...`` does) and/or publishes the new reference
    (waiting until every subscriber acknowledged it), and resumes the simulator with its ``~/resume`` service.
    Before a switch it waits until the new controller (a hot standby, which may lag behind on a loaded machine)
    has answered the state before the hold, so that it answers the first state after the switch at once. In
    ``realtime`` timing the same events are applied when the first state at or after their time arrives (best
    effort, like a user at a console). A switch the mux refuses (for example to a controller that has stopped
    answering) is a warning, with the mux's reason; the run goes on with the controller in charge.

Composed
    With ``compose`` (``aeroelastic run --ros --compose``) the same nodes, with the same parameters,
    run in one ``stack_container`` process on one executor (:mod:`aeroelastic_control.ros.stack_container`);
    the runner starts it at once (the simulator inside waits for its peers as always) and, since the
    container outlives the simulator, takes the simulator's final status as the end of the run.

Shutdown
    When the simulator has run ``duration`` it exits by itself; the runner then stops the recorder with
    SIGINT (which closes the bag cleanly) and the other nodes likewise, killing any that do not exit within a
    few seconds. On Ctrl-C or SIGTERM, or when the simulator, the mux or the recorder dies, everything is
    stopped the same way and what was recorded is analysed (:attr:`RosRun.interrupted`, :attr:`RosRun.failure`).
    A controller process that dies is not fatal: the mux's watchdog falls back. Each node is started through
    :mod:`aeroelastic_control.rosrun.child_process`, which has the kernel send it SIGKILL (the recorder and live
    view: SIGTERM) when the runner dies, so a runner killed with SIGKILL takes its nodes with it (the recorder
    still closes its bag). The nodes' logs go to a temporary directory, removed after a clean run and kept
    (and named in a warning) when a node failed.
"""

from __future__ import annotations

import os
import signal
import sys
import tempfile
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from aeroelastic_control.ros import dds_profile, messages as ifc
from aeroelastic_control.ros.node_main import drop_default_event_handlers, release_ready_callbacks
from aeroelastic_control.rosrun.child_process import PARENT_PID_ENV
from aeroelastic_control.core import contract
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.timebase import StepClock
from aeroelastic_control.loop.live_view import DEFAULT_HOST, LIVE_VIEW_NODE, check_port_free
from aeroelastic_control.rosrun.plan import (NodeProcess, StandbyNice, bag_destination, child_env, controller_process,
                                             dispose_logs, event_steps, into_container, plan_nodes, raise_priority,
                                             run_members, runner_conditions, simulator_process, stop_nodes)
from aeroelastic_control.simulation.scenario import Scenario, load_scenario
from aeroelastic_control.loop.standby import StateGate
from aeroelastic_sim.sim_config import new_run_id

SIM_OVER = (contract.PHASE_FINISHED, contract.PHASE_DIVERGED, contract.PHASE_FAILED)
GRAPH_SETTLED_S = 0.5
"""Lockstep: how long the graph, with the simulator in it, must stay unchanged before state 0 is released, s.
Endpoints still being discovered (the simulator's, a live view subscribing for its first viewer) have delayed
an answer by 0.25 s on this machine, which the mux's watchdog takes for a dead controller."""
READY_ASK_PERIOD_S = 0.2
"""The shortest time between two ``~/ready`` questions to one node, s."""
LOG_DIR_PREFIX = "aeroelastic_run_logs_"
"""Prefix of the temporary directory holding the nodes' logs of one run."""


class RunFailed(RuntimeError):
    """A node the run cannot do without died, or the run could not start.

    Raised by :func:`run_ros` once every node is stopped, with the run so far in :attr:`run`
    (its bag may hold what was recorded).
    """

    def __init__(self, message: str, run: "RosRun | None" = None) -> None:
        super().__init__(message)
        self.run = run


@dataclass
class RosRun:
    """Result of a ROS run: the bag, the processes' exit codes and what went wrong."""

    bag: str
    exit_codes: dict[str, int | None]
    interrupted: bool
    """Stopped by Ctrl-C or SIGTERM."""
    wall_s: float
    log_dir: str | None
    """The nodes' logs; None once removed (after a clean run)."""
    warnings: list[str] = field(default_factory=list)
    run_id: str = ""
    failure: str | None = None
    """Why the run could not go on (a node essential to it died, start-up failed); None if it could."""


def run_ros(scenario_path: str, overrides: Sequence[str] = (), *, out: str | None = None,
            progress: Callable[[int, int], None] | None = None, start_timeout_s: float = 60.0,
            log: Callable[[str], None] = lambda s: print(s, file=sys.stderr), live_port: int | None = None,
            compose: bool = False, rt_priority: int | None = None, standby_nice: int | None = None) -> RosRun:
    """Run a scenario file as ROS processes and record it; returns where the bag is and how it went.

    Raises :class:`ConfigError` for a bad scenario or ``--out`` (before anything starts), and
    :class:`RunFailed` when the run could not go on (an essential node died, start-up failed), after
    every node has been stopped and the bag closed; its ``run`` is the :class:`RosRun` so far, with
    :attr:`RosRun.failure` set. ``live_port``: also start the ``live_view`` node serving on that port.
    ``compose``: the loop's nodes in one ``stack_container`` process (:func:`into_container`). ``rt_priority``
    (1..99): run the loop's processes (simulator, controllers, mux, or the container) under the real-time
    scheduling policy SCHED_FIFO at that priority, where permitted (a warning where not); for realtime runs
    on a loaded machine (docs/realtime.md). ``standby_nice``: the controllers in hot standby at that much more
    niceness, where permitted (:class:`~aeroelastic_control.rosrun.plan.StandbyNice`; not with ``compose``).
    """
    scenario = load_scenario(scenario_path, overrides, warnings=False)
    if scenario.active is None or not scenario.controllers:
        raise ConfigError("active: a --ros run needs an active controller (the mux forwards a controller's "
                          "commands); use an open_loop controller for open-loop runs")
    scenario_path = os.path.abspath(scenario_path)
    out = bag_destination(out, scenario, scenario_path)
    if live_port is not None:
        check_port_free(DEFAULT_HOST, live_port, "--live-port")
    run_id = new_run_id()
    log_dir = tempfile.mkdtemp(prefix=LOG_DIR_PREFIX)
    procs = plan_nodes(scenario, scenario_path, overrides, out, log_dir, run_id, live_port)
    if compose:
        procs = into_container(procs, log_dir)
    warnings: list[str] = []

    def warn(message: str) -> None:
        warnings.append(message)
        log(f"warning: {message}")

    # Ctrl-C and SIGTERM only set a flag, checked between spins: an exception raised by a signal
    # inside rclpy's C++ code comes out as an unrelated RuntimeError, and the children must still
    # be stopped in order. rclpy's own handler is left out for the same reason.
    stop = StopFlag()
    previous = {sig: signal.signal(sig, stop.set) for sig in (signal.SIGINT, signal.SIGTERM)}
    wall0 = time.monotonic()
    interrupted, failure = False, None
    # The run's discovery profile, for the runner and (inherited) every node it starts.
    profile, _ = dds_profile.prepare(rclpy.utilities.get_rmw_implementation_identifier())
    runner: RunnerNode | None = None
    try:
        rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
        runner = RunnerNode(scenario, run_id, stop, warn)
        runner.standby = StandbyNice(None if compose else standby_nice, procs, warn)
        start_nodes(runner, procs, start_timeout_s, rt_priority)
        follow_run(runner, procs, progress, warn)
        # Let the recorder take the last samples before it is stopped.
        runner.wait_for_recorder(3.0)
    except KeyboardInterrupt:
        interrupted = True
        log("interrupted: stopping the nodes and closing the bag")
    except RunFailed as exc:
        failure = str(exc)
    finally:
        codes = stop_nodes(procs)
        if runner is not None:
            runner.destroy_node()
        rclpy.try_shutdown()
        if profile is not None:
            dds_profile.release(profile)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if runner.stray_messages:
        warn(f"ignored {runner.stray_messages} state/applied-flap message(s) not from this run's simulator "
             f"(another publisher, malformed, or off the run's step grid)")
    kept = dispose_logs(log_dir, codes, failure, warn)
    result = RosRun(out, codes, interrupted, time.monotonic() - wall0, kept, warnings, run_id, failure)
    if failure is not None:
        raise RunFailed(failure, result)
    return result


class StopFlag:
    """Set by the signal handler; :meth:`RunnerNode.spin_once` turns it into KeyboardInterrupt."""

    def __init__(self) -> None:
        self.signum: int | None = None

    def set(self, signum: int, frame: Any = None) -> None:
        self.signum = signum


def start_nodes(runner: "RunnerNode", procs: list[NodeProcess], timeout: float,
                rt_priority: int | None = None) -> None:
    """Start every node at once; in separate processes the simulator's process waits at its start gate, its
    imports done, and joins the ROS graph only once the others are ready (connected, and each controller and the
    estimator saying so on ``~/ready``).

    So the simulator is the one participant joining an established graph: DDS discovery among many
    participants starting at the same instant can leave a pair unmatched. In lockstep the simulator then
    holds before state 0 (``hold_at_steps`` has 0) once its own peers are matched, and the runner resumes
    it; in realtime it has no holds and starts when its peers are matched, as the composed one does.
    """
    env = dict(os.environ, **{PARENT_PID_ENV: str(os.getpid())})
    runner.procs = procs
    runner.publish_reference(runner.scenario.reference_at(0.0))
    sim = simulator_process(procs)
    gated = sim.name != contract.STACK_CONTAINER
    for p in procs:
        try:
            p.start(child_env(env, p, rt_priority), gated=gated and p is sim)
        except OSError as exc:  # no fork (process or memory limit), no interpreter: the others are stopped
            raise RunFailed(f"{p.name}: cannot start its process: {exc.strerror or exc}") from None
        raise_priority(p, rt_priority, runner.warn)
    runner.standby.follow(runner.scenario.active)  # before the processes have threads of their own
    runner.wait_until_ready(list(runner.scenario.controllers), timeout, procs)
    if gated:
        sim.open_gate()
    if runner.scenario.timing == "lockstep":
        runner.release_state_0(timeout)


def follow_run(runner: "RunnerNode", procs: list[NodeProcess], progress: Callable[[int, int], None] | None,
               warn: Callable[[str], None]) -> None:
    """Apply the timed events and watch the nodes until the simulator exits; RunFailed if an essential one dies."""
    scenario = runner.scenario
    sim = simulator_process(procs)
    pending = event_steps(scenario) if scenario.timing == "lockstep" else []
    last_reported = -1
    while True:
        runner.spin_once(0.01)
        for p in procs:
            if p is sim or not p.died():
                continue
            if p.essential:
                raise RunFailed(f"{p.name} died (exit code {p.proc.returncode}):\n{p.tail()}")
            if p.name not in runner.dead:
                runner.dead.add(p.name)
                warn(f"{p.name} exited (code {p.proc.returncode}); " +
                     ("the run goes on without it" if p.name == LIVE_VIEW_NODE else "the mux falls back"))
        if pending and runner.applied_through >= pending[0] - 1:
            runner.apply_events_at(pending.pop(0))
        if scenario.timing == "realtime":
            runner.apply_realtime_events()
        if progress is not None and runner.last_state_step != last_reported:
            last_reported = runner.last_state_step
            progress(max(last_reported, 0), scenario.steps)
        # A composed run's container outlives the simulator: its final status ends the run.
        if sim.died() or (sim.name == contract.STACK_CONTAINER and runner.sim_phase in SIM_OVER):
            if sim.died() and sim.proc.returncode != 0:
                raise RunFailed(f"{sim.name} died (exit code {sim.proc.returncode}):\n{sim.tail()}")
            if not sim.died() and runner.sim_phase == contract.PHASE_FAILED:
                raise RunFailed(f"sim_node stopped the run as failed: {runner.sim_reason}")
            return


# --------------------------------------------------------------------------- the runner's own node
class RunnerNode(Node):
    """Publishes the reference, applies timed events and follows the run's progress.

    Only states and applied flaps of this run's simulator count (a :class:`StateGate` on the run id);
    others are ignored and counted in :attr:`stray_messages`.
    """

    def __init__(self, scenario: Scenario, run_id: str, stop: StopFlag | None = None,
                 warn: Callable[[str], None] = lambda s: None) -> None:
        super().__init__(contract.RUNNER_NODE)
        self.scenario = scenario
        self.run_id = run_id
        self.stop = stop or StopFlag()
        self.warn = warn
        self.clock = StepClock.from_seconds(scenario.plant.dt)
        self.last_state_step = -1
        self.applied_through = -1
        self.recorded_states = 0
        self.recorded_diagnostics = 0
        self.states_seen = 0
        """States of this run received here."""
        self.diagnostics_seen = 0
        self.recorded_answers = 0
        """The fewest messages the recorder has of the answer topics (:meth:`_answer_topics`)."""
        self.sim_phase: str | None = None
        """The phase of the simulator's last status received (its reason in :attr:`sim_reason`)."""
        self.sim_reason = ""
        """/diagnostics messages received here (the recorder's reports included)."""
        self.gate = StateGate(self.clock.dt_ns, run_id=run_id, max_step=scenario.steps)
        self._stray_applied = 0
        self.dead: set[str] = set()
        self.procs: list[NodeProcess] = []
        self.answered: dict[str, int] = {name: -1 for name in scenario.controllers}
        """Per controller, the last step it answered (its candidates of this run)."""
        self._done_realtime: set[int] = set()
        self.standby = StandbyNice(None, [], warn)
        self.ref_pub = self.create_publisher(Float64, contract.PITCH_REF_TOPIC, ifc.LATCHED_QOS)
        # The streams of every step, taken at each spin of this node (polled: no wake-up per message; a reader
        # history deep enough for any time between spins), serialised (raw): the runner needs each message's
        # step and run only, read from its header's bytes. The applied flap and the candidates only where timed
        # events are held at their steps (node_table.WITH_LOCKSTEP_EVENTS): every reader costs every sample.
        self.follows_events = bool(runner_conditions(scenario))
        self._polled = [ifc.subscribe_polled(self, JointState, contract.STATE_TOPIC, self._on_state,
                                             ifc.reader_qos(ifc.STATE_QOS), raw=True)]
        self.create_subscription(DiagnosticArray, contract.DIAGNOSTICS_TOPIC, self._on_diagnostics,
                                 ifc.DIAGNOSTICS_QOS)
        if self.follows_events:
            self._polled += [ifc.subscribe_polled(self, JointState, contract.FLAP_APPLIED_TOPIC, self._on_applied,
                                                  ifc.reader_qos(ifc.STATE_QOS), raw=True)]
            self._polled += [ifc.subscribe_polled(self, JointState, contract.controller_cmd_topic(name),
                                                  lambda data, name=name: self._on_candidate(name, data),
                                                  ifc.reader_qos(ifc.COMMAND_QOS), raw=True)
                             for name in scenario.controllers]
        self.mux_params = AsyncParameterClient(self, contract.MUX_NODE)
        self.resume = self.create_client(Trigger,
                                         contract.service_name(contract.SIM_NODE, contract.SIM_RESUME_SERVICE))
        # The nodes whose answers wait for their readers (readers_gate): asked until each says it is ready.
        gated = [m.name for m in run_members(scenario) if m.entry.ready_service]
        self._ready_asks: dict[str, tuple[Any, Any]] = {
            name: (self.create_client(Trigger, contract.service_name(name, contract.READY_SERVICE)), None)
            for name in gated}
        self._asked: dict[str, float] = {}  # when each gated node was last asked, monotonic s
        drop_default_event_handlers([self])  # they only log; every turn of the executor visits them
        self._executor = rclpy.get_global_executor()
        self._executor.add_node(self)

    def spin_once(self, timeout_sec: float) -> None:
        """One spin of the global executor, the node in it from its start (``rclpy.spin_once(node)`` added it and
        removed it at every call, each waking the executor: two more turns a spin), then the polled streams; a
        pending Ctrl-C/SIGTERM (see :func:`run_ros`) surfaces here as KeyboardInterrupt."""
        self._executor.spin_once(timeout_sec=timeout_sec)
        while sum(poll() for poll in self._polled):  # the streams' messages since the last spin
            pass
        if self.stop.signum is not None:
            raise KeyboardInterrupt

    def destroy_node(self) -> None:
        """Out of the executor (closing the ready-callback generator a last spin may have left suspended: it holds
        the entities' handles, and ``destroy_node`` would wait for them for ever), then destroyed."""
        self._executor.remove_node(self)
        release_ready_callbacks(self._executor)
        super().destroy_node()

    def _wait(self, future, timeout: float, what: str, gone: Callable[[], bool] = lambda: False):
        """The future's result; RunFailed after ``timeout`` s; None at once when ``gone()`` (the server died)."""
        deadline = time.monotonic() + timeout
        while not future.done():
            if gone():
                return None
            if time.monotonic() > deadline:
                raise RunFailed(f"{what}: no answer within {timeout} s")
            self.spin_once(0.01)
        return future.result()

    @property
    def stray_messages(self) -> int:
        """States and applied flaps ignored: malformed, not this run's simulator, off the grid, beyond the run."""
        return self.gate.stray + self.gate.malformed + self._stray_applied

    def _header(self, data: bytes) -> tuple[int | None, tuple[str, int] | None]:
        """The step and the parsed simulator frame of a serialised message (None for what does not read)."""
        stamp, frame_id = ifc.raw_header(data)
        step = self.clock.step_of(stamp) if stamp is not None else None
        return step, contract.parse_sim_frame_id(frame_id) if frame_id is not None else None

    def _on_state(self, data: bytes) -> None:
        stamp, frame_id = ifc.raw_header(data)
        unreadable = "unreadable header" if stamp is None or frame_id is None else None
        verdict = self.gate.admit(contract.parse_sim_frame_id(frame_id or ""), stamp or 0, unreadable)
        if verdict.accepted:
            self.last_state_step = verdict.step
            self.states_seen += 1

    def _on_applied(self, data: bytes) -> None:
        step, frame = self._header(data)
        if step is None or step >= self.scenario.steps or not self.gate.accepts_applied(frame):
            self._stray_applied += 1
            return
        self.applied_through = max(self.applied_through, step)

    def _on_candidate(self, name: str, data: bytes) -> None:
        step, frame = self._header(data)
        if step is not None and self.gate.accepts_applied(frame):
            self.answered[name] = max(self.answered[name], step)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        self.diagnostics_seen += 1
        for status in msg.status:
            if status.name == contract.sim_status_name():
                values = contract.diagnostic_values(status)
                if values.get(contract.KEY_RUN_ID) == self.run_id:  # this run's simulator only
                    self.sim_phase, self.sim_reason = values.get(contract.KEY_PHASE), values.get(contract.KEY_REASON)
            if status.name == contract.MUX_NODE:  # who is in charge (a switch, a fallback): --standby-nice
                self.standby.follow(contract.diagnostic_values(status).get(contract.KEY_ACTIVE))
            if status.name == contract.RECORDER_STATUS:
                values = contract.diagnostic_values(status)
                self.recorded_states = int(values.get(contract.KEY_STATE_MESSAGES, 0) or 0)
                self.recorded_diagnostics = int(values.get(contract.recorded_count_key(contract.DIAGNOSTICS_TOPIC), 0)
                                                or 0)
                self.recorded_answers = min(int(values.get(contract.recorded_count_key(t), 0) or 0)
                                            for t in self._answer_topics())

    def _answer_topics(self) -> list[str]:
        """The mux's commands and the candidates of every controller still running: one message per state."""
        return [contract.FLAP_CMD_TOPIC] + [contract.controller_cmd_topic(name) for name in self.scenario.controllers
                                            if controller_process(name) not in self.dead]

    def publish_reference(self, value: float) -> None:
        self.ref_pub.publish(ifc.pitch_ref_msg(value))

    def not_ready(self) -> list[str]:
        """The gated nodes that have not said ready (``~/ready``) yet; asks each again once it has answered, at
        most every :data:`READY_ASK_PERIOD_S` (asked without a pause, a waiting node spent 10 % of a core)."""
        now = time.monotonic()
        for name, (client, future) in list(self._ready_asks.items()):
            if future is not None and future.done():
                if future.result() is not None and future.result().success:
                    del self._ready_asks[name]
                    continue
                future = None
            if future is None and client.service_is_ready() and now - self._asked.get(name, -1e9) >= READY_ASK_PERIOD_S:
                future = client.call_async(Trigger.Request())
                self._asked[name] = now
            self._ready_asks[name] = (client, future)
        return [f"{name} (its readers)" for name in self._ready_asks]

    def wait_until_ready(self, controllers: list[str], timeout: float, procs: list[NodeProcess]) -> None:
        """Until every controller's candidates reach the mux, the recorder and (where it reads them) this node, each
        controller (and the estimator) says so itself, and the mux's services are up."""
        deadline = time.monotonic() + timeout
        while True:
            missing = self.not_ready()
            for name in controllers:
                topic = contract.controller_cmd_topic(name)
                if self.count_publishers(topic) < 1 or self.count_subscribers(topic) < 2 + self.follows_events:
                    missing.append(f"{name} controller")
            if self.count_publishers(contract.FLAP_CMD_TOPIC) < 1:
                missing.append(contract.MUX_NODE)
            if self.count_subscribers(contract.FLAP_APPLIED_TOPIC) < len(controllers) + 1:
                missing.append("recorder")
            if any(p.name == LIVE_VIEW_NODE for p in procs) and LIVE_VIEW_NODE not in self.get_node_names():
                missing.append(LIVE_VIEW_NODE)  # up before the run starts, so that a viewer sees it whole
            if not missing and self.mux_params.services_are_ready():
                return
            for p in procs:
                if p.died():
                    raise RunFailed(f"{p.name} exited during start-up (code {p.proc.returncode}):\n{p.tail()}")
            if time.monotonic() > deadline:
                raise RunFailed(f"nodes not ready after {timeout} s: {', '.join(missing) or 'mux services'}")
            self.spin_once(0.05)

    def _switch(self, controller: str, k: int) -> None:
        """Ask the mux to switch; a refusal is a warning with the mux's reason, and the run goes on."""
        future = self.mux_params.set_parameters([Parameter(contract.MUX_ACTIVE_PARAMETER, Parameter.Type.STRING,
                                                           controller)])
        result = self._wait(future, 5.0, "flap_mux set_parameters").results[0]
        self.standby.follow(controller if result.successful else None)
        if not result.successful:
            self.warn(f"flap_mux refused the switch to {controller!r} at t = {self.clock.time(k):.2f} s: "
                      f"{result.reason or 'no reason given'}; the run goes on without it")

    def _apply(self, k: int, wait_acked: bool) -> None:
        refs = [r for t, r in self.scenario.reference if self.scenario.step_of(t) == k]
        switches = [s.controller for s in self.scenario.switches if self.scenario.step_of(s.t) == k]
        for value in refs:
            self.publish_reference(value)
            if wait_acked:
                self.ref_pub.wait_for_all_acked(Duration(seconds=2.0))
        for controller in switches:
            if controller is None:
                raise RunFailed("a switch to open loop (null) is not possible through the mux; "
                                "use an open_loop controller")
            self._switch(controller, k)

    def _wait_caught_up(self, controller: str, k: int, timeout: float = 10.0) -> None:
        """Until ``controller`` (a hot standby, which may lag on a loaded machine) has answered state ``k - 1``.

        So that after a switch at state k the new controller answers k at once, as in process, and the
        mux's wall-clock watchdog never sees it late. Not for a controller whose process is gone (the
        mux refuses that switch), nor for longer than ``timeout`` s.
        """
        deadline = time.monotonic() + timeout
        proc = next((p for p in self.procs if p.name == controller_process(controller)), None)
        while self.answered.get(controller, k) < k - 1 and time.monotonic() < deadline:
            if proc is not None and proc.died():
                return
            self.spin_once(0.005)

    def apply_events_at(self, k: int) -> None:
        """Lockstep: the simulator holds before state k; apply its events, then resume it."""
        for s in self.scenario.switches:
            if self.scenario.step_of(s.t) == k and s.controller is not None:
                self._wait_caught_up(s.controller, k)
        self._apply(k, wait_acked=True)
        self._resume(k, 10.0)

    def release_state_0(self, timeout: float) -> None:
        """Lockstep, every node ready: once the initial reference is acknowledged by its readers and the graph,
        with the simulator in it, has settled, resume the simulator from its hold before state 0 (reached once
        its own peers are matched, within ``timeout`` s)."""
        self.ref_pub.wait_for_all_acked(Duration(seconds=2.0))
        self.wait_graph_settled(GRAPH_SETTLED_S, timeout)
        self._resume(0, timeout)

    def wait_graph_settled(self, quiet_s: float, timeout: float) -> None:
        """Until the ROS graph has the simulator's node and (its nodes, topics and each topic's publisher and
        subscriber counts) has not changed for ``quiet_s``; or until ``timeout`` s have passed or the simulator
        has exited (the run then goes on, and :meth:`_resume` says why it cannot)."""
        deadline = time.monotonic() + timeout
        last, since = None, time.monotonic()
        while True:
            names = tuple(sorted(self.get_node_names()))
            snapshot = (names, tuple((t, self.count_publishers(t), self.count_subscribers(t))
                                     for t, _ in sorted(self.get_topic_names_and_types())))
            now = time.monotonic()
            if snapshot != last or contract.SIM_NODE not in names:
                last, since = snapshot, now
            if now - since >= quiet_s or now > deadline or self._simulator_died():
                return
            self.spin_once(0.05)

    def _simulator_died(self) -> bool:
        """Whether the process holding the simulator (itself, or the container) has exited."""
        return bool(self.procs) and simulator_process(self.procs).died()

    def _resume(self, k: int, timeout: float) -> None:
        """Resume the simulator holding before state ``k``, retrying for ``timeout`` s until it holds there."""
        deadline = time.monotonic() + timeout
        why = "its ~/resume service is not available"
        while True:
            if self.resume.service_is_ready():
                # One that exits meanwhile (refusing to start: two mux writers) is reported by its own lines.
                result = self._wait(self.resume.call_async(Trigger.Request()), 5.0, "sim_node resume",
                                    gone=self._simulator_died)
                if result is not None and result.success:
                    return
                why = result.message if result is not None else why
            if self._simulator_died():
                sim = simulator_process(self.procs)
                raise RunFailed(f"{sim.name} exited (code {sim.proc.returncode}):\n{sim.tail()}")
            if time.monotonic() > deadline:
                raise RunFailed(f"sim_node did not hold at step {k}: {why}")
            self.spin_once(0.002)

    def apply_realtime_events(self) -> None:
        for k in event_steps(self.scenario):
            if k not in self._done_realtime and self.last_state_step >= k - 1:
                self._done_realtime.add(k)
                self._apply(k, wait_acked=False)

    def wait_for_recorder(self, stall_s: float) -> None:
        """Until the recorder has every state and every /diagnostics message this node has received
        (the simulator's final report among them) and as many answers (commands, and the candidates of
        every controller still running) as states, or its counts have not moved for ``stall_s`` s (a
        composed run ends at the simulator's final report, before the answer to its last state is in).

        A recorder behind a fast lockstep run catches up from its reader history; what it has
        not taken when it is stopped would be lost. A recorder still short of states then is a warning
        (the bag ends early, and a bag without the simulator's reports cannot tell).
        """
        for _ in range(5):  # take what is still queued here first
            self.spin_once(0.02)
        states, diagnostics = self.states_seen, self.diagnostics_seen
        last, since = None, time.monotonic()
        while self.recorded_states < states or self.recorded_diagnostics < diagnostics or \
                self.recorded_answers < states:
            self.spin_once(0.05)
            # Progress toward the targets only: the recorder's own reports keep its /diagnostics count moving.
            counts = (self.recorded_states, min(self.recorded_diagnostics, diagnostics), self.recorded_answers)
            if counts != last:
                last, since = counts, time.monotonic()
            elif time.monotonic() - since > stall_s:
                break
        if self.recorded_states < states:
            self.warn(f"the recorder has {self.recorded_states} of the {states} states this runner received "
                      f"(its counts stopped moving for {stall_s:g} s): the bag ends early")
