"""``aeroelastic identify --from-bag``: kernels from recorded runs, as on a testbed.

The runs are scenarios (an open-loop excitation from rest, and free
responses from +-eps in each state) written to bags in the recorder's
format; the kernels fitted to them must predict held-out inputs within a
factor 2 of the NMSE of the kernels identified from the simulator directly.
"""

import json
import math
import os

import numpy as np
import pytest

from aeroelastic_control.ros.run_to_bag import write_run_to_bag
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.scenario import Scenario
from aeroelastic_sim.model import AeroelasticPlant
from volterra_mpc.identification import identify
from volterra_mpc.identification_config import default_config
from volterra_mpc.identification_inputs import design_excitation
from volterra_mpc.identification_validation import held_out_errors
from volterra_mpc.kernels import KernelSet
from cli_in_process import run_cli

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _run(flap_csv, x0, steps, tmp_path, name):
    doc = {"plant": {"airspeed": 6.0, "flap_limit_deg": 90.0},
           "initial_state": {"plunge": x0[0], "pitch_deg": math.degrees(x0[1]), "plunge_rate": x0[2],
                             "pitch_rate_deg_s": math.degrees(x0[3])},
           "duration": steps * 0.01, "controllers": {}, "active": None}
    if flap_csv is not None:
        doc["controllers"] = {"excite": {"type": "open_loop", "csv": flap_csv}}
        doc["active"] = "excite"
    bag = tmp_path / name
    write_run_to_bag(run_in_process(Scenario.from_dict(doc)), bag)
    return str(bag)


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("idbags")
    config = default_config(6.0, 2, quick=True)
    flap = np.concatenate(design_excitation(config.excitation, 0.01))
    csv = tmp / "excitation.csv"
    with open(csv, "w") as fh:
        fh.write("t,flap_deg\n")
        for k, f in enumerate(flap):
            fh.write(f"{k * 0.01!r},{math.degrees(f)!r}\n")
    paths = [_run(str(csv), (0, 0, 0, 0), len(flap), tmp, "excitation")]
    m0 = config.memory_steps[0]
    for s in range(4):
        for sign in (1, -1):
            x0 = np.zeros(4)
            x0[s] = sign * config.v0_eps[s]
            paths.append(_run(None, x0, m0, tmp, f"free_{s}_{'p' if sign > 0 else 'm'}"))
    return config, paths, tmp


def test_kernels_from_bags_predict_as_well_as_from_the_simulator(bags):
    config, paths, tmp = bags
    out = tmp / "from_bags.npz"
    proc = run_cli("identify", "--airspeed", "6", "--order", "2", "--quick", "--from-bag", *paths, "--out", str(out),
                   "--json", cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert report["source"] == paths
    from_bags = KernelSet.load(str(out), airspeed=6.0, dt=0.01)
    direct = identify(config, validate_kinds=("draws",)).kernels
    plant = AeroelasticPlant(6.0)
    kw = dict(amplitude=math.radians(10.0), steps=1000, n_records=3, seed=777_001, excitation=config.excitation,
              kinds=("draws", "chirp", "step"))
    a, b = held_out_errors(direct, plant, **kw), held_out_errors(from_bags, plant, **kw)
    for kind in a:
        assert b[kind]["nmse"] <= 2.0 * a[kind]["nmse"], (kind, a[kind]["nmse"], b[kind]["nmse"])
    assert b["draws"]["nmse"] < 1e-3


def test_from_bag_errors(bags, tmp_path):
    _, paths, _ = bags
    base = ["identify", "--airspeed", "6", "--order", "1"]
    proc = run_cli(*base, "--from-bag", str(tmp_path / "nope"), cwd=ROOT)
    assert proc.returncode == 2 and "bag not found" in proc.stderr and "Traceback" not in proc.stderr
    # One run from rest spans no initial-state direction: V0 cannot be fitted from it alone ...
    proc = run_cli(*base, "--quick", "--from-bag", paths[0], cwd=ROOT)
    assert proc.returncode == 2 and "V0" in proc.stderr and "Traceback" not in proc.stderr
    # ... but can be taken from a kernel set.
    v0 = os.path.join(ROOT, "config", "kernels", "u6_order1.npz")
    proc = run_cli(*base, "--quick", "--from-bag", paths[0], "--v0-from", v0, "--json", cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["held_out"]["draws"]["nmse"] < 1e-2
    proc = run_cli(*base, "--v0-from", v0, cwd=ROOT)
    assert proc.returncode == 2 and "--v0-from needs --from-bag" in proc.stderr
