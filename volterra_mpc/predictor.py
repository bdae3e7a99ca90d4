"""Pitch and plunge prediction from a kernel set (thesis Eq. 3.17), cheap enough for MPC.

Time convention (everything in steps of the kernel set's ``dt``): the
current time is sample 0 with state ``x0``; the flap ``u[j]`` (rad) is held
over step j, ``j = 0 .. H-1``; the prediction is the output at samples
``n = 1 .. H`` (times ``dt .. H dt``). Sample 0 is not returned: it is
``x0`` itself.

Past flap. The thesis model superposes the free response ``V0 . x0`` and
the Volterra response to the future flap from rest. With ``past_flap``
given (flap applied before sample 0, most recent last), the future flap's
contribution becomes the *increment* it causes on top of the past:

    y = V0 . x0 + Y(past ++ future) - Y(past ++ zeros)

where ``Y`` is the Volterra input-output map. For V1 the past cancels, so
this is Eq. 3.17 exactly for a linear model (the state already carries the
past); for V2 and V3 it adds the cross terms between past and future flap
that Eq. 3.17 drops. ``past_flap=None`` gives Eq. 3.17 as printed.

Two interfaces:

* :func:`predict_sequence` — any flap sequence, any length (validation,
  plots, CLI).
* :class:`Predictor` — for an optimiser: the future flap is a linear
  function of decision variables, ``u = P @ nodes + offset``; the basis is
  projected onto ``P`` once, so a prediction and its Jacobian with respect
  to the nodes cost a few matrix-vector products instead of a pass over a
  2-D or 3-D kernel grid: order 1 is a fixed (H, n_nodes) matrix, order 2
  an exact quadratic form in the nodes per sample (fixed (H, n, n)
  matrices), order 3 a small contraction in the basis (N3 <= ~10).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from aeroelastic_control.core.errors import ConfigError
from volterra_mpc.basis import filter_bank
from volterra_mpc.kernels import KernelSet


def _order(kernels: KernelSet, order: int | None) -> int:
    if order is None:
        return kernels.order
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not 1 <= order <= kernels.order:
        raise ConfigError(f"order must be 1..{kernels.order} for this kernel set, got {order!r}")
    return int(order)


def _state(x0: np.ndarray | None) -> np.ndarray:
    if x0 is None:
        return np.zeros(4)
    x = np.asarray(x0, dtype=float).reshape(-1)
    if x.shape != (4,) or not np.all(np.isfinite(x)):
        raise ConfigError(f"x0 must be 4 finite values [h m, alpha rad, hdot m/s, alphadot rad/s], got {x0!r}")
    return x


def _flap(flap: np.ndarray | None, name: str, length: int | None = None) -> np.ndarray:
    if flap is None:
        return np.zeros(0 if length is None else length)
    u = np.asarray(flap, dtype=float)
    if u.ndim != 1:
        raise ConfigError(f"{name} must be a 1-D flap sequence in rad, got shape {u.shape}")
    if length is not None and u.size != length:
        raise ConfigError(f"{name} must have {length} samples, got {u.size}")
    if not np.all(np.isfinite(u)):
        raise ConfigError(f"{name} must be finite")
    return u


def term_values(order: int, z: np.ndarray, coeff: np.ndarray) -> np.ndarray:
    """Output of the order-``order`` term for basis-filtered input ``z``.

    Parameters
    ----------
    z:
        Filtered input, shape (T, N) (see :func:`volterra_mpc.basis.filter_bank`).
    coeff:
        Coefficients for all outputs, shape (2, N, ...) as in :class:`KernelSet`.

    Returns
    -------
    ndarray, shape (2, T)
    """
    if order == 1:
        return coeff @ z.T
    if order == 2:
        # (z C z) per row, both outputs at once.
        return np.einsum("ti,oij,tj->ot", z, coeff, z, optimize=True)
    n = z.shape[1]
    zz = (z[:, :, None] * z[:, None, :]).reshape(z.shape[0], n * n)
    return np.einsum("tq,oqk,tk->ot", zz, coeff.reshape(2, n * n, n), z, optimize=True)


def free_response(kernels: KernelSet, x0: np.ndarray, steps: int) -> np.ndarray:
    """``V0 . x0`` at samples 0..steps, shape (2, steps + 1); zero beyond the V0 memory."""
    x = _state(x0)
    out = np.zeros((2, steps + 1))
    m = min(steps + 1, kernels.v0.shape[1])
    out[:, :m] = kernels.v0[:, :m, :] @ x
    return out


def predict_sequence(kernels: KernelSet, x0: np.ndarray | None, flap: np.ndarray, *,
                     order: int | None = None, past_flap: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Predicted pitch (rad) and plunge (m) at samples 0..n for a flap sequence.

    Parameters
    ----------
    kernels:
        The kernel set.
    x0:
        State at sample 0, SI ``[h, alpha, hdot, alphadot]``; None for rest.
    flap:
        Flap u[0..n-1], rad, held over each step.
    order:
        Highest order used (default: all the set has).
    past_flap:
        Flap before sample 0 (most recent last), rad; see the module
        docstring. None: Eq. 3.17 as printed.

    Returns
    -------
    (pitch, plunge):
        Arrays of shape (n + 1,), rad and m; sample 0 is ``V0[0] . x0``
        (= the initial pitch and plunge).

    Raises
    ------
    ConfigError
        Bad shapes, or a sequence longer than the kernel window at a
        non-fading condition.
    """
    r_max = _order(kernels, order)
    u = _flap(flap, "flap")
    x = _state(x0)
    past = _flap(past_flap, "past_flap") if past_flap is not None else None
    if not kernels.fading_memory and u.size > kernels.max_memory_steps:
        raise ConfigError(f"flap sequence of {u.size} steps exceeds the {kernels.max_memory_steps}-step window "
                          f"of a kernel set without fading memory (airspeed {kernels.airspeed:g} m/s)")
    y = free_response(kernels, x, u.size)
    for r in range(1, r_max + 1):
        basis = kernels.bases[r - 1]
        coeff = kernels.coefficients[r - 1]
        if past is None or r == 1:
            # Order 1 is linear: the past's contribution cancels in the increment.
            y += term_values(r, filter_bank(u, basis), coeff)
        else:
            z_all = filter_bank(u, basis, past)
            z_past = filter_bank(np.zeros(u.size), basis, past)
            y += term_values(r, z_all, coeff) - term_values(r, z_past, coeff)
    return y[0], y[1]


def nodal_interpolation(horizon_steps: int, node_spacing_steps: int, *, with_end: bool = False) -> np.ndarray:
    """Matrix P of linear interpolation between equally spaced flap nodes.

    Node q sits at sample ``q * node_spacing_steps``, q = 0 .. H/spacing;
    the flap held over step j is the interpolated value at sample j. For a
    4 s horizon at dt = 0.01 s with 0.25 s spacing: ``nodal_interpolation(400,
    25)`` has shape (400, 17). Node 0 is the flap over the first step (hold
    it at the applied flap by moving its column into ``offset``).

    Parameters
    ----------
    horizon_steps, node_spacing_steps:
        H and the node spacing, in steps (H a multiple of the spacing).
    with_end:
        Add row H, the last node (the MPC's flap cost and plan use samples 0..H).

    Returns
    -------
    ndarray, shape (horizon_steps (+ 1 with ``with_end``), horizon_steps // node_spacing_steps + 1)
    """
    for value, name in ((horizon_steps, "horizon_steps"), (node_spacing_steps, "node_spacing_steps")):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ConfigError(f"{name} must be an integer >= 1, got {value!r}")
    if horizon_steps % node_spacing_steps:
        raise ConfigError(f"horizon_steps ({horizon_steps}) must be a multiple of node_spacing_steps "
                          f"({node_spacing_steps})")
    n_nodes = horizon_steps // node_spacing_steps + 1
    rows = np.arange(horizon_steps + 1 if with_end else horizon_steps)
    j = rows / node_spacing_steps
    lower = np.minimum(np.floor(j).astype(int), n_nodes - 1)
    frac = j - lower
    P = np.zeros((rows.size, n_nodes))
    P[rows, lower] = 1.0 - frac
    upper = np.minimum(lower + 1, n_nodes - 1)
    P[rows, upper] += frac
    return P


@dataclass(frozen=True)
class Prediction:
    """Prediction over the horizon (samples 1..H) and, optionally, its Jacobian.

    Attributes
    ----------
    pitch:
        Shape (H,), rad.
    plunge:
        Shape (H,), m.
    d_pitch:
        d pitch / d nodes, shape (H, n_nodes), rad per rad; None if not asked.
    d_plunge:
        d plunge / d nodes, shape (H, n_nodes), m per rad; None if not asked.
    """

    pitch: np.ndarray
    plunge: np.ndarray
    d_pitch: np.ndarray | None = None
    d_plunge: np.ndarray | None = None


@dataclass(frozen=True)
class LinearPrediction:
    """Order 1 in the MPC (:class:`volterra_mpc.controller.VolterraMPC`): the prediction is affine in the state
    and the nodes; its fixed parts, in the cost's units.

    Samples 1..N; pitch in deg, plunge in mm, nodes in deg, the state SI.
    """

    pitch_at_rest: np.ndarray
    """Pitch for a zero state and zero nodes, deg, shape (N,)."""
    plunge_at_rest: np.ndarray
    """Plunge for a zero state and zero nodes, mm, shape (N,)."""
    pitch_per_state: np.ndarray
    """Pitch per unit of each SI state component, shape (N, 4)."""
    plunge_per_state: np.ndarray
    """Plunge per unit of each SI state component, shape (N, 4)."""
    d_pitch: np.ndarray
    """Pitch per node, deg/deg, shape (N, n_nodes)."""
    d_plunge: np.ndarray
    """Plunge per node, mm/deg, shape (N, n_nodes)."""
    residual_jacobian: np.ndarray
    """Jacobian of the cost's residual vector with respect to the nodes (constant)."""
    hessian: np.ndarray
    """The QP's Hessian, 2 R'R."""
    shift_response: np.ndarray
    """Nodes per degree of reference shift where no constraint is active, deg/deg, shape (n_nodes,): the QP's
    gradient is affine in the pitch reference, so its unconstrained minimiser is too."""


class PredictionContext(Protocol):
    """One prediction instant: the state (and past flap) fixed, the nodes free.

    What every prediction's ``prepare`` returns: :meth:`Predictor.prepare`
    and the MPC's models (:mod:`volterra_mpc.models`). ``evaluate`` may be
    called many times per control tick (optimiser iterations).
    """

    def evaluate(self, nodes: np.ndarray) -> Prediction:
        """Pitch (rad) and plunge (m) at samples 1..H, with their Jacobian, for these node values (rad)."""


class PredictorContext:
    """The :class:`PredictionContext` of a :class:`Predictor`: everything about one instant that does not
    depend on the nodes.

    Built by :meth:`Predictor.prepare` once per control tick (cost: a few
    filterings of length H); then :meth:`predict` / :meth:`evaluate` can be
    called many times per tick (optimiser iterations).
    """

    def __init__(self, predictor: "Predictor", x0: np.ndarray, past: np.ndarray | None,
                 offset: np.ndarray) -> None:
        self.predictor = predictor
        pr = predictor
        H = pr.horizon_steps
        y = free_response(pr.kernels, x0, H)[:, 1:]
        has_offset = bool(np.any(offset != 0.0))
        self._offset_filtered: list[np.ndarray | None] = [None]
        for r in range(1, pr.order + 1):
            basis = pr.kernels.bases[r - 1]
            coeff = pr.kernels.coefficients[r - 1]
            # The MPC usually passes no offset: skip filtering zeros.
            z_off = filter_bank(offset, basis)[1:] if has_offset else np.zeros((H, basis.shape[1]))
            if r == 1:
                y = y + term_values(1, z_off, coeff)
                self._offset_filtered.append(None)
                continue
            if past is not None:
                z_past = filter_bank(np.zeros(H), basis, past)[1:]
                y = y - term_values(r, z_past, coeff)
                z_off = z_off + z_past
            self._offset_filtered.append(z_off)
        # Order 2 is an exact quadratic in the nodes: z = G q + b gives
        # z C z = q (G C G) q + 2 q G C b + b C b; the first matrix is fixed
        # (Predictor), the linear and constant parts are fixed here.
        self._order2_linear = np.zeros((2, H, pr.n_nodes))
        if pr.order >= 2:
            b = self._offset_filtered[2]
            g = pr._filtered[2].reshape(H, b.shape[1], pr.n_nodes)
            cb = np.einsum("oij,tj->oti", pr.kernels.coefficients[1], b, optimize=True)
            self._order2_linear = 2.0 * np.einsum("oti,tiq->otq", cb, g, optimize=True)
            y = y + np.einsum("oti,ti->ot", cb, b)
        self._constant = y  # (2, H): everything but the node-dependent terms

    def evaluate(self, nodes: np.ndarray, *, jacobian: bool = True) -> Prediction:
        """Prediction at samples 1..H for these node values (rad), with the Jacobian if asked."""
        pr = self.predictor
        q = np.asarray(nodes, dtype=float).reshape(-1)
        if q.shape != (pr.n_nodes,):
            raise ConfigError(f"nodes must have {pr.n_nodes} values (rad), got shape {np.shape(nodes)}")
        H = pr.horizon_steps
        nn = pr.n_nodes
        y = self._constant + pr._linear @ q
        jac = pr._linear.copy() if jacobian else None
        if pr.order >= 2:
            qq = (pr._quadratic @ q).reshape(2, H, nn)  # (G C G) q per output and sample
            y = y + qq @ q + self._order2_linear @ q
            if jacobian:
                jac = jac + 2.0 * qq + self._order2_linear
        if pr.order >= 3:
            g = pr._filtered[3]  # (H * N, n_nodes)
            n = pr.kernels.bases[2].shape[1]
            z = (g @ q).reshape(H, n) + self._offset_filtered[3]
            zz = (z[:, :, None] * z[:, None, :]).reshape(H, n * n)
            # (C z z)_i per output and sample; C3 is small (N3 <= ~10), so this beats a nodal cubic form.
            czz = zz @ pr._cubic  # (2, H, N)
            y = y + np.sum(czz * z, axis=2)
            if jacobian:
                jac = jac + 3.0 * (czz[:, :, None, :] @ g.reshape(H, n, nn))[:, :, 0, :]
        if jacobian:
            assert jac is not None
            return Prediction(y[0], y[1], jac[0], jac[1])
        return Prediction(y[0], y[1])

    def predict(self, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(pitch rad, plunge m), each shape (H,), at samples 1..H."""
        p = self.evaluate(nodes, jacobian=False)
        return p.pitch, p.plunge

    def jacobian(self, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(d pitch/d nodes, d plunge/d nodes), each shape (H, n_nodes)."""
        p = self.evaluate(nodes, jacobian=True)
        assert p.d_pitch is not None and p.d_plunge is not None
        return p.d_pitch, p.d_plunge


class Predictor:
    """Volterra prediction over a fixed horizon for a linearly parameterised flap.

    The future flap over the horizon is ``u = P @ nodes + offset`` (rad),
    ``u[j]`` held over step j = 0..H-1. At construction the basis of every
    order is projected onto the columns of ``P`` (``G_r[n, i, q]`` = basis
    function i filtered over column q, at sample n); order 1 collapses to a
    fixed (2, H, n_nodes) matrix and order 2 to fixed (2, H, n_nodes,
    n_nodes) quadratic forms ``G^T C2 G`` (order 2 is exactly quadratic in
    the nodes). Per evaluation the cost is then 2 H n_nodes (order 1) +
    2 H n_nodes**2 (order 2) + about H (3 N3 n_nodes + 2 N3**3) (order 3)
    multiply-adds, Jacobian included: for 4 s, 17 nodes and the shipped
    6 m/s order-3 set about 0.6 M, about 0.3 ms in numpy, against 14 k
    (10 us) for order 1 (see bench/bench_kernels.py). :meth:`prepare`
    (once per tick) filters the past flap and the offset: about 1-4 ms.
    Construction (once) is 20-400 ms.

    Parameters
    ----------
    kernels:
        Kernel set (its dt is the step of the horizon).
    P:
        Parameterisation, shape (H, n_nodes); see :func:`nodal_interpolation`.
    order:
        Highest Volterra order used (default: the set's order).

    Raises
    ------
    ConfigError
        Bad shapes, or a horizon longer than the window of a non-fading set.

    Examples
    --------
    >>> P = nodal_interpolation(400, 25)                 # 4 s, 17 nodes
    >>> pred = Predictor(kernels, P)
    >>> ctx = pred.prepare(x0, past_flap=applied[-400:])  # once per tick
    >>> p = ctx.evaluate(nodes)                           # many times per tick
    >>> p.pitch.shape, p.d_pitch.shape
    ((400,), (400, 17))
    """

    def __init__(self, kernels: KernelSet, P: np.ndarray, *, order: int | None = None) -> None:
        if not isinstance(kernels, KernelSet):
            raise ConfigError(f"kernels must be a KernelSet, got {type(kernels).__name__}")
        P = np.asarray(P, dtype=float)
        if P.ndim != 2 or P.shape[0] < 1 or P.shape[1] < 1 or not np.all(np.isfinite(P)):
            raise ConfigError(f"P must be a finite (horizon_steps, n_nodes) matrix, got shape {P.shape}")
        self.kernels = kernels
        self.order = _order(kernels, order)
        self.P = P
        self.horizon_steps, self.n_nodes = P.shape
        if not kernels.fading_memory and self.horizon_steps > kernels.max_memory_steps:
            raise ConfigError(f"horizon of {self.horizon_steps} steps exceeds the {kernels.max_memory_steps}-step "
                              f"window of a kernel set without fading memory (airspeed {kernels.airspeed:g} m/s)")
        H = self.horizon_steps
        #: Orders 2, 3: the basis filtered over each column of P, (H * basis size, n_nodes).
        self._filtered: dict[int, np.ndarray] = {}
        #: Order 1 as one matrix: output per node, (2, H, n_nodes).
        self._linear = np.zeros((2, H, self.n_nodes))
        for r in range(1, self.order + 1):
            basis = kernels.bases[r - 1]
            n = basis.shape[1]
            g = np.empty((H, n, self.n_nodes))
            for qi in range(self.n_nodes):
                g[:, :, qi] = filter_bank(P[:, qi], basis)[1:]
            if r == 1:
                self._linear = np.einsum("oi,tiq->otq", kernels.coefficients[0], g)
            else:
                self._filtered[r] = g.reshape(H * n, self.n_nodes)
            if r == 2:  # the quadratic forms G' C2 G per output and sample, stacked for one product
                q2 = np.einsum("tiq,oij,tjp->otqp", g, kernels.coefficients[1], g, optimize=True)
                self._quadratic = np.ascontiguousarray(q2.reshape(2 * H * self.n_nodes, self.n_nodes))
            if r == 3:  # C3 as (2, N3^2, N3): (z z') C3 per output in one product
                self._cubic = np.ascontiguousarray(kernels.coefficients[2].reshape(2, n * n, n))

    @property
    def dt(self) -> float:
        """Time step, s."""
        return self.kernels.dt

    def prepare(self, x0: np.ndarray | None, past_flap: np.ndarray | None = None,
                offset: np.ndarray | None = None) -> PredictorContext:
        """Fix the state, past flap and offset of one prediction instant.

        Parameters
        ----------
        x0:
            State at sample 0, SI (None: rest).
        past_flap:
            Flap applied before sample 0, rad, most recent last; only the
            last ``max memory`` samples matter. None: Eq. 3.17 as printed.
        offset:
            Node-independent part of the future flap, shape (H,), rad (None: 0).
        """
        x = _state(x0)
        past = _flap(past_flap, "past_flap") if past_flap is not None else None
        off = _flap(offset, "offset", self.horizon_steps) if offset is not None else np.zeros(self.horizon_steps)
        return PredictorContext(self, x, past, off)

    def predict(self, x0: np.ndarray | None, nodes: np.ndarray, past_flap: np.ndarray | None = None,
                offset: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """One-shot (pitch rad, plunge m) at samples 1..H; see :meth:`prepare`."""
        return self.prepare(x0, past_flap, offset).predict(nodes)

    def jacobian(self, x0: np.ndarray | None, nodes: np.ndarray, past_flap: np.ndarray | None = None,
                 offset: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """One-shot (d pitch/d nodes, d plunge/d nodes), each (H, n_nodes); see :meth:`prepare`."""
        return self.prepare(x0, past_flap, offset).jacobian(nodes)
