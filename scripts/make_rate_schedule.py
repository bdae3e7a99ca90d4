#!/usr/bin/env python3
"""Regenerate the rate-limit kernel schedule ``config/kernels/schedule_rate/``: ``make_kernel_schedule.py
--schedule rate`` (the name its index.yaml gives; the schedule's design and why: ``SCHEDULES["rate"]`` there).

    .venv/bin/python scripts/make_rate_schedule.py [--out-dir config/kernels/schedule_rate] [--jobs 2]
                                                   [--only 27 28 ...]
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from make_kernel_schedule import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main(["--schedule", "rate", *sys.argv[1:]]))
