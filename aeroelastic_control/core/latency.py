"""Latency statistics of the control loop: nearest-rank percentiles and a fixed-bin histogram. No ROS, no numpy.

One definition for the simulator (which times each state it publishes against the arrival of the mux's answer
to it, :class:`LatencyHistogram`) and for the analysis of a bag (which times the recorder's receipts of a state
and of the forwarded command, :func:`latency_stats`); docs/realtime.md says what each measures.

Percentiles are nearest-rank: the p-th percentile of n samples is the ``ceil(p / 100 * n)``-th smallest (a value
that was measured, never an interpolation; numpy's ``method="inverted_cdf"``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

DISPLAY_EDGES_MS: tuple[float, ...] = (0.5, 1.0, 2.0, 3.0, 5.0, 10.0, 20.0)
"""Upper edges of the coarse bins shown in diagnostics and printed by the benchmark, ms (a last bin holds the rest)."""

BIN_MS = 0.01
"""Width of the simulator's fine bins, ms: the resolution of the percentiles it reports."""
FINE_BINS = 5000
"""Fine bins cover 0 to ``FINE_BINS * BIN_MS`` = 50 ms; later answers fall in an overflow bin (the max stays exact)."""


def nearest_rank(sorted_values: list[float], p: float) -> float:
    """The p-th percentile (0 < p <= 100) of ascending ``sorted_values`` by nearest rank; NaN when empty."""
    if not sorted_values:
        return math.nan
    rank = max(1, math.ceil(p / 100.0 * len(sorted_values)))
    return sorted_values[min(rank, len(sorted_values)) - 1]


@dataclass(frozen=True)
class LatencyStats:
    """Median, 99th percentile and maximum of a set of latencies, ms (NaN without samples), and their number."""

    p50: float
    p99: float
    max: float
    count: int

    def to_json(self) -> dict[str, float]:
        """``{"p50", "p99", "max"}`` in ms (what ``analyze --json`` prints as ``latency_ms``)."""
        return {"p50": self.p50, "p99": self.p99, "max": self.max}


def latency_stats(values_ms: Iterable[float]) -> LatencyStats:
    """Statistics of the finite values of ``values_ms`` (ms)."""
    ordered = sorted(v for v in values_ms if math.isfinite(v))
    return LatencyStats(nearest_rank(ordered, 50.0), nearest_rank(ordered, 99.0),
                        ordered[-1] if ordered else math.nan, len(ordered))


def display_counts(values_ms: Iterable[float]) -> list[int]:
    """Samples per coarse bin of :data:`DISPLAY_EDGES_MS` (the last bin: at or above the last edge)."""
    counts = [0] * (len(DISPLAY_EDGES_MS) + 1)
    for v in values_ms:
        if math.isfinite(v):
            counts[_display_bin(v)] += 1
    return counts


def display_text(counts: list[int]) -> str:
    """Coarse counts as ``"<0.5:12 0.5-1:3 ... >=20:0"`` (bins in ms)."""
    labels = [f"<{DISPLAY_EDGES_MS[0]:g}"]
    labels += [f"{a:g}-{b:g}" for a, b in zip(DISPLAY_EDGES_MS, DISPLAY_EDGES_MS[1:])]
    labels.append(f">={DISPLAY_EDGES_MS[-1]:g}")
    return " ".join(f"{label}:{n}" for label, n in zip(labels, counts))


def _display_bin(v: float) -> int:
    for i, edge in enumerate(DISPLAY_EDGES_MS):
        if v < edge:
            return i
    return len(DISPLAY_EDGES_MS)


class LatencyHistogram:
    """Latencies counted in fixed bins of :data:`BIN_MS` (constant time and memory per sample, for a 100 Hz loop).

    :meth:`stats` gives nearest-rank percentiles to the bin's upper edge (at most :data:`BIN_MS` above the
    exact value) and the exact maximum.
    """

    def __init__(self) -> None:
        self.fine = [0] * (FINE_BINS + 1)
        self.coarse = [0] * (len(DISPLAY_EDGES_MS) + 1)
        self.count = 0
        self.max = math.nan

    def add(self, ms: float) -> None:
        """Count one latency, ms (negative values, impossible on a monotonic clock, count as 0)."""
        ms = max(0.0, float(ms))
        self.fine[min(int(ms / BIN_MS), FINE_BINS)] += 1
        self.coarse[_display_bin(ms)] += 1
        self.count += 1
        self.max = ms if not self.max >= ms else self.max

    def percentile(self, p: float) -> float:
        """Nearest-rank p-th percentile to the upper edge of its bin, ms (the max if it is in the overflow bin)."""
        if not self.count:
            return math.nan
        rank = max(1, math.ceil(p / 100.0 * self.count))
        seen = 0
        for i, n in enumerate(self.fine):
            seen += n
            if seen >= rank:
                return self.max if i == FINE_BINS else min((i + 1) * BIN_MS, self.max)
        return self.max

    def stats(self) -> LatencyStats:
        return LatencyStats(self.percentile(50.0), self.percentile(99.0), self.max, self.count)

    def text(self) -> str:
        """The coarse histogram (:func:`display_text`)."""
        return display_text(self.coarse)
