"""The LQR controller core: closed loops on the nonlinear plant, tracking, limits, safe holds, options."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aeroelastic_control.core.actuator import ActuatorLimits
from aeroelastic_control.core.controller import Controller, ControllerContext
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.scenario import Scenario
from aeroelastic_sim.simulator import Simulator
from aeroelastic_sim.model import AeroelasticPlant, PlantParameters
from lqr_baseline.controller import LQRController, from_options, validate
from lqr_baseline.design import DEG, QMax, bryson_weights, lqr_discretised, zoh
from lqr_baseline.settings import OPTION_KEYS, LQRSettings
from lqr_baseline.study import THESIS_TABLES

DT = 0.01
ONE_DEG = math.radians(1.0)


def scenario(airspeed, controller, *, duration=10.0, pitch0_deg=0.0, ref_deg=0.0, nonlinear=True, flap_limit=15.0):
    return Scenario.from_dict({
        "plant": {"airspeed": airspeed, "nonlinear": nonlinear, "flap_limit_deg": flap_limit},
        "initial_state": {"pitch_deg": pitch0_deg},
        "duration": duration,
        "reference": [{"t": 0.0, "pitch_deg": ref_deg}],
        "controllers": {"lqr": {"type": "lqr", **controller}},
        "active": "lqr",
    })


def context(airspeed=12.5, *, path="controllers.lqr", rate=None, nonlinear=True):
    params = PlantParameters() if nonlinear else PlantParameters().linear()
    return ControllerContext(AeroelasticPlant(airspeed, params), DT, math.radians(15.0), rate, path)


def closed_loop(controller, plant, x0, reference, steps):
    """Simulator-driven loop, for cases the scenario format cannot express
    (a design model different from the simulated plant, an airspeed change)."""
    sim = Simulator(plant, initial_state=x0)
    controller.reset(sim.state)
    states = [sim.state]
    for _ in range(steps):
        beta = sim.step(controller.update(sim.t, sim.state, reference))
        controller.observe_applied(beta)
        states.append(sim.state)
    return np.array(states), sim


# --------------------------------------------------------------------------- acceptance: limit cycle
@pytest.mark.parametrize("row", THESIS_TABLES["5.7"], ids=lambda r: f"5.2-set{r.row}")
def test_method1_designs_of_table_5_2_suppress_the_limit_cycle(row):
    result = run_in_process(Scenario.from_dict(row.scenario_dict()))
    after5 = result.t > 5.0 - 1e-9
    assert np.degrees(np.max(np.abs(result.states[after5, 1]))) < 0.05


def test_open_loop_limit_cycle_would_fail_the_criterion():
    # Guards the test above: without control the 12.5 m/s nonlinear plant keeps
    # a limit cycle of several degrees after 5 s.
    doc = THESIS_TABLES["5.7"][0].scenario_dict()
    doc["active"] = None
    result = run_in_process(Scenario.from_dict(doc))
    assert np.degrees(np.max(np.abs(result.states[result.t > 5.0, 1]))) > 1.0


# --------------------------------------------------------------------------- acceptance: tracking
# Table 5.1 set 1 at 6 m/s and Table 5.2 set 3 at 12.5 m/s, with LQI.
TRACKING = {
    6.0: {"qmax": {"plunge": 1, "pitch_deg": 1, "plunge_rate": 1, "pitch_rate_deg_s": 1}, "r_pitch_deg": 1},
    12.5: {"qmax": {"plunge": 1, "pitch_deg": 5, "plunge_rate": 1, "pitch_rate_deg_s": 1}, "r_pitch_deg": 0.1},
}


@pytest.mark.parametrize("airspeed", [6.0, 12.5])
def test_lqi_tracks_one_degree_on_the_nonlinear_plant(airspeed):
    # Tracking case of docs/metrics.md: at rest, 1 deg reference from t = 0, 8 s.
    result = run_in_process(scenario(airspeed, {**TRACKING[airspeed], "tracking": "integral"}, duration=8.0,
                                     ref_deg=1.0))
    last = result.t > 7.0 + 1e-9
    err = np.degrees(np.mean(result.states[last, 1] - result.reference[last]))
    assert abs(err) <= 0.005


@pytest.mark.parametrize("airspeed", [6.0, 12.5])
def test_lqi_removes_the_offset_of_a_wrong_design_model(airspeed):
    # Design and feed-forward from the *linear* model, run on the nonlinear
    # plant: feed-forward alone leaves an offset of about 0.08-0.12 deg; the
    # integral removes it. This is what makes the test above meaningful.
    design_model = AeroelasticPlant(airspeed, PlantParameters().linear())
    plant = AeroelasticPlant(airspeed)
    weights = TRACKING[airspeed]
    qmax = QMax(**weights["qmax"])
    errors = {}
    for tracking in ("feedforward", "integral"):
        ctl = LQRController(design_model, LQRSettings(dt=DT, qmax=qmax, r_pitch_deg=weights["r_pitch_deg"],
                                                      tracking=tracking))
        states, _ = closed_loop(ctl, plant, (0, 0, 0, 0), ONE_DEG, 800)
        errors[tracking] = math.degrees(float(np.mean(states[-100:, 1] - ONE_DEG)))
    assert abs(errors["feedforward"]) > 0.05
    assert abs(errors["integral"]) <= 0.005


def test_feedforward_is_exact_when_the_model_is_the_plant():
    # x_ss/beta_ss include the nonlinear spring, so the steady state is offset-free.
    result = run_in_process(scenario(12.5, {**TRACKING[12.5]}, duration=8.0, ref_deg=1.0))
    _, beta_ss = AeroelasticPlant(12.5).steady_state(ONE_DEG)
    assert abs(math.degrees(result.states[-1, 1]) - 1.0) < 1e-4
    assert result.flap[-1] == pytest.approx(beta_ss, rel=1e-4)


# --------------------------------------------------------------------------- the law itself
def test_law_is_feedforward_minus_state_feedback():
    plant = AeroelasticPlant(6.0)
    ctl = LQRController(plant, LQRSettings(dt=DT, flap_limit=math.inf))
    q, r = bryson_weights(1, QMax(), 1.0)
    k = lqr_discretised(plant.A, plant.B, q, r, DT).K
    x_ss, beta_ss = plant.steady_state(0.01)
    x = np.array([0.001, 0.02, -0.01, 0.3])
    ctl.reset(x)
    assert ctl.update(0.0, x, 0.01) == pytest.approx(beta_ss - float((k @ (x - x_ss))[0]), rel=1e-12)
    assert ctl.last_solve.ok and ctl.last_solve.time_s is not None
    np.testing.assert_array_equal(ctl.K, k)
    assert isinstance(ctl, Controller)


def test_saturation_and_rate_limit():
    ctl = LQRController(AeroelasticPlant(12.5), LQRSettings(dt=DT, flap_limit=math.radians(5.0),
                                                            flap_rate_limit=math.radians(100.0)))
    big = np.array([0.0, math.radians(10.0), 0.0, 0.0])
    ctl.reset(big)
    # Rate limit first: 100 deg/s for 0.01 s from the applied 0.
    beta = ctl.update(0.0, big, 0.0)
    assert abs(beta) == pytest.approx(math.radians(1.0), rel=1e-12) and ctl.last_solve.detail["saturated"]
    for _ in range(10):
        ctl.observe_applied(beta)
        beta = ctl.update(0.0, big, 0.0)
    assert abs(beta) == pytest.approx(math.radians(5.0), rel=1e-12)


def test_integral_does_not_wind_up_while_saturated():
    ctl = LQRController(AeroelasticPlant(6.0), LQRSettings(tracking="integral", dt=DT, flap_limit=math.radians(0.5)))
    x = np.zeros(4)
    ctl.reset(x)
    for _ in range(200):
        ctl.update(0.0, x, ONE_DEG)  # 1 deg below the reference, flap pinned at the limit
        assert ctl.last_solve.detail["saturated"]
    assert ctl.integral_state == 0.0
    # Unsaturated, it integrates: dt * error per step.
    free = LQRController(AeroelasticPlant(6.0), LQRSettings(tracking="integral", dt=DT, flap_limit=math.inf))
    free.reset(x)
    free.update(0.0, x, ONE_DEG)
    assert free.integral_state == pytest.approx(-DT * ONE_DEG, rel=1e-12)


@pytest.mark.parametrize("bad", [[0.0, math.nan, 0.0, 0.0], [0.0, math.inf, 0.0, 0.0], [0.0, 0.0, 0.0],
                                 "not a state"])
def test_non_finite_state_holds_the_applied_flap_with_a_status(bad):
    ctl = LQRController(AeroelasticPlant(12.5), LQRSettings(dt=DT, tracking="integral"))
    ctl.reset(np.zeros(4))
    ctl.observe_applied(0.03)
    z_before = ctl.integral_state
    assert ctl.update(0.0, bad, 0.0) == 0.03
    assert ctl.last_solve.status == "invalid_state" and not ctl.last_solve.ok
    assert ctl.integral_state == z_before  # a bad sample does not touch the integral
    assert ctl.update(0.0, np.zeros(4), math.nan) == 0.03 and ctl.last_solve.status == "invalid_state"
    ctl.update(0.0, np.zeros(4), 0.0)
    assert ctl.last_solve.ok


# --------------------------------------------------------------------------- airspeed changes
def test_set_airspeed_redesigns_the_gain():
    q, r = bryson_weights(1, QMax(), 1.0)
    ctl = LQRController(AeroelasticPlant(6.0), LQRSettings(dt=DT))
    ctl.set_airspeed(12.5)
    p12 = AeroelasticPlant(12.5)
    np.testing.assert_allclose(ctl.K, lqr_discretised(p12.A, p12.B, q, r, DT).K, rtol=1e-12)
    assert ctl.plant.airspeed == 12.5
    _, beta_ss = p12.steady_state(ONE_DEG)
    ctl.reset(np.zeros(4))
    x_ss, _ = p12.steady_state(ONE_DEG)
    assert ctl.update(0.0, x_ss, ONE_DEG) == pytest.approx(beta_ss, rel=1e-12)  # feed-forward follows too


def test_one_controller_serves_a_changing_flight_condition():
    # 6 m/s for 3 s, then 12.5 m/s (above flutter). With this light design
    # (method 2, Qmax 10 deg, R 5 deg, Table 4.10 row 4) the 6 m/s gain leaves
    # the 12.5 m/s loop unstable (eigenvalue +0.033/s), so only the redesigned
    # gain keeps the wing regulated.
    def run(redesign):
        ctl = LQRController(AeroelasticPlant(6.0), LQRSettings(dt=DT, q_method=2, qmax=QMax(pitch_deg=10.0),
                                                               r_pitch_deg=5.0))
        sim = Simulator(AeroelasticPlant(6.0), initial_state=(0.0, math.radians(5.0), 0.0, 0.0))
        ctl.reset(sim.state)
        pitch = []
        for k in range(1000):
            if k == 300:
                sim.set_airspeed(12.5)
                if redesign:
                    ctl.set_airspeed(12.5)
                sim.state = (sim.state[0], sim.state[1] + math.radians(2.0), *sim.state[2:])  # a gust at the switch
            ctl.observe_applied(sim.step(ctl.update(sim.t, sim.state, 0.0)))
            pitch.append(sim.state[1])
        return np.degrees(np.abs(pitch[-200:])).max()

    assert run(True) < 0.01
    assert run(False) > 0.5


def test_failed_redesign_keeps_the_previous_gain():
    ctl = LQRController(AeroelasticPlant(6.0), LQRSettings(dt=DT))
    k = ctl.K.copy()
    with pytest.raises(ConfigError, match=r"airspeed must be finite and > 0 m/s, got -3"):
        ctl.set_airspeed(-3)
    np.testing.assert_array_equal(ctl.K, k)
    assert ctl.plant.airspeed == 6.0


@pytest.mark.parametrize("design", ["continuous", "discrete", "fixed_horizon"])
@pytest.mark.parametrize("tracking", ["feedforward", "integral"])
def test_every_design_and_tracking_mode_regulates_at_12p5(design, tracking):
    result = run_in_process(scenario(12.5, {**TRACKING[12.5], "design": design, "tracking": tracking},
                                     pitch0_deg=5.0))
    assert np.degrees(np.max(np.abs(result.states[result.t > 5.0, 1]))) < 0.05
    assert all(s == "ok" for s in result.statuses["lqr"])


def test_lqi_gain_matches_augmented_dlqr_from_python_control():
    import control

    plant = AeroelasticPlant(12.5)
    ctl = LQRController(plant, LQRSettings(dt=DT, tracking="integral", integral_gain=50.0))
    ad, bd = zoh(plant.A, plant.B, DT)
    a = np.block([[ad, np.zeros((4, 1))], [np.array([[0.0, DT, 0.0, 0.0]]), np.ones((1, 1))]])
    b = np.vstack([bd, [[0.0]]])
    q, r = bryson_weights(1, QMax(), 1.0)
    qa = np.zeros((5, 5))
    qa[:4, :4] = q
    qa[4, 4] = 50.0 * DEG ** 2  # integral in deg s
    k, _, _ = control.dlqr(a, b, qa, r)
    np.testing.assert_allclose(ctl.design.K, k, rtol=1e-8)


# --------------------------------------------------------------------------- scenario options
def test_options_build_the_documented_weights():
    cfg = LQRSettings.from_options({"q_method": 1, "qmax": {"plunge": 0.1, "pitch_deg": 10, "plunge_rate": 0.1,
                                                       "pitch_rate_deg_s": 1}, "r_pitch_deg": 0.5})
    q, r = cfg.weights()
    np.testing.assert_allclose(np.diag(q), [100.0, (DEG / 10) ** 2, 100.0, DEG ** 2])
    np.testing.assert_allclose(r, [[(DEG / 0.5) ** 2]])
    explicit = LQRSettings.from_options({"Q": q.tolist(), "R": r.tolist()})
    ctl_a = from_options({"q_method": 1, "qmax": {"plunge": 0.1, "pitch_deg": 10, "plunge_rate": 0.1,
                                                   "pitch_rate_deg_s": 1}, "r_pitch_deg": 0.5}, context())
    ctl_b = from_options({"Q": q.tolist(), "R": float(r[0, 0])}, context())
    np.testing.assert_allclose(ctl_a.K, ctl_b.K, rtol=1e-12)
    assert explicit.Q is not None


def test_options_reach_the_controller():
    ctl = from_options({"design": "fixed_horizon", "horizon": 3.0, "tracking": "integral", "integral_gain": 7.0},
                       context(rate=1.0))
    assert ctl.design.kind == "fixed_horizon" and ctl.design.horizon == 3.0
    assert ctl.settings.integral_gain == 7.0 and ctl.settings.flap_rate_limit == 1.0 and ctl.dt == DT


@pytest.mark.parametrize("options,match", [
    ({"gain": 1}, r"^controllers\.lqr\.gain: unknown key"),
    ({"qmax": {"pitch": 1}}, r"^controllers\.lqr\.qmax\.pitch: unknown key"),
    ({"r_pitch_deg": -1}, r"^controllers\.lqr\.r_pitch_deg: must be > 0, got -1"),
    ({"r_pitch_deg": "big"}, r"^controllers\.lqr\.r_pitch_deg: expected a number"),
    ({"qmax": {"plunge": 0}}, r"^controllers\.lqr\.qmax\.plunge: must be > 0, got 0"),
    ({"q_method": 3}, r"^controllers\.lqr\.q_method: must be 1 or 2, got 3"),
    ({"q_method": 2, "qmax": {"plunge": 1, "pitch_deg": 1}},
     r"^controllers\.lqr\.qmax\.plunge: not used by q_method 2"),
    ({"design": "mpc"}, r"^controllers\.lqr\.design: must be one of continuous, discrete, fixed_horizon"),
    ({"tracking": "pid"}, r"^controllers\.lqr\.tracking: must be one of feedforward, integral"),
    ({"horizon": 4.0}, r"^controllers\.lqr\.horizon: only used with design fixed_horizon"),
    ({"design": "fixed_horizon", "horizon": 0}, r"^controllers\.lqr\.horizon: must be > 0"),
    ({"integral_gain": 1.0}, r"^controllers\.lqr\.integral_gain: only used with tracking integral"),
    ({"tracking": "integral", "integral_gain": -1.0}, r"^controllers\.lqr\.integral_gain: must be > 0"),
    ({"Q": np.eye(4).tolist(), "qmax": {"pitch_deg": 1}}, r"^controllers\.lqr\.Q: give either Q or q_method/qmax"),
    ({"R": 1.0, "r_pitch_deg": 1}, r"^controllers\.lqr\.R: give either R or r_pitch_deg"),
    ({"Q": [[1, 0, 0], [0, 1, 0]]}, r"^controllers\.lqr\.Q must be square, got 2x3"),
    ({"Q": np.eye(3).tolist()}, r"^controllers\.lqr\.Q must be 4x4"),
    ({"R": -1.0}, r"^controllers\.lqr\.R must be positive definite"),
    ({"R": [[1.0, 0.0]]}, r"^controllers\.lqr\.R must be square"),
    ({"Q": np.zeros((4, 4)).tolist()}, r"^controllers\.lqr: Q does not weight the mode"),
    ("discrete", r"^controllers\.lqr: expected a mapping"),
])
def test_bad_options_refused_with_dotted_path(options, match):
    with pytest.raises(ConfigError, match=match):
        from_options(options, context())


def test_scenario_refuses_bad_lqr_options_before_running():
    with pytest.raises(ConfigError, match=r"^controllers\.lqr\.r_pitch_deg: must be > 0, got -1"):
        scenario(6.0, {"r_pitch_deg": -1})


# --------------------------------------------------------------------------- settings: one place, validated once
def test_settings_hold_every_option_with_its_default_and_doc():
    import ast
    import dataclasses
    import inspect
    import textwrap

    s = LQRSettings.from_options({}, "controllers.lqr")
    assert s == LQRSettings() and s.path == "controllers.lqr"
    assert set(OPTION_KEYS) == {f.name for f in dataclasses.fields(LQRSettings)} - {
        "dt", "flap_limit", "flap_rate_limit", "flap_lag", "flap_delay_steps", "path"}
    body = ast.parse(textwrap.dedent(inspect.getsource(LQRSettings))).body[0].body
    documented = {a.target.id for a, b in zip(body, body[1:]) if isinstance(a, ast.AnnAssign)
                  and isinstance(b, ast.Expr) and isinstance(b.value, ast.Constant) and isinstance(b.value.value, str)}
    assert {f.name for f in dataclasses.fields(LQRSettings)} <= documented
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.design = "continuous"  # type: ignore[misc]
    with pytest.raises(ConfigError, match=r"^lqr\.r_pitch_deg: must be > 0, got -1"):
        LQRSettings(r_pitch_deg=-1)


def test_the_scenario_check_validates_without_building_the_controller(built_instances):
    built = built_instances(LQRController)
    sc = scenario(12.5, {**TRACKING[12.5], "tracking": "integral"})
    assert built == [] and isinstance(sc.controller_settings["lqr"], LQRSettings)
    c = sc.build_controller("lqr")
    assert built == [c] and c.settings is sc.controller_settings["lqr"]
    # A design without a stabilising solution is refused by the check, still without building anything.
    with pytest.raises(ConfigError, match=r"^controllers\.lqr: Q does not weight the mode"):
        scenario(12.5, {"Q": np.zeros((4, 4)).tolist()})
    assert len(built) == 1


@pytest.mark.parametrize("design", ["continuous", "discrete", "fixed_horizon"])
@pytest.mark.parametrize("tracking", ["feedforward", "integral"])
@pytest.mark.parametrize("Q", [np.zeros((4, 4)), np.diag([0.0, 1.0, 0.0, 0.0]), np.diag([1.0, 0.0, 0.0, 0.0])])
def test_validate_refuses_exactly_what_the_design_refuses(design, tracking, Q):
    options = {"design": design, "tracking": tracking, "Q": Q.tolist()}
    try:
        from_options(options, context(12.5))
        refused = None
    except ConfigError as exc:
        refused = str(exc)
    if refused is None:
        validate(options, context(12.5))
    else:
        with pytest.raises(ConfigError) as exc:
            validate(options, context(12.5))
        assert str(exc.value) == refused


def test_the_plant_applies_exactly_what_the_lqr_commands():
    """The LQR limits its command with the actuator's own rule: the simulator never clips it further."""
    plant = AeroelasticPlant(12.5)
    limits = ActuatorLimits(math.radians(3.0), math.radians(40.0))
    ctl = LQRController(plant, LQRSettings(**{k: v for k, v in TRACKING[12.5].items() if k != "qmax"},
                                           qmax=QMax(**TRACKING[12.5]["qmax"]), tracking="integral",
                                           flap_limit=limits.flap_limit, flap_rate_limit=limits.flap_rate_limit))
    sim = Simulator(plant, limits=limits, initial_state=(0.0, math.radians(5.0), 0.0, 0.0))
    ctl.reset(sim.state)
    commands = []
    for _ in range(300):
        u = ctl.update(sim.t, sim.state, ONE_DEG)
        applied = sim.step(u)
        assert applied == u
        commands.append(u)
        ctl.observe_applied(applied)
    assert max(map(abs, commands)) == pytest.approx(math.radians(3.0))
    assert max(abs(b - a) for a, b in zip(commands, commands[1:])) == pytest.approx(math.radians(40.0) * DT)
