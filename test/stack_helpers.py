"""Helpers of the end-to-end stack tests: a background ``aeroelastic run --ros`` and its processes."""

from __future__ import annotations

import gc
import json
import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import pytest
import yaml

from aeroelastic_control.bag.reader import read_bag
from aeroelastic_control.bag.schema import BagError
from aeroelastic_control.core.contract import STATE_TOPIC

ROOT = Path(__file__).resolve().parent.parent
CLI = [sys.executable, "-m", "aeroelastic_control.cli"]
DEMO = ROOT / "config" / "scenarios" / "demo_switch.yaml"
KILL_TEST_TIMEOUT_S = 1.5
"""The lockstep timeout (scenario key ``lockstep_timeout_s``) of the tests that kill a controller: each state the
dead one misses costs one. The run's 2 s is twice the ~1 s a SIGKILLed peer has stalled a publish inside Fast DDS
(rosrun/plan.py, docs/realtime.md); 1.5 s still absorbs that stall, so the tests' exact miss counts hold."""


def demo_variant(path: Path, **changes) -> Path:
    """The demo scenario with top-level keys changed, written to ``path``."""
    doc = yaml.safe_load(DEMO.read_text())
    doc.update(changes)
    path.write_text(yaml.safe_dump(doc))
    return path


def ros_run_json(scenario: Path, bag: Path, *extra: str, timeout: float = 300.0) -> dict:
    """``aeroelastic run SCENARIO --ros --out BAG --json [EXTRA]``, which must exit 0: its JSON."""
    proc = subprocess.run(CLI + ["run", str(scenario), "--ros", "--out", str(bag), "--json", *extra],
                          capture_output=True, text=True, cwd=ROOT, timeout=timeout)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout)


def start_ros_run(scenario: Path, bag: Path, *extra: str, tmpdir: Path | None = None) -> subprocess.Popen:
    """``aeroelastic run SCENARIO --ros --out BAG --json [EXTRA]`` in the background, in its own session.

    ``tmpdir``: the runner's temporary directory (``TMPDIR``), where it puts the nodes' logs.
    """
    env = dict(os.environ, **({"TMPDIR": str(tmpdir)} if tmpdir is not None else {}))
    return subprocess.Popen(CLI + ["run", str(scenario), "--ros", "--out", str(bag), "--json", *extra], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env=env)


def kept_logs(warnings: list[str], lines: int = 12) -> str:
    """The last ``lines`` of every node log a run kept (its "node logs kept in DIR" warning), for an assertion's
    message: a node that exited non-zero says why there, and the folder is gone with the test machine."""
    out = []
    for w in warnings:
        if w.startswith("node logs kept in "):
            folder = Path(w[len("node logs kept in "):].split(" (")[0])
            for log in sorted(folder.glob("*.log")):
                out.append(f"--- {log.name}\n" + "".join(log.read_text(errors="replace").splitlines(True)[-lines:]))
    return "\n".join(out)


def wait_for_bag_bytes(bag: Path, proc: subprocess.Popen, min_bytes: int, timeout: float = 120.0) -> None:
    """Until the recorder has written ``min_bytes`` of the run (chunks reach the file as they close), states
    among them: the run is going (the nodes' diagnostics alone can fill a chunk during the start-up)."""
    mcap = bag / f"{bag.name}_0.mcap"
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if mcap.exists() and mcap.stat().st_size >= min_bytes:
            try:
                if read_bag(mcap, topics=[STATE_TOPIC]).on(STATE_TOPIC):
                    return
            except BagError:  # the file's first bytes not out yet: look again
                pass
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


def kill_node(marker: Path, node_name: str) -> None:
    """SIGKILL of the run's node ``node_name``, found by its name and a path on its command line (the
    test's scenario file or bag directory)."""
    pids = pids_with(str(marker), f"__node:={node_name}")
    assert len(pids) == 1, (node_name, pids)
    os.kill(pids[0], signal.SIGKILL)


def _stat(pid: int) -> list[str] | None:
    """Fields of ``/proc/<pid>/stat`` after the command name (state first), or None if gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return text[text.rindex(")") + 2:].split()


def child_pids(parent: int) -> list[int]:
    """Live processes whose parent is ``parent`` (read from ``/proc/<pid>/stat``)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            fields = _stat(int(entry.name))
            if fields is not None and fields[0] != "Z" and int(fields[1]) == parent:
                out.append(int(entry.name))
    return sorted(out)


def live_pids(pids: list[int]) -> list[int]:
    """Those of ``pids`` that are still running (not gone, not a zombie waiting to be reaped)."""
    return [pid for pid in pids if (fields := _stat(pid)) is not None and fields[0] != "Z"]


def log_dirs(tmpdir: Path) -> list[Path]:
    """The runner's node-log directories under ``tmpdir``."""
    return sorted(tmpdir.glob("aeroelastic_run_logs_*"))


def spin_until(executor, condition, timeout: float, what: str, proc: subprocess.Popen | None = None) -> None:
    """Spin ``executor`` until ``condition()``; fail naming ``what`` after ``timeout`` s or when ``proc`` has ended."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline or (proc is not None and proc.poll() is not None):
            pytest.fail(f"{what}: not seen within {timeout} s"
                        + (f" (run exit code {proc.poll()})" if proc is not None else ""))
        executor.spin_once(timeout_sec=0.02)


@contextmanager
def cpu_hogs(count: int):
    """``count`` busy processes (``while True: pass``) beside the test's, killed at the end; yields their pids."""
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"], start_new_session=True)
             for _ in range(count)]
    try:
        yield [p.pid for p in procs]
    finally:
        for p in procs:
            p.kill()
            p.wait()


def cpu_seconds(pid: int) -> float:
    """User + system CPU time a live process has used, s (``/proc/<pid>/stat``)."""
    fields = _stat(pid)
    assert fields is not None, pid
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def shutdown_executor(executor) -> None:
    """``executor.shutdown()``, then let go of the generator of ready callbacks a last ``spin_once`` may have
    left suspended (:func:`aeroelastic_control.ros.node_main.destroy_node` says why): call before a node of it
    is destroyed."""
    from aeroelastic_control.ros.node_main import release_ready_callbacks

    release_ready_callbacks(executor)  # before shutdown(), which drops the generator without closing it
    executor.shutdown()
    gc.collect()


def counted(callback, topic: str, calls: list[str]):
    """A subscription's ``callback`` (of message and MessageInfo) that appends ``topic`` to ``calls`` at each call:
    how many callbacks the executor ran (``subscription.callback = counted(subscription.callback, ...)``)."""
    def call(msg, info):
        calls.append(topic)
        callback(msg, info)

    return call


@contextmanager
def controller_node_with_peer(*parameters, ctype: str = "volterra_mpc", name: str = "volterra_mpc", scenario: Path = DEMO,
                       trusted: tuple[str, ...] = (STATE_TOPIC,)):
    """The demo's ``volterra_mpc`` controller node (or controller ``name`` of type ``ctype`` of ``scenario``; run
    ``r1``, more ``parameters`` if given) and a node ``controller_test_peer`` it trusts as the writer of the
    ``trusted`` topics (it plays the simulator), on one executor in this process: ``(node, peer, executor)``."""
    import rclpy
    from rclpy.parameter import Parameter

    from aeroelastic_control.ros.controller_node import ControllerNode

    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = ControllerNode(ctype, name, context=context, parameter_overrides=[
        Parameter("scenario", value=str(scenario)), Parameter("run_id", value="r1"), *parameters,
        Parameter("trusted_writers", value=[f"{topic}=controller_test_peer" for topic in trusted])])
    other = rclpy.create_node("controller_test_peer", context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    try:
        executor.add_node(node)
        executor.add_node(other)
        yield node, other, executor
    finally:
        shutdown_executor(executor)
        other.destroy_node()
        node.destroy_node()
        rclpy.shutdown(context=context)


@contextmanager
def peer(name: str = "test_peer"):
    """An rclpy node and its executor in this test process (the session's isolated ROS domain)."""
    import rclpy

    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = rclpy.create_node(name, context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        shutdown_executor(executor)
        node.destroy_node()
        rclpy.shutdown(context=context)
