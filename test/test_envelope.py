"""The flight envelope (``aeroelastic envelope``, :mod:`aeroelastic_control.studies.envelope`), its shipped kernel
schedule and its scenarios.

The envelope study's targets (docs/envelope.md) are checked against the physical limit, not against pinned results: the
Volterra MPC on the shipped schedule (not ``exact``) must suppress flutter at every integer airspeed
6-40 m/s and stay within 1.05 x the physical limit at 18, 25 and 30 m/s and within 1.25 x at 40 m/s (the
limit: whole-run optimal control on the exact nonlinear plant, the RMSE itself as the cost, so that
nothing can go below it); with a 100 deg/s flap-rate limit within 1.10 x at 12.5, 18 and 25 m/s. The pieces
(airspeed parsing, settings, suppression, the schedule's designs, the command line) are checked on their
own, fast (the engine's Ctrl-C: test/test_campaign.py).
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from aeroelastic_control.cli.main import main
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.paths import package_root
from aeroelastic_control.studies.envelope import (SHIPPED_SCHEDULE, SUPPRESSED_PITCH_DEG, SUPPRESSED_WINDOW_S,
                                          EnvelopeSettings, envelope_points, envelope_table, parse_airspeeds,
                                          point_document, reference_limits, run_envelope, run_point,
                                          scheduled_design)
from aeroelastic_control.report.conventions import ENVELOPE_PHYSICAL_LIMIT_DEG
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.result import OPEN_LOOP
from aeroelastic_control.simulation.scenario import Scenario, load_scenario
from aeroelastic_sim.simulator import Simulator
from aeroelastic_sim.model import AeroelasticPlant, flutter_speed
from volterra_mpc.kernels import KernelSet
from volterra_mpc.schedule import KernelSchedule

ROOT = package_root()
LIMITS = ENVELOPE_PHYSICAL_LIMIT_DEG[None]
RATE_LIMITS = ENVELOPE_PHYSICAL_LIMIT_DEG[100.0]


# --------------------------------------------------------------------------- the pieces
def test_airspeeds_parse_ranges_and_lists() -> None:
    assert parse_airspeeds("6:1:40") == tuple(float(u) for u in range(6, 41))  # the stop is included
    assert parse_airspeeds("6:2:11") == (6.0, 8.0, 10.0)
    assert parse_airspeeds("25,12.5,18,18") == (12.5, 18.0, 25.0)  # sorted, once each
    assert parse_airspeeds("0.1:0.1:0.3") == (0.1, 0.2, 0.3)  # no float drift drops the last one


@pytest.mark.parametrize("text", ["6:x:9", "6:-1:9", "6:0:9", "", "a,b", "0,5", "-3", "6:1", "nan"])
def test_bad_airspeeds_name_the_flag(text: str) -> None:
    with pytest.raises(ConfigError, match=r"^--airspeeds: "):
        parse_airspeeds(text)


@pytest.mark.parametrize("kwargs, flag", [({"controllers": ("pid",)}, "--controllers"),
                                          ({"controllers": ()}, "--controllers"),
                                          ({"pitch0_deg": 60.0}, "--pitch0-deg"),
                                          ({"flap_limit_deg": 0.0}, "--flap-limit-deg"),
                                          ({"flap_rate_limit_deg_s": -1.0}, "--flap-rate-limit-deg-s"),
                                          ({"kernels": "config/kernels/nowhere"}, "--kernels"),
                                          ({"kernels": "config/kernels"}, "--kernels")])  # a directory, no index
def test_bad_settings_name_the_flag(kwargs, flag) -> None:
    with pytest.raises(ConfigError, match=rf"^{flag}: "):
        EnvelopeSettings(**kwargs)


def test_points_are_the_regulator_case_with_each_controller() -> None:
    settings = EnvelopeSettings(airspeeds=(18.0, 30.0), kernels="exact", flap_rate_limit_deg_s=100.0)
    points = envelope_points(settings)
    assert [(p.controller, p.airspeed) for p in points] == [
        (OPEN_LOOP, 18.0), (OPEN_LOOP, 30.0), ("volterra_mpc", 18.0), ("volterra_mpc", 30.0), ("lqr", 18.0),
        ("lqr", 30.0)]
    scenario = Scenario.from_dict(points[3].doc, base_dir=ROOT)
    assert scenario.plant.airspeed == 30.0 and scenario.plant.nonlinear
    assert math.degrees(scenario.initial_state[1]) == pytest.approx(5.0)
    assert scenario.plant.flap_rate_limit_deg_s == 100.0 and scenario.plant.flap_limit_deg == 15.0
    assert scenario.duration == 10.0 and scenario.reference_at(5.0) == 0.0
    # The LQR is the demo's, read from its scenario (one place for its options).
    demo = load_scenario(os.path.join(ROOT, "config", "scenarios", "demo_switch.yaml"))
    assert dict(Scenario.from_dict(points[4].doc).controllers["lqr"]) == dict(demo.controllers["lqr"])
    assert points[0].doc["controllers"] == {} and points[0].doc["active"] is None


def test_scheduled_design_is_the_selected_entrys(tmp_path) -> None:
    """Horizon and node spacing follow the entry the MPC's own schedule selects (nearest airspeed)."""
    kernels = os.path.join(ROOT, "config", "kernels")
    for name in ("u6_order1.npz", "u12p5_order1.npz"):
        os.symlink(os.path.join(kernels, name), tmp_path / name)
    (tmp_path / "index.yaml").write_text(
        "format: aeroelastic_control.kernel_schedule\nformat_version: 1\nentries:\n"
        "  - {airspeed: 6.0, file: u6_order1.npz, horizon: 2.0, node_spacing: 0.1}\n"
        "  - {airspeed: 12.5, file: u12p5_order1.npz}\n", encoding="utf-8")
    assert scheduled_design(str(tmp_path), 8.0) == {"horizon": 2.0, "node_spacing": 0.1}
    assert scheduled_design(str(tmp_path), 10.0) == {"horizon": 0.48, "node_spacing": 0.03}  # entry gives none
    doc = point_document(EnvelopeSettings(kernels=str(tmp_path), airspeeds=(7.0,)), "volterra_mpc", 7.0)
    assert doc["controllers"]["volterra_mpc"]["kernels"] == str(tmp_path)
    assert doc["controllers"]["volterra_mpc"]["horizon"] == 2.0


def _open_loop_tail_max_deg(airspeed: float, steps: int = 1000) -> float:
    """|pitch| over the last 2 s of the open loop, stepped on the simulator directly (not through the runner)."""
    sim = Simulator(AeroelasticPlant(airspeed), dt=0.01, initial_state=(0.0, math.radians(5.0), 0.0, 0.0))
    pitch = [sim.state[1]]
    for _ in range(steps):
        sim.step(0.0)
        pitch.append(sim.state[1])
        if sim.diverged:
            return math.inf
    return float(np.degrees(np.max(np.abs(pitch[-int(SUPPRESSED_WINDOW_S / 0.01) - 1:]))))


@pytest.mark.parametrize("airspeed", [6.0, 11.0, 12.0, 14.0])
def test_suppressed_is_the_tail_criterion(airspeed: float) -> None:
    """The open loop counts as suppressed exactly when its own |pitch| stays below 0.05 deg over the last 2 s;
    above the flutter speed (12.37 m/s) the equilibrium is unstable and it never is."""
    point = envelope_points(EnvelopeSettings(kernels="exact", airspeeds=(airspeed,)))[0]
    assert point.controller == OPEN_LOOP
    res = run_point(point)
    tail = _open_loop_tail_max_deg(airspeed)
    assert res.suppressed == (tail < SUPPRESSED_PITCH_DEG)
    if math.isfinite(tail):
        assert res.tail_max_pitch_deg == pytest.approx(tail, rel=1e-9)
    if airspeed > flutter_speed():
        assert not res.suppressed


def test_a_diverged_run_is_reported_as_such_never_as_suppressed() -> None:
    """Above the flutter speed the open loop leaves the 45 deg stop: status diverged, its time, no suppression."""
    res = run_point(envelope_points(EnvelopeSettings(kernels="exact", airspeeds=(30.0,)))[0])
    assert res.status == "diverged" and res.diverged and not res.suppressed
    assert 0.0 < res.diverged_at_s < 10.0 and res.median_solve_ms is None


@pytest.mark.parametrize("args, flag", [(["--airspeeds", "6:x:9"], "--airspeeds"),
                                        (["--controllers", "pid"], "--controllers"),
                                        (["--jobs", "0"], "--jobs"), (["--pitch0-deg", "abc"], "--pitch0-deg"),
                                        (["--flap-rate-limit-deg-s", "0"], "--flap-rate-limit-deg-s"),
                                        (["--kernels", "nowhere"], "--kernels"),
                                        (["--airspeeds", "1000000"], "--airspeeds"),
                                        (["--airspeeds", "12.5,200"], "--airspeeds"),
                                        (["--controllers", "lqr", "--airspeeds", "40:10:110"], "--airspeeds")])
def test_cli_bad_input_is_one_line_naming_the_flag(tmp_path, capsys, args, flag) -> None:
    out = tmp_path / "out"
    assert main(["envelope", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"aeroelastic envelope: error: {flag}: ")
    assert not out.exists()  # refused before anything ran


def test_airspeeds_beyond_the_models_validity_are_refused_with_the_reason() -> None:
    """1e6 m/s used to reach the run's name check ('u1e+06' is no bag-directory name); 100 m/s (about Mach 0.3,
    the edge of the incompressible quasi-steady model) is the last one taken."""
    assert parse_airspeeds("90:10:100") == (90.0, 100.0)
    with pytest.raises(ConfigError, match=r"^--airspeeds: airspeed must be within 0\.1\.\.100 m/s \(.*about Mach 0\.3\), got 1(000000|e\+06)"):
        parse_airspeeds("1000000")
    with pytest.raises(ConfigError, match=r"^--airspeeds: airspeed must be within 0\.1\.\.100 m/s .*got 100\.5"):
        EnvelopeSettings(airspeeds=(12.5, 100.5), kernels="exact")


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="needs /dev/zero")
def test_an_index_that_is_no_regular_file_is_named_as_such(tmp_path, capsys) -> None:
    """index.yaml linked to /dev/zero (endless) is not 'a directory without index.yaml': the index itself is
    named, as not a regular file; nothing is read from it."""
    schedule = tmp_path / "schedule"
    schedule.mkdir()
    (schedule / "index.yaml").symlink_to("/dev/zero")
    out = tmp_path / "out"
    assert main(["envelope", "--kernels", str(schedule), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"aeroelastic envelope: error: --kernels: {schedule / 'index.yaml'}: not a regular file (not "
                   "readable as the schedule's YAML index)"]
    assert not out.exists()


def test_cli_writes_table_json_and_figure(tmp_path, capsys) -> None:
    out = tmp_path / "env"
    code = main(["envelope", "--controllers", "lqr", "--airspeeds", "12.5,30", "--kernels", "exact",
                 "--jobs", "1", "--out", str(out), "--json"])
    captured = capsys.readouterr()
    assert code == 0
    doc = json.loads(captured.out)
    assert doc == json.loads((out / "envelope.json").read_text(encoding="utf-8"))
    points = {(p["controller"], p["airspeed"]): p for p in doc["points"]}
    assert set(points) == {(OPEN_LOOP, 12.5), (OPEN_LOOP, 30.0), ("lqr", 12.5), ("lqr", 30.0)}
    for p in doc["points"]:
        assert p["suppressed"] == (p["status"] == "completed" and p["tail_max_pitch_deg"] < SUPPRESSED_PITCH_DEG)
        assert p["diverged"] == (p["status"] == "diverged")
    # The limit points at the airspeeds run are computed (aeroelastic limit): the quoted values within 0.5 % (their
    # three printed digits and a local optimum a little off); the others stay quoted.
    limits = doc["physical_limit_deg"]
    assert set(limits) == {str(u) for u in LIMITS}
    for u, v in LIMITS.items():
        if u in (12.5, 30.0):
            assert limits[str(u)] != v and abs(limits[str(u)] - v) <= 0.005 * v
        else:
            assert limits[str(u)] == v
    assert (out / "envelope.png").stat().st_size > 10_000
    text = (out / "envelope.md").read_text(encoding="utf-8")
    assert "| 12.5 |" in text and "| 30 |" in text and "![pitch RMSE against airspeed](envelope.png)" in text
    assert "envelope: [  1/4]" in captured.err  # progress on stderr


def test_reference_points_only_under_their_conditions() -> None:
    base = EnvelopeSettings(kernels="exact")
    assert reference_limits(base, ENVELOPE_PHYSICAL_LIMIT_DEG) == LIMITS
    assert reference_limits(EnvelopeSettings(kernels="exact", flap_rate_limit_deg_s=100.0),
                            ENVELOPE_PHYSICAL_LIMIT_DEG) == RATE_LIMITS
    assert reference_limits(EnvelopeSettings(kernels="exact", pitch0_deg=3.0), ENVELOPE_PHYSICAL_LIMIT_DEG) == {}
    assert reference_limits(EnvelopeSettings(kernels="exact", flap_rate_limit_deg_s=50.0),
                            ENVELOPE_PHYSICAL_LIMIT_DEG) == {}


# --------------------------------------------------------------------------- the shipped schedule
def test_shipped_schedule_covers_the_envelope_with_small_closed_loop_sets() -> None:
    schedule = KernelSchedule.load(os.path.join(ROOT, SHIPPED_SCHEDULE))
    speeds = schedule.airspeeds()
    assert speeds[0] <= 6.0 and speeds[-1] >= 40.0 and 12.5 in speeds
    assert max(np.diff(speeds)) <= 2.0 + 1e-9  # no integer airspeed is more than 1 m/s from its entry
    for entry in schedule.entries:
        assert os.path.getsize(entry.file) < 100_000, entry.file  # order 1, memory = the horizon
        kernels = KernelSet.load(entry.file)
        assert kernels.order == 1 and kernels.airspeed == pytest.approx(entry.airspeed)
        assert entry.horizon is not None and min(kernels.memory_s.values()) >= entry.horizon - 1e-9
        assert kernels.validation["closed_loop"] is True
        # Held-out prediction in closed loop (fresh seeds, windows from measured states): pitch NMSE.
        assert max(v["nmse"] for v in kernels.validation["held_out"].values()) < 0.05, entry


# --------------------------------------------------------------------------- acceptance
def _mpc_envelope(airspeeds, rate=None):
    settings = EnvelopeSettings(controllers=("volterra_mpc",), airspeeds=tuple(airspeeds), open_loop=False,
                                flap_rate_limit_deg_s=rate)
    return run_envelope(settings, jobs=2)


def test_mpc_on_the_shipped_schedule_within_the_factor_of_the_physical_limit() -> None:
    """The targets: <= 1.05 x the physical limit at 18, 25, 30 m/s, <= 1.25 x at 40 m/s, flutter suppressed."""
    factors = {18.0: 1.05, 25.0: 1.05, 30.0: 1.05, 40.0: 1.25}
    result = _mpc_envelope(factors)
    for airspeed, factor in factors.items():
        p = result.point("volterra_mpc", airspeed)
        assert p.status == "completed" and p.suppressed and p.not_ok_steps == 0, p
        assert p.pitch_rmse_deg <= factor * LIMITS[airspeed], (airspeed, p.pitch_rmse_deg)
        # Nothing beats whole-run optimal control on the exact plant (with a margin for its solver's tolerance).
        assert p.pitch_rmse_deg >= LIMITS[airspeed] - 0.005


def test_mpc_with_a_rate_limit_within_the_factor_of_the_physical_limit() -> None:
    """The targets with a 100 deg/s flap rate: <= 1.10 x the limit at 12.5, 18, 25 m/s; 30 m/s shown beside 1.422
    (computed by multiple shooting: 1.4215108; quoted 1.421 before, from IPOPT with its bounds relaxed by 1e-8)."""
    result = _mpc_envelope((12.5, 18.0, 25.0, 30.0), rate=100.0)
    for airspeed in (12.5, 18.0, 25.0):
        p = result.point("volterra_mpc", airspeed)
        assert p.status == "completed" and p.suppressed, p
        assert RATE_LIMITS[airspeed] - 0.005 <= p.pitch_rmse_deg <= 1.10 * RATE_LIMITS[airspeed], p
    row = next(line for line in envelope_table(result, RATE_LIMITS) if line.startswith("| 30 |"))
    assert row.rstrip(" |").endswith("1.422") and result.point("volterra_mpc", 30.0) is not None


def test_mpc_suppresses_flutter_between_the_schedule_entries() -> None:
    """The odd airspeeds 7-39 m/s, midway between entries: the MPC predicts with kernels interpolated between two
    sets identified 1 m/s away on either side.

    With the entries (every 2 m/s, tested by the acceptance and scenario tests at 18, 25, 30, 40) this covers
    the envelope's integer airspeeds on a coarse grid; the whole 6-40 m/s sweep runs in the report (its table,
    one row per integer airspeed, is regenerated and compared by test/test_report.py) and in
    bench/bench_envelope.py, so that this file stays within its time budget."""
    result = _mpc_envelope(range(7, 40, 2))
    lost = [(p.airspeed, p.status, p.tail_max_pitch_deg) for p in result.points if not p.suppressed]
    assert not lost and len(result.points) == 17
    assert result.suppressed_through("volterra_mpc") == 39.0


@pytest.mark.parametrize("airspeed", [18, 25, 30])
def test_envelope_scenarios_are_the_envelope_points(airspeed: int) -> None:
    """``config/scenarios/envelope_u<U>_regulator.yaml`` runs the envelope's MPC point at U (same trajectory)."""
    scenario = load_scenario(os.path.join(ROOT, "config", "scenarios", f"envelope_u{airspeed}_regulator.yaml"))
    run = run_in_process(scenario)
    point = run_point(next(p for p in envelope_points(EnvelopeSettings(controllers=("volterra_mpc",),
                                                                       airspeeds=(float(airspeed),),
                                                                       open_loop=False))))
    assert run.status == "completed" and not any(run.not_ok_steps().values())
    # Same plant, controller and kernels: the same numbers to rounding.
    assert run.pitch_rmse_deg == pytest.approx(point.pitch_rmse_deg, abs=1e-9)
    assert run.pitch_rmse_deg <= 1.05 * LIMITS[float(airspeed)]
