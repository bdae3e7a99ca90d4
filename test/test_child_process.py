"""A node's process guard and start gate (aeroelastic_control.child_process), on real child processes.

The probe module records each time its body runs (at import, and as ``__main__`` with its arguments) in a
file, so the test sees when the gated child has imported it and whether it has run.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from aeroelastic_control.child_process import START_GATE_ENV

PROBE = textwrap.dedent("""
    import os
    import sys
    with open(os.environ["PROBE_LOG"], "a") as fh:
        fh.write(f"{__name__} {' '.join(sys.argv[1:]) if __name__ == '__main__' else ''}\\n")
""")


def start(tmp_path: Path, gated: bool) -> tuple[subprocess.Popen, Path]:
    (tmp_path / "probe_pkg").mkdir(exist_ok=True)
    (tmp_path / "probe_pkg" / "__init__.py").write_text("")
    (tmp_path / "probe_pkg" / "gate_probe.py").write_text(PROBE)  # in a package, as a node's module is
    log = tmp_path / "probe.log"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]),
               PROBE_LOG=str(log))
    if gated:
        env[START_GATE_ENV] = "stdin"
    proc = subprocess.Popen([sys.executable, "-m", "aeroelastic_control.child_process", "probe_pkg.gate_probe",
                             "-a", "1"],
                            env=env, stdin=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return proc, log


def lines(log: Path, n: int, timeout: float = 30.0) -> list[str]:
    """The log's lines once it has ``n`` of them (or after ``timeout`` s)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = log.read_text().splitlines() if log.exists() else []
        if len(got) >= n:
            return got
        time.sleep(0.02)
    return log.read_text().splitlines() if log.exists() else []


def test_a_gated_child_imports_its_module_and_runs_it_only_when_let_through(tmp_path):
    proc, log = start(tmp_path, gated=True)
    try:
        assert lines(log, 1) == ["probe_pkg.gate_probe "]      # imported under its own name
        time.sleep(0.3)
        assert lines(log, 1, timeout=0) == ["probe_pkg.gate_probe "] and proc.poll() is None   # waiting, not run
        proc.stdin.write("\n")
        proc.stdin.close()
        assert proc.wait(30) == 0
        assert lines(log, 2) == ["probe_pkg.gate_probe ", "__main__ -a 1"]  # then run once, with its arguments
        assert "RuntimeWarning" not in proc.stderr.read()      # runpy does not find it imported already
    finally:
        proc.kill()


def test_a_child_stopped_at_its_gate_exits_quietly(tmp_path):
    proc, log = start(tmp_path, gated=True)
    try:
        assert lines(log, 1) == ["probe_pkg.gate_probe "]
        proc.send_signal(signal.SIGINT)
        assert proc.wait(30) == 0
        assert proc.stderr.read() == ""               # no traceback
        assert lines(log, 1, timeout=0) == ["probe_pkg.gate_probe "]   # never run
    finally:
        proc.kill()


def test_an_ungated_child_runs_at_once(tmp_path):
    proc, log = start(tmp_path, gated=False)
    try:
        assert proc.wait(30) == 0
        assert lines(log, 1) == ["__main__ -a 1"]
    finally:
        proc.kill()
