"""The stack's nodes: one table of who is started how, publishes and subscribes what, and takes which parameters.

Each :class:`NodeEntry` names, as plain strings, the console script (``ros2 run aeroelastic_control
<executable>``), the module whose ``main()`` it runs (what ``run --ros`` starts with ``python -m``), its node
class (``"module:attr"``), its role in a ``--ros`` run, what it publishes and subscribes (:class:`Endpoint`:
the topic and QoS by their names in :mod:`aeroelastic_control.core.contract`, the message type) and its
parameters. From it come ``setup.py``'s entry points, the ``--ros`` plan's start-up gates (how many readers each
writer waits for, and which nodes count: :func:`gates`), the container's node list, the recorder's and the live
view's topic maps and the launch file's nodes (:mod:`aeroelastic_control.core.wiring` turns endpoints into the
contract's topics); ``test_node_table.py`` checks it against the real nodes.

``setup.py`` loads this file by its path, without importing the package: at module level it imports nothing
but the standard library (the contract's names are resolved in :mod:`~aeroelastic_control.core.wiring`). The
controller types are listed in :mod:`aeroelastic_control.core.registry`; every controller's node has the
shape :data:`CONTROLLER`.
"""

from __future__ import annotations

import importlib
from typing import Any, NamedTuple

JOINT_STATE = "sensor_msgs/msg/JointState"
FLOAT64 = "std_msgs/msg/Float64"
STRING = "std_msgs/msg/String"
CLOCK = "rosgraph_msgs/msg/Clock"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"

CANDIDATES = "controller_cmd_topic"
"""The topic of :class:`Endpoint` that stands for ``/controllers/<name>/flap_cmd``: a controller's own when it
publishes, every controller's of the run when another node subscribes."""

ALWAYS = ""
ON_TRUE_STATE = "state_source: true"
"""A controller's endpoint when it reads the true state."""
ON_ESTIMATE = "state_source: estimate"
"""A controller's endpoint when it reads the state estimator's estimate."""
WITH_SENSOR = "sensor"
"""An endpoint in use (waited for) only in a run whose scenario has a ``sensor``."""
WITH_LOCKSTEP_EVENTS = "lockstep events"
"""An endpoint in use only in a lockstep run with timed events (switches, reference changes): the runner's
readers of the flap applied and of the candidates, by which it holds each event at its step."""


class Endpoint(NamedTuple):
    """One topic a node publishes or subscribes."""

    topic: str
    """The topic's constant in :mod:`~aeroelastic_control.core.contract` (e.g. ``STATE_TOPIC``), or
    :data:`CANDIDATES`."""
    msg_type: str
    """``pkg/msg/Type``."""
    qos: str
    """The contract's QoS profile its writers offer (e.g. ``STATE_QOS``); the stack's readers of a sample stream
    take it with a deeper history (``contract.reader_qos``)."""
    when: str = ALWAYS
    """When the node has it: :data:`ALWAYS`, :data:`ON_TRUE_STATE`, :data:`ON_ESTIMATE`, :data:`WITH_SENSOR`,
    :data:`WITH_LOCKSTEP_EVENTS`."""
    gate: str = ""
    """The node's parameter that holds its start-up gate on this topic: how many of the run's readers (of a
    publication) or writers (of a subscription) it waits for before it starts
    (:func:`aeroelastic_control.core.wiring.gates`)."""


class NodeEntry(NamedTuple):
    """One node of the stack."""

    role: str
    """What it is in a run: ``simulator``, ``controller``, ``mux``, ``estimator``, ``recorder``, ``live_view``,
    ``container``, ``runner``."""
    executable: str
    """Console script, e.g. ``sim_node`` (the runner's node has none: it is ``aeroelastic run --ros``)."""
    module: str
    """Module whose ``main()`` runs it (``python -m <module>`` is the same as the script)."""
    node_class: str
    """``"module:attr"`` of its rclpy node class."""
    publishes: tuple[Endpoint, ...] = ()
    subscribes: tuple[Endpoint, ...] = ()
    parameter_table: str = ""
    """``"module:attr"`` of its table of :class:`~aeroelastic_control.core.validation.ParameterSpec`: the
    parameters it declares (a controller's node also takes ``options.<key>`` ones)."""
    waited_for: bool = True
    """Whether the run's start-up gates count it (the live view, a bystander, is not waited for)."""
    in_loop: bool = True
    """Part of the control loop: in the container of a composed run, at real-time priority with ``--rt-priority``,
    SIGKILLed when the runner dies (the recorder and the live view are not: processes of their own, SIGTERMed)."""
    ready_service: bool = False
    """It answers ``~/ready`` (its readers gate): the runner asks it before the simulator starts."""

    def parameters(self) -> dict:
        """Its table of parameters (its module imported now; empty: it has none)."""
        return resolve(self.parameter_table) if self.parameter_table else {}

    @property
    def console_script(self) -> str:
        """``setup.py`` entry point: ``"<executable> = <module>:main"``."""
        return f"{self.executable} = {self.module}:main"


def _ep(topic: str, msg_type: str, qos: str, when: str = ALWAYS, gate: str = "") -> Endpoint:
    return Endpoint(topic, msg_type, qos, when, gate)


DIAGNOSTICS = _ep("DIAGNOSTICS_TOPIC", DIAGNOSTIC_ARRAY, "DIAGNOSTICS_QOS")
THE_LOOP = (_ep("STATE_TOPIC", JOINT_STATE, "STATE_QOS"), _ep("FLAP_CMD_TOPIC", JOINT_STATE, "COMMAND_QOS"),
            _ep("FLAP_APPLIED_TOPIC", JOINT_STATE, "STATE_QOS"), _ep("PITCH_REF_TOPIC", FLOAT64, "LATCHED_QOS"),
            _ep("ACTIVE_CONTROLLER_TOPIC", STRING, "LATCHED_QOS"), _ep("AIRSPEED_TOPIC", FLOAT64, "LATCHED_QOS"),
            _ep("GUST_TOPIC", FLOAT64, "STATE_QOS"))
"""The loop's own topics, which the recorder and the live view both read."""

SIMULATOR = NodeEntry(
    "simulator", "sim_node", "aeroelastic_sim.node", "aeroelastic_sim.node:SimNode",
    publishes=(_ep("STATE_TOPIC", JOINT_STATE, "STATE_QOS", gate="min_state_subscribers"),
               _ep("FLAP_APPLIED_TOPIC", JOINT_STATE, "STATE_QOS", gate="min_applied_subscribers"),
               _ep("CLOCK_TOPIC", CLOCK, "CLOCK_QOS", gate="min_clock_subscribers"),
               _ep("AIRSPEED_TOPIC", FLOAT64, "LATCHED_QOS"),
               _ep("GUST_TOPIC", FLOAT64, "STATE_QOS"),
               _ep("MEASUREMENT_TOPIC", JOINT_STATE, "STATE_QOS", WITH_SENSOR, gate="min_measurement_subscribers"),
               DIAGNOSTICS),
    subscribes=(_ep("FLAP_CMD_TOPIC", JOINT_STATE, "COMMAND_QOS", gate="min_command_publishers"),),
    parameter_table="aeroelastic_sim.sim_config:PARAMETERS")
CONTROLLER = NodeEntry(
    "controller", "", "aeroelastic_control.ros.controller_node",
    "aeroelastic_control.ros.controller_node:ControllerNode",
    publishes=(_ep(CANDIDATES, JOINT_STATE, "COMMAND_QOS", gate="min_command_subscribers"), DIAGNOSTICS),
    subscribes=(_ep("PITCH_REF_TOPIC", FLOAT64, "LATCHED_QOS"), _ep("AIRSPEED_TOPIC", FLOAT64, "LATCHED_QOS"),
                _ep("FLAP_APPLIED_TOPIC", JOINT_STATE, "STATE_QOS"),
                _ep("STATE_TOPIC", JOINT_STATE, "STATE_QOS", ON_TRUE_STATE),
                _ep("STATE_ESTIMATE_TOPIC", JOINT_STATE, "STATE_QOS", ON_ESTIMATE)),
    parameter_table="aeroelastic_control.ros.controller_node:PARAMETERS", ready_service=True)
"""The shape of every controller type's node (their executables and modules: ``core.registry``)."""
ESTIMATOR = NodeEntry(
    "estimator", "state_estimator", "aeroelastic_control.ros.estimator_node",
    "aeroelastic_control.ros.estimator_node:StateEstimatorNode",
    publishes=(_ep("STATE_ESTIMATE_TOPIC", JOINT_STATE, "STATE_QOS", gate="min_estimate_subscribers"),
               DIAGNOSTICS),
    subscribes=(_ep("AIRSPEED_TOPIC", FLOAT64, "LATCHED_QOS"), _ep("FLAP_APPLIED_TOPIC", JOINT_STATE, "STATE_QOS"),
                _ep("MEASUREMENT_TOPIC", JOINT_STATE, "STATE_QOS")),
    parameter_table="aeroelastic_control.ros.estimator_node:PARAMETERS", ready_service=True)
MUX = NodeEntry(
    "mux", "flap_mux", "aeroelastic_control.ros.mux_node", "aeroelastic_control.ros.mux_node:FlapMuxNode",
    publishes=(_ep("FLAP_CMD_TOPIC", JOINT_STATE, "COMMAND_QOS"),
               _ep("ACTIVE_CONTROLLER_TOPIC", STRING, "LATCHED_QOS"), DIAGNOSTICS),
    subscribes=(_ep("STATE_TOPIC", JOINT_STATE, "STATE_QOS"), _ep(CANDIDATES, JOINT_STATE, "COMMAND_QOS")),
    parameter_table="aeroelastic_control.ros.mux_node:PARAMETERS")
RECORDER = NodeEntry(
    "recorder", "recorder_node", "aeroelastic_control.ros.recorder_node",
    "aeroelastic_control.ros.recorder_node:RecorderNode",
    publishes=(DIAGNOSTICS,),
    subscribes=(*THE_LOOP, _ep("MEASUREMENT_TOPIC", JOINT_STATE, "STATE_QOS"),
                _ep("STATE_ESTIMATE_TOPIC", JOINT_STATE, "STATE_QOS"), _ep("CLOCK_TOPIC", CLOCK, "CLOCK_QOS"),
                DIAGNOSTICS, _ep(CANDIDATES, JOINT_STATE, "COMMAND_QOS")),
    parameter_table="aeroelastic_control.ros.recorder_node:PARAMETERS", in_loop=False)
LIVE_VIEW = NodeEntry(
    "live_view", "live_view", "aeroelastic_control.ros.live_view_node",
    "aeroelastic_control.ros.live_view_node:LiveViewNode",
    publishes=(DIAGNOSTICS,),
    subscribes=(*THE_LOOP, DIAGNOSTICS),
    parameter_table="aeroelastic_control.ros.live_view_node:PARAMETERS", waited_for=False, in_loop=False)
"""Subscribes to a sample stream only while a client of its WebSocket server watches it (the latched ones
always)."""
CONTAINER = NodeEntry("container", "stack_container", "aeroelastic_control.ros.stack_container",
                      "aeroelastic_control.ros.stack_container:spin_plan")
"""Not a node: the process holding the loop's nodes (``run --ros --compose``)."""
RUNNER = NodeEntry(
    "runner", "", "aeroelastic_control.rosrun.runner", "aeroelastic_control.rosrun.runner:RunnerNode",
    publishes=(_ep("PITCH_REF_TOPIC", FLOAT64, "LATCHED_QOS"),),
    subscribes=(_ep("STATE_TOPIC", JOINT_STATE, "STATE_QOS"),
                _ep("FLAP_APPLIED_TOPIC", JOINT_STATE, "STATE_QOS", when=WITH_LOCKSTEP_EVENTS),
                DIAGNOSTICS, _ep(CANDIDATES, JOINT_STATE, "COMMAND_QOS", when=WITH_LOCKSTEP_EVENTS)))
"""The node ``aeroelastic run --ros`` drives a run with (no executable of its own). It reads every step's
applied flap and candidates only where it needs them (:data:`WITH_LOCKSTEP_EVENTS`): each reader more of a
stream is one more delivery of every sample, paid by its writer and by the runner's process."""

NODES: tuple[NodeEntry, ...] = (SIMULATOR, MUX, RECORDER, ESTIMATOR, CONTAINER, LIVE_VIEW)
"""Every executable of the stack that is not a controller's node."""

IN_CONTAINER = (SIMULATOR, CONTROLLER, MUX, ESTIMATOR, RECORDER)
"""The nodes a ``stack_container`` can hold (its plan's modules)."""

LAUNCH_PARAMETER_FILES = {SIMULATOR.executable: "sim_node.yaml", "lqr_node": "lqr.yaml",
                          "volterra_mpc_node": "volterra_mpc.yaml", MUX.executable: "flap_mux.yaml",
                          RECORDER.executable: "recorder.yaml"}
"""``launch/stack.launch.py``'s nodes: executable (and node name) -> its parameter file of config/params/."""

GUARD_MODULE = "aeroelastic_control.rosrun.child_process"
"""The wrapper ``run --ros`` starts each node's module under (``python -m <guard> <module> ...``)."""


def console_scripts(controller_scripts: list[str]) -> list[str]:
    """Every ``console_scripts`` entry point of ``setup.py``: the simulator, the controllers' nodes (given, from
    the controller registry), then the other nodes."""
    return [SIMULATOR.console_script, *controller_scripts, *(n.console_script for n in NODES[1:])]


def resolve(ref: str) -> Any:
    """The object a ``"module:attr"`` string names (its module imported now)."""
    module, _, attr = ref.partition(":")
    return getattr(importlib.import_module(module), attr)


def node_class(entry: NodeEntry) -> type:
    """The node class of ``entry``."""
    return resolve(entry.node_class)
