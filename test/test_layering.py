"""The layering of the package, checked by walking every module's imports (ast), so that it cannot rot.

Layers, bottom to top; a module may import its own layer and the ones below, never one above:

0. the base, ``aeroelastic_control.core``: errors, validation, paths, the time base, run status, the
   controller protocol, the actuator, safe YAML, the controller registry. Imports nothing else of the
   project. (The registry names factories as ``"module:attr"`` strings; strings are not imports.)
1. the plant: ``aeroelastic_sim.model``, ``simulator``, ``metrics``.
2. the numeric cores: the LQR design, settings and law; the Volterra basis, kernels, identification,
   predictor, optimiser, prediction models, settings, conditioning checks and controller; the pure cores
   of the mux, the controller node's standby ordering, the open-loop controller and the simulator's
   stepping. A layer-2 module imports layer 2 only from its own package (the LQR and the MPC do not know
   each other).
3. the top: scenarios, runners, ROS adapters (nodes), bags, analysis, report, command line.

Every module of the four packages must be classified (:data:`LAYERS`, :data:`TOP`): a new module is
placed deliberately, not by default. Layers 0-2 import no ROS at all (no rclpy, no message packages),
function-local imports included. Function-local imports count for the layering too: a cycle hidden in a
function is still a cycle.

Function-local imports (inside a function or class body) are the exception, and each one says why. The rule
(:func:`local_import_problem`):

* Every function-local import carries a one-line reason: a comment on its line, or on the line just above
  it (or above the run of imports it belongs to). ``noqa``/``type:``/``pragma`` comments are not reasons.
* And it is one of:

  - an optional dependency (:data:`OPTIONAL`: matplotlib, ROS packages, mcap, rosbags, dask, pyarrow, nfoursid, pandas, pysindy,
    sysidentpy, optuna, ament_index_python): the package works without it until the function runs (offline analysis without
    ROS, no figure without matplotlib);
  - a project module that pulls one of those in when imported (its module-level imports reach one):
    the same reason, one step removed;
  - a project module whose module-level imports reach the importing module: a cycle, broken on purpose;
  - any project module imported by a command-line module (:data:`COMMAND_LINE`): a subcommand loads
    only what it runs, so that ``--help`` and every other subcommand stay fast;
  - a heavy subpackage of a required dependency (:data:`HEAVY`: scipy.signal, scipy.integrate) in a
    function that is not called to read a scenario of the usual kind (the demo's): every ROS node reads
    one, which imports the controllers' modules, and a second of imports is a second of every node's
    start-up (a finite-horizon LQR's check still imports scipy.integrate, when it is used).

  Anything else (the standard library, numpy, yaml, a light project module) is imported at module level.
"""

from __future__ import annotations

import ast
import fnmatch
import json
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("aeroelastic_control", "aeroelastic_sim", "lqr_baseline", "volterra_mpc")

LAYERS: dict[int, tuple[str, ...]] = {
    0: ("aeroelastic_control", "aeroelastic_control.core", "aeroelastic_control.core.*"),
    1: ("aeroelastic_sim", "aeroelastic_sim.model", "aeroelastic_sim.simulator", "aeroelastic_sim.metrics",
        "aeroelastic_sim.gust", "aeroelastic_sim.sensor", "aeroelastic_sim.unsteady", "aeroelastic_sim.flutter",
        "aeroelastic_sim.null_controllable"),
    2: ("lqr_baseline", "lqr_baseline.design", "lqr_baseline.settings", "lqr_baseline.controller",
        "lqr_baseline.actuator_lqr",
        "lqr_baseline.lag_observer",
        "volterra_mpc", "volterra_mpc.basis", "volterra_mpc.kernels", "volterra_mpc.identification",
        "volterra_mpc.identification_*", "volterra_mpc.predictor", "volterra_mpc.optimizer",
        "volterra_mpc.models", "volterra_mpc.settings", "volterra_mpc.conditioning", "volterra_mpc.controller",
        "volterra_mpc.adaptation", "volterra_mpc.actuated",
        "volterra_mpc.schedule", "volterra_mpc.gust_preview", "volterra_mpc.offset_free",
        "volterra_mpc.deepc", "volterra_mpc.deepc_data", "volterra_mpc.deepc_settings", "volterra_mpc.subspace",
        "volterra_mpc.peer_models", "volterra_mpc.peer_fit", "volterra_mpc.peer_file", "volterra_mpc.peer_mpc",
        "volterra_mpc.peer_identify", "volterra_mpc.peer_narx", "volterra_mpc.peer_rollout",
        "aeroelastic_control.loop.mux", "aeroelastic_control.loop.standby", "aeroelastic_control.loop.open_loop",
        "aeroelastic_control.loop.live_view",
        "aeroelastic_sim.stepper", "aeroelastic_sim.estimator"),
}
"""Modules of layers 0-2 (exact names or ``fnmatch`` patterns); package ``__init__`` modules are named by
the package and sit in the lowest layer of their package (they import nothing)."""
TOP_LAYER = 3
TOP: tuple[str, ...] = (
    "aeroelastic_control.*",  # the glue: scenario, runners, nodes, bags, analysis, report, command line
    "aeroelastic_sim.node", "aeroelastic_sim.sim_config",
    "lqr_baseline.cli", "lqr_baseline.study", "lqr_baseline.node",
    "volterra_mpc.cli", "volterra_mpc.tables", "volterra_mpc.node", "volterra_mpc.deepc_node",
    "volterra_mpc.peer_mpc_node", "volterra_mpc.peer_compare",
    "volterra_mpc.peer_curves",
)
"""Modules of the top layer; checked after :data:`LAYERS`, so ``aeroelastic_control.*`` means the rest of it."""

ROS_PACKAGES = ("rclpy", "rosidl_parser", "rosidl_runtime_py", "rosbag2_py", "builtin_interfaces", "launch",
                "launch_ros")
"""Top-level names of ROS packages besides the message packages (``*_msgs``, ``*_srvs``)."""


OPTIONAL = ("matplotlib", "mcap", "rosbags", "ament_index_python", "dask", "pyarrow", "nfoursid", "pandas", "optuna",
            "pysindy", "sysidentpy")
"""Optional dependencies besides ROS (see the module docstring)."""
HEAVY = ("scipy.signal", "scipy.integrate")
"""Subpackages of required dependencies that take 0.25-1 s to import (see the module docstring);
test_reading_a_scenario_imports_no_heavy_subpackage keeps them out of a node's start-up."""
COMMAND_LINE = ("aeroelastic_control.cli", "aeroelastic_control.cli.*", "lqr_baseline.cli", "volterra_mpc.cli")
"""Command-line modules: their subcommands may import the project modules they run inside the function."""


def is_ros(top_name: str) -> bool:
    """Whether a top-level import name is ROS (the client library or a message package)."""
    return top_name in ROS_PACKAGES or top_name.endswith(("_msgs", "_srvs"))


def layer_of(module: str) -> int | None:
    """Layer of a project module, or None when it is not classified."""
    for layer in sorted(LAYERS):
        if any(fnmatch.fnmatchcase(module, pattern) for pattern in LAYERS[layer]):
            return layer
    if any(fnmatch.fnmatchcase(module, pattern) for pattern in TOP):
        return TOP_LAYER
    return None


def package_of(module: str) -> str:
    return module.split(".")[0]


@dataclass(frozen=True)
class ImportRef:
    """One name an import statement brings in."""

    name: str
    """Absolute dotted name (``pkg.mod`` or ``pkg.mod.attr``)."""
    line: int
    local: bool
    """Inside a function or class body (not run when the module is imported)."""
    statement: ast.stmt | None = field(default=None, compare=False, repr=False)
    reason: str = field(default="", compare=False)
    """The comment on the statement's lines or just above it (or above its run of imports)."""


@dataclass
class ModuleInfo:
    name: str
    path: Path
    imports: list[ImportRef] = field(default_factory=list)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _absolute(node: ast.ImportFrom, module: str, path: Path) -> str:
    if not node.level:
        return node.module or ""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    anchor = package.split(".")
    anchor = anchor[: len(anchor) - (node.level - 1)]
    return ".".join(anchor + ([node.module] if node.module else []))


def import_refs(module: str, path: Path) -> list[ImportRef]:
    """Every name imported by ``module`` (absolute and relative imports, module level and local)."""
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines()
    tree = ast.parse(text, str(path))
    found: list[ImportRef] = []

    def visit(node: ast.AST, local: bool) -> None:
        previous: ast.AST | None = None
        run_start = 0
        for child in ast.iter_child_nodes(node):
            inner = local or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef))
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                contiguous = isinstance(previous, (ast.Import, ast.ImportFrom)) \
                    and previous.end_lineno == child.lineno - 1
                run_start = run_start if contiguous else child.lineno
                reason = _comment(lines, child.lineno, child.end_lineno) or _comment_above(lines, run_start)
                if isinstance(child, ast.Import):
                    names = [a.name for a in child.names]
                else:
                    base = _absolute(child, module, path)
                    names = [base] + [f"{base}.{a.name}" for a in child.names]
                found.extend(ImportRef(n, child.lineno, local, child, reason) for n in names)
            previous = child
            visit(child, inner)

    visit(tree, False)
    return found


def _comment(lines: list[str], first: int, last: int) -> str:
    """The comments on lines ``first``..``last`` (1-based; import lines hold no strings with '#')."""
    return " ".join(line.split("#", 1)[1].strip() for line in lines[first - 1:last] if "#" in line)


def _comment_above(lines: list[str], line: int) -> str:
    above = lines[line - 2].strip() if line >= 2 else ""
    return above[1:].strip() if above.startswith("#") else ""


def is_reason(comment: str) -> bool:
    """A comment that explains (not only a linter or type-checker directive)."""
    words = [w for w in comment.replace("#", " ").split()]
    directive = comment.lstrip().lower().startswith(("noqa", "type:", "pragma", "isort", "fmt:"))
    return len(words) >= 3 and not directive


def project_modules() -> dict[str, ModuleInfo]:
    out: dict[str, ModuleInfo] = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            name = _module_name(path)
            out[name] = ModuleInfo(name, path, import_refs(name, path))
    return out


MODULES = project_modules()


def resolve(name: str) -> str | None:
    """The project module a dotted import name refers to (``pkg.mod.attr`` -> ``pkg.mod``), else None."""
    if package_of(name) not in PACKAGES:
        return None
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def project_imports(info: ModuleInfo, *, module_level_only: bool = False) -> list[tuple[str, ImportRef]]:
    """(target module, import) for every project module ``info`` imports (itself excluded)."""
    out, seen = [], set()
    for ref in info.imports:
        if module_level_only and ref.local:
            continue
        target = resolve(ref.name)
        if target is not None and target != info.name and (target, ref.line) not in seen:
            seen.add((target, ref.line))
            out.append((target, ref))
    return out


def where(info: ModuleInfo, ref: ImportRef) -> str:
    path = info.path.relative_to(ROOT) if info.path.is_relative_to(ROOT) else info.path
    return f"{path}:{ref.line}"


def _external(name: str) -> str | None:
    """Top-level name of a third-party or standard-library import, None for the project."""
    return None if package_of(name) in PACKAGES else package_of(name)


def _optional(top: str) -> bool:
    return top in OPTIONAL or is_ros(top)


def module_level_closure(module: str) -> tuple[set[str], set[str]]:
    """(project modules, external top-level names) that importing ``module`` imports, itself included."""
    seen, external, todo = set(), set(), [module]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        parts = name.split(".")
        todo.extend(".".join(parts[:i]) for i in range(1, len(parts)) if ".".join(parts[:i]) in MODULES)
        info = MODULES[name]
        external.update(t for r in info.imports if not r.local and (t := _external(r.name)))
        todo.extend(target for target, _ in project_imports(info, module_level_only=True))
    return seen, external


def local_import_problem(info: ModuleInfo, statement_refs: list[ImportRef]) -> str | None:
    """Why one function-local import statement breaks the rule of the module docstring, or None."""
    first = statement_refs[0]
    if isinstance(first.statement, ast.ImportFrom) and len(statement_refs) > 1:
        refs = statement_refs[1:]  # the names imported, not the package they come from
    else:
        refs = statement_refs
    for ref in refs:
        top = _external(ref.name)
        if top is not None:
            if not _optional(top) and not any(ref.name == h or ref.name.startswith(h + ".") for h in HEAVY):
                return f"{ref.name} is not an optional dependency: import it at module level"
            continue
        target = resolve(ref.name)
        if target is None or target == info.name:
            continue
        if any(fnmatch.fnmatchcase(info.name, p) for p in COMMAND_LINE):
            continue
        modules, external = module_level_closure(target)
        if info.name in modules or any(_optional(t) for t in external):
            continue
        return f"{target} is light and imports nothing that imports {info.name}: import it at module level"
    if not is_reason(first.reason):
        return "no one-line reason (a comment on the line or just above)"
    return None


def local_import_problems(info: ModuleInfo) -> list[str]:
    by_statement: dict[int, list[ImportRef]] = {}
    for ref in info.imports:
        if ref.local and ref.name != "__future__":
            by_statement.setdefault(id(ref.statement), []).append(ref)
    out = []
    for refs in by_statement.values():
        problem = local_import_problem(info, refs)
        if problem:
            out.append(f"{where(info, refs[0])}: {problem}")
    return out


# --------------------------------------------------------------------------- tests

def test_every_module_is_classified() -> None:
    missing = [m for m in MODULES if layer_of(m) is None]
    assert not missing, f"place these modules in a layer of test/test_layering.py (LAYERS or TOP): {missing}"


def upward_imports(info: ModuleInfo) -> list[str]:
    """One line per import of ``info`` that breaks the layering."""
    mine = layer_of(info.name)
    bad = []
    for target, ref in project_imports(info):
        theirs = layer_of(target)
        if mine is None or theirs is None:
            continue
        if theirs > mine:
            bad.append(f"{where(info, ref)} imports {target} (layer {theirs} > {mine})")
        elif theirs == mine == 2 and package_of(target) != package_of(info.name):
            bad.append(f"{where(info, ref)} imports {target}: numeric cores of another package")
    return bad


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_upward_import(module: str) -> None:
    bad = upward_imports(MODULES[module])
    assert not bad, "\n".join(bad)


def below_top(module: str) -> bool:
    """Whether ``module`` is in layers 0-2 (layer 0 included: ``layer_of(m) or TOP_LAYER`` would skip it)."""
    layer = layer_of(module)
    return layer is not None and layer < TOP_LAYER


@pytest.mark.parametrize("module", sorted(m for m in MODULES if below_top(m)))
def test_cores_import_no_ros(module: str) -> None:
    info = MODULES[module]
    bad = [f"{where(info, ref)} imports {ref.name}" for ref in info.imports if is_ros(package_of(ref.name))]
    assert not bad, "layers 0-2 are plain Python:\n" + "\n".join(bad)


def test_low_layer_packages_import_nothing() -> None:
    """Package ``__init__`` modules of layers 0-2 import nothing but the standard library: importing a core imports
    only it. (``aeroelastic_control``'s exports the Python API by name, loading it on first use: see
    test_importing_the_package_loads_nothing.)"""
    bad = [f"{MODULES[m].path.relative_to(ROOT)}:{r.line} imports {r.name}" for m in MODULES
           if MODULES[m].path.name == "__init__.py" and below_top(m)
           for r in MODULES[m].imports if package_of(r.name) not in sys.stdlib_module_names | {"__future__"}]
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_function_local_imports_are_optional_dependencies_with_a_reason(module: str) -> None:
    bad = local_import_problems(MODULES[module])
    assert not bad, "\n".join(bad)


def test_the_local_import_rule_itself(tmp_path: Path) -> None:
    src = tmp_path / "x.py"
    src.write_text(
        "import math\n\n\n"
        "def f():\n"
        "    import matplotlib  # optional: figures only\n"
        "    import json\n"
        "    # ROS only when it runs, not at import\n"
        "    import rclpy\n"
        "    from std_msgs.msg import String\n"
        "    from aeroelastic_control.core import errors  # light, and no cycle at all\n"
        "    import matplotlib.pyplot  # noqa: E402\n")
    info = ModuleInfo("aeroelastic_control.simulation.in_process", src, import_refs("aeroelastic_control.simulation.in_process", src))
    problems = [line.split(": ", 1)[1] for line in local_import_problems(info)]
    assert problems == ["json is not an optional dependency: import it at module level",
                        "aeroelastic_control.core.errors is light and imports nothing that imports "
                        "aeroelastic_control.simulation.in_process: import it at module level",
                        "no one-line reason (a comment on the line or just above)"]


def test_reading_a_scenario_imports_no_heavy_subpackage() -> None:
    # As a node does (without the controllers' warnings, which build a prediction model): in a fresh
    # interpreter, so that what other tests imported does not count.
    code = ("import sys; from aeroelastic_control.simulation.scenario import load_scenario; "
            f"load_scenario({str(ROOT / 'config' / 'scenarios' / 'demo_switch.yaml')!r}, warnings=False); "
            f"print(sorted(m for m in sys.modules if m.startswith({HEAVY!r})))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == "[]", out.stdout


def test_importing_the_package_loads_nothing() -> None:
    """``import aeroelastic_control`` loads no project module, no numpy, no ROS; the API's first name loads the API
    (numpy, scipy) but still no ROS and no matplotlib. In a fresh interpreter (what other tests imported does not
    count)."""
    code = ("import sys; import aeroelastic_control; a = sorted(sys.modules); "
            "from aeroelastic_control import run, load_scenario, analyze, campaign, physical_limit; "
            "b = sorted(sys.modules); import json; print(json.dumps([a, b, callable(campaign), "
            "callable(physical_limit)]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    before, after, *callables = json.loads(out.stdout)
    assert [m for m in before if package_of(m) in PACKAGES] == ["aeroelastic_control"] and "numpy" not in before
    assert "aeroelastic_control.api" in after and callables == [True, True]
    assert not [m for m in after if is_ros(package_of(m)) or package_of(m) == "matplotlib"]


def test_the_registry_imports_only_the_standard_library() -> None:
    """setup.py loads core/registry.py by its path, before anything is installed."""
    info = MODULES["aeroelastic_control.core.registry"]
    assert not project_imports(info)
    external = {package_of(r.name) for r in info.imports}
    assert external <= set(sys.stdlib_module_names) | {"__future__"}, external


def test_the_classification_itself() -> None:
    assert layer_of("aeroelastic_control.core.errors") == 0
    assert layer_of("aeroelastic_control.core.registry") == 0
    assert layer_of("aeroelastic_sim.model") == 1
    assert layer_of("aeroelastic_sim.stepper") == 2
    assert layer_of("aeroelastic_sim.node") == TOP_LAYER
    assert layer_of("volterra_mpc.optimizer") == 2
    assert layer_of("volterra_mpc.identification_bag") == 2
    assert layer_of("volterra_mpc.node") == TOP_LAYER
    assert layer_of("volterra_mpc.tables") == TOP_LAYER
    assert layer_of("lqr_baseline.study") == TOP_LAYER
    assert layer_of("aeroelastic_control.simulation.scenario") == TOP_LAYER
    assert layer_of("aeroelastic_control.loop.mux") == 2
    assert layer_of("volterra_mpc.something_new") is None
    assert resolve("aeroelastic_control.core.errors.ConfigError") == "aeroelastic_control.core.errors"
    assert resolve("numpy.linalg") is None


def test_the_walker_sees_local_and_relative_imports_and_flags_them(tmp_path: Path) -> None:
    src = tmp_path / "aeroelastic_control" / "core" / "x.py"
    src.parent.mkdir(parents=True)
    src.write_text("from . import errors\n\n\ndef f():\n    from aeroelastic_control.simulation.scenario import load\n"
                   "    from volterra_mpc.kernels import KernelSet\n")
    refs = import_refs("aeroelastic_control.core.x", src)
    assert ImportRef("aeroelastic_control.core.errors", 1, False) in refs
    assert ImportRef("aeroelastic_control.simulation.scenario", 5, True) in refs
    info = ModuleInfo("aeroelastic_control.core.x", ROOT / "aeroelastic_control" / "core" / "x.py", refs)
    bad = upward_imports(info)
    assert [line.split(" imports ")[1] for line in bad] == ["aeroelastic_control.simulation.scenario (layer 3 > 0)",
                                                            "volterra_mpc.kernels (layer 2 > 0)"]


# --------------------------------------------------------------------------- the folders of aeroelastic_control

FOLDERS: dict[str, frozenset[str]] = {
    "core": frozenset(),
    "simulation": frozenset({"core", "aeroelastic_sim"}),
    "loop": frozenset({"core"}),
    "bag": frozenset({"core"}),
    "analysis": frozenset({"core", "aeroelastic_sim", "bag", "simulation"}),
    "ros": frozenset({"core", "aeroelastic_sim", "loop", "bag", "simulation"}),
    "rosrun": frozenset({"core", "aeroelastic_sim", "loop", "ros", "simulation"}),
    "studies": frozenset({"core", "aeroelastic_sim", "lqr_baseline", "volterra_mpc", "simulation", "analysis"}),
    "report": frozenset({"core", "aeroelastic_sim", "lqr_baseline", "volterra_mpc", "simulation", "analysis",
                         "studies"}),
    "api": frozenset({"core", "aeroelastic_sim", "lqr_baseline", "volterra_mpc", "simulation", "analysis",
                      "studies", "bag"}),
    "cli": frozenset({"core", "aeroelastic_sim", "lqr_baseline", "volterra_mpc", "simulation", "loop", "bag",
                      "analysis", "ros", "rosrun", "studies", "report", "api"}),
}
"""Each folder of ``aeroelastic_control`` (a role) -> the folders and packages it may import (its own always).
The same rule is written, in words, in each folder's ``__init__`` docstring ("May import: ...")."""
NOT_IMPORTED: dict[str, tuple[str, ...]] = {
    "analysis": ("aeroelastic_control.simulation.in_process",),  # offline analysis never imports the runner
}
"""Modules a folder must not import although their folder is allowed."""
ROS_FOLDERS = frozenset({"ros", "rosrun"})
"""The folders that import ROS (rclpy, message packages) at module level; elsewhere in ``aeroelastic_control``
ROS is imported only inside a function, with a reason (the bag writer serialising a message object)."""


def folder_of(module: str) -> str | None:
    """``aeroelastic_control.<folder>.<module>`` -> ``<folder>``; None outside ``aeroelastic_control``'s folders."""
    parts = module.split(".")
    return parts[1] if parts[0] == "aeroelastic_control" and len(parts) > 1 else None


def _where_to(target: str) -> str:
    return folder_of(target) or package_of(target)


def test_no_flat_module_and_every_folder_has_a_role() -> None:
    """Only ``__init__.py`` at the top of the package; every folder is in :data:`FOLDERS` and its ``__init__``
    docstring says its role and what it may import."""
    pkg = ROOT / "aeroelastic_control"
    flat = sorted(p.name for p in pkg.glob("*.py") if p.name != "__init__.py")
    assert not flat, f"flat modules: {flat} (put each in the folder of its role)"
    folders = sorted(p.name for p in pkg.iterdir() if p.is_dir() and (p / "__init__.py").exists())
    assert folders == sorted(FOLDERS), (folders, sorted(FOLDERS))
    for name in folders:
        doc = ast.get_docstring(ast.parse((pkg / name / "__init__.py").read_text())) or ""
        assert doc and (name == "core" or "May import" in doc), f"aeroelastic_control/{name}/__init__.py: {doc[:80]!r}"


@pytest.mark.parametrize("module", sorted(m for m in MODULES if folder_of(m)))
def test_each_folder_imports_only_what_its_role_allows(module: str) -> None:
    info, folder = MODULES[module], folder_of(module)
    allowed = FOLDERS[folder] | {folder}
    bad = [f"{where(info, ref)} imports {target} ({_where_to(target)} is not among {sorted(allowed)})"
           for target, ref in project_imports(info)
           if _where_to(target) not in allowed and target != "aeroelastic_control"]
    bad += [f"{where(info, ref)} imports {target}" for target, ref in project_imports(info)
            if target in NOT_IMPORTED.get(folder, ())]
    if folder not in ROS_FOLDERS:
        bad += [f"{where(info, ref)} imports {ref.name} at module level (ROS: only in {sorted(ROS_FOLDERS)})"
                for ref in info.imports if is_ros(package_of(ref.name)) and not ref.local]
    assert not bad, "\n".join(bad)


def test_the_folder_rule_can_fail(tmp_path: Path) -> None:
    src = tmp_path / "x.py"
    src.write_text("import rclpy\nfrom aeroelastic_control.simulation.in_process import run_in_process\n"
                   "from aeroelastic_control.ros import messages\n")
    info = ModuleInfo("aeroelastic_control.analysis.x", src, import_refs("aeroelastic_control.analysis.x", src))
    MODULES[info.name] = info
    try:
        with pytest.raises(AssertionError) as failed:
            test_each_folder_imports_only_what_its_role_allows(info.name)
    finally:
        del MODULES[info.name]
    text = str(failed.value)
    assert "imports aeroelastic_control.ros.messages (ros is not among" in text
    assert "imports aeroelastic_control.simulation.in_process\n" in text + "\n"
    assert "imports rclpy at module level" in text
