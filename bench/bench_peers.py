"""Benchmark of the data-driven peers (volterra_mpc.peer_mpc, volterra_mpc.deepc): time per solve in closed loop.

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/bench_peers.py`` (a script, not a timed test; one BLAS thread,
as a controller process runs it).

Each model-based peer (subspace, koopman degree 2 and RBF, sindy degree 2, narx degree 2 with lags 2, 2, 2, fitted to
the same 10 s open-loop record at 6 m/s) flies the MPC of ``config/scenarios/u6_regulator_best.yaml`` (4 s horizon, 41
nodes, re-solved every step) and, for sindy and narx, also a 0.5 s horizon (their Gauss-Newton rollout over the
horizon, volterra_mpc/peer_rollout.py);
DeePC flies ``config/scenarios/deepc_u6_regulator.yaml``. The targets of issue 30: median <= 2 ms for a
model-based peer, <= 5 ms for DeePC. Generous time limits: the figure is the solve's cost, not a budget's.
"""

from __future__ import annotations

import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aeroelastic_control.simulation.in_process import run_in_process  # noqa: E402
from aeroelastic_control.simulation.scenario import load_scenario  # noqa: E402
from aeroelastic_sim.model import AeroelasticPlant  # noqa: E402
from volterra_mpc.controller import VolterraMPC  # noqa: E402
from volterra_mpc.deepc import DeePC  # noqa: E402
from volterra_mpc.peer_compare import fitted_models  # noqa: E402
from volterra_mpc.peer_fit import FitOptions  # noqa: E402
from volterra_mpc.peer_identify import DEFAULT_AMPLITUDE_DEG, DEFAULT_RECORD_S, identify_peer, simulated_record  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
KOOPMAN = str(ROOT / "config" / "scenarios" / "koopman_u6_regulator.yaml")
DEEPC = str(ROOT / "config" / "scenarios" / "deepc_u6_regulator.yaml")


def cpu_timed(cls: type, cpu: list[float]):
    """``cls._solve`` wrapped to append each call's CPU time of this thread (s) to ``cpu``: on a shared machine the
    wall time includes the time the process waits for a core; the CPU time does not."""
    solve = cls._solve

    def timed(self, *args, **kwargs):
        start = time.thread_time()
        try:
            return solve(self, *args, **kwargs)
        finally:
            cpu.append(time.thread_time() - start)
    return solve, timed


def report(label: str, scenario, name: str, target_ms: float) -> None:
    cpu: list[float] = []
    originals = {cls: cpu_timed(cls, cpu) for cls in (VolterraMPC, DeePC)}
    for cls, (_, timed) in originals.items():
        cls._solve = timed
    try:
        run = run_in_process(scenario)
    finally:
        for cls, (solve, _) in originals.items():
            cls._solve = solve
    times = np.asarray(run.solve_times[name]) * 1e3
    print(f"{label}: median {np.median(times):.3f} ms (target <= {target_ms:g}), p99 {np.percentile(times, 99):.3f} "
          f"ms, max {times.max():.3f} ms over {times.size} steps; CPU median {np.median(cpu) * 1e3:.3f} ms; "
          f"pitch RMSE {run.pitch_rmse_deg:.4f} deg; load average {os.getloadavg()[0]:.1f}")


def main() -> int:
    print(f"# peers' solve time ({platform.processor() or platform.machine()}, python {platform.python_version()})")
    with tempfile.TemporaryDirectory() as directory:
        models = {label: path for label, (path, _) in fitted_models(directory)[0].items()}
        if "narx" not in models:  # the comparison's record (peer_compare.fitted_models), fitted here
            plant = AeroelasticPlant(6.0)
            record = simulated_record(plant, 0.01, seconds=DEFAULT_RECORD_S, amplitude_deg=DEFAULT_AMPLITUDE_DEG,
                                      seed=0)
            file, _ = identify_peer("narx", record, plant, 0.01, FitOptions(degree=2), DEFAULT_AMPLITUDE_DEG)
            models["narx"] = str(Path(directory) / "narx_6.npz")
            file.save(models["narx"])
        for label, path in models.items():
            overrides = [f"controllers.koopman.model={path}", "controllers.koopman.model_type=null",
                         "controllers.koopman.time_limit=1.0"]
            report(f"{label}, 4 s horizon", load_scenario(KOOPMAN, overrides), "koopman", 2.0)
            if label in ("sindy", "narx"):
                short = overrides + ["controllers.koopman.horizon=0.5", "controllers.koopman.node_spacing=0.05"]
                report(f"{label}, 0.5 s horizon", load_scenario(KOOPMAN, short), "koopman", 2.0)
    report("deepc", load_scenario(DEEPC, ["controllers.deepc.time_limit=1.0"]), "deepc", 5.0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
