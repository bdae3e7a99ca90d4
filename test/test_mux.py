"""The flap mux's selection logic (MuxCore), in process."""

import math

import pytest

from aeroelastic_control.errors import ConfigError
from aeroelastic_control.mux import MuxCore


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
