"""A tuning study's record, DIR/result.yaml: what made the study and what it found, checked when read.

``aeroelastic tune`` writes it beside ``best.yaml`` (:func:`aeroelastic_control.studies.tune_output.write_outputs`):
the space file and every scenario file with their SHA-256 digests, the sampler, the seed, the trials and their
statuses, the objective and its direction, the physical limits, the best trial (number, value, tuned values,
metrics), the digest of ``best.yaml`` and the command that reproduces the study. The studies shipped in
``config/tuning/results/<study>/`` are read through :func:`read_result` by ``aeroelastic report``: its "our best
MPC" and "best LQR (tuned)" columns run each study's ``best.yaml``. A record whose space file, scenario file or
``best.yaml`` has changed since the study is *stale*: :attr:`TuneResult.stale` says so in one line (with the
command to run again), and :meth:`TuneResult.check` raises it as a :class:`ConfigError`.

This module imports no Optuna (the report reads records without the ``tune`` extra).
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import yaml

from aeroelastic_control.core import safe_yaml
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.paths import package_root

RESULT, BEST = "result.yaml", "best.yaml"
#: Where the shipped studies' results are, relative to the package root (one directory per space file's stem).
SHIPPED_RESULTS = os.path.join("config", "tuning", "results")


def file_digest(path: str) -> str:
    """SHA-256 of a file's bytes, hex."""
    with open(path, "rb") as fh:
        return hashlib.sha256(fh.read()).hexdigest()


def shown_path(path: str) -> str:
    """``path`` relative to the package root when it is inside it (a record stays valid in another checkout)."""
    path, root = os.path.abspath(path), package_root()
    return os.path.relpath(path, root) if os.path.commonpath([path, root]) == root else path


def _resolved(path: str) -> str:
    return path if os.path.isabs(path) else os.path.join(package_root(), path)


def reproduce_command(space: str, scenario: str, trials: int, seed: int, sampler: str, out: str) -> str:
    """The ``aeroelastic tune`` command line that reruns a study (``--jobs 1``: the same trials)."""
    extra = "" if sampler == "tpe" else f" --sampler {sampler}"
    return f"aeroelastic tune {scenario} --space {space} --trials {trials} --seed {seed}{extra} --out {out}"


def result_record(*, space: str, scenarios: Sequence[str], sampler: str, seed: int, trials: int,
                  statuses: Mapping[str, int], objective: str, direction: str, limits: Mapping[str, float],
                  best: Mapping[str, Any], best_file: str, out_dir: str) -> dict[str, Any]:
    """The record of a finished study (``best``: ``trial``, ``value``, ``params``, ``metrics``)."""
    return {"space": shown_path(space), "space_sha256": file_digest(space),
            "scenarios": {shown_path(s): file_digest(s) for s in scenarios},
            "sampler": sampler, "seed": seed, "trials": trials, "statuses": dict(sorted(statuses.items())),
            "objective": objective, "direction": direction, "limits_deg": dict(limits),
            "best": dict(best), "best_yaml_sha256": file_digest(best_file),
            "command": reproduce_command(shown_path(space), shown_path(scenarios[0]), trials, seed, sampler,
                                         shown_path(out_dir))}


def write_record(record: Mapping[str, Any], out_dir: str) -> str:
    path = os.path.join(out_dir, RESULT)
    header = ("# aeroelastic tune: the study's record (docs/tuning.md, \"Shipped results\"); the digests say which\n"
              "# space, scenario and best.yaml it belongs to (aeroelastic report refuses a stale one).\n")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(header + yaml.safe_dump(dict(record), sort_keys=False))
    return path


@dataclass(frozen=True)
class TuneResult:
    """A study's record as read from ``directory`` (see the module docstring)."""

    directory: str
    record: dict[str, Any]
    stale: str | None
    """Why the record no longer belongs to its files (one line, with the command to run again), or None."""

    @property
    def name(self) -> str:
        return os.path.basename(os.path.normpath(self.directory))

    @property
    def command(self) -> str:
        return str(self.record["command"])

    @property
    def best_params(self) -> dict[str, Any]:
        return dict(self.record["best"]["params"])

    def check(self) -> "TuneResult":
        """Self, or the :class:`ConfigError` of a stale record."""
        if self.stale:
            raise ConfigError(self.stale)
        return self

    def document(self) -> dict[str, Any]:
        """``best.yaml``: the scenario with the space's fixed keys and the best trial's values applied."""
        path = os.path.join(self.directory, BEST)
        with open(path, encoding="utf-8") as fh:
            return safe_yaml.load(fh.read(), path)


def _staleness(path: str, record: Mapping[str, Any], directory: str) -> str | None:
    files = [(record["space"], record["space_sha256"]), *record["scenarios"].items(),
             (os.path.join(shown_path(directory), BEST), record["best_yaml_sha256"])]
    for name, digest in files:
        where = _resolved(str(name))
        now = file_digest(where) if os.path.isfile(where) else "missing"
        if now != digest:
            return (f"{shown_path(path)}: stale: {name} is not the file of the study (sha256 {now[:12]}, the "
                    f"study's {str(digest)[:12]}); run the study again: {record['command']}")
    return None


def read_result(directory: str) -> TuneResult:
    """The record in ``directory`` (relative: to the package root); a missing or unreadable record is a
    :class:`ConfigError`, a stale one a result with :attr:`TuneResult.stale` set."""
    directory = _resolved(directory)
    path = os.path.join(directory, RESULT)
    if not os.path.isfile(path):
        raise ConfigError(f"{shown_path(path)}: no tuning result (run the study that writes it: docs/tuning.md)")
    with open(path, encoding="utf-8") as fh:
        record = safe_yaml.load(fh.read(), path)
    keys = ("space", "space_sha256", "scenarios", "best", "best_yaml_sha256", "command")
    if not isinstance(record, dict) or any(k not in record for k in keys) or \
            not isinstance(record["scenarios"], dict) or "params" not in (record["best"] or {}):
        raise ConfigError(f"{shown_path(path)}: not a tuning result (expected the keys {', '.join(keys)})")
    return TuneResult(directory, record, _staleness(path, record, directory))


def shipped_result(study: str) -> TuneResult:
    """The shipped result of a space file of ``config/tuning/`` (by its stem, e.g. ``mpc_u6_regulator``)."""
    return read_result(os.path.join(SHIPPED_RESULTS, study))
