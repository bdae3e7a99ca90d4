"""Every measured number of the docs pages names where it comes from, and the cheap sources are checked here.

The rule is ``scripts/check_docs_numbers.py``'s (its docstring): a block holding a number with three or more
decimals names the command that prints it, the file that holds it (the committed report, a test that pins it,
the module whose default it is), or the commit it was measured at (benchmarks, wall time, load, and results
kept as history). Here, in the suite: the rule on every page (fast, nothing run); the blocks checked against
files (the report as committed, the tests and modules named); the commits named exist; and the cheap
deterministic commands (:data:`CHEAP`, each under ~20 s) run in this checkout, their numbers compared digit
for digit. The long commands (the envelope, tuning studies, report sections) are run by ``make check-docs``
in a clean copy; docs/reproduction.md records its last run.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import check_docs_numbers as numbers  # noqa: E402  (scripts/ is not a package)

DOCS = [p for p in numbers.pages() if p.name != "README.md" or p.parent != ROOT]
CLAIMS = numbers.page_claims(ROOT, DOCS)

#: Deterministic commands named on the docs pages that take under ~20 s each: run here (the demo's run, which
#: the README's test runs, is left to ``make check-docs``).
CHEAP = (
    "aeroelastic flutter --aerodynamics quasi_steady",
    "aeroelastic flutter --aerodynamics wagner",
    "aeroelastic flutter --aerodynamics theodorsen",
    "aeroelastic modes --airspeed 12.5",
    "aeroelastic limit config/scenarios/u18_rate100_regulator.yaml",
)
_outputs: dict[str, tuple[str, list[str]]] = {}


def output_of(command: str) -> tuple[str, list[str]]:
    """What a cheap command prints, and the text files it writes (run once in this checkout, cached)."""
    if command not in _outputs:
        out, written, _ = numbers.run_command(command, ROOT, timeout=180)
        _outputs[command] = (out, written)
    return _outputs[command]


def test_every_measured_number_of_the_docs_names_its_source() -> None:
    problems = [f"{c.where()}: {'; '.join(c.problems)}\n    block: {c.block.splitlines()[0][:110]}" for c in CLAIMS
                if c.problems]
    assert not problems, "\n".join(problems)


def test_the_numbers_from_files_are_in_them() -> None:
    """The report as committed (``test/test_report.py`` regenerates it), and the tests and modules named."""
    bad = [f"{c.where()} {p}" for c in CLAIMS if c.kind == "file" for p in numbers.check_claim(c, {}.__getitem__)]
    assert not bad, "\n".join(bad)
    assert sum(c.kind == "file" for c in CLAIMS) > 20


def test_the_commits_named_exist() -> None:
    shallow = subprocess.run(["git", "rev-parse", "--is-shallow-repository"], cwd=ROOT, capture_output=True, text=True)
    if shallow.returncode != 0 or shallow.stdout.strip() != "false":
        pytest.skip("not a git checkout with its whole history")
    named = {m for c in CLAIMS if c.kind == "measured" for m in numbers.COMMIT.findall(c.block)}
    named |= {m for p in DOCS for m in numbers.COMMIT.findall(p.read_text(encoding="utf-8"))
              if f"at `{m}`" in p.read_text(encoding="utf-8")}
    missing = [h for h in sorted(named) if subprocess.run(["git", "cat-file", "-e", f"{h}^{{commit}}"], cwd=ROOT,
                                                         capture_output=True).returncode != 0]
    assert not missing, f"commits named as 'measured at' that this repository does not have: {missing}"


def test_the_cheap_commands_print_the_numbers_of_their_blocks() -> None:
    """Every block whose commands are all cheap: each measured number printed by one of them, digit for digit."""
    def runs(claim: numbers.Claim) -> set[str]:
        return {command for command in claim.commands if numbers.kind(command) == "run"}

    mine = [c for c in CLAIMS if c.kind == "run" and runs(c) <= set(CHEAP)]
    named = {command for c in mine for command in runs(c)}
    assert named == set(CHEAP), f"named by no docs block any more (drop from CHEAP): {sorted(set(CHEAP) - named)}"
    bad = [f"{c.where()} {p}" for c in mine for p in numbers.check_claim(c, output_of)]
    assert not bad, "\n".join(bad)


def test_the_rule_catches_a_benchmark_without_its_commit_a_template_and_a_moved_digit() -> None:
    page = "Solve (`bench/bench_mpc.py`): 0.291 ms.\n"
    assert "without the commit" in numbers.claims("x.md", page)[0].problems[0]
    assert numbers.claims("x.md", page.replace(":", " at `1a2b3c4`:"))[0].kind == "measured"
    template = numbers.claims("x.md", "The limit (`aeroelastic limit SCENARIO [--json]`) is 0.5290 deg.\n")
    assert "no command that prints them" in template[0].problems[0]
    pinned = numbers.claims("x.md", "Eigenvalues -2.062 ± 16.367i (`test/test_model.py`).\n")[0]
    assert pinned.kind == "file" and numbers.check_claim(pinned, {}.__getitem__) == []
    moved = numbers.claims("x.md", "Eigenvalues -2.0621 ± 16.3671i (`test/test_model.py`).\n")[0]
    assert moved.problems, "a number the named file does not hold is not confirmed by it"
    run = numbers.claims("x.md", "Flutter (`aeroelastic flutter`): 12.3704 m/s.\n")[0]
    assert numbers.check_claim(run, lambda _: ("flutter speed 12.3703 m/s\n", [])) == ["(aeroelastic flutter): 12.3704"]
    timed = "Prints (`aeroelastic flutter`):\n\n```\nspeed 12.3703\nsolve 0.291 ms\n```\n\nwall clock.\n"
    assert numbers.claims("x.md", timed)[0].numbers == ["12.3703"]


def test_a_measurement_at_a_commit_names_the_command_that_measured_it() -> None:
    """A bare commit is no source: the block (or its caption) also names the command (a template will do)."""
    bare = numbers.claims("x.md", "The RMSE was 0.5478 deg (measured at `9f60aed`, not rerun).\n")[0]
    assert bare.kind == "" and "names no command that measured it" in bare.problems[0]
    assert "9f60aed" in bare.problems[0]
    named = "The RMSE was 0.5478 deg (measured at `9f60aed` with `aeroelastic run SCENARIO --set active=NAME`).\n"
    assert numbers.claims("x.md", named)[0].kind == "measured"
    caption = "Measured at `9f60aed` with `bench/bench_mpc.py --edge`:\n\n| case | ms |\n|---|---|\n| a | 0.291 |\n"
    claim = numbers.claims("x.md", caption)[0]
    assert claim.kind == "measured" and claim.named == ["bench/bench_mpc.py --edge"]
    env = "Measured at `9f60aed`: `OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/bench_peers.py` 0.114 ms.\n"
    assert numbers.claims("x.md", env)[0].named == ["bench/bench_peers.py"]


def test_a_rounded_number_of_a_json_output_is_confirmed_and_a_neighbour_is_not() -> None:
    run = numbers.claims("x.md", "Gust (`aeroelastic run a.yaml --json`): 0.0793 deg, peak 0.3103 deg.\n")[0]
    printed = ('{"pitch_rmse_deg": 0.07932225782219032, "peak_pitch_deg": 0.3103392111670657}', [])
    assert numbers.check_claim(run, lambda _: printed) == []
    moved = numbers.claims("x.md", "Gust (`aeroelastic run a.yaml --json`): 0.0794 deg, peak 0.3103 deg.\n")[0]
    assert numbers.check_claim(moved, lambda _: printed) == ["(aeroelastic run a.yaml --json): 0.0794"]
    timed = ('{"pitch_rmse_deg": 0.07932225782219032, "solve_time_ms": {\n  "median": 0.31032\n}}', [])
    assert numbers.check_claim(run, lambda _: timed) == ["(aeroelastic run a.yaml --json): 0.3103"], \
        "a wall-clock line of the output (a solve time) confirms nothing"


def test_templates_a_quoted_value_is_none_a_bare_subcommand_is_and_a_commands_numbers_are_inputs() -> None:
    command = "aeroelastic run a.yaml --set 'plant.params={k_alpha: [2.256, 14.1]}' --json"
    assert numbers.kind(command) == "run"
    assert numbers.kind("aeroelastic limit SCENARIO [--json]") == "template"
    # a subcommand named alone is a command only if its parser needs no argument (the CLI's own parser says)
    assert numbers.kind("aeroelastic limit") == numbers.kind("aeroelastic tune") == "template"
    assert numbers.kind("aeroelastic flutter") == "run" and numbers.kind("aeroelastic report") == "report"
    claim = numbers.claims("x.md", f"Tracking (`{command}`): 0.130 deg.\n")[0]
    assert claim.kind == "run" and claim.numbers == ["0.130"]


def test_the_listing_gives_every_block_its_kind_and_the_counts(capsys: pytest.CaptureFixture[str]) -> None:
    assert numbers.main(["--list", "--kind", "measured"]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith(("| docs/", "| README"))]
    measured = [c for c in numbers.page_claims() if c.kind == "measured"]
    assert len(rows) == len(measured) > 0
    assert all("| measured |" in row and row.split(" | ")[3] != "-" for row in rows), "every one names a commit"
    listing = numbers.listing(CLAIMS)
    assert f"measured {len(measured)}" in listing and f"run {sum(c.kind == 'run' for c in CLAIMS)}" in listing
