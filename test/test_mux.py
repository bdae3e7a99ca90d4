"""The flap mux's selection logic (MuxCore), in process."""

import math
import time

import pytest

from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.loop.mux import MuxCore
from stack_helpers import shutdown_executor


def make(**kw):
    return MuxCore(["mpc", "lqr"], "mpc", "lqr", **kw)


def test_forwards_the_active_candidate_once_in_either_order():
    m = make()
    assert m.on_candidate("lqr", 0, 0.1) == []  # no state yet
    assert m.on_state(0, 0.0) == []  # active (mpc) has not answered
    assert m.on_candidate("mpc", 0, 0.2) == [(0, 0.2)]
    assert m.on_candidate("mpc", 0, 0.3) == []  # once per state
    # candidate before state
    assert m.on_candidate("mpc", 10, 0.4) == []
    assert m.on_state(10, 0.01) == [(10, 0.4)]


def test_switch_takes_effect_at_the_next_unanswered_state_and_unknown_names_are_refused():
    m = make()
    m.on_state(0, 0.0)
    m.on_candidate("lqr", 0, 1.0)
    assert m.on_candidate("mpc", 0, 2.0) == [(0, 2.0)]
    ok, reason = m.set_active("pid")
    assert not ok and "unknown controller 'pid'" in reason and m.active == "mpc"
    assert m.set_active("lqr") == (True, "accepted")
    assert m.active == "mpc"  # state 0 is answered: the switch waits for the next state
    m.on_candidate("mpc", 10, 3.0)
    assert m.on_candidate("lqr", 10, 4.0) == []
    assert m.on_state(10, 0.01) == [(10, 4.0)]
    assert m.active == "lqr"
    assert [(e.kind, e.previous, e.active, e.stamp_ns) for e in m.events] == [("switch", "mpc", "lqr", 10)]


def test_switch_before_the_active_answer_applies_to_the_current_state():
    m = make()
    m.on_state(0, 0.0)
    m.on_candidate("lqr", 0, 1.0)
    assert m.set_active("lqr") == (True, "accepted")
    assert m.active == "lqr"
    assert m.poll() == [(0, 1.0)]
    assert m.on_candidate("mpc", 0, 2.0) == []


def test_watchdog_timeout_falls_back_and_forwards_the_standby_answer():
    m = make(timeout_s=0.2)
    m.on_state(0, 0.0)
    m.on_candidate("lqr", 0, 0.5)
    assert m.on_tick(0.1) == []
    assert m.on_tick(0.25) == [(0, 0.5)]
    assert m.active == "lqr" and m.fallbacks == 1
    e = m.events[-1]
    assert e.kind == "fallback" and e.reason == "timeout" and e.describe() == "lqr (fallback from mpc: timeout)"


def test_non_finite_active_command_falls_back_at_once():
    m = make()
    m.on_state(0, 0.0)
    m.on_candidate("lqr", 0, -0.1)
    assert m.on_candidate("mpc", 0, math.nan) == [(0, -0.1)]
    assert m.events[-1].reason == "non-finite command"


def test_missed_steps_fall_back():
    m = make(watchdog_steps=2, timeout_s=100.0)
    for k in range(3):
        m.on_state(k, k * 0.01)
        m.on_candidate("lqr", k, 0.0)
    assert m.active == "lqr" and m.events[-1].reason == "missed 2 steps"


def test_hold_when_the_fallback_is_silent_too():
    m = make(timeout_s=0.1)
    m.on_state(0, 0.0)
    m.on_candidate("mpc", 0, 0.3)
    m.on_state(10, 0.01)
    assert m.on_tick(0.2) == [(10, 0.3)]  # nobody answered: hold the last command
    assert m.held == 1 and m.active == "lqr"


def test_configuration_errors():
    with pytest.raises(ConfigError, match="active_controller: unknown controller 'x'"):
        MuxCore(["a"], "x", "a")
    with pytest.raises(ConfigError, match="fallback_controller"):
        MuxCore(["a"], "a", "lqr")
    with pytest.raises(ConfigError, match="watchdog_steps"):
        MuxCore(["a"], "a", "a", watchdog_steps=0)
    with pytest.raises(ConfigError, match="watchdog_timeout_s"):
        MuxCore(["a"], "a", "a", timeout_s=0.0)


def test_runtime_watchdog_and_fallback_changes_are_validated_by_the_core():
    m = make()
    m.set_watchdog(steps=5, timeout_s=0.5)
    assert (m.watchdog_steps, m.timeout_s) == (5, 0.5)
    with pytest.raises(ConfigError, match="watchdog_steps must be an integer >= 1"):
        m.set_watchdog(steps=0)
    with pytest.raises(ConfigError, match="watchdog_timeout_s must be finite and > 0"):
        m.set_watchdog(timeout_s=float("inf"))
    assert (m.watchdog_steps, m.timeout_s) == (5, 0.5)
    with pytest.raises(ConfigError, match="fallback_controller: unknown controller 'pid'"):
        m.set_fallback("pid")
    m.set_fallback("mpc")
    assert m.fallback == "mpc"


# --------------------------------------------------------------------------- dead controllers, safe state
def flow(m, steps, *, answer=("mpc", "lqr"), wall0=0.0, dt_wall=0.1, start=0):
    """States ``start..start+steps-1`` (stamp = step), ``dt_wall`` s of wall time apart, answered by ``answer``."""
    out = []
    for k in range(start, start + steps):
        wall = wall0 + (k - start) * dt_wall
        out += m.on_state(k, wall)
        for name in answer:
            out += m.on_candidate(name, k, 0.01 * k, wall_s=wall)
    return out


def test_a_switch_to_a_controller_that_stopped_answering_is_refused_with_the_reason():
    m = make(watchdog_steps=3, timeout_s=0.25)
    assert m.set_active("mpc") == (True, "accepted")  # before the first state: nobody has answered yet
    flow(m, 1)
    flow(m, 5, answer=("mpc",), start=1, wall0=0.1)  # lqr died after answering state 0
    ok, reason = m.set_active("lqr", wall_s=0.6)
    assert not ok and reason == "lqr has not answered since stamp 0 ns (dead or not started?)"
    assert m.active == "mpc" and m.refused_switches == 1 and m.events == []
    e = m.refusals[-1]
    assert (e.kind, e.active, e.requested, e.stamp_ns) == ("refused", "mpc", "lqr", 5)
    assert e.describe() == f"mpc (switch to lqr refused: {reason})"
    assert flow(m, 1, answer=("mpc",), start=6, wall0=0.7) == [(6, 0.06)]  # still the MPC's answers


def test_a_standby_that_lags_a_few_states_still_counts_as_answering():
    m = make(watchdog_steps=3, timeout_s=0.25)
    flow(m, 10, answer=("mpc",), dt_wall=0.01)
    m.on_candidate("lqr", 2, 0.0, wall_s=0.095)  # alive, 7 states behind (a loaded machine)
    assert m.set_active("lqr", wall_s=0.1) == (True, "accepted")
    never = make(watchdog_steps=3, timeout_s=0.25)
    flow(never, 4, answer=("mpc",))
    assert never.set_active("lqr", wall_s=0.4) == (False, "lqr has not answered any state (dead or not started?)")


def test_dead_fallback_holds_then_answers_every_state_at_once_with_zero_flap():
    m = make(watchdog_steps=3, timeout_s=0.1)
    flow(m, 3, answer=("mpc",))  # lqr (the fallback) never answers; mpc dies after state 2
    last = 0.02
    m.on_state(3, 1.0)
    assert m.on_tick(1.05) == []
    assert m.on_tick(1.15) == [(3, last)]  # fallback to lqr, silent too: hold
    for k in (4, 5):
        assert m.on_state(k, k * 1.0) == []  # a held state waits the timeout (the fallback may come back)
        assert m.on_tick(k * 1.0 + 0.15) == [(k, last)]
    assert m.held == 3 and m.active == "lqr"
    for k in range(6, 60):
        assert m.on_state(k, 6.0 + k * 1e-3) == [(k, 0.0)]  # no timeout per step any more
        assert m.on_tick(6.5 + k * 1e-3) == []
    assert m.active == "zero_flap" and m.zero_flap == 54 and m.held == 3 and m.fallbacks == 1
    kinds = [(e.kind, e.previous, e.active, e.stamp_ns) for e in m.events]
    assert kinds == [("fallback", "mpc", "lqr", 3), ("hold", "lqr", "lqr", 3), ("safe", "lqr", "zero_flap", 6)]
    assert m.events[-1].describe() == "zero_flap (safe state: fallback lqr not answering)"


# --------------------------------------------------------------------------- lockstep: the watchdog counts steps
def test_lockstep_waits_for_the_active_answer_however_late_by_the_wall_clock():
    # Realtime: 0.25 s without the MPC's answer is a fallback to the LQR's.
    realtime = make(timeout_s=0.25)
    realtime.on_state(0, 0.0)
    realtime.on_candidate("lqr", 0, 0.5, wall_s=0.001)
    assert realtime.on_tick(0.3) == [(0, 0.5)] and realtime.active == "lqr"
    # Lockstep: the simulator waits, so does the mux: a minute of wall time (a stalled, loaded machine) and the
    # state is still the MPC's, answered with its command when it comes.
    m = make(timeout_s=0.25, lockstep=True)
    m.on_state(0, 0.0)
    m.on_candidate("lqr", 0, 0.5, wall_s=0.001)
    assert [m.on_tick(t) for t in (0.3, 1.0, 60.0)] == [[], [], []]
    assert m.on_candidate("mpc", 0, 0.2, wall_s=60.5) == [(0, 0.2)]
    assert m.active == "mpc" and m.events == [] and m.held == 0 and m.fallbacks == 0


def test_lockstep_dead_active_falls_back_when_the_simulator_has_moved_on_watchdog_steps_times():
    m = make(watchdog_steps=3, timeout_s=0.25, lockstep=True)
    flow(m, 3)  # both answer states 0..2; the MPC dies then
    out = []
    for k in range(3, 7):  # each state after the simulator's own lockstep timeout: the previous one went unanswered
        out += m.on_state(k, 10.0 * k)
        out += m.on_candidate("lqr", k, -0.01 * k, wall_s=10.0 * k)
        out += m.on_tick(10.0 * k + 5.0)
    # States 3, 4, 5 missed by the MPC (the simulator held them); at state 6 the fallback, with its answer to 6.
    assert out == [(6, -0.06)] and m.active == "lqr" and m.fallbacks == 1 and m.held == 0
    assert [(e.kind, e.stamp_ns, e.reason) for e in m.events] == [("fallback", 6, "missed 3 steps")]


def test_lockstep_dead_fallback_too_means_safe_state_after_as_many_missed_states():
    m = make(watchdog_steps=3, timeout_s=0.1, lockstep=True)
    flow(m, 3, answer=("mpc",))  # lqr (the fallback) never answers; mpc dies after state 2
    for k in range(3, 9):  # states 3..5 missed by the MPC, 6..8 by the LQR: the simulator held each
        assert m.on_state(k, 10.0 * k) == [] and m.on_tick(10.0 * k + 5.0) == []
    assert m.active == "lqr" and m.held == 0
    for k in range(9, 20):
        assert m.on_state(k, 90.0 + k * 1e-3) == [(k, 0.0)]  # from there on at once: zero flap
    assert m.active == "zero_flap" and m.zero_flap == 11 and m.held == 0 and m.fallbacks == 1
    kinds = [(e.kind, e.previous, e.active, e.stamp_ns) for e in m.events]
    assert kinds == [("fallback", "mpc", "lqr", 6), ("hold", "lqr", "lqr", 6), ("safe", "lqr", "zero_flap", 9)]
    assert m.events[1].reason == "no answer from lqr (the simulator held)"


def test_a_ros_run_gives_the_mux_its_timing_and_lockstep_controllers_the_simulators_wait(tmp_path):
    # The simulator's lockstep wait is the run's (2 s), and the controllers wait as long for an applied flap.
    from aeroelastic_control.rosrun.plan import LOCKSTEP_TIMEOUT_S, plan_nodes
    from aeroelastic_control.simulation.scenario import load_scenario
    from stack_helpers import DEMO

    import yaml

    def params(proc):  # each value read as YAML, as rcl reads it
        args = proc.argv[proc.argv.index("--ros-args") + 1:]
        return {k: yaml.safe_load(v) for k, v in (a.split(":=", 1) for a in args[1::2] if ":=" in a)}

    for timing in ("lockstep", "realtime"):
        scenario = load_scenario(str(DEMO), [f"timing={timing}"])
        procs = {p.name: params(p) for p in plan_nodes(scenario, str(DEMO), [], str(tmp_path / timing),
                                                       str(tmp_path), "r1")}
        assert procs["flap_mux"]["timing"] == timing and procs["sim_node"]["lockstep_timeout_s"] == 2.0
        waits = {procs[f"{c}_controller"].get("applied_wait_s") for c in scenario.controllers}
        assert waits == ({2.0} if timing == "lockstep" else {None})
    # Over the 998 ms a killed peer has blocked a publish inside Fast DDS (docs/realtime.md), with margin.
    assert LOCKSTEP_TIMEOUT_S == 2.0
    # A scenario's lockstep_timeout_s replaces it, for the simulator and the controllers' applied-flap wait alike.
    scenario = load_scenario(str(DEMO), ["lockstep_timeout_s=1.5"])
    procs = {p.name: params(p) for p in plan_nodes(scenario, str(DEMO), [], str(tmp_path / "set"), str(tmp_path), "r1")}
    assert procs["sim_node"]["lockstep_timeout_s"] == 1.5
    assert {procs[f"{c}_controller"]["applied_wait_s"] for c in scenario.controllers} == {1.5}


def _in_safe_state():
    m = make(watchdog_steps=1, timeout_s=0.1)
    m.on_state(0, 0.0)
    m.on_tick(0.2)  # fallback (timeout), silent: hold
    assert m.on_state(1, 1.0) == [(1, 0.0)] and m.active == "zero_flap"
    return m


def test_safe_state_ends_when_the_fallback_answers_again():
    m = _in_safe_state()
    m.on_candidate("lqr", 1, 0.3, wall_s=1.01)  # late for state 1 (already answered with 0), but alive
    assert m.on_state(2, 2.0) == []  # back to the fallback: wait for its answer to this state
    assert m.on_candidate("lqr", 2, 0.4) == [(2, 0.4)]
    assert m.active == "lqr" and m.events[-1].kind == "fallback" and m.events[-1].previous == "zero_flap"
    assert m.events[-1].stamp_ns == 2


def test_safe_state_ends_at_a_switch_to_a_controller_that_answers():
    m = _in_safe_state()
    ok, reason = m.set_active("mpc", wall_s=1.5)
    assert not ok and "mpc has not answered any state" in reason and m.active == "zero_flap"
    m.on_candidate("mpc", 1, 0.2, wall_s=1.6)
    assert m.set_active("mpc", wall_s=1.7) == (True, "accepted")
    assert m.on_state(2, 2.0) == [] and m.active == "mpc"
    assert m.on_candidate("mpc", 2, 0.5) == [(2, 0.5)]
    assert (m.events[-1].kind, m.events[-1].previous) == ("switch", "zero_flap")


def test_states_of_a_new_epoch_are_newer_and_old_candidates_never_answer_them():
    m = make()
    m.on_state(50, 0.0, epoch=0)
    m.on_candidate("mpc", 60, 9.9, epoch=0)  # answer to a state of the old epoch, never published
    assert m.on_state(60, 0.1, epoch=1) == []  # the same stamp after a reset is another state
    assert m.on_candidate("mpc", 60, 0.1, epoch=1) == [(60, 0.1)]


# --------------------------------------------------------------------------- parameter requests as a whole
def test_a_refused_request_changes_nothing():
    m = make()
    flow(m, 2)
    ok, reason = m.configure({"active_controller": "lqr", "watchdog_steps": 0})
    assert not ok and "watchdog_steps must be an integer >= 1" in reason
    ok, reason = m.configure({"fallback_controller": "mpc", "watchdog_timeout_s": -1.0})
    assert not ok and "watchdog_timeout_s" in reason
    ok, reason = m.configure({"watchdog_steps": 5, "controllers": ["x"]})
    assert not ok and reason == "controllers cannot change at runtime"
    assert (m.active, m.fallback, m.watchdog_steps, m.timeout_s) == ("mpc", "lqr", 3, 0.25)
    assert flow(m, 1, start=2) == [(2, 0.02)] and m.active == "mpc" and m.events == []  # no switch pending
    assert m.configure({"active_controller": "lqr", "watchdog_steps": 4, "fallback_controller": "mpc"}) == \
        (True, "accepted")
    assert (m.fallback, m.watchdog_steps) == ("mpc", 4)
    flow(m, 1, start=3)
    assert m.active == "lqr"


# --------------------------------------------------------------------------- the real parameter service
@pytest.mark.slow
def test_a_refused_atomic_request_changes_nothing_in_the_running_mux(ros_process):
    """SetParametersAtomically with a valid switch and an invalid watchdog_steps: refused, and the mux
    still forwards the MPC's answers (the core did not switch); a valid request then does switch."""
    import rclpy
    from rcl_interfaces.srv import SetParametersAtomically
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState

    from aeroelastic_control.ros import messages as ifc
    from aeroelastic_control.core import contract

    # The test's node plays the simulator and both controllers: the mux takes their topics from its writers.
    topics = (contract.STATE_TOPIC, contract.controller_cmd_topic("volterra_mpc"), contract.controller_cmd_topic("lqr"))
    plays = ", ".join(f"{t}=mux_test_peer" for t in topics)
    mux = ros_process("flap_mux", "--ros-args", "-p", "controllers:=[volterra_mpc, lqr]",
                      "-p", "active_controller:=volterra_mpc", "-p", "run_id:=r1", "-p", f"trusted_writers:=[{plays}]",
                      name="flap_mux")
    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("mux_test_peer", context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    forwarded: dict[int, tuple[float, str]] = {}
    try:
        state_pub = node.create_publisher(JointState, contract.STATE_TOPIC, ifc.STATE_QOS)
        cand = {n: node.create_publisher(JointState, contract.controller_cmd_topic(n), ifc.COMMAND_QOS)
                for n in ("volterra_mpc", "lqr")}
        node.create_subscription(JointState, contract.FLAP_CMD_TOPIC, lambda m: forwarded.__setitem__(
            contract.stamp_to_ns(m.header.stamp), (m.position[0], m.header.frame_id)), ifc.COMMAND_QOS)
        client = node.create_client(SetParametersAtomically, "/flap_mux/set_parameters_atomically")

        def spin_until(cond, what, timeout=30.0):
            deadline = time.monotonic() + timeout
            while not cond():
                assert time.monotonic() < deadline, f"{what}\n{mux.output}"
                executor.spin_once(timeout_sec=0.02)

        spin_until(lambda: client.service_is_ready() and state_pub.get_subscription_count() >= 1 and
                   all(p.get_subscription_count() >= 1 for p in cand.values()) and
                   node.count_publishers(contract.FLAP_CMD_TOPIC) >= 1, "the mux")

        def step(k: int) -> tuple[float, str]:
            stamp = k * 10_000_000
            state_pub.publish(ifc.state_to_msg([0.0, 0.01, 0.0, 0.0], stamp, contract.sim_frame_id("r1", 0)))
            for value, name in ((0.1, "volterra_mpc"), (0.2, "lqr")):
                cand[name].publish(ifc.flap_to_msg(value, stamp, contract.sim_frame_id("r1", 0)))
            spin_until(lambda: stamp in forwarded, f"the answer to state {k}")
            return forwarded[stamp]

        def request(**values):
            future = client.call_async(SetParametersAtomically.Request(
                parameters=[Parameter(n, value=v).to_parameter_msg() for n, v in values.items()]))
            spin_until(future.done, "the parameter service")
            return future.result().result

        assert step(0) == (0.1, "r1/flap_mux")
        refused = request(active_controller="lqr", watchdog_steps=0)
        assert not refused.successful and "watchdog_steps must be an integer >= 1" in refused.reason
        assert step(1) == (0.1, "r1/flap_mux")  # still the MPC: nothing changed
        assert request(active_controller="lqr", watchdog_steps=4).successful
        assert step(2) == (0.2, "r1/flap_mux")
    finally:
        shutdown_executor(executor)
        node.destroy_node()
        rclpy.shutdown(context=context)
    assert mux.stop() == 0


def test_a_bad_timing_parameter_exits_2_naming_it(ros_process):
    mux = ros_process("flap_mux", "--ros-args", "-p", "timing:=fast", name="flap_mux")
    assert mux.wait(15) == 2
    assert "parameter 'timing' must be one of ['lockstep', 'realtime'], got 'fast'" in mux.stderr, mux.output
    assert "Traceback" not in mux.output
