"""Kernel schedules (volterra_mpc.schedule) and the MPC following the airspeed (VolterraMPC.set_airspeed).

The kernel sets here are the exact linearisation's (volterra_mpc.models.linearised_kernel_set, equal to the
exact order-1 expansion to round-off, checked below), so that which set is in force can be told from the
predictions themselves, independently of the controller's bookkeeping.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
import yaml

from aeroelastic_control.core.controller import ControllerContext
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.scenario import load_scenario
from aeroelastic_sim.model import AeroelasticPlant
from volterra_mpc.controller import build, config_warnings, validate
from volterra_mpc.models import ExactVolterraModel, KernelVolterraModel, linearised_kernel_set, plan_interpolation
from volterra_mpc.schedule import FORMAT_NAME, KernelSchedule, ScheduleEntry

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BEST = os.path.join(ROOT, "config", "scenarios", "u12p5_regulator_best.yaml")
DT = 0.01
OPTS = {"order": 1, "horizon": 0.5, "control_horizon": 0.01, "node_spacing": 0.05, "first_node": "free",
        "w_pitch": 100, "w_flap": 0, "time_limit": 1.0}  # an offline solve budget: a loaded machine changes nothing


def write_schedule(directory, entries, *, memory_steps=100, **doc_overrides):
    """A schedule directory with linearised kernel sets at the entries' airspeeds; returns its path."""
    os.makedirs(directory, exist_ok=True)
    rows = []
    for e in entries:
        e = dict(e)
        name = e.setdefault("file", f"u{e['airspeed']:g}.npz")
        if not os.path.exists(os.path.join(directory, name)):
            kernel_u = e.pop("kernel_airspeed", e["airspeed"])
            linearised_kernel_set(AeroelasticPlant(kernel_u), DT, memory_steps).save(os.path.join(directory, name))
        e.pop("kernel_airspeed", None)
        rows.append(e)
    doc = {"format": FORMAT_NAME, "format_version": 1, "entries": rows, **doc_overrides}
    with open(os.path.join(directory, "index.yaml"), "w", encoding="utf-8") as fh:
        yaml.safe_dump(doc, fh)
    return str(directory)


def context(U, path="controllers.mpc"):
    return ControllerContext(plant=AeroelasticPlant(U), dt=DT, flap_limit=np.radians(15.0), flap_rate_limit=None,
                             path=path, base_dir=ROOT)


@pytest.fixture(scope="module")
def schedule_dir(tmp_path_factory):
    return write_schedule(tmp_path_factory.mktemp("schedule"),
                          [{"airspeed": 12.5, "horizon": 1.0, "node_spacing": 0.1}, {"airspeed": 18.0},
                           {"airspeed": 25.0, "horizon": 0.4, "node_spacing": 0.02}])


# --------------------------------------------------------------------------- the index
def test_selection_brackets_and_the_nearest_entry_a_tie_going_to_the_faster(schedule_dir):
    s = KernelSchedule.load(schedule_dir)
    assert s.airspeeds() == (12.5, 18.0, 25.0)
    picks = {u: s.nearest(u).airspeed for u in (1.0, 12.5, 15.0, 15.25, 15.26, 21.4, 21.5, 40.0)}
    # 15.25 is midway between 12.5 and 18: the tie goes to 18; 21.5 midway between 18 and 25.
    assert picks == {1.0: 12.5, 12.5: 12.5, 15.0: 12.5, 15.25: 18.0, 15.26: 18.0, 21.4: 18.0, 21.5: 25.0,
                     40.0: 25.0}
    assert s.nearest(25.0) == ScheduleEntry(25.0, os.path.join(schedule_dir, "u25.npz"), 0.4, 0.02)
    brackets = {u: (sel.lower.airspeed, sel.upper.airspeed, sel.weight, sel.nearest.airspeed)
                for u, sel in ((u, s.select(u)) for u in (1.0, 12.5, 14.0, 18.0, 21.5, 40.0))}
    assert brackets == {1.0: (12.5, 12.5, 0.0, 12.5), 12.5: (12.5, 12.5, 0.0, 12.5), 14.0: (12.5, 18.0, 1.5 / 5.5, 12.5),
                        18.0: (18.0, 18.0, 0.0, 18.0), 21.5: (18.0, 25.0, 0.5, 25.0), 40.0: (25.0, 25.0, 0.0, 25.0)}


@pytest.mark.parametrize("change, message", [
    ({"format": "other"}, r"index\.yaml: format: expected 'aeroelastic_control\.kernel_schedule'"),
    ({"format_version": 2}, r"index\.yaml: format_version: expected 1, got 2"),
    ({"extra": 1}, r"index\.yaml: unknown key\(s\) \['extra'\]"),
    ({"entries": []}, r"index\.yaml: entries: expected a non-empty list"),
    ({"entries": [{"airspeed": 18.0}]}, r"entries\[0\]: missing key 'file'"),
    ({"entries": [{"airspeed": -1, "file": "u18.npz"}]}, r"entries\[0\]\.airspeed: expected a finite number > 0"),
    ({"entries": [{"airspeed": 18.0, "file": "u18.npz", "horizon": "long"}]}, r"entries\[0\]\.horizon"),
    ({"entries": [{"airspeed": 18.0, "file": "u18.npz", "bogus": 1}]}, r"entries\[0\]: unknown key\(s\) \['bogus'\]"),
    ({"entries": [{"airspeed": 18.0, "file": "missing.npz"}]}, r"entries\[0\]\.file: file not found"),
    ({"entries": [{"airspeed": 18.0, "file": "../u18.npz"}]}, r"entries\[0\]\.file: expected a file name inside"),
    ({"entries": [{"airspeed": 18.0, "file": "u18.npz"}, {"airspeed": 18.0, "file": "u18.npz"}]},
     r"entries\[1\]\.airspeed: 18 m/s does not follow 18 m/s"),
])
def test_a_bad_index_is_a_config_error_naming_the_key_and_the_file(tmp_path, change, message):
    d = write_schedule(tmp_path / "s", [{"airspeed": 18.0}])
    with open(os.path.join(d, "index.yaml"), encoding="utf-8") as fh:
        doc = yaml.safe_load(fh)
    doc.update(change)
    with open(os.path.join(d, "index.yaml"), "w", encoding="utf-8") as fh:
        yaml.safe_dump(doc, fh)
    with pytest.raises(ConfigError, match=r"^controllers\.mpc\.kernels: .*" + message):
        validate({**OPTS, "kernels": d}, context(18.0))


def test_settings_check_every_entry_and_every_file(tmp_path):
    # An entry's horizon that does not fit the other settings names the entry.
    d = write_schedule(tmp_path / "a", [{"airspeed": 18.0, "horizon": 0.45, "node_spacing": 0.1}])
    with pytest.raises(ConfigError, match=r"^controllers\.mpc\.kernels: the schedule entry at 18 m/s \(horizon "
                                          r"0\.45 s, node_spacing 0\.1 s\): controllers\.mpc\.horizon: 0\.45 s is not"):
        validate({**OPTS, "kernels": d}, context(18.0))
    # A file whose own airspeed is not the entry's is refused: the index would lie about it.
    d = write_schedule(tmp_path / "b", [{"airspeed": 18.0, "kernel_airspeed": 20.0}])
    with pytest.raises(ConfigError, match=r"^controllers\.mpc\.kernels: .*the entry at 18 m/s names .*u18\.npz, "
                                          r"identified at 20 m/s"):
        validate({**OPTS, "kernels": d}, context(18.0))
    # A horizon beyond an entry's kernel memory (0.5 s here) is the thesis's rule, entry by entry.
    d = write_schedule(tmp_path / "c", [{"airspeed": 18.0}, {"airspeed": 25.0, "horizon": 1.0}],
                       memory_steps=50)
    with pytest.raises(ConfigError, match=r"^controllers\.mpc\.horizon: 1\.0 s exceeds the shortest kernel memory"):
        validate({**OPTS, "kernels": d}, context(18.0))
    with pytest.raises(ConfigError, match=r"^controllers\.mpc\.kernels: .* is a directory without index\.yaml"):
        validate({**OPTS, "kernels": str(tmp_path)}, context(18.0))


# --------------------------------------------------------------------------- the controller follows the airspeed
def test_the_linearised_kernels_predict_as_the_exact_expansion():
    """The premise of the tests below: which set is in force shows in the prediction (to round-off)."""
    plant = AeroelasticPlant(25.0)
    P = plan_interpolation(validate({**OPTS, "kernels": "exact"}, context(25.0)))
    exact = ExactVolterraModel(plant, DT, P, 1)
    kernel = KernelVolterraModel(linearised_kernel_set(plant, DT, 100), P, 1)
    x0, z = np.array([1e-3, 0.05, 0.0, 0.1]), np.linspace(-0.1, 0.1, P.shape[1])
    a, b = exact.prepare(x0).evaluate(z), kernel.prepare(x0).evaluate(z)
    np.testing.assert_allclose(b.pitch, a.pitch, rtol=0, atol=1e-12 * np.max(np.abs(a.pitch)))


def free_pitch(controller):
    """The in-force model's pitch response to a unit initial pitch with zero flap (rad)."""
    n = controller.settings.n_nodes
    return controller.model.prepare(np.array([0.0, 1.0, 0.0, 0.0])).evaluate(np.zeros(n)).pitch


def exact_free_pitch(U, settings):
    model = ExactVolterraModel(AeroelasticPlant(U), DT, plan_interpolation(settings), 1)
    return model.prepare(np.array([0.0, 1.0, 0.0, 0.0])).evaluate(np.zeros(settings.n_nodes)).pitch


def test_set_airspeed_interpolates_and_takes_the_nearest_entrys_horizon_and_nodes(schedule_dir):
    c = build(validate({**OPTS, "kernels": schedule_dir}, context(13.0)), context(13.0))
    assert (c.entry.airspeed, c.settings.horizon, c.settings.node_spacing) == (12.5, 1.0, 0.1)
    x = np.array([0.0, np.radians(5.0), 0.0, 0.0])
    c.reset(x)
    c.update(0.0, x, 0.0)
    assert c.last_solve.detail["kernel_airspeed_m_s"] == pytest.approx(13.0, abs=1e-12)
    assert c.last_solve.detail["airspeed_m_s"] == 13.0
    model, problem = c.model, c.problem
    c.set_airspeed(13.04)  # within REBUILD_AIRSPEED_M_S of the model: nothing rebuilt
    assert c.model is model and c.problem is problem and c.airspeed == 13.04
    c.set_airspeed(13.5)  # same entries, same nodes: a new model, the same OSQP workspace
    assert c.model is not model and c.problem is problem and c.kernel_airspeed == pytest.approx(13.5, abs=1e-12)
    c.set_airspeed(19.0)  # between 18 and 25, nearest 18: the controller's own horizon and nodes
    assert (c.entry.airspeed, c.settings.horizon, c.settings.node_spacing) == (18.0, 0.5, 0.05)
    assert c.problem is not problem  # 11 nodes instead of 11 at another spacing: rebuilt
    # The prediction is linear in the kernels: the interpolated set predicts the same interpolation of the two
    # exact expansions (round-off of the B-spline projection, see above).
    want = (6.0 * exact_free_pitch(18.0, c.settings) + exact_free_pitch(25.0, c.settings)) / 7.0
    np.testing.assert_allclose(free_pitch(c), want, rtol=0, atol=1e-12 * np.max(np.abs(want)))
    # ... which is not the exact expansion at 19 m/s (the interpolation is an approximation).
    assert np.max(np.abs(free_pitch(c) - exact_free_pitch(19.0, c.settings))) > 1e-3 * np.max(np.abs(want))
    c.update(0.01, x, 0.0)
    assert c.last_solve.status == "ok" and c.last_solve.detail["kernel_airspeed_m_s"] == pytest.approx(19.0)
    c.set_airspeed(30.0)  # beyond the grid: the last entry, its horizon and nodes, no extrapolation
    assert (c.entry.airspeed, c.settings.horizon, c.settings.node_spacing, c.settings.n_nodes) == (25.0, 0.4, 0.02, 21)
    np.testing.assert_allclose(free_pitch(c), exact_free_pitch(25.0, c.settings), rtol=0,
                               atol=1e-12 * np.max(np.abs(free_pitch(c))))
    model = c.model
    c.set_airspeed(35.0)
    assert c.model is model
    c.update(0.02, x, 0.0)
    assert c.last_solve.status == "ok" and c.last_solve.detail["kernel_airspeed_m_s"] == 25.0
    assert c.last_solve.detail["airspeed_m_s"] == 35.0


def test_entries_with_different_bases_are_not_interpolated(tmp_path):
    d = tmp_path / "s"
    os.makedirs(d)
    linearised_kernel_set(AeroelasticPlant(18.0), DT, 100).save(str(d / "u18.npz"))
    linearised_kernel_set(AeroelasticPlant(25.0), DT, 100, basis_size=60).save(str(d / "u25.npz"))
    write_schedule(d, [{"airspeed": 18.0}, {"airspeed": 25.0}])
    c = build(validate({**OPTS, "kernels": str(d)}, context(20.0)), context(20.0))
    assert c.kernel_airspeed == 18.0 and c.selection.weight == 0.0
    np.testing.assert_allclose(free_pitch(c), exact_free_pitch(18.0, c.settings), rtol=0,
                               atol=1e-9 * np.max(np.abs(free_pitch(c))))
    model = c.model
    c.set_airspeed(20.5)  # still nearest to 18, nothing to interpolate: nothing rebuilt
    assert c.model is model


def test_set_airspeed_with_exact_kernels_rebuilds_the_expansion():
    c = build(validate({**OPTS, "kernels": "exact"}, context(18.0)), context(18.0))
    c.set_airspeed(30.0)
    want = ExactVolterraModel(AeroelasticPlant(30.0), DT, plan_interpolation(c.settings), 1)
    np.testing.assert_array_equal(free_pitch(c), want.prepare(np.array([0.0, 1.0, 0.0, 0.0])).evaluate(
        np.zeros(c.settings.n_nodes)).pitch)
    c.reset(np.zeros(4))
    c.update(0.0, np.zeros(4), 0.0)
    assert c.last_solve.detail["kernel_airspeed_m_s"] == 30.0 == c.last_solve.detail["airspeed_m_s"]


def test_one_kernel_file_at_another_airspeed_is_a_warning_and_a_status_detail(tmp_path):
    path = str(tmp_path / "u18.npz")
    linearised_kernel_set(AeroelasticPlant(18.0), DT, 100).save(path)
    ctx = context(20.0)
    settings = validate({**OPTS, "kernels": path}, ctx)  # not refused
    warnings = config_warnings(settings, ctx)
    assert warnings == ["kernels identified at 18 m/s are used at 20 m/s (model mismatch: the prediction is that "
                        "of another flight condition; status detail kernel_airspeed_m_s)"]
    assert config_warnings(settings, context(18.0)) == []
    c = build(settings, ctx)
    c.reset(np.zeros(4))
    c.set_airspeed(22.0)  # one file: kept
    c.update(0.0, np.array([0.0, 0.01, 0.0, 0.0]), 0.0)
    assert c.last_solve.status == "ok"
    assert (c.last_solve.detail["kernel_airspeed_m_s"], c.last_solve.detail["airspeed_m_s"]) == (18.0, 22.0)


def test_a_scenario_runs_on_a_schedule_at_an_airspeed_between_its_entries(schedule_dir):
    sc = load_scenario(BEST, [f"controllers.mpc.kernels={schedule_dir}", "plant.airspeed=17", "duration=2.0",
                              "controllers.mpc.horizon=0.5", "controllers.mpc.time_limit=1.0"])
    assert sc.warnings == ()  # interpolated to 17 m/s: no mismatch
    beyond = load_scenario(BEST, [f"controllers.mpc.kernels={schedule_dir}", "plant.airspeed=27", "duration=0.1",
                                  "controllers.mpc.horizon=0.5", "controllers.mpc.time_limit=1.0"])
    assert beyond.warnings == ("controllers.mpc: kernels identified at 25 m/s are used at 27 m/s (model mismatch: "
                               "the prediction is that of another flight condition; status detail "
                               "kernel_airspeed_m_s)",)
    res = run_in_process(sc)
    assert res.status == "completed" and res.not_ok_steps() == {"mpc": 0}
    # Suppressed: from 5 deg, the last 0.5 s within 0.05 deg (the envelope's criterion).
    assert np.max(np.abs(np.degrees(res.states[-50:, 1]))) < 0.05


# --------------------------------------------------------------------------- honest failure, terminal cost
def test_a_controller_that_cannot_solve_says_so_at_every_step_after_a_change_of_airspeed():
    """30 m/s with a 4 s horizon: the linearised plant grows by 2e15 over the horizon, the Hessian 2 R'R spans
    ~30 orders of magnitude and round-off makes it indefinite, so OSQP answers 'non convex' on every solve.
    The controller then holds the flap (0 here), and its status says so at every step: never a silent 0."""
    c = build(validate({**OPTS, "kernels": "exact", "horizon": 4.0, "node_spacing": 0.1}, context(12.5)),
              context(12.5))
    x = np.array([0.0, np.radians(5.0), 0.0, 0.0])
    c.reset(x)
    assert c.update(0.0, x, 0.0) != 0.0 and c.last_solve.status == "ok"  # solvable at 12.5 m/s
    c.reset(x)
    c.set_airspeed(30.0)
    for k in range(5):
        assert c.update(k * DT, x, 0.0) == 0.0
        info = c.last_solve
        assert info.status == "fallback_hold" and not info.ok
        assert info.detail["failed"] == "non_convex" and info.detail["kernel_airspeed_m_s"] == 30.0
    assert config_warnings(c.settings, context(30.0))[0].startswith("the prediction over the 4 s horizon is "
                                                                    "ill-conditioned")


def closed_loop(U, terminal_cost):
    """The 12.5 m/s best regulator case at ``U`` (exact kernels, H 0.4 s, nodes 0.02 s, offline solve budget):
    (pitch RMSE deg, OSQP iterations summed over the run, not-ok steps)."""
    from aeroelastic_sim.simulator import Simulator

    over = [f"plant.airspeed={U}", "controllers.mpc.kernels=exact", "controllers.mpc.horizon=0.4",
            "controllers.mpc.node_spacing=0.02", "controllers.mpc.time_limit=1.0",
            f"controllers.mpc.terminal_cost={'null' if terminal_cost is None else terminal_cost}"]
    sc = load_scenario(BEST, over)
    p = sc.plant
    sim = Simulator(p.plant, dt=p.dt, limits=p.limits, initial_state=sc.initial_state,
                    pitch_stop_deg=p.pitch_stop_deg)
    c = sc.build_controller("mpc")
    c.reset(np.array(sc.initial_state))
    pitch, iterations, not_ok = [sim.state[1]], 0, 0
    for k in range(sc.steps):
        beta = c.update(k * p.dt, sim.state, 0.0)
        iterations += c.last_solve.iterations
        not_ok += not c.last_solve.ok
        c.observe_applied(sim.step(beta))
        pitch.append(sim.state[1])
    return float(np.degrees(np.sqrt(np.mean(np.square(pitch))))), iterations, not_ok


def test_the_riccati_terminal_cost_keeps_30_m_s_within_5_percent_of_the_physical_limit_in_fewer_iterations():
    from aeroelastic_control.report.conventions import ENVELOPE_PHYSICAL_LIMIT_DEG

    limit = ENVELOPE_PHYSICAL_LIMIT_DEG[None][30.0]  # whole-run optimum on the nonlinear plant: nothing does better
    with_terminal = closed_loop(30.0, 1.0)
    without = closed_loop(30.0, None)
    # The envelope study's tolerance (1.05 x the limit, docs/envelope.md); the limit itself bounds it from below (it is
    # computed to 3 digits, hence the 0.5e-3 below it).
    assert limit - 0.5e-3 <= with_terminal[0] <= 1.05 * limit and with_terminal[2] == 0
    # The terminal cost gives the last nodes the curvature the pitch cost alone leaves them (w_flap = 0): OSQP
    # converges in far fewer iterations (measured: 12670 against 899260 over the run; it is what keeps the
    # real-time solve within its budget), at the same RMSE to 0.2 % (measured: 0.6817 against 0.6821 deg).
    assert with_terminal[1] < 0.5 * without[1]
    assert abs(with_terminal[0] - without[0]) < 2e-3 * limit


def test_40_m_s_on_a_schedule_is_within_25_percent_of_the_physical_limit(tmp_path):
    from aeroelastic_control.report.conventions import ENVELOPE_PHYSICAL_LIMIT_DEG

    d = write_schedule(tmp_path / "s", [{"airspeed": 30.0, "horizon": 0.4, "node_spacing": 0.02},
                                        {"airspeed": 40.0, "horizon": 0.3, "node_spacing": 0.03}], memory_steps=50)
    sc = load_scenario(BEST, ["plant.airspeed=40", f"controllers.mpc.kernels={d}", "controllers.mpc.horizon=0.4",
                              "controllers.mpc.node_spacing=0.02", "controllers.mpc.terminal_cost=1",
                              "controllers.mpc.time_limit=1.0"])
    res = run_in_process(sc)
    limit = ENVELOPE_PHYSICAL_LIMIT_DEG[None][40.0]
    # The envelope study's target at 40 m/s: <= 1.25 x the limit (measured 1.137; exact QP solves of the same
    # formulation give 1.133-1.137 at any horizon 0.3-0.8 s, the rest is the order-1 model's mismatch).
    assert res.status == "completed" and res.not_ok_steps() == {"mpc": 0}
    assert limit - 0.5e-3 <= res.pitch_rmse_deg <= 1.25 * limit
    assert np.max(np.abs(np.degrees(res.states[-200:, 1]))) < 0.05  # suppressed over the last 2 s


def test_exact_kernels_are_rebuilt_only_past_the_rebuild_step():
    c = build(validate({**OPTS, "kernels": "exact"}, context(18.0)), context(18.0))
    model = c.model
    c.set_airspeed(18.04)
    assert c.model is model and c.kernel_airspeed == 18.0 and c.airspeed == 18.04
    c.set_airspeed(18.06)
    assert c.model is not model and c.kernel_airspeed == 18.06


def test_every_committed_index_is_what_its_row_of_the_schedule_script_writes(tmp_path):
    """``config/kernels/schedule*/index.yaml`` byte for byte as ``scripts/make_kernel_schedule.py`` writes it from
    its :data:`SCHEDULES` row over the same files: a row or an index edited alone fails here."""
    import sys

    blas = os.environ.get("OPENBLAS_NUM_THREADS")
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    try:
        import make_kernel_schedule as script  # scripts/ is not a package
    finally:
        sys.path.remove(os.path.join(ROOT, "scripts"))
        if blas is None:  # the script sets it for its own processes; not for this session's children
            os.environ.pop("OPENBLAS_NUM_THREADS", None)
    checked = []
    for name, schedule in script.SCHEDULES.items():
        for aerodynamics in ("quasi_steady", "wagner"):
            committed = os.path.join(schedule.out_dir(aerodynamics), "index.yaml")
            if not os.path.isfile(committed):
                continue
            out = tmp_path / f"{name}_{aerodynamics}"
            out.mkdir()
            for f in os.listdir(os.path.dirname(committed)):
                if f.endswith(".npz"):
                    (out / f).touch()
            with open(script.write_index(schedule, str(out), aerodynamics), "rb") as fh, open(committed, "rb") as ref:
                assert fh.read() == ref.read(), committed
            checked.append(committed)
    assert len(checked) == 4  # schedule, schedule_wagner, schedule_edge, schedule_rate
