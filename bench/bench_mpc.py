"""Solve-time benchmark of the Volterra MPC: median and p99 per order.

T_H = 4 s, dT_D = 0.25 s (17 nodes), re-solve every step (T_C = dt, first
node free), 6 m/s regulator on the nonlinear plant, 10 s (1000 solves per
run). Kernels: the shipped identified sets (orders 2-3 padded to 4 s) and
the exact expansion of the plant, each where available. Targets on the
2-core machine: order 1 median <= 0.2 ms; order 3 median <= 1 ms, p99 <= 5 ms.

Second table: the same with a servo (lag 30 ms, delay 2 steps) and the MPC predicting through it
(``actuator_model``, docs/actuator.md): the prediction model is built on an interpolation with 3 more
columns (the pending commands and the lag's flap), and order 1 takes the Gauss-Newton path (its known
input changes every solve) instead of the fixed-Hessian QP.

Third table (issue 31, the edge of the envelope): the envelope's MPC at every airspeed of the issue's table
(:data:`EDGE_CASES`: regulator, nonlinear plant, 5 deg, 10 s, |flap| <= 15 deg, with or without a 100 deg/s rate
limit) on the schedules of :data:`EDGE_SCHEDULES`: the edge schedule ``config/kernels/schedule_edge`` (order 2,
T_H 0.3 s, nodes every 0.01 s: 31 nodes, T_C = dt), the shipped one (order 1, T_H 0.48 s, nodes 0.03 s) and, under
the rate limit only, the rate schedule ``config/kernels/schedule_rate`` (order 2, T_H 0.48 s, nodes 0.08 s):
wall-clock median and p99 solve time in the run, the same solves replayed in thread CPU time, the pitch RMSE and
its ratio to the physical limit of the issue's table. Targets: median <= 1 ms and p99 <= 5 ms at every case. The
table's first line is the machine's phase (:func:`machine_phase_s`: a pure-Python loop of 20 M additions, 0.9 s in
the 2-core machine's quick phases, 2 s in its slow ones), measured before and after, since a shared machine's load
moves wall-clock p99 most. ``--edge`` prints only this table.


Fourth table (issue 28): the Volterra MPC on the kernel schedule identified from the unsteady plant
(``config/kernels/schedule_wagner``; H 0.48 s, nodes 0.03 s) flying the mismatch study's regulator on the
unsteady plant (``plant.aerodynamics: wagner``) at each of its airspeeds, and the same on the quasi-steady
schedule. Target: median <= 1 ms.

Run:  .venv/bin/python bench/bench_mpc.py [--json] [--edge | --unsteady-only]

Prints figures; it is not a timed test.
"""

from __future__ import annotations

import json
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from aeroelastic_control.simulation.in_process import run_in_process  # noqa: E402
from aeroelastic_control.simulation.scenario import Scenario  # noqa: E402


def scenario(order: int, kernels: str, servo: bool = False) -> Scenario:
    opts = {"type": "volterra_mpc", "kernels": kernels, "order": order, "horizon": 4.0, "control_horizon": 0.01,
            "node_spacing": 0.25, "first_node": "free", "w_pitch": 100, "w_flap": 0}
    if order > 1 and kernels != "exact":
        opts["pad_to"] = 4.0
    plant = {"airspeed": 6.0, "nonlinear": True}
    if servo:
        plant.update(flap_lag_s=0.03, flap_delay_steps=2)
    doc = {"plant": plant, "initial_state": {"pitch_deg": 5.0}, "duration": 10.0,
           "controllers": {"mpc": opts}, "active": "mpc"}
    return Scenario.from_dict(doc, base_dir=ROOT)


def measure(servo: bool) -> list[dict]:
    """One row per order and kernel source: solve-time statistics of a 10 s run."""
    rows = []
    for order in (1, 2, 3):
        for source in ("files", "exact"):
            kernels = "exact" if source == "exact" else os.path.join(ROOT, "config", "kernels", f"u6_order{order}.npz")
            if source == "files" and not os.path.isfile(kernels):
                continue
            result = run_in_process(scenario(order, kernels, servo))
            t = result.solve_times["mpc"][1:] * 1e3  # the first solve includes the OSQP set-up
            rows.append({"order": order, "kernels": source, "servo": servo, "median_ms": float(np.median(t)),
                         "p99_ms": float(np.percentile(t, 99)), "max_ms": float(np.max(t)),
                         "not_ok_steps": sum(result.not_ok_steps().values()),
                         "pitch_rmse_deg": result.pitch_rmse_deg})
    return rows


#: The cases of issue 31: (airspeed m/s, rate limit deg/s or None) -> physical limit, pitch RMSE deg (the issue's
#: table: whole-run optimal control on the exact plant).
EDGE_CASES: dict[tuple[float, float | None], float | None] = {
    (34.0, None): None, (35.0, None): 0.774, (36.0, None): None, (38.0, None): None, (40.0, None): 0.959,
    (25.0, 100.0): 0.736, (27.0, 100.0): 0.7955, (28.0, 100.0): 0.839, (29.0, 100.0): 0.924, (30.0, 100.0): 1.421}
EDGE_SCHEDULE = os.path.join("config", "kernels", "schedule_edge")
#: The schedules of the third table, by the name it prints.
EDGE_SCHEDULES = {"edge": EDGE_SCHEDULE, "shipped": os.path.join("config", "kernels", "schedule"),
                  "rate": os.path.join("config", "kernels", "schedule_rate")}
#: Schedules run only under a rate limit (made for those cases: 24-30 m/s).
RATE_ONLY = ("rate",)


def machine_phase_s(additions: int = 20_000_000) -> float:
    """Wall time of a pure-Python loop of ``additions`` integer additions, s: the phase of a shared machine (0.9 s
    quick, 2 s slow on this project's 2-core machine)."""
    t0 = time.perf_counter()
    total = 0
    for _ in range(additions):
        total += 1
    return time.perf_counter() - t0


def measure_edge() -> list[dict]:
    """One row per case of :data:`EDGE_CASES` and schedule of :data:`EDGE_SCHEDULES`: the envelope's MPC."""
    return [edge_row(airspeed, rate, limit, name) for (airspeed, rate), limit in EDGE_CASES.items()
            for name in EDGE_SCHEDULES if rate is not None or name not in RATE_ONLY]


def edge_row(airspeed: float, rate: float | None, limit: float | None, schedule: str) -> dict:
    """The envelope's MPC on ``schedule`` at one case: solve times, RMSE, its ratio to ``limit``."""
    from aeroelastic_control.studies.envelope import EnvelopeSettings, point_document
    from aeroelastic_sim.metrics import SUPPRESSED_PITCH_DEG, tail_error_deg

    settings = EnvelopeSettings(controllers=("volterra_mpc",), airspeeds=(airspeed,), open_loop=False,
                                flap_rate_limit_deg_s=rate, kernels=EDGE_SCHEDULES[schedule])
    doc = point_document(settings, "volterra_mpc", airspeed)
    result = run_in_process(Scenario.from_dict(doc, base_dir=ROOT))
    t = result.solve_times["volterra_mpc"][1:] * 1e3
    t = t[np.isfinite(t)]
    held = result.status == "completed" and tail_error_deg(result.t, result.states[:, 1]) < SUPPRESSED_PITCH_DEG
    cpu = replay_cpu_ms(Scenario.from_dict(doc, base_dir=ROOT), result)
    return {"airspeed": airspeed, "rate_deg_s": rate, "schedule": schedule, "status": result.status,
            "median_ms": float(np.median(t)) if t.size else None,
            "p99_ms": float(np.percentile(t, 99)) if t.size else None,
            "pitch_rmse_deg": result.pitch_rmse_deg, "limit_deg": limit,
            "ratio": None if limit is None or result.status != "completed" else result.pitch_rmse_deg / limit,
            "suppressed": bool(held),
            "cpu_median_ms": float(np.median(cpu)), "cpu_p99_ms": float(np.percentile(cpu, 99))}


def replay_cpu_ms(scenario: Scenario, result: object) -> np.ndarray:
    """The run's solves again on a fresh controller, fed the run's states and flaps, timed in this thread's CPU
    time (ms; the first solve, with the OSQP set-up, left out): what a solve costs whatever the machine's load,
    which wall-clock p99 on a shared machine mostly measures."""
    controller = scenario.build_controller("volterra_mpc")
    states, flap = result.states, result.flap  # type: ignore[attr-defined]
    controller.reset(states[0], 0.0)
    out = []
    for k in range(flap.size):
        t0 = time.thread_time()
        controller.update(k * scenario.plant.dt, states[k], 0.0)
        out.append(time.thread_time() - t0)
        controller.observe_applied(float(flap[k]))
    return np.array(out[1:]) * 1e3


def _cell(value: float | None, fmt: str) -> str:
    return "-" if value is None else format(value, fmt)


def print_edge(rows: list[dict], phase: tuple[float, float] | None = None) -> None:
    if phase is not None:
        print(f"machine phase: 20 M pure-Python additions {phase[0]:.2f} s before, {phase[1]:.2f} s after "
              "(0.9 s quick, 2 s slow)")
    print("Volterra MPC at the edge (edge: order 2, T_H 0.3 s, nodes 0.01 s; shipped: order 1, T_H 0.48 s, nodes "
          "0.03 s; rate: order 2, T_H 0.48 s, nodes 0.08 s; T_C = dt), 10 s runs")
    print(f"{'U':>5s} {'rate':>6s} {'schedule':>8s} {'status':>10s} {'median ms':>10s} {'p99 ms':>8s} {'CPU med':>8s} "
          f"{'CPU p99':>8s} {'RMSE':>7s} {'limit':>7s} {'ratio':>6s} {'held':>5s}")
    for r in rows:
        rate = "-" if r["rate_deg_s"] is None else f"{r['rate_deg_s']:g}"
        status = r["status"] if r["status"] == "completed" else "diverged"
        print(f"{r['airspeed']:5g} {rate:>6s} {r['schedule']:>8s} {status:>10s} {_cell(r['median_ms'], '.3f'):>10s} "
              f"{_cell(r['p99_ms'], '.3f'):>8s} {r['cpu_median_ms']:8.3f} {r['cpu_p99_ms']:8.3f} "
              f"{r['pitch_rmse_deg']:7.4f} {_cell(r['limit_deg'], '.4f'):>7s} {_cell(r['ratio'], '.3f'):>6s} "
              f"{str(r['suppressed']):>5s}")
    print("targets: median <= 1 ms and p99 <= 5 ms at every case (median / p99: wall clock in the run; CPU: the "
          "same solves replayed, thread CPU time)")


def measure_unsteady() -> list[dict]:
    """The study's regulator on the unsteady plant (report/unsteady_plant.py), per airspeed and schedule."""
    from aeroelastic_control.report.unsteady_plant import FULL_GRID
    from aeroelastic_control.report.unsteady_plant import scenario as study_scenario

    rows = []
    for controller in ("mpc_wagner", "mpc"):
        for airspeed in FULL_GRID.airspeeds:
            result = run_in_process(study_scenario("regulator", "ideal", airspeed, controller))
            t = result.solve_times[controller][1:] * 1e3
            rows.append({"controller": controller, "airspeed": airspeed, "median_ms": float(np.median(t)),
                         "p99_ms": float(np.percentile(t, 99)), "max_ms": float(np.max(t)),
                         "not_ok_steps": sum(result.not_ok_steps().values()),
                         "pitch_rmse_deg": result.pitch_rmse_deg})
    return rows


def print_unsteady(rows: list[dict]) -> None:
    print("Volterra MPC on the unsteady plant, regulator 5 deg, 10 s, H 0.48 s, nodes 0.03 s (target: median <= 1 ms)")
    print(f"{'schedule':>10s} {'U m/s':>6s} {'median ms':>10s} {'p99 ms':>8s} {'max ms':>8s} {'not ok':>7s} "
          f"{'RMSE':>7s}")
    for r in rows:
        name = "wagner" if r["controller"] == "mpc_wagner" else "quasi"
        print(f"{name:>10s} {r['airspeed']:6g} {r['median_ms']:10.3f} {r['p99_ms']:8.3f} {r['max_ms']:8.2f} "
              f"{r['not_ok_steps']:7d} {r['pitch_rmse_deg']:7.4f}")


def print_table(title: str, rows: list[dict]) -> None:
    print(title)
    print(f"{'order':>5s} {'kernels':>8s} {'median ms':>10s} {'p99 ms':>8s} {'max ms':>8s} {'not ok':>7s} {'RMSE':>7s}")
    for r in rows:
        print(f"{r['order']:5d} {r['kernels']:>8s} {r['median_ms']:10.3f} {r['p99_ms']:8.3f} {r['max_ms']:8.2f} "
              f"{r['not_ok_steps']:7d} {r['pitch_rmse_deg']:7.3f}")


def main() -> None:
    if "--edge" in sys.argv:
        before = machine_phase_s()
        edge = measure_edge()
        phase = (before, machine_phase_s())
        if "--json" in sys.argv:
            print(json.dumps({"machine_phase_s": phase, "rows": edge}, indent=2))
        else:
            print_edge(edge, phase)
        return
    if "--unsteady-only" in sys.argv:
        unsteady = measure_unsteady()
        print(json.dumps(unsteady, indent=2)) if "--json" in sys.argv else print_unsteady(unsteady)
        return
    rows, servo_rows = measure(False), measure(True)
    unsteady = measure_unsteady()
    if "--json" in sys.argv:
        print(json.dumps(rows + servo_rows + unsteady, indent=2))
        return
    print_table("Volterra MPC solve time, T_H 4 s, dT_D 0.25 s (17 nodes), T_C = dt, 1000 solves", rows)
    print("targets: order 1 median <= 0.2 ms; order 3 median <= 1 ms and p99 <= 5 ms")
    print()
    print_table("The same through a servo (lag 30 ms, delay 2 steps; actuator_model: the MPC predicts through it)",
                servo_rows)
    print()
    before = machine_phase_s()
    edge = measure_edge()
    print_edge(edge, (before, machine_phase_s()))
    print()
    print_unsteady(unsteady)


if __name__ == "__main__":
    main()
