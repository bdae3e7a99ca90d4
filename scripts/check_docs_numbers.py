"""Every measured number of the README and of the docs pages comes from a command named next to it.

The one place of the rule (``test/test_readme_numbers.py`` and ``test/test_docs_numbers.py`` use it), and the
command that checks it in a clean copy::

    python scripts/check_docs_numbers.py [--timeout 600] [--pages docs/gust.md ...] [--out runs/docs_numbers]
    python scripts/check_docs_numbers.py --list [--kind measured] [--pages ...]

(``make check-docs``). The script clones the repository (its committed ``HEAD``) into a temporary folder, runs
every distinct deterministic command the pages name once there (``python -m aeroelastic_control.cli`` for
``aeroelastic``, the clone's package first on the path), with a time limit per command and its progress on
stderr, and checks every measured number of the blocks naming it. It writes a status table (page, command,
numbers checked, ok / mismatch / too slow / failed) to ``OUT/status.md`` and exits 1 when a number does not
match. ``--list`` runs nothing and clones nothing: it prints every block of this checkout with measured
numbers, its kind, its commit and the commands it names, then the count of each kind (``unnamed``: a block
that breaks the rule; it exits 1 when there is one).

**The rule.** A *measured* number has three or more decimals (``0.4445``, ``12.3703``); fewer decimals are a
case's inputs or rounded prose. A page is read as blocks (a fenced code block, a table, a paragraph). A block
holding measured numbers names, in a code span of its own or of its caption (the block just before it, ending
with ``:``), the command that prints them. The command decides how the block is checked (:func:`kind`):

* ``measured``: the block (or its caption) names a commit (``measured at 1a2b3c4``, a ``commit`` column; 7 to
  40 hex digits with a letter among them, so a longer prefix when the short one is all digits) *and* the
  command that measured it (``bench/...``, ``make test``, ``aeroelastic run SCENARIO --set ...``: a template is
  enough here, it says how). For a measurement of time (benchmarks, wall time, load), or a deterministic
  result kept as history (an older code state: "before this fix it was ..."); a deterministic number the
  current code prints names the command that prints it instead, and no commit. Not rerun: the commit says
  what it was measured on (``test/test_docs_numbers.py`` checks that the repository has it). A commit without
  a command fails, and so does a benchmark command (``bench/...``, ``make bench``, ``make test``) without a
  commit.
* ``report``: the full report (``aeroelastic report`` with at most ``--jobs``): checked against its committed
  output ``docs/report/README.md``, which ``test/test_report.py`` regenerates.
* ``run``: any other concrete command: run, and every measured number of the block must be printed by it
  digit for digit (or be a number it prints with more decimals, rounded: ``--json`` prints them all), or be in
  a text file it writes (a table row may instead be a row of such a file).
* ``pinned``: a file of the repository that holds the numbers, each of them in its text: a test that pins
  them (``test/test_model.py``: it fails when the code moves a digit), or the module or scenario whose
  inputs or defaults they are.
* a template (``aeroelastic limit SCENARIO [--set ...]``; a quoted value is no template), or a subcommand
  named alone that needs an argument (``aeroelastic limit``), is syntax, not a source of numbers.

The numbers inside a command's own code span are its inputs, not measured numbers.

The pages read are the README and docs/ but :data:`SKIPPED`. Time measurements inside a checked block (a measured number followed by ``ms``, ``us`` or ``s``, as the
demo's ``solve time`` line) vary from run to run: they are not compared when the block or the paragraph after
it says ``wall clock``.
"""

from __future__ import annotations

import argparse
import functools
import os
import re
import shlex
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable

ROOT = Path(__file__).resolve().parents[1]
REPORT = Path("docs/report/README.md")
MEASURED = re.compile(r"(?<![\w.])-?\d+\.\d{3,}(?![\d.])")
TIMED = re.compile(r"(?<![\w.])-?\d+\.\d{3,}(?=\s?(?:ms|us|µs|s)\b)")
CODE_SPAN = re.compile(r"`([^`]+)`")
COMMIT = re.compile(r"(?<![\w.])(?=[0-9a-f]*[a-f])(?=[0-9a-f]*\d)[0-9a-f]{7,40}(?![\w.])")
STARTS = ("aeroelastic ", "make ", "python -m ", "bench/", "scripts/", "test/test_")
BENCH = ("bench/", "make bench", "make test")
FILE = re.compile(r"[\w./-]+\.(?:py|yaml|yml|csv|json)")
QUOTED = re.compile(r"'[^']*'|\"[^\"]*\"")  # a quoted value (``--set 'plant.params={k_alpha: [2.256, 14.1]}'``)
TEMPLATE = re.compile(r"\[|\.\.\.|\b[A-Z]{2,}\b|\bU\b|\bN\b|<")
#: the lines of an output that are wall clock (``"median": 0.1887...`` of ``--json``'s solve times, ``wall_s``, the
#: ``solve time`` line): they move from run to run, so they confirm nothing (their roundings would by chance)
WALL_CLOCK = re.compile(r'^\s*(?:"(?:median|p99|max|wall_s\w*)":|wall_s\b|solve time\b).*$', re.M)
TEXT_SUFFIXES = {".md", ".csv", ".json", ".txt", ".yaml", ".yml"}


@dataclass
class Claim:
    """One block of a page with measured numbers: where, what it names, and how it is checked."""

    page: str
    line: int
    block: str
    commands: list[str]
    numbers: list[str]
    kind: str = ""
    #: every command the block or its caption names (benchmarks and templates too): what measured a
    #: ``measured`` block
    named: list[str] = field(default_factory=list)
    commit: str = ""
    problems: list[str] = field(default_factory=list)

    def where(self) -> str:
        return f"{self.page}:{self.line}"


def blocks(text: str) -> list[tuple[int, str]]:
    """A page as (first line number, text) blocks: fenced code, or runs of non-blank lines."""
    out: list[tuple[int, str]] = []
    lines = text.split("\n")
    i = 0
    while i < len(lines):
        if lines[i].startswith("```"):
            j = next((k for k in range(i + 1, len(lines)) if lines[k].startswith("```")), len(lines) - 1)
            out.append((i + 1, "\n".join(lines[i:j + 1])))
            i = j + 1
        elif lines[i].strip():
            j = i
            while j < len(lines) and lines[j].strip() and not lines[j].startswith("```"):
                j += 1
            out.append((i + 1, "\n".join(lines[i:j])))
            i = j
        else:
            i += 1
    return out


def normalise(span: str) -> str:
    """A command as the pages spell it, without ``.venv/bin/``, the environment settings before it
    (``OPENBLAS_NUM_THREADS=1``) and a ``python`` before a script path."""
    words = re.sub(r"^(?:[A-Z_][A-Z0-9_]*=\S* )+", "", " ".join(span.replace(".venv/bin/", "").split()))
    return re.sub(r"^python3? (?=(bench|scripts)/)", "", words)


def named_commands(block: str, caption: str, root: Path = ROOT) -> list[str]:
    """The commands a block names in its code spans or its caption's (a fenced block has none of its own), and
    the files of the repository it names (``volterra_mpc/adaptation.py``, a scenario): a number may be in one."""
    spans = [normalise(s) for s in ([] if block.startswith("```") else CODE_SPAN.findall(block))
             + CODE_SPAN.findall(caption)]
    return [c for c in spans if c.startswith(STARTS) or (FILE.fullmatch(c) and (root / c).is_file())]


@functools.lru_cache(maxsize=1)
def bare_names() -> frozenset[str]:
    """``aeroelastic limit``, ``aeroelastic tune``...: a subcommand named alone whose parser requires an argument
    (a scenario, ``--airspeed``) names the command; it is no command that runs (read from the CLI's parser)."""
    sys.path.insert(0, str(ROOT))
    from aeroelastic_control.cli.main import build_parser

    action = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return frozenset(f"aeroelastic {name}" for name, sub in action.choices.items()
                     if any(a.required for a in sub._actions))


def kind(command: str) -> str:
    """``bench``, ``report``, ``pinned``, ``template`` or ``run`` (see the module's docstring)."""
    if command.startswith(BENCH):
        return "bench"
    if FILE.fullmatch(command):
        return "pinned"
    if TEMPLATE.search(QUOTED.sub("''", command.split(" ", 1)[-1])) or command in bare_names():
        return "template"
    if re.fullmatch(r"aeroelastic report( --jobs \d+)?", command):
        return "report"
    return "run"


def is_wall_clock(*texts: str) -> bool:
    return any("wall clock" in t for t in texts)


def classify(claim: Claim, commit: object, root: Path) -> None:
    """Set a claim's kind (``measured``, ``run``, ``file``) and keep the commands that check it, or record its
    problem."""
    kinds = {kind(c) for c in claim.commands}
    claim.named = [c for c in claim.commands if c.startswith(STARTS)]
    claim.commands = [c for c in claim.commands if kind(c) in ("run", "report", "pinned")]
    if commit and not claim.named:
        claim.problems.append(f"measured at a commit ({commit}) but names no command that measured it (in the "
                              "block or its caption: `bench/...`, `make test`, `aeroelastic ...`); a number "
                              "the current code prints names that command instead of the commit")
    elif commit:
        claim.kind = "measured"
    elif "bench" in kinds:
        claim.problems.append("a measurement (bench/..., make bench/test) without the commit it was measured at")
    elif "run" in kinds:
        claim.kind = "run"
    elif "report" in kinds or ("pinned" in kinds and not check_claim(claim, {}.__getitem__, root)):
        claim.kind = "file"
    else:
        claim.problems.append(f"measured numbers {claim.numbers[:4]} but no command that prints them (or file "
                              f"that holds them) is named next to them (named: {claim.commands or 'none'})")


def claims(page: str, text: str, root: Path = ROOT) -> list[Claim]:
    """Every block of a page with a measured number, classified; a block that breaks the rule carries its
    problem (page:line, the numbers, what it names)."""
    out = []
    found = blocks(text)
    for n, (line, block) in enumerate(found):
        caption = found[n - 1][1] if n and found[n - 1][1].rstrip().endswith(":") else ""
        after = found[n + 1][1] if n + 1 < len(found) else ""
        timed = set(TIMED.findall(block)) if is_wall_clock(block, caption, after) else set()
        # a command's own numbers (``--set plant.params.k_alpha=...``) are its inputs, not results
        text = block if block.startswith("```") else CODE_SPAN.sub(
            lambda m: "``" if normalise(m.group(1)).startswith(STARTS) else m.group(0), block)
        numbers = [x for x in MEASURED.findall(text) if x not in timed]
        if not numbers:
            continue
        found_commit = COMMIT.search(block) or COMMIT.search(caption)
        claim = Claim(page, line, block, named_commands(block, caption, root), numbers,
                      commit=found_commit.group(0) if found_commit else "")
        classify(claim, claim.commit, root)
        out.append(claim)
    return out


def rounded(printed: set[str]) -> set[str]:
    """The numbers printed and each of them rounded to three or more decimals (``--json`` prints
    0.07932225782219032; a page gives 0.0793): a rounding of what the command printed, not a neighbour of it."""
    out = set(printed)
    for x in printed:
        decimals = len(x.split(".")[1])
        out |= {f"{float(x):.{k}f}" for k in range(3, min(decimals, 8))}
    return out


def unconfirmed(block: str, numbers: Iterable[str], outputs: list[str], files: list[str]) -> list[str]:
    """The numbers (or table rows) of a block that none of its commands' outputs or files confirms: a table
    row holding a measured number is confirmed as a row of a file, or number by number."""
    wanted = set(numbers)
    printed = rounded({x for out in outputs for x in MEASURED.findall(WALL_CLOCK.sub("", out))}
                      | {x for f in files for x in MEASURED.findall(f)})
    file_lines = {line.strip() for f in files for line in f.splitlines()}
    bad = []
    for row in block.split("\n"):
        missing = [x for x in MEASURED.findall(row) if x in wanted and x not in printed]
        if row.startswith("|") and MEASURED.search(row) and files and missing:
            if row.strip() not in file_lines:
                bad.append(f"table row not in the file: {row.strip()}")
            continue
        bad += missing
    return bad


def check_claim(claim: Claim, output_of: Callable[[str], tuple[str, list[str]]], root: Path = ROOT) -> list[str]:
    """The problems of one claim, its commands run through ``output_of`` (command -> stdout, texts of the
    files it wrote); the report is read as committed."""
    if claim.problems or claim.kind == "measured":
        return claim.problems
    outputs, files = [], []
    for command in claim.commands:
        if kind(command) in ("report", "pinned"):
            files.append((root / (REPORT if kind(command) == "report" else command)).read_text(encoding="utf-8"))
        else:
            out, written = output_of(command)
            outputs.append(out)
            files += written
    bad = unconfirmed(claim.block, claim.numbers, outputs, files)
    return [f"({', '.join(claim.commands)}): " + "; ".join(bad)] if bad else []


#: Pages not read: the report itself (``test/test_report.py`` checks it) and the probe table, which the
#: coordinator writes from the helpers' reports (its numbers are the tests' it names).
SKIPPED = (REPORT, Path("docs/probes.md"))


def pages(root: Path = ROOT) -> list[Path]:
    """The README and every docs page but :data:`SKIPPED`."""
    docs = sorted(p for p in (root / "docs").rglob("*.md") if p.relative_to(root) not in SKIPPED)
    return [root / "README.md", *docs]


def page_claims(root: Path = ROOT, selected: Iterable[Path] | None = None) -> list[Claim]:
    return [c for p in (selected or pages(root))
            for c in claims(p.relative_to(root).as_posix(), p.read_text(encoding="utf-8"), root)]


# ---------------------------------------------------------------------------------------------- running


def argv(command: str) -> list[str]:
    """The process of a command: ``aeroelastic`` through ``python -m aeroelastic_control.cli``."""
    words = shlex.split(command)
    if words[0] == "aeroelastic":
        return [sys.executable, "-m", "aeroelastic_control.cli", *words[1:]]
    if words[0] == "python":
        return [sys.executable, *words[1:]]
    if words[0].endswith(".py"):
        return [sys.executable, *words]
    return words


def _snapshot(root: Path) -> dict[Path, float]:
    return {p: p.stat().st_mtime for p in root.rglob("*")
            if p.is_file() and ".git" not in p.parts and p.suffix in TEXT_SUFFIXES}


def run_command(command: str, cwd: Path, timeout: float) -> tuple[str, list[str], float]:
    """Run one command in ``cwd`` (its package first on the path); (stdout, texts of the text files it wrote
    or changed, seconds). Raises ``subprocess.TimeoutExpired`` or ``RuntimeError`` (exit status)."""
    before = _snapshot(cwd)
    env = dict(os.environ, PYTHONPATH=str(cwd), MPLBACKEND="Agg")
    start = time.monotonic()
    # its own process group: a command past its time is stopped with the workers it started
    proc = subprocess.Popen(argv(command), cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, start_new_session=True)
    try:
        stdout, stderr = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        raise
    seconds = time.monotonic() - start
    if proc.returncode != 0:
        raise RuntimeError(f"exit {proc.returncode}: {stderr.strip()[-300:]}")
    written = [p.read_text(encoding="utf-8", errors="replace") for p, m in _snapshot(cwd).items()
               if before.get(p) != m and p.stat().st_size < 5_000_000]
    return stdout + stderr, written, seconds


def clean_copy(into: Path) -> Path:
    """A clone of the repository's committed HEAD (its working-tree changes are not in it)."""
    subprocess.run(["git", "clone", "--quiet", "--no-hardlinks", str(ROOT), str(into)], check=True)
    return into


def check_all(root: Path, found: list[Claim], timeout: float) -> list[tuple[str, str, int, str]]:
    """Run every distinct command of ``found`` once in ``root``; (page, command, numbers, status) rows."""
    commands = sorted({c for claim in found if claim.kind == "run" for c in claim.commands if kind(c) == "run"})
    results: dict[str, tuple[str, list[str]] | str] = {}
    took: dict[str, float] = {}
    for i, command in enumerate(commands, 1):
        print(f"[{i}/{len(commands)}] {command} ...", file=sys.stderr, flush=True)
        try:
            out, written, seconds = run_command(command, root, timeout)
            results[command] = (out, written)
            took[command] = seconds
            print(f"    {seconds:.0f} s", file=sys.stderr, flush=True)
        except subprocess.TimeoutExpired:
            results[command] = f"too slow (> {timeout:.0f} s)"
        except RuntimeError as exc:
            results[command] = f"failed ({exc})"
    rows = []
    for claim in found:
        if claim.problems:
            rows.append((claim.where(), ", ".join(claim.commands) or "-", len(claim.numbers),
                         "unnamed: " + "; ".join(claim.problems)))
            continue
        if claim.kind == "measured":
            rows.append((claim.where(), ", ".join(claim.named), len(claim.numbers),
                         f"measured at {claim.commit}, not rerun"))
            continue
        failed = [r for c in claim.commands if isinstance(r := results.get(c), str)]
        if failed:
            rows.append((claim.where(), ", ".join(claim.commands), len(claim.numbers), failed[0]))
            continue
        bad = check_claim(claim, lambda c: results[c], root)  # type: ignore[arg-type,return-value]
        seconds = sum(took.get(c, 0.0) for c in claim.commands)
        rows.append((claim.where(), ", ".join(claim.commands), len(claim.numbers),
                     (f"ok ({seconds:.0f} s)" if not bad else "mismatch: " + "; ".join(bad))))
    return rows


def table(rows: list[tuple[str, str, int, str]]) -> str:
    lines = ["| page | command | numbers | status |", "|---|---|---:|---|"]
    lines += [f"| {p} | `{c}` | {n} | {s.replace('|', '/')} |" for p, c, n, s in rows]
    return "\n".join(lines) + "\n"


def listing(found: list[Claim], only: str | None = None) -> str:
    """The blocks (of kind ``only``, or all) as a table: where, kind, numbers, commit, commands named; and the
    count of each kind (``unnamed``: a block that breaks the rule)."""
    def kind_of(claim: Claim) -> str:
        return "unnamed" if claim.problems else claim.kind

    lines = ["| block | kind | numbers | commit | named |", "|---|---|---:|---|---|"]
    lines += [f"| {c.where()} | {kind_of(c)} | {len(c.numbers)} | {c.commit or '-'} | "
              + (", ".join(f"`{x}`" for x in c.named) or "-") + " |"
              for c in found if only in (None, kind_of(c))]
    counts: dict[str, int] = {}
    for c in found:
        counts[kind_of(c)] = counts.get(kind_of(c), 0) + 1
    return "\n".join(lines) + "\n\n" + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())) + "\n"


def main(args: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    p.add_argument("--timeout", type=float, default=600.0, help="seconds per command (default 600)")
    p.add_argument("--pages", nargs="*", type=Path, help="only these pages (default: the README and docs/)")
    p.add_argument("--out", type=Path, default=Path("runs/docs_numbers"), help="where status.md goes")
    p.add_argument("--list", action="store_true", help="list the blocks and their kinds in this checkout; run nothing")
    p.add_argument("--kind", choices=("measured", "run", "file", "unnamed"), help="with --list: only this kind")
    opts = p.parse_args(args)
    if opts.list:
        selected = [q.resolve() for q in opts.pages] if opts.pages else None
        found = page_claims(ROOT, selected)
        sys.stdout.write(listing(found, opts.kind))
        return 1 if any(c.problems for c in found) else 0
    with tempfile.TemporaryDirectory(prefix="docs_numbers_") as tmp:
        root = clean_copy(Path(tmp) / "clone")
        selected = [root / (q.resolve().relative_to(ROOT)) for q in opts.pages] if opts.pages else None
        rows = check_all(root, page_claims(root, selected), opts.timeout)
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True,
                              text=True).stdout.strip()
    opts.out.mkdir(parents=True, exist_ok=True)
    text = f"Clean copy at {head}, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}\n\n" + table(rows)
    (opts.out / "status.md").write_text(text, encoding="utf-8")
    sys.stdout.write(text)
    return 0 if all(s.startswith(("ok", "measured at ")) for *_, s in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
