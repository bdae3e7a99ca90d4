"""One-dimensional kernel bases sampled on the lag grid: discrete Laguerre and cubic B-splines.

A basis of size ``N`` with memory ``M`` steps is an ``(M, N)`` matrix whose
row ``k - 1`` holds the value of every basis function at lag ``k`` (time
``k * dt`` before the output sample), ``k = 1 .. M``. Lag 0 is absent on
purpose: the flap is held over each step (zero-order hold), so the state at
sample ``n`` depends on the flap applied over steps ``0 .. n-1`` only.

Kernels of order ``r`` are expanded in tensor products of one such basis
(``V2[k, l] = sum_ij C[i, j] f_i[k] f_j[l]``, and similarly for ``V3``), so the
model is fixed by the basis matrix and a symmetric coefficient array. A
kernel is zero beyond its basis memory, which is what padding (thesis
§5.3.4) extends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
from scipy.interpolate import BSpline

# scipy.signal is imported in the functions that use it: it takes about 1 s to import, and every node
# that reads a scenario imports this module (to check the MPC's options), most of them never filter.

from aeroelastic_control.core.errors import ConfigError

#: Basis families understood by :class:`BasisSpec`.
BASIS_KINDS = ("laguerre", "bspline")


def _positive_int(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or int(value) < 1:
        raise ConfigError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class BasisSpec:
    """Description of a one-dimensional kernel basis (validated on construction).

    Attributes
    ----------
    kind:
        ``"laguerre"`` (discrete Laguerre functions, infinite support cut at
        the memory; suited to fading memory) or ``"bspline"`` (clamped cubic
        B-splines with uniform knots over the memory window; finite support,
        suited to a non-fading window such as the flutter condition).
    size:
        Number of basis functions N (>= 1).
    memory_steps:
        Memory M in time steps: the kernel is defined on lags 1..M.
    pole:
        Laguerre pole ``p`` in (0, 1) (the decay per step of the first
        function); ignored (must be None) for B-splines.
    """

    kind: str
    size: int
    memory_steps: int
    pole: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in BASIS_KINDS:
            raise ConfigError(f"basis kind must be one of {BASIS_KINDS}, got {self.kind!r}")
        object.__setattr__(self, "size", _positive_int(self.size, "basis size"))
        object.__setattr__(self, "memory_steps", _positive_int(self.memory_steps, "basis memory_steps"))
        if self.kind == "laguerre":
            if isinstance(self.pole, bool) or not isinstance(self.pole, (int, float, np.floating)):
                raise ConfigError(f"laguerre basis needs a pole in (0, 1), got {self.pole!r}")
            pole = float(self.pole)
            if not (0.0 < pole < 1.0):
                raise ConfigError(f"laguerre pole must be in (0, 1), got {self.pole!r}")
            object.__setattr__(self, "pole", pole)
        else:
            if self.pole is not None:
                raise ConfigError(f"bspline basis takes no pole, got {self.pole!r}")
            if self.size < 4:
                raise ConfigError(f"cubic bspline basis needs size >= 4, got {self.size}")
            if self.size > self.memory_steps:
                raise ConfigError(f"bspline size {self.size} exceeds memory_steps {self.memory_steps}")

    def matrix(self) -> np.ndarray:
        """Basis sampled on lags 1..M: array of shape ``(memory_steps, size)``."""
        if self.kind == "laguerre":
            assert self.pole is not None
            return laguerre_matrix(self.size, self.pole, self.memory_steps)
        return bspline_matrix(self.size, self.memory_steps)

    def with_memory(self, memory_steps: int) -> "BasisSpec":
        """Same functions on a longer window; samples beyond the old memory are zero (padding).

        Only the description changes here; the padded matrix is produced by
        :func:`pad_matrix`, because a padded B-spline or truncated Laguerre
        basis is no longer the family's own basis on the longer window.
        """
        return BasisSpec(self.kind, self.size, memory_steps, self.pole)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description."""
        return {"kind": self.kind, "size": self.size, "memory_steps": self.memory_steps, "pole": self.pole}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "basis") -> "BasisSpec":
        """Inverse of :meth:`to_dict`; unknown or missing keys raise :class:`ConfigError`."""
        if not isinstance(data, Mapping):
            raise ConfigError(f"{where} must be a mapping, got {data!r}")
        extra = set(data) - {"kind", "size", "memory_steps", "pole"}
        if extra:
            raise ConfigError(f"{where}: unknown keys {sorted(extra)}")
        try:
            return cls(data["kind"], data["size"], data["memory_steps"], data.get("pole"))
        except KeyError as exc:
            raise ConfigError(f"{where}: missing key {exc.args[0]!r}") from None
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None


def laguerre_matrix(size: int, pole: float, memory_steps: int) -> np.ndarray:
    """Discrete Laguerre functions (orthonormal on lags 1..inf), cut at ``memory_steps``.

    Function 0 is ``sqrt(1 - p^2) p^(k-1)``; function j is function j-1
    passed through the all-pass ``(z^-1 - p) / (1 - p z^-1)``, which keeps
    the set orthonormal and lets each later function reach further back.

    Parameters
    ----------
    size:
        Number of functions N.
    pole:
        Pole p in (0, 1).
    memory_steps:
        Number of lags M.

    Returns
    -------
    ndarray, shape (M, N)
    """
    size = _positive_int(size, "laguerre size")
    memory_steps = _positive_int(memory_steps, "laguerre memory_steps")
    if not (0.0 < pole < 1.0):
        raise ConfigError(f"laguerre pole must be in (0, 1), got {pole!r}")
    out = np.empty((memory_steps, size))
    from scipy import signal  # see the note at the imports

    out[:, 0] = math.sqrt(1.0 - pole * pole) * pole ** np.arange(memory_steps)
    for j in range(1, size):
        out[:, j] = signal.lfilter([-pole, 1.0], [1.0, -pole], out[:, j - 1])
    return out


def bspline_matrix(size: int, memory_steps: int) -> np.ndarray:
    """Clamped cubic B-splines with uniform knots on lags [0, M], sampled at lags 1..M.

    Clamping lets the first function carry a non-zero kernel value near lag
    0 and the last one a non-zero value at the end of the window, where a
    non-fading (flutter) kernel has not decayed.

    Returns
    -------
    ndarray, shape (M, N)
    """
    size = _positive_int(size, "bspline size")
    memory_steps = _positive_int(memory_steps, "bspline memory_steps")
    if size < 4:
        raise ConfigError(f"cubic bspline basis needs size >= 4, got {size}")
    interior = np.linspace(0.0, float(memory_steps), size - 2)
    knots = np.concatenate([[0.0] * 3, interior, [float(memory_steps)] * 3])
    lags = np.arange(1, memory_steps + 1, dtype=float)
    return BSpline.design_matrix(lags, knots, 3).toarray()


def pad_matrix(matrix: np.ndarray, memory_steps: int) -> np.ndarray:
    """Basis matrix extended with zero rows to ``memory_steps`` lags (kernel padding, §5.3.4)."""
    m = matrix.shape[0]
    if memory_steps < m:
        raise ConfigError(f"padding cannot shorten the memory: {memory_steps} < {m} steps")
    return np.vstack([matrix, np.zeros((memory_steps - m, matrix.shape[1]))])


def filter_bank(flap: np.ndarray, matrix: np.ndarray, past: np.ndarray | None = None) -> np.ndarray:
    """Basis-filtered input ``z[t, i] = sum_{k=1..M} matrix[k-1, i] * u[t-k]`` for t = 0..n.

    Parameters
    ----------
    flap:
        Flap sequence u[0..n-1], rad (u[j] held over step j).
    matrix:
        Basis matrix, shape (M, N), see :class:`BasisSpec`.
    past:
        Flap applied before step 0 (most recent last), rad; missing history
        (shorter than M, or None) counts as zero flap, i.e. rest.

    Returns
    -------
    ndarray, shape (n + 1, N)
        Row t pairs with the state sample at time ``t * dt``.
    """
    u = np.asarray(flap, dtype=float).reshape(-1)
    m, nfun = matrix.shape
    history = np.zeros(m)
    if past is not None:
        p = np.asarray(past, dtype=float).reshape(-1)[-m:]
        if p.size:
            history[m - p.size:] = p
    w = np.concatenate([history, u])
    taps = np.vstack([np.zeros((1, nfun)), matrix])
    from scipy import signal  # see the note at the imports

    # FFT convolution: a direct loop costs n*M*N, which dominates identification at 60k samples.
    conv = signal.oaconvolve(w[:, None], taps, mode="full", axes=0)
    return conv[m:m + u.size + 1]
