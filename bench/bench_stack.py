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

Usage::

    .venv/bin/python bench/bench_stack.py [--lockstep-s 10] [--realtime-s 60]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "test"))

import conftest  # noqa: E402,F401  (a free ROS domain and localhost discovery, as the tests use)

from aeroelastic_control.analysis import analyze_bag  # noqa: E402
from aeroelastic_control.bag_reader import read_bag  # noqa: E402
from aeroelastic_control.core import contract  # noqa: E402
from aeroelastic_control.ros_runner import run_ros  # noqa: E402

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


def one_run(controller: str, timing: str, seconds: float, out: Path) -> dict[str, float]:
    overrides = [f"active={controller}", "switches=[]", f"duration={seconds}", f"timing={timing}"]
    if timing == "realtime":
        overrides.append("controllers.volterra_mpc.time_limit=0.008")
    ros = run_ros(str(DEMO), overrides, out=str(out), log=lambda s: None)
    run = analyze_bag(out)
    counters = sim_counters(out)
    return {"rt_factor": seconds / run.wall_s if run.wall_s > 0 else float("nan"),
            "deadline_misses": int(counters.get("deadline_misses", -1)),
            "misses": int(counters.get("misses", -1)), "steps": run.steps,
            "pitch_rmse_deg": run.pitch_rmse_deg, "startup_and_total_wall_s": ros.wall_s}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lockstep-s", type=float, default=10.0, help="simulated seconds per lockstep run")
    parser.add_argument("--realtime-s", type=float, default=60.0, help="simulated seconds per realtime run")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        print(f"ROS 2 stack, demo scenario, one controller active for the whole run (bags in {tmp})")
        for controller in CONTROLLERS:
            r = one_run(controller, "lockstep", args.lockstep_s, Path(tmp) / f"lock_{controller}")
            print(f"lockstep  {controller:13s} {args.lockstep_s:5.0f} s simulated: real-time factor "
                  f"{r['rt_factor']:6.2f} ({r['steps']} steps, {r['misses']} lockstep timeouts)", flush=True)
        for controller in CONTROLLERS:
            r = one_run(controller, "realtime", args.realtime_s, Path(tmp) / f"rt_{controller}")
            print(f"realtime  {controller:13s} {args.realtime_s:5.0f} s: {r['deadline_misses']} deadline misses "
                  f"of {r['steps']} steps, pitch RMSE {r['pitch_rmse_deg']:.4f} deg", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
