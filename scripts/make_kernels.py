#!/usr/bin/env python3
"""Regenerate the shipped Volterra kernel sets in ``config/kernels/``.

    .venv/bin/python scripts/make_kernels.py [--out-dir config/kernels] [--only u6_order3 ...]

Each set is ``volterra_mpc.identification.identify(default_config(U, N))``
with training seed 0 and validation seed 10000 (tests validate the shipped
files on other seeds). Identification is deterministic: rerunning gives the
same files up to floating-point summation order.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from volterra_mpc.identification import identify  # noqa: E402
from volterra_mpc.identification_config import default_config  # noqa: E402

#: name -> (airspeed m/s, order)
SETS = {
    "u6_order1": (6.0, 1),
    "u6_order2": (6.0, 2),
    "u6_order3": (6.0, 3),
    "u12p5_order1": (12.5, 1),
    "u12p5_order2": (12.5, 2),
}


def main(argv: list[str] | None = None) -> int:
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out-dir", default=os.path.join(here, "config", "kernels"))
    parser.add_argument("--only", nargs="*", choices=sorted(SETS), default=None)
    args = parser.parse_args(argv)
    os.makedirs(args.out_dir, exist_ok=True)
    summary = {}
    for name in args.only or SETS:
        airspeed, order = SETS[name]
        t0 = time.perf_counter()
        result = identify(default_config(airspeed, order), progress=lambda m: print(m, file=sys.stderr))
        path = os.path.join(args.out_dir, name + ".npz")
        result.kernels.save(path, overwrite=True)
        summary[name] = {"seconds": round(time.perf_counter() - t0, 2), "sizes": result.report["chosen_sizes"],
                         "held_out_nmse": {k: v["nmse"] for k, v in result.report["held_out"].items()}}
        print(f"{path}: {json.dumps(summary[name])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
