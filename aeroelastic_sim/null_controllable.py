"""A proof that no flap history holds the wing: the bounded-input null-controllable region of its unstable mode.

Above the flutter speed the quasi-steady plant's least stable modes are a complex pair ``lambda = sigma +- i w``,
``sigma > 0``. With ``z = w^H x`` (``w^H`` the left eigenvector's row of ``V^-1``) the motion along the pair obeys,
exactly, ``z' = lambda z + b u + d n(t)``, ``b = w^H B``, ``d = w^H e``: ``u`` the flap, ``e n(t)`` the pitch
spring's nonlinear part (``n = sum_i k_alpha[i] alpha^(i+1)``, ``i >= 1``, as a moment). Solving,

    z(t) = exp(lambda t) (z_0 + int_0^t exp(-lambda s) (b u(s) + d n(s)) ds),

so for any real direction ``c`` (``c . z = Re(conj(c) z)``) a state that stays bounded needs
``c . z_0 = -int_0^inf c . (exp(-lambda s) (b u + d n)) ds`` (the bracket must vanish as ``exp(-sigma t)``).
While ``|alpha| <= alpha_b`` the spring's part ``n`` lies in ``[n_min, n_max]`` (its range over that band), and
``|u| <= u_max``, so the right side is at most

    h(c) = u_max int |k_b(s)| ds + int max(-k_d(s) n_min, -k_d(s) n_max) ds,   k_v(s) = c . (exp(-lambda s) v).

One direction with ``c . z_0 > h(c)`` is therefore a proof: no flap history within ``|u| <= u_max`` (under a rate
limit, a subset of them) keeps the pitch within ``alpha_b`` and the state bounded. Under the bound the modal
part grows at least as ``(c . z_0 - h(c)) exp(sigma t)``. The proof is for the plant's ODE, whatever the flap is
between samples (the simulator's zero-order hold and its RK4 step, 2.5 ms at rates ~20 1/s, included to far
below the 1e-3 margin asked of the ratio). The condition ignores the stable modes (they stay bounded under bounded
input); the pitch's reachable set (below) uses them all.
:func:`pitch_bound_proof` finds the widest band ``alpha_b`` it proves this for.

**Under a rate limit** ``r`` (``flap_rate_limit``) fewer flap histories are admissible, and the flap's part of
``h(c)`` becomes ``F(c) = max int k_b(s) u(s) ds`` over them (the spring's part is unchanged). Two classes are
covered at once, ``F`` the larger of their bounds:

- the flap as the simulator and ``aeroelastic limit`` apply it: held over each step ``dt``, ``|u_k - u_{k-1}| <=
  r dt``, ``u_{-1}`` the initial flap. Then ``int k_b u = sum_k u_k K_k`` with the cell integrals ``K_k`` in closed
  form (``k_b`` is ``Re(a exp(-lambda s))``), so the linear program over ``u_0..u_{N-1}`` (HiGHS) is exact on
  ``[0, T]``, ``T = TAIL / sigma``; beyond ``T`` any ``|u| <= u_max`` adds at most ``u_max |b| exp(-sigma T) /
  sigma`` (``|k_b| <= |b| exp(-sigma s)``), added;
- any flap with ``|u'| <= r`` (Lipschitz, ``u(0)`` the initial flap): its samples at the midpoints of cells
  ``h = dt / FINE`` apart are admissible for the same program on those cells (``|u_k - u_{k-1}| <= r h``, and
  ``|u_0 - u(0)| <= r h / 2``) and within ``r h / 2`` of ``u`` on each cell, so its integral is at most the
  program's value + ``(r h / 2) int |k_b|`` (+ the same tail).

**The spring's part, along the pitch's reachable set.** Over the band alone ``n`` may be anywhere in ``[n_min,
n_max]`` at every instant; but from ``x0`` the pitch cannot leave the neighbourhood of its free response at once,
whatever the flap does, and the kernel ``k_d`` lives in the first ``1 / sigma``. Exactly, ``alpha(t) =
alpha_free(t) + int_0^t g_B(t - s) u(s) ds + int_0^t g_e(t - s) n(s) ds`` (``g_v(s) = e_alpha^T exp(A s) v``, in
closed form from the eigen-decomposition), so on a trajectory that keeps ``|alpha| <= alpha_b``, with ``|u(s)| <=
U(s) = min(u_max, |u_0| + r (s + dt))`` (``U = u_max`` without a rate limit) and ``n`` within per-cell bounds,
``alpha`` on each cell of :data:`REACH_STEP` lies in ``[free - flap + down, free + flap + up]``: the free
response's range on the cell, ``int |g_B| U`` up to the cell's end (``U`` grows, the integrand is positive), and
the moment's bounds on the two cells a lag of one cell reaches, weighted by bounds of ``int g_e^+`` and ``int
g_e^-`` (the lag's cell that ends at the instant is partial: its lower bounds are 0). Each quantity of a cell is
bounded rigorously from its samples: a function is within ``h^2 / 8 max |f''|`` of its linear interpolant (the
modal sum bounds ``|f''|``), and ``int L^+`` of a linear ``L`` is exact. The moment's range on a cell follows from
the pitch's (the polynomial at the ends and at its critical points inside); starting from the band's, each of
:data:`REACH_PASSES` passes tightens both, each pass's bounds valid given the last's. If the bounds cross the
pitch is forced out of the band: the band is proved outright. Else the spring's part of ``h(c)`` is ``sum_cells
(int (-k_d)^+ n_high - int k_d^+ n_low)`` with the same rigorous cell integrals (up to ``T``; beyond, the band's
largest moment times ``|d| exp(-sigma T) / sigma``), on the :data:`REACH_DIRECTIONS` best directions; the larger
of the two ratios (band and reach) is the proof's. Checked against the whole-run optimum at 44.5 m/s (its pitch
peaks at 11.8 deg, inside these bounds by 2e-6 rad at the closest: an optimum rides them).

Each value is raised by :data:`LP_SAFETY` (HiGHS's optimality tolerances are 1e-7), and the smaller of ``F`` and
the rate-free ``u_max int |k_b|`` is used (both bound the same supremum). The programs cost milliseconds each, so
they are solved on :data:`RATE_DIRECTIONS` directions and refined to one degree about the best.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import sparse
from scipy.optimize import linprog
from scipy.signal import fftconvolve

from aeroelastic_sim.model import AeroelasticPlant

DIRECTIONS = 360
"""Directions ``c`` tried (one degree apart): any one that works is a proof, so the grid only makes it sharper."""
RATE_DIRECTIONS = 72
"""Directions (5 degrees apart) on which the rate-limited linear programs are solved before refining to 1 degree."""
TAIL = 12.0
"""The programs' horizon ``T = TAIL / sigma``; the rest, ``exp(-12)`` of the scale, is bounded and added."""
MAX_HORIZON_S = 12.0
"""No proof is attempted where ``T`` would be longer (``sigma < 1`` 1/s: within about 1.5 m/s of the quasi-steady
plant's flutter speed): the mode grows so slowly there that its null-controllable region, ``~ u_max |b| / sigma``
wide, holds any start of a few degrees, and the programs over ``T`` cost minutes (137 s of horizon at 12.5 m/s:
153 s of CPU under a rate limit, for no proof). Not attempting one is always sound: the limit is then solved."""
FINE = 4
"""Cells per step ``dt`` for the class of continuous rate-limited flaps (module docstring)."""
LP_SAFETY = 1e-6
"""Relative raise of each linear program's optimum (HiGHS's primal and dual tolerances are 1e-7)."""
MARGIN = 1e-3
"""The ratio ``c . z_0 / h(c)`` a proof needs above 1 (the trapezoidal quadrature of ``h`` on 8001 points is good
to about 1e-5)."""


@dataclass(frozen=True)
class Proof:
    """What :func:`pitch_bound_proof` proved."""

    pitch_bound_deg: float
    """No flap history keeps |pitch| within this (and the state bounded), deg."""
    growth_rate: float
    """``sigma``, 1/s: the rate at which the unstable pair's amplitude grows, at least, inside the band."""
    ratio: float
    """``c . z_0 / h(c)`` at the band (> 1)."""
    flap_rate_limit_deg_s: float | None = None
    """The rate limit the proof used (None: proved for every flap within the bound, rate-limited or not)."""

    def reason(self, flap_limit_deg: float) -> str:
        rate = self.flap_rate_limit_deg_s
        within = f"|flap| <= {flap_limit_deg:g} deg" + ("" if rate is None else f" and |flap rate| <= {rate:g} deg/s")
        region = "null-controllable region" + ("" if rate is None else " under the rate limit")
        return (f"no flap history within {within} keeps |pitch| <= {self.pitch_bound_deg:.1f} deg with the state "
                f"bounded (the unstable mode's bounded-input {region}: docs/where_mpc_wins.md)")


def _spring_range(plant: AeroelasticPlant, alpha_b: float) -> tuple[float, float]:
    """The range of the spring's nonlinear moment over ``|alpha| <= alpha_b`` (a fine grid: the polynomial is
    smooth; its extrema on a 2001-point grid differ from the true ones by < 1e-6 of them)."""
    alphas = np.linspace(-alpha_b, alpha_b, 2001)
    values = sum(k * alphas ** (i + 2) for i, k in enumerate(plant.params.k_alpha[1:])) * np.ones_like(alphas)
    return float(min(values.min(), 0.0)), float(max(values.max(), 0.0))


def _band_ratio(plant: AeroelasticPlant, flap_part: np.ndarray, spring_low: np.ndarray, spring_high: np.ndarray,
                projection: np.ndarray):
    """The band's proof ratio as a function of the band: the spring's moment anywhere in its range over it."""
    def ratio(alpha_b: float) -> float:
        n_min, n_max = _spring_range(plant, alpha_b)
        # max over n in [n_min, n_max] of -k_d n: the positive part of -k_d times n_max, of k_d times -n_min
        return float(np.max(projection / (flap_part + spring_low * n_max - spring_high * n_min)))

    return ratio


def nonlinear_direction(plant: Any) -> np.ndarray:
    """The state derivative per unit of the spring's nonlinear moment, one entry per state of ``plant`` (the
    quasi-steady or the unsteady one: ``f(x, u) = A x + B u + e * moment``); zero on the linear plant."""
    alpha, n = 0.1, plant.A.shape[0]
    moment = plant.spring_moment_nonlinear(alpha)
    if moment == 0.0:
        return np.zeros(n)
    x = np.zeros(n)
    x[1] = alpha
    return (np.array(plant.derivative_tuple(tuple(x), 0.0)) - plant.A[:, 1] * alpha) / moment


def _cell_integrals(a: np.ndarray, lam: complex, h: float, cells: int) -> np.ndarray:
    """``int`` of ``Re(a exp(-lambda s))`` over the cells ``[k h, (k + 1) h)``, one row per entry of ``a``."""
    edges = np.exp(-lam * h * np.arange(cells + 1))
    return (a[:, None] * (edges[:-1] - edges[1:]) / lam).real


def held_flap_supremum(kernel: np.ndarray, flap_limit: float, step: float, flap0: float = 0.0) -> float:
    """``max sum_k kernel_k u_k`` subject to ``|u_k| <= flap_limit``, ``|u_k - u_{k-1}| <= step``, ``u_{-1} =
    flap0`` (a linear program, HiGHS), raised by :data:`LP_SAFETY`."""
    n = kernel.size
    diff = sparse.diags([np.ones(n), -np.ones(n - 1)], [0, -1], format="csr")
    bound = np.full(2 * n, step)
    bound[0], bound[n] = step + flap0, step - flap0
    result = linprog(-kernel, A_ub=sparse.vstack([diff, -diff], format="csr"), b_ub=bound,
                     bounds=(-flap_limit, flap_limit), method="highs")
    if result.status != 0:
        raise RuntimeError(f"null_controllable: the flap's linear program failed ({result.message})")
    value = -float(result.fun)
    return value + LP_SAFETY * abs(value)


def rate_limited_flap_support(a: complex, lam: complex, flap_limit: float, rate: float, dt: float,
                              abs_integral: float, flap0: float = 0.0) -> float:
    """An upper bound of ``int_0^inf Re(a exp(-lambda s)) u(s) ds`` over the flaps within ``|u| <= flap_limit``
    and the rate limit ``rate`` (rad/s) from ``flap0``, of both classes of the module docstring; ``abs_integral``
    is ``int |Re(a exp(-lambda s))| ds``."""
    horizon = TAIL / lam.real
    tail = flap_limit * abs(a) * math.exp(-lam.real * horizon) / lam.real
    bounds = []
    for h, slack in ((dt, 0.0), (dt / FINE, 0.5 * rate * dt / FINE * abs_integral)):
        kernel = _cell_integrals(np.array([a]), lam, h, int(math.ceil(horizon / h)))[0]
        bounds.append(held_flap_supremum(kernel, flap_limit, rate * h, flap0) + tail + slack)
    return max(bounds)


def _rate_limited_parts(a: np.ndarray, lam: complex, flap_limit: float, rate: float, dt: float,
                        abs_integrals: np.ndarray, flap0: float, score) -> tuple[np.ndarray, np.ndarray]:
    """The indices of the directions solved (every ``DIRECTIONS / RATE_DIRECTIONS``-th, then every direction
    within that spacing of the best by ``score(indices, parts)``) and their rate-limited flap parts."""
    parts: dict[int, float] = {}

    def solve(indices) -> None:
        for i in indices:
            if i not in parts:
                parts[i] = min(flap_limit * abs_integrals[i], rate_limited_flap_support(
                    a[i], lam, flap_limit, rate, dt, abs_integrals[i], flap0))

    spacing = DIRECTIONS // RATE_DIRECTIONS
    solve(range(0, DIRECTIONS, spacing))
    coarse = np.array(sorted(parts))
    best = int(coarse[np.argmax(score(coarse, np.array([parts[i] for i in coarse])))])
    solve((best + k) % DIRECTIONS for k in range(-spacing + 1, spacing))
    indices = np.array(sorted(parts))
    return indices, np.array([parts[i] for i in indices])


# ---------------------------------------------------------------------------- the pitch's reach (the spring's part)
REACH_STEP = 2.5e-4
"""Cell width of the pitch's reach bounds and of the spring's part, s (module docstring, "The spring's part")."""
REACH_DIRECTIONS = 24
"""Directions (the best by the band's bound) on which the sharper spring's part is computed."""
REACH_PASSES = 4
"""Passes of the reach iteration (each one's bounds hold; the later ones are tighter, by < 1e-3 after the third)."""


def _modal(plant: AeroelasticPlant, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``e_alpha^T exp(A s) v = Re sum_i a_i exp(lambda_i s)`` (the pitch's response to the state ``v``): (a, lambda)."""
    eigenvalues, vectors = np.linalg.eig(plant.A)
    return vectors[1] * np.linalg.solve(vectors, v.astype(complex)), eigenvalues


def _samples(a: np.ndarray, lam: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``f = Re sum_i a_i exp(lambda_i t)`` at the grid ``t`` and, per cell, ``h^2 / 8 max |f''|`` over it (so
    that ``f`` is within that of its linear interpolant on the cell)."""
    f = (np.exp(np.outer(t, lam)) @ a).real
    h = t[1] - t[0]
    growth = np.maximum(np.outer(t[:-1], lam.real), np.outer(t[1:], lam.real))
    return f, h * h / 8.0 * (np.exp(growth) @ (np.abs(a) * np.abs(lam) ** 2))


def _positive_part_integrals(f: np.ndarray, slack: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Per cell, bounds (low, high) of ``int f^+`` for a function within ``slack`` of the linear interpolant of the
    samples ``f`` (last axis: the grid): ``int L^+`` exactly, then ``+- h slack`` (the positive part is
    1-Lipschitz), the low end at least 0."""
    a, b = f[..., :-1], f[..., 1:]
    top, bottom = np.maximum(a, b), np.minimum(a, b)
    crossing = np.where(top > 0.0, h * top * top / (2.0 * np.maximum(top - bottom, 1e-300)), 0.0)
    exact = np.where(bottom >= 0.0, 0.5 * h * (a + b), crossing)
    return np.maximum(exact - h * slack, 0.0), exact + h * slack


def _split(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.maximum(v, 0.0), np.maximum(-v, 0.0)


def _conv(kernel: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``out_j = sum_{m <= j} kernel_m values_{j - m}``."""
    return fftconvolve(kernel, values)[: kernel.size]


def _moment_range(coefficients: np.ndarray, roots: np.ndarray, low: np.ndarray, high: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The range of ``N(alpha) = sum_i coefficients[i] alpha^(i+2)`` over each ``[low, high]``: at the ends or at
    a real root of ``N'`` inside."""
    def value(x):
        return sum(k * x ** (i + 2) for i, k in enumerate(coefficients)) * np.ones_like(x)

    candidates = [value(low), value(high)] + [np.where((low <= r) & (r <= high), value(np.full_like(low, r)),
                                                       np.nan) for r in roots]
    stack = np.vstack(candidates)
    return np.nanmin(stack, axis=0), np.nanmax(stack, axis=0)


@dataclass(frozen=True)
class PitchReach:
    """What the pitch can be at each instant of ``[0, T]`` given the flap's and the spring's bounds (module
    docstring): the parts independent of the band, per cell of :data:`REACH_STEP`."""

    free_low: np.ndarray
    free_high: np.ndarray
    flap: np.ndarray
    """Largest ``|int_0^s g_B(s - tau) u(tau) d tau|`` over the cell."""
    moment: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    """``int g_e^+`` (low, high) and ``int g_e^-`` (low, high) per cell of the lag."""
    coefficients: np.ndarray
    roots: np.ndarray

    @classmethod
    def of(cls, plant: AeroelasticPlant, x0: np.ndarray, horizon: float, flap_limit: float,
           flap_rate_limit: float | None, dt: float, flap0: float) -> "PitchReach":
        cells = int(math.ceil(horizon / REACH_STEP))
        t = REACH_STEP * np.arange(cells + 1)
        free, slack = _samples(*_modal(plant, x0), t)
        g_b, slack_b = _samples(*_modal(plant, plant.B[:, 0]), t)
        abs_b = sum(_positive_part_integrals(s * g_b, slack_b, REACH_STEP)[1] for s in (1.0, -1.0))
        rate = math.inf if flap_rate_limit is None else flap_rate_limit
        bound = np.minimum(flap_limit, abs(flap0) + rate * (t[1:] + dt))  # |u(tau)| on [0, t_{j+1}]
        g_e, slack_e = _samples(*_modal(plant, nonlinear_direction(plant)), t)
        plus, minus = (_positive_part_integrals(s * g_e, slack_e, REACH_STEP) for s in (1.0, -1.0))
        coefficients = np.array(plant.params.k_alpha[1:], dtype=float)
        derivative = np.polynomial.polynomial.polyder(np.concatenate([[0.0, 0.0], coefficients]))
        roots = np.polynomial.polynomial.polyroots(derivative) if np.any(derivative) else np.zeros(0)
        return cls(np.minimum(free[:-1], free[1:]) - slack, np.maximum(free[:-1], free[1:]) + slack,
                   _conv(abs_b, bound), (*plus, *minus), coefficients, roots[np.isreal(roots)].real)

    def pitch_bounds(self, alpha_b: float) -> tuple[np.ndarray, np.ndarray] | None:
        """Per cell, bounds (low, high) of the pitch, rad, on any trajectory that keeps ``|pitch| <= alpha_b``
        (the flap within its bounds), or None when no trajectory can (the pitch is forced out of the band)."""
        n = self.free_low.size
        low, high = np.full(n, -alpha_b), np.full(n, alpha_b)
        p_low, p_high, q_low, q_high = self.moment
        for _ in range(REACH_PASSES):
            m_low, m_high = _moment_range(self.coefficients, self.roots, low, high)
            # the moment over the two cells a lag of one cell can reach, cell -1 being cell 0
            h2, l2 = (np.maximum(m_high, np.roll(m_high, 1)), np.minimum(m_low, np.roll(m_low, 1)))
            h2[0], l2[0] = m_high[0], m_low[0]
            (hp, hm), (lp, lm) = _split(h2), _split(l2)
            up = _conv(p_high, hp) - _conv(p_low, hm) - _conv(q_low, lp) + _conv(q_high, lm)
            down = _conv(p_low, lp) - _conv(p_high, lm) - _conv(q_high, hp) + _conv(q_low, hm)
            up += p_low * hm[0] + q_low * lp[0]  # the lag's last cell is partial: its low ends are 0
            down -= p_low * lp[0] + q_low * hm[0]
            high = np.minimum(high, self.free_high + self.flap + up)
            low = np.maximum(low, self.free_low - self.flap + down)
            if np.any(low > high):
                return None
        return low, high

    def moment_bounds(self, alpha_b: float) -> tuple[np.ndarray, np.ndarray] | None:
        """Per cell, the spring moment's range on any trajectory that keeps ``|pitch| <= alpha_b`` (None: none
        can)."""
        bounds = self.pitch_bounds(alpha_b)
        return None if bounds is None else _moment_range(self.coefficients, self.roots, *bounds)


@dataclass(frozen=True)
class SpringCells:
    """Per direction and cell, bounds of ``int (-k_d)^+`` and ``int k_d^+`` (module docstring)."""

    p_low: np.ndarray
    p_high: np.ndarray
    q_low: np.ndarray
    q_high: np.ndarray
    tail: float
    """``|d| exp(-sigma T) / sigma``: times the band's largest |moment|, the part beyond ``T``."""

    @classmethod
    def of(cls, lam: complex, d: complex, c: np.ndarray, horizon: float) -> "SpringCells":
        t = REACH_STEP * np.arange(int(math.ceil(horizon / REACH_STEP)) + 1)
        k_d = (np.conj(c)[:, None] * d * np.exp(-lam * t)[None, :]).real
        slack = REACH_STEP ** 2 / 8.0 * abs(d) * abs(lam) ** 2 * np.exp(-lam.real * t[:-1])
        (p_low, p_high), (q_low, q_high) = (_positive_part_integrals(v, slack, REACH_STEP) for v in (-k_d, k_d))
        return cls(p_low, p_high, q_low, q_high, abs(d) * math.exp(-lam.real * t[-1]) / lam.real)

    def support(self, bounds: tuple[np.ndarray, np.ndarray], band: tuple[float, float]) -> np.ndarray:
        """``max int -k_d n`` per direction over the moments within ``bounds`` per cell (``band`` beyond)."""
        (lp, lm), (hp, hm) = _split(bounds[0]), _split(bounds[1])
        return (self.p_high @ hp - self.p_low @ hm - self.q_low @ lp + self.q_high @ lm
                + self.tail * max(abs(band[0]), abs(band[1])))


def pitch_bound_proof(plant: AeroelasticPlant, x0: np.ndarray, flap_limit: float, pitch_stop_deg: float = 45.0,
                      *, flap_rate_limit: float | None = None, dt: float = 0.01, flap0: float = 0.0) -> Proof | None:
    """The widest band ``|pitch| <= alpha_b`` (up to ``pitch_stop_deg``, to 0.1 deg) in which no flap history
    within ``|flap| <= flap_limit`` (rad; and ``|flap rate| <= flap_rate_limit``, rad/s, from the initial flap
    ``flap0`` held over steps of ``dt`` or continuous: module docstring) holds the state from ``x0`` (SI) bounded,
    or None when even the band of the initial pitch is not proved (below or near the flutter speed: nothing
    is)."""
    eigenvalues, vectors = np.linalg.eig(plant.A)
    i = int(np.argmax(eigenvalues.real))
    lam = complex(eigenvalues[i])
    if lam.real <= 0.0 or TAIL / lam.real > MAX_HORIZON_S:
        return None
    w = np.linalg.inv(vectors)[i]
    z0, b, d = complex(w @ x0), complex(w @ plant.B[:, 0]), complex(w @ nonlinear_direction(plant))
    s = np.linspace(0.0, 40.0 / lam.real, 8001)  # exp(-40): the tail beyond is below 1e-17 of the integral
    c = np.exp(1j * np.linspace(0.0, 2.0 * math.pi, DIRECTIONS, endpoint=False))[:, None]
    decay = np.exp(-lam * s)[None, :]
    k_b, k_d = (np.conj(c) * decay * b).real, (np.conj(c) * decay * d).real
    abs_integrals = np.trapezoid(np.abs(k_b), s, axis=1)
    flap_part = flap_limit * abs_integrals
    spring_low, spring_high = np.trapezoid(np.maximum(-k_d, 0.0), s, axis=1), np.trapezoid(np.maximum(k_d, 0.0), s,
                                                                                         axis=1)
    projection = (np.conj(c[:, 0]) * z0).real
    low, high = abs(float(x0[1])) + 1e-9, math.radians(pitch_stop_deg)
    idx = np.arange(DIRECTIONS)
    if flap_rate_limit is not None:
        n_min, n_max = _spring_range(plant, min(2.0 * low, high))  # refine where the band infeasibility needs wins

        def score(idx: np.ndarray, parts: np.ndarray) -> np.ndarray:
            return projection[idx] / (parts + spring_low[idx] * n_max - spring_high[idx] * n_min)

        idx, parts = _rate_limited_parts(np.conj(c[:, 0]) * b, lam, flap_limit, flap_rate_limit, dt, abs_integrals,
                                         flap0, score)
        flap_part, spring_low, spring_high, projection = parts, spring_low[idx], spring_high[idx], projection[idx]

    band_ratio = _band_ratio(plant, flap_part, spring_low, spring_high, projection)
    n_min, n_max = _spring_range(plant, min(2.0 * low, high))
    top = np.argsort(projection / (flap_part + spring_low * n_max - spring_high * n_min))[-REACH_DIRECTIONS:]
    horizon = TAIL / lam.real
    reach = PitchReach.of(plant, x0, horizon, flap_limit, flap_rate_limit, dt, flap0)
    cells = SpringCells.of(lam, d, c[idx[top], 0], horizon)

    def ratio(alpha_b: float) -> float:
        bounds = reach.moment_bounds(alpha_b)
        if bounds is None:
            return math.inf  # the pitch is forced out of the band whatever the flap does
        sharp = projection[top] / (flap_part[top] + cells.support(bounds, _spring_range(plant, alpha_b)))
        return max(band_ratio(alpha_b), float(np.max(sharp)))

    rate_deg_s = None if flap_rate_limit is None else math.degrees(flap_rate_limit)
    if ratio(low) <= 1.0 + MARGIN:
        return None
    if ratio(high) > 1.0 + MARGIN:
        return Proof(pitch_stop_deg, lam.real, ratio(high), rate_deg_s)
    while high - low > math.radians(0.05):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if ratio(mid) > 1.0 + MARGIN else (low, mid)
    return Proof(math.degrees(low), lam.real, ratio(low), rate_deg_s)
