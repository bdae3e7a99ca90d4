"""Bag subcommands of ``aeroelastic``: ``analyze`` (and, later, ``record`` and ``replay``).

Each subcommand has a ``_register_<name>(sub)`` function and a
``cmd_<name>(args) -> int``; :func:`register` lists them, so adding
``record``/``replay`` is one register function and one command each.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any, TextIO

from aeroelastic_control.errors import ConfigError
from aeroelastic_control.run_status import dumps


def register(sub: argparse._SubParsersAction) -> None:
    """Add the bag subcommands to the ``aeroelastic`` parser."""
    _register_analyze(sub)
    _register_record(sub)
    _register_replay(sub)


# --------------------------------------------------------------------------- record

def _register_record(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("record", help="record the stack's topics into a rosbag2 MCAP bag until Ctrl-C",
                       description="Record /aeroelastic/*, /controllers/*/flap_cmd, /clock and /diagnostics into "
                                   "a rosbag2-style MCAP bag directory (what recorder_node does). Ctrl-C closes "
                                   "the bag cleanly.")
    p.add_argument("--out", "-o", metavar="BAGDIR", help="bag directory to create (must not exist; default "
                                                          "rosbag2_<date>-<time>)")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="record only these topics")
    p.set_defaults(func=cmd_record)


def cmd_record(args: argparse.Namespace) -> int:
    from aeroelastic_control.recorder_node import record

    return record([], output=args.out, topics=args.topics)


# --------------------------------------------------------------------------- replay

def _register_replay(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="republish a bag with its recorded timing (and /clock)",
                       description="Republish the messages of a bag on their topics at their recorded times "
                                   "(scaled by --rate), with /clock, e.g. to run a controller node against a "
                                   "recorded state stream.")
    p.add_argument("bag", help="bag directory or .mcap file")
    p.add_argument("--rate", type=float, default=1.0, help="speed factor (2 = twice as fast; default 1)")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="replay only these topics")
    p.set_defaults(func=cmd_replay)


def cmd_replay(args: argparse.Namespace) -> int:
    from aeroelastic_control.replay import replay

    show = sys.stderr.isatty()

    def progress(i: int, n: int) -> None:
        if i == n or i % 200 == 0:
            print(f"\r{i}/{n} messages", end="", file=sys.stderr, flush=True)

    n = replay(args.bag, rate=args.rate, topics=args.topics, progress=progress if show else None)
    if show:
        print(file=sys.stderr)
    print(f"replayed {n} messages from {args.bag}")
    return 0


# --------------------------------------------------------------------------- analyze

def _register_analyze(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("analyze", help="metrics of a recorded run (per controller segment and overall) from a bag",
                       description="Rebuild a run from a rosbag2 MCAP bag and print the pitch RMSE and control "
                                   "effort (SPEC.md §2) per controller segment and overall, fallbacks, rejected "
                                   "inputs and solve times. A damaged bag is analysed as far as it can be read.")
    p.add_argument("bag", help="bag directory (with metadata.yaml or not) or .mcap file")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON (keys as 'aeroelastic run --json')")
    p.add_argument("--plot", metavar="OUT.png", help="write a PNG of pitch, reference and flap, segments shaded")
    p.set_defaults(func=cmd_analyze)


def print_analysis(metrics: dict[str, Any], out: TextIO = sys.stdout) -> None:
    """Human-readable report of ``analyze``: the shared metrics table, then fallbacks and rejections."""
    from aeroelastic_control.cli_core import print_metrics

    print(f"bag             {metrics['bag']}", file=out)
    print_metrics(metrics, out=out)
    print(f"fallbacks       {metrics['fallbacks']}", file=out)
    for e in metrics.get("fallback_events", []):
        at = "after the last state" if e["t"] is None or (isinstance(e["t"], float) and math.isnan(e["t"])) \
            else f"t = {e['t']:.2f} s"
        print(f"  {at}: {e['from']} -> {e['to']} ({e['reason'] or 'no reason given'})", file=out)
    print(f"rejected inputs {metrics['rejected_inputs']}", file=out)


def cmd_analyze(args: argparse.Namespace) -> int:
    from aeroelastic_control.analysis import analyze_bag, plot_run

    run = analyze_bag(args.bag)
    # Damage is a warning, not a failure: the metrics of what could be read are still printed.
    for problem in run.problems:
        print(f"aeroelastic analyze: warning: {problem}", file=sys.stderr)
    metrics = run.to_json()
    if args.plot:
        try:
            plot_run(run, args.plot)
        except OSError as exc:
            raise ConfigError(f"--plot {args.plot}: cannot write the plot: {exc.strerror or exc}") from None
    if args.json:
        print(dumps(metrics))
    else:
        print_analysis(metrics)
        if args.plot:
            print(f"plot            {args.plot}")
    return 0


