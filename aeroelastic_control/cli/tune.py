"""``aeroelastic tune SCENARIO --space SPACE.yaml --trials N --out DIR``: Optuna over scenario keys (docs/tuning.md).

Validates the space over the scenario(s) (a key that does not exist, low >= high, an empty space, an unknown
objective or constraint metric: one line naming the key, exit 2, before any trial runs), then asks Optuna
for trials (TPE by default, seeded; ``--sampler cmaes|random``), runs them on the campaign engine (in this
process with ``--jobs 1``, a local pool of ``--jobs`` forked workers, or the cluster at ``--scheduler``) and
writes DIR/journal.log (the study, as it goes), DIR/trials.parquet, DIR/best.yaml, DIR/summary.md and the
figures (:mod:`aeroelastic_control.studies.tune_output`; ``--no-figures``: none). ``--resume`` continues a study;
Ctrl-C loses no trial told and exits 130; ``--json`` prints the summary as JSON, with ``phases_s``: the wall time of
the checks (the space's, the workers' start, the study's opening), of the trials and of the output, and
``phases_cpu_s``: this process's CPU time in each (and before them, ``startup_s``: the interpreter and imports).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from typing import Any

from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.validation import positive_int_text

SAMPLER_NAMES = ("tpe", "cmaes", "random")


def register(subparsers: Any) -> None:
    """Add ``tune`` to the ``aeroelastic`` parser."""
    p = subparsers.add_parser(
        "tune", help="tune a controller's weights (any scenario keys) with Optuna, trials on the campaign engine",
        description="Bayesian optimisation (Optuna: TPE, CMA-ES or random) of the scenario keys a space file names, "
                    "for any run metric, the ratio to the physical limit or a weighted sum; writes DIR/best.yaml, "
                    "DIR/trials.parquet, DIR/summary.md and figures.")
    p.add_argument("scenario", metavar="SCENARIO", help="scenario YAML file (the base of every trial)")
    p.add_argument("--space", required=True, metavar="SPACE.yaml", help="the keys, ranges, objective (docs/tuning.md)")
    p.add_argument("--trials", required=True, metavar="N", help="trials to finish (a resumed study counts its own)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created if missing)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--jobs", default="1", metavar="N",
                       help="local worker processes (forked); N runs in flight at a time (default 1: in this process)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS", help="a running Dask scheduler")
    p.add_argument("--batch", default=None, metavar="N",
                   help="the most trials asked and not yet told (default: no cap; trials stream, one run per worker "
                        "in flight, the next trial asked as soon as a worker is free)")
    p.add_argument("--resume", action="store_true", help="continue the study in DIR")
    p.add_argument("--seed", default="0", metavar="S", help="the sampler's seed (default 0)")
    p.add_argument("--sampler", default="tpe", choices=SAMPLER_NAMES, help="Optuna sampler (default tpe)")
    p.add_argument("--no-figures", action="store_true",
                   help="skip the figures (history, importance, slices); the other outputs are written")
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    p.set_defaults(func=cmd_tune)


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise ConfigError(f"--seed: expected an integer >= 0, got {text!r}")
    return value


def cmd_tune(args: argparse.Namespace) -> int:
    """Run the study; 130 when Ctrl-C cut it short (what was told is kept and written)."""
    if importlib.util.find_spec("optuna") is None:
        raise ConfigError("tune: needs Optuna, which is not installed: pip install '.[tune]'")
    # Imported here: `aeroelastic` imports every subcommand module at start; a study pulls in the whole stack.
    from aeroelastic_control.studies.campaign_stream import check_jobs, start
    from aeroelastic_control.core.run_status import dumps
    from aeroelastic_control.studies.tune import case_limits, open_study, run_study
    from aeroelastic_control.studies.tune_output import summary_json, write_outputs
    from aeroelastic_control.studies.tune_space import load_space

    jobs = positive_int_text(args.jobs, "--jobs")
    trials = positive_int_text(args.trials, "--trials")
    seed = _seed(args.seed)
    batch = None if args.batch is None else positive_int_text(args.batch, "--batch")
    if args.scheduler is not None and not str(args.scheduler).strip():
        raise ConfigError("--scheduler: empty address (expected e.g. tcp://127.0.0.1:8786)")
    check_jobs(jobs, args.scheduler)  # a bad flag before the space's checks
    phases, cpu = {"checks_s": time.perf_counter()}, {"startup_s": 0.0, "checks_s": time.process_time()}
    # The workers start once the space's scenarios are built (forked with their controllers' modules imported,
    # before any thread runs); the checks of the space's values run on them.
    space = load_space(args.space, args.scenario, jobs=1 if args.scheduler else jobs,
                       workers=lambda: start(jobs, args.scheduler))
    started = time.perf_counter()
    study = open_study(args.out, space, args.sampler, seed, args.resume,
                       limits=lambda cases: case_limits(cases, jobs, args.scheduler))

    def progress(s: Any, total: int) -> None:
        info = summary_json(s, args.out, ())
        best = "—" if info["best_value"] is None else f"{info['best_value']:.5g}"
        counts = ", ".join(f"{k} {v}" for k, v in sorted(info["statuses"].items()))
        print(f"tune: {info['n_trials']}/{total} trials ({counts}), best {best}, "
              f"{time.perf_counter() - started:.0f} s", file=sys.stderr, flush=True)

    phases["trials_s"], cpu["trials_s"] = time.perf_counter(), time.process_time()
    outcome = run_study(study, trials, jobs=jobs, scheduler=args.scheduler, batch=batch,
                        progress=progress)
    phases["output_s"], cpu["output_s"] = time.perf_counter(), time.process_time()
    command = "aeroelastic " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["tune"] else ""
    files = write_outputs(study, args.out, command, outcome.wall_s, figures=not args.no_figures,
                          jobs=1 if args.scheduler else jobs)
    info = summary_json(study, args.out, files, outcome.interrupted)
    ends = [*list(phases.values())[1:], time.perf_counter()]
    info["phases_s"] = {name: round(end - begin, 3) for (name, begin), end in zip(phases.items(), ends)}
    ends = [*list(cpu.values())[1:], time.process_time()]  # this process's CPU (not its workers'), from its start
    info["phases_cpu_s"] = {name: round(end - begin, 3) for (name, begin), end in zip(cpu.items(), ends)}
    if args.json:
        print(dumps(info))
    print(f"tune: {info['n_trials']} trials ({outcome.ran} now) in {outcome.wall_s:.1f} s, best "
          f"{info['best_value']}; wrote {', '.join(files)}", file=sys.stderr)
    if outcome.interrupted:
        print("aeroelastic tune: interrupted; the trials told are kept (continue with --resume)", file=sys.stderr)
        return 130
    return 0
