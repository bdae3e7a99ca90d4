"""Identification: held-out accuracy of the shipped sets, kernels against the model itself,
identification from records, basis selection, errors, and the CLI."""

from __future__ import annotations

import json
import math
import os
from dataclasses import replace

import numpy as np
import pytest
from scipy.linalg import expm

from aeroelastic_control.cli.main import main as cli_main
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_sim.model import AeroelasticPlant
from volterra_mpc.identification import identify, identify_from_records, v0_central_differences
from volterra_mpc.identification_config import ExcitationConfig, IdentificationConfig, default_config
from volterra_mpc.identification_inputs import design_excitation, simulate_records
from volterra_mpc.identification_validation import held_out_errors, held_out_errors_by_order
from volterra_mpc.kernels import KernelSet

KERNEL_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "config", "kernels")
DT = 0.01
#: Seed of the held-out inputs here; the shipped sets were trained on seeds 0/7919 and validated on 10000.
FRESH_SEED = 424_242


def load(name: str) -> KernelSet:
    airspeed = 6.0 if name.startswith("u6") else 12.5
    return KernelSet.load(os.path.join(KERNEL_DIR, name + ".npz"), dt=DT, airspeed=airspeed)


# ---------------------------------------------------------------------------- the model itself
def _zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A * dt
    M[:n, n] = B * dt
    E = expm(M)
    return E[:n, :n], E[:n, n]


def exact_v1(plant: AeroelasticPlant, dt: float, memory_steps: int) -> np.ndarray:
    """Impulse response of the linearised plant with a zero-order-hold flap: h1[k] = C Ad^(k-1) Bd, (M, 2)."""
    Ad, Bd = _zoh(plant.A, plant.B[:, 0], dt)
    out = np.empty((memory_steps, 2))
    x = Bd.copy()
    for k in range(memory_steps):
        out[k] = x[1], x[0]
        x = Ad @ x
    return out


def exact_v2(plant: AeroelasticPlant, dt: float, memory_steps: int, sub: int = 10) -> np.ndarray:
    """Second-order kernel (2, M, M) of x' = A x + B u + N k_alpha2 alpha^2, flap held over each step.

    Expanding x = x1 + x2 + ..., the second-order part obeys
    x2' = A x2 + N k2 alpha1(t)^2 with alpha1 the linear pitch response, so
    y2(t) = int g(s) alpha1(t - s)^2 ds with g(s) = C e^{As} N k2. With
    alpha1(t) = sum_j u[j] phi(t - j dt), phi the response to a unit flap
    held over one step, the symmetric discrete kernel is

        h2[k, l] = int_0^inf g(s) phi(k dt - s) phi(l dt - s) ds,

    integrated here by Simpson's rule on dt/sub (phi has kinks only at
    multiples of dt, which are nodes of the rule).
    """
    A, B = plant.A, plant.B[:, 0]
    a = 1e-3
    xa = np.array([0.0, a, 0.0, 0.0])
    forcing = (plant.derivative(xa, 0.0) - A @ xa) / a ** 2  # N k2: state derivative per alpha^2
    d = dt / sub
    Ad, Bd = _zoh(A, B, d)
    n_fine = memory_steps * sub
    step = np.zeros(n_fine + 1)
    x = np.zeros(4)
    for i in range(1, n_fine + 1):
        x = Ad @ x + Bd
        step[i] = x[1]
    phi = step.copy()
    phi[sub:] = step[sub:] - step[:-sub]
    g = np.zeros((n_fine + 1, 2))
    y = forcing.copy()
    E = expm(A * d)
    for i in range(n_fine + 1):
        g[i] = y[1], y[0]
        y = E @ y
    w = np.ones(n_fine + 1)
    w[1:-1:2] = 4.0
    w[2:-1:2] = 2.0
    w *= d / 3.0
    idx = np.arange(1, memory_steps + 1)[:, None] * sub - np.arange(n_fine + 1)[None, :]
    Phi = np.where(idx >= 0, phi[np.clip(idx, 0, None)], 0.0)
    return np.stack([(Phi * (w * g[:, o])) @ Phi.T for o in range(2)])


def test_analytic_v2_reproduces_the_simulator():
    """The derivation itself: pulses of +-a at two lags isolate h2 on and off the diagonal."""
    plant = AeroelasticPlant(6.0)
    h2 = exact_v2(plant, DT, 120)[0]
    a = 1e-2

    def even_part(u: np.ndarray) -> np.ndarray:
        plus = simulate_records(plant, [a * u], DT)[0][1][:, 1]
        minus = simulate_records(plant, [-a * u], DT)[0][1][:, 1]
        return (plus + minus) / (2 * a * a)

    single = np.zeros(120)
    single[0] = 1.0
    np.testing.assert_allclose(even_part(single)[1:], np.diag(h2), atol=1e-4 * np.abs(h2).max())
    pair = single.copy()
    pair[10] = 1.0  # lags n and n-10: y2[n] = h2[n,n] + h2[n-10,n-10] + 2 h2[n, n-10]
    y2 = even_part(pair)
    n = np.arange(11, 121)
    expect = np.diag(h2)[n - 1] + np.diag(h2)[n - 11] + 2 * h2[n - 1, n - 11]
    np.testing.assert_allclose(y2[n], expect, atol=1e-4 * np.abs(h2).max())


def _assert_kernel_near(k, order: int, exact_by_output, rel: float) -> None:
    """``k``'s kernel of ``order``, pitch and plunge, within ``rel`` of the largest |exact value| of each."""
    for output, exact in zip(("pitch", "plunge"), exact_by_output):
        h = k.sampled(order, output, discrete=True)
        assert np.max(np.abs(h - exact)) <= rel * np.max(np.abs(exact)), output


@pytest.mark.parametrize("name", ["u6_order2", "u6_order3"])
def test_identified_v1_is_the_linearised_impulse_response(name):
    k = load(name)
    _assert_kernel_near(k, 1, exact_v1(AeroelasticPlant(6.0), DT, k.memory_steps["1"]).T, 0.01)


def test_order1_set_v1_absorbs_the_odd_nonlinearity_but_stays_close():
    """An order-1 fit is the best linear model of the nonlinear plant, not exactly its linearisation."""
    k = load("u6_order1")
    exact = exact_v1(AeroelasticPlant(6.0), DT, k.memory_steps["1"])[:, 0]
    err = np.max(np.abs(k.sampled(1, "pitch", discrete=True) - exact)) / np.max(np.abs(exact))
    assert err < 0.05


@pytest.mark.parametrize("name", ["u6_order2", "u6_order3"])
def test_identified_v2_is_the_quadratic_spring_kernel(name):
    k = load(name)
    _assert_kernel_near(k, 2, exact_v2(AeroelasticPlant(6.0), DT, k.memory_steps["2"]), 0.05)


def test_v0_is_the_linear_free_response():
    plant = AeroelasticPlant(6.0)
    v0 = v0_central_differences(plant, 400, DT, (1e-4, 1e-3, 1e-3, 1e-2))
    Ad = expm(plant.A * DT)
    x = np.eye(4)
    ref = np.empty((401, 4, 4))
    for n in range(401):
        ref[n] = x
        x = Ad @ x
    np.testing.assert_allclose(v0[0], ref[:, 1, :], atol=1e-5 * np.abs(ref[:, 1, :]).max())
    np.testing.assert_allclose(v0[1], ref[:, 0, :], atol=1e-5 * np.abs(ref[:, 0, :]).max())


# ---------------------------------------------------------------------------- held-out accuracy
# Pitch NMSE bounds per (set, kind). "draws" are the acceptance thresholds of
# the identification; the other kinds are about twice what the shipped sets measure
# (docs: see the report of scripts/make_kernels.py), so a regression shows.
BOUNDS = {
    "u6_order1": {"draws": 8.5e-3, "chirp": 1.5e-2, "step": 2.0e-2, "ramp": 1.5e-2},
    "u6_order2": {"draws": 1.5e-4, "chirp": 5.0e-4, "step": 1.5e-3, "ramp": 8.0e-4},
    "u6_order3": {"draws": 5.0e-5, "chirp": 2.0e-4, "step": 1.2e-3, "ramp": 1.2e-3},
    "u12p5_order1": {"draws": 3.0e-2, "chirp": 4.5e-2, "step": 7.0e-2, "ramp": 1.5e-2},
    "u12p5_order2": {"draws": 7.5e-3, "chirp": 1.5e-2, "step": 6.0e-3, "ramp": 1.0e-3},
}


@pytest.mark.parametrize("name", sorted(BOUNDS))
def test_shipped_sets_on_fresh_held_out_inputs(name):
    k = load(name)
    fading = k.airspeed == 6.0
    amplitude = math.radians(10.0 if fading else 2.5)
    steps = 1000 if fading else 400
    exc = default_config(k.airspeed, k.order).excitation
    figures = held_out_errors(k, AeroelasticPlant(k.airspeed), amplitude=amplitude, steps=steps, n_records=6,
                       seed=FRESH_SEED, excitation=exc)
    for kind, bound in BOUNDS[name].items():
        assert figures[kind]["nmse"] <= bound, (kind, figures[kind]["nmse"])


def test_higher_orders_improve_the_6ms_prediction():
    k = load("u6_order3")
    table = held_out_errors_by_order(k, AeroelasticPlant(6.0), amplitude=math.radians(10.0), steps=1000, n_records=3,
                              seed=FRESH_SEED + 1, kinds=("draws", "chirp", "step"),
                              excitation=default_config(6.0, 3).excitation)
    for kind in ("draws", "chirp", "step"):
        assert table[2][kind]["nmse"] < 0.1 * table[1][kind]["nmse"]
    # On the broadband draws order 2 already reaches the basis floor (~1e-7);
    # order 3 shows on the narrow-band and quasi-static inputs.
    for kind in ("chirp", "step"):
        assert table[3][kind]["nmse"] < table[2][kind]["nmse"]


# ---------------------------------------------------------------------------- identification pipeline
@pytest.fixture(scope="module")
def quick6():
    config = default_config(6.0, 2, quick=True)
    return config, identify(config, validate_kinds=("draws", "chirp"))


def test_quick_identification_reports_and_selects(quick6):
    config, result = quick6
    rep = result.report
    assert set(rep["held_out"]) == {"draws", "chirp"}
    assert rep["chosen_sizes"] == [48, 20]
    assert result.kernels.validation["held_out"]["draws"]["nmse"] < 1.5e-4
    assert result.kernels.training_amplitude == pytest.approx(math.radians(10.0))


def test_basis_size_is_chosen_by_held_out_error():
    """Among a too-small and an adequate V1 basis, the held-out error picks the adequate one."""
    config = default_config(6.0, 1, quick=True)
    config = replace(config, sizes=((4, 48),), excitation=replace(config.excitation, n_records=4))
    result = identify(config, validate_kinds=("draws",))
    assert result.report["chosen_sizes"] == [48]
    errs = {row["sizes"][0]: row["selection_nmse_pitch"] for row in result.report["basis_selection"]}
    assert errs[48] < 0.1 * errs[4]


def _records_like(config: IdentificationConfig) -> list[tuple[np.ndarray, np.ndarray]]:
    """What a testbed would record: the training runs, and free responses to +-eps in each state."""
    plant = AeroelasticPlant(config.airspeed)
    exc = config.excitation
    flaps = design_excitation(exc, DT) + design_excitation(exc, DT, seed=exc.seed + 7919, n_records=exc.n_selection)
    records = simulate_records(plant, flaps, DT)
    m0 = config.memory_steps[0]
    for s in range(4):
        for sign in (1.0, -1.0):
            x0 = np.zeros(4)
            x0[s] = sign * config.v0_eps[s]
            records += simulate_records(plant, [np.zeros(m0)], DT, x0)
    return records


def test_identification_from_records_matches_the_simulator_pipeline(quick6):
    config, direct = quick6
    from_records = identify_from_records(_records_like(config), config)
    plant = AeroelasticPlant(6.0)
    kw = dict(amplitude=math.radians(10.0), steps=1000, n_records=3, seed=FRESH_SEED + 2,
              excitation=config.excitation, kinds=("draws", "chirp", "step"))
    a = held_out_errors(direct.kernels, plant, **kw)
    b = held_out_errors(from_records, plant, **kw)
    for kind in a:
        assert b[kind]["nmse"] <= 2.0 * a[kind]["nmse"], kind
    # V0 from the free-response records is the central difference of the simulator pipeline.
    np.testing.assert_allclose(from_records.v0, direct.kernels.v0, atol=1e-6 * np.abs(direct.kernels.v0).max())


def test_identification_from_one_long_record_away_from_rest(quick6):
    """A bag-like single run starting at 2 deg pitch: the first V0-memory samples are warm-up."""
    config, direct = quick6
    plant = AeroelasticPlant(6.0)
    flap = design_excitation(replace(config.excitation, record_steps=14000), DT, seed=99, n_records=1)[0]
    record = simulate_records(plant, [flap], DT, x0=(0.0, math.radians(2.0), 0.0, 0.0))
    k = identify_from_records(record, config, v0=direct.kernels)
    kw = dict(amplitude=math.radians(10.0), steps=1000, n_records=3, seed=FRESH_SEED + 3,
              excitation=config.excitation, kinds=("draws", "chirp"))
    a, b = held_out_errors(direct.kernels, plant, **kw), held_out_errors(k, plant, **kw)
    for kind in a:
        assert b[kind]["nmse"] <= 2.0 * a[kind]["nmse"], kind


def test_identification_from_records_at_flutter():
    config = default_config(12.5, 1, quick=True)
    direct = identify(config, validate_kinds=("draws",))
    k = identify_from_records(_records_like(config), config)
    plant = AeroelasticPlant(12.5)
    kw = dict(amplitude=math.radians(2.5), steps=400, n_records=4, seed=FRESH_SEED + 4,
              excitation=config.excitation, kinds=("draws", "ramp"))
    a, b = held_out_errors(direct.kernels, plant, **kw), held_out_errors(k, plant, **kw)
    for kind in a:
        assert b[kind]["nmse"] <= 2.0 * a[kind]["nmse"], kind
    assert not k.fading_memory


def test_identify_from_records_errors(quick6):
    config, _ = quick6
    plant = AeroelasticPlant(6.0)
    with pytest.raises(ConfigError, match="non-empty list"):
        identify_from_records([], config)
    with pytest.raises(ConfigError, match=r"records\[0\]: flap must have shape \(n,\) and states \(n\+1, 4\)"):
        identify_from_records([(np.zeros(10), np.zeros((10, 4)))], config)
    flap = design_excitation(config.excitation, DT, n_records=2)
    recs = simulate_records(plant, flap, DT)
    only_pitch = simulate_records(plant, [np.zeros(400)], DT, x0=(0, 1e-3, 0, 0)) + \
        simulate_records(plant, [np.zeros(400)], DT, x0=(0, -1e-3, 0, 0))
    with pytest.raises(ConfigError, match="span only 1 of the 4 state directions"):
        identify_from_records(recs + only_pitch, config)
    with pytest.raises(ConfigError, match="V0 needs records starting away from rest"):
        identify_from_records(recs, config)
    window = default_config(12.5, 1, quick=True)
    with pytest.raises(ConfigError, match="exceed the 400-step window"):
        identify_from_records(simulate_records(AeroelasticPlant(12.5), [np.zeros(500)], DT), window)


def test_config_validation():
    exc = ExcitationConfig(amplitude=0.1, record_steps=100, n_records=2)
    with pytest.raises(ConfigError, match="memory_s needs 3 values"):
        IdentificationConfig(6.0, 2, exc, (4.0, 4.0), sizes=((10,), (5,)), poles=(0.8, 0.8))
    with pytest.raises(ConfigError, match="whole number"):
        IdentificationConfig(6.0, 1, exc, (4.0, 4.005), sizes=((10,),), poles=(0.8,))
    with pytest.raises(ConfigError, match="poles needs one Laguerre pole per order"):
        IdentificationConfig(6.0, 2, exc, (4.0, 4.0, 2.0), sizes=((10,), (5,)), poles=(0.8,))
    with pytest.raises(ConfigError, match="excitation amplitude"):
        ExcitationConfig(amplitude=-1.0, record_steps=100, n_records=2)
    with pytest.raises(ConfigError, match="order must be 1, 2 or 3"):
        default_config(6.0, 4)
    with pytest.raises(ConfigError, match="airspeed must be finite and > 0"):
        default_config(-1.0, 1)


# ---------------------------------------------------------------------------- CLI
def test_cli_identify_writes_a_set_and_reports_per_order(tmp_path, capsys):
    out = str(tmp_path / "k.npz")
    assert cli_main(["identify", "--airspeed", "6", "--order", "1", "--quick", "--out", out, "--json"]) == 0
    captured = capsys.readouterr()
    report = json.loads(captured.out)
    assert report["held_out_by_order"]["1"]["draws"]["nmse"] < 8.5e-3
    assert "pitch NMSE" in captured.err  # progress on stderr
    assert KernelSet.load(out, dt=DT, airspeed=6.0).order == 1
    assert cli_main(["identify", "--airspeed", "6", "--order", "1", "--out", out]) == 2
    assert "file exists" in capsys.readouterr().err


def test_cli_identify_usage_errors(capsys):
    assert cli_main(["identify", "--airspeed", "6", "--from-bag", "run.mcap", "--order", "1"]) == 2
    err = capsys.readouterr().err
    assert "bag not found: 'run.mcap'" in err and "Traceback" not in err
    assert cli_main(["identify", "--order", "1"]) == 2
    assert "--airspeed is required" in capsys.readouterr().err
    assert cli_main(["identify", "--airspeed", "6", "--order", "2", "--memory", "4,4"]) == 2
    assert "--memory needs 3 values" in capsys.readouterr().err


def test_cli_validate(tmp_path, capsys):
    csv = tmp_path / "flap.csv"
    t = np.arange(300) * DT
    flap = 5.0 * np.sin(2 * np.pi * 1.0 * t)
    csv.write_text("t,flap_deg\n" + "".join(f"{a:.2f},{b:.6f}\n" for a, b in zip(t, flap)))
    path = os.path.join(KERNEL_DIR, "u6_order3.npz")
    assert cli_main(["validate", path, "--input", str(csv), "--pitch0-deg", "1", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert {"nmse", "max_error_deg", "t", "predicted_pitch_deg", "simulated_pitch_deg"} <= set(result)
    assert len(result["t"]) == len(result["predicted_pitch_deg"]) == 301
    assert result["simulated_pitch_deg"][0] == pytest.approx(1.0)
    assert result["nmse"] < 1e-2
    bad = tmp_path / "bad.csv"
    bad.write_text("time,flap\n0,1\n")
    assert cli_main(["validate", path, "--input", str(bad)]) == 2
    assert "columns t,flap_deg" in capsys.readouterr().err
    bad.write_text("t,flap_deg\n0,1\n0.02,x\n")
    assert cli_main(["validate", path, "--input", str(bad)]) == 2
    assert "line 3" in capsys.readouterr().err
    bad.write_text("t,flap_deg\n0,1\n0.02,1\n")
    assert cli_main(["validate", path, "--input", str(bad)]) == 2
    assert "spaced by the kernels' dt" in capsys.readouterr().err
    assert cli_main(["validate", str(tmp_path / "none.npz"), "--input", str(csv)]) == 2
    assert "no such file" in capsys.readouterr().err


def test_cli_kernels_plot_and_info(tmp_path, capsys):
    out = tmp_path / "k.png"
    assert cli_main(["kernels", "plot", os.path.join(KERNEL_DIR, "u6_order3.npz"), "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert cli_main(["kernels", "info", os.path.join(KERNEL_DIR, "u12p5_order2.npz")]) == 0
    meta = json.loads(capsys.readouterr().out)
    assert meta["airspeed_m_s"] == 12.5 and meta["order"] == 2
    assert cli_main(["kernels", "plot", os.path.join(KERNEL_DIR, "u6_order1.npz"), "--out",
                     str(tmp_path / "no" / "k.png")]) == 2
