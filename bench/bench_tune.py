"""Benchmark of ``aeroelastic tune``: the same study with ``--jobs 1`` and ``--jobs 2``, in interleaved pairs.

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/bench_tune.py [--trials 200] [--pairs 3] [--space FILE]
[--scenario FILE] [--no-figures] [--repeat]`` (a script, not a timed test). Default study: the Volterra MPC of the
12.5 m/s regulator (``config/tuning/mpc_u12p5_regulator.yaml`` on ``config/scenarios/u12p5_regulator_thesis.yaml``),
200 trials (the acceptance's budget), seed 0. Each study is the whole command line (interpreter, imports, the
space's checks, the trials, the outputs with the figures unless ``--no-figures``, exit).

The machine is shared: another session's load changes a study's wall time by 2-3x within minutes. So the studies
run in pairs, ``--jobs 1`` then ``--jobs 2``, the next pair the other way round, each pair in the same minutes, and
the speed-up is the median of the pairs' ratios (at least 3 pairs). Before each pair the machine's phase is
measured: the time of a pure-Python loop of 20 M additions (0.9 s in this machine's quick phases, 2 s in its slow
ones; more when other sessions load it).

Each study's line: its wall time split into its phases (the command's ``--json`` ``phases_s``): *start-up* (the
wall time not in the three others: interpreter, imports, flags, exit), *checks* (the workers' start, the space's
checks, the study's opening), *trials* (asking, running and telling every trial) and *output* (trials.parquet,
best.yaml, result.yaml, summary.md, the figures); its CPU time (the command and its workers) and the cores that is,
and the command's own CPU time in each phase (``phases_cpu_s``; start-up: before the checks).
The serial fraction is that of the ``--jobs 1`` study outside its trials phase (start-up, checks, output): Amdahl's
law then bounds what two idle cores give, 1 / (s + (1 - s) / 2) (the checks and the figures run on the workers too
with ``--jobs 2``, so the bound is a little pessimistic); the speed-up of the trials phase alone is printed too.
The same fraction in CPU time (``--jobs 1`` is one process: its CPU is all the study's work) does not depend on the
machine's load: on a machine where other sessions take most of the CPU it is the figure to argue from.

With two trials in flight TPE sees one result fewer before each ask (the constant liar stands in for the trial
running beside it), so the two studies try other values: the same best within the objective's noise, not the same
trials (printed: both best values and their ratio). ``--repeat``: a second ``--jobs 1`` study, its trials.parquet
compared with the first's, every column but the wall-clock ones.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aeroelastic_control.studies.campaign_spec import is_wall_clock  # noqa: E402
from aeroelastic_control.studies.campaign_engine import read_parquet_rows, same_rows  # noqa: E402
from bench_campaign import load_average  # noqa: E402  (bench/ is the script's directory: on sys.path)

BIN = os.path.join(os.path.dirname(sys.executable), "aeroelastic")
PHASES = ("checks_s", "trials_s", "output_s")


def machine_phase() -> float:
    """Wall time of a pure-Python loop of 20 M additions, s."""
    start = time.perf_counter()
    total = 0
    for i in range(20_000_000):
        total += i
    return time.perf_counter() - start


def study(args: argparse.Namespace, out: str, jobs: int) -> dict:
    """One ``aeroelastic tune`` command: its wall, CPU, phases (``startup_s`` the rest) and summary."""
    cmd = [BIN, "tune", args.scenario, "--space", args.space, "--trials", str(args.trials), "--seed", "0",
           "--out", out, "--jobs", str(jobs), "--json"] + (["--no-figures"] if args.no_figures else [])
    load = load_average()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if done.returncode != 0:
        sys.exit(f"bench_tune: {' '.join(cmd)} failed ({done.returncode}): {done.stderr.strip()[-400:]}")
    info = json.loads(done.stdout)
    phases = {"startup_s": wall - sum(info["phases_s"][p] for p in PHASES), **{p: info["phases_s"][p] for p in PHASES}}
    in_flight = sum(r["wall_s_trial"] or 0.0 for r in read_parquet_rows(os.path.join(out, "trials.parquet")))
    own = info["phases_cpu_s"]
    print(f"  --jobs {jobs}: {wall:7.1f} s wall (" + ", ".join(f"{k[:-2]} {v:.1f}" for k, v in phases.items())
          + f"), {cpu:6.1f} s CPU ({cpu / wall:.2f} cores; the command's own: "
          + ", ".join(f"{k[:-2]} {v:.1f}" for k, v in own.items())
          + f"), {in_flight / phases['trials_s']:.2f} trials in flight, "
          f"best {info['best_value']:.6f} ({info['statuses']}); load {load} -> {load_average()}", flush=True)
    return {"wall": wall, "cpu": cpu, "phases": phases, "own": own, "info": info}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=200)
    p.add_argument("--pairs", type=int, default=3, help="pairs of studies, alternating which goes first (>= 3)")
    p.add_argument("--space", default="config/tuning/mpc_u12p5_regulator.yaml")
    p.add_argument("--scenario", default="config/scenarios/u12p5_regulator_thesis.yaml")
    p.add_argument("--no-figures", action="store_true", help="the studies without their figures")
    p.add_argument("--repeat", action="store_true", help="a second --jobs 1 study, compared row for row")
    args = p.parse_args()
    runs: dict[int, list[dict]] = {1: [], 2: []}
    ratios, trial_ratios = [], []
    with tempfile.TemporaryDirectory(prefix="bench_tune_") as tmp:
        for r in range(args.pairs):
            print(f"pair {r + 1}: machine phase {machine_phase():.2f} s (20 M additions; 0.9 s quick, 2 s slow)",
                  flush=True)
            for jobs in ((1, 2) if r % 2 == 0 else (2, 1)):
                runs[jobs].append(study(args, os.path.join(tmp, f"j{jobs}_{r}"), jobs))
            one, two = runs[1][-1], runs[2][-1]
            ratios.append(one["wall"] / two["wall"])
            trial_ratios.append(one["phases"]["trials_s"] / two["phases"]["trials_s"])
            print(f"  speed-up {ratios[-1]:.2f} (trials phase {trial_ratios[-1]:.2f})", flush=True)
        print(f"machine phase after: {machine_phase():.2f} s")
        serial = [sum(v for k, v in run["phases"].items() if k != "trials_s") / run["wall"] for run in runs[1]]
        s = statistics.median(serial)
        print(f"median speed-up --jobs 2 over --jobs 1, {args.pairs} pairs: {statistics.median(ratios):.2f} "
              f"(pairs {', '.join(f'{x:.2f}' for x in ratios)}); trials phase {statistics.median(trial_ratios):.2f}")
        for jobs in (1, 2):
            med = {k: statistics.median(run["phases"][k] for run in runs[jobs]) for k in runs[jobs][0]["phases"]}
            print(f"--jobs {jobs} median phases: " + ", ".join(f"{k[:-2]} {v:.1f} s" for k, v in med.items()))
        print(f"serial fraction of --jobs 1 (start-up + checks + output over its wall): {s:.3f} (median of "
              f"{', '.join(f'{x:.3f}' for x in serial)}); Amdahl on 2 idle cores: {1 / (s + (1 - s) / 2):.2f}")
        # The same in CPU time (the --jobs 1 command is one process: its CPU is the study's), which the machine's
        # load does not change: a fraction of the work, not of a wall time another session's load stretches.
        cpu_serial = statistics.median((r["own"]["startup_s"] + r["own"]["checks_s"] + r["own"]["output_s"])
                                       / sum(r["own"].values()) for r in runs[1])
        print(f"serial fraction of --jobs 1 in CPU time (its start-up, checks and output over its CPU): "
              f"{cpu_serial:.3f}; Amdahl on 2 idle cores: {1 / (cpu_serial + (1 - cpu_serial) / 2):.2f}")
        b1, b2 = runs[1][-1]["info"]["best_value"], runs[2][-1]["info"]["best_value"]
        print(f"best values {b1:.6f} (--jobs 1) / {b2:.6f} (--jobs 2), ratio {b2 / b1:.4f}")
        if args.repeat:
            study(args, os.path.join(tmp, "j1b"), 1)
            same = same_rows(read_parquet_rows(os.path.join(tmp, "j1_0", "trials.parquet")),
                             read_parquet_rows(os.path.join(tmp, "j1b", "trials.parquet")), is_wall_clock)
            print(f"two --jobs 1 studies, trials.parquet equal but for the wall-clock columns: {'yes' if same else 'NO'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
