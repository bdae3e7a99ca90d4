"""What every subcommand prints and checks the same way: a run's metrics, its progress, the sentence for a run
that did not complete, and whether an output file can be written (one module, so that ``run``, ``run --ros``,
``analyze`` and the studies' subcommands cannot drift apart)."""

from __future__ import annotations

import math
import os
import sys
from typing import Any

from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.run_status import COMPLETED, DIVERGED, HEALTH_KEYS, INTERRUPTED


def _fmt(value: float | None, digits: int = 4) -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def print_metrics(metrics: dict[str, Any], out=None) -> None:
    """Human-readable form of ``run``/``analyze`` metrics (shared by both), on ``out`` (default: ``sys.stdout`` as
    it is at the call, so that a caller's redirection holds)."""
    out = sys.stdout if out is None else out
    print(f"pitch RMSE      {_fmt(metrics['pitch_rmse_deg'])} deg", file=out)
    print(f"control effort  {_fmt(metrics['control_effort_deg'])} deg", file=out)
    if "steps" in metrics:
        print(f"steps           {metrics['steps']}", file=out)
    if "status" in metrics:
        at = metrics.get("diverged_at_s")
        print(f"status          {metrics['status']}{f' at t = {at:g} s' if at is not None else ''}", file=out)
    estimation = metrics.get("estimation")
    if estimation:
        print(f"estimate RMSE   pitch rate {_fmt(estimation['pitch_rate_rmse_deg_s'])} deg/s, pitch "
              f"{_fmt(estimation['pitch_rmse_deg'])} deg", file=out)
        if estimation.get("held_steps"):
            print(f"estimator held  {estimation['held_steps']} steps (measurement not finite)", file=out)
    for key in HEALTH_KEYS[2:]:
        if metrics.get(key):
            print(f"{key.replace('_', ' '):<16}{metrics[key]}", file=out)
    not_ok = {name: n for name, n in (metrics.get("not_ok_steps") or {}).items() if n}
    if not_ok:
        print("not ok steps    " + ", ".join(f"{name} {n}" for name, n in not_ok.items()), file=out)
    st = metrics.get("solve_time_ms")
    if st:
        print(f"solve time      median {st['median']:.3f} ms, p99 {st['p99']:.3f} ms, max {st['max']:.3f} ms",
              file=out)
    segs = metrics.get("segments") or []
    if segs:
        print(f"{'controller':<16} {'t_start':>8} {'t_end':>8} {'RMSE deg':>10} {'CE deg':>10}", file=out)
        for s in segs:
            print(f"{s['controller']:<16} {s['t_start']:8.2f} {s['t_end']:8.2f} {_fmt(s['pitch_rmse_deg']):>10} "
                  f"{_fmt(s['control_effort_deg']):>10}", file=out)


def print_progress(k: int, n: int) -> None:
    """Progress of a run on stderr (one line, rewritten in place)."""
    print(f"\r{100 * k // max(n, 1):3d} % ({k}/{n} steps)", end="", file=sys.stderr, flush=True)


def status_note(metrics: dict[str, Any]) -> str:
    """One sentence for stderr about a run that did not complete (empty for a completed run)."""
    status = metrics.get("status", COMPLETED)
    if status == DIVERGED:
        at = metrics.get("diverged_at_s")
        return (f"diverged at t = {at if at is None else format(at, 'g')} s (state not finite or |pitch| "
                "beyond plant.pitch_stop_deg): metrics cover the samples before")
    if status == INTERRUPTED:
        return "interrupted: metrics cover the steps run so far"
    if status != COMPLETED:
        return f"{status}: metrics cover what was recorded"
    return ""


def check_output_file(path: str, option: str) -> None:
    """:class:`ConfigError` naming ``option`` unless a file can be written at ``path`` (nothing is created)."""
    full = os.path.abspath(path)
    parent = os.path.dirname(full)
    if os.path.isdir(full):
        raise ConfigError(f"{option} {path}: is a directory")
    if not os.path.isdir(parent):
        what = "is not a directory" if os.path.exists(parent) else "does not exist"
        raise ConfigError(f"{option} {path}: {parent} {what}")
    if not os.access(parent, os.W_OK | os.X_OK) or (os.path.exists(full) and not os.access(full, os.W_OK)):
        raise ConfigError(f"{option} {path}: permission denied")
