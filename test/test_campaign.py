"""Campaigns (``aeroelastic campaign``, docs/campaigns.md): the file, the axes, the engine on one worker or many, Dask.

Rows are checked against independent runs of the same scenario with the same keys set by ``--set``
(:func:`aeroelastic_control.simulation.scenario.load_scenario`), and against each other to the bit: a run is a pure
function of its scenario document, so the worker count, an interruption and a worker killed mid-campaign
must not change a single deterministic value (the wall-clock columns, ``wall_s`` and ``solve_time_ms.*``,
are measured and skipped). Runs are 1-2 s of simulated time to keep each test short.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from typing import Iterator

import numpy as np
import pytest

from aeroelastic_control.studies.campaign_spec import campaign_from_dict, expand_axis, is_wall_clock, load_campaign
from aeroelastic_control.studies.campaign_engine import (JOURNAL, MAX_BATCH, RESULTS, batch_spans, map_items, read_parquet_rows,
                                                 run_row, same_rows, start_workers, tasks_of)
from aeroelastic_control.studies.campaign import run_campaign
from aeroelastic_control.cli.main import main
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.paths import package_root
from aeroelastic_control.report import Plan, run_case
from aeroelastic_control.report.campaign_file import CAMPAIGN_FILE, campaign_text, report_runs, run_name
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.scenario import Scenario, apply_override, load_document, load_scenario
from aeroelastic_sim.metrics import SUPPRESSED_PITCH_DEG, peak_pitch_deg, suppressed

ROOT = package_root()
BASE = os.path.join(ROOT, "config", "scenarios", "u12p5_regulator_best.yaml")
BIN = os.path.join(os.path.dirname(sys.executable), "aeroelastic")
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}


# The MPC's solve budget is wall-clock (by default a share of the step): under load it could bind and change
# a run. A budget of 1 s never binds, so that every run is a pure function of its document (as in the envelope).
FIXED = {"duration": 1.0, "controllers.mpc.time_limit": 1.0}


def write_spec(path, **doc) -> str:
    doc = {"scenario": BASE, "set": FIXED, **doc}
    path.write_text(json.dumps(doc), encoding="utf-8")  # JSON is YAML
    return str(path)


def wait_for_journal(journal, proc: subprocess.Popen, lines: int, timeout: float) -> None:
    """Until the campaign's ``journal`` holds ``lines`` runs, ``proc`` ends or ``timeout`` s pass."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        if journal.exists() and len(journal.read_text(encoding="utf-8").splitlines()) >= lines:
            break
        time.sleep(0.02)


SMALL = {"axes": {"controllers.mpc.horizon": [0.5, 1.0], "initial_state.pitch_deg": {"range": [1, 3, 1]}},
         "metrics": ["pitch_rmse_deg", "control_effort_deg", "peak_pitch_deg", "suppressed", "steps",
                     "solve_time_ms.median", "segments.0.pitch_rmse_deg"],
         "plots": [{"y": "pitch_rmse_deg", "x": "controllers.mpc.horizon", "lines": "initial_state.pitch_deg"},
                   {"type": "heatmap", "value": "peak_pitch_deg", "x": "controllers.mpc.horizon",
                    "y": "initial_state.pitch_deg"}]}


# --------------------------------------------------------------------------- the file
@pytest.mark.parametrize("axes, metrics, key", [
    ({"controllers.mpc.horizn": [1.0]}, None, "axes.controllers.mpc.horizn"),
    ({"plant.params.k_alpha9x": [1.0]}, None, "axes.plant.params.k_alpha9x"),
    ({"controllers.mpc.horizon": []}, None, "axes.controllers.mpc.horizon"),
    ({"initial_state.pitch_deg": {"range": [1, 5, 0]}}, None, "axes.initial_state.pitch_deg.range"),
    ({"initial_state.pitch_deg": {"range": [5, 1, 1]}}, None, "axes.initial_state.pitch_deg"),
    ({"initial_state.pitch_deg": [1]}, ["pitch_rmse_deg", "pitch_rmse"], "metrics.1"),
    ({"initial_state.pitch_deg": [1]}, ["solve_time_ms.mean"], "metrics.0"),
])
def test_bad_spec_is_one_line_naming_the_key_exit_2_before_any_run(tmp_path, capsys, axes, metrics, key):
    extra = {"metrics": metrics} if metrics else {}
    spec = write_spec(tmp_path / "bad.yaml", axes=axes, **extra)
    out = tmp_path / "out"
    assert main(["campaign", spec, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert err.startswith(f"aeroelastic campaign: error: {key}:"), err
    assert not (out / JOURNAL).exists()  # nothing ran


def test_bad_spec_from_the_real_command_line(tmp_path):
    spec = write_spec(tmp_path / "bad.yaml", axes={"initial_state.pitch_deg": {"range": [1, 5, 0]}})
    proc = subprocess.run([BIN, "campaign", spec, "--out", str(tmp_path / "o")], capture_output=True, text=True,
                          env=ENV, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "aeroelastic campaign: error: axes.initial_state.pitch_deg.range: step must not be 0"]


def test_too_many_points_are_refused_from_the_axis_sizes_before_any_value_is_made(tmp_path, capsys):
    """4e9 points (2000 x 1e6 draws x 2) are refused from the product of the axis sizes: before the 1e6 draws
    are made and before any value is checked against the scenario (the pitch axis holds values beyond the pitch
    stop, which the value check would name instead; it took 20 s to get there)."""
    axes = {"initial_state.pitch_deg": {"range": [1, 2000, 1]},
            "controllers.mpc.horizon": {"uniform": [0.1, 1.0], "draws": 1_000_000, "seed": 1},
            "plant.params.k_alpha2": [11.0, 17.0]}
    with pytest.raises(ConfigError, match=r"^axes: 4000000000 points; at most 1000000 \(axis sizes: "
                                          r"initial_state\.pitch_deg 2000, controllers\.mpc\.horizon 1000000, "
                                          r"plant\.params\.k_alpha2 2\)$"):
        campaign_from_dict({"scenario": BASE, "axes": axes}, str(tmp_path / "c.yaml"))
    # [1, 1e300, 1e-300] was an OverflowError; the general bound on numbers (at most 1e12) now refuses it first
    for bounds, match in (([1, 1e300, 1e-300], r"must be 0 or of magnitude 1e-100 to 1e\+12 .*got 1e\+300$"),
                          ([0, 1e12, 1e-100], r"1\.000e\+112 values; at most 1000000$")):
        with pytest.raises(ConfigError, match=rf"^axes\.initial_state\.pitch_deg\.range: {match}"):
            campaign_from_dict({"scenario": BASE, "axes": {"initial_state.pitch_deg": {"range": bounds}}},
                               str(tmp_path / "c.yaml"))
    zipped = {"initial_state.pitch_deg": [1, 2], "controllers.mpc.horizon": {"range": [0.5, 1.5, 0.5]}}
    with pytest.raises(ConfigError, match=r"^combine: zipped axes need equal lengths, got initial_state\.pitch_deg "
                                          r"\(2\), controllers\.mpc\.horizon \(3\)$"):
        campaign_from_dict({"scenario": BASE, "axes": zipped, "combine": "zip"}, str(tmp_path / "c.yaml"))
    out = tmp_path / "out"
    assert main(["campaign", write_spec(tmp_path / "big.yaml", axes=axes), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("aeroelastic campaign: error: axes: 4000000000 points; at most")
    assert not (out / JOURNAL).exists()


def test_axis_expansion():
    assert expand_axis("k", {"range": [1, 5, 1]}) == (1, 2, 3, 4, 5)  # stop included
    assert expand_axis("k", {"range": [0.1, 0.3, 0.1]}) == (0.1, 0.2, 0.3)  # no 0.30000000000000004
    assert expand_axis("k", {"range": [2, 0, -0.5]}) == (2.0, 1.5, 1.0, 0.5, 0.0)
    assert expand_axis("k", ["a", "b"]) == ("a", "b")
    draws = expand_axis("k", {"uniform": [11, 17], "draws": 10, "seed": 1})
    assert draws == tuple(np.random.default_rng(1).uniform(11, 17, 10))  # the documented generator and seed
    assert all(11 <= v <= 17 for v in draws) and len(set(draws)) == 10
    assert expand_axis("k", {"normal": [2.0, 0.1], "draws": 3, "seed": 4}) == tuple(
        np.random.default_rng(4).normal(2.0, 0.1, 3))
    with pytest.raises(ConfigError, match=r"^axes\.k\.seed: missing required key"):
        expand_axis("k", {"uniform": [0, 1], "draws": 2})


def test_combine_product_zip_and_groups(tmp_path):
    axes = {"initial_state.pitch_deg": [1, 2, 3], "controllers.mpc.horizon": [0.5, 1.0, 2.0],
            "controllers.mpc.w_flap": [0, 1]}
    product = campaign_from_dict({"scenario": BASE, "axes": axes}, str(tmp_path / "c.yaml"))
    points = product.points()
    assert len(points) == 18  # 3 x 3 x 2, the last axis fastest
    assert [dict(p.overrides)["controllers.mpc.w_flap"] for p in points[:4]] == [0, 1, 0, 1]
    assert len({p.run_id for p in points}) == 18
    grouped = campaign_from_dict({"scenario": BASE, "axes": axes, "combine": [
        ["initial_state.pitch_deg", "controllers.mpc.horizon"], ["controllers.mpc.w_flap"]]}, str(tmp_path / "c.yaml"))
    pairs = {(dict(p.overrides)["initial_state.pitch_deg"], dict(p.overrides)["controllers.mpc.horizon"])
             for p in grouped.points()}
    assert pairs == {(1, 0.5), (2, 1.0), (3, 2.0)} and len(grouped.points()) == 6
    with pytest.raises(ConfigError, match=r"^combine: zipped axes need equal lengths"):
        campaign_from_dict({"scenario": BASE, "axes": axes, "combine": "zip"}, str(tmp_path / "c.yaml"))
    # The run id is stable: the same file gives the same ids, another base document other ids.
    again = campaign_from_dict({"scenario": BASE, "axes": axes}, str(tmp_path / "c.yaml"))
    assert [p.run_id for p in again.points()] == [p.run_id for p in points]
    other = campaign_from_dict({"scenario": BASE, "axes": axes, "set": {"duration": 2.0}}, str(tmp_path / "c.yaml"))
    assert not {p.run_id for p in other.points()} & {p.run_id for p in points}


def test_a_points_document_is_what_set_on_the_command_line_gives(tmp_path):
    # The axis values are set as parsed values (no text round trip): the same document as `--set key=<JSON>`,
    # tuples as lists, and no document shares a list with another.
    axes = {"initial_state.pitch_deg": [1, 2.5], "controllers.mpc.horizon": [0.5],
            "controllers.mpc.w_flap": [1e-05], "reference": [[{"t": 0.0, "pitch_deg": 1.0}]]}
    spec = campaign_from_dict({"scenario": BASE, "axes": axes}, str(tmp_path / "c.yaml"))
    docs = [spec.document(p) for p in spec.points()]
    for point, doc in zip(spec.points(), docs):
        by_text = load_document(BASE)
        for key, value in point.overrides:
            apply_override(by_text, f"{key}={json.dumps(value)}")
        assert doc == by_text
    assert docs[0]["reference"] is not docs[1]["reference"]
    # Checked without the controllers' warnings (they cost a prediction model): the same settings.
    checked = Scenario.from_dict(docs[0], base_dir=os.path.dirname(BASE), warnings=False)
    full = Scenario.from_dict(docs[0], base_dir=os.path.dirname(BASE))
    assert checked.controller_settings == full.controller_settings and checked.warnings == ()


# --------------------------------------------------------------------------- shared metrics
def test_peak_pitch_and_suppressed_against_the_arrays():
    run = run_in_process(load_scenario(BASE, ["duration=4.0"]))
    out = run.to_json()
    pitch_deg = np.degrees(run.states[:, 1])
    assert out["peak_pitch_deg"] == pytest.approx(np.max(np.abs(pitch_deg)), rel=1e-12)
    last = pitch_deg[run.t >= 4.0 - 2.0 - 0.005]  # the last 2 s of samples, 201 of them
    assert last.size == 201
    assert out["suppressed"] == bool(np.max(np.abs(last)) < SUPPRESSED_PITCH_DEG)
    t = np.arange(401) * 0.01
    ref = np.radians(1.0)
    settled = np.where(t < 2.0, np.radians(3.0), ref + np.radians(0.04))  # within 0.05 deg of 1 deg at the end
    assert suppressed(t, settled, ref) and not suppressed(t, settled, ref, completed=False)
    assert not suppressed(t, settled + np.where(t >= 2.0, np.radians(0.02), 0.0), ref)  # 0.06 deg off
    assert peak_pitch_deg(settled) == pytest.approx(3.0)


# --------------------------------------------------------------------------- the engine
def independent_rows(spec_path) -> dict:
    """Each point of SMALL run on its own through load_scenario --set (not through the engine)."""
    out = {}
    for horizon in (0.5, 1.0):
        for pitch in (1, 2, 3):
            run = run_in_process(load_scenario(BASE, ["duration=1.0", "controllers.mpc.time_limit=1.0",
                                                      f"controllers.mpc.horizon={horizon}",
                                                      f"initial_state.pitch_deg={pitch}"]))
            out[(horizon, pitch)] = run.to_json()
    return out


def test_one_worker_and_two_give_the_same_rows(tmp_path):
    spec = campaign_from_dict({"scenario": BASE, "set": FIXED, **SMALL}, str(tmp_path / "s.yaml"))
    one = run_campaign(spec, str(tmp_path / "one"), jobs=1)
    two = run_campaign(spec, str(tmp_path / "two"), jobs=2)
    assert one.complete and two.complete and one.ran == two.ran == 6
    a, b = read_parquet_rows(str(tmp_path / "one" / RESULTS)), read_parquet_rows(str(tmp_path / "two" / RESULTS))
    assert same_rows(a, b, is_wall_clock)
    assert [r["point"] for r in a] == list(range(6))
    expected = independent_rows(spec)
    for row in a:
        ref = expected[(row["controllers.mpc.horizon"], row["initial_state.pitch_deg"])]
        assert row["status"] == "completed" and row["error"] == ""
        for key in ("pitch_rmse_deg", "control_effort_deg", "peak_pitch_deg", "suppressed", "steps"):
            assert row[key] == ref[key]  # the same pure function of the same document: to the bit
        assert row["segments.0.pitch_rmse_deg"] == ref["segments"][0]["pitch_rmse_deg"]
        assert row["solve_time_ms.median"] > 0
    summary = (tmp_path / "one" / "summary.md").read_text(encoding="utf-8")
    assert "Runs: 6 of 6 (complete" in summary
    assert len(list((tmp_path / "one").glob("plot*.png"))) == 2


def test_failed_and_diverged_runs_are_rows_with_their_error(tmp_path):
    # The open loop at 18 m/s (above the flutter speed) diverges. Each value is valid alone; a 20 deg start with
    # a 10 deg stop is refused when that point's scenario is built: a failed row with its error, not lost.
    spec = campaign_from_dict({"scenario": BASE, "set": {"duration": 2.0, "active": None, "plant.airspeed": 18},
                               "axes": {"initial_state.pitch_deg": [5, 20], "plant.pitch_stop_deg": [45, 10]}},
                              str(tmp_path / "s.yaml"))
    outcome = run_campaign(spec, str(tmp_path / "o"), jobs=1)
    rows = {(r["initial_state.pitch_deg"], r["plant.pitch_stop_deg"]): r for r in outcome.rows}
    assert len(rows) == 4 and outcome.complete
    assert rows[(20, 10)]["status"] == "failed"
    assert rows[(20, 10)]["error"].startswith("ConfigError: initial_state.pitch_deg:")
    assert rows[(20, 10)]["pitch_rmse_deg"] is None
    for (pitch, stop), row in rows.items():
        if (pitch, stop) == (20, 10):
            continue
        ref = run_in_process(load_scenario(BASE, ["duration=2.0", "active=", "plant.airspeed=18",
                                                  f"initial_state.pitch_deg={pitch}", f"plant.pitch_stop_deg={stop}"]))
        assert ref.status == "diverged"  # the independent run: the open loop above flutter
        assert row["status"] == "diverged" and row["error"] == f"plant diverged at {ref.diverged_at_s:.2f} s"
        assert row["pitch_rmse_deg"] == ref.pitch_rmse_deg


def test_existing_output_needs_resume(tmp_path, capsys):
    spec = write_spec(tmp_path / "s.yaml", axes={"initial_state.pitch_deg": [1]})
    out = str(tmp_path / "o")
    assert main(["campaign", spec, "--out", out]) == 0
    assert main(["campaign", spec, "--out", out]) == 2
    assert "--resume" in capsys.readouterr().err
    assert main(["campaign", spec, "--out", out, "--resume"]) == 0


def test_resume_after_ctrl_c_runs_only_the_rest(tmp_path):
    doc = {"axes": {"initial_state.pitch_deg": {"range": [1, 4, 1]}, "controllers.mpc.horizon": [1.0, 2.0, 4.0],
                    "controllers.mpc.w_flap": [0, 1]}, "metrics": ["pitch_rmse_deg", "peak_pitch_deg", "suppressed"]}
    spec = write_spec(tmp_path / "s.yaml", **doc)
    out = tmp_path / "o"
    proc = subprocess.Popen([BIN, "campaign", spec, "--out", str(out)], env=ENV, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    journal = out / JOURNAL
    wait_for_journal(journal, proc, 3, 120)
    proc.send_signal(signal.SIGINT)  # a real Ctrl-C: the run under way is dropped, the finished ones stay
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    first = [json.loads(line)["run_id"] for line in journal.read_text(encoding="utf-8").splitlines()]
    assert 3 <= len(first) < 24
    assert len(read_parquet_rows(str(out / RESULTS))) == len(first)  # what finished is written
    assert main(["campaign", spec, "--out", str(out), "--resume"]) == 0
    ids = [json.loads(line)["run_id"] for line in journal.read_text(encoding="utf-8").splitlines()]
    assert len(ids) == 24 and len(set(ids)) == 24 and ids[:len(first)] == first  # nothing ran twice
    whole = tmp_path / "whole"
    assert main(["campaign", spec, "--out", str(whole)]) == 0
    assert same_rows(read_parquet_rows(str(out / RESULTS)), read_parquet_rows(str(whole / RESULTS)), is_wall_clock)


# --------------------------------------------------------------------------- map_items, the engine of every study
def slow_square(x: int) -> int:
    """x squared, the first items slowest (so that on two workers they finish after later ones); 3 raises."""
    time.sleep(0.03 * max(0, 4 - x))
    if x == 3:
        raise ValueError("three")
    return x * x


def as_failure(x: int, exc: BaseException) -> str:
    return f"{x}: {type(exc).__name__}: {exc}"


@pytest.mark.parametrize("jobs, batch", [(1, 1), (2, 1), (2, 3)])
def test_map_items_results_in_item_order_and_a_failure_recorded_with_its_error(jobs, batch):
    # The report, the envelope and the kernel schedule take results as map_items returns them: in item order,
    # whatever order they finished in (on_done sees that order), on one worker or many; in batches of three
    # items a task (the campaigns' many short runs), the failure of item 3 is its own and its batch goes on.
    items = list(range(8))
    seen = []
    out = map_items(slow_square, items, jobs, seen.append, on_error=as_failure, batch=batch)
    expected = [x * x if x != 3 else "3: ValueError: three" for x in items]
    assert out.results == expected and not out.interrupted
    assert sorted(seen, key=str) == sorted(expected, key=str)  # each result handed over once, as it finished
    if jobs == 1:
        assert seen == expected
        with pytest.raises(ValueError, match="three"):  # no on_error: the exception is the caller's
            map_items(slow_square, items, jobs)


def test_guided_batches_cover_the_items_once_and_shrink_toward_the_end():
    spans = batch_spans(1000, 2, None)
    sizes = [b - a for a, b in spans]
    assert spans[0][0] == 0 and spans[-1][1] == 1000 and all(a[1] == b[0] for a, b in zip(spans, spans[1:]))
    assert max(sizes) == MAX_BATCH and sizes == sorted(sizes, reverse=True)
    assert sizes[-8:] == [1] * 8  # the last runs one by one: no long batch left to one worker at the end
    assert batch_spans(7, 2, 3) == [(0, 3), (3, 6), (6, 7)] and batch_spans(0, 2, None) == []


def test_started_workers_have_imported_the_run_modules():
    # start_workers lets the local cluster's workers import while the campaign is checked; map_items then
    # runs on the same cluster.
    start_workers(1)  # no cluster for one job
    start_workers(2)
    from aeroelastic_control.studies.campaign_engine import _LOCAL, _WARMING

    client = _LOCAL[2][1]
    for future in _WARMING[2]:
        future.result(timeout=60)
    imported = client.run(lambda: all(m in sys.modules for m in ("volterra_mpc.controller", "lqr_baseline.controller",
                                                                 "aeroelastic_control.studies.campaign_engine")))
    assert len(imported) == 2 and all(imported.values())
    assert map_items(slow_square, [4, 5], 2).results == [16, 25] and _LOCAL[2][1] is client


def test_map_items_keeps_what_finished_on_ctrl_c():
    # A real SIGINT in this process while two workers run: what finished is returned (in item order) with
    # interrupted set, no traceback; the rest is cancelled. (Last of the in-process tests: a cluster cut short
    # by Ctrl-C is closed, the next parallel study starts a new one.)
    seen = []

    def interrupt_after_first(result: int) -> None:
        seen.append(result)
        if len(seen) == 1:
            os.kill(os.getpid(), signal.SIGINT)

    items = [5 + i for i in range(40)]  # no sleep (x >= 4): only Ctrl-C keeps the list from finishing
    out = map_items(slow_square, items, 2, interrupt_after_first)
    assert out.interrupted and 1 <= len(out.results) < len(items)
    squares = [x * x for x in items]
    assert out.results == [r for r in squares if r in out.results]  # a subsequence, in item order
    serial = map_items(slow_square, [1, 2], 1)
    assert serial.results == [1, 4] and not serial.interrupted


# --------------------------------------------------------------------------- the report's cases as a campaign
def test_thesis_report_campaign_is_the_reports_runs():
    """config/campaigns/thesis_report.yaml is up to date with the report's plan; through the campaign machinery
    (axes zipped over the base, the --set mechanism) each point's document is its case's, and a row equals the
    report's own run of that case to the bit (test/test_report.py pins those runs' digits)."""
    path = os.path.join(ROOT, CAMPAIGN_FILE)
    runs = report_runs()
    with open(path, encoding="utf-8") as fh:
        assert fh.read() == campaign_text(runs), "regenerate: python -m aeroelastic_control.report.campaign_file"
    spec = load_campaign(path)
    points = spec.points()
    assert len(points) == len(runs) > 190  # every table row, open loop, the tuned best MPC and LQR, orders
    for (name, doc), point in zip(runs, points):
        assert spec.document(point) == {**doc, "name": name, "switches": []}  # switches [] is none, as absent
    plan = Plan()
    cases = {run_name(c.key): c for c in plan.cases_for(plan.select(None))}
    wanted = ("open_loop-12.5-nonlinear", "lqr-5.7-2", "mpc-5.15-tracking_TH2-files", "mpc-4.17-dTD0.5-exact")
    tasks = {t.doc["name"]: t for t in tasks_of(spec, [p for p, (n, _) in zip(points, runs) if n in wanted])}
    assert sorted(tasks) == sorted(wanted)
    for name, task in tasks.items():
        row, ref = run_row(task), run_case(cases[name])
        assert ref.ok and row["status"] == "completed" and row["error"] == ""
        assert (row["pitch_rmse_deg"], row["control_effort_deg"]) == (ref.pitch_rmse_deg, ref.control_effort_deg)
        assert row["not_ok_steps.mpc"] == (ref.not_ok_steps if name.startswith("mpc") else None)


# --------------------------------------------------------------------------- a real Dask cluster
def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start(args: list[str]) -> subprocess.Popen:
    return subprocess.Popen(args, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)


def wait_for_workers(address: str, n: int, timeout: float = 120.0) -> None:
    from dask.distributed import Client  # the campaign extra

    with Client(address, timeout="60s") as client:
        client.wait_for_workers(n, timeout=timeout)


@contextlib.contextmanager
def dask_cluster(workers: int = 2) -> Iterator[tuple[str, list[subprocess.Popen]]]:
    """A running Dask scheduler and ``workers`` single-threaded workers, each a process of its own (no nanny:
    a killed worker stays dead); yields the address and the worker processes; ends them all."""
    dask = os.path.join(os.path.dirname(sys.executable), "dask")
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [start([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"])]
    try:
        for _ in range(workers):
            procs.append(start([dask, "worker", address, "--nthreads", "1", "--nworkers", "1", "--no-nanny",
                                "--no-dashboard", "--host", "127.0.0.1"]))
        wait_for_workers(address, workers)
        yield address, procs[1:]
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()


@pytest.mark.heavy
def test_dask_scheduler_and_workers_same_rows_and_a_killed_worker_loses_nothing(tmp_path):
    with dask_cluster(2) as (address, workers):
        # 16 runs (each of the 4 s horizon, the costliest, left out): enough that the kill lands mid-campaign.
        doc = {"axes": {"initial_state.pitch_deg": {"range": [1, 4, 1]}, "controllers.mpc.horizon": [1.0, 2.0],
                        "controllers.mpc.w_flap": [0, 1]},
               "metrics": ["pitch_rmse_deg", "control_effort_deg", "peak_pitch_deg", "suppressed"]}
        spec = write_spec(tmp_path / "s.yaml", **{**doc, "set": {**FIXED, "duration": 2.0}})
        out = tmp_path / "remote"
        cli = subprocess.Popen([BIN, "campaign", spec, "--out", str(out), "--scheduler", address], env=ENV,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        journal = out / JOURNAL
        wait_for_journal(journal, cli, 2, 180)
        assert cli.poll() is None  # mid-campaign
        workers[0].kill()  # one worker dies mid-campaign: Dask reschedules its runs on the other
        _, err = cli.communicate(timeout=300)
        assert cli.returncode == 0, err
        remote = read_parquet_rows(str(out / RESULTS))
        assert len(remote) == 16 and all(r["status"] == "completed" for r in remote)
        assert main(["campaign", spec, "--out", str(tmp_path / "local")]) == 0
        assert same_rows(remote, read_parquet_rows(str(tmp_path / "local" / RESULTS)), is_wall_clock)


# --------------------------------------------------------------------------- bad files, flags and addresses
@pytest.mark.parametrize("case, message", [
    ("binary", "not a text campaign file (byte 1 is not UTF-8)"),
    ("out_is_a_file", "--out {out}: cannot create directory (File exists)"),
    ("out_under_proc", "--out /proc/aeroelastic/out: cannot create directory"),
    ("jobs_100000", "--jobs: at most"),
    ("scheduler_garbage", "--scheduler garbage: not a Dask scheduler address"),
    ("scheduler_closed_port", "--scheduler tcp://127.0.0.1:1: no Dask scheduler answered there within 3 s"),
])
def test_bad_campaign_files_and_flags_are_one_line_errors_exit_2(tmp_path, capsys, case, message):
    """Each was a traceback: UnicodeDecodeError, FileExistsError, FileNotFoundError, an OSError after 20 s, a
    ValueError; --jobs 100000 hung past 90 s starting workers. Now one line naming the flag, before any run."""
    spec = write_spec(tmp_path / "c.yaml", axes={"initial_state.pitch_deg": [1]})
    out = str(tmp_path / "out")
    args = {"binary": [], "jobs_100000": ["--jobs", "100000"], "scheduler_garbage": ["--scheduler", "garbage"],
            "scheduler_closed_port": ["--scheduler", "tcp://127.0.0.1:1"], "out_is_a_file": [], "out_under_proc": []}
    if case == "binary":
        (tmp_path / "c.yaml").write_bytes(b"x\xff\xfe\x00binary")
    elif case == "out_is_a_file":
        (tmp_path / "out").write_text("a file")
    elif case == "out_under_proc":
        out = "/proc/aeroelastic/out"
    assert main(["campaign", spec, "--out", out, *args[case]]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message.format(out=out) in err and "Traceback" not in err, err
    assert not (tmp_path / "out" / JOURNAL).exists()  # nothing ran


def test_ctrl_c_while_the_local_cluster_starts_exits_130_without_a_traceback(tmp_path):
    """A real SIGINT as soon as the first worker process exists (the cluster half-made): it used to leave Dask's
    exit hook failing on the half-made cluster (tracebacks: AssertionError Status.init, "Nanny failed to start",
    "dictionary changed size during iteration"). Now the cluster is closed whole and the command exits 130."""
    psutil = pytest.importorskip("psutil")
    spec = write_spec(tmp_path / "s.yaml", axes={"initial_state.pitch_deg": [1, 2]})
    proc = subprocess.Popen([BIN, "campaign", spec, "--out", str(tmp_path / "o"), "--jobs", "2"], env=ENV,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    me = psutil.Process(proc.pid)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None and not me.children():
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=180)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.strip().splitlines()[-1] == "aeroelastic campaign: interrupted", err
    assert not (tmp_path / "o" / JOURNAL).exists() or not (tmp_path / "o" / JOURNAL).read_text()  # nothing ran
