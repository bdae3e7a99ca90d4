"""``aeroelastic tune``: space validation, a tune checked against a dense grid, determinism, pruned divergence,
Ctrl-C and --resume with a real SIGINT, a killed Dask worker (docs/tuning.md).

The studies tune the LQR (the fastest controller: 2 s runs take ~0.05 s) at 12.5 m/s, regulator from 5 deg,
on the feed-forward pitch-only Bryson design whose one weight is ``r_pitch_deg``: its pitch RMSE over 2 s
has one minimum near 13 deg (1.189 deg) and the design diverges for ``r_pitch_deg`` >= ~300 (the flap
allowed is too small to hold the flutter mode).
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import optuna
import pytest
import yaml

from aeroelastic_control.studies.campaign_spec import is_wall_clock
from aeroelastic_control.studies.campaign_engine import read_parquet_rows, same_rows
from aeroelastic_control.cli.main import main
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.scenario import load_scenario
from aeroelastic_control.studies.tune import STUDY_JOURNAL, STUDY_NAME, counted, journal_storage, start_values
from aeroelastic_control.studies.tune_space import load_space
from aeroelastic_control.studies.tune_record import read_result
from test_campaign import dask_cluster

BIN = os.path.join(os.path.dirname(sys.executable), "aeroelastic")
ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
SCENARIO = "config/scenarios/u12p5_regulator_thesis.yaml"
LQR = {"type": "lqr", "design": "discrete", "q_method": 2, "qmax": {"pitch_deg": 1.0}, "r_pitch_deg": 5.0,
       "tracking": "feedforward"}
KEY = "controllers.lqr.r_pitch_deg"


def lqr_space(low=0.5, high=200.0, duration=2.0, **extra):
    return {"controller": "lqr", "set": {"duration": duration, "controllers": {"lqr": dict(LQR)}},
            "params": {KEY: {"low": low, "high": high, "log": True}}, "objective": "pitch_rmse_deg", **extra}


def write(path, doc) -> str:
    path.write_text(yaml.safe_dump(doc), encoding="utf-8")
    return str(path)


def tune(tmp_path, space, out, *flags) -> int:
    return main(["tune", SCENARIO, "--space", write(tmp_path / "space.yaml", space), "--out", str(out), *flags])


def lqr_rmse(r_pitch_deg: float, duration: float = 2.0):
    """The independent run: the same scenario through `run`'s loader, the weight set by --set."""
    controllers = json.dumps({"lqr": {**LQR, "r_pitch_deg": float(r_pitch_deg)}})
    return run_in_process(load_scenario(SCENARIO, [f"duration={duration}", f"controllers={controllers}", "active=lqr"]))


def load(out):
    return optuna.load_study(study_name=STUDY_NAME, storage=journal_storage(str(out)))


# --------------------------------------------------------------------------- bad input: one line, exit 2, no trial
@pytest.mark.parametrize("change, message", [
    (lambda s: s["params"].update({"controllers.lqr.r_pich_deg": {"low": 1, "high": 2}}),
     "params.controllers.lqr.r_pich_deg: 1: "),
    (lambda s: s["params"].update({"controllers.lqr.r_pitch_deg": {"low": 5.0, "high": 5.0}}),
     "params.controllers.lqr.r_pitch_deg: low must be below high, got low 5 >= high 5"),
    (lambda s: s.update(params={}), "params: empty space"),
    (lambda s: s.update(objective="pitch_rmse"), "objective: unknown metric 'pitch_rmse'"),
    (lambda s: s.update(constraints={"max_flap_rate_deg_s": 200}), "constraints.max_flap_rate_deg_s: unknown metric"),
    (lambda s: s.update(constraints={"status": "diverged"}), "constraints.status: must be one of completed"),
    (lambda s: s["params"].update({"controllers.lqr.r_pitch_deg": {"low": 0, "high": 5, "log": True}}),
     "params.controllers.lqr.r_pitch_deg.low: a log range needs low > 0"),
    (lambda s: s["params"].update({"controllers.lqr.r_pitch_deg": {"low": -1.0, "high": 5.0}}),
     "params.controllers.lqr.r_pitch_deg: -1.0: "),
    (lambda s: s.update(scenarios=["SCENARIO", "nowhere.yaml"]), "scenarios.1: "),
    (lambda s: s.update(limit_deg=0), "limit_deg: "),
])
def test_bad_space_is_one_line_exit_2_before_any_trial(tmp_path, capsys, change, message):
    space = lqr_space()
    change(space)
    out = tmp_path / "o"
    assert tune(tmp_path, space, out, "--trials", "3") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("aeroelastic tune: error: ") and message in err, err
    assert not (out / STUDY_JOURNAL).exists()  # no study, no trial


def test_bad_space_checked_on_two_workers_is_the_same_one_line(tmp_path, capsys):
    """With --jobs 2 the workers start first and the space's checks run on them: the same first error, one line,
    exit 2, no study."""
    space = lqr_space()
    space["params"]["controllers.lqr.qmax.pitch_deg"] = {"low": 0.2, "high": 5.0}
    space["params"]["controllers.lqr.r_pich_deg"] = {"low": 1, "high": 2}
    out = tmp_path / "o"
    assert tune(tmp_path, space, out, "--trials", "3", "--jobs", "2") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "params.controllers.lqr.r_pich_deg: 1: " in err, err
    assert not (out / STUDY_JOURNAL).exists()


def test_bad_flags_and_existing_study(tmp_path, capsys):
    out = tmp_path / "o"
    for flags, message in ((["--trials", "0"], "--trials"), (["--trials", "2", "--seed", "x"], "--seed"),
                           (["--trials", "2", "--jobs", "0"], "--jobs")):
        assert tune(tmp_path, lqr_space(), out, *flags) == 2
        assert message in capsys.readouterr().err
    assert tune(tmp_path, lqr_space(), out, "--trials", "2") == 0
    capsys.readouterr()
    assert tune(tmp_path, lqr_space(), out, "--trials", "3") == 2
    assert "--resume" in capsys.readouterr().err
    assert tune(tmp_path, lqr_space(), out, "--trials", "3", "--resume", "--seed", "4") == 2
    assert "--seed" in capsys.readouterr().err
    assert tune(tmp_path, lqr_space(high=300.0), out, "--trials", "3", "--resume") == 2  # another space
    assert "differs" in capsys.readouterr().err
    assert len(load(out).trials) == 2


# The thesis-case spaces (mpc_/lqr_ + the case); the peers' spaces are checked by test_peers_report.py over their
# tuning scenarios, and peers_tuned.yaml is their results, not a space.
@pytest.mark.parametrize("name", sorted(p.stem for p in (ROOT / "config" / "tuning").glob("*.yaml")
                                        if p.stem.startswith(("mpc_", "lqr_"))))
def test_shipped_spaces_validate_and_start_from_the_scenarios_design(name):
    case = name.split("_", 1)[1]  # a thesis case (u6_regulator: u6_regulator_thesis.yaml), or the scenario's name
    scenario = next(p for p in (ROOT / "config" / "scenarios" / f"{case}_thesis.yaml",
                                ROOT / "config" / "scenarios" / f"{case}.yaml") if p.exists())
    space = load_space(str(ROOT / "config" / "tuning" / f"{name}.yaml"), str(scenario))
    start = start_values(space)
    assert start and space.needs_limit and space.limit_deg is not None  # the first trial: the scenario's design
    if name.startswith("mpc"):
        assert start["controllers.mpc.w_flap"] == space.cases[0].doc["controllers"]["mpc"]["w_flap"]


# --------------------------------------------------------------------------- the optimum, checked independently
def test_tune_reaches_the_dense_grid_optimum_and_best_yaml_runs(tmp_path, capsys):
    # The independent optimum: 60 log-spaced weights over the same range, each a plain run. The tune's 30
    # trials must come within 1 % of the grid's best (the grid's own step, 10.6 % in r_pitch_deg, moves the RMSE
    # by well under 1 % near the minimum, where it is flat); and nothing the tune found may beat the grid by
    # more than that either (a tune "better" than every nearby weight would be a wrong objective).
    grid = np.geomspace(0.5, 200.0, 60)
    values = [lqr_rmse(r).pitch_rmse_deg for r in grid]
    grid_best = min(values)
    out = tmp_path / "o"
    assert tune(tmp_path, lqr_space(), out, "--trials", "30", "--seed", "1", "--json") == 0
    info = json.loads(capsys.readouterr().out)
    assert info["n_trials"] == 30 and info["statuses"]["completed"] >= 25
    assert set(info["statuses"]) <= {"completed", "diverged"}  # near 200 deg the 2 s run may diverge: pruned
    assert grid_best * 0.99 <= info["best_value"] <= grid_best * 1.01, (info["best_value"], grid_best)
    best_r = info["best_params"][KEY]
    assert lqr_rmse(best_r).pitch_rmse_deg == info["best_value"]  # the objective is the run's metric, to the bit
    # The first trial is the scenario's own design (the start), r_pitch_deg 5.
    rows = read_parquet_rows(str(out / "trials.parquet"))
    assert len(rows) == 30 and rows[0][KEY] == 5.0 and rows[0]["value"] == lqr_rmse(5.0).pitch_rmse_deg
    assert [r["number"] for r in rows] == list(range(30))
    assert min(r["value"] for r in rows if r["value"] is not None) == info["best_value"]
    # best.yaml runs as it is, and gives the best value.
    assert main(["run", str(out / "best.yaml"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["pitch_rmse_deg"] == info["best_value"]
    for name in ("summary.md", "history.png", f"slice_{KEY}.png"):
        assert (out / name).stat().st_size > 0
    # result.yaml: the study's record (the report reads the shipped ones), fresh until its space file changes.
    result = read_result(str(out))
    record = result.record
    assert result.stale is None and record["trials"] == 30 and record["seed"] == 1 and record["sampler"] == "tpe"
    assert record["best"]["value"] == info["best_value"] and record["best"]["params"] == info["best_params"]
    assert record["objective"] == "1 x pitch_rmse_deg" and record["statuses"] == info["statuses"]
    assert record["command"].startswith(f"aeroelastic tune {SCENARIO} --space ") and "--trials 30 --seed 1" in \
        record["command"]
    with open(tmp_path / "space.yaml", "a", encoding="utf-8") as fh:
        fh.write("# edited after the study\n")
    stale = read_result(str(out)).stale
    assert stale is not None and "\n" not in stale and "space.yaml is not the file of the study" in stale, stale


def test_seeded_study_is_reproducible(tmp_path):
    space = lqr_space()
    space["params"]["controllers.lqr.qmax.pitch_deg"] = {"low": 0.2, "high": 5.0}
    runs = {}
    for name, seed in (("a", "3"), ("b", "3"), ("c", "4")):
        assert tune(tmp_path, space, tmp_path / name, "--trials", "12", "--seed", seed) == 0
        runs[name] = read_parquet_rows(str(tmp_path / name / "trials.parquet"))
    assert len(runs["a"]) == 12
    assert same_rows(runs["a"], runs["b"], is_wall_clock)  # every column but the wall-clock ones
    assert not same_rows(runs["a"], runs["c"], is_wall_clock)  # the seed matters (this check can fail)
    assert (tmp_path / "a" / "importance.png").stat().st_size > 0  # two keys: PED-ANOVA importances


def test_cmaes_sampler_tunes_two_keys(tmp_path, capsys):
    space = lqr_space()
    space["params"]["controllers.lqr.qmax.pitch_deg"] = {"low": 0.2, "high": 5.0}
    out = tmp_path / "o"
    assert tune(tmp_path, space, out, "--trials", "8", "--sampler", "cmaes", "--json") == 0
    info = json.loads(capsys.readouterr().out)
    assert load(out).user_attrs["sampler"] == "cmaes" and info["n_trials"] == 8
    rows = read_parquet_rows(str(out / "trials.parquet"))
    assert len({(r[KEY], r["controllers.lqr.qmax.pitch_deg"]) for r in rows}) == 8  # eight distinct points
    assert info["best_value"] <= rows[0]["value"]  # never worse than the start design (trial 0)


def test_diverging_trials_are_pruned_with_their_status(tmp_path, capsys):
    # From r_pitch_deg 100 (completes, RMSE ~12 deg) to 5000: the upper part of the range diverges.
    out = tmp_path / "o"
    assert tune(tmp_path, lqr_space(low=100.0, high=5000.0), out, "--trials", "8", "--sampler", "random",
                "--json") == 0
    info = json.loads(capsys.readouterr().out)
    rows = read_parquet_rows(str(out / "trials.parquet"))
    pruned = [r for r in rows if r["state"] == "PRUNED"]
    assert pruned and info["statuses"].get("diverged") == len(pruned)
    for row in rows:
        ref = lqr_rmse(row[KEY])  # the independent run of the same weight
        if ref.status == "diverged":
            assert row["state"] == "PRUNED" and row["status"] == "diverged" and row["value"] is None
            assert row["error"] == f"plant diverged at {ref.diverged_at_s:.2f} s"
        else:
            assert row["state"] == "COMPLETE" and row["value"] == ref.pitch_rmse_deg
    completed = [r["value"] for r in rows if r["state"] == "COMPLETE"]
    assert info["best_value"] == (min(completed) if completed else None)


def test_constraint_prunes_and_ratio_to_limit(tmp_path, capsys):
    space = lqr_space(objective="ratio_to_limit", constraints={"control_effort_deg": 3.0, "status": "completed"},
                      limit_deg=0.8)
    out = tmp_path / "o"
    assert tune(tmp_path, space, out, "--trials", "8", "--sampler", "random", "--seed", "2", "--json") == 0
    capsys.readouterr()
    for row in read_parquet_rows(str(out / "trials.parquet")):
        if row["control_effort_deg"] > 3.0:
            assert row["state"] == "PRUNED" and row["status"] == "constraint" and "control_effort_deg" in row["error"]
        else:
            assert row["state"] == "COMPLETE" and row["value"] == row["pitch_rmse_deg"] / 0.8


def test_ratio_to_limit_computes_the_limit_once_and_no_trial_beats_it(tmp_path, capsys):
    # Without limit_deg the study computes the case's physical limit (aeroelastic limit) before the first trial
    # and keeps it: a resumed study does not compute it again. The limit is a bound no controller passes: every
    # trial's RMSE is at or above it (the limit is a local optimum, agreeing with independent optimisations to
    # 0.5 %: test_physical_limit.py; the LQR stays well above it on this case).
    out = tmp_path / "o"
    assert tune(tmp_path, lqr_space(objective="ratio_to_limit"), out, "--trials", "3", "--json") == 0
    capsys.readouterr()
    limit = load(out).user_attrs["limits"]["s0"]
    rows = read_parquet_rows(str(out / "trials.parquet"))
    for row in rows:
        assert row["value"] == row["pitch_rmse_deg"] / limit and row["pitch_rmse_deg"] >= limit
    assert tune(tmp_path, lqr_space(objective="ratio_to_limit"), out, "--trials", "4", "--resume") == 0
    assert load(out).user_attrs["limits"]["s0"] == limit and len(read_parquet_rows(str(out / "trials.parquet"))) == 4


def test_robust_tuning_over_scenarios_and_monte_carlo_draws(tmp_path, capsys):
    space = lqr_space(scenarios=["SCENARIO", "config/scenarios/u12p5_regulator_best.yaml"], aggregate="max",
                      monte_carlo={"axes": {"plant.params.k_alpha1": {"uniform": [2.3, 3.3], "draws": 2, "seed": 1}}})
    out = tmp_path / "o"
    assert tune(tmp_path, space, out, "--trials", "3", "--json") == 0
    capsys.readouterr()
    rows = read_parquet_rows(str(out / "trials.parquet"))
    labels = ("s0.m0", "s0.m1", "s1.m0", "s1.m1")
    for row in rows:
        assert row["value"] == max(row[f"pitch_rmse_deg.{label}"] for label in labels)
    assert len({rows[0][f"pitch_rmse_deg.{label}"] for label in labels}) >= 2  # the draws differ


# --------------------------------------------------------------------------- Ctrl-C, --resume, a killed worker
def told(out) -> dict[int, tuple]:
    """(state, status, params, value) of every trial, by number."""
    return {t.number: (t.state.name, t.user_attrs.get("status"), tuple(sorted(t.params.items())), t.value)
            for t in load(out).trials}


@pytest.mark.parametrize("sig, jobs", [(signal.SIGINT, 1), (signal.SIGKILL, 1), (signal.SIGINT, 2)],
                         ids=["ctrl_c", "killed", "ctrl_c_jobs2"])
def test_ctrl_c_or_kill_then_resume_loses_no_trial_and_runs_none_twice(tmp_path, sig, jobs):
    # SIGINT: the command marks the trial under way (FAIL, status interrupted, its values enqueued again),
    # writes what was told and exits 130. SIGKILL: nothing runs after it; the trial under way stays RUNNING in
    # the journal, and --resume marks it the same way. Either way it runs again once, under a later number.
    # --jobs 2: two forked workers, two trials in flight; the workers ignore SIGINT (the parent's to act on).
    space = write(tmp_path / "space.yaml", lqr_space(duration=10.0))
    out = tmp_path / "o"
    cmd = [BIN, "tune", SCENARIO, "--space", space, "--out", str(out), "--trials", "12", "--seed", "5",
           "--jobs", str(jobs)]
    proc = subprocess.Popen(cmd, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if out.joinpath(STUDY_JOURNAL).exists() and \
                out.joinpath(STUDY_JOURNAL).read_text(encoding="utf-8").count('"state":1,') >= 4:
            break  # four trials told complete
        time.sleep(0.01)
    time.sleep(0.1)  # into the next trial's run (a 10 s run takes ~0.3 s)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == (130 if sig == signal.SIGINT else -9), err
    before = told(out)
    if sig == signal.SIGINT:
        assert all(state != "RUNNING" for state, *_ in before.values())  # the trial under way was marked
        told_before = [n for n, t in before.items() if t[0] != "WAITING"]  # (the rerun waiting is no row yet)
        assert len(read_parquet_rows(str(out / "trials.parquet"))) == len(told_before)  # what was told is written
    cut = [n for n, t in before.items() if t[1] == "interrupted" or t[0] == "RUNNING"]
    assert len(cut) <= jobs  # a trial per worker at a time: at most that many under way
    done_before = {n: t for n, t in before.items() if n not in cut and t[0] != "WAITING"}
    assert 4 <= len(done_before) < 12
    assert subprocess.run(cmd + ["--resume"], env=ENV, capture_output=True, timeout=300).returncode == 0
    after = told(out)
    assert all(after[n] == t for n, t in done_before.items())  # nothing told before changed
    study = load(out)
    finished = [t for t in study.trials if counted(t)]
    assert len(finished) == 12 and all(t.state.name in ("COMPLETE", "PRUNED") for t in finished)
    params = [tuple(sorted(t.params.items())) for t in finished]
    assert len(set(params)) == 12  # no trial ran twice
    assert not any(t.state.name in ("RUNNING", "WAITING") for t in study.trials)
    for n in cut:  # the trial cut short: marked, and run again once, under a later number
        assert after[n][:2] == ("FAIL", "interrupted")
        if not after[n][2]:  # cut between the ask and its first value: no values to run again
            continue
        assert params.count(after[n][2]) == 1
        assert [t.user_attrs.get("rerun_of") for t in finished if tuple(sorted(t.params.items())) == after[n][2]] == [n]
    print(f"{sig.name}: trials cut short: {cut}")


@pytest.mark.heavy
def test_dask_study_with_a_killed_worker_loses_no_trial(tmp_path):
    with dask_cluster(2) as (address, workers):
        space = write(tmp_path / "space.yaml", lqr_space(duration=6.0))
        out = tmp_path / "remote"
        cli = subprocess.Popen([BIN, "tune", SCENARIO, "--space", space, "--out", str(out), "--trials", "16",
                                "--scheduler", address, "--json"], env=ENV, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and cli.poll() is None:
            if out.joinpath(STUDY_JOURNAL).exists() and \
                    out.joinpath(STUDY_JOURNAL).read_text(encoding="utf-8").count('"state":1,') >= 3:
                break
            time.sleep(0.01)
        assert cli.poll() is None  # mid-study
        workers[0].kill()  # one worker dies: Dask reruns its run on the other; the trial is told once
        stdout, err = cli.communicate(timeout=300)
        assert cli.returncode == 0, err
        info = json.loads(stdout)
        assert info["n_trials"] == 16 and set(info["statuses"]) <= {"completed", "diverged"}  # none failed
        trials = load(out).trials
        assert len(trials) == 16 and [t.number for t in trials] == list(range(16))
    # Two trials at a time: the same optimum as one at a time, within the 1 % of the grid test.
    local = tmp_path / "local"
    assert main(["tune", SCENARIO, "--space", space, "--out", str(local), "--trials", "16", "--json"]) == 0
    one = min(r["value"] for r in read_parquet_rows(str(local / "trials.parquet")) if r["value"] is not None)
    assert math.isclose(info["best_value"], one, rel_tol=0.01)
