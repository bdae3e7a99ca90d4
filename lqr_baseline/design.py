"""LQR gain design for the pitch-plunge plant (thesis §2.3, §4.1, §4.3).

Three designs, all for the linearised plant ``x' = A x + B beta`` with the SI
state ``x = [h, alpha, hdot, alphadot]`` (m, rad, m/s, rad/s) and the flap
``beta`` in rad, giving the law ``beta = -K x``:

* ``continuous``: infinite-horizon LQR, the stabilising solution of the
  continuous algebraic Riccati equation (CARE, thesis Eq. 2.18).
* ``discrete``: infinite-horizon LQR of the zero-order-hold discretisation
  at the control step (DARE), MATLAB's ``dlqr`` applied to ``c2d(sys, dt)``
  with the same Q and R; the thesis's LQR on the nonlinear plant is of this kind.
* ``fixed_horizon``: the Riccati differential equation (RDE) integrated
  backward over a finite horizon (thesis §4.3, the "LQR-based MPC"); the
  receding-horizon gain is the gain at the start of the horizon.

Weights: the thesis never states units. The documented convention (see
docs/reproduction.md) is Bryson's rule in degrees:

* method 1 (Eq. 2.14): ``Q = diag(1/h_max^2, 1/alpha_max^2, 1/hdot_max^2,
  1/alphadot_max^2)`` with plunge in m, plunge rate in m/s, pitch in deg and
  pitch rate in deg/s;
* method 2 (Eq. 2.15): only the pitch entry, ``1/alpha_max^2`` (positive
  semi-definite);
* ``R = 1/R_pitch^2`` with ``R_pitch`` the allowed flap deflection in deg.

Because those weights apply to angles in degrees, they are converted here to
the SI state (``Q_SI = T Q_deg T`` with ``T = diag(1, 180/pi, 1, 180/pi)``,
``R_SI = (180/pi)^2 R_deg``), so the cost is the same number and every gain
returned applies to the SI state with the flap in rad. Plain ``Q``/``R``
matrices passed directly are taken as SI weights.

Every user mistake raises :class:`ConfigError` naming the parameter.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal, Sequence

import numpy as np
import scipy.linalg

# scipy.integrate (the Riccati differential equations only) is imported where it is used: it takes about
# 0.25 s to import, and every node that reads a scenario imports this module (to check LQR options).

from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.units import DEG
from aeroelastic_control.core.validation import positive
from aeroelastic_sim.model import zoh as plant_zoh

DesignKind = Literal["continuous", "discrete", "fixed_horizon"]
DESIGN_KINDS: tuple[str, ...] = ("continuous", "discrete", "fixed_horizon")

#: Thesis §4.3 horizon, s.
DEFAULT_HORIZON_S = 4.0

# State components as the scenario's qmax keys name them, with the factor that
# converts one SI unit of the component into the unit its qmax is given in.
QMAX_KEYS: tuple[str, ...] = ("plunge", "pitch_deg", "plunge_rate", "pitch_rate_deg_s")
_TO_QMAX_UNIT = np.array([1.0, DEG, 1.0, DEG])

# A pair is treated as (not) stabilisable by a rank test with this relative
# tolerance on the singular values of [A - lambda I, B]; it separates
# structurally uncontrollable modes (sigma ~ 1e-16 relative) from weakly
# controllable ones with many orders of margin.
_RANK_RTOL = 1e-9
# Eigenvalues within this distance of the stability boundary (relative to
# ||A||) count as on it, for the stabilisability and detectability tests.
_BOUNDARY_TOL = 1e-9


# --------------------------------------------------------------------------- weights
@dataclass(frozen=True)
class QMax:
    """Largest allowed excursion of each state (Bryson's rule, thesis Eq. 2.14).

    Attributes
    ----------
    plunge:
        Plunge h, m.
    pitch_deg:
        Pitch alpha, deg.
    plunge_rate:
        Plunge rate hdot, m/s.
    pitch_rate_deg_s:
        Pitch rate alphadot, deg/s.

    Every value must be finite and > 0 (a zero would be an infinite weight).
    """

    plunge: float = 1.0
    pitch_deg: float = 1.0
    plunge_rate: float = 1.0
    pitch_rate_deg_s: float = 1.0
    path: str = field(default="qmax", compare=False, repr=False)
    """Dotted option path for error messages."""

    def __post_init__(self) -> None:
        for key in QMAX_KEYS:
            object.__setattr__(self, key, positive(getattr(self, key), f"{self.path}.{key}"))

    def as_array(self) -> np.ndarray:
        """``[plunge, pitch_deg, plunge_rate, pitch_rate_deg_s]`` as floats."""
        return np.array([getattr(self, k) for k in QMAX_KEYS], dtype=float)


def q_method1(qmax: QMax) -> np.ndarray:
    """SI state weight of thesis method 1: Bryson's rule on all four states.

    ``Q_deg = diag(1/qmax^2)`` in (m, deg, m/s, deg/s), converted to the SI
    state: entry i becomes ``(c_i / qmax_i)^2`` with ``c = (1, 180/pi, 1, 180/pi)``.
    """
    return np.diag((_TO_QMAX_UNIT / qmax.as_array()) ** 2)


def q_method2(pitch_deg: float, *, name: str = "qmax.pitch_deg") -> np.ndarray:
    """SI state weight of thesis method 2: pitch only, positive semi-definite (Eq. 2.15)."""
    q = np.zeros((4, 4))
    q[1, 1] = (DEG / positive(pitch_deg, name)) ** 2
    return q


def r_from_pitch_deg(r_pitch_deg: float, *, name: str = "r_pitch_deg") -> np.ndarray:
    """SI flap weight ``(180/pi)^2 / R_pitch^2`` (1x1) for an allowed deflection in deg."""
    return np.array([[(DEG / positive(r_pitch_deg, name)) ** 2]])


def bryson_weights(q_method: int, qmax: QMax, r_pitch_deg: float, *, path: str = "") -> tuple[np.ndarray, np.ndarray]:
    """SI ``(Q, R)`` for thesis method ``q_method`` (1 or 2) and ``R_pitch`` in deg.

    Method 2 uses only ``qmax.pitch_deg``.
    """
    prefix = f"{path}." if path else ""
    if isinstance(q_method, bool) or q_method not in (1, 2):
        raise ConfigError(f"{prefix}q_method must be 1 or 2, got {q_method!r}")
    q = q_method1(qmax) if q_method == 1 else q_method2(qmax.pitch_deg, name=f"{qmax.path}.pitch_deg")
    return q, r_from_pitch_deg(r_pitch_deg, name=f"{prefix}r_pitch_deg")


# --------------------------------------------------------------------------- validation
def as_matrix(value: Any, name: str, shape: tuple[int, int] | None = None) -> np.ndarray:
    """``value`` as a finite 2-D float array (a scalar becomes 1x1), optionally of ``shape``."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a matrix of numbers, got {value!r}") from None
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    if arr.ndim != 2:
        raise ConfigError(f"{name} must be a 2-D matrix, got an array of {arr.ndim} dimensions")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} must be finite")
    if shape is not None and arr.shape != shape:
        raise ConfigError(f"{name} must be {shape[0]}x{shape[1]}, got {arr.shape[0]}x{arr.shape[1]}")
    return arr


def check_system(A: Any, B: Any) -> tuple[np.ndarray, np.ndarray]:
    """Validate ``A`` (n x n) and ``B`` (n x m) and return them as float arrays."""
    a = as_matrix(A, "A")
    if a.shape[0] != a.shape[1]:
        raise ConfigError(f"A must be square, got {a.shape[0]}x{a.shape[1]}")
    b = as_matrix(B, "B")
    if b.shape[0] != a.shape[0]:
        raise ConfigError(f"B must have {a.shape[0]} rows like A, got {b.shape[0]}x{b.shape[1]}")
    return a, b


def check_weights(Q: Any, R: Any, n: int, m: int, *, q_name: str = "Q",
                  r_name: str = "R") -> tuple[np.ndarray, np.ndarray]:
    """Validate the LQR weights: ``Q`` n x n symmetric positive semi-definite,
    ``R`` m x m symmetric positive definite. Returns them symmetrised exactly.

    Symmetry is required to 1e-10 relative (a user's typo, not rounding);
    definiteness is tested on the eigenvalues with a tolerance of 1e-12 ||Q||
    so that exactly singular Q (method 2) passes and a negative entry fails.
    """
    q = as_matrix(Q, q_name)
    if q.shape[0] != q.shape[1]:
        raise ConfigError(f"{q_name} must be square, got {q.shape[0]}x{q.shape[1]}")
    if q.shape != (n, n):
        raise ConfigError(f"{q_name} must be {n}x{n} (one row per state), got {q.shape[0]}x{q.shape[1]}")
    r = as_matrix(R, r_name)
    if r.shape[0] != r.shape[1]:
        raise ConfigError(f"{r_name} must be square, got {r.shape[0]}x{r.shape[1]}")
    if r.shape != (m, m):
        raise ConfigError(f"{r_name} must be {m}x{m} (one row per input), got {r.shape[0]}x{r.shape[1]}")
    for mat, name in ((q, q_name), (r, r_name)):
        scale = max(float(np.max(np.abs(mat))), 1e-300)
        if np.max(np.abs(mat - mat.T)) > 1e-10 * scale:
            raise ConfigError(f"{name} must be symmetric")
    q = 0.5 * (q + q.T)
    r = 0.5 * (r + r.T)
    q_eig = np.linalg.eigvalsh(q)
    if q_eig.min() < -1e-12 * max(float(np.max(np.abs(q_eig))), 1e-300):
        raise ConfigError(f"{q_name} must be positive semi-definite, smallest eigenvalue {q_eig.min():.6g}")
    r_eig = np.linalg.eigvalsh(r)
    if r_eig.min() <= 0.0:
        raise ConfigError(f"{r_name} must be positive definite, smallest eigenvalue {r_eig.min():.6g}")
    return q, r


def _unstable_eigenvalues(A: np.ndarray, discrete: bool) -> np.ndarray:
    eig = np.linalg.eigvals(A)
    tol = _BOUNDARY_TOL * max(1.0, float(np.linalg.norm(A, 2)))
    if discrete:
        return eig[np.abs(eig) >= 1.0 - tol]
    return eig[eig.real >= -tol]


def _pbh_full_rank(M: np.ndarray, n: int) -> bool:
    s = np.linalg.svd(M, compute_uv=False)
    return bool(s.size >= n and s[n - 1] > _RANK_RTOL * max(s[0], 1e-300))


def check_stabilisable(A: np.ndarray, B: np.ndarray, *, discrete: bool = False) -> None:
    """Raise :class:`ConfigError` unless every mode on or outside the stability
    boundary is controllable (PBH test: ``rank [A - lambda I, B] = n``)."""
    n = A.shape[0]
    for lam in _unstable_eigenvalues(A, discrete):
        if not _pbh_full_rank(np.hstack([A - lam * np.eye(n), B]), n):
            region = "outside the unit circle" if discrete else "in the closed right half plane"
            raise ConfigError(f"(A, B) is not stabilisable: the mode at {complex(lam):.6g} {region} "
                              "cannot be moved by the input")


def check_detectable(A: np.ndarray, Q: np.ndarray, *, discrete: bool = False, q_name: str = "Q") -> None:
    """Raise :class:`ConfigError` when a mode on or outside the stability boundary
    is invisible to the cost (``(Q, A)`` not detectable): no stabilising LQR
    solution exists then, because the cost does not penalise that mode."""
    n = A.shape[0]
    for lam in _unstable_eigenvalues(A, discrete):
        if not _pbh_full_rank(np.vstack([A - lam * np.eye(n), Q]), n):
            raise ConfigError(f"{q_name} does not weight the mode at {complex(lam):.6g} (it is not detectable "
                              "through Q): no stabilising LQR exists; weight more states")


def check_solvable(kind: str, A: np.ndarray, B: np.ndarray, Q: np.ndarray) -> None:
    """Refuse a design of ``kind`` that has no stabilising solution, without solving a Riccati equation.

    Every design needs ``(A, B)`` stabilisable; the infinite-horizon ones (``continuous``, ``discrete``:
    then ``A``, ``B`` are the discretised pair) need ``(Q, A)`` detectable too.
    """
    discrete = kind == "discrete"
    check_stabilisable(A, B, discrete=discrete)
    if kind != "fixed_horizon":
        check_detectable(A, Q, discrete=discrete)


# --------------------------------------------------------------------------- designs
@dataclass(frozen=True)
class LQRDesign:
    """A designed gain and what it was designed for.

    Attributes
    ----------
    K:
        Gain, 1 x n; ``u = -K x`` (flap in rad for the SI state).
    P:
        Riccati solution (n x n): of the CARE, the DARE, or the RDE at the
        start of the horizon.
    closed_loop_eigenvalues:
        Eigenvalues of ``A - B K`` (1/s) for continuous and fixed-horizon
        designs, of ``Ad - Bd K`` (discrete, dimensionless) for discrete ones.
    kind:
        ``"continuous"``, ``"discrete"`` or ``"fixed_horizon"``.
    Q, R:
        The SI weights used.
    dt:
        Sampling step of a discrete design, s (None otherwise).
    horizon:
        Horizon of a fixed-horizon design, s (None otherwise).
    """

    K: np.ndarray
    P: np.ndarray
    closed_loop_eigenvalues: np.ndarray
    kind: str
    Q: np.ndarray
    R: np.ndarray
    dt: float | None = None
    horizon: float | None = None

    @property
    def stable(self) -> bool:
        """True when every closed-loop eigenvalue is strictly stable."""
        ev = self.closed_loop_eigenvalues
        if self.kind == "discrete":
            return bool(np.all(np.abs(ev) < 1.0))
        return bool(np.all(ev.real < 0.0))

    def continuous_eigenvalues(self) -> np.ndarray:
        """Closed-loop eigenvalues in 1/s (a discrete design's mapped by ``log(z)/dt``)."""
        if self.kind == "discrete":
            assert self.dt is not None
            return np.log(self.closed_loop_eigenvalues.astype(complex)) / self.dt
        return self.closed_loop_eigenvalues


def _sorted_eigenvalues(M: np.ndarray) -> np.ndarray:
    ev = np.linalg.eigvals(M)
    return ev[np.lexsort((ev.imag, ev.real))]


def lqr(A: Any, B: Any, Q: Any, R: Any) -> LQRDesign:
    """Continuous-time infinite-horizon LQR (CARE).

    Minimises ``int_0^inf x'Qx + u'Ru dt`` for ``x' = Ax + Bu``; returns
    ``K = R^-1 B' P`` with P the stabilising solution of
    ``A'P + PA - PBR^-1B'P + Q = 0`` (thesis Eqs. 2.17-2.18).
    """
    return _infinite_horizon("continuous", A, B, Q, R)


def zoh(A: Any, B: Any, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation ``(Ad, Bd)`` at step ``dt`` (s), checked
    (:func:`aeroelastic_sim.model.zoh`: exact for a flap held constant over the
    step, as the simulator applies it)."""
    a, b = check_system(A, B)
    return plant_zoh(a, b, positive(dt, "dt"))


def dlqr(Ad: Any, Bd: Any, Q: Any, R: Any, *, dt: float | None = None) -> LQRDesign:
    """Discrete-time infinite-horizon LQR (DARE) of ``x[k+1] = Ad x[k] + Bd u[k]``.

    Minimises ``sum_k x'Qx + u'Ru``; ``K = (R + Bd'P Bd)^-1 Bd'P Ad``.
    """
    return _infinite_horizon("discrete", Ad, Bd, Q, R, dt=dt)


def _infinite_horizon(kind: str, A: Any, B: Any, Q: Any, R: Any, *, dt: float | None = None) -> LQRDesign:
    """The ``continuous`` (CARE) or ``discrete`` (DARE) infinite-horizon design, inputs checked."""
    a, b = check_system(A, B)
    q, r = check_weights(Q, R, a.shape[0], b.shape[1])
    check_solvable(kind, a, b, q)
    discrete = kind == "discrete"
    solve = scipy.linalg.solve_discrete_are if discrete else scipy.linalg.solve_continuous_are
    try:
        p = solve(a, b, q, r)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ConfigError(f"the {kind} Riccati equation has no stabilising solution: {exc}") from None
    k = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a) if discrete else np.linalg.solve(r, b.T @ p)
    return LQRDesign(k, p, _sorted_eigenvalues(a - b @ k), kind, q, r, dt=dt)


def lqr_discretised(A: Any, B: Any, Q: Any, R: Any, dt: float) -> LQRDesign:
    """:func:`dlqr` of the zero-order-hold discretisation of ``(A, B)`` at ``dt`` (s)."""
    ad, bd = zoh(A, B, dt)
    return dlqr(ad, bd, Q, R, dt=float(dt))


@dataclass(frozen=True)
class FixedHorizonSolution:
    """Solution of the Riccati differential equation over a finite horizon.

    The problem: minimise ``x(T)'F x(T) + int_0^T x'Qx + u'Ru dt``. The
    standard RDE ``-dP/dt = A'P + PA - PBR^-1B'P + Q``, ``P(T) = F``, is
    integrated backward; in time to go ``tau = T - t`` it reads
    ``dP/dtau = A'P + PA - PBR^-1B'P + Q``, ``P(tau=0) = F``.

    Attributes
    ----------
    t:
        Times from the start of the horizon, s, increasing from 0 to T.
    P:
        ``P(t)``, shape (len(t), n, n).
    K:
        Time-varying gain ``K(t) = R^-1 B' P(t)``, shape (len(t), m, n);
        ``u(t) = -K(t) x(t)`` is the optimal open-horizon law.
    horizon:
        T, s.
    """

    t: np.ndarray
    P: np.ndarray
    K: np.ndarray
    horizon: float

    @property
    def receding_gain(self) -> np.ndarray:
        """Gain at the start of the horizon, ``K(0)`` (m x n): applied at every
        step, it is the receding-horizon (moving-horizon) law of thesis §4.3."""
        return self.K[0]


def riccati_differential(A: Any, B: Any, Q: Any, R: Any, horizon: float, *, F: Any = None,
                         times: Sequence[float] | np.ndarray | None = None,
                         rtol: float = 1e-12) -> FixedHorizonSolution:
    """Integrate the Riccati differential equation backward over ``horizon`` s.

    Parameters
    ----------
    A, B, Q, R:
        System and SI weights, as for :func:`lqr`.
    horizon:
        T, s (> 0).
    F:
        Terminal weight ``P(T)`` (n x n, symmetric PSD); default 0, as the
        thesis's fixed-horizon LQR.
    times:
        Times t in [0, T] (s) at which to return ``P`` and ``K``; default
        101 equally spaced points.
    rtol:
        Relative tolerance of the integrator (DOP853). The absolute
        tolerance is ``rtol`` times the size of the stationary solution's
        scale (``||Q|| + ||F||``), so that entries many orders below the
        largest are still resolved to the relative accuracy the infinite-horizon
        comparison needs (1e-6).
    """
    a, b = check_system(A, B)
    n, m = b.shape
    q, r = check_weights(Q, R, n, m)
    T = positive(horizon, "horizon")
    f = np.zeros((n, n)) if F is None else check_weights(F, r, n, m, q_name="F")[0]  # F: n x n, symmetric PSD
    if times is None:
        t_out = np.linspace(0.0, T, 101)
    else:
        t_out = np.asarray(times, dtype=float).reshape(-1)
        if t_out.size == 0 or np.any(~np.isfinite(t_out)) or t_out.min() < 0.0 or t_out.max() > T * (1 + 1e-12):
            raise ConfigError(f"times must be finite values in [0, horizon={T}] s")
        t_out = np.sort(np.minimum(t_out, T))
    s = b @ np.linalg.solve(r, b.T)  # B R^-1 B'

    def rhs(_tau: float, y: np.ndarray) -> np.ndarray:
        p = y.reshape(n, n)
        dp = a.T @ p + p @ a - p @ s @ p + q
        return (0.5 * (dp + dp.T)).ravel()  # keep P symmetric against round-off

    from scipy.integrate import solve_ivp  # see the note at the imports

    tau_eval = np.sort(T - t_out)
    scale = float(np.max(np.abs(q))) + float(np.max(np.abs(f))) if (np.any(q) or np.any(f)) else 1.0
    sol = solve_ivp(rhs, (0.0, T), f.ravel(), method="DOP853", t_eval=tau_eval, rtol=rtol,
                    atol=rtol * scale * 1e-3)
    if not sol.success:
        raise ConfigError(f"the Riccati differential equation could not be integrated over {T} s: {sol.message}")
    # sol.y columns are ordered by increasing tau, i.e. decreasing t; flip to increasing t.
    p_tau = sol.y.T.reshape(-1, n, n)[::-1]
    k = np.stack([np.linalg.solve(r, b.T @ p) for p in p_tau])
    return FixedHorizonSolution(np.sort(t_out), p_tau, k, T)


def thesis_eq44_inverse(A: Any, B: Any, Q: Any, R: Any, horizon: float, P0: Any, *, rtol: float = 1e-12,
                        C: Any = None) -> np.ndarray:
    """Integrate the thesis's Eq. 4.4 and return its ``P(horizon)``.

    ``dP/dt = -AP - PA' - PC'QCP + BR^-1B'`` with ``u = -R^-1 B' P^-1 x``
    (Kwon and Pearson's inverse form). It agrees with the standard RDE only
    when its t is read as time to go: then ``P^-1`` obeys the standard
    ``dS/dtau = A'S + SA - SBR^-1B'S + C'QC``. Provided so that the tests can
    check that equivalence; the design uses :func:`riccati_differential`.
    """
    a, b = check_system(A, B)
    n, m = b.shape
    c = np.eye(n) if C is None else as_matrix(C, "C")
    q, r = check_weights(Q, R, c.shape[0], m)
    p0 = as_matrix(P0, "P0", (n, n))
    s = b @ np.linalg.solve(r, b.T)
    cqc = c.T @ q @ c

    def rhs(_t: float, y: np.ndarray) -> np.ndarray:
        p = y.reshape(n, n)
        return (-a @ p - p @ a.T - p @ cqc @ p + s).ravel()

    from scipy.integrate import solve_ivp  # see the note at the imports

    T = positive(horizon, "horizon")
    sol = solve_ivp(rhs, (0.0, T), p0.ravel(), method="DOP853", rtol=rtol,
                    atol=rtol * 1e-3 * max(float(np.max(np.abs(p0))), float(np.max(np.abs(s))), 1e-300))
    return sol.y[:, -1].reshape(n, n)


def fixed_horizon_lqr(A: Any, B: Any, Q: Any, R: Any, horizon: float = DEFAULT_HORIZON_S) -> LQRDesign:
    """Receding-horizon gain of the fixed-horizon LQR (thesis §4.3), as an :class:`LQRDesign`."""
    a, b = check_system(A, B)
    q, r = check_weights(Q, R, a.shape[0], b.shape[1])
    check_solvable("fixed_horizon", a, b, q)
    sol = riccati_differential(a, b, q, r, horizon, times=[0.0])
    k = sol.receding_gain
    return LQRDesign(k, sol.P[0], _sorted_eigenvalues(a - b @ k), "fixed_horizon", q, r, horizon=sol.horizon)


def design_gain(kind: str, A: Any, B: Any, Q: Any, R: Any, *, dt: float | None = None,
                horizon: float = DEFAULT_HORIZON_S, path: str = "") -> LQRDesign:
    """One of the three designs by name (``continuous``, ``discrete``, ``fixed_horizon``).

    ``dt`` (s) is needed for ``discrete``; ``horizon`` (s) for ``fixed_horizon``.
    """
    prefix = f"{path}." if path else ""
    if kind == "continuous":
        return lqr(A, B, Q, R)
    if kind == "discrete":
        if dt is None:
            raise ConfigError(f"{prefix}design 'discrete' needs the control step dt")
        return lqr_discretised(A, B, Q, R, dt)
    if kind == "fixed_horizon":
        return fixed_horizon_lqr(A, B, Q, R, positive(horizon, f"{prefix}horizon"))
    raise ConfigError(f"{prefix}design must be one of {', '.join(DESIGN_KINDS)}, got {kind!r}")


def augment_integral(A: np.ndarray, B: np.ndarray, *, discrete: bool = False, dt: float | None = None,
                     output: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """System augmented with the integral of the pitch error, for LQI.

    Continuous: ``z' = x[output] - r``, so ``A_aug = [[A, 0], [e_output', 0]]``.
    Discrete (``A``, ``B`` already discretised at ``dt``): the forward-Euler
    accumulator ``z[k+1] = z[k] + dt (x[output][k] - r)``, as the controller
    implements it.
    """
    n, m = B.shape
    a = np.zeros((n + 1, n + 1))
    a[:n, :n] = A
    if discrete:
        if dt is None:
            raise ConfigError("dt is needed for a discrete integral augmentation")
        a[n, output] = dt
        a[n, n] = 1.0
    else:
        a[n, output] = 1.0
    b = np.zeros((n + 1, m))
    b[:n] = B
    return a, b
