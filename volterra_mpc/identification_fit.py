"""The least-squares fit of the Volterra kernels V1..V_order, with the basis size chosen on held-out data.

Each kernel of order r is expanded in a basis of its lags
(:mod:`volterra_mpc.basis`); its regressors are the distinct order-r
products of the filtered flap. All orders are fitted together by linear
least squares through accumulated normal equations, once per combination of
candidate basis sizes; the combination with the least pitch error on the
selection records wins and is refitted on training and selection data
together (:func:`fit_kernels`).
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations_with_replacement, permutations
from typing import Any, Callable, Sequence

import numpy as np
from scipy import linalg

from aeroelastic_control.core.errors import ConfigError
from volterra_mpc.basis import BasisSpec, filter_bank

Progress = Callable[[str], None]
"""Receives one line of progress text."""


def quiet(_: str) -> None:
    """A :data:`Progress` that says nothing."""


@dataclass(frozen=True)
class FitRecord:
    """One stretch of data for the kernel fit: flap and outputs, from rest (known zero past)."""

    flap: np.ndarray
    """Flap u[0..n-1], rad."""
    outputs: np.ndarray
    """Shape (n + 1, 2): pitch rad, plunge m at samples 0..n (any V0 part already removed)."""
    first_row: int = 1
    """First sample used in the fit (rows before it are warm-up)."""


@dataclass(frozen=True)
class FitResult:
    """Chosen bases and coefficients, and the basis-selection table."""

    specs: tuple[BasisSpec, ...]
    coefficients: tuple[np.ndarray, ...]
    selection: list[dict[str, Any]]
    training_rows: int
    selection_rows: int


# ---------------------------------------------------------------------------- products of basis functions
def _product_indices(order: int, size: int) -> np.ndarray:
    """Index tuples (i <= j <= ..) of the distinct order-``order`` products of ``size`` functions."""
    return np.array(list(combinations_with_replacement(range(size), order)), dtype=int).reshape(-1, order)


def _products(order: int, filtered: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """The distinct products (columns) of the filtered flap ``filtered`` (rows x basis functions)."""
    out = filtered[:, indices[:, 0]].copy()
    for col in range(1, order):
        out *= filtered[:, indices[:, col]]
    return out


def _symmetric(order: int, size: int, indices: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Symmetric coefficient array whose full sum equals sum theta * distinct products."""
    c = np.zeros((size,) * order)
    for value, index in zip(theta, indices):
        perms = set(permutations(tuple(index)))
        for p in perms:
            c[p] = value / len(perms)
    return c


# ---------------------------------------------------------------------------- normal equations
@dataclass
class _Group:
    """Regressor columns of one (order, basis) pair."""

    order: int
    spec: BasisSpec
    indices: np.ndarray
    """Product index tuples, one per column."""
    matrix: np.ndarray
    """The basis matrix (lags x functions)."""


@dataclass
class NormalEquations:
    """Accumulated normal equations for one set of rows."""

    gram: np.ndarray
    """X^T X, (ncols, ncols)."""
    rhs: np.ndarray
    """X^T Y, (ncols, 2)."""
    output_energy: np.ndarray
    """Sum of Y^2 per output, (2,)."""
    rows: int = 0

    def __add__(self, other: "NormalEquations") -> "NormalEquations":
        return NormalEquations(self.gram + other.gram, self.rhs + other.rhs,
                                self.output_energy + other.output_energy, self.rows + other.rows)


@dataclass(frozen=True)
class _Option:
    """One candidate basis of one order: its columns within a group."""

    spec: BasisSpec
    group: int
    columns: np.ndarray


class KernelDesign:
    """Regressor groups of every candidate basis, with their normal equations."""

    def __init__(self, candidates: list[list[BasisSpec]]) -> None:
        self.groups: list[_Group] = []
        self.options: list[list[_Option]] = []
        """Per order, its candidate bases."""
        for order, specs in enumerate(candidates, start=1):
            self.options.append(self._add_order(order, specs))
        self.offsets = np.cumsum([0] + [len(g.indices) for g in self.groups])
        self.ncols = int(self.offsets[-1])

    def _add_order(self, order: int, specs: list[BasisSpec]) -> list[_Option]:
        options = []
        if specs[0].kind == "laguerre":
            # The smaller Laguerre sizes are prefixes of the larger: compute the
            # largest once and select columns, instead of a group per size.
            biggest = max(specs, key=lambda s: s.size)
            group = len(self.groups)
            indices = _product_indices(order, biggest.size)
            self.groups.append(_Group(order, biggest, indices, biggest.matrix()))
            for spec in specs:
                options.append(_Option(spec, group, np.flatnonzero(np.all(indices < spec.size, axis=1))))
        else:
            for spec in specs:
                group = len(self.groups)
                indices = _product_indices(order, spec.size)
                self.groups.append(_Group(order, spec, indices, spec.matrix()))
                options.append(_Option(spec, group, np.arange(len(indices))))
        return options

    def regressors(self, record: FitRecord) -> tuple[np.ndarray, np.ndarray]:
        """The record's regressor matrix X (rows x every column) and outputs Y (rows x 2)."""
        filtered = [filter_bank(record.flap, g.matrix)[record.first_row:] for g in self.groups]
        return self.products(filtered), record.outputs[record.first_row:]

    def products(self, filtered: Sequence[np.ndarray]) -> np.ndarray:
        """Regressor matrix (rows x every column) from the basis-filtered flap of each group (rows x its
        basis size, in :attr:`groups` order)."""
        return np.hstack([_products(g.order, z, g.indices) for g, z in zip(self.groups, filtered)])

    def normal_equations(self, records: Sequence[FitRecord]) -> NormalEquations:
        n = NormalEquations(np.zeros((self.ncols, self.ncols)), np.zeros((self.ncols, 2)), np.zeros(2))
        for record in records:
            X, Y = self.regressors(record)
            n.gram += X.T @ X
            n.rhs += X.T @ Y
            n.output_energy += np.sum(Y * Y, axis=0)
            n.rows += X.shape[0]
        return n

    def columns(self, choice: Sequence[int]) -> np.ndarray:
        """Columns of one candidate per order (``choice[r - 1]`` indexes the options of order r)."""
        cols = []
        for order_index, option_index in enumerate(choice):
            option = self.options[order_index][option_index]
            cols.append(self.offsets[option.group] + option.columns)
        return np.concatenate(cols)

    def choices(self) -> np.ndarray:
        """Every combination of one candidate per order, one row each."""
        return np.indices([len(o) for o in self.options]).reshape(len(self.options), -1).T


def _solve(normal: NormalEquations, cols: np.ndarray, ridge: float) -> np.ndarray:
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


def _squared_error(normal: NormalEquations, cols: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Sum of squared residuals per output of the fit ``theta`` on the rows of ``normal``."""
    G = normal.gram[np.ix_(cols, cols)]
    b = normal.rhs[cols]
    return np.einsum("io,ij,jo->o", theta, G, theta) - 2.0 * np.sum(theta * b, axis=0) + normal.output_energy


# ---------------------------------------------------------------------------- the fit
def fit_kernels(train: Sequence[FitRecord], select: Sequence[FitRecord], candidates: list[list[BasisSpec]],
                *, ridge: float = 1e-10, progress: Progress = quiet) -> FitResult:
    """Least-squares fit of V1..V_order over every candidate basis combination.

    The combination with the least pitch error on ``select`` (on ``train`` when there is no selection
    data) wins; it is then refitted on ``train`` and ``select`` together.
    """
    if not train:
        raise ConfigError("no training data for the kernel fit")
    design = KernelDesign(candidates)
    progress(f"  building {design.ncols} regressor columns over {len(train) + len(select)} records")
    training = design.normal_equations(train)
    selection = design.normal_equations(select) if select else None
    return fit_normal_equations(design, training, selection, ridge=ridge, progress=progress)


def fit_normal_equations(design: KernelDesign, training: NormalEquations, selection: NormalEquations | None, *,
                         ridge: float = 1e-10, progress: Progress = quiet) -> FitResult:
    """:func:`fit_kernels` from normal equations already accumulated over ``design``'s columns.

    The basis combination with the least pitch error on ``selection`` (on ``training`` when None) wins
    and is refitted on both together. For data whose rows are not records from rest (e.g. the windows
    of :mod:`volterra_mpc.identification_closed_loop`, with V0 eliminated first).
    """
    table, best_error, choice = _select_basis(design, training, selection, ridge)
    theta = _solve(training if selection is None else training + selection, design.columns(choice), ridge)
    specs, coefficients = _coefficients(design, choice, theta)
    progress(f"  chosen basis sizes {[s.size for s in specs]} (selection pitch NMSE {best_error:.3e})")
    return FitResult(specs, coefficients, table, training.rows, selection.rows if selection else 0)


def _select_basis(design: KernelDesign, training: NormalEquations, selection: NormalEquations | None,
                  ridge: float) -> tuple[list[dict[str, Any]], float, tuple[int, ...]]:
    """The selection table (sizes and NMSE per candidate combination), the least pitch NMSE and its choice."""
    judge = selection if selection is not None else training
    table = []
    best: tuple[float, tuple[int, ...]] | None = None
    for choice in design.choices():
        cols = design.columns(choice)
        if len(cols) >= training.rows:
            continue
        theta = _solve(training, cols, ridge)
        err = _squared_error(judge, cols, theta) / judge.output_energy
        sizes = [design.options[r][c].spec.size for r, c in enumerate(choice)]
        table.append({"sizes": sizes, "selection_nmse_pitch": float(err[0]), "selection_nmse_plunge": float(err[1])})
        if best is None or err[0] < best[0]:
            best = (float(err[0]), tuple(int(c) for c in choice))
    if best is None:
        raise ConfigError("too few data rows for any candidate basis size")
    return table, best[0], best[1]


def _coefficients(design: KernelDesign, choice: tuple[int, ...],
                  theta: np.ndarray) -> tuple[tuple[BasisSpec, ...], tuple[np.ndarray, ...]]:
    """The chosen bases and, per order, the coefficient array (symmetric from order 2) per output."""
    specs = []
    coefficients = []
    start = 0
    for order, option_index in enumerate(choice, start=1):
        spec = design.options[order - 1][option_index].spec
        indices = _product_indices(order, spec.size)
        part = theta[start:start + len(indices)]
        start += len(indices)
        coefficients.append(np.stack([part[:, 0], part[:, 1]]) if order == 1 else
                            np.stack([_symmetric(order, spec.size, indices, part[:, o]) for o in range(2)]))
        specs.append(spec)
    return tuple(specs), tuple(coefficients)
