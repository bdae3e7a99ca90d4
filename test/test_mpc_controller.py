"""The Volterra MPC controller: options, the exact model, hold/free, fallback, robustness."""

import dataclasses
import math
import os

import numpy as np
import pytest

from aeroelastic_control.core.actuator import ActuatorLimits
from aeroelastic_control.core.controller import ControllerContext
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.simulation.scenario import Scenario
from aeroelastic_sim.simulator import Simulator
from aeroelastic_sim.model import AeroelasticPlant, PlantParameters
from volterra_mpc.controller import VolterraMPC, build, config_warnings, from_options, validate
from volterra_mpc.models import ExactVolterraModel, prediction_model
from volterra_mpc.predictor import nodal_interpolation
from volterra_mpc.settings import OPTION_KEYS, MPCSettings
from volterra_mpc.optimizer import Solution

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
KERNELS = os.path.join(ROOT, "config", "kernels")


def context(U=6.0, nonlinear=True, flap_limit_deg=15.0, rate_deg_s=None, params=None, realtime=False):
    p = params or PlantParameters()
    if not nonlinear:
        p = p.linear()
    return ControllerContext(plant=AeroelasticPlant(U, p), dt=0.01, flap_limit=math.radians(flap_limit_deg),
                             flap_rate_limit=None if rate_deg_s is None else math.radians(rate_deg_s),
                             path="controllers.mpc", base_dir=ROOT, realtime=realtime)


BASE = {"kernels": "exact", "order": 1, "horizon": 4.0, "control_horizon": 2.0, "node_spacing": 0.25}


# --------------------------------------------------------------------------- options
@pytest.mark.parametrize("options, match", [
    ({**BASE, "bogus": 1}, r"controllers\.mpc\.bogus: unknown key"),
    ({k: v for k, v in BASE.items() if k != "kernels"}, r"controllers\.mpc\.kernels: missing"),
    ({**BASE, "order": 4}, r"controllers\.mpc\.order: must be <= 3"),
    ({**BASE, "order": True}, r"controllers\.mpc\.order"),
    ({**BASE, "horizon": 4.1}, r"controllers\.mpc\.horizon: 4\.1 s is not a whole number of node_spacing"),
    ({**BASE, "node_spacing": 0.125}, r"controllers\.mpc\.node_spacing: 0\.125 s is not a whole number"),
    ({**BASE, "control_horizon": 5.0}, r"controllers\.mpc\.control_horizon: 5\.0 s exceeds"),
    ({**BASE, "control_horizon": 0.01}, r"controllers\.mpc\.first_node: 'hold' with control_horizon = dt"),
    ({**BASE, "first_node": "pinned"}, r"controllers\.mpc\.first_node: must be one of hold, free"),
    ({**BASE, "w_pitch": -1}, r"controllers\.mpc\.w_pitch: must be >= 0"),
    ({**BASE, "w_pitch": 0}, r"controllers\.mpc\.w_pitch: w_pitch and w_plunge cannot both be 0"),
    ({**BASE, "integral": "fast"}, r"controllers\.mpc\.integral"),
    ({**BASE, "kernels": "no_such_file.npz"}, r"controllers\.mpc\.kernels: file not found"),
    ({**BASE, "pad_to": 0}, r"controllers\.mpc\.pad_to: must be > 0"),
])
def test_options_are_validated_with_the_dotted_path(options, match):
    with pytest.raises(ConfigError, match=match):
        from_options(options, context())


def test_scenario_builds_the_controller_and_refuses_bad_keys():
    doc = {"plant": {"airspeed": 6.0}, "controllers": {"mpc": {"type": "volterra_mpc", **BASE}}, "active": "mpc"}
    Scenario.from_dict(doc)
    doc["controllers"]["mpc"]["w_alpha"] = 100
    with pytest.raises(ConfigError, match=r"^controllers\.mpc\.w_alpha: unknown key"):
        Scenario.from_dict(doc)


def test_config_derived_sizes():
    c = MPCSettings(horizon=4.0, node_spacing=0.25, control_horizon=0.5)
    assert (c.horizon_steps, c.node_steps, c.n_nodes, c.control_steps) == (400, 25, 17, 50)


def test_interpolation_matrix():
    P = nodal_interpolation(4, 2, with_end=True)
    np.testing.assert_allclose(P @ np.array([0.0, 2.0, 4.0]), [0, 1, 2, 3, 4])
    np.testing.assert_allclose(P.sum(axis=1), 1.0)


# --------------------------------------------------------------------------- the exact model
def test_exact_order1_is_the_zoh_linear_plant():
    """V0 and V1 of the linear plant are exactly the ZOH free and forced responses."""
    plant = AeroelasticPlant(12.5, PlantParameters().linear())
    P = nodal_interpolation(200, 20, with_end=True)
    model = ExactVolterraModel(plant, 0.01, P, 1)
    x0 = np.array([0.001, math.radians(3), -0.01, 0.2])
    z = np.radians(np.linspace(-2, 3, P.shape[1]))
    pred = model.prepare(x0).evaluate(z)
    pitch, plunge, Jp = pred.pitch, pred.plunge, pred.d_pitch
    sim = Simulator(plant, dt=0.01, substeps=50, limits=ActuatorLimits(math.radians(90)), initial_state=x0)
    states, _ = sim.simulate(P[:200] @ z)
    np.testing.assert_allclose(pitch, states[1:, 1], atol=1e-9)
    np.testing.assert_allclose(plunge, states[1:, 0], atol=1e-11)
    # Linear in the nodes: the Jacobian is the response matrix.
    p2 = model.prepare(x0).evaluate(z + 0.01).pitch
    np.testing.assert_allclose(p2 - pitch, Jp @ np.full(len(z), 0.01), atol=1e-12)


def test_exact_higher_orders_converge_to_the_nonlinear_plant():
    plant = AeroelasticPlant(6.0)
    P = nodal_interpolation(200, 25, with_end=True)
    x0 = np.array([0.0, math.radians(5), 0.0, 0.0])
    z = np.radians(np.array([0, -3, 2, 4, -1, 0, 1, 0, 0]))
    sim = Simulator(plant, dt=0.01, substeps=8, limits=ActuatorLimits(math.radians(90)), initial_state=x0)
    truth = sim.simulate(P[:200] @ z)[0][1:, 1]
    errors = []
    for order in (1, 2, 3):
        model = ExactVolterraModel(plant, 0.01, P, order)
        pred = model.prepare(x0).evaluate(z)
        pitch, Jp = pred.pitch, pred.d_pitch
        errors.append(np.max(np.abs(pitch - truth)))
        # Jacobian against central differences.
        dz = np.zeros_like(z)
        dz[3] = 1e-6
        fd = (model.prepare(x0).evaluate(z + dz).pitch - model.prepare(x0).evaluate(z - dz).pitch) / 2e-6
        np.testing.assert_allclose(Jp[:, 3], fd, atol=1e-7)
    assert errors[1] < 0.3 * errors[0] and errors[2] < 0.5 * errors[1]
    assert math.degrees(errors[2]) < 0.1  # 5 deg start, 4 deg flap: the series is truncated at order 3


# --------------------------------------------------------------------------- behaviour
def test_hold_pins_each_new_plan_to_the_applied_flap():
    c = from_options({**BASE, "control_horizon": 0.5}, context())
    sim = Simulator(c.plant, dt=0.01, initial_state=(0, math.radians(5), 0, 0))
    c.reset(sim.state)
    applied_before = []
    for k in range(120):
        before = c.applied
        u = c.update(k * 0.01, sim.state, 0.0)
        if c.last_solve.detail.get("solved"):
            applied_before.append((before, u))
        c.observe_applied(sim.step(u))
    assert len(applied_before) == 3  # t = 0, 0.5, 1.0
    for before, u in applied_before:
        assert u == pytest.approx(before, abs=1e-12)


def test_free_mode_resolves_every_step_and_respects_the_rate_limit():
    ctx = context(U=12.5, rate_deg_s=60.0)
    c = from_options({**BASE, "control_horizon": 0.01, "first_node": "free", "node_spacing": 0.1}, ctx)
    sim = Simulator(ctx.plant, dt=0.01, limits=ActuatorLimits(ctx.flap_limit, ctx.flap_rate_limit),
                    initial_state=(0, math.radians(5), 0, 0))
    c.reset(sim.state)
    prev = 0.0
    for k in range(100):
        u = c.update(k * 0.01, sim.state, 0.0)
        assert c.last_solve.detail["solved"]
        # Not a realtime run: no wall-time budget, so no solve is cut however loaded the machine.
        assert c.last_solve.status == "ok", c.last_solve
        assert abs(u - prev) <= ctx.flap_rate_limit * 0.01 + 1e-12
        prev = sim.step(u)
        c.observe_applied(prev)


def test_solver_failure_falls_back_to_the_shifted_plan(monkeypatch):
    c = from_options({**BASE, "control_horizon": 0.5}, context())
    x = np.array([0, math.radians(5), 0, 0])
    c.reset(x)
    first = [c.update(k * 0.01, x, 0.0) for k in range(50)]
    plan = c._plan.copy()
    for k in range(50):
        c.observe_applied(first[k])
    monkeypatch.setattr(c.problem, "solve_qp",
                        lambda *a, **k: Solution(None, "time_limit_reached", 10, 1))
    u = c.update(0.5, x, 0.0)
    assert c.last_solve.status == "fallback_shifted_plan"
    assert u == pytest.approx(float(plan[50]))
    u2 = c.update(0.51, x, 0.0)  # retried every step while failing
    assert c.last_solve.status == "fallback_shifted_plan" and u2 == pytest.approx(float(plan[51]))


def test_failure_before_any_plan_holds_the_applied_flap(monkeypatch):
    c = from_options({**BASE}, context())
    c.reset(np.zeros(4))
    monkeypatch.setattr(c.problem, "solve_qp", lambda *a, **k: Solution(None, "primal_infeasible", 0, 1))
    c.observe_applied(0.05)
    assert c.update(0.0, np.zeros(4), 0.0) == 0.05
    assert c.last_solve.status == "fallback_hold"


def test_invalid_state_holds_the_applied_flap():
    c = from_options(dict(BASE), context())
    c.reset(np.zeros(4))
    c.observe_applied(0.02)
    assert c.update(0.0, [0, math.nan, 0, 0], 0.0) == 0.02
    assert c.last_solve.status == "invalid_state"


# --------------------------------------------------------------------------- robustness
def closed_loop(options, *, U=12.5, tracking=False, flap_limit_deg=15.0, rate_deg_s=None, noise_deg=0.0,
                plant_params=None, duration=8.0, seed=0):
    """Run the controller against a plant that may differ from its design model; return (pitch, cmds)."""
    design = context(U, flap_limit_deg=flap_limit_deg, rate_deg_s=rate_deg_s)
    c = from_options(options, design)
    plant = AeroelasticPlant(U, plant_params or PlantParameters())
    sim = Simulator(plant, dt=0.01, limits=ActuatorLimits(design.flap_limit, design.flap_rate_limit),
                    initial_state=(0, 0 if tracking else math.radians(5), 0, 0))
    rng = np.random.default_rng(seed)
    c.reset(sim.state)
    ref = math.radians(1.0) if tracking else 0.0
    pitch, cmds = [], []
    for k in range(int(duration / 0.01)):
        x = np.array(sim.state)
        x[1] += math.radians(noise_deg) * rng.standard_normal()
        u = c.update(k * 0.01, x, ref)
        cmds.append(u)
        assert math.isfinite(u) and abs(u) <= design.flap_limit + 1e-12
        if design.flap_rate_limit is not None:
            assert abs(u - c.applied) <= design.flap_rate_limit * 0.01 + 1e-12
        c.observe_applied(sim.step(u))
        pitch.append(sim.state[1])
    return np.degrees(pitch), np.degrees(cmds)


BEST = {"kernels": "exact", "order": 1, "horizon": 4.0, "control_horizon": 0.01, "node_spacing": 0.1,
        "first_node": "free"}


@pytest.mark.parametrize("case", ["rate_limit", "saturating", "noise", "k_alpha2_error"])
def test_robustness_at_flutter_speed(case):
    kw = {}
    if case == "rate_limit":
        kw["rate_deg_s"] = 40.0
    elif case == "saturating":
        kw["flap_limit_deg"] = 2.0
    elif case == "noise":
        kw["noise_deg"] = 0.05
    else:
        kw["plant_params"] = PlantParameters(k_alpha=(2.82, 14.1 * 1.2))
    pitch, cmds = closed_loop({**BEST, "integral": 2.0}, **kw)
    # Stable: the 5 deg initial pitch (or limit cycle of 3 deg RMS) is gone in the last 2 s.
    assert np.max(np.abs(pitch[-200:])) < (0.3 if case == "noise" else 0.1), case
    if case == "saturating":
        assert np.max(np.abs(cmds)) == pytest.approx(2.0)  # it did saturate


def test_robustness_thesis_design_with_model_error_and_noise():
    """Hold mode, T_C = 2 s, the thesis's 12.5 m/s tracking design, with everything wrong at once."""
    pitch, _ = closed_loop({**BASE, "node_spacing": 0.1}, tracking=True, noise_deg=0.05, rate_deg_s=100.0,
                           plant_params=PlantParameters(k_alpha=(2.82, 14.1 * 0.8)))
    assert np.max(np.abs(pitch[-200:] - 1.0)) < 0.5


def test_order3_with_model_error_stays_stable():
    pitch, _ = closed_loop({**BASE, "order": 3, "control_horizon": 0.5, "pad_to": 4.0}, U=6.0, noise_deg=0.05,
                           plant_params=PlantParameters(k_alpha=(2.82, 14.1 * 1.2)), duration=6.0)
    assert np.max(np.abs(pitch[-100:])) < 0.2


# --------------------------------------------------------------------------- identified kernels
def test_identified_order1_kernels_predict_like_the_exact_model():
    ctx = context(6.0)
    a = from_options({**BASE, "kernels": "config/kernels/u6_order1.npz"}, ctx)
    b = from_options(dict(BASE), ctx)
    x0 = np.array([0.0, math.radians(5), 0.0, 0.0])
    z = np.radians(np.linspace(-3, 3, 17))
    pa = a.model.prepare(x0).evaluate(z).pitch
    pb = b.model.prepare(x0).evaluate(z).pitch
    assert np.max(np.abs(pa - pb)) < 0.05 * np.max(np.abs(pb))


def test_kernel_horizon_beyond_memory_needs_padding():
    with pytest.raises(ConfigError, match=r"controllers\.mpc\.horizon: .*pad"):
        from_options({**BASE, "kernels": "config/kernels/u6_order3.npz", "order": 3}, context(6.0))


@pytest.mark.parametrize("name, order", [("u6_order3.npz", 3), ("u12p5_order2.npz", 2), ("u12p5_order1.npz", 1)])
def test_fast_kernel_adapter_matches_the_reference_predictor(name, order):
    """Our specialised evaluation equals volterra_mpc.predictor.Predictor (Eq. 3.17, past_flap=None)."""
    from volterra_mpc.models import KernelVolterraModel
    from volterra_mpc.kernels import KernelSet
    from volterra_mpc.predictor import Predictor

    k = KernelSet.load(os.path.join(KERNELS, name))
    if k.fading_memory:
        k = k.padded(4.0)
    P = nodal_interpolation(400, 25, with_end=True)
    ours = KernelVolterraModel(k, P, order).prepare(np.array([0.001, 0.05, -0.01, 0.3]))
    ref = Predictor(k, P[:400], order=order).prepare(np.array([0.001, 0.05, -0.01, 0.3]))
    z = np.radians(np.linspace(-3, 4, 17))
    o = ours.evaluate(z)
    pitch, plunge, Jp, Jh = o.pitch, o.plunge, o.d_pitch, o.d_plunge
    r = ref.evaluate(z)
    np.testing.assert_allclose(pitch, r.pitch, atol=1e-12)
    np.testing.assert_allclose(plunge, r.plunge, atol=1e-13)
    np.testing.assert_allclose(Jp, r.d_pitch, atol=1e-12)
    np.testing.assert_allclose(Jh, r.d_plunge, atol=1e-13)


def test_a_coefficient_swap_predicts_as_a_model_built_for_the_new_kernels():
    """with_kernels (what adaptation and schedule interpolation use instead of re-filtering the bases) gives the
    model a fresh build would, and refuses a kernel set on other bases."""
    from volterra_mpc.kernels import KernelSet
    from volterra_mpc.models import KernelVolterraModel

    k = KernelSet.load(os.path.join(KERNELS, "u6_order2.npz"))
    P = nodal_interpolation(200, 25, with_end=True)
    base = KernelVolterraModel(k, P, 2)
    rng = np.random.default_rng(3)
    other = dataclasses.replace(k, v0=k.v0 * (1 + 0.1 * rng.standard_normal(k.v0.shape)),
                        coefficients=tuple(c * 1.2 for c in k.coefficients))
    x0, z = np.array([0.001, 0.05, -0.01, 0.3]), np.radians(np.linspace(-3, 4, P.shape[1]))
    swapped = base.with_kernels(other).prepare(x0).evaluate(z)
    fresh = KernelVolterraModel(other, P, 2).prepare(x0).evaluate(z)
    for a, b in ((swapped.pitch, fresh.pitch), (swapped.plunge, fresh.plunge), (swapped.d_pitch, fresh.d_pitch)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-15)  # the same arithmetic on the same tables
    assert not np.allclose(swapped.pitch, base.prepare(x0).evaluate(z).pitch)  # and not the old kernels
    with pytest.raises(ConfigError, match="other bases"):
        base.with_kernels(KernelSet.load(os.path.join(KERNELS, "u12p5_order2.npz")))


def test_robustness_with_identified_kernels():
    """The best 12.5 m/s tracking design on identified kernels, plant k_alpha2 +20 %, 0.05 deg noise, rate limit."""
    opts = {**BEST, "kernels": "config/kernels/u12p5_order1.npz", "horizon": 2.0, "node_spacing": 0.05,
            "integral": 2.0}
    pitch, _ = closed_loop(opts, tracking=True, noise_deg=0.05, rate_deg_s=100.0,
                           plant_params=PlantParameters(k_alpha=(2.82, 14.1 * 1.2)))
    assert abs(np.mean(pitch[-100:]) - 1.0) < 0.05 and np.ptp(pitch[-200:]) < 0.5


def test_terminal_cost_and_plunge_weight():
    """Both options build (DARE terminal weight, plunge rows) and keep the 12.5 m/s loop stable."""
    c = from_options({**BEST, "terminal_cost": 1.0, "w_plunge": 1.0}, context(12.5))
    assert c._terminal is not None and c._terminal.shape == (4, 4)
    assert np.all(np.linalg.eigvalsh(c._terminal.T @ c._terminal) > 0)
    pitch, _ = closed_loop({**BEST, "terminal_cost": 1.0, "w_plunge": 1.0}, duration=6.0)
    assert np.max(np.abs(pitch[-100:])) < 0.1


def test_resolving_every_step_uses_one_real_time_iteration():
    c = from_options({**BEST, "order": 3}, context(6.0))
    assert c.solver_settings.gn_max_iter == 1 and not c.solver_settings.line_search
    c2 = from_options({**BASE, "order": 3, "horizon": 2.0}, context(6.0))
    assert c2.solver_settings.gn_max_iter > 1 and c2.solver_settings.line_search
    assert c2.solver_settings.time_limit is None  # in process: no wall-time budget
    realtime = from_options({**BASE, "order": 3, "horizon": 2.0}, context(6.0, realtime=True))
    assert realtime.solver_settings.time_limit <= 0.8 * 0.01


def test_time_limit_option():
    c = from_options({**BASE, "time_limit": 0.5}, context(realtime=True))
    assert c.solver_settings.time_limit == 0.5 and c.settings.realtime
    assert from_options({**BASE, "time_limit": 0.5}, context()).solver_settings.time_limit is None  # realtime only
    with pytest.raises(ConfigError, match=r"controllers\.mpc\.time_limit: must be > 0"):
        from_options({**BASE, "time_limit": 0}, context())


def test_an_in_process_run_does_not_depend_on_a_wall_clock_budget():
    # Outside a realtime run a solve is bounded by iterations only: a 1 us time_limit, which cuts every solve of a
    # realtime run, changes nothing in process (the same trajectory to the bit), so neither does a loaded machine.
    from aeroelastic_control.simulation.in_process import run_in_process
    from aeroelastic_control.simulation.scenario import load_scenario

    path = os.path.join(ROOT, "config", "scenarios", "u6_regulator_thesis.yaml")
    base = run_in_process(load_scenario(path, ["duration=1.0"]))
    tiny = load_scenario(path, ["duration=1.0", "controllers.mpc.time_limit=1e-6"])
    run = run_in_process(tiny)
    np.testing.assert_array_equal(run.states, base.states)
    assert run.to_json()["not_ok_steps"] == {"mpc": 0}
    # The same budget where it counts (a realtime run's controller): the solve is cut before its first QP.
    c = tiny.build_controller("mpc", realtime=True)
    x0 = np.array([0.0, math.radians(5.0), 0.0, 0.0])
    c.reset(x0)
    c.update(0.0, x0, 0.0)
    assert c.last_solve.detail["failed"] == "time_limit_reached" and c.last_solve.status == "fallback_hold"


# --------------------------------------------------------------------------- settings: one place, validated once
def undocumented_fields(cls):
    """Fields of dataclass ``cls`` without a docstring right under them in its source."""
    import ast
    import inspect
    import textwrap

    body = ast.parse(textwrap.dedent(inspect.getsource(cls))).body[0].body
    documented = {stmt.target.id for stmt, after in zip(body, body[1:])
                  if isinstance(stmt, ast.AnnAssign) and isinstance(after, ast.Expr)
                  and isinstance(after.value, ast.Constant) and isinstance(after.value.value, str)}
    return [f.name for f in dataclasses.fields(cls) if f.name not in documented]


def test_settings_hold_every_option_with_its_default_and_doc():
    s = MPCSettings.from_options({"kernels": "exact"}, "controllers.mpc", dt=0.01)
    assert s == MPCSettings()  # the defaults of the options are the fields' defaults (path is not compared)
    assert s.path == "controllers.mpc"
    assert set(OPTION_KEYS) == {f.name for f in dataclasses.fields(MPCSettings)} - {
        "dt", "flap_limit", "flap_rate_limit", "flap_lag", "flap_delay_steps", "realtime", "path"}
    assert undocumented_fields(MPCSettings) == []
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.horizon = 2.0  # type: ignore[misc]


def test_settings_built_directly_are_validated_the_same_way():
    with pytest.raises(ConfigError, match=r"^controllers\.mpc\.horizon: 4\.1 s is not a whole number of node_spacing"):
        MPCSettings(horizon=4.1, path="controllers.mpc")
    with pytest.raises(ConfigError, match=r"^volterra_mpc\.order: must be <= 3"):
        MPCSettings(order=4)
    s = MPCSettings(horizon=2, w_pitch=50)
    assert isinstance(s.horizon, float) and isinstance(s.w_pitch, float)


def test_solver_settings_follow_the_time_limit_and_the_control_horizon():
    # Realtime: a wall-time budget; otherwise none (the iteration caps bound a solve).
    assert MPCSettings(realtime=True).solver_settings().time_limit == pytest.approx(0.008)
    assert MPCSettings(dt=0.005, realtime=True).solver_settings().time_limit == pytest.approx(0.004)  # 0.8 dt
    assert MPCSettings(dt=0.02, node_spacing=0.2, realtime=True).solver_settings().time_limit == pytest.approx(0.008)
    assert MPCSettings(time_limit=0.5, realtime=True).solver_settings().time_limit == 0.5
    assert MPCSettings().solver_settings().time_limit is None and MPCSettings(time_limit=0.5).solver_settings() == \
        MPCSettings(realtime=True).solver_settings().__class__(time_limit=None)
    rti = MPCSettings(control_horizon=0.01, first_node="free").solver_settings()
    assert rti.gn_max_iter == 1 and not rti.line_search


def test_the_scenario_check_validates_without_building_the_controller(built_instances):
    built = built_instances(VolterraMPC)
    doc = {"plant": {"airspeed": 6.0}, "active": "mpc",
           "controllers": {"mpc": {"type": "volterra_mpc", **BASE, "kernels": "config/kernels/u6_order1.npz"}}}
    sc = Scenario.from_dict(doc, base_dir=ROOT)
    assert built == []
    settings = sc.controller_settings["mpc"]
    assert isinstance(settings, MPCSettings) and settings.kernels == os.path.join(KERNELS, "u6_order1.npz")
    c = sc.build_controller("mpc")
    assert built == [c] and c.settings is settings


def test_validate_checks_the_kernel_file_against_the_settings():
    with pytest.raises(ConfigError, match=r"^controllers\.mpc\.horizon: .*pad"):
        validate({**BASE, "kernels": "config/kernels/u6_order3.npz", "order": 3}, context(6.0))
    # Kernels of another airspeed are a model mismatch, warned about (test_schedule.py), not refused.
    assert validate({**BASE, "kernels": "config/kernels/u6_order1.npz"}, context(12.5)).order == 1
    with pytest.raises(ConfigError, match=r"^controllers\.mpc\.order: 3 needs kernels up to order 3"):
        validate({**BASE, "kernels": "config/kernels/u6_order1.npz", "order": 3}, context(6.0))
    s = validate({**BASE, "kernels": "config/kernels/u6_order3.npz", "order": 3, "pad_to": 4.0}, context(6.0))
    assert s.order == 3 and s.pad_to == 4.0


@pytest.mark.parametrize("kernels, order", [("exact", 3), ("config/kernels/u6_order3.npz", 3),
                                            ("config/kernels/u6_order2.npz", 2)])
def test_config_warnings_judge_the_built_controllers_sensitivity(kernels, order):
    """The check builds only the order-1 model: at rest the higher orders add nothing to the Jacobian."""
    ctx = context(6.0)
    s = validate({**BASE, "kernels": kernels, "order": order, "pad_to": None if kernels == "exact" else 4.0}, ctx)
    full = build(s, ctx).model.prepare(np.zeros(4)).evaluate(np.zeros(s.n_nodes)).d_pitch
    order1 = prediction_model(dataclasses.replace(s, order=1), ctx.plant)
    np.testing.assert_array_equal(full, order1.prepare(np.zeros(4)).evaluate(np.zeros(s.n_nodes)).d_pitch)
    assert config_warnings(s, ctx) == []
    at30 = context(30.0)
    assert config_warnings(validate({**BASE}, at30), at30)[0].startswith("the prediction over the 4 s horizon is "
                                                                        "ill-conditioned")


def test_interpolation_with_and_without_its_end_row_is_one_matrix():
    with_end = nodal_interpolation(400, 25, with_end=True)
    assert with_end.shape == (401, 17)
    np.testing.assert_array_equal(with_end[:400], nodal_interpolation(400, 25))
    np.testing.assert_array_equal(with_end[400], np.eye(17)[16])  # the last sample is the last node


@pytest.mark.parametrize("first_node, control_horizon", [("free", 0.01), ("hold", 0.5)])
def test_the_plant_applies_exactly_what_the_mpc_commands(first_node, control_horizon):
    """The MPC limits its command with the actuator's own rule: the simulator never clips it further."""
    ctx = context(12.5, flap_limit_deg=3.0, rate_deg_s=40.0)
    c = from_options({**BASE, "first_node": first_node, "control_horizon": control_horizon, "node_spacing": 0.1,
                      "time_limit": 1.0}, ctx)
    sim = Simulator(ctx.plant, dt=0.01, limits=ActuatorLimits(ctx.flap_limit, ctx.flap_rate_limit),
                    initial_state=(0, math.radians(5), 0, 0))
    c.reset(sim.state)
    commands = []
    for k in range(150):
        u = c.update(k * 0.01, sim.state, 0.0)
        applied = sim.step(u)
        assert applied == u, k
        commands.append(u)
        c.observe_applied(applied)
    assert max(abs(u) for u in commands) == pytest.approx(math.radians(3.0))  # it did saturate
    assert max(abs(b - a) for a, b in zip(commands, commands[1:])) == pytest.approx(math.radians(40.0) * 0.01)
