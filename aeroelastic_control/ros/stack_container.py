"""``stack_container``: nodes of the stack in one process, on one executor (a ROS 2 component container).

``aeroelastic run --ros --compose`` starts this instead of one process per node of the loop: the same nodes
(simulator, controllers in hot standby, flap mux; the recorder and a live view, not in the loop, stay
processes of their own), built from the same parameters, with the same names, topics, parameters and
services, so the node contract does not change for a user (``ros2 param set /flap_mux active_controller lqr``
still switches at runtime). What changes is the transport between them: messages from node to node are
handed over in process (:mod:`aeroelastic_control.ros.intra_process`: no serialisation, no DDS, the loop's answer
path first, every message still published on DDS for the processes outside, after the loop's answer), and
rclpy's default QoS event handlers, which only log and slow every turn of the executor, are dropped
(docs/realtime.md has the measurements). The separate-process mode stays for distributing the nodes over
machines.

Usage::

    stack_container --plan PLAN.json [--no-intra-process] [--ros-args ...]

``--no-intra-process``: every message between the nodes through DDS, and the event handlers kept (the
container as it was before intra-process delivery; also what happens, with a line in the log saying why,
under an RMW other than Fast DDS or with a Fast DDS profile file of your own).

``PLAN.json`` lists the nodes in start order, each ``{"name": ..., "module": ..., "args": [...]}``: the node
module (``aeroelastic_sim.node``, a controller node module of :data:`CONTROLLER_TYPES`,
``aeroelastic_control.ros.mux_node``, ``aeroelastic_control.ros.recorder_node``) and its ``--ros-args`` (``-p`` and
``-r __node:=<name>``), exactly what the separate-process mode passes on each node's command line
(:func:`aeroelastic_control.rosrun.plan.into_container` writes it). The executor is rclpy's single-threaded one (its
experimental ``EventsExecutor`` was tried: with it the simulator's run never started). The process runs until
SIGINT or SIGTERM, even once the simulator has finished (the recorder takes the last samples; the runner
stops it after), then closes the bag; the exit code is 1 if the simulator's run failed, 2 for a bad plan or
parameter, else 0.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from aeroelastic_control.core import contract
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.registry import CONTROLLER_TYPES
from aeroelastic_control.ros.dds_profile import prepare, release
from aeroelastic_control.ros.intra_process import IntraProcessBus
from aeroelastic_control.ros.node_main import drop_default_event_handlers, init_ros, settle_garbage
from aeroelastic_control.ros.recorder_node import RecorderNode
from aeroelastic_control.core.node_table import CONTROLLER, IN_CONTAINER, SIMULATOR, node_class
from aeroelastic_sim.node import SimNode
from aeroelastic_sim.stepper import Phase

NODE_NAME = contract.STACK_CONTAINER


def build_node(entry: dict[str, Any]) -> Node:
    """One node of the plan, with its own ``--ros-args`` (ConfigError for a module that is no node of the stack):
    the node classes of :data:`~aeroelastic_control.core.node_table.IN_CONTAINER`."""
    module, args = entry.get("module"), list(entry.get("args") or [])
    for ctype, entry_type in CONTROLLER_TYPES.items():
        if entry_type.node_module == module:
            return node_class(CONTROLLER)(ctype, ctype, cli_args=args)
    for held in IN_CONTAINER:
        if held.module == module and held is not CONTROLLER:
            # The simulator: the container outlives the run (no wait for the last samples' acknowledgements).
            extra = {"ack_on_finish": False} if held is SIMULATOR else {}
            return node_class(held)(cli_args=args, **extra)
    raise ConfigError(f"--plan: {entry.get('name')!r}: module {module!r} is not a node of the stack")


def read_plan(path: str) -> list[dict[str, Any]]:
    try:
        with open(path, encoding="utf-8") as fh:
            plan = json.load(fh)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"--plan: cannot read {path}: {getattr(exc, 'strerror', None) or exc}") from None
    if not isinstance(plan, list) or not all(isinstance(e, dict) for e in plan):
        raise ConfigError(f"--plan: {path} must hold a list of nodes ({{name, module, args}})")
    return plan


def main(args: Sequence[str] | None = None) -> int:
    """Run the plan's nodes in this process until SIGINT/SIGTERM; returns the exit code."""
    argv = list(sys.argv[1:] if args is None else args)
    ros_part = argv[argv.index("--ros-args"):] if "--ros-args" in argv else []
    parser = argparse.ArgumentParser(prog=NODE_NAME, description=__doc__.splitlines()[0])
    parser.add_argument("--plan", required=True, help="JSON list of the nodes: name, module, --ros-args")
    parser.add_argument("--no-intra-process", action="store_true",
                        help="every message between the nodes through DDS (no intra-process delivery)")
    options = parser.parse_args(argv[:len(argv) - len(ros_part)])
    try:
        plan = read_plan(options.plan)
    except ConfigError as exc:
        print(f"{NODE_NAME}: error: {exc}", file=sys.stderr)
        return 2
    profile, why_not = (None, "--no-intra-process") if options.no_intra_process else \
        prepare(rclpy.utilities.get_rmw_implementation_identifier(), ignore_local_endpoints=True)
    try:
        return spin_plan(plan, ros_part, why_not if profile is None else None)
    finally:
        if profile is not None:
            release(profile)


def spin_plan(plan: list[dict[str, Any]], ros_args: list[str], no_intra_process: str | None) -> int:
    """Build the plan's nodes, connect them in process (unless ``no_intra_process`` says why not), spin until
    shutdown; returns the exit code."""
    if not init_ros(NODE_NAME, [NODE_NAME, *ros_args]):
        return 2
    nodes: list[Node] = []
    code = 0
    try:
        try:
            for entry in plan:
                nodes.append(build_node(entry))
        except ConfigError as exc:
            print(f"{NODE_NAME}: error: {exc}", file=sys.stderr)
            return 2
        if no_intra_process is None:
            topics = IntraProcessBus(nodes, first=contract.is_answer_topic).topics
            dropped = drop_default_event_handlers(nodes)
            print(f"{NODE_NAME}: intra-process delivery on {len(topics)} topics: {' '.join(topics)}; "
                  f"{dropped} default QoS event handlers dropped", file=sys.stderr)
        else:
            print(f"{NODE_NAME}: no intra-process delivery ({no_intra_process}): every message through DDS",
                  file=sys.stderr)
        settle_garbage()
        executor = SingleThreadedExecutor()
        for node in nodes:
            executor.add_node(node)
        executor.spin()
    except ConfigError as exc:  # a node refusing to start on what it finds in the graph (TrustError)
        print(f"{NODE_NAME}: error: {exc}", file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in nodes:
            if isinstance(node, SimNode) and node.done.done() and node.done.result() is Phase.FAILED:
                code = 1
            if isinstance(node, RecorderNode):
                node.close()
                print(f"{NODE_NAME}: bag closed: {node.bag.path}", file=sys.stderr)
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
