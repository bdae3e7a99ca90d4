"""The ``main()`` every node of the stack shares: start, spin, shut down cleanly.

The standard shape of a ROS 2 node's entry point: ``rclpy.init(args=args)``,
build the node, spin, end quietly on Ctrl-C (SIGINT) and SIGTERM
(``KeyboardInterrupt``, ``ExternalShutdownException``), destroy the node,
``rclpy.try_shutdown()``. A bad parameter at start-up (:class:`ConfigError`
from the node's constructor) prints one line naming it and returns 2, without
a traceback, as does one raised by a callback (a node refusing to start on what
it finds in the graph: :class:`~aeroelastic_control.core.trusted_writers.TrustError`).
Any other exception out of a callback (a controller core failing mid-run) ends
the node with exit code 1 and one line naming the error and where it was raised
(:func:`failure_line`), never a traceback (unless a signal has shut the context
down meanwhile: a callback caught mid-way by SIGTERM (ros2 launch, docker stop)
fails on its next publish ("context is invalid"), and that is a stop, exit 0): the runner shows a node's last log
lines, and the mux falls back from a controller that stopped answering;
so do arguments rcl refuses (``rclpy.init`` fails before any node exists, e.g.
``-p initial_state:=[0, 0.1]`` mixes an integer and a double). ``on_exit`` runs before the node is destroyed (the recorder closes
its bag there). Once the node is built, everything allocated so far (modules,
the controller's matrices and solver, the node) is moved out of the garbage
collector's reach (:func:`settle_garbage`), so that a full collection in the
100 Hz loop does not walk it, and rclpy's default QoS event handlers are dropped
(:func:`drop_default_event_handlers`: two per publisher and subscription, which only
log, and which every turn of the executor visits), as in the composed stack. The node spins on a
:class:`~aeroelastic_control.ros.lean_executor.LeanExecutor` of its own (rclpy's single-threaded executor with
a kept wait set and direct subscription and timer callbacks).
"""

from __future__ import annotations

import gc
import os
import sys
import traceback
from typing import Callable, Iterable, Sequence, TypeVar

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.task import Future

from aeroelastic_control.core.errors import ConfigError, exception_line
from aeroelastic_control.ros.lean_executor import LeanExecutor

N = TypeVar("N", bound=Node)


def settle_garbage() -> None:
    """Collect once, then freeze what survives (``gc.freeze``): start-up objects live as long as the process,
    and a full collection during the run then walks only what the run allocated (shorter pauses)."""
    gc.collect()
    gc.freeze()


def destroy_node(node: Node, executor: rclpy.executors.Executor | None = None) -> None:
    """``node.destroy_node()`` once the executor that spun it (default rclpy's global one, which
    ``rclpy.spin`` and ``rclpy.spin_once`` use) lets go of it.

    A spin that ends between two ready callbacks (a last ``spin_once``, Ctrl-C in ``spin``) leaves the executor's
    generator of ready callbacks suspended inside an ``ExitStack`` that holds its entities' handles, and while it
    lives ``destroy_node`` waits in ``destroy_when_not_in_use`` forever (seen in a test's exit: 8 minutes at 71 %
    CPU, py-spy at rclpy/node.py's ``destroy_node``). Closing the generator releases the handles; the executor
    starts a new one at its next spin (``_cb_iter`` is rclpy's own attribute: None once it is done)."""
    release_ready_callbacks(executor if executor is not None else rclpy.get_global_executor())
    node.destroy_node()


def release_ready_callbacks(executor: rclpy.executors.Executor) -> None:
    """Close the generator of ready callbacks a last spin of ``executor`` may have left suspended (it holds its
    entities' handles: :func:`destroy_node`); the executor starts a new one at its next spin."""
    pending = getattr(executor, "_cb_iter", None)  # rclpy's own attribute: None once it is done
    if pending is not None:
        pending.close()
        executor._cb_iter = None


def drop_default_event_handlers(nodes: Iterable[Node]) -> int:
    """Remove rclpy's default QoS event handlers (incompatible QoS, incompatible type: two per publisher
    and subscription, which only log a warning) from ``nodes``; returns how many.

    rclpy's executor visits every waitable of every node at every turn, ready or not: in a container of the
    stack's nodes these were 2/3 of them, and a turn took 0.64 ms instead of 0.27 ms (measured with 4 nodes);
    in a node process of its own they are 8-30 of its waitables (docs/realtime.md). The stack's own endpoints
    are compatible by construction (:mod:`aeroelastic_control.core.contract`); a tool of the user's that
    offers or requests an incompatible QoS is still warned about on its own side (its default handlers).
    """
    dropped = 0
    for node in nodes:
        for endpoint in (*node.publishers, *node.subscriptions):
            for handler in endpoint.event_handlers:
                node.remove_waitable(handler)
                handler.destroy()
                dropped += 1
            endpoint.event_handlers = []
    return dropped


def failure_line(exc: BaseException) -> str:
    """One line for an unexpected exception: :func:`~aeroelastic_control.core.errors.exception_line` and the
    innermost frame of the project's code that raised it (``file:line in function``)."""
    where = ""
    for frame in reversed(traceback.extract_tb(exc.__traceback__)):
        if "/site-packages/" not in frame.filename and "/lib/python" not in frame.filename:
            where = f" (at {os.path.basename(frame.filename)}:{frame.lineno} in {frame.name})"
            break
    return exception_line(exc) + where


def init_ros(name: str, args: Sequence[str] | None) -> bool:
    """``rclpy.init(args=args)``; False, after one line on stderr starting with ``name``, when rcl refuses the
    arguments (no node exists yet: the caller exits with 2)."""
    try:
        rclpy.init(args=args)
    except RuntimeError as exc:
        print(f"{name}: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return False
    return True


def spin_node(make_node: Callable[[], N], name: str, args: Sequence[str] | None = None, *,
              on_exit: Callable[[N], None] | None = None, until: Callable[[N], Future] | None = None,
              exit_code: Callable[[N], int] | None = None) -> int:
    """Run the node built by ``make_node`` until shutdown; returns the process exit code.

    Parameters
    ----------
    make_node:
        Builds the node (after ``rclpy.init``); a :class:`ConfigError` it raises is a user mistake.
    name:
        The node's name, which starts every error line.
    args:
        Command-line arguments (default ``sys.argv``).
    on_exit:
        Called with the node before it is destroyed, however the spin ended.
    until:
        The node's future whose completion ends the spin (e.g. a run that is over); None spins until
        shutdown.
    exit_code:
        The exit code once the spin ended normally (default 0); a shutdown by signal is 0.
    """
    if not init_ros(name, args):
        return 2
    node: N | None = None
    executor: LeanExecutor | None = None
    code = 0
    try:
        try:
            node = make_node()
        except ConfigError as exc:
            print(f"{name}: error: {exc}", file=sys.stderr)
            return 2
        drop_default_event_handlers([node])
        executor = LeanExecutor()
        executor.add_node(node)
        settle_garbage()
        if until is None:
            executor.spin()
        else:
            executor.spin_until_future_complete(until(node))
        if exit_code is not None:
            code = exit_code(node)
    except ConfigError as exc:  # refused while running, e.g. two writers claiming to be its peer
        print(f"{name}: error: {exc}", file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:
        if rclpy.ok():  # a callback failed mid-run: one line and exit 1, the node's peers carry on
            print(f"{name}: error: {failure_line(exc)}", file=sys.stderr)
            code = 1
        # else a signal shut the context down while a callback ran: its publish raised RCLError, a stop
    finally:
        if node is not None:
            if on_exit is not None:
                on_exit(node)
            destroy_node(node, executor)
        if executor is not None:
            executor.shutdown()
        rclpy.try_shutdown()
    return code
