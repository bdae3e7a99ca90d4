"""Volterra kernel sets: the typed object, the ``.npz`` file format, padding and sampling.

A kernel set describes, for each output (pitch in rad, plunge in m), the
discrete-time Volterra model of thesis Eq. 3.17 truncated at ``order``:

    y[n] = V0[n] . x0 + sum_k h1[k] u[n-k] + sum_kl h2[k,l] u[n-k] u[n-l]
                      + sum_klm h3[k,l,m] u[n-k] u[n-l] u[n-m]

with lags ``k, l, m = 1 .. M_r`` (the flap u[j], rad, is held over step j)
and ``x0 = [h, alpha, hdot, alphadot]`` the SI state at sample 0.

* ``V0[n, s]`` is the free response of the output at ``n * dt`` per unit of
  initial state component s (superposed linearly, thesis Eqs. 3.9-3.10).
* ``h_r`` is stored in a basis: ``h1[k] = sum_i c1[i] f_i[k]``,
  ``h2[k,l] = sum_ij C2[i,j] f_i[k] f_j[l]`` with C2 symmetric, and
  ``h3[k,l,m] = sum_ijq C3[i,j,q] f_i[k] f_j[l] f_q[m]`` with C3 fully
  symmetric; ``f`` is the order's basis matrix (see :mod:`volterra_mpc.basis`).
  The discrete ``h_r`` include the ``dt**r`` of Eq. 3.17;
  :meth:`KernelSet.sampled` returns the thesis's continuous-time values
  ``V_r = h_r / dt**r``.

File format (``FORMAT_VERSION`` 1): an uncompressed numpy ``.npz`` holding

===============  ===========================  ==================================
array            shape                        meaning
===============  ===========================  ==================================
``metadata``     0-d unicode                  JSON object, see below
``v0``           (2, M0 + 1, 4)               V0 for outputs (pitch, plunge),
                                              samples n = 0..M0, per state
``basis{r}``     (M_r, N_r)                   basis of order r on lags 1..M_r
``c1``           (2, N1)                      order-1 coefficients per output
``c2``           (2, N2, N2)                  symmetric
``c3``           (2, N3, N3, N3)              fully symmetric
===============  ===========================  ==================================

The JSON metadata holds ``format`` (``"aeroelastic_control.volterra_kernels"``),
``format_version``, ``airspeed_m_s``, ``dt_s``, ``order``, ``outputs``,
``output_units``, ``state_names``, ``memory_steps`` (``"v0"``, ``"1"`` ..),
``bases`` (one :class:`~volterra_mpc.basis.BasisSpec` description per
order; its ``memory_steps`` is the identified memory, the matrix may be
longer after padding), ``training_amplitude_rad``, ``fading_memory``,
``validation`` (held-out figures), ``info`` (free-form provenance) and ``aerodynamics``: the
``plant.aerodynamics`` of the plant the kernels were identified on (``quasi_steady`` or ``wagner``; a file
without it, written before the key existed, is read as ``quasi_steady``, the only plant there was).
Arrays are read with ``allow_pickle=False``.
"""

from __future__ import annotations

import json
import math
import os
import warnings
import zipfile
from dataclasses import dataclass, field, replace
from itertools import permutations
from typing import Any, Mapping

import numpy as np
from numpy.lib import format as npy

from aeroelastic_control.core.errors import ConfigError, short_repr
from aeroelastic_sim.unsteady import AERODYNAMICS, QUASI_STEADY
from volterra_mpc.basis import BasisSpec, pad_matrix

FORMAT_NAME = "aeroelastic_control.volterra_kernels"
#: Version of the ``.npz`` layout written by :meth:`KernelSet.save`.
FORMAT_VERSION = 1
#: Output order of every per-output array.
OUTPUTS = ("pitch", "plunge")
OUTPUT_UNITS = ("rad", "m")
STATE_NAMES = ("plunge", "pitch", "plunge_rate", "pitch_rate")
#: Relative tolerance when comparing the file's dt with the running dt.
DT_RTOL = 1e-9
#: Absolute tolerance, m/s, when comparing airspeeds.
AIRSPEED_ATOL = 1e-6
_SYM_TOL = 1e-10
#: Largest total size of a kernel file's arrays once loaded, bytes (the shipped sets hold under 1 MB).
MAX_LOADED_BYTES = 64 * 1024 * 1024
#: Most arrays in a kernel file.
MAX_ARRAYS = 16


class KernelAirspeedWarning(UserWarning):
    """A kernel set is used at an airspeed other than the one it was identified at (model mismatch)."""


def check_npz_size(path: str, where: str) -> None:
    """Refuse an ``.npz`` whose arrays would take more than :data:`MAX_LOADED_BYTES` once loaded.

    Reads only the zip directory and each ``.npy`` member's header (shape and
    dtype), so that a small compressed file that inflates to gigabytes is
    refused before anything is allocated.
    """
    total = 0
    try:
        with zipfile.ZipFile(path) as zf:
            members = [i for i in zf.infolist() if i.filename.endswith(".npy")]
            if len(members) > MAX_ARRAYS:
                raise ConfigError(f"{where}: {len(members)} arrays; a kernel file has at most {MAX_ARRAYS}")
            for info in members:
                with zf.open(info) as fh:
                    version = npy.read_magic(fh)
                    if version == (1, 0):
                        shape, _, dtype = npy.read_array_header_1_0(fh)
                    elif version == (2, 0):
                        shape, _, dtype = npy.read_array_header_2_0(fh)
                    else:
                        raise ConfigError(f"{where}: array {info.filename} has unsupported .npy version {version}")
                total += max(math.prod(shape) * dtype.itemsize, info.file_size)
                if total > MAX_LOADED_BYTES:
                    raise ConfigError(f"{where}: its arrays would take more than {MAX_LOADED_BYTES // 2**20} MB "
                                      f"once loaded ({info.filename}: shape {shape}, {dtype}); refused")
    except ConfigError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise ConfigError(f"{where}: not a readable .npz kernel file ({exc})") from None


def _symmetry_error(c: np.ndarray) -> float:
    """Largest deviation of ``c`` (one output's coefficient array) from full symmetry, relative."""
    scale = max(float(np.abs(c).max()), 1e-300)
    worst = 0.0
    for perm in permutations(range(c.ndim)):
        worst = max(worst, float(np.abs(c - c.transpose(perm)).max()))
    return worst / scale


@dataclass(frozen=True)
class KernelSet:
    """Identified Volterra kernels of pitch and plunge at one airspeed and time step.

    Attributes
    ----------
    airspeed:
        Free-stream velocity U the kernels were identified at, m/s.
    dt:
        Time step, s (flap held over each step).
    v0:
        Zero-order kernels, shape (2, M0 + 1, 4): ``v0[o, n, s]`` is output o
        (pitch rad, plunge m) at ``n * dt`` per unit of initial state s (SI).
    bases:
        Basis matrix per order 1..order, shape (M_r, N_r) on lags 1..M_r.
    basis_specs:
        Description of each basis (family, size, pole, identified memory).
    coefficients:
        Per order r: shape (2, N_r) for r = 1, (2, N_r, N_r) for r = 2,
        (2, N_r, N_r, N_r) for r = 3; symmetric in the basis indices.
    training_amplitude:
        Peak flap amplitude of the training inputs, rad (the model is only
        trusted up to about this amplitude).
    fading_memory:
        False at a non-fading condition (flutter): predictions must then
        stay within the kernel window.
    validation:
        Held-out figures (JSON-ready mapping, e.g. NMSE per input kind).
    info:
        Free-form provenance (plant parameters, training sizes, command).
    aerodynamics:
        The aerodynamic model of the plant identified (``plant.aerodynamics``: ``quasi_steady`` or
        ``wagner``); used on another, the scenario warns of the mismatch.
    """

    airspeed: float
    dt: float
    v0: np.ndarray
    bases: tuple[np.ndarray, ...]
    basis_specs: tuple[BasisSpec, ...]
    coefficients: tuple[np.ndarray, ...]
    training_amplitude: float
    fading_memory: bool = True
    validation: Mapping[str, Any] = field(default_factory=dict)
    info: Mapping[str, Any] = field(default_factory=dict)
    aerodynamics: str = QUASI_STEADY

    def __post_init__(self) -> None:
        if self.aerodynamics not in AERODYNAMICS:
            raise ConfigError(f"kernel set aerodynamics must be one of {', '.join(AERODYNAMICS)}, got "
                              f"{short_repr(self.aerodynamics)}")
        for name in ("airspeed", "dt", "training_amplitude"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) \
                    or not math.isfinite(value) or value <= 0.0:
                raise ConfigError(f"kernel set {name} must be finite and > 0, got {value!r}")
            object.__setattr__(self, name, float(value))
        v0 = np.array(self.v0, dtype=float)
        if v0.ndim != 3 or v0.shape[0] != 2 or v0.shape[2] != 4 or v0.shape[1] < 2:
            raise ConfigError(f"kernel set v0 must have shape (2, M0+1, 4) with M0 >= 1, got {v0.shape}")
        order = len(self.bases)
        if not 1 <= order <= 3:
            raise ConfigError(f"kernel set order must be 1, 2 or 3, got {order}")
        if len(self.basis_specs) != order or len(self.coefficients) != order:
            raise ConfigError(f"kernel set needs one basis spec and one coefficient array per order 1..{order}, "
                              f"got {len(self.basis_specs)} specs and {len(self.coefficients)} arrays")
        bases = []
        coeffs = []
        for r in range(1, order + 1):
            basis = np.array(self.bases[r - 1], dtype=float)
            spec = self.basis_specs[r - 1]
            if not isinstance(spec, BasisSpec):
                raise ConfigError(f"basis_specs[{r - 1}] must be a BasisSpec, got {type(spec).__name__}")
            if basis.ndim != 2 or basis.shape[1] != spec.size or basis.shape[0] < spec.memory_steps:
                raise ConfigError(f"basis{r} must have shape (M >= {spec.memory_steps}, {spec.size}) "
                                  f"as its description says, got {basis.shape}")
            c = np.array(self.coefficients[r - 1], dtype=float)
            want = (2,) + (spec.size,) * r
            if c.shape != want:
                raise ConfigError(f"c{r} must have shape {want}, got {c.shape}")
            if r >= 2:
                for o in range(2):
                    err = _symmetry_error(c[o])
                    if err > _SYM_TOL:
                        raise ConfigError(f"c{r} for {OUTPUTS[o]} is not symmetric (relative error {err:.2e})")
            for arr, label in ((basis, f"basis{r}"), (c, f"c{r}")):
                if not np.all(np.isfinite(arr)):
                    raise ConfigError(f"kernel set {label} contains non-finite values")
            basis.setflags(write=False)
            c.setflags(write=False)
            bases.append(basis)
            coeffs.append(c)
        if not np.all(np.isfinite(v0)):
            raise ConfigError("kernel set v0 contains non-finite values")
        v0.setflags(write=False)
        object.__setattr__(self, "v0", v0)
        object.__setattr__(self, "bases", tuple(bases))
        object.__setattr__(self, "basis_specs", tuple(self.basis_specs))
        object.__setattr__(self, "coefficients", tuple(coeffs))
        object.__setattr__(self, "fading_memory", bool(self.fading_memory))
        # Round-trip through JSON now so that save() cannot fail later on an odd value.
        try:
            object.__setattr__(self, "validation", json.loads(json.dumps(dict(self.validation))))
            object.__setattr__(self, "info", json.loads(json.dumps(dict(self.info))))
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"kernel set validation/info must be JSON-serialisable: {exc}") from None

    # ------------------------------------------------------------------ properties
    @property
    def order(self) -> int:
        """Highest Volterra order present (1..3)."""
        return len(self.bases)

    @property
    def memory_steps(self) -> dict[str, int]:
        """Memory per term in steps: keys ``"v0"``, ``"1"`` .. (current, i.e. after padding)."""
        out = {"v0": int(self.v0.shape[1] - 1)}
        for r, b in enumerate(self.bases, start=1):
            out[str(r)] = int(b.shape[0])
        return out

    @property
    def memory_s(self) -> dict[str, float]:
        """Memory per term in seconds, keys as :attr:`memory_steps`."""
        return {k: v * self.dt for k, v in self.memory_steps.items()}

    @property
    def max_memory_steps(self) -> int:
        """Longest memory over V0..V_order, steps."""
        return max(self.memory_steps.values())

    def coefficient(self, order: int, output: str = "pitch") -> np.ndarray:
        """Coefficient array of ``order`` for ``output`` ("pitch" or "plunge")."""
        return self.coefficients[self._order_index(order)][self._output_index(output)]

    # ------------------------------------------------------------------ checks
    def _order_index(self, order: int) -> int:
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not 1 <= order <= self.order:
            raise ConfigError(f"order must be 1..{self.order} for this kernel set, got {order!r}")
        return int(order) - 1

    @staticmethod
    def _output_index(output: str) -> int:
        if output not in OUTPUTS:
            raise ConfigError(f"output must be one of {OUTPUTS}, got {output!r}")
        return OUTPUTS.index(output)

    def check_compatible(self, *, dt: float | None = None, airspeed: float | None = None,
                         source: str = "kernel set") -> None:
        """Raise :class:`ConfigError` unless the set was identified at this ``dt`` (s) and ``airspeed`` (m/s)."""
        if dt is not None and not math.isclose(self.dt, float(dt), rel_tol=DT_RTOL, abs_tol=0.0):
            raise ConfigError(f"{source} was identified at dt = {self.dt:g} s but the running dt is {float(dt):g} s; "
                              "kernels are tied to their time step: identify a set at this dt")
        if airspeed is not None and abs(self.airspeed - float(airspeed)) > AIRSPEED_ATOL:
            raise ConfigError(f"{source} was identified at airspeed {self.airspeed:g} m/s but the running airspeed "
                              f"is {float(airspeed):g} m/s; Volterra kernels depend on the flight condition: "
                              f"identify a set with `aeroelastic identify --airspeed {float(airspeed):g}`")

    def airspeed_mismatch(self, airspeed: float) -> bool:
        """Whether ``airspeed`` (m/s) differs from the set's own by more than :data:`AIRSPEED_ATOL`."""
        return abs(self.airspeed - float(airspeed)) > AIRSPEED_ATOL

    # ------------------------------------------------------------------ derived sets
    def truncated(self, order: int) -> "KernelSet":
        """The same set keeping only orders 1..``order`` (V0 kept)."""
        k = self._order_index(order) + 1
        return replace(self, bases=self.bases[:k], basis_specs=self.basis_specs[:k],
                       coefficients=self.coefficients[:k])

    def padded(self, memory_s: float | None = None, *, memory_steps: int | None = None) -> "KernelSet":
        """Kernels padded with zeros to a longer memory (thesis §5.3.4).

        Every term (V0 and each order) whose memory is shorter than the
        target is extended; values beyond the old memory are zero, so
        predictions within the old memory are unchanged and the padded
        terms simply stop contributing past it. Give exactly one of
        ``memory_s`` (s) or ``memory_steps``.
        """
        if (memory_s is None) == (memory_steps is None):
            raise ConfigError("padded() needs exactly one of memory_s or memory_steps")
        if memory_s is not None:
            if isinstance(memory_s, bool) or not isinstance(memory_s, (int, float)) or not memory_s > 0:
                raise ConfigError(f"memory_s must be > 0 s, got {memory_s!r}")
            steps = int(round(memory_s / self.dt))
            if not math.isclose(steps * self.dt, memory_s, rel_tol=1e-9, abs_tol=1e-12):
                raise ConfigError(f"memory_s = {memory_s} s is not a whole number of dt = {self.dt} s steps")
        else:
            if isinstance(memory_steps, bool) or not isinstance(memory_steps, (int, np.integer)) or memory_steps < 1:
                raise ConfigError(f"memory_steps must be an integer >= 1, got {memory_steps!r}")
            steps = int(memory_steps)
        if not self.fading_memory:
            # Zeros beyond the window would claim the flutter response stops there.
            raise ConfigError("cannot pad a kernel set without fading memory (its window is all that is known)")
        if steps < self.max_memory_steps:
            raise ConfigError(f"padding target {steps} steps is shorter than the longest memory "
                              f"({self.max_memory_steps} steps)")
        v0 = self.v0
        if v0.shape[1] - 1 < steps:
            v0 = np.concatenate([v0, np.zeros((2, steps + 1 - v0.shape[1], 4))], axis=1)
        bases = tuple(pad_matrix(b, steps) for b in self.bases)
        info = dict(self.info)
        info["padded_to_steps"] = steps
        return replace(self, v0=v0, bases=bases, info=info)

    # ------------------------------------------------------------------ sampled kernels
    def time_grid(self, order: int) -> np.ndarray:
        """Lag times of the sampled kernel of ``order`` (0 for V0: samples 0..M0), s."""
        if order == 0:
            return np.arange(self.v0.shape[1]) * self.dt
        return np.arange(1, self.bases[self._order_index(order)].shape[0] + 1) * self.dt

    def sampled(self, order: int, output: str = "pitch", *, discrete: bool = False) -> np.ndarray:
        """Kernel of ``order`` for ``output`` sampled on :meth:`time_grid`.

        Parameters
        ----------
        order:
            0 (V0, shape (M0 + 1, 4), per unit initial state), 1 (shape (M1,)),
            2 (shape (M2, M2)) or 3 (shape (M3, M3, M3); 8 bytes * M3**3).
        output:
            "pitch" (rad per rad of flap**r) or "plunge" (m per rad**r).
        discrete:
            False (default): the thesis's continuous-time kernel ``V_r``,
            units per s**r, so that ``sum V1[k] u[n-k] dt`` is the response;
            True: the discrete kernel ``h_r = V_r dt**r`` used in the sums.
        """
        o = self._output_index(output)
        if order == 0:
            return np.array(self.v0[o])
        i = self._order_index(order)
        f = self.bases[i]
        c = self.coefficients[i][o]
        if order == 1:
            h = f @ c
        elif order == 2:
            h = f @ c @ f.T
        else:
            h = np.einsum("ijq,ki,lj,mq->klm", c, f, f, f, optimize=True)
        return h if discrete else h / self.dt ** order

    # ------------------------------------------------------------------ file format
    def metadata(self) -> dict[str, Any]:
        """The JSON metadata object written to the file."""
        return {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "airspeed_m_s": self.airspeed,
            "dt_s": self.dt,
            "order": self.order,
            "outputs": list(OUTPUTS),
            "output_units": list(OUTPUT_UNITS),
            "state_names": list(STATE_NAMES),
            "input": "flap",
            "input_unit": "rad",
            "memory_steps": self.memory_steps,
            "bases": [s.to_dict() for s in self.basis_specs],
            "training_amplitude_rad": self.training_amplitude,
            "fading_memory": self.fading_memory,
            "validation": self.validation,
            "info": self.info,
            "aerodynamics": self.aerodynamics,
        }

    def save(self, path: str | os.PathLike[str], *, overwrite: bool = False) -> None:
        """Write the set to ``path`` (``.npz``, format in the module docstring).

        Refuses to replace an existing file unless ``overwrite``.
        """
        path = os.fspath(path)
        if os.path.exists(path) and not overwrite:
            raise ConfigError(f"{path}: file exists (pass overwrite / --force to replace it)")
        arrays: dict[str, np.ndarray] = {"metadata": np.array(json.dumps(self.metadata(), indent=1)),
                                         "v0": self.v0}
        for r in range(1, self.order + 1):
            arrays[f"basis{r}"] = self.bases[r - 1]
            arrays[f"c{r}"] = self.coefficients[r - 1]
        tmp = path + ".tmp"
        # Write then rename, so that a crash never leaves a half-written set under the real name.
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: str | os.PathLike[str], *, dt: float | None = None,
             airspeed: float | None = None) -> "KernelSet":
        """Read a set written by :meth:`save`.

        Parameters
        ----------
        path:
            The ``.npz`` file.
        dt:
            The running time step, s; a set identified at another dt is refused.
        airspeed:
            The running airspeed, m/s; a set identified elsewhere is loaded with a
            :class:`KernelAirspeedWarning` (a model-mismatch study uses it on purpose), not refused.

        Raises
        ------
        ConfigError
            Missing or corrupt file, unknown format or version, inconsistent
            shapes, or a dt mismatch (the message names the file).
        """
        path = os.fspath(path)
        where = f"kernel file {path}"
        arrays = _read_arrays(path, where)
        meta = _read_metadata(arrays, where)
        specs = _stored_bases(meta, arrays, where)
        order = len(specs)
        try:
            kernels = cls(
                airspeed=meta["airspeed_m_s"], dt=meta["dt_s"], v0=arrays["v0"],
                bases=tuple(arrays[f"basis{r}"] for r in range(1, order + 1)),
                basis_specs=specs,
                coefficients=tuple(arrays[f"c{r}"] for r in range(1, order + 1)),
                training_amplitude=meta["training_amplitude_rad"],
                fading_memory=bool(meta.get("fading_memory", True)),
                validation=meta.get("validation", {}) or {},
                info=meta.get("info", {}) or {},
                aerodynamics=meta.get("aerodynamics", QUASI_STEADY),
            )
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        memory = meta.get("memory_steps")
        if memory is not None and memory != kernels.memory_steps:
            raise ConfigError(f"{where}: metadata memory_steps {memory} disagree with the arrays "
                              f"{kernels.memory_steps}")
        kernels.check_compatible(dt=dt, source=where)
        if airspeed is not None and kernels.airspeed_mismatch(airspeed):
            warnings.warn(KernelAirspeedWarning(
                f"{where} was identified at airspeed {kernels.airspeed:g} m/s and is used at {float(airspeed):g} "
                "m/s: its predictions are those of another flight condition (model mismatch)"), stacklevel=2)
        return kernels

    def summary(self) -> dict[str, Any]:
        """Short JSON-ready description (for CLI output and logs)."""
        return {
            "airspeed_m_s": self.airspeed,
            "dt_s": self.dt,
            "order": self.order,
            "memory_s": self.memory_s,
            "bases": [s.to_dict() for s in self.basis_specs],
            "training_amplitude_deg": math.degrees(self.training_amplitude),
            "fading_memory": self.fading_memory,
            "validation": self.validation,
            "aerodynamics": self.aerodynamics,
        }


#: The arrays of the kernel files read last, by (real path, size, modification time, inode): a study that builds
#: many scenarios on one file (``aeroelastic tune``'s checks and trials; each scenario reads its kernels twice, to
#: validate and to build) reads and parses it once. Each read gets copies; a rewritten file is read again.
_READ_CACHE: dict[tuple[str, int, int, int], dict[str, np.ndarray]] = {}
_READ_CACHE_FILES = 8


def _read_arrays(path: str, where: str) -> dict[str, np.ndarray]:
    """Every array of the ``.npz`` file (size-checked first, no pickles), as copies of :data:`_READ_CACHE`'s."""
    if not os.path.isfile(path):
        raise ConfigError(f"{where}: no such file")
    stat = os.stat(path)
    key = (os.path.realpath(path), stat.st_size, stat.st_mtime_ns, stat.st_ino)
    if key not in _READ_CACHE:
        check_npz_size(path, where)
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: np.array(data[k]) for k in data.files}
        except (OSError, ValueError, zipfile.BadZipFile, EOFError, KeyError) as exc:
            raise ConfigError(f"{where}: not a readable .npz kernel file ({exc})") from None
        if len(_READ_CACHE) >= _READ_CACHE_FILES:
            _READ_CACHE.pop(next(iter(_READ_CACHE)))
        _READ_CACHE[key] = arrays
    return {k: v.copy() for k, v in _READ_CACHE[key].items()}


#: Metadata keys a kernel file must have.
_REQUIRED_METADATA = ("order", "bases", "airspeed_m_s", "dt_s", "training_amplitude_rad")


def _read_metadata(arrays: Mapping[str, np.ndarray], where: str) -> dict[str, Any]:
    """The file's JSON metadata, checked for the format, its version and the required keys."""
    if "metadata" not in arrays:
        raise ConfigError(f"{where}: no 'metadata' array; not a kernel file")
    try:
        meta = json.loads(str(arrays["metadata"]))
    except ValueError as exc:
        raise ConfigError(f"{where}: metadata is not valid JSON ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME:
        raise ConfigError(f"{where}: metadata 'format' is {meta.get('format') if isinstance(meta, dict) else None!r},"
                          f" expected {FORMAT_NAME!r}")
    version = meta.get("format_version")
    if version != FORMAT_VERSION:
        raise ConfigError(f"{where}: format_version {version!r} is not supported "
                          f"(this version reads {FORMAT_VERSION})")
    for key in _REQUIRED_METADATA:
        if key not in meta:
            raise ConfigError(f"{where}: metadata lacks key {key!r}")
    return meta


def _stored_bases(meta: Mapping[str, Any], arrays: Mapping[str, np.ndarray], where: str) -> tuple[BasisSpec, ...]:
    """The basis descriptions of the metadata, once every array is there and each stored basis matrix is
    the family it describes (plus zero padding)."""
    order = meta["order"]
    specs_raw = meta["bases"]
    if not isinstance(order, int) or not 1 <= order <= 3:
        raise ConfigError(f"{where}: metadata order must be 1..3, got {order!r}")
    if not isinstance(specs_raw, list) or len(specs_raw) != order:
        raise ConfigError(f"{where}: metadata 'bases' must list {order} basis descriptions")
    needed = ["v0"] + [f"basis{r}" for r in range(1, order + 1)] + [f"c{r}" for r in range(1, order + 1)]
    missing = [k for k in needed if k not in arrays]
    if missing:
        raise ConfigError(f"{where}: missing arrays {missing}")
    specs = tuple(BasisSpec.from_dict(s, where=f"{where}: bases[{i}]") for i, s in enumerate(specs_raw))
    for r, spec in enumerate(specs, start=1):
        stored = arrays[f"basis{r}"]
        if stored.ndim != 2 or stored.shape[1] != spec.size or stored.shape[0] < spec.memory_steps:
            raise ConfigError(f"{where}: basis{r} has shape {stored.shape}, description says "
                              f"({spec.memory_steps}, {spec.size})")
        # The stored matrix is what predictions use; it must be the described family (plus zero padding).
        expected = spec.matrix()
        if not np.allclose(stored[:spec.memory_steps], expected, rtol=1e-9, atol=1e-12) \
                or np.any(stored[spec.memory_steps:] != 0.0):
            raise ConfigError(f"{where}: basis{r} does not match its description {spec.to_dict()}")
    return specs
