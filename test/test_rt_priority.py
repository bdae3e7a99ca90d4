"""``--rt-priority`` must never take the machine: what a run's processes are given, how they are stopped, and a
real SCHED_FIFO run that fails at start-up (issue 25, point 6).

Real-time throttling may be off (``/proc/sys/kernel/sched_rt_runtime_us`` = 1000000 on the development
machine), so a SCHED_FIFO process that spins holds a core for ever. The end-to-end test runs at priority 1,
the lowest, and its nodes wait (they never spin); a guard kills every process of the run at the end whatever
happened.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from aeroelastic_control.rosrun.child_process import DEATH_SIGNAL_ENV, RT_PRIORITY_ENV
from aeroelastic_control.core import contract
from aeroelastic_control.rosrun.plan import NodeProcess, child_env, controller_process, stop_nodes

from stack_helpers import child_pids, demo_variant, live_pids, log_dirs, pids_with, start_ros_run
from test_child_process import fifo_permitted

CLK_TCK = os.sysconf("SC_CLK_TCK")
WAIT_SHARE = 0.5
"""The most CPU a process of a run may take while it waits for a peer, in cores: 100 Hz polling of the graph,
as before, took 0.1-0.2 on the loaded development machine; a spinning process takes 1."""


# --------------------------------------------------------------------------- what each process is given
def test_the_loop_s_processes_die_by_sigkill_and_take_the_priority_the_recorder_neither():
    env = {"PATH": "/bin", RT_PRIORITY_ENV: "7"}  # a priority inherited from a runner's environment is dropped
    for name, role in ((contract.SIM_NODE, "simulator"), (contract.MUX_NODE, "mux"),
                       (controller_process("lqr"), "controller"), (contract.STACK_CONTAINER, "container")):
        p = NodeProcess(name, [], "", True, role)
        assert child_env(env, p, 3) == {"PATH": "/bin", DEATH_SIGNAL_ENV: "KILL", RT_PRIORITY_ENV: "3"}
        assert child_env(env, p, None) == {"PATH": "/bin", DEATH_SIGNAL_ENV: "KILL"}
    recorder = NodeProcess(contract.RECORDER_NODE, [], "", True, "recorder")  # closes its bag on SIGTERM; never real-time
    assert child_env(env, recorder, 3) == {"PATH": "/bin", DEATH_SIGNAL_ENV: "TERM"}


# --------------------------------------------------------------------------- stopping
IGNORES_SIGINT = "import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); print('up', flush=True); " \
                 "time.sleep(3600)"
TAKES_SIGINT = "import time; print('up', flush=True); time.sleep(3600)"


def test_stop_nodes_kills_what_ignores_sigint_after_the_grace_and_stops_every_process(tmp_path):
    codes = {"recorder_node": TAKES_SIGINT, "lqr_controller": IGNORES_SIGINT, "flap_mux": IGNORES_SIGINT,
             "sim_node": IGNORES_SIGINT}
    roles = {"recorder_node": "recorder", "lqr_controller": "controller", "flap_mux": "mux", "sim_node": "simulator"}
    procs = [NodeProcess(name, [sys.executable, "-c", code], str(tmp_path / f"{name}.log"), True, roles[name])
             for name, code in codes.items()]
    never_started = NodeProcess("estimator_node", [], str(tmp_path / "never.log"), True, "estimator")
    procs.insert(1, never_started)
    try:
        for p in procs:
            if p is not never_started:
                p.start(dict(os.environ))
        for p in procs:  # every handler in place before the signal
            deadline = time.monotonic() + 60
            while p is not never_started and "up" not in p.tail() and time.monotonic() < deadline:
                time.sleep(0.05)
        got = stop_nodes(procs, grace=0.5)
    finally:
        for p in procs:
            if p.alive():
                p.proc.kill()
    assert got == {"sim_node": -signal.SIGKILL, "estimator_node": None, "lqr_controller": -signal.SIGKILL,
                   "flap_mux": -signal.SIGKILL, "recorder_node": -signal.SIGINT}
    assert live_pids([p.proc.pid for p in procs if p.proc is not None]) == []


# --------------------------------------------------------------------------- a real-time run that cannot start
def cpu_s(pid: int) -> float | None:
    """utime + stime of ``pid``, s (None: gone)."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def thread_policies(pid: int) -> set[int]:
    """The scheduling policy of each thread of ``pid``."""
    out = set()
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            text = (task / "stat").read_text()
        except OSError:
            continue
        out.add(int(text[text.rindex(")") + 2:].split()[38]))
    return out


def wait_for(condition, timeout: float, what: str, proc: subprocess.Popen):
    deadline = time.monotonic() + timeout
    while not (value := condition()):
        if time.monotonic() > deadline or proc.poll() is not None:
            pytest.fail(f"{what}: not seen within {timeout} s (run exit code {proc.poll()})")
        time.sleep(0.01)
    return value


@pytest.mark.slow
def test_a_real_time_run_whose_start_fails_waits_without_spinning_and_leaves_nothing_running(tmp_path):
    if not fifo_permitted():
        pytest.skip("SCHED_FIFO is not permitted here")
    scenario = demo_variant(tmp_path / "rt_start_fails.yaml", switches=[], duration=10.0, timing="realtime")
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    proc = start_ros_run(scenario, tmp_path / "bag", "--rt-priority", "1", tmpdir=tmpdir)
    nodes: list[int] = []
    try:
        # The recorder stopped before it joins the graph: the loop's nodes wait for a peer that never comes.
        recorder = wait_for(lambda: pids_with(str(tmp_path), "__node:=recorder_node"), 60, "the recorder", proc)[0]
        os.kill(recorder, signal.SIGSTOP)
        logs = wait_for(lambda: log_dirs(tmpdir), 60, "the nodes' logs", proc)[0]
        ready = {controller_process("volterra_mpc"): "ready, publishing on",
                 controller_process("lqr"): "ready, publishing on", contract.MUX_NODE: "flap mux: controllers"}
        # a node's log file appears when the node starts, after the folder: not there yet is not up yet
        wait_for(lambda: all((log := logs / f"{name}.log").exists() and text in log.read_text()
                             for name, text in ready.items()), 120,
                 "the loop's nodes up", proc)
        nodes = child_pids(proc.pid)  # the processes the runner started
        run = [proc.pid, *nodes]
        loop = [pid for pid in nodes if any(f"__node:={name}" in cmdline(pid) for name in ready)]
        assert len(nodes) == 5 and len(loop) == 3, [cmdline(pid) for pid in nodes]
        for pid in loop:  # every thread of the loop's nodes real-time, none left behind at normal priority
            assert thread_policies(pid) == {os.SCHED_FIFO}, pid
        before, t0 = {pid: cpu_s(pid) for pid in run}, time.monotonic()
        time.sleep(5.0)
        wall = time.monotonic() - t0
        after = {pid: cpu_s(pid) for pid in run}
        assert proc.poll() is None  # still waiting: the 5 s were all waiting
        shares = {pid: (after[pid] - before[pid]) / wall for pid in run if after[pid] is not None}
        assert shares and all(share < WAIT_SHARE for share in shares.values()), shares
        mux = next(pid for pid in loop if f"__node:={contract.MUX_NODE}" in cmdline(pid))
        os.kill(mux, signal.SIGSTOP)  # a real-time node that takes no SIGINT (stopped, as one stuck would be)
        os.kill(recorder, signal.SIGKILL)  # a node that could not start: the run fails, every node is stopped
        out, err = proc.communicate(timeout=120)
    finally:
        for pid in live_pids(nodes) + pids_with(str(tmp_path)):
            os.kill(pid, signal.SIGKILL)
    assert proc.returncode == 1, err
    assert "Traceback" not in err
    assert "aeroelastic run: error: recorder_node exited during start-up (code -9)" in err
    assert out == ""  # no state was recorded: nothing to analyse
    deadline = time.monotonic() + 10  # the runner has reaped its nodes; nothing of the run is left
    while (live_pids(nodes) or pids_with(str(tmp_path))) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert live_pids(nodes) == [] and pids_with(str(tmp_path)) == []
