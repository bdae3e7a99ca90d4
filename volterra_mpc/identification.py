"""Volterra kernel identification: excitation design, simulation, least squares, validation.

The pipeline (:func:`identify`) is

1. design training inputs (:func:`design_excitation`: band-limited random
   records, fresh draws per seed),
2. run the simulator on them from rest,
3. expand V1..V3 in a basis (:mod:`volterra_mpc.basis`) and fit all orders
   together by linear least squares; the basis size of each order is chosen
   by the error on held-out draws (a selection set), not by hand; the
   final fit uses training and selection data,
4. V0 from central differences of +-eps initial-condition responses,
5. validation on fresh inputs of several kinds (:data:`VALIDATION_KINDS`),
6. a :class:`~volterra_mpc.kernels.KernelSet` carrying the figures.

:func:`identify_from_records` runs steps 3-4 on arbitrary recorded runs
(flap applied, state), e.g. from a bag, so a model can come from a testbed.

Why two regimes: at 6 m/s the plant has fading memory and long records of
random flap with discrete Laguerre bases work well; at 12.5 m/s (flutter,
limit cycle) nothing fades, so the kernels are identified over a finite
window from many short records from rest, in a finite-support basis
(cubic B-splines), with small amplitudes (larger ones leave the Volterra
regime).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from itertools import combinations_with_replacement, permutations
from typing import Any, Callable, Iterable, Sequence

import numpy as np
from scipy import linalg, signal

from aeroelastic_control.core.actuator import ActuatorLimits
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_sim.integrator import Simulator
from aeroelastic_sim.model import AeroelasticPlant, PlantParameters, check_airspeed, flutter_speed
from volterra_mpc.basis import BASIS_KINDS, BasisSpec, filter_bank
from volterra_mpc.kernels import KernelSet
from volterra_mpc.predictor import predict_sequence

#: Kinds of held-out validation inputs (see :func:`validation_inputs`).
VALIDATION_KINDS = ("draws", "chirp", "step", "ramp")

Progress = Callable[[str], None]


def _quiet(_: str) -> None:
    pass


def _check_float(value: Any, name: str, *, low: float | None = 0.0, inclusive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ConfigError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or (low is not None and (v < low if inclusive else v <= low)):
        raise ConfigError(f"{name} must be finite and {'>=' if inclusive else '>'} {low}, got {value!r}")
    return v


def _check_int(value: Any, name: str, low: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or int(value) < low:
        raise ConfigError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


# ---------------------------------------------------------------------------- configuration
@dataclass(frozen=True)
class ExcitationConfig:
    """Training-input design: records of band-limited random flap.

    Each record is white Gaussian noise through a 4th-order Butterworth
    low-pass at ``bandwidth_hz``, scaled so that its peak is
    ``amplitude * f`` with f drawn uniformly in ``[min_fraction, 1]``:
    several amplitude levels in one training set keep the fit from
    specialising to one input size.
    """

    amplitude: float
    """Peak flap, rad (> 0)."""
    record_steps: int
    """Steps per record (each starts from rest)."""
    n_records: int
    """Number of training records (a further ``selection_records`` are drawn for basis selection)."""
    bandwidth_hz: float = 5.0
    """Low-pass cut-off of the noise, Hz."""
    min_fraction: float = 0.3
    """Smallest per-record peak as a fraction of ``amplitude``, in (0, 1]."""
    selection_records: int = 0
    """Held-out records for choosing the basis size; 0 means n_records // 4 (at least 1)."""
    seed: int = 0
    """Seed of the random draws (validation uses other seeds)."""

    def __post_init__(self) -> None:
        _check_float(self.amplitude, "excitation amplitude (rad)")
        _check_int(self.record_steps, "excitation record_steps", 2)
        _check_int(self.n_records, "excitation n_records")
        _check_float(self.bandwidth_hz, "excitation bandwidth_hz")
        mf = _check_float(self.min_fraction, "excitation min_fraction")
        if mf > 1.0:
            raise ConfigError(f"excitation min_fraction must be in (0, 1], got {self.min_fraction!r}")
        _check_int(self.selection_records, "excitation selection_records", 0)
        _check_int(self.seed, "excitation seed", 0)

    @property
    def n_selection(self) -> int:
        """Number of selection records actually drawn."""
        return self.selection_records or max(1, self.n_records // 4)


@dataclass(frozen=True)
class IdentificationConfig:
    """Everything :func:`identify` needs; see :func:`default_config` for tested values.

    Sizes are candidate lists per order; the one with the smallest held-out
    pitch error (jointly over orders) is kept.
    """

    airspeed: float
    """Free-stream velocity, m/s."""
    order: int
    """Highest Volterra order, 1..3."""
    excitation: ExcitationConfig
    """Training-input design."""
    memory_s: tuple[float, ...]
    """Memory of V0, V1, .. V_order in s (length order + 1)."""
    basis_kind: str = "laguerre"
    """``"laguerre"`` or ``"bspline"`` (see :class:`~volterra_mpc.basis.BasisSpec`)."""
    sizes: tuple[tuple[int, ...], ...] = ((40,),)
    """Candidate basis sizes per order 1..order."""
    poles: tuple[float, ...] = (0.85,)
    """Laguerre pole per order 1..order (ignored for B-splines)."""
    dt: float = 0.01
    """Time step, s."""
    v0_eps: tuple[float, float, float, float] = (1e-4, 1e-3, 1e-3, 1e-2)
    """Initial-condition perturbations for V0 (m, rad, m/s, rad/s)."""
    ridge: float = 1e-10
    """Relative Tikhonov term on the unit-scaled normal equations (only guards rank deficiency)."""
    params: PlantParameters = field(default_factory=PlantParameters)
    """Plant parameters of the simulator."""
    validation_amplitude: float | None = None
    """Peak flap of the validation inputs, rad (None: the training amplitude)."""
    validation_records: int = 4
    """Records per validation kind."""
    validation_steps: int | None = None
    """Steps per validation record (None: the training record length)."""
    fading_memory: bool = True
    """False at a non-fading condition (flutter): records and predictions stay within the window."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "airspeed", check_airspeed(self.airspeed))
        if isinstance(self.order, bool) or not isinstance(self.order, int) or not 1 <= self.order <= 3:
            raise ConfigError(f"order must be 1, 2 or 3, got {self.order!r}")
        if not isinstance(self.excitation, ExcitationConfig):
            raise ConfigError("excitation must be an ExcitationConfig")
        dt = _check_float(self.dt, "dt (s)")
        mem = tuple(self.memory_s)
        if len(mem) != self.order + 1:
            raise ConfigError(f"memory_s needs {self.order + 1} values (V0..V{self.order}) in s, got {mem}")
        steps = []
        for i, m in enumerate(mem):
            m = _check_float(m, f"memory_s[{i}] (V{i}, s)")
            n = int(round(m / dt))
            if n < 4 or not math.isclose(n * dt, m, rel_tol=1e-9, abs_tol=1e-12):
                raise ConfigError(f"memory_s[{i}] = {m} s must be a whole number (>= 4) of dt = {dt} s steps")
            steps.append(n)
        object.__setattr__(self, "memory_s", tuple(float(m) for m in mem))
        if self.basis_kind not in BASIS_KINDS:
            raise ConfigError(f"basis_kind must be one of {BASIS_KINDS}, got {self.basis_kind!r}")
        sizes = tuple(tuple(int(_check_int(s, f"sizes[{i}]")) for s in cand) for i, cand in enumerate(self.sizes))
        if len(sizes) < self.order or any(not c for c in sizes[:self.order]):
            raise ConfigError(f"sizes needs a non-empty candidate list for each order 1..{self.order}")
        object.__setattr__(self, "sizes", sizes[:self.order])
        if self.basis_kind == "laguerre":
            poles = tuple(self.poles)
            if len(poles) < self.order:
                raise ConfigError(f"poles needs one Laguerre pole per order 1..{self.order}, got {poles}")
            for i, p in enumerate(poles[:self.order]):
                p = _check_float(p, f"poles[{i}]")
                if p >= 1.0:
                    raise ConfigError(f"poles[{i}] must be in (0, 1), got {p!r}")
            object.__setattr__(self, "poles", tuple(float(p) for p in poles[:self.order]))
        # Build every candidate basis description now so a bad one fails here, not mid-fit.
        self.candidate_specs()
        eps = tuple(self.v0_eps)
        if len(eps) != 4:
            raise ConfigError(f"v0_eps needs 4 values (m, rad, m/s, rad/s), got {eps}")
        object.__setattr__(self, "v0_eps", tuple(_check_float(e, f"v0_eps[{i}]") for i, e in enumerate(eps)))
        _check_float(self.ridge, "ridge", inclusive=True)
        if not isinstance(self.params, PlantParameters):
            raise ConfigError("params must be PlantParameters")
        if self.validation_amplitude is not None:
            _check_float(self.validation_amplitude, "validation_amplitude (rad)")
        _check_int(self.validation_records, "validation_records")
        if self.validation_steps is not None:
            _check_int(self.validation_steps, "validation_steps", 2)
        if not self.fading_memory and self.excitation.record_steps > max(steps):
            raise ConfigError(f"without fading memory every record must fit the kernel window: record_steps "
                              f"{self.excitation.record_steps} > {max(steps)}")

    @property
    def memory_steps(self) -> tuple[int, ...]:
        """Memory of V0..V_order in steps."""
        return tuple(int(round(m / self.dt)) for m in self.memory_s)

    def candidate_specs(self) -> list[list[BasisSpec]]:
        """Candidate bases per order 1..order."""
        out = []
        for r in range(1, self.order + 1):
            m = self.memory_steps[r]
            pole = self.poles[r - 1] if self.basis_kind == "laguerre" else None
            out.append([BasisSpec(self.basis_kind, s, m, pole) for s in self.sizes[r - 1]])
        return out


def plant_has_fading_memory(plant: AeroelasticPlant, memory_s: float = 4.0, tol: float = 1e-2) -> bool:
    """True when the linearised plant is stable and its slowest mode decays below ``tol`` within ``memory_s``."""
    sigma = float(np.max(np.linalg.eigvals(plant.A).real))
    return sigma < 0.0 and math.exp(sigma * memory_s) < tol


def default_config(airspeed: float, order: int, *, params: PlantParameters | None = None,
                   memory_s: Sequence[float] | None = None, quick: bool = False,
                   seed: int = 0) -> IdentificationConfig:
    """Tested identification settings for this plant at ``airspeed``.

    Fading memory (e.g. 6 m/s): discrete Laguerre bases, memory 4 s for
    V0/V1 and 2 s for V2/V3, 60 000 training samples of band-limited random
    flap up to 10 deg. Otherwise (e.g. 12.5 m/s): cubic B-splines over a
    4 s window for every order, 200 records of 4 s from rest up to 3 deg.

    Parameters
    ----------
    quick:
        About a quarter of the training data and fewer candidates, for tests.
    memory_s:
        Override of the memory per term V0..V_order, s.
    """
    params = params or PlantParameters()
    plant = AeroelasticPlant(airspeed, params)
    if isinstance(order, bool) or not isinstance(order, int) or not 1 <= order <= 3:
        raise ConfigError(f"order must be 1, 2 or 3, got {order!r}")
    fading = plant_has_fading_memory(plant)
    if fading:
        mem = tuple(memory_s) if memory_s is not None else (4.0, 4.0, 2.0, 2.0)[:order + 1]
        exc = ExcitationConfig(amplitude=math.radians(10.0), record_steps=2000,
                               n_records=8 if quick else 30, bandwidth_hz=45.0, seed=seed)
        sizes = ((40, 48), (20, 24), (6, 8)) if not quick else ((48,), (20,), (6,))
        return IdentificationConfig(airspeed, order, exc, mem, "laguerre", sizes[:order], (0.9, 0.9, 0.9)[:order],
                                    params=params, validation_amplitude=math.radians(10.0),
                                    validation_steps=1000, fading_memory=True)
    window = float(memory_s[0]) if memory_s is not None else 4.0
    mem = tuple(memory_s) if memory_s is not None else (window,) * (order + 1)
    steps = int(round(max(mem) / 0.01))
    exc = ExcitationConfig(amplitude=math.radians(3.0), record_steps=steps, n_records=50 if quick else 150,
                           bandwidth_hz=45.0, seed=seed)
    # V2 oscillates at the flutter frequency along both lags: fewer than ~32
    # splines per axis cannot follow it (the selection table shows it).
    sizes = ((40, 50, 60), (32, 40), (8, 10)) if not quick else ((50,), (32,), (8,))
    return IdentificationConfig(airspeed, order, exc, mem, "bspline", sizes[:order], (),
                                params=params, validation_amplitude=math.radians(2.5),
                                validation_steps=steps, fading_memory=False)


# ---------------------------------------------------------------------------- inputs
def _bandlimited(rng: np.random.Generator, steps: int, bandwidth_hz: float, dt: float) -> np.ndarray:
    nyquist = 0.5 / dt
    wn = min(bandwidth_hz / nyquist, 0.99)
    sos = signal.butter(4, wn, output="sos")
    # A filter warm-up so that the record does not start with the filter's own transient.
    warm = 200
    x = signal.sosfilt(sos, rng.standard_normal(steps + warm))[warm:]
    peak = float(np.max(np.abs(x)))
    return x / peak if peak > 0 else x


def design_excitation(config: ExcitationConfig, dt: float, *, seed: int | None = None,
                      n_records: int | None = None) -> list[np.ndarray]:
    """Training (or fresh) flap records, rad, each of ``config.record_steps`` steps.

    Parameters
    ----------
    seed:
        Overrides ``config.seed`` (fresh draws of the same process).
    n_records:
        Overrides ``config.n_records``.
    """
    rng = np.random.default_rng(config.seed if seed is None else seed)
    count = config.n_records if n_records is None else n_records
    out = []
    for _ in range(count):
        frac = rng.uniform(config.min_fraction, 1.0)
        out.append(config.amplitude * frac * _bandlimited(rng, config.record_steps, config.bandwidth_hz, dt))
    return out


def validation_inputs(kind: str, *, amplitude: float, steps: int, dt: float, n_records: int,
                      seed: int, excitation: ExcitationConfig | None = None) -> list[np.ndarray]:
    """Held-out flap records (rad) of one kind, each ``steps`` long, from rest.

    Kinds
    -----
    ``draws``
        New draws of the training process (``excitation``, amplitude rescaled).
    ``chirp``
        Linear sweep 0.1 -> 5 Hz over the record, peak between a third of
        and the full ``amplitude``, random phase and sign.
    ``step``
        Steps to levels drawn in [-amplitude, amplitude] (at least a quarter
        of it in size): one step at a random time in the first fifth of a
        window-length record, a staircase of 2-4 s holds in longer ones.
    ``ramp``
        Trapezoids: ramp to a random level over 0.3-2 s, hold, ramp back.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(steps) * dt
    duration = steps * dt
    out: list[np.ndarray] = []
    if kind == "draws":
        if excitation is None:
            raise ConfigError("validation kind 'draws' needs the excitation config")
        exc = replace(excitation, amplitude=amplitude, record_steps=steps)
        return design_excitation(exc, dt, seed=seed, n_records=n_records)
    for i in range(n_records):
        level = amplitude * (1.0 / 3.0 + (2.0 / 3.0) * (i + 0.5) / n_records) * rng.choice([-1.0, 1.0])
        if kind == "chirp":
            f0, f1 = 0.1, 5.0
            phase = 2 * math.pi * (f0 * t + 0.5 * (f1 - f0) / duration * t * t) + rng.uniform(0, 2 * math.pi)
            out.append(level * np.sin(phase))
        elif kind == "step":
            u = np.zeros(steps)
            if duration <= 5.0:
                start = int(rng.uniform(0.0, 0.2) * steps)
                u[start:] = level
            else:
                j = int(rng.uniform(0.2, 1.0) / dt)
                while j < steps:
                    hold = int(rng.uniform(2.0, 4.0) / dt)
                    mag = rng.uniform(0.25, 1.0) * amplitude * rng.choice([-1.0, 1.0])
                    u[j:j + hold] = mag
                    j += hold
            out.append(u)
        elif kind == "ramp":
            rise = int(rng.uniform(0.3, 2.0) / dt)
            start = int(rng.uniform(0.0, 0.1) * steps)
            hold = max(int(0.35 * steps) - rise, 0)
            u = np.zeros(steps)
            up = np.linspace(0.0, level, rise + 1)[1:]
            seg = np.concatenate([up, np.full(hold, level), up[::-1]])
            seg = seg[:steps - start]
            u[start:start + seg.size] = seg
            out.append(u)
        else:
            raise ConfigError(f"validation kind must be one of {VALIDATION_KINDS}, got {kind!r}")
    return out


def simulate_records(plant: AeroelasticPlant, flaps: Iterable[np.ndarray], dt: float,
                     x0: Sequence[float] = (0.0, 0.0, 0.0, 0.0)) -> list[tuple[np.ndarray, np.ndarray]]:
    """Run the simulator (no flap limit) on each flap record from ``x0``: list of (applied flap, states).

    Raises
    ------
    ConfigError
        If the open-loop plant diverges on a record (see :func:`divergence_message`).
    """
    sim = Simulator(plant, dt=dt, limits=ActuatorLimits(math.inf), initial_state=x0)
    out = []
    for u in flaps:
        sim.reset()
        try:
            states, applied = sim.simulate(np.asarray(u, dtype=float))
        except RuntimeError:
            if not sim.diverged:
                raise
            raise ConfigError(divergence_message(plant, sim.diverged_at_s, sim.pitch_stop_deg)) from None
        out.append((applied, states))
    return out


def divergence_message(plant: AeroelasticPlant, at_s: float | None, pitch_stop_deg: float) -> str:
    """Why open-loop identification cannot go on when a training or validation record diverged."""
    at = f" at t = {at_s:g} s" if at_s is not None else ""
    what = (f"airspeed {plant.airspeed:g} m/s: the open-loop plant diverges (|pitch| beyond {pitch_stop_deg:g} deg "
            f"or not finite{at} of a record from rest)")
    try:
        u_f = flutter_speed(plant.params)
    except Exception:  # noqa: BLE001 - the message must not fail for want of a flutter speed
        u_f = math.nan
    if math.isfinite(u_f) and plant.airspeed > u_f:
        return (f"{what}; above the flutter speed ({u_f:.2f} m/s for these parameters) open-loop identification "
                "cannot work: closed-loop identification (--closed-loop, not available yet) is needed")
    return f"{what}; lower the excitation amplitude"


def nmse(predicted: np.ndarray, true: np.ndarray) -> float:
    """Normalised mean squared error: sum (predicted - true)^2 / sum true^2."""
    p = np.asarray(predicted, dtype=float)
    t = np.asarray(true, dtype=float)
    den = float(np.sum(t * t))
    if den == 0.0:
        raise ConfigError("NMSE undefined: the true signal is identically zero")
    return float(np.sum((p - t) ** 2)) / den


# ---------------------------------------------------------------------------- zero-order kernels
def v0_central_differences(plant: AeroelasticPlant, memory_steps: int, dt: float,
                           eps: Sequence[float]) -> np.ndarray:
    """V0 (2, M0 + 1, 4) from free responses to +-eps[s] in each state s (central differences).

    Central differences cancel the even-order terms of the free response, so
    the result is the linear free response to O(eps^2) (not literal unit
    initial conditions, which would leave the Volterra regime).
    """
    v0 = np.zeros((2, memory_steps + 1, 4))
    zeros = np.zeros(memory_steps)
    for s in range(4):
        resp = []
        for sign in (1.0, -1.0):
            x0 = np.zeros(4)
            x0[s] = sign * eps[s]
            states = simulate_records(plant, [zeros], dt, x0)[0][1]
            resp.append(states[:, [1, 0]].T)  # (pitch, plunge) x (M0 + 1)
        v0[:, :, s] = (resp[0] - resp[1]) / (2.0 * eps[s])
    return v0


# ---------------------------------------------------------------------------- least squares
def _product_indices(order: int, size: int) -> np.ndarray:
    """Index tuples (i <= j <= ..) of the distinct order-``order`` products of ``size`` functions."""
    return np.array(list(combinations_with_replacement(range(size), order)), dtype=int).reshape(-1, order)


def _products(order: int, z: np.ndarray, idx: np.ndarray) -> np.ndarray:
    out = z[:, idx[:, 0]].copy()
    for col in range(1, order):
        out *= z[:, idx[:, col]]
    return out


def _symmetric(order: int, size: int, idx: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Symmetric coefficient array whose full sum equals sum theta * distinct products."""
    c = np.zeros((size,) * order)
    for t, ind in zip(theta, idx):
        perms = set(permutations(tuple(ind)))
        for p in perms:
            c[p] = t / len(perms)
    return c


@dataclass
class _Group:
    """Regressor columns of one (order, basis) pair."""

    order: int
    spec: BasisSpec
    idx: np.ndarray
    matrix: np.ndarray


@dataclass
class _Normal:
    """Accumulated normal equations for one set of rows."""

    gram: np.ndarray
    rhs: np.ndarray  # (ncols, 2)
    yy: np.ndarray  # (2,)
    rows: int = 0


@dataclass(frozen=True)
class FitRecord:
    """One stretch of data for the kernel fit: flap and outputs, from rest (known zero past)."""

    flap: np.ndarray
    """Flap u[0..n-1], rad."""
    outputs: np.ndarray
    """Shape (n + 1, 2): pitch rad, plunge m at samples 0..n (any V0 part already removed)."""
    first_row: int = 1
    """First sample used in the fit (rows before it are warm-up)."""


class _Design:
    """Regressor groups of every candidate basis, with their normal equations."""

    def __init__(self, candidates: list[list[BasisSpec]]) -> None:
        self.groups: list[_Group] = []
        # For Laguerre the smaller sizes are prefixes of the larger: compute the
        # largest once and select columns, instead of a group per size.
        self.choices: list[list[tuple[BasisSpec, int, np.ndarray]]] = []
        for r, specs in enumerate(candidates, start=1):
            opts = []
            if specs[0].kind == "laguerre":
                big = max(specs, key=lambda s: s.size)
                g = len(self.groups)
                idx = _product_indices(r, big.size)
                self.groups.append(_Group(r, big, idx, big.matrix()))
                for s in specs:
                    opts.append((s, g, np.flatnonzero(np.all(idx < s.size, axis=1))))
            else:
                for s in specs:
                    g = len(self.groups)
                    idx = _product_indices(r, s.size)
                    self.groups.append(_Group(r, s, idx, s.matrix()))
                    opts.append((s, g, np.arange(len(idx))))
            self.choices.append(opts)
        self.offsets = np.cumsum([0] + [len(g.idx) for g in self.groups])
        self.ncols = int(self.offsets[-1])

    def rows(self, rec: FitRecord) -> tuple[np.ndarray, np.ndarray]:
        blocks = []
        for g in self.groups:
            z = filter_bank(rec.flap, g.matrix)[rec.first_row:]
            blocks.append(_products(g.order, z, g.idx))
        return np.hstack(blocks), rec.outputs[rec.first_row:]

    def normal(self, records: Sequence[FitRecord]) -> _Normal:
        n = _Normal(np.zeros((self.ncols, self.ncols)), np.zeros((self.ncols, 2)), np.zeros(2))
        for rec in records:
            X, Y = self.rows(rec)
            n.gram += X.T @ X
            n.rhs += X.T @ Y
            n.yy += np.sum(Y * Y, axis=0)
            n.rows += X.shape[0]
        return n

    def columns(self, choice: Sequence[int]) -> np.ndarray:
        cols = []
        for r, c in enumerate(choice):
            _, g, sub = self.choices[r][c]
            cols.append(self.offsets[g] + sub)
        return np.concatenate(cols)


def _solve(normal: _Normal, cols: np.ndarray, ridge: float) -> np.ndarray:
    G = normal.gram[np.ix_(cols, cols)]
    scale = np.sqrt(np.maximum(np.diag(G), 1e-300))
    Gs = G / np.outer(scale, scale)
    b = normal.rhs[cols] / scale[:, None]
    Gs[np.diag_indices_from(Gs)] += ridge
    try:
        theta = linalg.solve(Gs, b, assume_a="pos")
    except (linalg.LinAlgError, ValueError):
        theta = linalg.lstsq(Gs, b)[0]
    return theta / scale[:, None]


def _sse(normal: _Normal, cols: np.ndarray, theta: np.ndarray) -> np.ndarray:
    G = normal.gram[np.ix_(cols, cols)]
    b = normal.rhs[cols]
    return np.einsum("io,ij,jo->o", theta, G, theta) - 2.0 * np.sum(theta * b, axis=0) + normal.yy


@dataclass(frozen=True)
class FitResult:
    """Chosen bases and coefficients, and the basis-selection table."""

    specs: tuple[BasisSpec, ...]
    coefficients: tuple[np.ndarray, ...]
    selection: list[dict[str, Any]]
    training_rows: int
    selection_rows: int


def fit_kernels(train: Sequence[FitRecord], select: Sequence[FitRecord], candidates: list[list[BasisSpec]],
                *, ridge: float = 1e-10, progress: Progress = _quiet) -> FitResult:
    """Least-squares fit of V1..V_order over every candidate basis combination.

    The combination with the least pitch error on ``select`` wins; it is
    then refitted on ``train`` and ``select`` together.
    """
    if not train:
        raise ConfigError("no training data for the kernel fit")
    design = _Design(candidates)
    progress(f"  building {design.ncols} regressor columns over {len(train) + len(select)} records")
    n_train = design.normal(train)
    n_sel = design.normal(select) if select else None
    table = []
    best: tuple[float, tuple[int, ...]] | None = None
    grid = np.indices([len(c) for c in design.choices]).reshape(len(design.choices), -1).T
    for choice in grid:
        cols = design.columns(choice)
        if len(cols) >= n_train.rows:
            continue
        theta = _solve(n_train, cols, ridge)
        if n_sel is not None:
            err = _sse(n_sel, cols, theta) / n_sel.yy
        else:
            err = _sse(n_train, cols, theta) / n_train.yy
        sizes = [design.choices[r][c][0].size for r, c in enumerate(choice)]
        table.append({"sizes": sizes, "selection_nmse_pitch": float(err[0]), "selection_nmse_plunge": float(err[1])})
        if best is None or err[0] < best[0]:
            best = (float(err[0]), tuple(int(c) for c in choice))
    if best is None:
        raise ConfigError("too few data rows for any candidate basis size")
    choice = best[1]
    cols = design.columns(choice)
    total = n_train if n_sel is None else _Normal(n_train.gram + n_sel.gram, n_train.rhs + n_sel.rhs,
                                                  n_train.yy + n_sel.yy, n_train.rows + n_sel.rows)
    theta = _solve(total, cols, ridge)
    specs = []
    coeffs = []
    start = 0
    for r, c in enumerate(choice, start=1):
        spec, _, _ = design.choices[r - 1][c]
        idx = _product_indices(r, spec.size)
        part = theta[start:start + len(idx)]
        start += len(idx)
        coeffs.append(np.stack([part[:, 0], part[:, 1]]) if r == 1 else
                      np.stack([_symmetric(r, spec.size, idx, part[:, o]) for o in range(2)]))
        specs.append(spec)
    progress(f"  chosen basis sizes {[s.size for s in specs]} (selection pitch NMSE {best[0]:.3e})")
    return FitResult(tuple(specs), tuple(coeffs), table, n_train.rows, n_sel.rows if n_sel else 0)


# ---------------------------------------------------------------------------- validation
def validate_by_order(kernels: KernelSet, plant: AeroelasticPlant, *, amplitude: float, steps: int,
                      n_records: int = 4, seed: int = 1000, kinds: Sequence[str] = VALIDATION_KINDS,
                      orders: Sequence[int] | None = None, excitation: ExcitationConfig | None = None
                      ) -> dict[int, dict[str, dict[str, float]]]:
    """Held-out figures per order (terms up to that order of ``kernels``) and input kind, from rest.

    Each kind draws its inputs with its own seed derived from ``seed``;
    training uses the excitation's seed, so they differ when the seeds do.
    The simulator runs once per input; every order is predicted on it.

    Returns
    -------
    dict
        ``{order: {kind: {"nmse", "nmse_plunge", "max_error_deg", ...}}}``;
        ``nmse`` is of pitch (sum squared error / sum squared true pitch).
    """
    orders = list(orders) if orders is not None else list(range(1, kernels.order + 1))
    out: dict[int, dict[str, dict[str, float]]] = {r: {} for r in orders}
    for i, kind in enumerate(kinds):
        flaps = validation_inputs(kind, amplitude=amplitude, steps=steps, dt=kernels.dt, n_records=n_records,
                                  seed=seed + 17 * i, excitation=excitation)
        recs = simulate_records(plant, flaps, kernels.dt)
        for r in orders:
            num = den = num_h = den_h = 0.0
            worst = 0.0
            for u, states in recs:
                pitch, plunge = predict_sequence(kernels, None, u, order=r)
                e = pitch - states[:, 1]
                num += float(e @ e)
                den += float(states[:, 1] @ states[:, 1])
                eh = plunge - states[:, 0]
                num_h += float(eh @ eh)
                den_h += float(states[:, 0] @ states[:, 0])
                worst = max(worst, float(np.max(np.abs(e))))
            out[r][kind] = {"nmse": num / den, "nmse_plunge": num_h / den_h, "max_error_deg": math.degrees(worst),
                            "records": n_records, "steps": steps, "amplitude_deg": math.degrees(amplitude)}
    return out


def validate(kernels: KernelSet, plant: AeroelasticPlant, *, amplitude: float, steps: int, n_records: int = 4,
             seed: int = 1000, kinds: Sequence[str] = VALIDATION_KINDS, order: int | None = None,
             excitation: ExcitationConfig | None = None) -> dict[str, dict[str, float]]:
    """Held-out pitch NMSE and max error (deg) per input kind, using terms up to ``order`` (default all)."""
    r = order or kernels.order
    return validate_by_order(kernels, plant, amplitude=amplitude, steps=steps, n_records=n_records, seed=seed,
                             kinds=kinds, orders=[r], excitation=excitation)[r]


# ---------------------------------------------------------------------------- pipelines
@dataclass(frozen=True)
class IdentificationResult:
    """A kernel set with the report of how it was obtained."""

    kernels: KernelSet
    report: dict[str, Any]


def _records_at_rest(recs: Sequence[tuple[np.ndarray, np.ndarray]]) -> list[FitRecord]:
    return [FitRecord(np.asarray(u, float), np.asarray(s, float)[:, [1, 0]]) for u, s in recs]


def identify(config: IdentificationConfig, *, progress: Progress = _quiet, validate_kinds: Sequence[str] =
             VALIDATION_KINDS, validation_seed: int = 10_000) -> IdentificationResult:
    """Design inputs, simulate, fit, validate: the full pipeline (module docstring).

    Returns
    -------
    IdentificationResult
        ``kernels.validation`` holds the held-out figures per kind and
        ``report`` the basis-selection table and timings.
    """
    t_start = time.perf_counter()
    plant = AeroelasticPlant(config.airspeed, config.params)
    exc = config.excitation
    progress(f"identify: U = {config.airspeed:g} m/s, order {config.order}, {exc.n_records} x {exc.record_steps} "
             f"training steps, peak {math.degrees(exc.amplitude):.3g} deg, {config.basis_kind} basis")
    flaps = design_excitation(exc, config.dt)
    sel_flaps = design_excitation(exc, config.dt, seed=exc.seed + 7919, n_records=exc.n_selection)
    progress(f"  simulating {len(flaps) + len(sel_flaps)} records")
    train = _records_at_rest(simulate_records(plant, flaps, config.dt))
    select = _records_at_rest(simulate_records(plant, sel_flaps, config.dt))
    t_sim = time.perf_counter()
    fit = fit_kernels(train, select, config.candidate_specs(), ridge=config.ridge, progress=progress)
    t_fit = time.perf_counter()
    progress("  V0 from +-eps initial-condition responses")
    v0 = v0_central_differences(plant, config.memory_steps[0], config.dt, config.v0_eps)
    kernels = _assemble(config, fit, v0, source="simulator")
    amplitude = config.validation_amplitude or exc.amplitude
    steps = config.validation_steps or exc.record_steps
    progress(f"  validating on held-out inputs ({', '.join(validate_kinds)}), peak {math.degrees(amplitude):.3g} deg")
    by_order = validate_by_order(kernels, plant, amplitude=amplitude, steps=steps,
                                 n_records=config.validation_records, seed=validation_seed, kinds=validate_kinds,
                                 excitation=exc)
    figures = by_order[config.order]
    for r, table in by_order.items():
        for kind, f in table.items():
            progress(f"    terms up to order {r}: {kind:6s} pitch NMSE {f['nmse']:.3e}  "
                     f"max error {f['max_error_deg']:.3g} deg")
    t_end = time.perf_counter()
    timings = {"simulate_s": t_sim - t_start, "fit_s": t_fit - t_sim, "total_s": t_end - t_start}
    kernels = replace(kernels, validation={"held_out": figures, "basis_selection": fit.selection,
                                           "validation_seed": validation_seed})
    report = {"config": _config_summary(config), "held_out": figures,
              "held_out_by_order": {str(r): t for r, t in by_order.items()}, "basis_selection": fit.selection,
              "chosen_sizes": [s.size for s in fit.specs], "timings": timings,
              "training_rows": fit.training_rows, "selection_rows": fit.selection_rows}
    return IdentificationResult(kernels, report)


def _config_summary(config: IdentificationConfig) -> dict[str, Any]:
    exc = config.excitation
    return {"airspeed_m_s": config.airspeed, "order": config.order, "dt_s": config.dt,
            "memory_s": list(config.memory_s), "basis_kind": config.basis_kind,
            "candidate_sizes": [list(s) for s in config.sizes], "poles": list(config.poles),
            "excitation": {"amplitude_deg": math.degrees(exc.amplitude), "record_steps": exc.record_steps,
                           "n_records": exc.n_records, "selection_records": exc.n_selection,
                           "bandwidth_hz": exc.bandwidth_hz, "min_fraction": exc.min_fraction, "seed": exc.seed},
            "v0_eps": list(config.v0_eps)}


def _assemble(config: IdentificationConfig, fit: FitResult, v0: np.ndarray, source: str) -> KernelSet:
    return KernelSet(
        airspeed=config.airspeed, dt=config.dt, v0=v0,
        bases=tuple(s.matrix() for s in fit.specs), basis_specs=fit.specs, coefficients=fit.coefficients,
        training_amplitude=config.excitation.amplitude, fading_memory=config.fading_memory,
        info={"source": source, "identification": _config_summary(config),
              "plant_params": {"k_alpha": list(config.params.k_alpha)},
              "training_rows": fit.training_rows, "selection_rows": fit.selection_rows})


def identify_from_records(records: Sequence[tuple[np.ndarray, np.ndarray]], config: IdentificationConfig, *,
                          v0: np.ndarray | KernelSet | None = None, selection_fraction: float = 0.2,
                          rest_tol: float = 1e-12, progress: Progress = _quiet) -> KernelSet:
    """Kernels from recorded runs: each record is (flap applied, states).

    Parameters
    ----------
    records:
        Pairs ``(flap, states)``: flap applied over each step, shape (n,),
        rad, and the states at the step boundaries, shape (n + 1, 4), SI
        ``[h, alpha, hdot, alphadot]``, sampled at ``config.dt``.
    config:
        Bases, memories, candidate sizes, dt and airspeed (its excitation
        is only used for the recorded training amplitude metadata).
    v0:
        Zero-order kernels to use, shape (2, M0 + 1, 4), or a kernel set to
        take them from; None fits them from the records that start away
        from rest (see Notes).
    selection_fraction:
        Share of the kernel-fit records (or, with fewer than 5 records, of
        each record's samples, the latest ones) held out to choose the
        basis size.
    rest_tol:
        A record whose initial state has max |x0| <= rest_tol starts at rest.

    Notes
    -----
    Records starting at rest (zero flap history) feed the kernel fit with
    every sample. Records starting away from rest only feed it after the V0
    memory (fading memory only; without fading memory they are not used
    for the kernels). V0 is then fitted, sample by sample, to what the
    kernels leave unexplained in the first M0 samples of those records, by
    least squares over their initial states; they must span all four state
    directions. Free-decay records from small symmetric deflections
    (+-eps in each state) make this the central difference of
    :func:`v0_central_differences`.
    """
    if not isinstance(config, IdentificationConfig):
        raise ConfigError("config must be an IdentificationConfig")
    if not isinstance(records, (list, tuple)) or not records:
        raise ConfigError("records must be a non-empty list of (flap, states) pairs")
    frac = _check_float(selection_fraction, "selection_fraction", inclusive=True)
    if frac >= 1.0:
        raise ConfigError(f"selection_fraction must be in [0, 1), got {selection_fraction!r}")
    m0 = config.memory_steps[0]
    rest: list[FitRecord] = []
    moving: list[tuple[np.ndarray, np.ndarray]] = []
    for i, rec in enumerate(records):
        try:
            flap, states = rec
        except (TypeError, ValueError):
            raise ConfigError(f"records[{i}] must be a (flap, states) pair") from None
        u = np.asarray(flap, dtype=float)
        x = np.asarray(states, dtype=float)
        if u.ndim != 1 or x.ndim != 2 or x.shape != (u.size + 1, 4):
            raise ConfigError(f"records[{i}]: flap must have shape (n,) and states (n+1, 4), got {u.shape} and "
                              f"{x.shape}")
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(x))):
            raise ConfigError(f"records[{i}]: non-finite values")
        if not config.fading_memory and u.size > max(config.memory_steps):
            raise ConfigError(f"records[{i}]: {u.size} steps exceed the {max(config.memory_steps)}-step window "
                              "of a non-fading identification; cut it into records from rest")
        if np.max(np.abs(x[0])) <= rest_tol:
            rest.append(FitRecord(u, x[:, [1, 0]]))
        else:
            moving.append((u, x))
    kernel_recs = list(rest)
    if config.fading_memory:
        for u, x in moving:
            if u.size > m0 + 10:
                kernel_recs.append(FitRecord(u, x[:, [1, 0]], first_row=m0 + 1))
    kernel_recs = [r for r in kernel_recs if r.flap.size >= r.first_row and np.any(r.flap != 0.0)]
    if not kernel_recs:
        raise ConfigError("no record carries flap excitation usable for the kernel fit (records from rest, "
                          "or longer than the V0 memory with fading memory)")
    if len(kernel_recs) >= 5:
        n_sel = int(round(frac * len(kernel_recs)))
        train, select = kernel_recs[:len(kernel_recs) - n_sel], kernel_recs[len(kernel_recs) - n_sel:]
    else:
        train, select = [], []
        for r in kernel_recs:
            n = r.flap.size
            cut = max(r.first_row + 1, int(round((1.0 - frac) * n)))
            train.append(FitRecord(r.flap[:cut], r.outputs[:cut + 1], r.first_row))
            if frac > 0 and cut < n:
                select.append(FitRecord(r.flap, r.outputs, cut + 1))
    progress(f"identify_from_records: {len(train)} training and {len(select)} selection stretches")
    fit = fit_kernels(train, select, config.candidate_specs(), ridge=config.ridge, progress=progress)
    provisional = _assemble(config, fit, np.zeros((2, m0 + 1, 4)), source="records")
    if v0 is None:
        v0_arr = _fit_v0(provisional, moving, m0)
    elif isinstance(v0, KernelSet):
        v0.check_compatible(dt=config.dt, airspeed=config.airspeed, source="v0 kernel set")
        v0_arr = np.array(v0.v0)
    else:
        v0_arr = np.asarray(v0, dtype=float)
    return replace(provisional, v0=v0_arr)


def _fit_v0(kernels: KernelSet, moving: Sequence[tuple[np.ndarray, np.ndarray]], m0: int) -> np.ndarray:
    usable = [(u, x) for u, x in moving if u.size >= m0]
    if not usable:
        raise ConfigError(f"V0 needs records starting away from rest, at least {m0} steps long (free responses "
                          "to small deflections of each state), or pass v0=")
    X0 = np.array([x[0] for _, x in usable])  # (records, 4)
    # Scale state columns so the rank test does not mix metres with rad/s.
    scale = np.max(np.abs(X0), axis=0)
    scale[scale == 0.0] = 1.0
    sv = np.linalg.svd(X0 / scale, compute_uv=False)
    rank = int(np.sum(sv > 1e-8 * sv[0]))
    if rank < 4:
        raise ConfigError(f"the initial states of the {len(usable)} records away from rest span only {rank} of the "
                          "4 state directions; add free responses from plunge, pitch, plunge-rate and pitch-rate "
                          "deflections, or pass v0=")
    resid = np.empty((len(usable), 2, m0 + 1))
    for i, (u, x) in enumerate(usable):
        pitch, plunge = predict_sequence(kernels, None, u[:m0])
        resid[i, 0] = x[:m0 + 1, 1] - pitch
        resid[i, 1] = x[:m0 + 1, 0] - plunge
    # One least-squares problem per output and sample; all share the same matrix.
    sol = np.linalg.lstsq(X0 / scale, resid.reshape(len(usable), -1), rcond=None)[0]  # (4, 2 (m0+1))
    return (sol / scale[:, None]).reshape(4, 2, m0 + 1).transpose(1, 2, 0)
