"""Run the shipped tuning studies of the report's four cases into ``config/tuning/results/<study>/``.

``aeroelastic report``'s "our best MPC" and "best LQR (tuned)" columns are the best trials of these studies
(:mod:`aeroelastic_control.studies.tune_record`): for each case (6 and 12.5 m/s, regulator and tracking) the MPC
and the LQR space of ``config/tuning/``, on the case's thesis scenario, TPE seeded 0, the same budget each::

    OPENBLAS_NUM_THREADS=1 .venv/bin/python scripts/make_tuning_results.py [--trials 200] [STUDY ...]

Each study is ``aeroelastic tune SCENARIO --space config/tuning/STUDY.yaml --trials N --seed 0 --out
config/tuning/results/STUDY`` (``--jobs 1``: the same trials on any machine), continued with ``--resume`` when the
directory holds its journal. ``--journal DIR``: start from ``DIR/STUDY/journal.log`` (a study run elsewhere with
the same command: its journal is copied in and resumed, no trial run again). No figures (``--no-figures``); only
``best.yaml``, ``result.yaml`` and ``trials.parquet`` are kept in git (``.gitignore``). Then regenerate the report (``aeroelastic report --jobs 2``).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CASES = ("u6_regulator", "u6_tracking", "u12p5_regulator", "u12p5_tracking")
STUDIES = tuple(f"{kind}_{case}" for case in CASES for kind in ("mpc", "lqr"))
BIN = os.path.join(os.path.dirname(sys.executable), "aeroelastic")


def run(study: str, trials: int, journal_dir: str | None) -> int:
    out = os.path.join("config", "tuning", "results", study)
    os.makedirs(os.path.join(ROOT, out), exist_ok=True)
    if journal_dir is not None:
        shutil.copyfile(os.path.join(journal_dir, study, "journal.log"), os.path.join(ROOT, out, "journal.log"))
    resume = ["--resume"] if os.path.isfile(os.path.join(ROOT, out, "journal.log")) else []
    scenario = os.path.join("config", "scenarios", f"{study.split('_', 1)[1]}_thesis.yaml")
    cmd = [BIN, "tune", scenario, "--space", os.path.join("config", "tuning", f"{study}.yaml"), "--trials",
           str(trials), "--seed", "0", "--out", out, "--no-figures", *resume]
    print(" ".join(cmd), file=sys.stderr, flush=True)
    return subprocess.run(cmd, cwd=ROOT, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"}).returncode


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("studies", nargs="*", metavar="STUDY", help=f"default: all eight ({', '.join(STUDIES)})")
    p.add_argument("--trials", type=int, default=200)
    p.add_argument("--journal", default=None, metavar="DIR", help="resume from DIR/STUDY/journal.log")
    args = p.parse_args()
    unknown = sorted(set(args.studies) - set(STUDIES))
    if unknown:
        p.error(f"unknown study {', '.join(unknown)} (known: {', '.join(STUDIES)})")
    for study in args.studies or STUDIES:
        if run(study, args.trials, args.journal) != 0:
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
