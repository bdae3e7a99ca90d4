"""Benchmark of the ROS 2 stack: real-time factor in lockstep, deadline misses in realtime, per controller.

A script, not a timed test: it prints figures for the README and asserts nothing.

For each controller of the demo scenario (``config/scenarios/demo_switch.yaml``:
12.5 m/s, 1 deg reference, Volterra MPC re-solved every step, or the LQR), kept
active for the whole run (no switch), the whole stack runs as ROS processes
(sim_node, both controllers in hot standby, flap_mux, recorder_node):

* lockstep, ``--lockstep-s`` of simulated time: real-time factor = simulated
  time / wall time between the first and the last state sample in the bag
  (start-up excluded);
* realtime, ``--realtime-s`` of simulated time (60 s by default): the
  simulator's deadline misses (ticks at which the answer to the current state
  had not arrived), from its last /diagnostics status in the bag. The MPC
  runs with its real-time solve budget (0.8 dt) here.

Each run also prints the loop's latency (docs/realtime.md): from the bag, state k
received -> the mux's command k received (p50 / p99 / max and a histogram) and
hop by hop (state -> each controller's candidate, candidate -> mux, command ->
applied); from the simulator's diagnostics, its own state published -> answer
received. ``--compose`` runs the stack in one process (``stack_container``),
``--both`` runs it both ways, run by run, ``--before DIR`` also runs another
checkout of the repository (an earlier commit, from ``git archive``) before
each run of this one, so that the stacks compared share the machine's load
(this machine is shared: compare the figures of one invocation, as ratios),
composed when this one is (``--compose`` without ``--both``; the checkout
must have ``--compose`` then), else in separate processes;
``--priority N`` adds each stack with the loop's processes under SCHED_FIFO at
priority N (where permitted); ``--standby-nice N`` adds this tree's separate
stack with the controller in hot standby at N more niceness; ``--busy`` starts a
CPU-bound Python loop beside the stack for the whole benchmark. ``--rounds R``
repeats every comparison R times, interleaved (each round runs every stack once,
the first stack first), prints the machine's phase before each round (a
pure-Python loop of 20 M additions: about 0.9 s in this 2-core machine's quick
phases, 2 s in its slow ones) and ends with a summary: per mode and controller,
each stack's median and the median of its ratios to the first stack's run of the
same round (lockstep), or its deadline misses (realtime).

A tree from before the layout by role (the wave-1 tree: ``git archive b28cf54 |
tar -x -C /tmp/wave1``; nothing to install, this venv runs it from PYTHONPATH) runs
through its own ``aeroelastic_control.ros_runner`` and its own demo file.

Usage::

    .venv/bin/python bench/bench_stack.py [--lockstep-s 10] [--realtime-s 60] [--compose | --both]
        [--before DIR] [--priority N] [--standby-nice N] [--busy] [--rounds R]
        [--controllers volterra_mpc lqr] [--modes lockstep realtime]

The figures of issue 32 (docs/realtime.md, "Separate processes: the node processes' economies")::

    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/bench_stack.py --before /tmp/wave1 --modes lockstep --rounds 3
    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/bench_stack.py --before /tmp/wave1 --modes realtime \\
        --controllers volterra_mpc --standby-nice 10
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "test"))

import conftest  # noqa: E402,F401  (a free ROS domain and localhost discovery, as the tests use)

from aeroelastic_control.analysis.bag_analysis import analyze_bag  # noqa: E402
from aeroelastic_control.bag.reader import read_bag  # noqa: E402
from aeroelastic_control.core import contract  # noqa: E402
from aeroelastic_control.core.latency import display_counts, display_text  # noqa: E402

DEMO = REPO / "config" / "scenarios" / "demo_switch.yaml"
CONTROLLERS = ("volterra_mpc", "lqr")


def sim_counters(bag: Path) -> dict[str, str]:
    """Key-values of the simulator's last diagnostics status in the bag."""
    last: dict[str, str] = {}
    for m in read_bag(bag, topics=[contract.DIAGNOSTICS_TOPIC]).messages:
        for status in m.message.status:
            if status.name == contract.sim_status_name():
                last = contract.diagnostic_values(status)
    return last


def one_run(controller: str, timing: str, seconds: float, out: Path, compose: bool = False,
            tree: Path = REPO, priority: int | None = None, nice: int | None = None) -> dict:
    """One run of the demo with ``controller`` active, the stack from ``tree`` (this repository or another
    checkout of it, put first on PYTHONPATH of a child process); its bag analysed by this checkout's code."""
    overrides = [f"active={controller}", "switches=[]", f"duration={seconds}", f"timing={timing}"]
    if timing == "realtime":
        overrides.append("controllers.volterra_mpc.time_limit=0.008")
    # A run that cannot go on (RunFailed: a node died, start-up failed) has stopped its nodes; it is one line.
    # The tree's own runner: aeroelastic_control.rosrun.runner, or, in a tree from before the layout by role
    # (the wave-1 tree, b28cf54), aeroelastic_control.ros_runner (without RunFailed).
    module = "rosrun.runner" if (tree / "aeroelastic_control" / "rosrun" / "runner.py").exists() else "ros_runner"
    failed = "from aeroelastic_control.rosrun.runner import RunFailed" if module == "rosrun.runner" else \
        "RunFailed = RuntimeError"
    code = (f"import sys\nfrom aeroelastic_control.{module} import run_ros\n{failed}\ntry:\n"
            f"    run_ros({str(tree / DEMO.relative_to(REPO))!r}, {overrides!r}, out={str(out)!r}, log=lambda s: None"
            f"{', compose=True' if compose else ''}{f', rt_priority={priority}' if priority else ''}"
            f"{f', standby_nice={nice}' if nice else ''})\n"
            "except RunFailed as exc:\n    sys.exit(str(exc).splitlines()[0])\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tree)] + os.environ.get("PYTHONPATH", "").split(os.pathsep)))
    proc = subprocess.run([sys.executable, "-c", code], cwd=tree, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        lines = proc.stderr.strip().splitlines() or [f"exit code {proc.returncode}"]
        raise SystemExit(f"bench_stack: error: run failed ({tree}, {controller}, {timing}): {lines[-1]}")
    run = analyze_bag(out)
    counters = sim_counters(out)
    return {"rt_factor": seconds / run.wall_s if run.wall_s > 0 else float("nan"),
            "deadline_misses": int(counters.get("deadline_misses", -1)),
            "misses": int(counters.get("misses", -1)), "steps": run.steps,
            "pitch_rmse_deg": run.pitch_rmse_deg, "run": run, "sim": counters}


def print_latency(r: dict) -> None:
    """The bag's latency (p50/p99/max, histogram), its hops, and the simulator's own figures."""
    out = r["run"].to_json()
    lat = r["run"].latency.stats().to_json()  # the recorder's (latency_ms is the simulator's where the bag has it)
    print(f"    state -> command (bag): p50 {lat['p50']:.3f} p99 {lat['p99']:.3f} max {lat['max']:.3f} ms; "
          f"histogram {display_text(display_counts(r['run'].latency.state_to_command))}")
    hops = ", ".join(f"{name} {h['p50']:.3f}/{h['p99']:.3f}/{h['max']:.3f}" for name, h in out["hops_ms"].items())
    print(f"    hops p50/p99/max ms: {hops}")
    sim = r["sim"]
    if "latency_p99_ms" in sim:
        p50, p99, top = (float(sim[k]) for k in ("latency_p50_ms", "latency_p99_ms", "latency_max_ms"))
        print(f"    simulator (state published -> answer received): p50 {p50:.2f} p99 {p99:.2f} max {top:.3f} ms; "
              f"histogram {sim['latency_histogram_ms']}")


def load() -> str:
    with open("/proc/loadavg", encoding="ascii") as fh:
        return fh.read().strip()


def phase() -> float:
    """The machine's phase: wall time of a pure-Python loop of 20 M additions, s (about 0.9 s in this 2-core
    machine's quick phases, 2 s in its slow ones; far more when other jobs share it)."""
    t0, total = time.perf_counter(), 0
    for i in range(20_000_000):
        total += i
    return time.perf_counter() - t0


Stack = tuple[str, bool, Path, "int | None", "int | None"]
"""(label, composed, tree, SCHED_FIFO priority, standby niceness) of one stack compared."""


def variants(args: argparse.Namespace) -> list[Stack]:
    """The stacks compared: interleaved run by run, so that they share the machine's load."""
    out: list[Stack] = [("composed" if args.compose else "separate", args.compose, REPO, None, None)]
    if args.both:
        out = [("separate", False, REPO, None, None), ("composed", True, REPO, None, None)]
    if args.standby_nice is not None:
        out.insert(1, ("separate+nice", False, REPO, None, args.standby_nice))
    if args.priority is not None:
        rt = [(f"{label}+rt", compose, tree, args.priority, n) for label, compose, tree, _, n in out]
        out = rt if args.rt_only else out + rt
    if args.before is not None:
        out.insert(0, ("before", args.compose and not args.both, args.before.resolve(), None, None))
    return out


def summary(results: dict[tuple[str, str, str], list[dict]], stacks: list[Stack]) -> None:
    """Per mode and controller: each stack's median, and the median of the pairs' ratios to the first stack."""
    print("\nsummary (medians over the interleaved rounds; a ratio is a run / the first stack's run of the same round):")
    for (timing, controller, label), runs in results.items():
        base = results[(timing, controller, stacks[0][0])]
        if timing == "lockstep":
            factors = [r["rt_factor"] for r in runs]
            ratios = [r["rt_factor"] / b["rt_factor"] for r, b in zip(runs, base)]
            listed = ", ".join(f"{x:.2f}" for x in factors)
            print(f"  lockstep {controller:13s} {label:12s} real-time factor median {statistics.median(factors):5.2f} "
                  f"({listed}); x{statistics.median(ratios):.2f} of {stacks[0][0]} "
                  f"({', '.join(f'{x:.2f}' for x in ratios)})")
        else:
            shares = ", ".join(f"{r['deadline_misses']} of {r['steps']} ({100 * r['deadline_misses'] / max(r['steps'], 1):.1f} %)"
                               for r in runs)
            print(f"  realtime {controller:13s} {label:12s} deadline misses {shares}")


def report(label: str, controller: str, timing: str, seconds: float, r: dict, first: dict | None) -> None:
    ratio = ""
    if first is not None and timing == "lockstep":
        ratio = f", x{r['rt_factor'] / first['rt_factor']:.2f} of the first"
    if timing == "lockstep":
        print(f"lockstep  {controller:13s} {label:9s} {seconds:5.0f} s simulated: real-time factor "
              f"{r['rt_factor']:6.2f} ({r['steps']} steps, {r['misses']} lockstep timeouts{ratio})")
    else:
        print(f"realtime  {controller:13s} {label:9s} {seconds:5.0f} s: {r['deadline_misses']} deadline misses "
              f"of {r['steps']} steps, pitch RMSE {r['pitch_rmse_deg']:.4f} deg")
    print_latency(r)
    print(f"    load {load()}", flush=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lockstep-s", type=float, default=10.0, help="simulated seconds per lockstep run")
    parser.add_argument("--realtime-s", type=float, default=60.0, help="simulated seconds per realtime run")
    parser.add_argument("--compose", action="store_true", help="all nodes in one process (stack_container)")
    parser.add_argument("--both", action="store_true", help="separate processes and composed, run by run")
    parser.add_argument("--before", type=Path, metavar="DIR",
                        help="also another checkout of the repository (e.g. git archive of an earlier commit), "
                             "run by run before this one: a comparison under the same load (composed with --compose "
                             "alone)")
    parser.add_argument("--priority", type=int, metavar="N",
                        help="also each stack with the loop's processes at SCHED_FIFO priority N (run_ros rt_priority)")
    parser.add_argument("--rt-only", action="store_true", help="with --priority: only the stacks at that priority")
    parser.add_argument("--busy", action="store_true", help="a CPU-bound process running beside the stack")
    parser.add_argument("--standby-nice", type=int, metavar="N",
                        help="also this tree's separate stack with the controller in standby at N more niceness "
                             "(run_ros standby_nice)")
    parser.add_argument("--rounds", type=int, default=1,
                        help="interleaved rounds of every stack (a median and its pairs' ratios at the end)")
    parser.add_argument("--controllers", nargs="+", default=list(CONTROLLERS), choices=CONTROLLERS)
    parser.add_argument("--modes", nargs="+", default=["lockstep", "realtime"], choices=["lockstep", "realtime"])
    args = parser.parse_args()
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if args.busy else None
    stacks = variants(args)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            print(f"ROS 2 stack, demo scenario, one controller active for the whole run; stacks: "
                  f"{', '.join(f'{label} ({tree})' for label, _, tree, _, _ in stacks)}"
                  f"{'; one CPU-bound process beside it' if busy else ''} (bags in {tmp}); load {load()}")
            results: dict[tuple[str, str, str], list[dict]] = {}
            for timing in args.modes:
                seconds = args.lockstep_s if timing == "lockstep" else args.realtime_s
                for controller in args.controllers:
                    for round_ in range(args.rounds):
                        print(f"phase: 20 M additions in {phase():.2f} s (quick about 0.9, slow about 2)", flush=True)
                        first = None
                        for label, compose, tree, priority, nice in stacks:
                            out = Path(tmp) / f"{timing}_{controller}_{label}_{round_}"
                            r = one_run(controller, timing, seconds, out, compose, tree, priority, nice)
                            report(label, controller, timing, seconds, r, first)
                            results.setdefault((timing, controller, label), []).append(r)
                            first = first or r
            print(f"phase: 20 M additions in {phase():.2f} s")
            summary(results, stacks)
    finally:
        if busy is not None:
            busy.kill()
            busy.wait()
    return 0


if __name__ == "__main__":
    sys.exit(main())
