"""``aeroelastic report``: the committed report regenerates to the printed digits; CLI errors; structure.

The regression test reruns every case of the report (figures off, two
processes, about 20 s on the 2-core CI machine) and requires the compared
part of ``docs/report/README.md`` (everything above the timing marker) to be
reproduced exactly: every number to its printed digits, and the text with
it. A change that moves a result fails here; if the move is intended,
regenerate the report with ``aeroelastic report --jobs 2`` and commit it.
"""

from __future__ import annotations

import ast
import difflib
import hashlib
import os
import re
import shutil

import pytest
import yaml

from aeroelastic_control.cli.main import main
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.studies import tune_record
from aeroelastic_control.report import (DEFAULT_OUT, TIMING_MARKER, Case, Plan, Row, Section, build_report,
                                        compared_part, report_dir, run_case)
from aeroelastic_control.report.edge_table import EDGE_RANGE, EdgeSearch, known_edges
from aeroelastic_control.report.figure_digest import committed_digests, png_digest, stamp_png
from aeroelastic_control.report.markdown import table_markdown
from aeroelastic_control.report.peers import REDUCED_GRID as PEERS_REDUCED_GRID
from aeroelastic_control.report.peers_markdown import FIGURE as PEERS_FIGURE
from aeroelastic_control.report.unsteady_plant import REDUCED_GRID
from lqr_baseline.study import THESIS_TABLES as LQR_TABLES
from volterra_mpc import tables

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
COMMITTED = os.path.join(ROOT, "docs", "report", "README.md")
NUMBER = re.compile(r"[-+]?\d+\.\d+(?:e[-+]?\d+)?")

#: Every result table of the thesis's chapters 4 and 5.
THESIS_TABLES = ([f"4.{i}" for i in range(9, 23)] + [f"5.{i}" for i in range(5, 24)])


def _committed() -> str:
    with open(COMMITTED, encoding="utf-8") as fh:
        return fh.read()


def _mismatches(expected: str, actual: str, limit: int = 25) -> str:
    """The differing lines, with the numbers that moved, for a readable failure."""
    out = []
    for line in difflib.unified_diff(expected.splitlines(), actual.splitlines(), "committed", "regenerated",
                                     lineterm="", n=0):
        out.append(line[:400])
        if len(out) >= limit:
            out.append("...")
            break
    exp_nums, act_nums = NUMBER.findall(expected), NUMBER.findall(actual)
    moved = [(e, a) for e, a in zip(exp_nums, act_nums) if e != a][:10]
    return "\n".join(out) + f"\nfirst moved numbers (committed -> regenerated): {moved}"


UNSTEADY_HEADING = "## On a plant nobody designed on"
PEERS_HEADING = "## Data-driven peers"


def _split_section(text: str, heading: str, computed: str) -> tuple[str, list[str]]:
    """The report without the section under ``heading``, and that section's computed lines (its table rows and
    the list lines holding ``computed``: each stands alone, so the reduced grid's are the full grid's)."""
    head, sep, rest = text.partition(heading)
    section, nxt, tail = rest.partition("\n## ")
    lines = [line for line in section.splitlines() if (line.startswith("| ") and not line.startswith("|---"))
             or (line.startswith("- ") and computed in line)]
    return head + (nxt + tail if sep else ""), lines


def _split_unsteady(text: str) -> tuple[str, list[str]]:
    """The report without "On a plant nobody designed on" and that section's computed lines."""
    return _split_section(text, UNSTEADY_HEADING, "x the limit, bound")


def _split_studies(text: str) -> tuple[str, list[str], list[str]]:
    """The report without the two studies regenerated on reduced grids ("On a plant nobody designed on", "Data-
    driven peers") and without the digest of the peers' curves (the reduced grid has no curves); their lines."""
    rest, unsteady = _split_unsteady(text)
    rest, peers = _split_section(rest, PEERS_HEADING, "x the limit, within")
    rest = "".join(line for line in rest.splitlines(keepends=True) if not line.startswith(f"| {PEERS_FIGURE} |"))
    return rest, unsteady, peers


def test_report_regenerates_committed_numbers() -> None:
    """Every number (and line) above the timing section equals the committed report's.

    The unsteady-plant study ("On a plant nobody designed on": 182 runs and 28 physical limits, about 15 min on
    2 loaded cores with ``aeroelastic report --only unsteady --jobs 2``) is regenerated on its reduced grid
    (:data:`~aeroelastic_control.report.unsteady_plant.REDUCED_GRID`, 5 runs and a limit): every table row and
    acceptance line it computes must be the committed one, and the rest of the report equal. The envelope's edges
    (a bisection of about seven runs each) are searched in brackets about the committed ones (two runs each: held at
    the committed edge, lost 0.5 m/s above; :mod:`aeroelastic_control.report.edge_table`), which find the committed
    edge exactly when the full bisection would.
    """
    report = build_report(None, jobs=2, figures=False, progress=None, unsteady_grid=REDUCED_GRID,
                          edge_search=EdgeSearch(known_edges(_committed())),
                          peers_grid=PEERS_REDUCED_GRID)
    assert not [r.key for r in report.results.values() if not r.ok]
    expected, expected_rows, expected_peers = _split_studies(compared_part(_committed()))
    actual, rows, peer_rows = _split_studies(report.markdown)
    assert actual == expected, ("the report moved; if intended, rerun `aeroelastic report --jobs 2` and "
                                "commit docs/report/\n" + _mismatches(expected, actual))
    assert len(rows) >= 3 and not [line for line in rows if line not in expected_rows], \
        "the unsteady-plant study moved; if intended, rerun `aeroelastic report --jobs 2` and commit docs/report/"
    # "Data-driven peers": its reduced grid's limit, 5 runs and acceptance line, each as committed.
    moved = [line for line in peer_rows if line not in expected_peers]
    assert len(peer_rows) >= 7 and not moved, \
        f"the data-driven peers moved; if intended, rerun `aeroelastic report --only peers` and splice: {moved[:3]}"


def test_committed_report_has_every_table_and_row() -> None:
    text = _committed()
    assert TIMING_MARKER in text
    for table in THESIS_TABLES:
        assert re.search(rf"^### Table {re.escape(table)}: ", text, re.M), f"Table {table} missing"
    sections = {sid: text.split(f"### Table {sid}: ", 1)[1].split("\n### ", 1)[0] for sid in THESIS_TABLES}
    for table, rows in LQR_TABLES.items():
        for r in rows:
            assert f"| row {r.row} | {r.thesis_rmse_deg:.3f} |" in sections[table], (table, r.row)
    for r in tables.ROWS:
        assert f"| {r.label} | {r.thesis_rmse:.3f} |" in sections[r.table], r.key
        assert f"- **{r.label}**: U = " in sections[r.table], f"configuration of {r.key} missing"
    for heading in ("## Headline: the final designs (Tables 5.18-5.22)", "## Beyond the thesis",
                    "### The fair LQR comparison", "### Higher-order kernels at 12.5 m/s", "## Timing",
                    "### The edge of the envelope",
                    UNSTEADY_HEADING):
        assert heading in text


def test_the_edge_brackets_are_those_of_the_committed_table() -> None:
    """known_edges reads the committed table back, and each bracket is [edge, edge + 0.5] (below the range: its low
    end only; at its top: the last step), so that a moved edge ends outside it and the regenerated row differs."""
    known = known_edges(_committed())
    assert known[("mpc_edge", None)] == 44.5 and known[("mpc_shipped", 100.0)] == 28.0 and known[("lqr", 100.0)] is None
    search = EdgeSearch(known)
    assert search.bracket(("mpc_edge", None)) == (44.5, 45.0)
    assert search.bracket(("lqr", 100.0)) == (EDGE_RANGE[0], EDGE_RANGE[0] + 0.5)
    assert EdgeSearch({("lqr", None): EDGE_RANGE[1]}).bracket(("lqr", None)) == (EDGE_RANGE[1] - 0.5, EDGE_RANGE[1])
    assert EdgeSearch().bracket(("lqr", None)) == EDGE_RANGE


def test_committed_figures_exist() -> None:
    text = _committed()
    figures = re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", text)
    # Table figures (4.9-4.22, 5.5-5.23), open loop, two kernel sets, two of ours, the histogram.
    assert len(figures) == len(set(figures)) >= 39
    on_disk = {n for n in os.listdir(os.path.dirname(COMMITTED)) if n.endswith(".png")}
    assert on_disk == set(figures), "stale or missing PNGs in docs/report"
    for name in figures:
        path = os.path.join(os.path.dirname(COMMITTED), name)
        assert os.path.getsize(path) > 10_000, name


def test_every_committed_figure_carries_the_digest_of_the_data_its_report_lists(tmp_path) -> None:
    """A PNG drawn from other data than the committed report's (a figure left from an older run) fails here;
    the digests themselves are in the compared part, so test_report_regenerates_committed_numbers fails when a
    figure's data moves."""
    text = _committed()
    listed = committed_digests(text)
    figures = set(re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", text))
    assert set(listed) == figures, f"figures without a digest: {sorted(figures - set(listed))}; " \
                                   f"digests without a figure: {sorted(set(listed) - figures)}"
    folder = os.path.dirname(COMMITTED)
    stale = {name: (png_digest(os.path.join(folder, name)), digest) for name, digest in listed.items()
             if png_digest(os.path.join(folder, name)) != digest}
    assert not stale, ("PNGs drawn from other data than docs/report/README.md lists (PNG, report); regenerate "
                       f"with `aeroelastic report --jobs 2`: {stale}")
    # The stamp can be read back, replaces an older one, and a different digest is noticed.
    copy = tmp_path / "f.png"
    shutil.copy(os.path.join(folder, sorted(listed)[0]), copy)
    stamp_png(str(copy), "0123456789abcdef")
    assert png_digest(str(copy)) == "0123456789abcdef" != listed[sorted(listed)[0]]


def test_figure_digest_moves_with_the_data_only() -> None:
    """Same data, same digest; a change of a thousandth of a degree in one sample, another; below the rounding,
    the same (the digest is not the last bits of floating point)."""
    from aeroelastic_control.report.figure_digest import data_digest
    from aeroelastic_control.report.figures import FigureJob
    import numpy as np
    t = np.arange(0, 1.0, 0.01)
    tr = {"t": t, "pitch": np.sin(t), "ref": 0 * t, "flap": np.cos(t), "plunge": t, "rmse": 0.5}
    job = lambda pitch: FigureJob("a/fig.png", "lines", "title", lines=[("mpc", dict(tr, pitch=pitch))])
    base = data_digest(job(np.sin(t)))
    assert data_digest(job(np.sin(t) + 1e-9)) == base
    moved = np.sin(t)
    moved[40] += 2e-3
    assert data_digest(job(moved)) != base
    assert data_digest(FigureJob("b/fig.png", "lines", "other title", lines=job(np.sin(t)).lines)) != base


def test_only_unknown_table_exits_2_and_lists_known(tmp_path, capsys) -> None:
    assert main(["report", "--only", "9.99", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "'9.99'" in err and "known:" in err and "5.18" in err and "beyond" in err
    assert not (tmp_path / "r").exists()  # refused before anything ran


@pytest.mark.parametrize("jobs", ["0", "x"])
def test_bad_jobs_exits_2(tmp_path, jobs) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["report", "--jobs", jobs, "--out", str(tmp_path)])
    assert exc.value.code == 2


def test_only_one_table_writes_partial_report_with_figures(tmp_path, capsys) -> None:
    out = tmp_path / "report"
    assert main(["report", "--only", "5.20", "--out", str(out)]) == 0
    text = (out / "README.md").read_text(encoding="utf-8")
    assert "Partial report" in text and "### Table 5.20: " in text and "### Table 5.9: " not in text
    assert "Headline" not in text  # needs Tables 5.18-5.22
    for name in ("fig_table_5_20.png", "fig_solve_times.png"):
        assert (out / name).stat().st_size > 10_000
    # Progress goes to stderr, one line per case.
    assert "[  1/" in capsys.readouterr().err
    # The same section of the full committed report has the same numbers.
    def section(doc: str) -> str:
        return compared_part(doc).split("### Table 5.20: ", 1)[1].split("\n### ", 1)[0].split("\n## ", 1)[0].rstrip()

    assert section(text) == section(_committed())


def _fingerprint(folder: str) -> dict[str, tuple[str, int]]:
    """Every file under ``folder``: its SHA-256 and modification time (ns)."""
    out = {}
    for name in sorted(os.listdir(folder)):
        path = os.path.join(folder, name)
        with open(path, "rb") as fh:
            out[name] = (hashlib.sha256(fh.read()).hexdigest(), os.stat(path).st_mtime_ns)
    return out


def test_partial_report_leaves_the_full_report_untouched(tmp_path, monkeypatch, capsys) -> None:
    """``report --only 5.18`` without ``--out`` writes ``runs/report_only_5.18/``, never ``docs/report/``.

    Run from a copy of the project's layout (``config`` linked, ``docs/report`` copied) in ``tmp_path``, so
    that the default directories are those of a checkout while nothing of the real one can be touched; the
    real ``docs/report`` is checked too.
    """
    os.symlink(os.path.join(ROOT, "config"), tmp_path / "config")
    shutil.copytree(os.path.dirname(COMMITTED), tmp_path / "docs" / "report")
    real = os.path.dirname(COMMITTED)
    before, real_before = _fingerprint(str(tmp_path / "docs" / "report")), _fingerprint(real)
    monkeypatch.chdir(tmp_path)
    assert main(["report", "--only", "5.18"]) == 0
    assert _fingerprint(str(tmp_path / "docs" / "report")) == before
    assert _fingerprint(real) == real_before
    out = tmp_path / "runs" / "report_only_5.18"
    text = (out / "README.md").read_text(encoding="utf-8")
    assert "Partial report" in text and "### Table 5.18: " in text
    assert (out / "fig_table_5_18.png").stat().st_size > 10_000
    assert f"wrote {os.path.join('runs', 'report_only_5.18', 'README.md')}" in capsys.readouterr().err
    # Only the full report goes to docs/report by default; --out still names any directory, that one included.
    assert report_dir(DEFAULT_OUT, None) == "docs/report" and report_dir(DEFAULT_OUT, ["5.9", "wins"]) == \
        os.path.join("runs", "report_only_5.9_wins") and report_dir(None, ["5.9"]) is None
    assert main(["report", "--only", "5.18", "--no-figures", "--out", str(tmp_path / "docs" / "report")]) == 0
    assert "Partial report" in (tmp_path / "docs" / "report" / "README.md").read_text(encoding="utf-8")


def test_plan_sections_are_unique_and_cover_the_thesis() -> None:
    plan = Plan()
    assert len(plan.ids) == len(set(plan.ids))
    assert set(THESIS_TABLES) <= set(plan.ids)
    # Every case key used by a section exists.
    for case in plan.cases_for(plan.sections):
        assert case.key in plan.cases


def test_a_case_that_cannot_run_says_why() -> None:
    doc = {"plant": {"airspeed": 6.0}, "duration": 1.0, "controllers": {"mpc": {"type": "volterra_mpc",
           "kernels": "config/kernels/missing.npz"}}, "active": "mpc"}
    res = run_case(Case("bad", "doc", doc=doc))
    assert not res.ok and "missing.npz" in res.error
    lines = table_markdown(Section("x", "x", "5", [Row("r", "cfg", 0.5, 1.0, "bad")]), {"bad": res})
    assert "not computed" in lines[-1] and "cannot be computed: " in lines[-1] and "missing.npz" in lines[-1]


def test_thesis_mpc_tables_are_data_only() -> None:
    """``volterra_mpc/tables.py`` imports nothing of the project: the report runs its rows, not the tables."""
    tree = ast.parse(open(tables.__file__, encoding="utf-8").read())
    imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
    imported |= {node.module or "" for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    project = {"aeroelastic_control", "aeroelastic_sim", "lqr_baseline", "volterra_mpc"}
    assert not {name for name in imported if name.split(".")[0] in project}
    doc = tables.row("5.9:dTD1").scenario_dict("files")
    assert doc["controllers"]["mpc"]["kernels"] == os.path.join("config", "kernels", "u6_order1.npz")


# --------------------------------------------------------------------------- the tuned columns
def test_best_columns_are_the_shipped_tune_studies_best_trials() -> None:
    """"our best MPC" and "best LQR (tuned)" run the shipped `aeroelastic tune` studies' best.yaml
    (config/tuning/results/<study>/), and the report names each study's command. Each LQR run (0.1 s) is checked
    against its study: its pitch RMSE over the space's limit is the study's best value (the objective,
    ratio_to_limit), and every study's best is within the acceptance's 1.01x of the physical limit, and not below
    it (the limit is what whole-run optimal control of the exact plant achieves; the spaces' ``limit_deg`` is it
    to its printed digits, 0.1 % at most: hence 0.999)."""
    plan = Plan()
    text = _committed()
    for name, studies in plan.tuned.items():
        for key, study in zip((f"best:{name}", f"best_lqr:{name}"), studies):
            assert study.stale is None and plan.cases[key].doc == study.document() and study.command in text
            assert study.name.endswith(name) and 0.999 <= study.record["best"]["value"] <= 1.01, study.record["best"]
            for dotted, value in study.best_params.items():  # best.yaml holds the best trial's values
                node = plan.cases[key].doc
                for part in dotted.split("."):
                    node = node[part]
                assert node == value, (study.name, dotted)
        lqr = studies[1]
        res = run_case(plan.cases[f"best_lqr:{name}"])
        assert res.pitch_rmse_deg / lqr.record["limits_deg"]["s0"] == pytest.approx(lqr.record["best"]["value"],
                                                                                   rel=1e-12)


@pytest.mark.parametrize("edit", ["best.yaml", "space digest"])
def test_a_stale_tune_result_stops_the_report_in_one_line(tmp_path, monkeypatch, capsys, edit) -> None:
    """A shipped study whose best.yaml was edited, or whose space file is not the one of the study (its digest
    differs), is refused with one line naming the study and the command that runs it again, before any case
    runs; sections that do not use it still run."""
    copy = tmp_path / "results"
    shutil.copytree(os.path.join(ROOT, tune_record.SHIPPED_RESULTS), copy)
    study = copy / "lqr_u12p5_tracking"
    if edit == "best.yaml":
        with open(study / "best.yaml", "a", encoding="utf-8") as fh:
            fh.write("# edited by hand\n")
    else:
        record = yaml.safe_load((study / "result.yaml").read_text(encoding="utf-8"))
        record["space_sha256"] = "0" * 64
        (study / "result.yaml").write_text(yaml.safe_dump(record), encoding="utf-8")
    monkeypatch.setattr(tune_record, "SHIPPED_RESULTS", str(copy))
    plan = Plan()
    with pytest.raises(ConfigError) as exc:
        plan.cases_for(plan.select(["beyond"]))
    message = str(exc.value)
    assert "\n" not in message and "lqr_u12p5_tracking/result.yaml: stale: " in message, message
    assert ("best.yaml" if edit == "best.yaml" else "config/tuning/lqr_u12p5_tracking.yaml") in message
    assert "run the study again: aeroelastic tune config/scenarios/u12p5_tracking_thesis.yaml" in message
    assert plan.cases_for(plan.select(["5.20"]))  # the thesis's tables do not need the studies
    assert main(["report", "--only", "beyond", "--no-figures", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "stale" in err and not (tmp_path / "r").exists()
