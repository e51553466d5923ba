"""The structure of grader/: no import cycle between its modules, and no module that names an
assignment (an assignment is a folder of data, grader/README.md)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from grader.catalogue import Assignment, assignment_folders

ROOT = Path(__file__).resolve().parents[1]
GRADER = ROOT / "grader"


def module_name(path: Path, top: Path) -> str:
    parts = list(path.relative_to(top.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _type_checking_only(tree: ast.Module) -> set[int]:
    """The ids of the import nodes under ``if TYPE_CHECKING:`` (no import at run time)."""
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            found |= {id(n) for stmt in node.body for n in ast.walk(stmt)}
    return found


def import_graph(top: Path) -> dict[str, set[str]]:
    """Module -> the modules of the package ``top`` it imports, anywhere in it (in functions
    too), except imports for type checking only."""
    modules = {module_name(p, top): p for p in top.rglob("*.py")}
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        tree = ast.parse(path.read_text(), str(path))
        skip = _type_checking_only(tree)
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            targets = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*up, base] if base else up)
                targets = [base] + [f"{base}.{alias.name}" for alias in node.names]
            for target in targets:
                while target and target not in modules:
                    target = target.rpartition(".")[0]
                if target and target != name:
                    graph[name].add(target)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import cycles of ``graph``, each as the modules along it (first one repeated)."""
    found, state, path = [], {}, []

    def visit(node: str) -> None:
        state[node] = "open"
        path.append(node)
        for other in sorted(graph.get(node, ())):
            if state.get(other) == "open":
                found.append([*path[path.index(other) :], other])
            elif other not in state:
                visit(other)
        path.pop()
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node)
    return found


def test_the_cycle_finder_finds_a_cycle_and_only_cycles(tmp_path) -> None:
    package = tmp_path / "pkg"
    (package / "sub").mkdir(parents=True)
    (package / "__init__.py").write_text("")
    (package / "a.py").write_text("from pkg import b\n")
    (package / "b.py").write_text("def f():\n    from pkg.sub import c\n")
    (package / "sub" / "__init__.py").write_text("")
    (package / "sub" / "c.py").write_text("from ..a import x\n")
    (package / "d.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from pkg import a\n"
    )
    graph = import_graph(package)
    assert graph["pkg.a"] == {"pkg", "pkg.b"} and graph["pkg.sub.c"] == {"pkg.a"}
    assert graph["pkg.b"] == {"pkg.sub"} | {"pkg.sub.c"}
    assert graph["pkg.d"] == set()
    assert cycles(graph) == [["pkg.a", "pkg.b", "pkg.sub.c", "pkg.a"]]
    (package / "b.py").write_text("x = 1\n")
    assert cycles(import_graph(package)) == []


def test_no_import_cycle_in_grader() -> None:
    graph = import_graph(GRADER)
    assert "grader.course" in graph and "grader.commands.autograde" in graph
    assert cycles(graph) == []


def test_each_command_has_its_module() -> None:
    """Every command of ``python -m grader.course`` is a module of grader/commands/ with a
    ``run`` function."""
    from grader.course import COMMANDS

    for command, module in COMMANDS.items():
        tree = ast.parse((GRADER / "commands" / f"{module}.py").read_text())
        functions = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
        assert "run" in functions, command


@pytest.mark.parametrize("folder", assignment_folders(ROOT / "notebooks"), ids=lambda p: p.name)
def test_no_grader_module_names_an_assignment(folder: Path) -> None:
    """Neither the assignment's folder name nor its notebook's appears in grader/'s code."""
    names = {folder.name, Assignment.load(folder).notebook}
    files = [*GRADER.rglob("*.py"), *GRADER.rglob("*.j2")]
    found = [
        f"{path.relative_to(ROOT)}: {name}"
        for path in files
        for name in names
        if name in path.read_text()
    ]
    assert found == []


def _modules_after(code: str) -> set[str]:
    """The modules loaded in a fresh interpreter after ``code``."""
    import json
    import subprocess
    import sys

    script = f"import json, sys\n{code}\nprint(json.dumps(sorted(sys.modules)))"
    out = subprocess.run(
        [sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, check=True
    )
    return set(json.loads(out.stdout.splitlines()[-1]))


def test_the_autograde_command_starts_its_worker_before_loading_nbgrader() -> None:
    # what course.main imports before command.prepare() starts the first worker
    loaded = _modules_after("import grader.course, grader.commands.autograde")
    assert {"grader.autograde", "grader.commands.autograde"} <= loaded
    heavy = {"nbgrader", "sqlalchemy", "nbformat", "numpy", "grader.ledger"}
    assert heavy & loaded == set()


def test_the_grading_process_reads_the_gradebook_without_nbgraders_server_extensions() -> None:
    code = (
        "from grader.course import nbgrader_without_server_extensions as light\n"
        "light()\n"
        "import nbgrader, nbgrader.api, nbgrader.coursedir\n"
        "from nbgrader._version import __version__\n"
        "assert nbgrader.__version__ == __version__, nbgrader.__version__"
    )
    loaded = _modules_after(code)
    assert {"nbgrader.api", "nbgrader.coursedir"} <= loaded
    assert not any(m.startswith("nbgrader.server_extensions") for m in loaded)
    assert "nbgrader.apps" not in loaded
    # without it, nbgrader's package loads its server extensions (what the light import saves)
    assert "nbgrader.server_extensions.formgrader" in _modules_after("import nbgrader.api")
