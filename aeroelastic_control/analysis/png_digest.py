"""A data digest in a PNG: what a figure draws, hashed, written into the file, read back.

A figure cannot go stale unnoticed when the file itself says which data it was drawn from. :func:`digest_of`
hashes plain data (arrays and floats rounded to :data:`DECIMALS` of the plotted unit: a thousandth of a degree,
far below a pixel and far above the last bits in which two machines' floating point differ); :func:`stamp_png`
writes a digest into a PNG as a ``tEXt`` chunk (key :data:`PNG_KEY`), :func:`png_digest` reads it back. Used by
the report's figures (:mod:`aeroelastic_control.report.figure_digest`) and by a run's plot
(:func:`aeroelastic_control.analysis.bag_analysis.plot_run`: the README's ``docs/demo_switch.png``).
"""

from __future__ import annotations

import hashlib
import json
import math
import struct
import zlib
from typing import Any, Iterable

import numpy as np

PNG_KEY = "aeroelastic-data-digest"
"""The ``tEXt`` keyword under which a report PNG carries its data digest."""

DECIMALS = 3
"""Rounding of every plotted value before hashing (deg, mm, s)."""

_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _canonical(value: Any) -> Any:
    """``value`` as JSON-able data, arrays and floats rounded to :data:`DECIMALS`."""
    if isinstance(value, np.ndarray) or (isinstance(value, (list, tuple)) and value and
                                         all(isinstance(v, (float, np.floating)) for v in value)):
        arr = np.round(np.asarray(value, dtype=float), DECIMALS) + 0.0  # + 0.0: no -0.0
        return hashlib.sha256(np.where(np.isfinite(arr), arr, 0.0).tobytes() +
                              np.isfinite(arr).tobytes() + str(arr.shape).encode()).hexdigest()
    if isinstance(value, dict):
        return {str(k): _canonical(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return None if not math.isfinite(value) else round(float(value), DECIMALS) + 0.0
    if isinstance(value, (bool, int, str)) or value is None:
        return value
    return repr(value)


def digest_of(data: Any) -> str:
    """16 hex digits of a SHA-256 of ``data`` (dicts, lists, arrays, numbers, strings), values rounded to
    :data:`DECIMALS`."""
    text = json.dumps(_canonical(data), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def _chunks(data: bytes) -> Iterable[tuple[bytes, bytes, int]]:
    """(type, data, offset of the chunk) of every chunk of a PNG."""
    if data[:8] != _SIGNATURE:
        raise ValueError("not a PNG file")
    pos = 8
    while pos + 8 <= len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        yield kind, data[pos + 8:pos + 8 + length], pos
        pos += 12 + length


def stamp_png(path: str, digest: str) -> None:
    """Write ``digest`` into the PNG at ``path`` as a ``tEXt`` chunk before its end (replacing an older one)."""
    with open(path, "rb") as fh:
        data = fh.read()
    kept, end = [data[:8]], None
    for kind, body, pos in _chunks(data):
        raw = data[pos:pos + 12 + len(body)]
        if kind == b"IEND":
            end = raw
        elif not (kind == b"tEXt" and body.split(b"\0", 1)[0] == PNG_KEY.encode()):
            kept.append(raw)
    if end is None:
        raise ValueError(f"{path}: PNG without an IEND chunk")
    with open(path, "wb") as fh:
        fh.write(b"".join(kept) + _chunk(b"tEXt", PNG_KEY.encode() + b"\0" + digest.encode()) + end)


def png_digest(path: str) -> str | None:
    """The data digest a PNG carries (None: none)."""
    with open(path, "rb") as fh:
        data = fh.read()
    for kind, body, _ in _chunks(data):
        key, _, value = body.partition(b"\0")
        if kind == b"tEXt" and key == PNG_KEY.encode():
            return value.decode("latin-1")
    return None


__all__ = ["DECIMALS", "PNG_KEY", "digest_of", "png_digest", "stamp_png"]
