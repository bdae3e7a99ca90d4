"""``python -m aeroelastic_control.report.peers_cli fit|tune|collect|campaign``: the files of the report's "Data-driven
peers" (docs/peers.md): the comparison's model files and records (``fit``), the tuning of every controller with the
same budget (``tune``, then ``collect``: :mod:`aeroelastic_control.report.peer_tuning`), the campaign file
(``campaign``). Not imported by the report: a module run with ``-m`` must not be imported before it runs.
"""

from __future__ import annotations

import argparse
import sys

import yaml

from aeroelastic_control.report import peers
from aeroelastic_control.report.peer_tuning import collect, tune


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="the data-driven peers' models and tuning (docs/peers.md)")
    parser.add_argument("step", choices=("fit", "tune", "collect", "campaign"))
    parser.add_argument("--case", action="append", choices=peers.CASES, help="tune only this case (repeatable)")
    parser.add_argument("--controller", action="append", help="tune only this controller (repeatable)")
    parser.add_argument("--force", action="store_true", help="fit: write every model file again")
    args = parser.parse_args(argv)
    if args.step == "fit":
        for plant in peers.PLANTS:
            for u in peers.AIRSPEEDS:
                print(plant, u, peers.fit_condition((plant, u, args.force)), flush=True)
        return 0
    if args.step == "campaign":
        print(peers.write_campaign())
        return 0
    if args.step == "collect":
        print(yaml.safe_dump(collect(), sort_keys=False))
        return 0
    status = 0
    for case in args.case or peers.CASES:
        for name in args.controller or peers.controllers():
            status = max(status, tune(case, name))
    return status


if __name__ == "__main__":
    sys.exit(main())
