"""The data-driven peers' prediction models (volterra_mpc/peer_models.py, peer_fit.py, peer_file.py, peer_mpc.py):
the MPC flown on the subspace and Koopman models equals the exact-model MPC on noise-free linear data, EDMDc with
the identity observables equals the subspace and least-squares linear models, SINDYc recovers the quasi-steady
plant's coefficients, the RK4 rollout's sensitivity is the Gauss-Newton Jacobian, and the model file's checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aeroelastic_control.core.errors import ConfigError, DataError
from aeroelastic_control.core.units import DEG
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_sim.model import AeroelasticPlant, PlantParameters
from test_deepc import HORIZON, WEIGHTS, linear_tracking
from volterra_mpc.deepc_data import Record
from volterra_mpc.identification_config import ExcitationConfig
from volterra_mpc.identification_inputs import design_excitation, simulate_records
from volterra_mpc.peer_file import ModelFile, load_model_file
from volterra_mpc.peer_fit import (FitOptions, fit_koopman, fit_model, fit_sindy, fit_subspace_model,
                                   prediction_nmse)
from volterra_mpc.peer_models import STATE_SCALE, Monomials, PolynomialField, monomial_powers
from volterra_mpc.predictor import nodal_interpolation

pytest.importorskip("nfoursid")
pytest.importorskip("pysindy")

DT = 0.01
MPC_OPTIONS = {"horizon": HORIZON, "control_horizon": 0.01, "node_spacing": 0.01, "first_node": "free",
               "time_limit": 1.0, **WEIGHTS}


def record(plant, seconds, amplitude_deg, *, dt=DT, seed=0):
    steps = int(round(seconds / dt)) + 1
    config = ExcitationConfig(amplitude=math.radians(amplitude_deg), record_steps=steps, n_records=1, seed=seed)
    (applied, states), = simulate_records(plant, design_excitation(config, dt), dt)
    return Record(np.asarray(applied)[:steps - 1], np.asarray(states)[:steps], f"simulated seed {seed}")


@pytest.fixture(scope="module")
def linear_record():
    return record(AeroelasticPlant(6.0, PlantParameters().linear()), 10.0, 2.0)


def test_the_mpc_on_the_subspace_and_koopman_models_equals_the_exact_model_mpc(linear_record, tmp_path):
    """On noise-free data of the linear plant the N4SID model (its state a linear map of the measured state) and
    EDMDc (polynomial observables of degree 1 and 2, or the state and 20 Gaussian RBFs: the state's rows of A fit
    the plant exactly with zero weight on the other observables, so the predicted outputs are exact whatever those
    rows) are the plant's zero-order-hold model, so the MPC flown on them solves the same condensed QP as on ``kernels: exact`` order 1:
    same cost, same flap and rate limits, both active. Tolerance as the DeePC anchor: both QPs solved by OSQP to
    1e-5 in degree units, 1e-4 deg on the flap and 1e-6 rad on the pitch (measured 1.5e-9 deg and 1e-12 rad: the
    same QP data to round-off, so the same OSQP iterates)."""
    reference = run_in_process(linear_tracking({"type": "volterra_mpc", "kernels": "exact", "order": 1,
                                                **MPC_OPTIONS}))
    flap_ref = np.degrees(reference.flap)
    assert np.max(np.abs(flap_ref)) == pytest.approx(3.0)  # the flap limit is active ...
    assert np.max(np.abs(np.diff(flap_ref))) == pytest.approx(0.2)  # ... and the rate limit
    for kind, options in (("subspace", FitOptions()), ("koopman", FitOptions(degree=1)),
                          ("koopman", FitOptions(degree=2)), ("koopman", FitOptions(observables="rbf"))):
        path = tmp_path / f"{kind}{options.degree}{options.observables}.npz"
        ModelFile(kind, fit_model(kind, linear_record, DT, options), 6.0, DT).save(str(path))
        run = run_in_process(linear_tracking({"type": "peer_mpc", "model": str(path), **MPC_OPTIONS}))
        assert set(run.statuses["c"]) == {"ok"}
        assert np.max(np.abs(np.degrees(run.flap) - flap_ref)) < 1e-4, (kind, options.degree)
        assert np.max(np.abs(run.states[:, 1] - reference.states[:, 1])) < 1e-6, (kind, options.degree)


def test_edmdc_with_the_identity_observables_equals_the_subspace_and_least_squares_models(linear_record):
    """EDMDc with the state as its only observables is the least-squares linear model x+ = A x + B u of the same
    record (an independent lstsq here) in scaled coordinates, and predicts a held-out record as the N4SID model
    does. On noise-free linear data all three are the plant's discretisation: predictions agree to 1e-9 of the
    peak (measured 8e-13), eigenvalues to 1e-9."""
    koopman = fit_koopman(linear_record, FitOptions(degree=1))
    subspace = fit_subspace_model(linear_record, DT)
    v = linear_record.states * STATE_SCALE
    T = linear_record.flap.size
    AB = np.linalg.lstsq(np.column_stack([v[:T], np.degrees(linear_record.flap)]), v[1:T + 1], rcond=None)[0].T
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(koopman.A)),
                               np.sort_complex(np.linalg.eigvals(AB[:, :4])), atol=1e-9)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(subspace.A)),
                               np.sort_complex(np.linalg.eigvals(AB[:, :4])), atol=1e-9)
    held = record(AeroelasticPlant(6.0, PlantParameters().linear()), 3.0, 2.0, seed=5)
    x0 = held.states[0] + np.array([1e-3, math.radians(1.0), 0.0, 0.0])  # from a state other than rest, too
    flap = np.degrees(held.flap)
    predicted = {name: m.simulate(x0, flap) for name, m in (("koopman", koopman), ("subspace", subspace))}
    v_ls, least_squares = x0 * STATE_SCALE, []
    for u in flap:
        v_ls = AB[:, :4] @ v_ls + AB[:, 4] * u
        least_squares.append(v_ls[[1, 0]])
    peak = np.max(np.abs(least_squares))
    assert np.max(np.abs(predicted["koopman"] - least_squares)) < 1e-9 * peak
    assert np.max(np.abs(predicted["subspace"] - least_squares)) < 1e-9 * peak


def test_a_long_noise_free_record_fits_the_subspace_model():
    """30 s of the nonlinear plant at 6 m/s, noise-free: the state map from the model's observability matrix is
    finite and the model predicts a held-out record (its pitch NMSE: the 4-state linear model's error on the
    nonlinear plant, measured 1e-3). A state map from nfoursid's Kalman filter overflowed on this record (its
    noise covariance estimate is near singular): a traceback, 'SVD did not converge'."""
    plant = AeroelasticPlant(6.0, PlantParameters())
    model = fit_subspace_model(record(plant, 30.0, 5.0), DT)
    assert np.all(np.isfinite(model.lift.matrix))
    assert prediction_nmse(model, record(plant, 3.0, 5.0, seed=4)) < 1e-2


def test_sindyc_recovers_the_quasi_steady_plant_within_one_percent():
    """The nonlinear quasi-steady plant x' = A x + B beta + e k_alpha2 alpha^2 at 6 m/s, noise-free, the state
    measured, sampled at 1 ms (pysindy's second-order central differences: error (omega dt)^2 / 6, about 1e-5 at
    the plant's 5 Hz; the flap is paired with the mean of the two steps either side, exact for a plant affine in
    the flap), 10 deg peak flap. Every coefficient of the true equations (A, B and the alpha^2 term, in the
    cost's units) within 1 %; every other library term below 1 % of its row's largest coefficient."""
    plant = AeroelasticPlant(6.0, PlantParameters())
    field = fit_sindy(record(plant, 10.0, 10.0, dt=0.001), 0.001, FitOptions(degree=2, threshold=1e-6))
    powers = [tuple(p) for p in field.monomials.powers]
    S = np.diag(STATE_SCALE)
    truth = np.zeros_like(field.coefficients)
    A = S @ np.asarray(plant.A) @ np.linalg.inv(S)
    B = S @ np.asarray(plant.B).reshape(4) / DEG  # per deg of flap
    for i in range(4):
        truth[:, powers.index(tuple(np.eye(5, dtype=int)[i]))] = A[:, i]
    truth[:, powers.index((0, 0, 0, 0, 1))] = B
    # The spring's quadratic moment: its acceleration per (rad)^2 from the plant's own derivative, in deg units.
    alpha = math.radians(1.0)
    linear_part = np.asarray(plant.A)[:, 1] * alpha
    quadratic = (plant.derivative(np.array([0.0, alpha, 0.0, 0.0]), 0.0) - linear_part) / alpha ** 2
    truth[:, powers.index((0, 2, 0, 0, 0))] = S @ quadratic / DEG ** 2
    assert np.any(truth[:, powers.index((0, 2, 0, 0, 0))] != 0.0)
    nonzero = truth != 0.0
    np.testing.assert_allclose(field.coefficients[nonzero], truth[nonzero], rtol=0.01)
    spurious = np.abs(np.where(nonzero, 0.0, field.coefficients))
    assert np.all(spurious.max(axis=1) < 0.01 * np.abs(truth).max(axis=1))


def test_the_rk4_rollout_sensitivity_is_the_jacobian_of_the_prediction():
    """The Gauss-Newton path's linearisation along the plan: the Jacobian a polynomial field's prediction returns
    equals central finite differences of its own prediction (1e-6 relative; the differences' error at a 1e-6 rad
    step is about 1e-9)."""
    powers = monomial_powers(5, 3, bias=True)
    rng = np.random.default_rng(3)
    coefficients = 0.05 * rng.normal(size=(4, powers.shape[0]))
    coefficients[:, 1:5] += -2.0 * np.eye(4)  # a stable linear part
    model = PolynomialField(coefficients, Monomials(powers), DT).prediction(nodal_interpolation(20, 2, with_end=True))
    ctx = model.prepare(np.array([1e-3, 0.02, 0.0, 0.1]))
    nodes = 0.01 * rng.normal(size=model.n_nodes)
    p = ctx.evaluate(nodes)
    numeric = np.empty_like(p.d_pitch)
    for q in range(model.n_nodes):
        step = np.eye(model.n_nodes)[q] * 1e-6
        numeric[:, q] = (ctx.evaluate(nodes + step).pitch - ctx.evaluate(nodes - step).pitch) / 2e-6
    assert np.max(np.abs(numeric - p.d_pitch)) < 1e-6 * np.max(np.abs(p.d_pitch))


def test_a_model_file_of_another_type_or_airspeed_and_a_short_record_are_one_line(linear_record, tmp_path):
    path = str(tmp_path / "koopman.npz")
    ModelFile("koopman", fit_koopman(linear_record), 6.0, DT, {"source": "test"}).save(path)
    assert load_model_file(path, "m", airspeed=6.0, dt=DT).metadata["source"] == "test"
    with pytest.raises(ConfigError, match=r"^c\.model: .*koopman\.npz: identified at 6 m/s, the plant flies at "
                                          r"12\.5 m/s \(identify the model at the plant's airspeed\)$"):
        load_model_file(path, "c.model", airspeed=12.5, dt=DT)
    with pytest.raises(ConfigError, match=r"^c\.model: .*: a koopman model, not the subspace model asked for$"):
        load_model_file(path, "c.model", kind="subspace")
    with pytest.raises(ConfigError, match=r"identified with dt 0\.01 s, the scenario steps by 0\.02 s"):
        load_model_file(path, "c.model", dt=0.02)
    kernels = tmp_path / "kernels.npz"
    np.savez(kernels, metadata=np.array('{"format": "aeroelastic_volterra_kernels/1"}'))
    with pytest.raises(ConfigError, match=r"not a peer model .*a Volterra kernel set goes in kernels:"):
        load_model_file(str(kernels), "c.model")
    short = Record(linear_record.flap[:30], linear_record.states[:31], "short.npz")
    with pytest.raises(DataError, match=r"^short\.npz: a koopman \(degree 2\) model needs a finite record of at least "
                                        r"\d+ samples \(\d+ parameters per output\), got 31$"):
        fit_koopman(short)
    with pytest.raises(DataError, match=r"^unknown model type 'narmax'; expected one of subspace, koopman, sindy, narx$"):
        fit_model("narmax", linear_record, DT)
    with pytest.raises(ConfigError, match=r"^controllers\.c\.adapt: not an option of a peer_mpc controller"):
        linear_tracking({"type": "peer_mpc", "model": path, "adapt": {}, **MPC_OPTIONS})
