"""The NARX peer (issue 30, docs/peers.md): a polynomial NARX model fitted by ``sysidentpy``'s FROLS, flown by the
same MPC (controller type ``peer_mpc``) as the other peers.

The model predicts pitch and plunge (deg, mm) one step ahead from their own lags and the flap's (deg):

    y(k+1) = Theta phi(pitch(k..k-np+1), plunge(k..k-nh+1), flap(k..k-nu+1))

with ``phi`` the monomials of the lagged values up to ``degree`` (a constant among them), the flap over step k
being ``flap(k)`` (the plant has no feedthrough: lag 1 of the flap is the step just before the sample). sysidentpy
fits one model per output (FROLS is MISO): pitch from its lags, the flap's and the plunge's (an extra input) and
plunge likewise; its regressor codes (``1000 + lag``: the output, ``2000 + lag``: the flap, ``3000 + lag``: the
other output) are turned into exponents of ``phi``.

As an MPC model it is a map of the lag window ``s(k) = [pitch(k..k-np+1), plunge(k..k-nh+1), flap(k-1..k-nu+1)]``
(:class:`volterra_mpc.peer_rollout.BatchedMap`): the new outputs from the polynomial (its analytic Jacobian,
:class:`volterra_mpc.peer_models.TensorPolynomial`), the rest shifted. The MPC's Gauss-Newton path rolls it out
along the plan and linearises it there, as it does SINDy's field. The window's past comes from the samples the
controller measured and the flaps applied (:meth:`NarxPrediction.observe`); after a reset from a state it has
not seen, the past outputs are extrapolated back from the measured rates (``y(k-i) = y(k) - i dt y'(k)``) and the
past flaps are 0 (at rest: exact).
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from aeroelastic_control.core.errors import DataError
from aeroelastic_control.core.units import DEG
from volterra_mpc.deepc_data import Record
from volterra_mpc.peer_models import STATE_SCALE, MapContext, PolynomialFieldPrediction, TensorPolynomial

#: sysidentpy's regressor codes: the modelled output's lags, the first input's (the flap), the second's (the
#: other output), the constant.
OUTPUT_CODE, FLAP_CODE, OTHER_CODE = 1000, 2000, 3000
#: The most regressors the Akaike criterion is evaluated for, per output.
MAX_TERMS = 30


@dataclass(frozen=True)
class NarxModel:
    """``[pitch, plunge](k+1) = coefficients @ monomials(phi(k))`` (see the module docstring); units deg, mm."""

    coefficients: np.ndarray
    """Shape (2, n_features): the pitch row, the plunge row."""
    powers: np.ndarray
    """Exponents of ``phi = [pitch lags 1..np, plunge lags 1..nh, flap lags 1..nu]``, shape (n_features, np+nh+nu)."""
    lags: tuple[int, int, int]
    """(np, nh, nu): the lags of pitch, plunge and flap, each >= 1."""
    dt: float

    def __post_init__(self) -> None:
        p, h, u = (int(v) for v in self.lags)
        if min(p, h, u) < 1 or np.shape(self.powers)[1] != p + h + u:
            raise ValueError(f"NARX lags {self.lags} and exponents of shape {np.shape(self.powers)} do not match")
        object.__setattr__(self, "lags", (p, h, u))
        object.__setattr__(self, "_poly", TensorPolynomial.of(np.asarray(self.coefficients, float), self.powers))
        object.__setattr__(self, "n_state", p + h + u - 1)
        object.__setattr__(self, "output_rows", (0, p))

    def step_batch(self, S: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The next lag window of each row of S (K, n) under the flap u (K,), and its Jacobians (K, n, n), (K, n)."""
        p, h, _ = self.lags
        K, n = S.shape
        phi = np.hstack([S[:, :p + h], np.asarray(u, float)[:, None], S[:, p + h:]])
        y = self._poly.values(phi)  # (K, 2)
        dy = self._poly.jacobian(phi)  # (K, 2, n + 1): d y / d phi
        d_state = np.concatenate([dy[:, :, :p + h], dy[:, :, p + h + 1:]], axis=2)  # d y / d s
        nxt = np.hstack([y[:, :1], S[:, :p - 1], y[:, 1:], S[:, p:p + h - 1], phi[:, p + h:-1]])
        A = np.zeros((K, n, n))
        B = np.zeros((K, n))
        A[:, 0], A[:, p] = d_state[:, 0], d_state[:, 1]
        B[:, 0], B[:, p] = dy[:, 0, p + h], dy[:, 1, p + h]
        shift = [(i, i - 1) for i in range(1, p)] + [(i, i - 1) for i in range(p + 1, p + h)] + \
            [(i, i - 1) for i in range(p + h + 1, n)]
        for row, col in shift:
            A[:, row, col] = 1.0
        if n > p + h:
            B[:, p + h] = 1.0  # the flap just applied becomes the window's newest past flap
        return nxt, A, B

    def window(self, outputs: np.ndarray, past_outputs: np.ndarray, past_flaps: np.ndarray) -> np.ndarray:
        """The lag window from the current outputs (pitch deg, plunge mm), the past ones (newest first, rows
        (pitch, plunge)) and the past flaps (deg, newest first)."""
        p, h, u = self.lags
        pitch = np.concatenate([[outputs[0]], past_outputs[:p - 1, 0]])
        plunge = np.concatenate([[outputs[1]], past_outputs[:h - 1, 1]])
        return np.concatenate([pitch, plunge, past_flaps[:u - 1]])

    def initial_state(self, x0: np.ndarray) -> np.ndarray:
        """The lag window at the measured state x0 (SI) with no past seen (see the module docstring)."""
        past_outputs, past_flaps = extrapolated_past(np.asarray(x0, float), self.dt, max(self.lags))
        return self.window(outputs_of(x0), past_outputs, past_flaps)

    def simulate(self, x0: np.ndarray, flap_deg: np.ndarray) -> np.ndarray:
        """Outputs (pitch deg, plunge mm) at samples 1..len(flap), shape (len, 2)."""
        s = self.initial_state(x0)
        out = np.empty((len(flap_deg), 2))
        for k, u in enumerate(np.asarray(flap_deg, float)):
            nxt, _, _ = self.step_batch(s[None, :], np.array([u]))
            s = nxt[0]
            out[k] = s[list(self.output_rows)]
        return out

    def prediction(self, P: np.ndarray) -> "NarxPrediction":
        return NarxPrediction(self, P)


def outputs_of(x: np.ndarray) -> np.ndarray:
    """(pitch deg, plunge mm) of a state (SI)."""
    v = np.asarray(x, float) * STATE_SCALE
    return np.array([v[1], v[0]])


def extrapolated_past(x: np.ndarray, dt: float, lags: int) -> tuple[np.ndarray, np.ndarray]:
    """Past outputs ``y - i dt y'`` (i = 1..lags, rows (pitch deg, plunge mm)) and past flaps 0 from a state."""
    v = np.asarray(x, float) * STATE_SCALE
    i = np.arange(1, lags + 1)[:, None]
    return np.array([v[1], v[0]]) - i * dt * np.array([v[3], v[2]]), np.zeros(lags)


class NarxPrediction(PolynomialFieldPrediction):
    """:class:`NarxModel` as the MPC's prediction (the Gauss-Newton path), with the past the controller saw."""

    def __init__(self, model: NarxModel, P: np.ndarray) -> None:
        super().__init__(model, P)
        self.reset_past(np.zeros(4))

    def reset_past(self, x0: np.ndarray) -> None:
        """Forget the past: after a reset at ``x0`` (SI) it is extrapolated from x0's rates."""
        lags = max(self.model.lags)
        outputs, flaps = extrapolated_past(np.asarray(x0, float), self.model.dt, lags)
        self._outputs = collections.deque(outputs, maxlen=lags)  # newest first
        self._flaps = collections.deque(flaps, maxlen=lags)

    def observe(self, x: np.ndarray, flap: float) -> None:
        """A past sample: the state measured (SI) and the flap (rad) applied over the step after it."""
        self._outputs.appendleft(outputs_of(x))
        self._flaps.appendleft(float(flap) * DEG)

    def prepare(self, x0: np.ndarray) -> MapContext:
        return MapContext(self, self.model.window(outputs_of(x0), np.array(self._outputs), np.array(self._flaps)))


# =========================================================================== the fit (sysidentpy)
def narx_parameters(lags: tuple[int, int, int], degree: int) -> int:
    """The candidate regressors of one output (the constant among them): C(n_phi + degree, degree)."""
    return math.comb(sum(lags) + degree, degree)


def _powers_of(codes: np.ndarray, lags: tuple[int, int, int], output: int) -> np.ndarray:
    """Exponents over phi of sysidentpy's regressor codes (rows) of the model of ``output`` (0 pitch, 1 plunge)."""
    p, h, _ = lags
    own, other = (0, p) if output == 0 else (p, 0)
    out = np.zeros((len(codes), sum(lags)), dtype=int)
    for row, regressor in enumerate(np.atleast_2d(codes)):
        for code in regressor:
            code = int(code)
            if code == 0:
                continue
            kind, lag = divmod(code, 1000)
            column = {OUTPUT_CODE // 1000: own, FLAP_CODE // 1000: p + h, OTHER_CODE // 1000: other}[kind] + lag - 1
            out[row, column] += 1
    return out


def fit_narx(record: Record, dt: float, *, lags: tuple[int, int, int], degree: int,
             terms: int | None) -> NarxModel:
    """Pitch and plunge models by FROLS: ``terms`` regressors each, or (None) as many as minimise the Akaike
    criterion over the first :data:`MAX_TERMS` (sysidentpy's own rule stops at its first local minimum, which on the
    plant's records can be one term)."""
    try:
        # optional dependency (the peers extra)
        from sysidentpy.basis_function import Polynomial
        from sysidentpy.model_structure_selection import FROLS
        from sysidentpy.parameter_estimation import LeastSquares
    except ModuleNotFoundError as exc:
        raise DataError(f"the narx model needs the peers extra ({exc.name} missing): pip install '.[peers]'") from None
    T = record.flap.size
    x = record.states[:T + 1] * STATE_SCALE
    y = np.column_stack([x[:, 1], x[:, 0]])  # pitch deg, plunge mm at samples 0..T
    flap = np.append(np.degrees(record.flap), 0.0)  # flap(k): over step k (the last one never used)
    p, h, u = lags
    rows, coefficients = [], []
    for output, (own, other) in enumerate(((p, h), (h, p))):
        def frols(n_terms: int | None) -> Any:
            model = FROLS(ylag=own, xlag=[list(range(1, u + 1)), list(range(1, other + 1))],
                          estimator=LeastSquares(), basis_function=Polynomial(degree=degree),
                          order_selection=n_terms is None, n_terms=n_terms, info_criteria="aic",
                          n_info_values=min(narx_parameters(lags, degree), MAX_TERMS))
            model.fit(X=np.column_stack([flap, y[:, 1 - output]]), y=y[:, output:output + 1])
            return model

        model = frols(terms)
        if terms is None:  # sysidentpy stops at the criterion's first local minimum; take its global one
            best = int(np.nanargmin(model.info_values)) + 1
            if best != len(model.final_model):
                model = frols(best)
        rows.append(_powers_of(model.final_model, lags, output))
        coefficients.append(np.asarray(model.theta, float).ravel())
    powers = np.unique(np.vstack(rows), axis=0)
    index = {tuple(r): i for i, r in enumerate(powers)}
    C = np.zeros((2, len(powers)))
    for output in range(2):
        for r, c in zip(rows[output], coefficients[output]):
            C[output, index[tuple(r)]] += c
    return NarxModel(C, powers, lags, dt)
