"""The NARX peer (volterra_mpc/peer_narx.py, fitted by sysidentpy's FROLS) and the vectorised rollout the SINDy and
NARX predictions share (volterra_mpc/peer_rollout.py): FROLS recovers a known polynomial NARX system's terms and
coefficients; the MPC on a NARX model of the linear plant equals the MPC on its subspace model; the rollout solved
over the whole horizon at once equals the step-by-step rollout, and its Jacobian the finite differences; the model
file and the one-line refusals."""

from __future__ import annotations

import numpy as np
import pytest

from aeroelastic_control.core.errors import ConfigError, DataError
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_sim.model import AeroelasticPlant, PlantParameters
from test_deepc import linear_tracking
from test_peer_models import DT, MPC_OPTIONS, record
from test_reliability_inprocess import assert_one_line_error, cli
from volterra_mpc.deepc_data import Record
from volterra_mpc.peer_file import ModelFile, load_model_file
from volterra_mpc.peer_fit import FitOptions, fit_model
from volterra_mpc.peer_models import Monomials, PolynomialField, monomial_powers
from volterra_mpc.peer_narx import NarxModel, fit_narx
from volterra_mpc.peer_rollout import rollout, rollout_loop
from volterra_mpc.predictor import nodal_interpolation

pytest.importorskip("sysidentpy")
pytest.importorskip("nfoursid")

#: The known system: pitch(k+1) and plunge(k+1) from phi = [pitch(k), pitch(k-1), plunge(k), plunge(k-1), flap(k),
#: flap(k-1)] (lags 2, 2, 2). Each row: {exponents of phi: coefficient}.
KNOWN = ({(1, 0, 0, 0, 0, 0): 0.6, (0, 1, 0, 0, 0, 0): -0.2, (0, 0, 0, 0, 1, 0): 0.8, (2, 0, 0, 0, 0, 0): -0.1,
          (1, 0, 0, 0, 0, 1): 0.05},
         {(0, 0, 1, 0, 0, 0): 0.9, (0, 0, 0, 0, 0, 1): -0.3, (1, 0, 0, 0, 0, 0): 0.2, (0, 0, 1, 0, 1, 0): -0.04})


def known_record(steps: int = 600) -> Record:
    """The known system driven from rest by uniform random flap (deg in [-1, 1]), simulated by its own equations
    (independently of NarxModel), as a Record in SI (states: plunge m, pitch rad; rates unused by the fit)."""
    rng = np.random.default_rng(7)
    u = rng.uniform(-1.0, 1.0, steps)
    p, h = np.zeros(steps + 1), np.zeros(steps + 1)
    for k in range(steps):
        phi = (p[k], p[k - 1] if k else 0.0, h[k], h[k - 1] if k else 0.0, u[k], u[k - 1] if k else 0.0)
        for out, row in ((p, KNOWN[0]), (h, KNOWN[1])):
            out[k + 1] = sum(c * np.prod([v ** e for v, e in zip(phi, powers)]) for powers, c in row.items())
    states = np.column_stack([h / 1000.0, np.radians(p), np.zeros(steps + 1), np.zeros(steps + 1)])
    return Record(np.radians(u), states, "known NARX")


@pytest.mark.parametrize("terms", [6, None], ids=["six_terms", "aic"])
def test_frols_recovers_the_terms_and_coefficients_of_a_known_polynomial_narx_system(terms):
    """Noise-free data of a known polynomial NARX system (lags 2, 2, 2, degree 2; 5 and 4 terms for pitch and plunge,
    among 28 candidates each), simulated by its own equations. With the number of terms chosen by the Akaike
    criterion, or with 6 terms per output, FROLS keeps every true term, and least squares gives its coefficient to
    1e-9 (noise-free data: only rounding, amplified by the regressors' conditioning); every other term it keeps has
    a coefficient below 1e-9. (FROLS is greedy, by error reduction ratio: given exactly the true count it takes a
    spurious term before a weak true one here, e.g. flap(k-1) before pitch(k) flap(k-1); a spare term fixes that.)"""
    rec = known_record()
    assert np.max(np.abs(np.degrees(rec.states[:, 1]))) < 5.0  # the known system is bounded under this input
    model = fit_narx(rec, DT, lags=(2, 2, 2), degree=2, terms=terms)
    for output, row in enumerate(KNOWN):
        fitted = {tuple(p): c for p, c in zip(model.powers.tolist(), model.coefficients[output]) if c != 0.0}
        for powers, c in row.items():
            assert fitted.get(powers, np.nan) == pytest.approx(c, abs=1e-9), (output, powers)
        extra = {p: c for p, c in fitted.items() if p not in row}
        assert all(abs(c) < 1e-9 for c in extra.values()), (output, extra)
    # The fitted model reproduces the record (its own simulation, from rest).
    predicted = model.simulate(np.zeros(4), np.degrees(rec.flap))
    assert np.max(np.abs(predicted[:, 0] - np.degrees(rec.states[1:, 1]))) < 1e-8


def test_the_narx_mpc_equals_the_subspace_mpc_on_the_linear_plant(tmp_path):
    """The linear plant at 6 m/s, noise-free data (10 s, 2 deg): a NARX of lags 2, 2, 2 is the plant's exact
    discrete model (pitch and plunge observe the 4 states in 2 samples, so y(k+1) is linear in y(k), y(k-1),
    flap(k), flap(k-1)), as N4SID's is. FROLS (degree 2, terms by the Akaike criterion) keeps the linear terms. The
    MPC on it takes the Gauss-Newton path, which on a linear model converges in one step to the QP's solution: the
    closed loop of the subspace model's condensed QP, same cost, flap and rate limits both active. Tolerance as the
    subspace anchor's (OSQP to 1e-5 in degree units): 1e-4 deg on the flap, 1e-6 rad on the pitch (measured 2e-12 deg
    and 2e-15 rad)."""
    linear = record(AeroelasticPlant(6.0, PlantParameters().linear()), 10.0, 2.0)
    paths = {}
    for kind in ("subspace", "narx"):
        paths[kind] = str(tmp_path / f"{kind}.npz")
        ModelFile(kind, fit_model(kind, linear, DT, FitOptions(degree=2)), 6.0, DT).save(paths[kind])
    model = load_model_file(paths["narx"], "m", kind="narx").model
    assert int(model.powers.sum(axis=1).max()) == 1  # only linear terms kept
    reference = run_in_process(linear_tracking({"type": "peer_mpc", "model": paths["subspace"], **MPC_OPTIONS}))
    assert np.max(np.abs(np.degrees(reference.flap))) == pytest.approx(3.0)  # the flap limit is active ...
    assert np.max(np.abs(np.diff(np.degrees(reference.flap)))) == pytest.approx(0.2)  # ... and the rate limit
    run = run_in_process(linear_tracking({"type": "peer_mpc", "model": paths["narx"], **MPC_OPTIONS}))
    assert set(run.statuses["c"]) == {"ok"}
    assert np.max(np.abs(np.degrees(run.flap - reference.flap))) < 1e-4
    assert np.max(np.abs(run.states[:, 1] - reference.states[:, 1])) < 1e-6


def random_field() -> PolynomialField:
    powers = monomial_powers(5, 3, bias=True)
    rng = np.random.default_rng(3)
    coefficients = 0.05 * rng.normal(size=(4, powers.shape[0]))
    coefficients[:, 1:5] += -2.0 * np.eye(4)  # a stable linear part
    return PolynomialField(coefficients, Monomials(powers), DT)


def random_narx() -> NarxModel:
    powers = monomial_powers(7, 3, bias=True)  # lags 3, 2, 2
    rng = np.random.default_rng(4)
    coefficients = 0.002 * rng.normal(size=(2, powers.shape[0]))
    coefficients[0, 1:4] += (1.5, -0.6, 0.05)  # pitch lags: a stable second-order response
    coefficients[1, 4:6] += (1.2, -0.4)
    coefficients[:, 6] += (0.3, 0.1)  # flap(k)
    return NarxModel(coefficients, powers, (3, 2, 2), DT)


@pytest.mark.parametrize("model", [random_field(), random_narx()], ids=["sindy_cubic", "narx_cubic"])
def test_the_rollout_over_the_whole_horizon_is_the_step_by_step_rollout_and_its_jacobian(model):
    """The prediction's trajectory, solved by Newton over the whole horizon at once from a poor guess (rest), equals
    the step-by-step rollout to 1e-12 of each component's size (Newton's stopping rule; cubic maps), and the Jacobian the
    prediction returns equals central finite differences of the prediction, 1e-6 relative. The differences' error at
    a 1e-5 rad step: truncation about 2e-8 relative (2e-6 measured at 1e-4 rad, the step squared), and the
    trajectory's own 1e-12 divided by the step, about 1e-7."""
    rng = np.random.default_rng(5)
    flap = rng.normal(size=60)
    s0 = model.initial_state(np.array([1e-3, 0.02, 0.0, 0.1]))
    reference, _, _ = rollout_loop(model, s0, flap)
    assert np.max(np.abs(reference)) < 100.0  # bounded under this plan
    S, _, _, iterations = rollout(model, s0, flap)
    assert iterations >= 1  # solved by Newton, not by the loop
    assert np.all(np.abs(S - reference) < 1e-12 * (1.0 + np.max(np.abs(reference), axis=0)))
    prediction = model.prediction(nodal_interpolation(30, 3, with_end=True))
    ctx = prediction.prepare(np.array([1e-3, 0.02, 0.0, 0.1]))
    nodes = 0.01 * rng.normal(size=prediction.n_nodes)
    p = ctx.evaluate(nodes)
    for d_out, key in ((p.d_pitch, "pitch"), (p.d_plunge, "plunge")):
        numeric = np.empty_like(d_out)
        for q in range(prediction.n_nodes):
            step = np.eye(prediction.n_nodes)[q] * 1e-5
            numeric[:, q] = (getattr(ctx.evaluate(nodes + step), key) - getattr(ctx.evaluate(nodes - step), key)) / 2e-5
        assert np.max(np.abs(numeric - d_out)) < 1e-6 * np.max(np.abs(d_out)), key


def test_the_narx_model_file_and_the_one_line_refusals(tmp_path):
    rec = known_record(200)
    model = fit_narx(rec, DT, lags=(2, 2, 2), degree=2, terms=5)
    path = str(tmp_path / "narx.npz")
    ModelFile("narx", model, 6.0, DT, {"source": "test"}).save(path)
    loaded = load_model_file(path, "c.model", airspeed=6.0, dt=DT, kind="narx").model
    assert loaded.lags == (2, 2, 2) and np.array_equal(loaded.coefficients, model.coefficients)
    with pytest.raises(ConfigError, match=r"^c\.model: .*narx\.npz: a narx model, not the sindy model asked for$"):
        load_model_file(path, "c.model", kind="sindy")
    with pytest.raises(ConfigError, match=r"identified at 6 m/s, the plant flies at 12\.5 m/s"):
        load_model_file(path, "c.model", airspeed=12.5)
    short = Record(rec.flap[:40], rec.states[:41], "short.npz")
    with pytest.raises(DataError, match=r"^short\.npz: a narx \(degree 2, lags 2/2/2\) model needs a finite record of "
                                        r"at least 58 samples \(28 parameters per output\), got 41$"):
        fit_model("narx", short, DT, FitOptions(degree=2))
    assert_one_line_error(cli("identify", "--model", "narx", "--airspeed", "6", "--record-s", "0.3"),
                          "a narx (degree 2, lags 2/2/2) model needs a finite record of at least 58 samples", "got 31")
    assert_one_line_error(cli("identify", "--model", "narx", "--airspeed", "6", "--lags", "2,0,2"),
                          "--lags", "three integers >= 1")
    assert_one_line_error(cli("identify", "--model", "sindy", "--airspeed", "6", "--lags", "2,2,2"),
                          "--lags: only with --model narx")
