"""Where a separate-process lockstep step's time goes: the CPU time of every process of a run, per step.

A script, not a timed test. Runs the demo scenario (``config/scenarios/demo_switch.yaml``, no switch, one
controller active for the whole run) as ``aeroelastic run --ros`` does, one process per node, from this tree or
another checkout (``--tree DIR``, e.g. the wave-1 tree ``git archive b28cf54 | tar -x -C /tmp/wave1``: its own
runner and demo file), and reads the CPU time (user + system, ``/proc/PID/stat``) of the runner and of every
node process from the runner's progress callback at step 100 and 50 steps before the end, so start-up and
shutdown are left out. Prints each process's CPU per step, their sum, and the wall time per step; with the
machine's phase (a pure-Python loop of 20 M additions, about 0.9 s in a quick phase) before and after. Compare
trees run by run, in the same minutes (docs/realtime.md, "Separate processes: the node processes' economies").

Usage::

    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/bench_stack_cpu.py [--tree DIR] [--controller volterra_mpc|lqr]
        [--seconds 20]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

CHILD = r'''
import os, sys, time
sys.path.insert(0, os.path.join({tree!r}, "test"))
import conftest  # a free ROS domain and localhost discovery, as the tests use
from aeroelastic_control.{module} import run_ros

def cpu_s(pid):
    with open(f"/proc/{{pid}}/stat", encoding="ascii") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

def children(pid):
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{{entry}}/stat", encoding="ascii") as fh:
                    if int(fh.read().rsplit(")", 1)[1].split()[1]) == pid:
                        out.append(int(entry))
            except OSError:
                pass
    return out

def name_of(pid):
    with open(f"/proc/{{pid}}/cmdline", "rb") as fh:
        args = fh.read().decode(errors="replace").split("\0")
    return next((a.split(":=", 1)[1] for a in args if a.startswith("__node:=")), "container")

def snapshot():
    out = {{"runner": cpu_s(os.getpid())}}
    for pid in children(os.getpid()):
        try:
            out[name_of(pid)] = cpu_s(pid)
        except OSError:
            pass
    return out

last = int(round({seconds} / 0.01)) - 50
marks = {{}}
def progress(k, n):
    if k >= 100 and "a" not in marks:
        marks["a"] = (k, time.monotonic(), snapshot())
    if k >= last and "b" not in marks:
        marks["b"] = (k, time.monotonic(), snapshot())

run_ros({demo!r}, {overrides!r}, out={bag!r}, log=lambda s: None, progress=progress)
(ka, ta, a), (kb, tb, b) = marks["a"], marks["b"]
steps = kb - ka
print(f"steps {{ka}}..{{kb}}: wall {{(tb - ta) / steps * 1e3:.2f}} ms per step (real-time factor {{steps * 0.01 / (tb - ta):.2f}})")
for name in sorted(b, key=lambda n: -(b[n] - a.get(n, 0.0))):
    print(f"  {{name:26s}} {{(b[name] - a.get(name, 0.0)) / steps * 1e3:7.3f}} ms CPU per step")
print(f"  {{'all':26s}} {{sum(b[n] - a.get(n, 0.0) for n in b) / steps * 1e3:7.3f}} ms CPU per step")
'''


def phase() -> float:
    t0, total = time.perf_counter(), 0
    for i in range(20_000_000):
        total += i
    return time.perf_counter() - t0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tree", type=Path, default=REPO, help="the checkout to run (default: this one)")
    parser.add_argument("--controller", default="volterra_mpc", choices=("volterra_mpc", "lqr"))
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated seconds (lockstep)")
    args = parser.parse_args()
    tree = args.tree.resolve()
    module = "rosrun.runner" if (tree / "aeroelastic_control" / "rosrun" / "runner.py").exists() else "ros_runner"
    overrides = [f"active={args.controller}", "switches=[]", f"duration={args.seconds}", "timing=lockstep"]
    print(f"phase: 20 M additions in {phase():.2f} s (quick about 0.9, slow about 2); tree {tree}, "
          f"{args.controller} active, lockstep {args.seconds:g} s", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        code = CHILD.format(tree=str(tree), module=module, seconds=args.seconds, overrides=overrides,
                            demo=str(tree / "config" / "scenarios" / "demo_switch.yaml"), bag=str(Path(tmp) / "bag"))
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tree), os.environ.get("PYTHONPATH", "")]))
        code_rc = subprocess.run([sys.executable, "-c", code], cwd=tree, env=env).returncode
    print(f"phase: 20 M additions in {phase():.2f} s")
    return code_rc


if __name__ == "__main__":
    sys.exit(main())
