"""The peers' model file: one ``.npz`` for every model type (issue 30, docs/peers.md).

Arrays of the model plus ``metadata``, a JSON string:

* ``format``: :data:`FORMAT`; ``type``: ``subspace``, ``koopman``, ``sindy`` or ``narx``;
* ``airspeed_m_s``, ``dt_s``: the flight condition and step it was identified at;
* ``source`` (where the record came from), ``record_samples``, ``held_out_nmse`` (multi-step pitch NMSE on
  held-out records, by kind), ``package_versions``, ``options`` (the fit's).

Arrays: ``A``, ``B``, ``C`` and the lift (``lift_kind``; ``lift_matrix``, or ``powers`` and ``scale``, or ``centers``,
``scale`` and ``width``) of a lifted linear model
(subspace, koopman); ``coefficients``, ``powers`` and ``substeps`` of a polynomial field (sindy); ``coefficients``,
``powers`` and ``lags`` of a NARX model (narx).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from aeroelastic_control.core.errors import ConfigError
from volterra_mpc.kernels import AIRSPEED_ATOL
from volterra_mpc.peer_fit import MODEL_TYPES
from volterra_mpc.peer_narx import NarxModel
from volterra_mpc.peer_models import LiftedLinear, Lift, Monomials, PolynomialField

FORMAT = "aeroelastic_peer_model/1"


@dataclass(frozen=True)
class ModelFile:
    """A fitted model and its metadata."""

    kind: str
    model: LiftedLinear | PolynomialField | NarxModel
    airspeed: float
    dt: float
    metadata: dict[str, Any] = field(default_factory=dict)

    def save(self, path: str, *, overwrite: bool = False) -> None:
        """Write to ``path`` (write then rename: never a half-written file under the real name)."""
        if os.path.exists(path) and not overwrite:
            raise ConfigError(f"{path}: file exists (pass overwrite / --force to replace it)")
        meta = {**self.metadata, "format": FORMAT, "type": self.kind, "airspeed_m_s": self.airspeed, "dt_s": self.dt}
        arrays: dict[str, np.ndarray] = {"metadata": np.array(json.dumps(meta, indent=1))}
        m = self.model
        if isinstance(m, LiftedLinear):
            arrays.update(A=m.A, B=m.B, C=m.C, lift_kind=np.array(m.lift.kind))
            if m.lift.kind == "linear":
                arrays["lift_matrix"] = m.lift.matrix
            elif m.lift.kind == "polynomial":
                arrays.update(powers=m.lift.monomials.powers, scale=m.lift.scale)
            else:
                arrays.update(centers=m.lift.centers, scale=m.lift.scale, width=np.array(m.lift.width))
        elif isinstance(m, NarxModel):
            arrays.update(coefficients=m.coefficients, powers=m.powers, lags=np.array(m.lags))
        else:
            arrays.update(coefficients=m.coefficients, powers=m.monomials.powers, substeps=np.array(m.substeps))
        tmp = path + ".tmp"
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
        os.replace(tmp, path)


def load_model_file(path: str, where: str, *, airspeed: float | None = None, dt: float | None = None,
                    kind: str | None = None) -> ModelFile:
    """Read a model file; :class:`ConfigError` naming ``where`` for a missing or foreign file, a model of another
    ``kind`` than asked, or one identified at another ``airspeed`` (m/s) or ``dt`` (s) than the plant's."""
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise ConfigError(f"{where}: {path}: no such file") from None
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{where}: {path}: not a readable model file ({type(exc).__name__})") from None
    try:
        meta = json.loads(str(arrays["metadata"]))
    except (KeyError, ValueError):
        raise ConfigError(f"{where}: {path}: no model metadata (not written by aeroelastic identify --model)") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        found = meta.get("format", "unknown") if isinstance(meta, dict) else "unknown"
        raise ConfigError(f"{where}: {path}: a file of format {found!r}, not a peer model ({FORMAT}; a Volterra "
                          "kernel set goes in kernels: of a volterra_mpc controller)")
    found = meta.get("type")
    if found not in MODEL_TYPES:
        raise ConfigError(f"{where}: {path}: model type {found!r} unknown; expected one of {', '.join(MODEL_TYPES)}")
    if kind is not None and found != kind:
        raise ConfigError(f"{where}: {path}: a {found} model, not the {kind} model asked for")
    file_speed, file_dt = float(meta["airspeed_m_s"]), float(meta["dt_s"])
    if airspeed is not None and abs(file_speed - airspeed) > AIRSPEED_ATOL:
        raise ConfigError(f"{where}: {path}: identified at {file_speed:g} m/s, the plant flies at {airspeed:g} m/s "
                          "(identify the model at the plant's airspeed)")
    if dt is not None and not np.isclose(file_dt, dt, rtol=1e-9, atol=0.0):
        raise ConfigError(f"{where}: {path}: identified with dt {file_dt:g} s, the scenario steps by {dt:g} s")
    try:
        model = _model(found, arrays, file_dt)
    except (KeyError, ValueError, IndexError) as exc:
        raise ConfigError(f"{where}: {path}: damaged {found} model ({type(exc).__name__}: {exc})") from None
    return ModelFile(found, model, file_speed, file_dt, meta)


def _model(kind: str, arrays: dict[str, np.ndarray], dt: float) -> LiftedLinear | PolynomialField | NarxModel:
    if kind == "narx":
        lags = tuple(int(v) for v in np.asarray(arrays["lags"]).reshape(3))
        return NarxModel(np.asarray(arrays["coefficients"], float), np.asarray(arrays["powers"], int), lags, dt)
    if kind == "sindy":
        return PolynomialField(np.asarray(arrays["coefficients"], float), Monomials(arrays["powers"]), dt,
                               int(arrays["substeps"]))
    A, B, C = (np.asarray(arrays[k], float) for k in ("A", "B", "C"))
    if str(arrays["lift_kind"]) == "linear":
        lift = Lift("linear", matrix=np.asarray(arrays["lift_matrix"], float))
    elif str(arrays["lift_kind"]) == "rbf":
        lift = Lift("rbf", scale=np.asarray(arrays["scale"], float), centers=np.asarray(arrays["centers"], float),
                    width=float(arrays["width"]))
    else:
        lift = Lift("polynomial", monomials=Monomials(arrays["powers"]), scale=np.asarray(arrays["scale"], float))
    n_z = A.shape[0]
    if A.shape != (n_z, n_z) or B.shape != (n_z,) or C.shape != (2, n_z) or \
            lift.batch(np.zeros((1, 4))).shape != (1, n_z):
        raise ValueError(f"inconsistent shapes A {A.shape}, B {B.shape}, C {C.shape}")
    return LiftedLinear(A, B, C, lift)
