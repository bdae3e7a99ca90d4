"""The ``main()`` every node of the stack shares: start, spin, shut down cleanly.

A bad parameter at start-up (:class:`ConfigError`) prints one line naming it
and returns 2, without a traceback; Ctrl-C (SIGINT) and SIGTERM end the spin
quietly, ``on_exit`` runs (the recorder closes its bag there), and the node
and the context are destroyed.
"""

from __future__ import annotations

import sys
from typing import Callable, Sequence, TypeVar

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from aeroelastic_control.core.errors import ConfigError

N = TypeVar("N", bound=Node)


def spin_node(make_node: Callable[[], N], name: str, args: Sequence[str] | None = None, *,
              on_exit: Callable[[N], None] | None = None) -> int:
    """Run the node built by ``make_node`` until shutdown; returns the process exit code."""
    rclpy.init(args=args)
    node: N | None = None
    try:
        try:
            node = make_node()
        except ConfigError as exc:
            print(f"{name}: error: {exc}", file=sys.stderr)
            return 2
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            if on_exit is not None:
                on_exit(node)
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
