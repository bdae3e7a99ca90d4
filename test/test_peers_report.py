"""The report's "Data-driven peers" (issue 30): its files (models, tuning, campaign) and its verdicts.

``test/test_report.py`` regenerates the section's reduced grid (a limit, five runs) and compares every row with the
committed report; here, the cheap rest: every registered model type has its shipped files, every controller of the
table the same tuning budget, the campaign file is the comparison's runs and validates, and the verdict lines say
"NOT within" and "diverged at" where the numbers say so.
"""

from __future__ import annotations

import os

import yaml

from aeroelastic_control.core.paths import package_root
from aeroelastic_control.report import peers
from aeroelastic_control.report.peer_tuning import SEED, TRIALS, space_file, tuned_summary, tuned_values
from aeroelastic_control.report.peers_markdown import acceptance_lines, row_line, volterra_loses_lines
from aeroelastic_control.studies.campaign_spec import campaign_from_dict
from aeroelastic_control.studies.tune_space import load_space
from volterra_mpc.peer_file import load_model_file
from volterra_mpc.peer_fit import MODEL_TYPES

ROOT = str(package_root())


def test_every_registered_model_type_has_its_fitted_file_at_every_condition() -> None:
    """The table iterates the registry: each type is a row, and its file describes the condition it is used at
    (a file fitted at another airspeed or on the other plant would be refused or, worse, flown)."""
    kinds = {p.kind for p in peers.peers()}
    assert kinds == set(MODEL_TYPES)
    assert peers.controllers()[0] == peers.VOLTERRA and peers.controllers()[-1] == peers.DEEPC
    for plant in peers.PLANTS:
        for u in peers.AIRSPEEDS:
            assert os.path.isfile(os.path.join(ROOT, peers.record_file(plant, u)))
            for p in peers.peers():  # a newly registered type: python -m aeroelastic_control.report.peers_cli fit
                file = load_model_file(os.path.join(ROOT, peers.model_file(plant, u, p.label)), p.label,
                                       airspeed=u, dt=peers.DT, kind=p.kind)
                assert file.metadata["aerodynamics"] == plant
                assert file.metadata["record_samples"] == 1001  # the one 10 s record of the condition
                # A model whose held-out prediction diverges (NARX on the unsteady plant at 25 m/s) has NMSE inf,
                # shown as "diverged" in the table; anything else finite is a fraction of the signal's energy.
                nmse = file.metadata["held_out_nmse"]["chirp"]
                assert 0.0 < nmse < 1.0 or nmse == float("inf"), (plant, u, p.label, nmse)


def test_every_controller_had_the_same_tuning_budget_and_the_spaces_validate(tmp_path) -> None:
    """Each controller of the table has tuned values for both cases from a study of the same size and seed; the
    two families' space files validate over their tuning scenarios (every key exists, every bound is allowed)."""
    summary = tuned_summary()
    assert summary["budget"]["trials"] == TRIALS and summary["budget"]["seed"] == SEED
    for case in peers.CASES:
        for name in peers.controllers():
            assert tuned_values(case, name), (f"{name} has no tuned values for {case}: python -m "
                                              f"aeroelastic_control.report.peers_cli tune --controller '{name}', "
                                              "then collect and campaign")
            statuses = summary["best"][case][name]["statuses"]
            assert sum(statuses.values()) == TRIALS, (case, name, statuses)
            assert summary["best"][case][name]["ratio_to_limit"] >= 1.0 - 1e-3  # no controller beats the limit
    for name in (peers.VOLTERRA, peers.DEEPC):
        doc = peers.case_document("regulator", "quasi_steady", 18.0)
        doc.update(controllers={"peer": peers.controller_options("regulator", "quasi_steady", 18.0, name)},
                   active="peer", switches=[])
        scenario = tmp_path / f"{name}.yaml"
        scenario.write_text(yaml.safe_dump(doc))
        space = load_space(os.path.join(ROOT, space_file("regulator", name)), str(scenario))
        assert {p.key.rsplit(".", 1)[1] for p in space.params} >= {"w_flap"}


def test_the_campaign_file_is_the_comparison_and_its_points_validate() -> None:
    """config/campaigns/peers.yaml is what the study writes (the tuned values, the shipped files), one point per
    case, plant, airspeed and controller; the points of one condition validate as scenarios (the whole file's
    96 take a minute on a loaded machine: ``aeroelastic campaign`` checks them before it runs)."""
    with open(os.path.join(ROOT, peers.CAMPAIGN_FILE), encoding="utf-8") as fh:
        committed = yaml.safe_load(fh)
    assert committed == yaml.safe_load(yaml.safe_dump(peers.campaign_document())), \
        "config/campaigns/peers.yaml is stale: python -m aeroelastic_control.report.peers_cli campaign"
    n = len(peers.CASES) * len(peers.PLANTS) * len(peers.AIRSPEEDS) * len(peers.controllers())
    assert all(len(values) == n for values in committed["axes"].values())
    one = peers.campaign_document(peers.Grid(("wagner",), (25.0,)))
    spec = campaign_from_dict({**one, "scenario": os.path.join(ROOT, one["scenario"])}, "peers.yaml")
    points = spec.points()
    assert len(points) == 2 * len(peers.controllers())
    assert {dict(p.overrides)["active"] for p in points} == {peers.slug(n) for n in peers.controllers()}


def _rows(ratio_best: float, diverged: bool) -> peers.PeersResult:
    grid = peers.Grid(("quasi_steady",), (18.0,), ("regulator",), (peers.VOLTERRA, "subspace", peers.DEEPC), False)
    limit = peers.PeerRow("quasi_steady", 18.0, "regulator", None, 0.5, status="completed")
    volterra = peers.PeerRow("quasi_steady", 18.0, "regulator", peers.VOLTERRA, 0.5 * 1.01, 2.0, 0, "completed")
    best = peers.PeerRow("quasi_steady", 18.0, "regulator", "subspace", 0.5 * ratio_best, 2.0, 0, "completed", 1e-4)
    deepc = peers.PeerRow("quasi_steady", 18.0, "regulator", peers.DEEPC, None, None, 12,
                          "diverged at 0.62 s" if diverged else "completed")
    if not diverged:
        deepc = peers.PeerRow("quasi_steady", 18.0, "regulator", peers.DEEPC, 0.6, 1.0, 3, "completed")
    return peers.PeersResult(grid, [limit, volterra, best, deepc])


def test_the_verdicts_follow_the_numbers() -> None:
    """1.049x is within the acceptance's 1.05x, 1.051x is not (and says so); a diverged run's cells say where; a
    peer 0.5 % of the limit better than the Volterra MPC is listed where Volterra loses."""
    assert "within 1.05x" in acceptance_lines(_rows(1.049, False))[0]
    assert "NOT within 1.05x" in acceptance_lines(_rows(1.051, False))[0]
    result = _rows(1.0, True)
    line = row_line(result.row("quasi_steady", 18.0, "regulator", peers.DEEPC), result.row("quasi_steady", 18.0,
                                                                                            "regulator", None))
    assert line.count("diverged at 0.62 s") == 2 and "| 12 |" in line
    assert "MPC on subspace 1.000x, Volterra MPC 1.010x" in volterra_loses_lines(result)[0]
    assert volterra_loses_lines(_rows(1.008, False)) == ["- nowhere by more than 0.5 % of the limit"]


def test_collect_keeps_the_shipped_values_of_a_controller_not_tuned_again(tmp_path, monkeypatch) -> None:
    """Re-tuning one controller (its study under runs/) and collecting must not untune the others, whose studies a
    clone does not have: their shipped values stay; the re-tuned one takes its study's best."""
    import json

    from aeroelastic_control.report import peer_tuning

    shipped = yaml.safe_load(open(os.path.join(ROOT, peer_tuning.TUNED_FILE), encoding="utf-8"))
    tuned_file, tune_dir = tmp_path / "peers_tuned.yaml", tmp_path / "tune"
    tuned_file.write_text(yaml.safe_dump(shipped), encoding="utf-8")
    monkeypatch.setattr(peer_tuning, "TUNED_FILE", str(tuned_file))
    monkeypatch.setattr(peer_tuning, "TUNE_DIR", str(tune_dir))
    study = tune_dir / f"regulator_{peer_tuning._slug('narx')}"
    study.mkdir(parents=True)
    study.joinpath("summary.json").write_text(json.dumps({
        "best_params": {f"controllers.{peer_tuning.FLOWN}.w_flap": 0.25}, "best_value": 1.01, "best_trial": 3,
        "statuses": {"completed": 16}}), encoding="utf-8")
    doc = peer_tuning.collect()
    assert doc["cases"]["regulator"]["narx"] == {"w_flap": 0.25}
    others = {c: {n: v for n, v in d.items() if (c, n) != ("regulator", "narx")} for c, d in shipped["cases"].items()}
    assert all(doc["cases"][c][n] == v for c, d in others.items() for n, v in d.items()) and others["regulator"]
