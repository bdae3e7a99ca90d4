"""What a ``--ros`` run starts: its node processes, in order, with their parameters.

:func:`plan_nodes` turns a scenario into the list of :class:`NodeProcess` (recorder, controllers, mux,
live view, simulator) that :mod:`aeroelastic_control.rosrun.runner` starts, watches and stops. Every node
gets the scenario file and its overrides, the run id, and the start-up gates it needs: how many readers
(or writers) it waits for and which nodes count (``peer_nodes``: only the run's own). The process-level
steps live here too: a start gate (:meth:`NodeProcess.open_gate`), the real-time priority
(:func:`raise_priority`), the standby's niceness (:class:`StandbyNice`), the bag's directory
(:func:`bag_destination`), the order of stopping (:func:`stop_nodes`) and the logs (:func:`dispose_logs`).
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import yaml

from aeroelastic_control.rosrun.child_process import DEATH_SIGNAL_ENV, RT_PRIORITY_ENV, START_GATE_ENV
from aeroelastic_control.core import contract
from aeroelastic_control.core.node_table import (ALWAYS, CONTAINER, CONTROLLER, ESTIMATOR, GUARD_MODULE, LIVE_VIEW, MUX,
                                                 ON_ESTIMATE, ON_TRUE_STATE, RECORDER, RUNNER, SIMULATOR,
                                                 WITH_LOCKSTEP_EVENTS, WITH_SENSOR)
from aeroelastic_control.core.wiring import Member, gates
from aeroelastic_control.core.registry import CONTROLLER_TYPES
from aeroelastic_control.loop.live_view import LIVE_VIEW_NODE
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.simulation.scenario import Scenario

OUTSIDE_THE_LOOP = tuple(entry.role for entry in (RECORDER, LIVE_VIEW) if not entry.in_loop)
"""Roles of the nodes not in the control loop (the node table's ``in_loop``): processes of their own under
--compose, normal priority under --rt-priority."""

LOCKSTEP_TIMEOUT_S = 2.0
"""The simulator's wait for each answer in lockstep, s (the node's default: 1 s). A SIGKILLed peer has blocked a
publish inside Fast DDS for 998 ms (docs/realtime.md, "A stall at a killed peer"), which a 1 s wait turned into a
lockstep miss and another trajectory; twice that keeps a stall from changing a lockstep result. A scenario's
``lockstep_timeout_s`` replaces it (the tests that kill a node lower it: each state a dead controller misses
costs one timeout)."""

STOP_GRACE_S = 5.0
"""How long the processes stopped together (:func:`stop_nodes`) have to exit on SIGINT before SIGKILL, s."""


@dataclass
class NodeProcess:
    """One child process and its log file."""

    name: str
    argv: list[str]
    log_path: str
    essential: bool
    role: str
    """Its :attr:`~aeroelastic_control.core.node_table.NodeEntry.role` (``simulator``, ``recorder``, ...)."""
    proc: subprocess.Popen | None = None
    _log: Any = None

    def start(self, env: dict[str, str], gated: bool = False) -> None:
        """Start the process; ``gated``: it imports its node, then waits for :meth:`open_gate` to run it
        (:data:`~aeroelastic_control.rosrun.child_process.START_GATE_ENV`)."""
        self._log = open(self.log_path, "w", encoding="utf-8")
        if gated:
            env = dict(env, **{START_GATE_ENV: "stdin"})
        # A new process group: Ctrl-C in the terminal reaches the runner only,
        # which then stops the children in order (recorder last to lose data).
        self.proc = subprocess.Popen(self.argv, stdout=self._log, stderr=subprocess.STDOUT, env=env,
                                     stdin=subprocess.PIPE if gated else subprocess.DEVNULL,
                                     start_new_session=True)

    def open_gate(self) -> None:
        """Let a process started ``gated`` run its node (a process already gone is left to its caller)."""
        if self.proc is not None and self.proc.stdin is not None:
            try:
                self.proc.stdin.write(b"\n")
                self.proc.stdin.close()
            except OSError:  # BrokenPipeError: it has exited
                pass

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def died(self) -> bool:
        """Started, and no longer running."""
        return self.proc is not None and self.proc.poll() is not None

    def interrupt(self) -> None:
        """SIGINT, if it is running (a node takes it like Ctrl-C)."""
        if self.alive():
            try:
                self.proc.send_signal(signal.SIGINT)
            except OSError:  # exited meanwhile
                pass

    def finish(self, deadline: float) -> int | None:
        """Wait until the monotonic ``deadline`` for it to exit, then SIGKILL; close its pipe and log. Returns
        the exit code (None: never started, or not reaped even after SIGKILL)."""
        if self.proc is None:
            self._close_log()
            return None
        try:
            self.proc.wait(max(deadline - time.monotonic(), 0.0))
        except subprocess.TimeoutExpired:
            self.proc.kill()  # whatever its state and priority: a spinning process ignores SIGINT
            try:
                self.proc.wait(5.0)
            except subprocess.TimeoutExpired:  # uninterruptible sleep: the kernel reaps it later
                pass
        if self.proc.stdin is not None:  # a start gate never opened (closed before the signal, it would open)
            try:
                self.proc.stdin.close()
            except OSError:
                pass
        self._close_log()
        return self.proc.returncode

    def _close_log(self) -> None:
        if self._log is not None:
            self._log.close()
            self._log = None

    def tail(self, lines: int = 8) -> str:
        try:
            with open(self.log_path, encoding="utf-8", errors="replace") as fh:
                return "".join(fh.readlines()[-lines:])
        except OSError:
            return ""


def controller_process(controller: str) -> str:
    """Node (and process) name of scenario controller ``controller`` in a run: ``<name>_controller``."""
    return contract.run_controller_node(controller)


class _QuotedStrings(yaml.SafeDumper):
    """YAML with every string single-quoted: rcl's parameter parser reads an unquoted ``033790058497`` (a run id
    of decimal digits with a leading zero, which PyYAML leaves bare) as a double, and the node then refuses its
    string parameter."""


_QuotedStrings.add_representer(
    str, lambda dumper, text: dumper.represent_scalar("tag:yaml.org,2002:str", text, style="'"))


def ros_args(params: dict[str, Any]) -> list[str]:
    """``--ros-args -p name:=value ...`` for plain parameter values (YAML syntax, strings quoted)."""
    out = ["--ros-args"]
    for name, value in params.items():
        text = yaml.dump(value, Dumper=_QuotedStrings, default_flow_style=True, width=10_000).strip()
        if text.endswith("\n..."):
            text = text[: -4].strip()
        if text.endswith("..."):
            text = text[:-3].strip()
        out += ["-p", f"{name}:={text}"]
    return out


def event_steps(scenario: Scenario) -> list[int]:
    """Steps (> 0) at which a switch or a reference change takes effect."""
    steps = {scenario.step_of(s.t) for s in scenario.switches}
    steps |= {scenario.step_of(t) for t, _ in scenario.reference}
    return sorted(k for k in steps if 0 < k < scenario.steps)


def fallback_of(scenario: Scenario) -> str:
    """The mux's fallback: the scenario's ``fallback``, else ``lqr`` if defined, else the active controller."""
    if scenario.fallback is not None:
        return scenario.fallback
    return "lqr" if "lqr" in scenario.controllers else scenario.active  # type: ignore[return-value]


def run_members(scenario: Scenario) -> list[Member]:
    """The run's nodes as members of the node table, in start order (the runner's own node last): what their
    start-up gates are counted over (:func:`aeroelastic_control.core.node_table.gates`)."""
    controllers = tuple(scenario.controllers)
    everyone = frozenset({ALWAYS, WITH_SENSOR} if scenario.sensor is not None else {ALWAYS})
    members = [Member(contract.RECORDER_NODE, RECORDER, controllers, everyone)]
    if scenario.sensor is not None:
        members.append(Member(contract.ESTIMATOR_NODE, ESTIMATOR, controllers, everyone))
    for name in controllers:
        source = ON_ESTIMATE if scenario.state_sources.get(name) == "estimate" else ON_TRUE_STATE
        members.append(Member(controller_process(name), CONTROLLER, (name,), everyone | {source}))
    members += [Member(contract.MUX_NODE, MUX, controllers, everyone),
                Member(LIVE_VIEW_NODE, LIVE_VIEW, controllers, everyone),
                Member(contract.SIM_NODE, SIMULATOR, controllers, everyone),
                Member(contract.RUNNER_NODE, RUNNER, controllers, everyone | runner_conditions(scenario))]
    return members


def runner_conditions(scenario: Scenario) -> frozenset[str]:
    """The runner's own endpoint conditions in a run of ``scenario``: the readers of the applied flap and the
    candidates in a lockstep run with timed events only."""
    return frozenset({WITH_LOCKSTEP_EVENTS} if scenario.timing == "lockstep" and event_steps(scenario) else ())


def gate_parameters(member: Member, run: Sequence[Member]) -> dict[str, Any]:
    """``member``'s start-up gate parameters in ``run`` (the min_* counts and ``peer_nodes``), from the node
    table: only the run's own nodes count, so another reader or writer (a live view, ``ros2 topic echo``) must
    not open a gate early."""
    counts, peers = gates(member, run)
    return dict(counts, peer_nodes=peers)


def plan_nodes(scenario: Scenario, scenario_path: str, overrides: Sequence[str], out: str, log_dir: str,
               run_id: str, live_port: int | None = None) -> list[NodeProcess]:
    """The run's processes in start order: recorder, state estimator (with a sensor), controllers, mux, live
    view (not essential), simulator."""
    common = {"scenario": scenario_path, "scenario_overrides": list(overrides) or [""]}
    # Lockstep: the simulator also holds before state 0, which the runner releases (runner.start_nodes).
    holds = [0, *event_steps(scenario)] if scenario.timing == "lockstep" else []
    members = run_members(scenario)
    run = [m for m in members if m.entry is not LIVE_VIEW or live_port is not None]
    member = {m.name: m for m in run}
    procs: list[NodeProcess] = []

    def add(name: str, module: str, params: dict[str, Any], essential: bool) -> None:
        argv = [sys.executable, "-m", GUARD_MODULE, module] + ros_args(params) + ["-r", f"__node:={name}"]
        procs.append(NodeProcess(name, argv, os.path.join(log_dir, f"{name}.log"), essential,
                                 member[name].entry.role))

    add(contract.RECORDER_NODE, RECORDER.module,
        {"output": out, "expected_controllers": list(scenario.controllers)}, True)
    if scenario.sensor is not None:
        add(contract.ESTIMATOR_NODE, ESTIMATOR.module,
            dict(common, run_id=run_id, **gate_parameters(member[contract.ESTIMATOR_NODE], run)), True)
    # Lockstep: a controller waits for the flap applied before a state (its hot-standby ordering) as long as the
    # simulator waits for the answer, not its default 0.2 s of wall time: a delivery slowed by a loaded machine must
    # not change an answer (a flap that never comes ends as the simulator's miss, counted).
    lockstep_timeout = scenario.lockstep_timeout_s or LOCKSTEP_TIMEOUT_S
    applied_wait = {"applied_wait_s": lockstep_timeout} if scenario.timing == "lockstep" else {}
    for name, options in scenario.controllers.items():
        add(controller_process(name), CONTROLLER_TYPES[options["type"]].node_module,
            dict(common, controller_name=name, **gate_parameters(member[controller_process(name)], run),
                 run_id=run_id, **applied_wait), False)
    add(contract.MUX_NODE, MUX.module,
        {"controllers": list(scenario.controllers), contract.MUX_ACTIVE_PARAMETER: scenario.active,
         "fallback_controller": fallback_of(scenario), "timing": scenario.timing, "run_id": run_id,
         "dt": scenario.plant.dt, "max_steps": scenario.steps}, True)
    if live_port is not None:
        add(LIVE_VIEW_NODE, LIVE_VIEW.module,
            {"port": live_port, "flap_limit_deg": float(scenario.plant.flap_limit_deg)}, False)
    add(contract.SIM_NODE, SIMULATOR.module,
        dict(common, **gate_parameters(member[contract.SIM_NODE], run), exit_on_finish=True,
             hold_at_steps=holds or [-1], run_id=run_id, lockstep_timeout_s=lockstep_timeout), True)
    return procs


def bag_destination(out: str | None, scenario: Scenario, scenario_path: str) -> str:
    """Absolute bag directory for ``--out`` (default ``runs/<name>_<time>``), its parent created.

    Raises :class:`ConfigError` naming ``--out`` when the directory exists or cannot be created
    (a regular file on the way, no permission), before any process starts.
    """
    if out is None:
        stem = scenario.name or os.path.splitext(os.path.basename(scenario_path))[0]
        out = f"runs/{stem}_{time.strftime('%Y%m%d_%H%M%S')}"
    out = os.path.abspath(out)
    if os.path.lexists(out):
        raise ConfigError(f"--out: {out} already exists; the recorder never overwrites a bag")
    parent = os.path.dirname(out)
    ancestor = parent
    while not os.path.lexists(ancestor):
        ancestor = os.path.dirname(ancestor)
    if not os.path.isdir(ancestor):
        raise ConfigError(f"--out: cannot create the bag under {ancestor}: not a directory")
    try:
        os.makedirs(parent, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out: cannot create the directory {parent} for the bag: {exc.strerror or exc}") \
            from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"--out: cannot create the bag in {parent}: permission denied")
    return out


def simulator_process(procs: Sequence[NodeProcess]) -> NodeProcess:
    """The process holding the simulator: its own, or the container of a composed run."""
    return next(p for p in procs if p.role in (SIMULATOR.role, CONTAINER.role))


def into_container(procs: list[NodeProcess], log_dir: str) -> list[NodeProcess]:
    """``--compose``: the loop's nodes (simulator, controllers, mux) in one ``stack_container`` process, which
    comes last (it holds the simulator), given them as its plan file. The recorder and a live view stay
    processes of their own: they are not in the loop, and on one executor each of their callbacks (the
    recorder takes every message of every topic) would delay the loop's."""
    inside = [p for p in procs if p.role not in OUTSIDE_THE_LOOP]
    path = os.path.join(log_dir, f"{contract.STACK_CONTAINER}.json")
    with open(path, "w", encoding="utf-8") as fh:  # argv: python -m GUARD MODULE --ros-args ...
        json.dump([{"name": p.name, "module": p.argv[3], "args": p.argv[4:]} for p in inside], fh, indent=1)
    argv = [sys.executable, "-m", GUARD_MODULE, CONTAINER.module, "--plan", path]
    container = NodeProcess(contract.STACK_CONTAINER, argv, os.path.join(log_dir, f"{contract.STACK_CONTAINER}.log"),
                            True, CONTAINER.role)
    return [p for p in procs if p.role in OUTSIDE_THE_LOOP] + [container]


def child_env(env: dict[str, str], p: NodeProcess, rt_priority: int | None) -> dict[str, str]:
    """``env`` for process ``p``: the signal it gets when the runner dies (SIGKILL for the loop's processes,
    which hold nothing to save and may spin at real-time priority; SIGTERM for the recorder, which closes its
    bag, and the live view) and, with ``rt_priority``, the SCHED_FIFO priority a process of the loop takes
    itself before it imports anything (:mod:`aeroelastic_control.rosrun.child_process`)."""
    in_loop = p.role not in OUTSIDE_THE_LOOP
    out = dict(env, **{DEATH_SIGNAL_ENV: "KILL" if in_loop else "TERM"})
    out.pop(RT_PRIORITY_ENV, None)
    if rt_priority is not None and in_loop:
        out[RT_PRIORITY_ENV] = str(int(rt_priority))
    return out


def raise_priority(p: NodeProcess, rt_priority: int | None, warn: Callable[[str], None]) -> None:
    """SCHED_FIFO at ``rt_priority`` for a process of the loop, just started: the process has taken it itself
    before any thread existed (:func:`child_env`); setting it here too (its main thread) tells whether it is
    permitted, with a warning where not. The recorder and the live view, not in the loop, keep the normal
    policy."""
    if rt_priority is None or p.proc is None or p.role in OUTSIDE_THE_LOOP:
        return
    try:
        os.sched_setscheduler(p.proc.pid, os.SCHED_FIFO, os.sched_param(int(rt_priority)))
    except ProcessLookupError:  # exited already: the runner reports that
        pass
    except (OSError, AttributeError, ValueError) as exc:
        warn(f"{p.name}: real-time priority {rt_priority} not permitted here ({exc}); normal scheduling")


class StandbyNice:
    """``--standby-nice N``: each controller's process at ``N`` more niceness than the runner while it is in hot
    standby, and at the runner's own while it is the active one (followed at each switch, fallback included).

    So a standby that solves every state (a Volterra MPC behind an active LQR) takes the CPU the active chain
    leaves, instead of an equal share of it. Every thread of the process is reniced (Linux niceness is per
    thread); a process started in standby gets it before it has threads of its own. (The recorder and the runner
    are left alone: a recorder behind the run stamps the bag's receive times late, which the bag's latency and
    wall time are read from.) Taking a controller back to the runner's niceness when it becomes active needs the
    privilege to lower a niceness (root, ``CAP_SYS_NICE`` or an ``RLIMIT_NICE`` that allows it): where that is
    missing nothing is reniced at all (a warning), so that no controller ever runs in charge at the standby's
    niceness. ``nice`` None or 0: off (the default). In the mux's safe state (``zero_flap``) every controller is
    at the standby's niceness until one is in charge again.
    """

    def __init__(self, nice: int | None, procs: Sequence[NodeProcess], warn: Callable[[str], None]) -> None:
        self.base = os.getpriority(os.PRIO_PROCESS, 0)
        self.nice = int(nice or 0)
        self.procs = [p for p in procs if p.role == CONTROLLER.role]
        self.active: str | None = None
        if self.nice and not self._may_lower():
            warn(f"--standby-nice {self.nice}: this process may not lower a niceness again (no CAP_SYS_NICE, "
                 f"RLIMIT_NICE too low), so a controller switched to would stay at it; standby not reniced")
            self.nice = 0

    def _may_lower(self) -> bool:
        if os.geteuid() == 0:
            return True
        soft = resource.getrlimit(resource.RLIMIT_NICE)[0]
        return soft == resource.RLIM_INFINITY or 20 - soft <= self.base

    def follow(self, active: str | None) -> None:
        """The controller ``active`` (its scenario name) is in charge now: renice the controllers' processes."""
        if not self.nice or active is None or active == self.active:
            return
        self.active = active
        for p in self.procs:
            if p.proc is not None and p.alive():
                _renice(p.proc.pid, self.base if p.name == controller_process(active) else self.base + self.nice)


def _renice(pid: int, nice: int) -> None:
    """Every thread of process ``pid`` at niceness ``nice`` (threads it creates later inherit it)."""
    try:
        tids = [int(t) for t in os.listdir(f"/proc/{pid}/task")]
    except OSError:  # no /proc, or the process has exited
        tids = [pid]
    for tid in tids:
        try:
            os.setpriority(os.PRIO_PROCESS, tid, nice)
        except OSError:  # the thread has exited meanwhile
            pass


def stop_nodes(procs: list[NodeProcess], grace: float = STOP_GRACE_S) -> dict[str, int | None]:
    """Stop in an order that loses nothing; returns the exit codes (None: never started).

    The simulator first (no new samples), then controllers and mux together, the recorder last (it closes the
    bag). Each group gets SIGINT, then ``grace`` s in all to exit, then SIGKILL: a process that ignores SIGINT
    (stuck in C code, or spinning at real-time priority) holds the stop up by ``grace`` s at most, once.
    """
    codes: dict[str, int | None] = {}
    sim = simulator_process(procs)
    last = [p for p in procs if p.role == RECORDER.role]
    for group in ([sim], [p for p in procs if p is not sim and p not in last], last):
        for p in group:
            p.interrupt()
        deadline = time.monotonic() + grace
        for p in group:
            codes[p.name] = p.finish(deadline)
    return codes


def dispose_logs(log_dir: str, codes: dict[str, int | None], failure: str | None,
                 warn: Callable[[str], None]) -> str | None:
    """Remove the nodes' logs after a clean run; else keep them and say where. Returns the kept directory."""
    failed = [name for name, code in codes.items() if code not in (0, None)]
    if failure is None and not failed:
        shutil.rmtree(log_dir, ignore_errors=True)
        return None
    who = f" ({', '.join(failed)} exited non-zero)" if failed else ""
    warn(f"node logs kept in {log_dir}{who}")
    return log_dir
