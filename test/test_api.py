"""The Python API (``aeroelastic_control.api``, exported from the package): each function on a small case, the
pinned demo numbers, and the same metrics as the command line (which calls the same functions)."""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
import yaml

from aeroelastic_control import (ConfigError, DataError, RunResult, analyze, campaign, flutter_speed, identify,
                                 load_scenario, physical_limit, run)
from aeroelastic_control.analysis.bag_analysis import plot_data
from aeroelastic_control.analysis.png_digest import digest_of, png_digest
from aeroelastic_control.cli.main import main
from aeroelastic_control.core.run_status import dumps
from aeroelastic_control.ros.run_to_bag import write_run_to_bag
from aeroelastic_control.simulation.scenario import load_document
from aeroelastic_control.studies.campaign_engine import read_parquet_rows
from aeroelastic_sim.model import AeroelasticPlant, PlantParameters

ROOT = Path(__file__).resolve().parents[1]
DEMO = "config/scenarios/demo_switch.yaml"
SHORT = {"duration": 1.0, "switches.0.t": 0.5}
"""The demo cut to 1 s, MPC then LQR (a switch inside the run)."""
WALL_CLOCK = ("wall_s", "solve_time_ms", "solve_time_ms_by_controller")
"""Metrics that measure the machine, not the run."""


def _plain(metrics: dict) -> dict:
    """``metrics`` as the command line prints them (JSON), without the wall-clock keys."""
    return {k: v for k, v in json.loads(dumps(metrics)).items() if k not in WALL_CLOCK}


@pytest.fixture(scope="module")
def short() -> RunResult:
    return run(load_scenario(DEMO, set=SHORT))


@pytest.fixture(scope="module")
def demo() -> RunResult:
    return run(load_scenario(DEMO))


def test_the_demo_through_the_api_gives_the_pinned_numbers(demo) -> None:
    """The issue's acceptance line: ``run(load_scenario(demo)).metrics["pitch_rmse_deg"]`` is 0.4445 (make demo)."""
    result = demo
    assert round(result.metrics["pitch_rmse_deg"], 4) == 0.4445
    assert round(result.metrics["control_effort_deg"], 4) == 2.8244
    # The arrays are the run's: the RMSE over every sample recomputed from them (docs/metrics.md).
    n = result.metrics["steps"]
    assert result.t.shape == (n + 1,) and result.states.shape == (n + 1, 4) and result.flap.shape == (n,)
    assert math.sqrt(np.mean((result.pitch_deg - result.reference_deg) ** 2)) == pytest.approx(
        result.metrics["pitch_rmse_deg"], rel=1e-12)
    assert result.active[0] == "volterra_mpc" and result.active[-1] == "lqr" and result.status == "completed"
    assert result.exit_code == 0 and result.source == "in-process"


def test_cli_run_and_api_run_give_identical_metrics_and_trajectory(tmp_path, capsys, short) -> None:
    cli_csv, api_csv = tmp_path / "cli.csv", tmp_path / "api.csv"
    sets = [a for k, v in SHORT.items() for a in ("--set", f"{k}={v}")]
    assert main(["run", DEMO, "--in-process", "--json", "--trajectory", str(cli_csv), *sets]) == 0
    cli = json.loads(capsys.readouterr().out)
    assert {k: v for k, v in cli.items() if k not in WALL_CLOCK} == _plain(short.metrics)
    assert short.to_csv(api_csv) == str(api_csv)
    assert api_csv.read_bytes() == cli_csv.read_bytes()
    with open(api_csv, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(short.t) and float(rows[-1]["pitch_deg"]) == pytest.approx(short.pitch_deg[-1], abs=1e-12)


def test_load_scenario_overrides_documents_and_errors() -> None:
    s = load_scenario(DEMO, set={"plant.airspeed": 11.0}, duration=6.0, **{"controllers.lqr.r_pitch_deg": 2.0})
    assert s.plant.airspeed == 11.0 and s.duration == 6.0 and s.raw["controllers"]["lqr"]["r_pitch_deg"] == 2.0
    doc = load_document(DEMO)
    from_doc = load_scenario(doc, duration=6.0)
    assert from_doc.duration == 6.0 and doc["duration"] == 10.0  # the document given is not changed
    assert load_scenario(doc).raw == load_scenario(DEMO).raw
    with pytest.raises(ConfigError, match=r"^plant\.airspeed"):
        load_scenario(DEMO, set={"plant.airspeed": -1.0})
    with pytest.raises(ConfigError, match="bogus"):
        load_scenario(DEMO, bogus=1)
    with pytest.raises(ConfigError, match="not found"):
        run("config/scenarios/no_such_file.yaml")
    with pytest.raises(ConfigError, match="scenario"):
        load_scenario(42)
    with pytest.raises(ConfigError, match="^set"):
        load_scenario(DEMO, set=[("duration", 1.0)])


def test_the_readmes_picture_is_the_demo_as_it_runs_now(demo) -> None:
    """``docs/demo_switch.png`` carries the digest of the data it draws (written by ``RunResult.plot``, the
    README's caption names the command); stale, the digest of today's demo differs. To refresh it, run the
    command of the README's caption."""
    committed = png_digest(str(ROOT / "docs" / "demo_switch.png"))
    assert committed is not None, "docs/demo_switch.png carries no data digest: redraw it with the README's command"
    assert committed == digest_of(plot_data(demo.raw)), \
        "docs/demo_switch.png was drawn from other data than the demo gives now: redraw it with the README's command"


def test_plot_writes_a_file_or_returns_the_figure(tmp_path, short) -> None:
    path = tmp_path / "run.png"
    assert short.plot(path) == str(path) and path.stat().st_size > 10_000
    # The PNG says what it draws; a moved sample (a thousandth of a degree) gives another digest.
    assert png_digest(str(path)) == digest_of(plot_data(short.raw))
    moved = plot_data(short.raw)
    moved["pitch_deg"] = moved["pitch_deg"] + np.where(np.arange(moved["pitch_deg"].size) == 7, 2e-3, 0.0)
    assert digest_of(moved) != png_digest(str(path))
    fig = short.plot(title="short demo")
    try:
        pitch_ax = fig.axes[0]
        assert len(fig.axes) == 2 and fig._suptitle.get_text() == "short demo"
        assert np.array_equal(pitch_ax.lines[0].get_ydata(), short.pitch_deg)
    finally:
        fig.clf()


def test_analyze_gives_the_run_back_and_the_cli_the_same(tmp_path, capsys, short) -> None:
    bag = write_run_to_bag(short.raw, tmp_path / "bag")
    again = analyze(bag)
    assert isinstance(again, RunResult) and again.source == str(bag) and again.status == "completed"
    assert np.array_equal(again.states, short.states) and np.array_equal(again.flap, short.flap)
    for key in ("pitch_rmse_deg", "control_effort_deg", "steps", "segments", "status"):
        assert again.metrics[key] == short.metrics[key], key
    assert main(["analyze", str(bag), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == json.loads(dumps(again.metrics))
    with pytest.raises((ConfigError, DataError)):
        analyze(tmp_path / "no_bag")


def test_physical_limit_bounds_the_controller_and_equals_the_cli(capsys, short) -> None:
    limit = physical_limit(load_scenario(DEMO, set=SHORT))
    assert limit.converged
    # No controller beats the limit on the same plant and case (the MPC-then-LQR run is one controller).
    assert 0 < limit.pitch_rmse_deg <= short.metrics["pitch_rmse_deg"]
    sets = [a for k, v in SHORT.items() for a in ("--set", f"{k}={v}")]
    assert main(["limit", DEMO, "--json", *sets]) == 0
    assert json.loads(capsys.readouterr().out)["limit_pitch_rmse_deg"] == limit.pitch_rmse_deg


def test_flutter_speed_is_where_the_linear_plant_turns_unstable(capsys) -> None:
    speed = flutter_speed()

    def growth(u: float) -> float:
        return float(np.max(np.linalg.eigvals(AeroelasticPlant(u, PlantParameters()).A).real))

    assert growth(speed - 1e-3) < 0 < growth(speed + 1e-3)  # the bisection's tolerance is 1e-6 m/s
    assert main(["modes", "--airspeed", "10", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["flutter_speed"] == speed
    assert flutter_speed(DEMO) == speed  # the demo's plant is the default plant
    softer = flutter_speed(c_alpha=0.18)
    assert softer == flutter_speed(PlantParameters.from_overrides({"c_alpha": 0.18})) and softer != speed
    with pytest.raises(ConfigError, match="no_such"):
        flutter_speed(no_such=1.0)


def test_identify_a_small_case(tmp_path) -> None:
    out = tmp_path / "k.npz"
    result = identify(6.0, 1, quick=True, out=out)
    # Order 1 at 6 m/s (far below flutter, fading memory): the plant is nearly linear for these inputs.
    assert all(v["nmse"] < 0.05 for v in result.report["held_out"].values())
    assert out.stat().st_size > 0 and result.kernels.order == 1
    with pytest.raises(ConfigError, match="exists"):
        identify(6.0, 1, quick=True, out=out)
    with pytest.raises(ConfigError, match="^order"):
        identify(6.0, 4)
    with pytest.raises(ConfigError, match="^airspeed"):
        identify(flutter_speed() + 1.0, 1, quick=True)


def test_identify_a_peer_is_the_command_to_the_byte(tmp_path, capsys) -> None:
    """The API and ``aeroelastic identify`` run one core: for a subspace model (the cheapest peer) the same
    file, byte for byte, and the same report but for where it was written."""
    api_out, cli_out = tmp_path / "api.npz", tmp_path / "cli.npz"
    outcome = identify(6.0, model="subspace", record_s=4, out=api_out)
    assert main(["identify", "--model", "subspace", "--airspeed", "6", "--record-s", "4", "--out", str(cli_out),
                 "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert api_out.read_bytes() == cli_out.read_bytes()
    assert {**printed, "out": None} == json.loads(dumps({**outcome.report, "out": None}))
    assert outcome.airspeed == 6.0 and max(outcome.report["held_out_nmse"].values()) < 0.05
    with pytest.raises(AttributeError, match="only a volterra"):
        outcome.kernels


def test_identify_names_the_keyword_of_a_bad_option(tmp_path) -> None:
    """Checked before any work, with the command's message, the keyword named as the API spells it."""
    with pytest.raises(ConfigError, match="^memory_s: only with --model volterra"):
        identify(6.0, model="koopman", memory_s=(1.0,))
    with pytest.raises(ConfigError, match="^model nope: unknown model type"):
        identify(6.0, model="nope")
    with pytest.raises(ConfigError, match="^excitation_deg needs --closed-loop"):
        identify(6.0, 1, excitation_deg=2.0)
    with pytest.raises(ConfigError, match="^plant: only for open-loop"):
        identify(6.0, 1, closed_loop=True, plant=PlantParameters())
    with pytest.raises(ConfigError, match="bag not found"):
        identify(order=1, from_bag=tmp_path / "nothing")


def test_campaign_rows_are_the_runs(tmp_path) -> None:
    spec = {"scenario": DEMO, "set": {"duration": 0.5, "switches.0.t": 0.2},
            "axes": {"plant.airspeed": [10.0, 12.5]}, "metrics": ["pitch_rmse_deg"]}
    outcome = campaign(spec, tmp_path / "c")
    assert outcome.complete and (tmp_path / "c" / "results.parquet").is_file()
    for row in outcome.rows:
        alone = run(load_scenario(DEMO, set={**spec["set"], "plant.airspeed": row["plant.airspeed"]}))
        assert row["pitch_rmse_deg"] == alone.metrics["pitch_rmse_deg"]
    with pytest.raises(ConfigError, match="^jobs"):
        campaign(spec, tmp_path / "d", jobs=0)
    # `aeroelastic campaign` calls the same function: the same rows.
    spec_file = tmp_path / "spec.yaml"
    spec_file.write_text(yaml.safe_dump({**spec, "scenario": os.path.abspath(DEMO)}), encoding="utf-8")
    assert main(["campaign", str(spec_file), "--out", str(tmp_path / "cli")]) == 0
    cli_rows = read_parquet_rows(str(tmp_path / "cli" / "results.parquet"))
    assert [r["pitch_rmse_deg"] for r in cli_rows] == [r["pitch_rmse_deg"] for r in outcome.rows]
