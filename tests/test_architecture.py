"""The import graph of the project: no cycle, and ``invopt`` stands on its own.

The graph is built from the source text (``ast``), not by importing: every module of
``invopt/``, ``controllers/``, ``reports/`` and ``cli.py`` is parsed, and every ``import``
and ``from ... import`` statement that names a project module is an edge, wherever it
stands (module level or inside a function, which is where the lazy imports of the CLI
live). Relative imports are resolved against the importing module's package;
``from pkg import name`` is an edge to ``pkg.name`` when that is a module, else to ``pkg``.
An edge to a package also stands for the package's ``__init__`` running, so it is an edge
to ``pkg`` (the ``__init__`` module) only.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("invopt", "controllers", "reports")
TOP_MODULES = ("cli",)

# invopt -> controllers edges that remain. InverseMPC replays the locomotion stack (the
# MPC, its gait and its robot model) to rebuild the controller's QP from a log; moving
# that replay out of invopt is issue 15 item 1's controllers/ reorganisation. Each entry
# is (importing module, imported module); the test fails when one disappears too, so
# that the list only ever shrinks.
KNOWN_INVOPT_TO_APP: frozenset[tuple[str, str]] = frozenset()


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def project_modules() -> dict[str, Path]:
    """Every project module by dotted name."""
    modules: dict[str, Path] = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            if ".venv" in path.parts or "__pycache__" in path.parts:
                continue
            modules[_module_name(path)] = path
    for name in TOP_MODULES:
        modules[name] = ROOT / f"{name}.py"
    return modules


def _resolve_relative(module: str, is_package: bool, level: int, target: str | None) -> str:
    base = module.split(".")
    if not is_package:
        base = base[:-1]
    if level > 1:
        base = base[: len(base) - (level - 1)]
    return ".".join([*base, target] if target else base)


def _owner(name: str, modules: dict[str, Path]) -> str | None:
    """The longest project module that ``name`` is or lies in."""
    parts = name.split(".")
    for end in range(len(parts), 0, -1):
        candidate = ".".join(parts[:end])
        if candidate in modules:
            return candidate
    return None


def imports_of(module: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The project modules that ``module`` imports (any statement, any depth)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    is_package = path.name == "__init__.py"
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                owner = _owner(alias.name, modules)
                if owner:
                    found.add(owner)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = _resolve_relative(module, is_package, node.level, node.module)
            else:
                base = node.module or ""
            for alias in node.names:
                owner = _owner(f"{base}.{alias.name}", modules)
                if owner:
                    found.add(owner)
    found.discard(module)
    return found


def import_graph() -> dict[str, set[str]]:
    modules = project_modules()
    return {name: imports_of(name, path, modules) for name, path in modules.items()}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as a closed path ``[a, b, ..., a]``, or None."""
    WHITE, GREY, BLACK = 0, 1, 2
    colour = dict.fromkeys(graph, WHITE)
    for start in sorted(graph):
        if colour[start] != WHITE:
            continue
        stack: list[tuple[str, list[str]]] = [(start, sorted(graph[start]))]
        path = [start]
        colour[start] = GREY
        while stack:
            node, todo = stack[-1]
            if not todo:
                colour[node] = BLACK
                stack.pop()
                path.pop()
                continue
            nxt = todo.pop(0)
            if colour.get(nxt) == GREY:
                return [*path[path.index(nxt):], nxt]
            if colour.get(nxt) == WHITE:
                colour[nxt] = GREY
                path.append(nxt)
                stack.append((nxt, sorted(graph[nxt])))
    return None


def all_cycles_edges(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every cycle found by removing one found cycle's last edge at a time (for the message)."""
    graph = {k: set(v) for k, v in graph.items()}
    cycles = []
    while (cycle := find_cycle(graph)) is not None and len(cycles) < 50:
        cycles.append(cycle)
        graph[cycle[-2]].discard(cycle[-1])
    return cycles


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    return import_graph()


def test_the_graph_sees_function_level_and_relative_imports(graph):
    # cli.py imports its commands lazily inside functions; the graph must see them.
    assert any(dep.startswith("invopt.") for dep in graph["cli"])
    # a relative import inside a package resolves to the sibling module
    assert any(dep.startswith("invopt.inverse.") for dep in graph["invopt.inverse"])


def test_find_cycle_reports_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_no_import_cycle(graph):
    cycles = all_cycles_edges(graph)
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_invopt_imports_nothing_from_controllers_or_reports(graph):
    edges = {
        (src, dst)
        for src, deps in graph.items()
        if src == "invopt" or src.startswith("invopt.")
        for dst in deps
        if dst.split(".")[0] in ("controllers", "reports")
    }
    unexpected = sorted(edges - KNOWN_INVOPT_TO_APP)
    gone = sorted(KNOWN_INVOPT_TO_APP - edges)
    assert not unexpected, "invopt imports the application: " + ", ".join(
        f"{a} -> {b}" for a, b in unexpected
    )
    assert not gone, "known exceptions no longer needed (remove them): " + ", ".join(
        f"{a} -> {b}" for a, b in gone
    )


def test_every_error_type_lives_in_invopt_errors():
    """One error vocabulary: no module but invopt/errors.py defines an exception class."""
    found = []
    for name, path in project_modules().items():
        if name == "invopt.errors":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef):
                bases = [ast.unparse(b) for b in node.bases]
                if any(b.endswith(("Error", "Exception", "Warning")) for b in bases):
                    found.append(f"{name}.{node.name}")
    assert not found, "exception classes outside invopt.errors: " + ", ".join(found)


def test_the_runtime_does_not_import_the_test_support(graph):
    """invopt.testing (known-answer data, oracles) serves tests and bench/ only."""
    edges = sorted(f"{src} -> {dst}" for src, deps in graph.items()
                   if not src.startswith("invopt.testing")
                   for dst in deps if dst.startswith("invopt.testing"))
    assert not edges, "runtime modules import the test support: " + ", ".join(edges)


# Each shared concept and the one module that defines it (issue 15: one room per concept).
# reports.series.heading_velocity is the Log-taking wrapper of the rotations one. The
# scorecard's records are one type each, used by the scorer and the report alike (their
# former second copies, score.Entry and score.WeightRow, are defined nowhere).
ONE_HOME = {
    "ScoreEntry": {"invopt.score_record"}, "Weight": {"invopt.score_record"},
    "Entry": set(), "WeightRow": set(),
    "quat_to_rot": {"invopt.rotations"}, "rpy_from_quat": {"invopt.rotations"},
    "quat_from_rpy": {"invopt.rotations"}, "rpy_from_rot": {"invopt.rotations"},
    "skew": {"invopt.rotations"}, "rot_z": {"invopt.rotations"},
    "quat_mul": {"invopt.rotations"}, "quat_between": {"invopt.rotations"},
    "yaw_of": {"invopt.rotations"}, "GRAVITY": {"invopt.rotations"},
    "heading_velocity": {"invopt.rotations", "reports.series"},
    "FEET": {"invopt.robot_data"}, "URDF_LEGS": {"invopt.robot_data"},
    "MPC_STATE_NAMES": {"invopt.robot_data"}, "ROBOT_JOINTS": {"invopt.robot_data"},
    "ROBOT_URDFS": {"invopt.robot_data"}, "urdf_path": {"invopt.robot_data"},
    "example_robot_data_dir": {"invopt.robot_data"}, "atomic_write": {"invopt.outputs"},
    "get_params": {"invopt.inverse.params"}, "set_params": {"invopt.inverse.params"},
}


def test_each_shared_concept_is_defined_in_one_module():
    where: dict[str, set[str]] = {name: set() for name in ONE_HOME}
    for module, path in project_modules().items():
        tree = ast.parse(path.read_text())
        top = set(map(id, tree.body))  # module-level assignments; definitions at any depth
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.FunctionDef | ast.ClassDef):
                names = [node.name]
            elif isinstance(node, ast.Assign | ast.AnnAssign) and id(node) in top:
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                names = [t.id for t in targets if isinstance(t, ast.Name)]
            for name in names:
                if name in where:
                    where[name].add(module)
    wrong = {k: sorted(v) for k, v in where.items() if v != ONE_HOME[k]}
    assert not wrong, f"defined elsewhere (or not where expected): {wrong}"
