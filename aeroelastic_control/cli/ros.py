"""ROS subcommands of ``aeroelastic``: ``switch`` (the runtime controller swap), and ``run --ros``.

``run --ros`` is registered with ``run`` (:mod:`aeroelastic_control.cli.run`),
which hands over to :func:`run_ros_command` here.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from aeroelastic_control.core import contract
from aeroelastic_control.cli.output import check_output_file, print_metrics, print_progress, status_note
from aeroelastic_control.core.errors import ConfigError, DataError
from aeroelastic_control.core.run_status import COMPLETED, DIVERGED, FAILED, INTERRUPTED, dumps, exit_code
from aeroelastic_control.simulation.result import write_trajectory_csv

EXIT_REFUSED = 2
"""Exit code of ``switch`` when the mux refuses the request (unknown name, controller not answering)."""
EXIT_UNREACHABLE = 1
"""Exit code of ``switch`` when no mux answers (the stack is not running, or too slow)."""


def register(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser("switch", help="make NAME the active controller (sets flap_mux's active_controller "
                                      "through its parameter service, like `ros2 param set`)")
    s.add_argument("controller", help="controller name, e.g. lqr or volterra_mpc")
    s.add_argument("--mux", default=contract.MUX_NODE, help=f"name of the mux node (default: {contract.MUX_NODE})")
    s.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for the mux (default 5)")
    s.set_defaults(func=cmd_switch)


# --------------------------------------------------------------------------- switch
def cmd_switch(args: argparse.Namespace) -> int:
    from aeroelastic_control.ros.switch_client import switch  # rclpy: only when talking to a running stack

    ok, reason = switch(args.controller, args.mux, args.timeout)
    if ok:
        print(f"active controller: {args.controller}")
        return 0
    if ok is None:
        print(f"aeroelastic switch: error: {reason}", file=sys.stderr)
        return EXIT_UNREACHABLE
    print(f"aeroelastic switch: refused: {reason}", file=sys.stderr)
    return EXIT_REFUSED


# --------------------------------------------------------------------------- run --ros
def _analyse(ros: Any) -> Any:
    """The bag's analysis; None when a run that was interrupted or failed recorded nothing to analyse."""
    from aeroelastic_control.analysis.bag_analysis import analyze_bag  # the bag reader: loaded only by runs that record

    try:
        return analyze_bag(ros.bag)
    except (ConfigError, DataError):
        if ros.interrupted or ros.failure:
            return None
        raise


def ros_status(analysed: str, ros: Any) -> str:
    """Status of a ROS run: the bag's (completed or diverged), unless the runner was interrupted or failed.

    A divergence seen in the bag wins: the run was over when the interruption or failure came.
    """
    if analysed == DIVERGED:
        return DIVERGED
    if ros.interrupted:
        return INTERRUPTED
    if ros.failure:
        return FAILED
    return analysed


def _print_summary(metrics: dict[str, Any]) -> None:
    print_metrics(metrics)
    print(f"fallbacks       {metrics['fallbacks']}")
    print(f"bag             {metrics['bag']}")


def _write_outputs(run: Any, args: argparse.Namespace) -> list[str]:
    """Write ``--trajectory`` and ``--plot`` (each even if the other fails); returns one line per failure."""
    from aeroelastic_control.analysis.bag_analysis import plot_run  # the bag reader: loaded only by runs that record

    errors = []
    for option, path, write in (("--trajectory", args.trajectory, write_trajectory_csv),
                                ("--plot", args.plot, plot_run)):
        if not path:
            continue
        try:
            write(run, path)
        except (OSError, ValueError) as exc:
            errors.append(f"{option} {path}: cannot write: {getattr(exc, 'strerror', None) or exc}")
            continue
        if not args.json:
            print(f"{option[2:]:<16}{path}")
    return errors


def run_ros_command(args: argparse.Namespace) -> int:
    """``run --ros``: real processes, a bag, and the bag's analysis printed like an in-process run.

    The metrics (JSON or summary) are printed before ``--trajectory``/``--plot`` are written, so a
    write that fails loses nothing; both paths are checked before any process starts.
    """
    for option, path in (("--trajectory", args.trajectory), ("--plot", args.plot)):
        if path:
            check_output_file(path, option)
    from aeroelastic_control.rosrun.runner import RunFailed, run_ros  # rclpy: loaded only by runs through ROS
    from aeroelastic_control.loop.live_view import DEFAULT_PORT  # loaded only by runs through ROS

    show = sys.stderr.isatty() and not args.json
    try:
        live_port = (DEFAULT_PORT if args.live_port is None else args.live_port) if args.live else None
        ros = run_ros(args.scenario, args.overrides, out=args.out, progress=print_progress if show else None,
                      live_port=live_port, compose=args.compose, rt_priority=args.rt_priority,
                      standby_nice=args.standby_nice)
    except RunFailed as exc:
        if exc.run is None:
            raise
        ros = exc.run  # what was recorded is still analysed and printed
    finally:
        if show:
            print(file=sys.stderr)
    if ros.failure:
        print(f"aeroelastic run: error: {ros.failure}", file=sys.stderr)
    run = _analyse(ros)
    if run is None:
        status = INTERRUPTED if ros.interrupted else FAILED
        print(f"aeroelastic run: {status} before any state was recorded; nothing to analyse", file=sys.stderr)
        return exit_code(status)
    for problem in run.problems:
        print(f"aeroelastic run: warning: {problem}", file=sys.stderr)
    metrics = run.to_json()
    metrics["status"] = ros_status(metrics.get("status", COMPLETED), ros)
    metrics.update(wall_s=ros.wall_s, exit_codes=ros.exit_codes, warnings=ros.warnings, run_id=ros.run_id,
                   failure=ros.failure)
    if args.json:
        print(dumps(metrics))
    else:
        _print_summary(metrics)
    sys.stdout.flush()
    note = status_note(metrics)
    if note:
        print(f"aeroelastic run: {note}", file=sys.stderr)
    errors = _write_outputs(run, args)
    for error in errors:
        print(f"aeroelastic run: error: {error}", file=sys.stderr)
    return 2 if errors else exit_code(metrics["status"])
