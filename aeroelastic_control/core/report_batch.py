"""Per-answer reports batched into one /diagnostics status: diagnostics at a few Hz, nothing lost for the analysis.

A controller node answers every state (100 Hz) and the analysis needs, per answer, the stamp, the solve time,
the solver status and the pitch reference used (exactly, race-free). Publishing one /diagnostics message per
answer costs a DDS message, a serialisation and a callback in every reader of /diagnostics per step; at
``diagnostics_rate_hz`` (10 Hz by default) the node instead publishes one status holding the latest answer's
keys, as before, plus the answers since the last status in the batch keys (:data:`BATCH_KEYS`), values joined
by :data:`SEP`, written as every diagnostics value is (:func:`contract.format_value`: floats exact).
:func:`expand` turns such a status back into one key-value dict per answer, which is what the analysis reads.
No ROS here.
"""

from __future__ import annotations

from typing import Any, Mapping

from aeroelastic_control.core import contract

SEP = "|"
"""Separator of the values in a batch key (never part of a stamp, a number or a solver status)."""

BATCH_KEYS: dict[str, str] = {
    contract.KEY_STAMP: "batch_stamp_ns",
    contract.KEY_SOLVE_TIME: "batch_solve_time_ms",
    contract.KEY_STATUS: "batch_status",
    contract.KEY_REFERENCE: "batch_pitch_ref_rad",
}
"""Per-answer key -> the batch key holding its values for every answer of the batch, in order."""

DEFAULT_RATE_HZ = 10.0
"""Default rate of a controller node's /diagnostics, Hz (<= 0: one status per answer, no batch)."""
MAX_BATCH = 50
"""A batch is published once it holds this many answers, whatever the rate (bounded message size)."""


class ReportBatch:
    """The answers not yet reported: :meth:`add` each, :meth:`take` the batch keys when publishing."""

    def __init__(self) -> None:
        self.records: list[Mapping[str, Any]] = []

    def __len__(self) -> int:
        return len(self.records)

    def add(self, record: Mapping[str, Any]) -> bool:
        """One answer's keys (at least those of :data:`BATCH_KEYS`); True when the batch is full."""
        self.records.append(record)
        return len(self.records) >= MAX_BATCH

    def take(self) -> dict[str, str]:
        """The batch keys of the answers added since the last call, and empty the batch."""
        out = {batch: SEP.join(contract.format_value(r.get(key, "")) for r in self.records)
               for key, batch in BATCH_KEYS.items()}
        self.records = []
        return out


def expand(values: Mapping[str, str]) -> list[dict[str, str]]:
    """A status's key-values as one dict per answer it reports: itself if it holds no batch, else per answer
    its other keys with the batch's values for that answer (a batch whose keys disagree in length: itself)."""
    if BATCH_KEYS[contract.KEY_STAMP] not in values:
        return [dict(values)]
    columns = {key: values.get(batch, "").split(SEP) for key, batch in BATCH_KEYS.items()}
    n = len(columns[contract.KEY_STAMP])
    if any(len(c) != n for c in columns.values()):
        return [dict(values)]
    common = {k: v for k, v in values.items() if k not in BATCH_KEYS.values()}
    return [{**common, **{key: column[i] for key, column in columns.items()}} for i in range(n)]
