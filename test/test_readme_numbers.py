"""Every measured number of the README comes from a command named next to it, and says what that command says.

The rule and the checker are ``scripts/check_docs_numbers.py`` (one place for the README and the docs pages,
``test/test_docs_numbers.py``): a *measured* number has three or more decimals; a block holding one names, in
a code span of its own or of its caption, the command that prints it. The README's commands are cheap and
deterministic (:data:`RUN`): they are run here, through ``python -m aeroelastic_control.cli`` (the
``aeroelastic`` console script's module), and every measured number of the block must be printed by one of
them, digit for digit. The report (``aeroelastic report --jobs 2``), which takes minutes, is checked against
its committed output ``docs/report/README.md`` (every table row of the block is a row of it, or each of its
numbers is printed there); ``test/test_report.py`` in turn regenerates that file's numbers and fails when a
digit moves, so the chain reaches the code. The demo's ``solve time`` line is wall clock, and the README says
so beside it: the checker's rule leaves such time measurements out.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import check_docs_numbers as numbers  # noqa: E402  (scripts/ is not a package)

README = ROOT / "README.md"

#: The commands the README names, all run here; the key is the README's spelling (without ``.venv/bin/``).
RUN = (
    "aeroelastic run config/scenarios/demo_switch.yaml --in-process",
    "aeroelastic modes --airspeed 12.5",
    "aeroelastic flutter",
)
REPORT = "aeroelastic report --jobs 2"

_cache: dict[str, tuple[str, list[str]]] = {}


def output_of(command: str) -> tuple[str, list[str]]:
    """What a command prints (run once in the checkout, cached), and no files."""
    if command not in _cache:
        out, _, _ = numbers.run_command(command, ROOT, timeout=300)
        _cache[command] = (out, [])
    return _cache[command]


def check(text: str, run=output_of) -> list[str]:
    problems = []
    for claim in numbers.claims("README.md", text):
        problems += [f"README line {claim.line} {p}" for p in numbers.check_claim(claim, run)]
    return problems


def test_every_readme_number_is_what_its_command_prints() -> None:
    problems = check(README.read_text(encoding="utf-8"))
    assert not problems, "\n".join(problems)


def test_the_readme_names_the_cheap_commands_and_the_report() -> None:
    """The check above is not empty: the README's demo, plant and headline numbers are among its claims, and
    every command it names is one of these (a new one must be cheap enough to run here, or be the report)."""
    named = {c for claim in numbers.claims("README.md", README.read_text(encoding="utf-8")) for c in claim.commands
             if numbers.kind(c) != "pinned"}
    assert named == set(RUN) | {REPORT}


def test_the_check_catches_a_moved_digit_an_unnamed_command_and_a_stale_row() -> None:
    outputs = {"aeroelastic flutter": ("flutter speed     12.3703 m/s\nfrequency         2.2179 Hz\n", [])}
    good = "Flutter (`aeroelastic flutter`): 12.3703 m/s at 2.2179 Hz.\n"
    assert check(good, outputs.__getitem__) == []
    assert check(good.replace("12.3703", "12.3704"), outputs.__getitem__) == [
        "README line 1 (aeroelastic flutter): 12.3704"]
    assert "no command that prints them" in check("Flutter at 12.3703 m/s (`git log`).\n", outputs.__getitem__)[0]
    report = (ROOT / "docs" / "report" / "README.md").read_text(encoding="utf-8")
    row = next(line for line in report.splitlines() if line.startswith("| 6 m/s regulator |"))
    table = f"From `{REPORT}`:\n\n| case | x |\n|---|---|\n" + row + "\n"
    assert check(table, outputs.__getitem__) == []
    bad = row.replace("0.526", "0.5269")
    assert "0.5269" not in report
    assert check(table.replace(row, bad), outputs.__getitem__)[0].startswith(
        f"README line 3 ({REPORT}): table row not in the file")
    fenced = "Prints (`aeroelastic flutter`):\n\n```\nflutter speed 12.3703\nsolve time 0.291 ms\n```\n\nwall clock.\n"
    assert check(fenced, outputs.__getitem__) == []
    with pytest.raises(KeyError):  # without "wall clock" next to it the time is a number to check
        check(fenced.replace("wall clock", "timed"), {}.__getitem__)
