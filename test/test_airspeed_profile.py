"""The airspeed at runtime: the scenario's profile, the simulator that follows it and publishes it, the controllers
that are told it (in process and in the controller node's ordering), the LQR's gain schedule, the ramp scenario.

Independent references: the profile's airspeeds are computed here by hand (linear interpolation written out),
the simulator following a profile is compared with one whose airspeed is set by hand before every step, the
LQR's scheduled gain with a fresh design at the same airspeed, and the ROS run with the in-process run.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from aeroelastic_control.core import contract
from aeroelastic_control.core.controller import AirspeedFollower, StepSchedule, SolveInfo
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.timebase import StepClock
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.scenario import Scenario, apply_override, load_document, load_scenario
from aeroelastic_control.loop.standby import ControllerAnswerer, StandbyCore, StateGate
from aeroelastic_sim.simulator import AirspeedProfile, Simulator
from aeroelastic_sim.model import AeroelasticPlant, flutter_speed
from aeroelastic_sim.stepper import PeerCounts, PublishAirspeed, PublishState, Stepper, StepperSettings
from lqr_baseline.controller import AIRSPEED_GRID_M_S, LQRController, design_for
from lqr_baseline.design import QMax, zoh
from lqr_baseline.settings import LQRSettings

ROOT = Path(__file__).resolve().parent.parent
RAMP = ROOT / "config" / "scenarios" / "airspeed_ramp.yaml"
PROFILE = [{"t": 0.0, "U": 10.0}, {"t": 60.0, "U": 25.0}]


def by_hand(t: float) -> float:
    """The 10 -> 25 m/s over 60 s ramp written out: 10 + 0.25 t, held at 25 after 60 s."""
    return 10.0 + 15.0 * min(t, 60.0) / 60.0


def scenario_with(airspeed, **top) -> Scenario:
    return Scenario.from_dict({"plant": {"airspeed": airspeed}, "duration": 1.0, **top})


# --------------------------------------------------------------------------- the scenario key
def test_a_profile_gives_the_airspeed_of_every_step_and_keeps_the_plant_at_t0():
    s = scenario_with(PROFILE, duration=70.0)
    assert s.plant.airspeed == 10.0 and s.plant.plant.airspeed == 10.0  # the plant the controllers design for
    for k in (0, 1, 150, 2999, 3000, 5999, 6000, 6500):
        # Interpolation is exact to rounding: 1e-12 m/s covers the few ulps between the two formulas.
        assert s.airspeed_at_step(k) == pytest.approx(by_hand(k * 0.01), abs=1e-12), k
    assert s.airspeed_at_step(3000) == 17.5 and s.airspeed_at_step(6500) == 25.0
    # A number is a constant airspeed, as before (no profile); so is a profile that never changes.
    for value in (12.5, [{"t": 0, "U": 12.5}], [{"t": 0, "U": 12.5}, {"t": 3, "U": 12.5}]):
        s = scenario_with(value)
        assert s.plant.airspeed == 12.5 and s.plant.airspeed_profile is None and s.airspeed_at_step(77) == 12.5


def test_a_profile_can_be_set_on_the_command_line():
    doc = load_document(str(RAMP))
    apply_override(doc, "plant.airspeed=[{t: 0, U: 8}, {t: 1, U: 9}]")
    s = Scenario.from_dict(doc, base_dir=str(RAMP.parent))
    assert s.airspeed_at_step(50) == pytest.approx(8.5, abs=1e-12) and s.plant.airspeed == 8.0


@pytest.mark.parametrize("value, key", [
    ([{"t": 0, "U": 10}, {"t": 5, "U": -1}], "plant.airspeed.1.U: must be > 0"),
    ([{"t": 0, "U": 10}, {"t": 5, "U": float("inf")}], "plant.airspeed.1.U: must be finite"),
    ([{"t": 0, "U": 10}, {"t": 0, "U": 20}], "plant.airspeed.1.t: times must increase strictly"),
    ([{"t": 0, "U": 10}, {"t": 5, "U": 20}, {"t": 4, "U": 20}], "plant.airspeed.2.t: times must increase"),
    ([{"t": 1, "U": 10}], "plant.airspeed.0.t: a profile starts at t = 0"),
    ([{"t": 0}], "plant.airspeed.0.U: missing required key"),
    ([{"t": 0, "U": 10, "dt": 1}], "plant.airspeed.0.dt: unknown key"),
    ([], "plant.airspeed: a profile has 1 to"),
    ("fast", "plant.airspeed: expected a number"),
    (0.0, "plant.airspeed: must be > 0"),
])
def test_bad_profiles_name_the_key(value, key):
    with pytest.raises(ConfigError) as err:
        scenario_with(value)
    assert str(err.value).startswith(key)


def test_the_profile_knows_which_values_it_gives():
    profile = AirspeedProfile(((0.0, 10.0), (5.0, 10.0), (10.0, 20.0), (12.0, 15.0)))
    dt = 0.01
    assert all(profile.gives(profile.at_step(k, dt), dt) for k in range(1500))
    # Values between two steps' airspeeds are not given (what an override from the topic looks like).
    between = [0.5 * (profile.at_step(k, dt) + profile.at_step(k + 1, dt)) for k in range(510, 740, 7)]  # below 15 m/s: not on the way down
    assert not any(profile.gives(u, dt) for u in between)
    assert not profile.gives(9.0, dt) and not profile.gives(21.0, dt)


# --------------------------------------------------------------------------- the simulator
def test_the_simulator_takes_step_k_at_the_airspeed_of_t_k():
    profile = AirspeedProfile(((0.0, 10.0), (0.5, 14.0), (1.0, 12.0)))
    x0 = (0.0, math.radians(5.0), 0.0, 0.0)
    follow = Simulator(AeroelasticPlant(10.0), initial_state=x0, airspeed_profile=profile)
    by_step = Simulator(AeroelasticPlant(10.0), initial_state=x0)
    seen = []
    for k in range(150):
        beta = 0.02 * math.sin(0.1 * k)
        by_step.set_airspeed(profile.at(k * 0.01))
        seen.append(follow.airspeed)
        follow.step(beta), by_step.step(beta)
        assert follow.state == by_step.state, k  # the same arithmetic: bit for bit
    assert seen[0] == 10.0 and seen[50] == 14.0 and seen[100] == 12.0 and seen[140] == 12.0
    # A runtime change overrides the profile from then on, resets included.
    follow.set_airspeed(7.0)
    follow.step(0.0)
    assert follow.airspeed == 7.0 and not follow.follows_profile
    follow.reset()
    assert follow.airspeed == 7.0
    # Without an override a reset starts the profile again.
    fresh = Simulator(AeroelasticPlant(10.0), initial_state=x0, airspeed_profile=profile)
    for _ in range(60):
        fresh.step(0.0)
    fresh.reset()
    assert fresh.airspeed == 10.0 and fresh.follows_profile


def stepper_for(profile: AirspeedProfile | None, n_steps: int) -> Stepper:
    sim = Simulator(AeroelasticPlant(10.0 if profile is None else profile.initial), airspeed_profile=profile)
    settings = StepperSettings(clock=StepClock(10_000_000), run_id="run1", n_steps=n_steps,
                               min_peers=PeerCounts(state_subscribers=1, command_publishers=1))
    return Stepper(settings, sim, 0.0)


def airspeed_then_states(stepper: Stepper, steps: int) -> list:
    """The airspeed and state publications of a run of ``steps`` steps answered with flap 0."""
    out = [a for a in stepper.on_peers(PeerCounts(), 0.0) if isinstance(a, (PublishAirspeed, PublishState))]
    for k in range(steps):
        actions = stepper.on_command(contract.mux_frame_id("run1"), stepper.current_ns, 0.0, "", 0.01 * k)
        out += [a for a in actions if isinstance(a, (PublishAirspeed, PublishState))]
    return out


def test_the_simulator_publishes_the_airspeed_before_each_state_whose_step_has_a_new_one():
    profile = AirspeedProfile(((0.0, 10.0), (0.05, 11.0)))  # changes over steps 0..5, then constant
    published = airspeed_then_states(stepper_for(profile, 10), 10)
    expected = []
    for k in range(11):
        if k <= 5:
            expected.append(PublishAirspeed(profile.at(k * 0.01)))
        expected.append(k)
    assert [a if isinstance(a, PublishAirspeed) else a.step for a in published] == expected
    # At a constant airspeed: once, before state 0.
    constant = airspeed_then_states(stepper_for(None, 5), 5)
    assert [a for a in constant if isinstance(a, PublishAirspeed)] == [PublishAirspeed(10.0)]
    # A runtime change is published at once, and the profile is not followed any more.
    stepper = stepper_for(profile, 10)
    airspeed_then_states(stepper, 2)
    assert stepper.set_airspeed(20.0)[0] == PublishAirspeed(20.0)
    rest = airspeed_then_states_from(stepper, 5)
    assert [a for a in rest if isinstance(a, PublishAirspeed)] == [] and stepper.status().values["airspeed_m_s"] == 20.0


def airspeed_then_states_from(stepper: Stepper, steps: int) -> list:
    out = []
    for k in range(steps):
        out += stepper.on_command(contract.mux_frame_id("run1"), stepper.current_ns, 0.0, "", 1.0 + 0.01 * k)
    return out


# --------------------------------------------------------------------------- the controllers are told
class Probe:
    """A controller that records what it is told, in order (the controller interface and set_airspeed)."""

    dt = 0.01

    def __init__(self, log: list) -> None:
        self.log = log
        self.applied = 0.0

    def reset(self, state, t=0.0):
        self.log.append(("reset", t))

    def set_airspeed(self, airspeed):
        self.log.append(("airspeed", airspeed))

    def observe_applied(self, flap):
        self.log.append(("applied", flap))

    def update(self, t, state, reference):
        self.log.append(("update", round(t / self.dt)))
        return 0.0

    @property
    def last_solve(self):
        return SolveInfo(0.0)


class ProbeScenario(Scenario):
    """The scenario, with probes for its controllers (the runner under test is not changed)."""

    logs: dict = {}

    def build_controllers(self):
        return {name: Probe(self.logs.setdefault(name, [])) for name in self.controllers}


def told_before_each_update(log: list) -> dict[int, float]:
    """Per update's step, the airspeed last told before it (10.0 before any: what the probe was built for)."""
    airspeed, out = 10.0, {}
    for event, value in log:
        if event == "airspeed":
            airspeed = value
        elif event == "update":
            out[value] = airspeed
    return out


def test_the_runner_tells_every_controller_the_airspeed_of_step_k_before_it_answers_state_k():
    doc = load_document(str(RAMP))
    doc["duration"] = 0.5
    doc["plant"]["airspeed"] = [{"t": 0.0, "U": 10.0}, {"t": 0.2, "U": 12.0}]
    ProbeScenario.logs = {}
    s = ProbeScenario.from_dict(doc, base_dir=str(RAMP.parent))
    run_in_process(s)
    assert set(ProbeScenario.logs) == {"mpc", "lqr"}  # the active one and the one in hot standby
    for name, log in ProbeScenario.logs.items():
        told = told_before_each_update(log)
        assert told == {k: s.airspeed_at_step(k) for k in range(50)}, name
        # Only changes are told (steps 1..20 of the ramp), each right after the flap applied before it.
        calls = [i for i, (event, _) in enumerate(log) if event == "airspeed"]
        assert len(calls) == 20 and all(log[i - 1][0] == "applied" and log[i + 1][0] == "update" for i in calls)


def test_the_controller_nodes_ordering_tells_the_same_airspeeds_whatever_the_arrival_order():
    s = scenario_with([{"t": 0.0, "U": 10.0}, {"t": 0.2, "U": 12.0}], duration=0.5)
    log: list = []
    follower, schedule = AirspeedFollower(10.0), StepSchedule(s.airspeed_at_step, s.airspeed_is_scheduled)
    core = StandbyCore(ControllerAnswerer(Probe(log)), StateGate(10_000_000, run_id="run1"),
                       before_update=lambda a, p: follower.set_if_changed(a.airspeed_target, schedule.at_step(p.step)))
    x = [0.0, 0.0, 0.0, 0.0]
    # The states arrive before the flaps applied before them, and the topic's airspeed out of step with both:
    # values the scenario gives are not taken from the topic (the stamp decides), so nothing changes.
    for k in range(50):
        core.offer_state(("run1", 0), k * 10_000_000, x, None, 0.0, 0.0)
        assert not schedule.offer(s.airspeed_at_step(min(k + 7, 49)))
    for k in range(49):
        core.offer_applied(("run1", 0), k * 10_000_000, 0.0)
        core.answers()
    assert told_before_each_update(log) == {k: s.airspeed_at_step(k) for k in range(50)}
    # A value the scenario never gives overrides it from the next answer on, and keeps doing so.
    assert schedule.offer(15.0) and schedule.at_step(3) == 15.0
    assert schedule.offer(s.airspeed_at_step(3)) and schedule.at_step(40) == s.airspeed_at_step(3)


# --------------------------------------------------------------------------- the LQR follows
def test_the_lqr_gain_is_the_design_at_grid_airspeeds_and_interpolated_between():
    settings = LQRSettings(tracking="integral", qmax=QMax(0.01, 1.0, 1.0, 10.0), r_pitch_deg=5.0)
    lqr = LQRController(AeroelasticPlant(12.5), settings)
    for u in (6.0, 12.4, 25.0, 40.0):  # grid airspeeds: the exact design (1e-12 relative: the same solve)
        lqr.set_airspeed(u)
        assert u / AIRSPEED_GRID_M_S == pytest.approx(round(u / AIRSPEED_GRID_M_S))
        exact = design_for(settings, AeroelasticPlant(u))
        assert np.allclose(np.r_[lqr.K[0], lqr.k_integral], exact.K[0], rtol=1e-12, atol=0)
    for u in (6.05, 12.37, 18.05, 25.05, 39.95):
        lqr.set_airspeed(u)
        exact = design_for(settings, AeroelasticPlant(u)).K[0]
        gain = np.r_[lqr.K[0], lqr.k_integral]
        # The module's promise: within 0.1 % of the exact design between grid airspeeds 0.1 m/s apart.
        assert np.max(np.abs(gain - exact)) <= 1e-3 * np.max(np.abs(exact)), u
        # And it stabilises the plant at that airspeed (discrete closed loop of the ZOH model, with the integral).
        ad, bd = zoh(AeroelasticPlant(u).A, AeroelasticPlant(u).B, 0.01)
        a = np.block([[ad, np.zeros((4, 1))], [0.01 * np.eye(1, 4, 1), np.eye(1)]])
        b = np.vstack([bd, [[0.0]]])
        assert np.max(np.abs(np.linalg.eigvals(a - b @ gain[None, :]))) < 1.0, u
        assert lqr.plant.airspeed == u  # the feed-forward's plant is the plant at the airspeed itself


# --------------------------------------------------------------------------- the ramp scenario
def test_the_shipped_ramp_crosses_the_flutter_speed():
    s = load_scenario(str(RAMP))
    profile = s.plant.airspeed_profile
    assert profile is not None and profile.points == ((0.0, 10.0), (60.0, 25.0))
    assert 10.0 < flutter_speed() < 25.0 and s.duration >= 60.0
    assert s.reference == ((0.0, math.radians(1.0)),) and s.active == "mpc" and s.fallback == "lqr"
    assert {c["type"] for c in s.controllers.values()} == {"volterra_mpc", "lqr"}


def test_the_ramp_with_the_lqr_in_charge_never_diverges_and_tracks_within_half_a_degree():
    doc = load_document(str(RAMP))
    del doc["controllers"]["mpc"]
    doc.update(active="lqr", fallback=None)
    run = run_in_process(Scenario.from_dict(doc, base_dir=str(RAMP.parent)))
    assert run.status == "completed" and run.steps == 6500
    error = np.degrees(np.abs(run.states[:, 1] - run.reference))
    assert error[run.t >= 2.0].max() <= 0.5  # the acceptance bound
    assert run.to_json()["airspeed_m_s"] == {"start": 10.0, "end": 25.0}
    assert run.airspeeds[0] == 10.0 and run.airspeeds[3000] == pytest.approx(17.5, abs=1e-12)


def test_the_bag_of_an_in_process_ramp_analyses_like_the_run(tmp_path):
    from aeroelastic_control.analysis.bag_analysis import analyze_bag, compare_metrics
    from aeroelastic_control.ros.run_to_bag import write_run_to_bag

    doc = load_document(str(RAMP))
    del doc["controllers"]["mpc"]
    doc.update(active="lqr", fallback=None, duration=2.0, switches=[])
    doc["plant"]["airspeed"] = [{"t": 0.0, "U": 11.0}, {"t": 1.0, "U": 14.0}]
    run = run_in_process(Scenario.from_dict(doc, base_dir=str(RAMP.parent)))
    analysed = analyze_bag(write_run_to_bag(run, tmp_path / "bag", run_id="abc"))
    assert compare_metrics(analysed.to_json(), run.to_json(), tol=1e-12) == []
    assert analysed.airspeeds == run.airspeeds and len(run.airspeeds) == 101  # steps 0..100: 11 .. 14 m/s
    assert analysed.to_json()["airspeed_m_s"] == run.to_json()["airspeed_m_s"] == {"start": 11.0, "end": 14.0}


# --------------------------------------------------------------------------- over ROS
@pytest.mark.slow
def test_a_ramp_through_ros_records_the_airspeed_and_equals_the_in_process_run(tmp_path):
    from aeroelastic_control.analysis.bag_analysis import analyze_bag, compare_metrics
    from aeroelastic_control.bag.reader import read_bag
    from stack_helpers import ros_run_json

    doc = yaml.safe_load(RAMP.read_text())
    doc.update(name="ramp_short", duration=1.5, switches=[{"t": 0.8, "controller": "lqr"}])
    doc["plant"]["airspeed"] = [{"t": 0.0, "U": 11.0}, {"t": 1.0, "U": 14.0}]
    scenario = tmp_path / "ramp_short.yaml"
    scenario.write_text(yaml.safe_dump(doc))
    bag = tmp_path / "bag"
    out = ros_run_json(scenario, bag)
    reference = run_in_process(load_scenario(str(scenario))).to_json()
    strip = lambda m: {k: v for k, v in m.items() if k != "solve_time_ms"}  # noqa: E731 (wall-clock times)
    # Lockstep, the airspeed of each step from the state's stamp: the ROS loop is the in-process loop.
    assert compare_metrics(strip(out), strip(reference), tol=1e-9) == []
    assert [s["controller"] for s in out["segments"]] == ["mpc", "lqr"]
    analysed = analyze_bag(bag).to_json()
    assert compare_metrics(strip(analysed), strip(reference), tol=1e-9) == []
    speeds = [m.message.data for m in read_bag(bag, topics=[contract.AIRSPEED_TOPIC]).messages]
    s = load_scenario(str(scenario))
    given = {s.airspeed_at_step(k) for k in range(s.steps + 1)}
    # Latched keep-last-1: a recorder that lags may skip values of the ramp, but it has the first and the last,
    # and every value it has is one of the profile's.
    assert speeds[0] == 11.0 and speeds[-1] == 14.0 and set(speeds) <= given and len(speeds) >= 2
    assert analysed["airspeed_m_s"] == reference["airspeed_m_s"] == {"start": 11.0, "end": 14.0}


def test_identify_from_a_ramp_bag_is_one_short_line(tmp_path):
    """A bag whose airspeed changes is one flight condition too many for identification: the refusal names the
    range and the count, not every value (a 60 s ramp bag holds 6001)."""
    import subprocess

    from aeroelastic_control.ros.run_to_bag import write_run_to_bag
    from stack_helpers import CLI, ROOT

    doc = load_document(str(RAMP))
    del doc["controllers"]["mpc"]
    doc.update(active="lqr", fallback=None, duration=2.0, switches=[])
    doc["plant"]["airspeed"] = [{"t": 0.0, "U": 11.0}, {"t": 1.0, "U": 14.0}]
    bag = write_run_to_bag(run_in_process(Scenario.from_dict(doc, base_dir=str(RAMP.parent))), tmp_path / "bag",
                           run_id="abc")
    proc = subprocess.run(CLI + ["identify", "--order", "1", "--from-bag", str(bag), "--out", str(tmp_path / "k.npz")],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 2, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert "the airspeed changed during the run (11 to 14 m/s, 101 values)" in last and len(last) < 300, last


@pytest.mark.parametrize("override, message", [
    ("plant.airspeed=1e300", "plant.airspeed: must be 0 or of magnitude"),
    ("plant.airspeed=1e6", "plant.airspeed must be within 0.1..100 m/s (the model is incompressible"),
    ("plant.airspeed=[{t: 0, U: 10}, {t: 0.5, U: 1e7}]", "plant.airspeed.1.U must be within 0.1..100 m/s"),
    ("plant.airspeed=100.5", "plant.airspeed must be within 0.1..100 m/s"),
])
def test_airspeeds_beyond_the_model_are_one_line_errors_exit_2(capsys, override, message):
    """1e300 and 1e6 m/s were a LinAlgError, a profile to 1e7 m/s a crash mid-run (tracebacks): the model is
    incompressible and quasi-steady, so airspeeds are bounded at MAX_AIRSPEED_M_S = 100 m/s (about Mach 0.3)."""
    from aeroelastic_control.cli.main import main

    assert main(["run", str(RAMP), "--in-process", "--set", "duration=1", "--set", override]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err and "Traceback" not in err, err
    with pytest.raises(ConfigError, match=r"^airspeed must be within 0\.1\.\.100 m/s"):
        AeroelasticPlant(1e6)
    assert AeroelasticPlant(100.0).airspeed == 100.0 and AeroelasticPlant(0.1).airspeed == 0.1  # the bounds
