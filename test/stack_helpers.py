"""Helpers of the end-to-end stack tests: a background ``aeroelastic run --ros`` and its processes."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
CLI = [sys.executable, "-m", "aeroelastic_control.cli"]
DEMO = ROOT / "config" / "scenarios" / "demo_switch.yaml"


def demo_variant(path: Path, **changes) -> Path:
    """The demo scenario with top-level keys changed, written to ``path``."""
    doc = yaml.safe_load(DEMO.read_text())
    doc.update(changes)
    path.write_text(yaml.safe_dump(doc))
    return path


def start_ros_run(scenario: Path, bag: Path) -> subprocess.Popen:
    """``aeroelastic run SCENARIO --ros --out BAG --json`` in the background, in its own session."""
    return subprocess.Popen(CLI + ["run", str(scenario), "--ros", "--out", str(bag), "--json"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)


def wait_for_bag_bytes(bag: Path, proc: subprocess.Popen, min_bytes: int, timeout: float = 120.0) -> None:
    """Until the recorder has written ``min_bytes`` of the run (chunks reach the file as they close)."""
    mcap = bag / f"{bag.name}_0.mcap"
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if mcap.exists() and mcap.stat().st_size >= min_bytes:
            return
        if proc.poll() is not None:
            pytest.fail(f"run ended early: {proc.communicate()}")
        time.sleep(0.05)
    pytest.fail("the run did not start")


def pids_with(*markers: str) -> list[int]:
    """Processes whose command line holds every one of ``markers`` (e.g. a test's scenario path)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if all(m in cmd for m in markers):
            pids.append(int(entry.name))
    return pids
