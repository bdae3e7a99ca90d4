"""ROS subcommands of ``aeroelastic``: ``switch`` (the runtime controller swap)."""

from __future__ import annotations

import argparse
import sys


def register(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser("switch", help="make NAME the active controller (sets flap_mux's active_controller "
                                      "through its parameter service, like `ros2 param set`)")
    s.add_argument("controller", help="controller name, e.g. lqr or volterra_mpc")
    s.add_argument("--mux", default="flap_mux", help="name of the mux node (default: flap_mux)")
    s.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for the mux (default 5)")
    s.set_defaults(func=cmd_switch)


def switch(controller: str, mux: str = "flap_mux", timeout: float = 5.0) -> tuple[bool, str]:
    """Set ``active_controller`` on the mux; returns ``(accepted, reason)``."""
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    with rclpy.init(args=[]):
        node = rclpy.create_node("aeroelastic_switch")
        try:
            client = AsyncParameterClient(node, mux)
            if not client.wait_for_services(timeout_sec=timeout):
                return False, f"no parameter service of node '{mux}' found within {timeout} s (is the stack running?)"
            future = client.set_parameters([Parameter("active_controller", Parameter.Type.STRING, controller)])
            rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
            if not future.done():
                return False, f"'{mux}' did not answer within {timeout} s"
            result = future.result().results[0]
            return bool(result.successful), result.reason or "accepted"
        finally:
            node.destroy_node()


def cmd_switch(args: argparse.Namespace) -> int:
    ok, reason = switch(args.controller, args.mux, args.timeout)
    if ok:
        print(f"active controller: {args.controller}")
        return 0
    print(f"aeroelastic switch: refused: {reason}", file=sys.stderr)
    return 1
