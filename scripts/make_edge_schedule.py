#!/usr/bin/env python3
"""Regenerate the edge kernel schedule ``config/kernels/schedule_edge/``: ``make_kernel_schedule.py --schedule edge``
(the name its index.yaml gives; the schedule's design and why: ``SCHEDULES["edge"]`` there).

    .venv/bin/python scripts/make_edge_schedule.py [--out-dir config/kernels/schedule_edge] [--jobs 2]
                                                   [--only 30 40 ...]
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from make_kernel_schedule import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main(["--schedule", "edge", *sys.argv[1:]]))
