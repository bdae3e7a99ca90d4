"""Core subcommands of ``aeroelastic``: ``modes`` and ``run``."""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from typing import Any

from aeroelastic_control.core import safe_yaml
from aeroelastic_control.cli.output import check_output_file, print_metrics, print_progress, status_note
from aeroelastic_control.core.errors import ConfigError, short_repr
from aeroelastic_control.core.run_status import dumps
from aeroelastic_control.simulation.scenario import load_scenario
from aeroelastic_sim.model import AeroelasticPlant, PlantParameters, check_airspeed, flutter_speed


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("modes", help="modal table of the linearised plant and the linear flutter speed")
    p.add_argument("--airspeed", type=float, required=True, help="free-stream velocity U, m/s")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="override a plant parameter (repeatable), e.g. --param c_alpha=0.18")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=cmd_modes)

    r = sub.add_parser("run", help="run a scenario file and print its metrics")
    r.add_argument("scenario", help="scenario YAML file")
    r.add_argument("--set", action="append", default=[], metavar="DOTTED.KEY=VALUE", dest="overrides",
                   help="override a scenario key (value parsed as YAML; list items by index), repeatable")
    r.add_argument("--in-process", action="store_true",
                   help="run the plant and controller cores in this process (the default)")
    r.add_argument("--ros", action="store_true",
                   help="run every node as its own ROS 2 process over DDS, record a bag and analyse it")
    r.add_argument("--out", metavar="BAGDIR", help="with --ros: bag directory to create (default runs/<name>_<time>)")
    r.add_argument("--plot", metavar="OUT.png", help="with --ros: also write the analysis plot")
    r.add_argument("--compose", action="store_true",
                   help="with --ros: every node in one process on one executor (stack_container; docs/realtime.md)")
    r.add_argument("--rt-priority", type=int, metavar="N",
                   help="with --ros: the loop's processes under SCHED_FIFO at priority N (1..99), where permitted; "
                        "for realtime timing on a loaded machine (docs/realtime.md)")
    r.add_argument("--standby-nice", type=int, metavar="N",
                   help="with --ros: the controllers in hot standby at N more niceness (1..19), followed at each "
                        "switch, where lowering it back is permitted (docs/realtime.md)")
    r.add_argument("--live", action="store_true",
                   help="with --ros: serve the run live to Foxglove (ws://127.0.0.1:8765; docs/live_view.md)")
    r.add_argument("--live-port", type=int, metavar="N", help="with --live: the WebSocket port (default 8765)")
    r.add_argument("--json", action="store_true", help="print the metrics as JSON")
    r.add_argument("--trajectory", metavar="OUT.csv", help="write the trajectory as CSV")
    r.set_defaults(func=cmd_run)


def parse_param_overrides(items: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--param {short_repr(item)}: expected NAME=VALUE")
        name, value = item.split("=", 1)
        out[name.strip()] = safe_yaml.load(value, f"--param {short_repr(name.strip())}")
    return out


def modes_report(airspeed: float, params: PlantParameters) -> dict[str, Any]:
    plant = AeroelasticPlant(check_airspeed(airspeed, "--airspeed"), params)
    modes = plant.modes()
    return {
        "airspeed": plant.airspeed,
        "eigenvalues": [[float(e.real), float(e.imag)] for e in plant.eigenvalues()],
        "modes": [{"frequency_rad_s": m.frequency_rad_s, "damping_ratio": m.damping_ratio,
                   "settling_or_doubling_time_s": m.settling_or_doubling_time_s, "stable": m.stable,
                   "eigenvalue": [m.eigenvalue.real, m.eigenvalue.imag]} for m in modes],
        "flutter_speed": flutter_speed(params),
    }


def cmd_modes(args: argparse.Namespace) -> int:
    params = PlantParameters.from_overrides(parse_param_overrides(args.param), path="--param")
    report = modes_report(args.airspeed, params)
    if args.json:
        print(dumps(report))
        return 0
    print(f"Linearised plant at U = {report['airspeed']:g} m/s")
    print(f"{'pole':>24}  {'frequency':>12}  {'damping':>10}  {'settle/double':>14}")
    for m in report["modes"]:
        re_, im_ = m["eigenvalue"]
        kind = "settle" if m["stable"] else "double"
        print(f"{re_:10.4f} ± {abs(im_):9.4f}i  {m['frequency_rad_s']:8.3f} rad/s  {m['damping_ratio']:10.4g}  "
              f"{m['settling_or_doubling_time_s']:8.3f} s ({kind})")
    print(f"linear flutter speed: {report['flutter_speed']:.4f} m/s")
    return 0


def _needs(given: bool, flag: str, needed: bool, what: str) -> None:
    """``flag`` given without what it needs: ``FLAG needs WHAT``."""
    if given and not needed:
        raise ConfigError(f"{flag} needs {what}")


def _within(value: int | None, flag: str, what: str, low: int, high: int) -> None:
    """``flag``'s value, if given, must be ``what`` in ``low..high``."""
    if value is not None and not low <= value <= high:
        raise ConfigError(f"{flag}: must be {what} in {low}..{high}, got {value}")


def cmd_run(args: argparse.Namespace) -> int:
    if args.ros and args.in_process:
        raise ConfigError("--ros and --in-process exclude each other")
    if (args.out or args.plot) and not args.ros:
        raise ConfigError("--out and --plot need --ros (an in-process run records no bag)")
    _needs(args.compose, "--compose", args.ros, "--ros (it composes the ROS nodes into one process)")
    _needs(args.rt_priority is not None, "--rt-priority", args.ros,
           "--ros (it sets the priority of the ROS node processes)")
    _within(args.rt_priority, "--rt-priority", "a SCHED_FIFO priority", 1, 99)
    if args.standby_nice is not None and not (args.ros and 1 <= args.standby_nice <= 19):
        raise ConfigError(f"--standby-nice: needs --ros and a niceness in 1..19, got {args.standby_nice}")
    _needs(args.live, "--live", args.ros, "--ros (the live view subscribes to the ROS topics)")
    _needs(args.live_port is not None, "--live-port", args.live, "--live")
    _within(args.live_port, "--live-port", "a port number", 1, 65535)
    if args.ros:
        return cmd_run_ros(args)
    scenario = load_scenario(args.scenario, args.overrides)
    if args.trajectory:
        check_output_file(args.trajectory, "--trajectory")
    for warning in scenario.warnings:
        print(f"aeroelastic run: warning: {warning}", file=sys.stderr)
    show = sys.stderr.isatty() and not args.json
    # the Python API (and through it the kernel identification's scipy): loaded only by the run itself
    from aeroelastic_control.api import run

    result = run(scenario, progress=print_progress if show else None)
    if show:
        print(file=sys.stderr)
    metrics = result.metrics
    if metrics.get("failure"):  # as a --ros run's: the error first, then what was recorded
        print(f"aeroelastic run: error: {metrics['failure']}", file=sys.stderr)
    if args.json:
        print(dumps(metrics))
    else:
        print_metrics(metrics)
    sys.stdout.flush()
    for name, statuses in result.raw.statuses.items():
        bad = Counter(st for st in statuses if st not in ("", "ok"))
        if bad:
            kinds = ", ".join(f"{kind} {n}" for kind, n in bad.most_common())
            print(f"aeroelastic run: warning: controller {name}: {sum(bad.values())} of {len(statuses)} steps not ok "
                  f"({kinds}): a substitute command, not a regular solve", file=sys.stderr)
    note = status_note(metrics)
    if note:
        print(f"aeroelastic run: {note}", file=sys.stderr)
    if args.trajectory:  # after the metrics, so that a failed write loses nothing
        try:
            result.to_csv(args.trajectory)
        except OSError as exc:
            print(f"aeroelastic run: error: --trajectory {args.trajectory}: cannot write: {exc.strerror or exc}",
                  file=sys.stderr)
            return 2
        if not args.json:
            print(f"trajectory      {args.trajectory}")
    return result.exit_code


def cmd_run_ros(args: argparse.Namespace) -> int:
    """``run --ros``: real processes, a bag, and the bag's analysis printed like an in-process run.

    See :func:`aeroelastic_control.cli.ros.run_ros_command` (status, exit code, output order).
    """
    from aeroelastic_control.cli.ros import run_ros_command  # cli_ros imports this module: a cycle otherwise

    return run_ros_command(args)
