"""Fitting the data-driven peers' prediction models to a record (issue 30, docs/peers.md).

One record for all (:class:`volterra_mpc.deepc_data.Record`: the flap applied over each step and the measured
state at each sample, SI, on the control step), as the Volterra kernels and DeePC use:

* ``subspace``: N4SID (``nfoursid``, :func:`volterra_mpc.subspace.fit_subspace`); the identified state is a
  linear map of the measured state, fitted by least squares to the identified state along the record, which
  the model's own observability matrix gives from the outputs and flap of the next 4 samples (on noise-free
  linear data a similarity transform, exact). nfoursid's Kalman filter is not used for it: on long noise-free
  records its estimated noise covariance is near singular and the filter overflowed (30 s at 6 m/s).
* ``koopman``: EDMD with control (Korda and Mezic 2018), written here: ``pykoopman`` pins numpy <= 1.26,
  scipy <= 1.11.2 and torch 2.1, which this stack's numpy 2 cannot install beside. Observables: the monomials
  of the scaled state up to ``degree`` (degree 1: the state itself); ``[A B]`` is the least-squares map of the
  observables and the flap at one sample to the observables at the next; C picks the pitch and plunge
  observables (the identity is in the library).
* ``sindy``: SINDy with control (Kaiser, Kutz and Brunton 2018) by ``pysindy``: a polynomial library of the
  state and the flap, sequentially thresholded least squares (STLSQ), the derivative by pysindy's finite
  differences, the threshold on each term's RMS contribution over the record (so that a term the record cannot
  resolve is dropped). The central difference at sample k averages the step before (flap u_{k-1}) and the step after
  (u_k), so it is paired with their mean flap: exact to second order for a plant affine in the flap.
* ``narx``: polynomial NARX by ``sysidentpy``'s FROLS (:mod:`volterra_mpc.peer_narx`): pitch and plunge one step
  ahead from their lags and the flap's.

Every fit is checked for a record long enough (one line, :class:`DataError`, with the length needed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aeroelastic_control.core.errors import DataError
from volterra_mpc.deepc_data import Record
from volterra_mpc.peer_narx import NarxModel, fit_narx, narx_parameters
from volterra_mpc.peer_models import STATE_SCALE, LiftedLinear, Lift, Monomials, PolynomialField, monomial_powers
from volterra_mpc.subspace import fit_subspace

#: The model types ``aeroelastic identify --model`` fits besides the Volterra kernels.
MODEL_TYPES = ("subspace", "koopman", "sindy", "narx")
#: Samples of the record per fitted parameter (at least): fewer and the least squares only interpolate.
SAMPLES_PER_PARAMETER = 2
#: Samples of outputs and flap from which the subspace model's state at a sample is reconstructed (pitch and
#: plunge observe the 4 states in 2; 4 average the record's noise a little).
OBSERVER_SAMPLES = 4


@dataclass(frozen=True)
class FitOptions:
    """Options of the fits (defaults: what ``aeroelastic identify --model`` uses)."""

    order: int = 4
    """subspace: the state's dimension."""
    block_rows: int = 10
    """subspace: N4SID's block rows."""
    degree: int = 2
    """koopman: highest degree of the polynomial observables; sindy: of the library; narx: of the polynomial."""
    observables: str = "polynomial"
    """koopman: ``polynomial`` (monomials up to ``degree``) or ``rbf`` (the state and ``centers`` Gaussians)."""
    centers: int = 20
    """koopman ``rbf``: the number of centres (record samples drawn with seed 0) ..."""
    width: float = 0.5
    """... and the Gaussians' width, in the state scaled to [-1, 1] over the record."""
    threshold: float = 3e-4
    """sindy: STLSQ's threshold on each term's RMS contribution to the derivative over the record (its coefficient
    times the term's RMS there; the cost's units per second): pysindy's ``normalize_columns``. A term the record
    cannot tell from zero is dropped whatever its coefficient: a record of small amplitude (a closed-loop one above
    flutter, pitch within 0.1 deg) cannot identify the quadratic terms, whose raw coefficients it gets wrong by
    large factors, and 50 times outside it (a 5 deg initial pitch) they dominated the field."""
    ridge: float = 1e-8
    """sindy: STLSQ's ridge (alpha); its last fit is unbiased (plain least squares on the support)."""
    lags: tuple[int, int, int] = (2, 2, 2)
    """narx: the lags of pitch, plunge and flap."""
    terms: int | None = None
    """narx: FROLS's regressors per output (None: chosen by the Akaike criterion)."""


def _check_length(record: Record, parameters: int, what: str) -> None:
    needed = SAMPLES_PER_PARAMETER * parameters + 2
    if record.flap.size + 1 < needed or not (np.all(np.isfinite(record.flap)) and np.all(np.isfinite(record.states))):
        raise DataError(f"{record.source}: a {what} model needs a finite record of at least {needed} samples "
                        f"({parameters} parameters per output), got {record.flap.size + 1}")


def fit_subspace_model(record: Record, dt: float, options: FitOptions = FitOptions()) -> LiftedLinear:
    """N4SID model with the state map from the measured state (see the module docstring)."""
    n = options.order
    _check_length(record, max(4 * options.block_rows + n, n * (n + 1)) + OBSERVER_SAMPLES, "subspace")
    flap, states = record.flap, record.states[:record.flap.size]
    sub = fit_subspace(flap, states, dt, order=n, block_rows=options.block_rows)
    # The identified state at each sample from the model's own outputs and flap over the next samples:
    # y[k..k+m-1] = O z_k + T u[k..k+m-1], solved for z_k by least squares (O has full column rank: observable).
    m = OBSERVER_SAMPLES
    O, T = sub.prediction(m)
    y = np.column_stack([states[:, 1] * STATE_SCALE[1], states[:, 0] * STATE_SCALE[0]])
    u = np.degrees(flap)
    count = flap.size - m + 1
    Y = np.stack([y[k:k + count] for k in range(m)], axis=1).reshape(count, -1)  # rows: y[k], ..., y[k+m-1]
    U = np.stack([u[k:k + count] for k in range(m)], axis=1)
    z = np.linalg.lstsq(O, (Y - U @ T.T).T, rcond=None)[0].T  # (count, n)
    v = states[:count] * STATE_SCALE
    T_map = np.linalg.lstsq(v, z, rcond=None)[0].T  # z = T v
    if not (np.all(np.isfinite(T_map)) and np.all(np.isfinite(sub.A))):
        raise DataError(f"{record.source}: the subspace fit of order {n} is not finite (a record this degenerate "
                        "cannot be fitted; excite the plant more)")
    return LiftedLinear(sub.A, sub.B.reshape(-1), sub.C, Lift("linear", matrix=T_map))


def koopman_lift(states: np.ndarray, options: FitOptions) -> Lift:
    """The observables (``options.observables``) of the state scaled by its spread in the record: monomials of
    degree 1..``degree``, or the scaled state and Gaussians at ``centers`` record samples."""
    v = np.asarray(states, dtype=float) * STATE_SCALE
    scale = np.maximum(np.max(np.abs(v), axis=0), 1e-12)
    if options.observables == "polynomial":
        return Lift("polynomial", monomials=Monomials(monomial_powers(4, options.degree, bias=False)), scale=scale)
    if options.observables != "rbf":
        raise DataError(f"koopman observables {options.observables!r}: expected polynomial or rbf")
    picks = np.random.default_rng(0).choice(len(v), size=min(options.centers, len(v)), replace=False)
    return Lift("rbf", scale=scale, centers=v[np.sort(picks)] / scale, width=options.width)


def fit_koopman(record: Record, options: FitOptions = FitOptions()) -> LiftedLinear:
    """EDMDc: ``[A B]`` by least squares on the lifted record (see the module docstring)."""
    lift = koopman_lift(record.states, options)
    n_z = lift.batch(record.states[:1]).shape[1]
    what = f"degree {options.degree}" if options.observables == "polynomial" else f"{options.centers} rbf centers"
    _check_length(record, n_z + 1, f"koopman ({what})")
    T = record.flap.size
    Z = lift.batch(record.states[:T + 1])
    regressors = np.column_stack([Z[:T], np.degrees(record.flap)])
    AB = np.linalg.lstsq(regressors, Z[1:T + 1], rcond=None)[0].T  # (n_z, n_z + 1)
    C = np.zeros((2, n_z))
    C[0, 1], C[1, 0] = lift.scale[1], lift.scale[0]  # features 0..3: the scaled state; pitch deg, plunge mm
    return LiftedLinear(AB[:, :n_z], AB[:, n_z], C, lift)


def fit_sindy(record: Record, dt: float, options: FitOptions = FitOptions()) -> PolynomialField:
    """SINDYc by pysindy (see the module docstring)."""
    try:
        import pysindy as ps  # optional dependency (the peers extra)
    except ModuleNotFoundError as exc:
        raise DataError(f"the sindy model needs the peers extra ({exc.name} missing): pip install '.[peers]'") from None
    powers = monomial_powers(5, options.degree, bias=True)
    _check_length(record, powers.shape[0], f"sindy (degree {options.degree})")
    T = record.flap.size
    v = record.states[:T + 1] * STATE_SCALE
    flap = np.degrees(record.flap)
    # Derivative at samples 1..T-1 (central differences), paired with the mean flap of the steps either side.
    x_dot = ps.FiniteDifference(order=2)._differentiate(v, dt)[1:T]
    u_mid = 0.5 * (flap[:-1] + flap[1:])
    # normalize_columns: the threshold applies to each coefficient times its column's L2 norm (sqrt(rows) times RMS).
    stlsq = ps.STLSQ(threshold=options.threshold * math.sqrt(T - 1), alpha=options.ridge, normalize_columns=True)
    model = ps.SINDy(optimizer=stlsq,
                     feature_library=ps.PolynomialLibrary(degree=options.degree))
    model.fit(v[1:T], t=dt, x_dot=x_dot, u=u_mid.reshape(-1, 1))
    fitted = np.asarray(model.feature_library.powers_, dtype=int)
    coefficients = np.zeros((4, powers.shape[0]))
    index = {tuple(p): i for i, p in enumerate(powers)}
    for j, p in enumerate(fitted):
        coefficients[:, index[tuple(p)]] = model.coefficients()[:, j]
    return PolynomialField(coefficients, Monomials(powers), dt)


def fit_model(kind: str, record: Record, dt: float,
              options: FitOptions = FitOptions()) -> LiftedLinear | PolynomialField | NarxModel:
    """The model of type ``kind`` (:data:`MODEL_TYPES`) fitted to ``record``."""
    if kind == "subspace":
        return fit_subspace_model(record, dt, options)
    if kind == "koopman":
        return fit_koopman(record, options)
    if kind == "sindy":
        return fit_sindy(record, dt, options)
    if kind == "narx":
        lags = tuple(int(v) for v in options.lags)
        _check_length(record, narx_parameters(lags, options.degree),
                      f"narx (degree {options.degree}, lags {'/'.join(map(str, lags))})")
        return fit_narx(record, dt, lags=lags, degree=options.degree, terms=options.terms)
    raise DataError(f"unknown model type {kind!r}; expected one of {', '.join(MODEL_TYPES)}")


def prediction_nmse(model: LiftedLinear | PolynomialField | NarxModel, record: Record) -> float:
    """Multi-step pitch NMSE of the model's free-run prediction of ``record`` from its first state:
    sum (predicted - measured)^2 / sum measured^2."""
    predicted = model.simulate(record.states[0], np.degrees(record.flap))[:, 0]
    measured = np.degrees(record.states[1:record.flap.size + 1, 1])
    if not np.all(np.isfinite(predicted)):
        return float("inf")
    return float(np.sum((predicted - measured) ** 2) / max(np.sum(measured ** 2), 1e-300))
