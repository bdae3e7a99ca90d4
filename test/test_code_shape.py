"""The shape of the code, checked by walking every module (ast): no function over 80 lines, no module over 600.

Long functions and god-modules are where changes go wrong; the limits hold for the four packages (tests
are not in them). A function that is a data table may be listed in :data:`EXCEPTIONS` with the reason;
the list is checked too, so that an entry cannot outlive its reason.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("aeroelastic_control", "aeroelastic_sim", "lqr_baseline", "volterra_mpc")
MAX_FUNCTION_LINES = 80
MAX_MODULE_LINES = 600

#: ``"package/module.py:Qualified.name"`` -> why it may be longer than :data:`MAX_FUNCTION_LINES`
#: (data tables only).
EXCEPTIONS: dict[str, str] = {}


def modules() -> list[Path]:
    return sorted(path for pkg in PACKAGES for path in (ROOT / pkg).rglob("*.py"))


def functions(path: Path) -> list[tuple[str, int, int]]:
    """``(qualified name, first line, length in lines)`` of every function and method of a module, nested
    ones included (the ``def`` line to the last line of the body, docstring included, decorators not)."""
    found: list[tuple[str, int, int]] = []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = f"{prefix}{child.name}"
                found.append((name, child.lineno, child.end_lineno - child.lineno + 1))
                visit(child, f"{name}.")
            elif isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.")
            else:
                visit(child, prefix)

    visit(ast.parse(path.read_text(encoding="utf-8")), "")
    return found


def _key(path: Path, name: str) -> str:
    return f"{path.relative_to(ROOT).as_posix()}:{name}"


def test_no_function_is_longer_than_80_lines() -> None:
    long = [f"{_key(path, name)} (line {line}): {length} lines"
            for path in modules() for name, line, length in functions(path)
            if length > MAX_FUNCTION_LINES and _key(path, name) not in EXCEPTIONS]
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines (split them into named steps):\n" + "\n".join(long)


def test_no_module_is_longer_than_600_lines() -> None:
    long = [f"{path.relative_to(ROOT).as_posix()}: {n} lines" for path in modules()
            if (n := len(path.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES]
    assert not long, f"modules over {MAX_MODULE_LINES} lines (split them by role):\n" + "\n".join(long)


def test_every_exception_is_still_needed() -> None:
    lengths = {_key(path, name): length for path in modules() for name, _, length in functions(path)}
    stale = [key for key in EXCEPTIONS if lengths.get(key, 0) <= MAX_FUNCTION_LINES]
    assert not stale, f"listed in EXCEPTIONS but gone or no longer over {MAX_FUNCTION_LINES} lines: {stale}"
    assert all(reason.strip() for reason in EXCEPTIONS.values())


def test_the_walk_finds_nested_functions_and_methods(tmp_path: Path) -> None:
    source = tmp_path / "sample.py"
    body = "\n".join(f"        x{i} = {i}" for i in range(80))
    source.write_text(f"class A:\n    def method(self):\n        def inner():\n            pass\n{body}\n"
                      "def short():\n    return 1\n", encoding="utf-8")
    assert functions(source) == [("A.method", 2, 83), ("A.method.inner", 3, 2), ("short", 85, 2)]
