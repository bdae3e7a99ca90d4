"""Benchmark of rclpy's own floor: one hop between two processes, with nothing of the stack in between.

Run: ``.venv/bin/python bench/bench_rclpy_hop.py [--n 3000] [--domain 91] [--executor default|lean] [--node-like]``
(a script, not a timed test).

Two processes on this machine, each one rclpy node on the default single-threaded executor, as every node of the
stack: ``ping`` publishes a state message (sensor_msgs/JointState, the stack's state QoS, the simulator's
message) and ``pong`` answers each one at once with a command message (the controllers' QoS); ping publishes the
next state when the answer arrives. Prints the round trip (two hops: delivery, the executor's wake-up and
callback, publication, twice) as median / p99 / max over ``--n`` round trips, and half of it, the cost of one
hop. A lockstep step of the stack is three hops (simulator -> controller -> mux -> simulator): compare with
``bench/bench_stack.py``'s lockstep figure (ms per step = 10 / real-time factor), measured in the same minutes,
to see how much of a step is rclpy's floor and how much the stack's own work (more messages per step, more
readers of each, and the callbacks).

``--executor lean`` spins pong on :class:`~aeroelastic_control.ros.lean_executor.LeanExecutor` (the stack's node
processes' executor) instead of rclpy's default one; ``--node-like`` gives pong the entities of a node of the
stack beside its answer (three more subscriptions, two more publishers, a 10 Hz timer, no default QoS event
handlers), so that the executor's turn, which visits every entity, costs what it costs in a node. The CPU time of
the pong process per round trip is printed too (``/proc``, over the measured round trips).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aeroelastic_control.core.latency import latency_stats  # noqa: E402 - after the path

PING, PONG = "bench_hop/state", "bench_hop/command"


def pong(executor_kind: str, node_like: bool) -> None:
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    from aeroelastic_control.ros import messages as ifc
    from aeroelastic_control.core.contract import stamp_to_ns
    from aeroelastic_control.ros.lean_executor import LeanExecutor
    from aeroelastic_control.ros.node_main import drop_default_event_handlers

    rclpy.init()
    node = rclpy.create_node("bench_hop_pong")
    out = node.create_publisher(JointState, PONG, ifc.COMMAND_QOS)

    def answer(msg: JointState) -> None:
        out.publish(ifc.flap_to_msg(0.001, stamp_to_ns(msg.header.stamp)))

    node.create_subscription(JointState, PING, answer, ifc.STATE_QOS)
    if node_like:
        for k in range(3):
            node.create_subscription(JointState, f"bench_hop/other_{k}", lambda msg: None, ifc.STATE_QOS)
        for k in range(2):
            node.create_publisher(JointState, f"bench_hop/out_{k}", ifc.COMMAND_QOS)
        node.create_timer(0.1, lambda: None)
        drop_default_event_handlers([node])
    executor = LeanExecutor() if executor_kind == "lean" else SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


def cpu_seconds(pid: int) -> float:
    """User and system CPU time of process ``pid`` so far (``/proc/PID/stat``)."""
    fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def ping(n: int, peer: int) -> tuple[list[float], float]:
    import rclpy
    from sensor_msgs.msg import JointState

    from aeroelastic_control.ros import messages as ifc

    rclpy.init()
    node = rclpy.create_node("bench_hop_ping")
    out = node.create_publisher(JointState, PING, ifc.STATE_QOS)
    times: list[float] = []
    sent = [0.0]

    def send(k: int) -> None:
        sent[0] = time.perf_counter()
        out.publish(ifc.state_to_msg([0.001, 0.02, 0.0, 0.1], k * 10_000_000))

    def on_answer(msg: JointState) -> None:
        times.append(time.perf_counter() - sent[0])
        if len(times) < n:
            send(len(times))

    node.create_subscription(JointState, PONG, on_answer, ifc.COMMAND_QOS)
    deadline = time.monotonic() + 30
    while out.get_subscription_count() < 1 or node.count_publishers(PONG) < 1:
        if time.monotonic() > deadline:
            raise SystemExit("bench_rclpy_hop: the pong process never matched")
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(0.5)  # both sides matched both ways
    cpu_before = cpu_seconds(peer)
    send(0)
    deadline = time.monotonic() + 120
    while len(times) < n and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    cpu = cpu_seconds(peer) - cpu_before
    node.destroy_node()
    rclpy.try_shutdown()
    return times, cpu


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, default=3000, help="round trips (default 3000)")
    parser.add_argument("--domain", type=int, default=91, help="ROS_DOMAIN_ID of the two processes (default 91)")
    parser.add_argument("--executor", choices=("default", "lean"), default="default",
                        help="pong's executor: rclpy's SingleThreadedExecutor (default) or the stack's LeanExecutor")
    parser.add_argument("--node-like", action="store_true",
                        help="give pong a stack node's other entities (3 subscriptions, 2 publishers, a timer)")
    parser.add_argument("--role", choices=("pong",), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role == "pong":
        pong(args.executor, args.node_like)
        return 0
    os.environ["ROS_DOMAIN_ID"] = str(args.domain)
    peer = subprocess.Popen([sys.executable, __file__, "--role", "pong", "--executor", args.executor]
                            + (["--node-like"] if args.node_like else []), env=dict(os.environ))
    try:
        times, cpu = ping(args.n, peer.pid)
    finally:
        peer.terminate()
        peer.wait(timeout=10)
    if not times:
        print("bench_rclpy_hop: no round trip completed")
        return 1
    stats = latency_stats(1e3 * t for t in times)  # nearest-rank percentiles, as the stack's latency figures
    p50 = stats.p50
    print(f"# rclpy round trip between two processes (JointState, the stack's QoS), {stats.count} round trips; "
          f"pong on the {args.executor} executor{', node-like' if args.node_like else ''}; "
          f"load average {'/'.join(open('/proc/loadavg').read().split()[:3])}")
    print(f"pong's CPU per round trip: {1e3 * cpu / stats.count:.3f} ms")
    print(f"round trip: median {p50:.3f} ms, p99 {stats.p99:.3f} ms, max {stats.max:.3f} ms; "
          f"one hop: median {p50 / 2:.3f} ms")
    print(f"a lockstep step of three such hops: {1.5 * p50:.2f} ms, i.e. at most {10 / (1.5 * p50):.1f}x real time "
          "at 100 Hz with nothing else to do")
    return 0


if __name__ == "__main__":
    sys.exit(main())
